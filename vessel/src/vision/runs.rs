//! Classified runs and the finite state machine that filters them (paper §2.5.3).
//!
//! A scan line's labels become runs (label, start, length). Each run is written as one letter —
//! `A` + label for a run longer than the noise length, `a` + label for a short one — and the
//! run string goes through regular expressions, each compiled once into a deterministic finite
//! automaton (`regex-automata`'s dense DFA) that is stepped run by run, a letter at a time,
//! without the string being written out ([`RunAutomaton`]):
//!
//! - noise: short runs between two long runs of the same label (`X[a-h]+X`) are that label (a
//!   speckle on the water, a glint on a buoy); short runs between two different long runs are
//!   edge jitter and are split between them, unless together they are longer than the noise
//!   length: then they are texture (speckled water beside a buoy) and become background, so
//!   that the buoy's edge stays where it is (splitting them moved buoy edges by up to 4 px
//!   and cost one in twenty buoys its circle fit), unless one label covers two thirds of
//!   them and neither neighbour has it: a board's white margin between the water and its
//!   symbol, a few pixels wide and dotted with pixels no colour owns, stays white; short runs
//!   at either end join their neighbour.
//!   Repeated until nothing changes, then adjacent runs of one label merge.
//! - patterns: on the cleaned string, sequences that mark an object by their arrangement rather
//!   than one colour: a coloured run between two white runs along a row is a placard's symbol
//!   (`F[BCD]F`), a red, green or blue run directly above a black one down a column is the
//!   light buoy's lamp on its post (`[BCD]G`). Finding them costs one automaton pass over the
//!   few runs a line has.

use regex_automata::dfa::{Automaton, StartKind, dense};
use regex_automata::util::primitives::StateID;
use regex_automata::util::start;
use regex_automata::{Anchored, MatchKind};

/// Short runs spanning more than this many noise lengths together are texture, not jitter.
const TEXTURE_FACTOR: u32 = 1;
use shared::messages::Colour;

use super::lut::{Label, label_of};

/// A run of one label along a scan line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// The label.
    pub label: Label,
    /// First pixel (offset along the line, in the line's own coordinate).
    pub start: u32,
    /// Length, pixels.
    pub len: u32,
}

impl Run {
    /// One past the last pixel.
    pub fn end(&self) -> u32 {
        self.start + self.len
    }
}

/// Add the pixel at `at`, of `label`, to the end of `runs`, whose last run ends just before it.
#[inline]
pub fn push_pixel(runs: &mut Vec<Run>, label: Label, at: u32) {
    match runs.last_mut() {
        Some(r) if r.label == label => r.len += 1,
        _ => runs.push(Run {
            label,
            start: at,
            len: 1,
        }),
    }
}

/// Run-length encode `labels`, whose first element is at `offset`.
pub fn encode(labels: &[Label], offset: u32) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    for (i, &l) in labels.iter().enumerate() {
        push_pixel(&mut out, l, offset + i as u32);
    }
    out
}

/// The label of a stretch of short runs (texture): the one that covers at least
/// `SPECKLED_SHARE` of it, or background. A board's white margin a few pixels wide, dotted with
/// a pixel or two that no colour owns, is white; speckled water, where glints are a few pixels
/// in ten, is background.
fn speckled_label(runs: &[Run]) -> Label {
    let mut pixels = [0u32; 256];
    for r in runs {
        pixels[usize::from(r.label)] += r.len;
    }
    let total: u32 = pixels.iter().sum();
    // Over half the stretch: at most one label can cover that much.
    (1..=Label::MAX)
        .find(|&l| f64::from(pixels[usize::from(l)]) >= SPECKLED_SHARE * f64::from(total))
        .unwrap_or(0)
}

/// The share of a texture stretch one label must cover for the stretch to take it.
const SPECKLED_SHARE: f64 = 2.0 / 3.0;

/// What a pattern marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PatternKind {
    /// A coloured run between white runs along a row: a placard's symbol.
    PlacardSymbol,
    /// A red, green or blue run over a black run down a column: the light buoy's lamp.
    LampOnPost,
}

/// A pattern found in a cleaned run sequence: which runs (indices, end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PatternMatch {
    /// What it is.
    pub kind: PatternKind,
    /// First run of the match.
    pub first: usize,
    /// One past the last run.
    pub end: usize,
    /// The run that makes it: a placard's symbol, a light buoy's lamp.
    pub key: usize,
}

/// The longest unlabelled run a placard pattern allows between the board and its symbol, in
/// noise lengths: the paint's edge blurs over a few pixels that neither colour owns (3-7 px on
/// a board 7.6 m away, which broke the pattern on a third of the rows through the symbol).
const EDGE_BLUR_NOISE_LENGTHS: u32 = 4;

/// The noise filter and pattern finder.
#[derive(Debug, Clone)]
pub struct RunFilter {
    /// Runs this long or shorter are noise candidates.
    pub noise_len: u32,
    same_sides: RunAutomaton,
    row_patterns: Vec<Pattern>,
    column_patterns: Vec<Pattern>,
}

/// A pattern's automaton, and the labels one of whose long runs every match holds (its key's
/// colours), so a line with none of them is passed over without spelling it out: most lines
/// through a blob are of one colour.
#[derive(Debug, Clone)]
struct Pattern {
    kind: PatternKind,
    automaton: RunAutomaton,
    key_labels: Vec<Label>,
}

/// A regular expression over run letters as a deterministic finite automaton, run anchored at
/// a given run: the paper's state machine over classified runs, stepped one run at a time.
#[derive(Debug, Clone)]
struct RunAutomaton {
    dfa: dense::DFA<Vec<u32>>,
    start: StateID,
}

impl RunAutomaton {
    /// The automaton of `pattern`; the patterns are fixed strings built in [`RunFilter::new`],
    /// so failing to compile one is a defect.
    fn new(pattern: &str) -> Self {
        let dfa = dense::Builder::new()
            .configure(
                dense::Config::new()
                    .start_kind(StartKind::Anchored)
                    .match_kind(MatchKind::LeftmostFirst),
            )
            .build(pattern)
            .unwrap_or_else(|e| panic!("run pattern {pattern:?}: {e}"));
        let start = dfa
            .start_state(&start::Config::new().anchored(Anchored::Yes))
            .unwrap_or_else(|e| panic!("run pattern {pattern:?}: {e}"));
        Self { dfa, start }
    }

    /// The end (exclusive) of the match that starts at `runs[first]`, leftmost-first, the runs
    /// spelt as [`letter`]s with runs over `noise_len` long.
    fn match_at(&self, runs: &[Run], noise_len: u32, first: usize) -> Option<usize> {
        let dfa = &self.dfa;
        let mut state = self.start;
        let mut end = None;
        // A DFA reports a match one letter late: a match state after letter k means the
        // match ended before k.
        for (k, r) in runs.iter().enumerate().skip(first) {
            state = dfa.next_state(state, letter(r.label, r.len > noise_len) as u8);
            if dfa.is_special_state(state) {
                if dfa.is_match_state(state) {
                    end = Some(k);
                } else if dfa.is_dead_state(state) {
                    return end;
                }
            }
        }
        if dfa.is_match_state(dfa.next_eoi_state(state)) {
            end = Some(runs.len());
        }
        end
    }

    /// The leftmost match among `runs`: (first run, end run exclusive).
    fn find(&self, runs: &[Run], noise_len: u32) -> Option<(usize, usize)> {
        (0..runs.len()).find_map(|i| self.match_at(runs, noise_len, i).map(|e| (i, e)))
    }

    /// The successive non-overlapping matches among `runs`, left to right.
    fn find_iter<'a>(
        &'a self,
        runs: &'a [Run],
        noise_len: u32,
    ) -> impl Iterator<Item = (usize, usize)> + 'a {
        let mut from = 0;
        std::iter::from_fn(move || {
            let (first, end) = self.find(&runs[from..], noise_len)?;
            let m = (from + first, from + end);
            from = m.1.max(m.0 + 1);
            Some(m)
        })
    }
}

impl Pattern {
    fn may_match(&self, runs: &[Run], noise_len: u32) -> bool {
        runs.iter()
            .any(|r| r.len > noise_len && self.key_labels.contains(&r.label))
    }
}

fn letter(label: Label, long: bool) -> char {
    let base = if long { b'A' } else { b'a' };
    char::from(base + label.min(25))
}

impl RunFilter {
    /// A filter treating runs of up to `noise_len` pixels as noise.
    pub fn new(noise_len: u32) -> Self {
        let labels = 0..=Colour::ALL.len() as u8;
        let same = labels
            .map(|l| format!("{0}[a-z]+{0}", letter(l, true)))
            .collect::<Vec<_>>()
            .join("|");
        let l = |c: Colour| letter(label_of(c), true);
        let (white, black) = (l(Colour::White), l(Colour::Black));
        let gap = letter(0, true);
        let any_of = |colours: &[Colour]| -> String {
            format!("[{}]", colours.iter().map(|&c| l(c)).collect::<String>())
        };
        let symbol = [Colour::Red, Colour::Green, Colour::Blue];
        // The light buoy's lamp shows red, green, blue or yellow.
        let lamp = [Colour::Red, Colour::Green, Colour::Blue, Colour::Yellow];
        let pattern = |kind, regex: &str, key: &[Colour]| Pattern {
            kind,
            automaton: RunAutomaton::new(regex),
            key_labels: key.iter().map(|&c| label_of(c)).collect(),
        };
        Self {
            noise_len,
            same_sides: RunAutomaton::new(&same),
            row_patterns: vec![pattern(
                PatternKind::PlacardSymbol,
                &format!("{white}{gap}?{}{gap}?{white}", any_of(&symbol)),
                &symbol,
            )],
            column_patterns: vec![pattern(
                PatternKind::LampOnPost,
                &format!("{}{black}", any_of(&lamp)),
                &lamp,
            )],
        }
    }

    /// Whether two runs longer than the noise length spell the same letter.
    fn long_letter_repeats(&self, runs: &[Run]) -> bool {
        let mut seen = 0u32;
        for r in runs.iter().filter(|r| r.len > self.noise_len) {
            let bit = 1u32 << (letter(r.label, true) as u32 - u32::from(b'A'));
            if seen & bit != 0 {
                return true;
            }
            seen |= bit;
        }
        false
    }

    /// Remove noise: see the module documentation.
    pub fn clean(&self, runs: Vec<Run>) -> Vec<Run> {
        let mut runs = merge(runs);
        // No run short enough to be noise: nothing to clean (most lines through a blob).
        if runs.iter().all(|r| r.len > self.noise_len) {
            return runs;
        }
        // `X[a-z]+X` needs two long runs of one letter: a line without them (most noisy
        // lines: speckle at their ends) does not go through the automaton at all.
        while self.long_letter_repeats(&runs) {
            let Some((first, end)) = self.same_sides.find(&runs, self.noise_len) else {
                break;
            };
            let label = runs[first].label;
            for r in &mut runs[first..end] {
                r.label = label;
            }
            runs = merge(runs);
        }
        // Short runs between different long runs: split the gap between the neighbours.
        // (Read off the lengths, not a spelt string: a long run only ever grows below.) The
        // cleaned runs are written over the ones already read, `runs[..w]`: each takes at
        // least one, so the writing never passes the reading, and the line's buffer is reused.
        let short = |r: &Run| r.len <= self.noise_len;
        let (mut i, mut w) = (0usize, 0usize);
        while i < runs.len() {
            if short(&runs[i]) {
                let j = (i..runs.len())
                    .find(|&k| !short(&runs[k]))
                    .unwrap_or(runs.len());
                let start = runs[i].start;
                let end = runs[j - 1].end();
                // Many short runs in a row are texture (speckled water), not an edge's
                // jitter: they are background, and neither neighbour grows into them. Mostly
                // one colour that neither neighbour has, they are that colour (a board's
                // dotted margin between the water and its symbol); a neighbour of that colour
                // would grow into them, and its edge move out over the speckle.
                let beside_long = w > 0 || j < runs.len();
                if beside_long && end - start > TEXTURE_FACTOR * self.noise_len.max(1) {
                    let speckled = speckled_label(&runs[i..j]);
                    let beside = |r: Option<&Run>| r.is_some_and(|r| r.label == speckled);
                    let label = if beside(w.checked_sub(1).map(|k| &runs[k])) || beside(runs.get(j))
                    {
                        0
                    } else {
                        speckled
                    };
                    runs[w] = Run {
                        label,
                        start,
                        len: end - start,
                    };
                    w += 1;
                    i = j;
                    continue;
                }
                match (w > 0, j < runs.len()) {
                    (true, true) => {
                        let half = (end - start) / 2;
                        runs[w - 1].len += half;
                        // The rest goes to the next long run.
                        let next = &mut runs[j];
                        next.len += end - (start + half);
                        next.start = start + half;
                    }
                    (true, false) => runs[w - 1].len += end - start,
                    (false, true) => {
                        let next = &mut runs[j];
                        next.len += end - start;
                        next.start = start;
                    }
                    // Nothing long on the line: keep it as it is.
                    (false, false) => {
                        runs.copy_within(i..j, w);
                        w += j - i;
                    }
                }
                i = j;
            } else {
                runs[w] = runs[i];
                w += 1;
                i += 1;
            }
        }
        runs.truncate(w);
        merge(runs)
    }

    /// The matches of `patterns` among `runs`, pattern by pattern, each left to right, found as
    /// they are asked for: a caller after the first that holds a run reads no further.
    fn find<'a>(
        &'a self,
        runs: &'a [Run],
        patterns: &'a [Pattern],
    ) -> impl Iterator<Item = PatternMatch> + 'a {
        let blur = EDGE_BLUR_NOISE_LENGTHS * self.noise_len.max(1);
        patterns
            .iter()
            .filter(move |p| p.may_match(runs, self.noise_len))
            .flat_map(move |p| {
                p.automaton
                    .find_iter(runs, self.noise_len)
                    .filter_map(move |(first, end)| {
                        let key = match p.kind {
                            // The coloured run between the white ones, past any blurred edge.
                            PatternKind::PlacardSymbol => {
                                (first + 1..end).find(|&k| runs[k].label != 0)?
                            }
                            PatternKind::LampOnPost => first,
                        };
                        let blurred = runs[first..end]
                            .iter()
                            .any(|r| r.label == 0 && r.len > blur);
                        (!blurred).then_some(PatternMatch {
                            kind: p.kind,
                            first,
                            end,
                            key,
                        })
                    })
            })
    }

    /// Patterns along a (cleaned) row, left to right.
    pub fn row_patterns<'a>(&'a self, runs: &'a [Run]) -> impl Iterator<Item = PatternMatch> + 'a {
        self.find(runs, &self.row_patterns)
    }

    /// Patterns down a (cleaned) column, top to bottom.
    pub fn column_patterns<'a>(
        &'a self,
        runs: &'a [Run],
    ) -> impl Iterator<Item = PatternMatch> + 'a {
        self.find(runs, &self.column_patterns)
    }
}

/// Join adjacent runs of one label, in place.
fn merge(mut runs: Vec<Run>) -> Vec<Run> {
    runs.dedup_by(|r, p| {
        let joins = p.label == r.label && p.end() == r.start;
        if joins {
            p.len += r.len;
        }
        joins
    });
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(spec: &[(Label, u32)]) -> Vec<Label> {
        spec.iter()
            .flat_map(|&(l, n)| std::iter::repeat_n(l, n as usize))
            .collect()
    }

    fn shape(runs: &[Run]) -> Vec<(Label, u32)> {
        runs.iter().map(|r| (r.label, r.len)).collect()
    }

    #[test]
    fn speckle_on_the_water_and_a_glint_on_a_buoy_are_removed() {
        let red = label_of(Colour::Red);
        let labels = line(&[
            (0, 30),
            (red, 1),
            (0, 10),
            (red, 20),
            (0, 2),
            (red, 15),
            (0, 40),
        ]);
        let f = RunFilter::new(2);
        let clean = f.clean(encode(&labels, 100));
        assert_eq!(shape(&clean), vec![(0, 41), (red, 37), (0, 40)]);
        assert_eq!(clean[1].start, 141);
        // Lengths are conserved and the runs tile the line.
        assert_eq!(
            clean.iter().map(|r| r.len).sum::<u32>(),
            labels.len() as u32
        );
        assert!(clean.windows(2).all(|w| w[0].end() == w[1].start));
    }

    #[test]
    fn edge_jitter_between_two_colours_is_split() {
        let (red, white) = (label_of(Colour::Red), label_of(Colour::White));
        let labels = line(&[(white, 10), (0, 1), (3, 1), (red, 10)]);
        let clean = RunFilter::new(2).clean(encode(&labels, 0));
        assert_eq!(shape(&clean), vec![(white, 11), (red, 11)]);
    }

    #[test]
    fn texture_beside_an_object_is_background_and_its_edge_stays() {
        let (yellow, white) = (label_of(Colour::Yellow), label_of(Colour::White));
        // Speckled water (short white and unlabelled runs) between a buoy and a long run.
        let labels = line(&[
            (yellow, 20),
            (white, 1),
            (0, 2),
            (white, 2),
            (0, 1),
            (white, 1),
            (0, 2),
            (white, 10),
        ]);
        let clean = RunFilter::new(2).clean(encode(&labels, 0));
        assert_eq!(shape(&clean), vec![(yellow, 20), (0, 9), (white, 10)]);
    }

    #[test]
    fn a_board_margin_dotted_with_unlabelled_pixels_stays_white_around_its_symbol() {
        let (green, white) = (label_of(Colour::Green), label_of(Colour::White));
        let f = RunFilter::new(2);
        // A board 30 m off: 5 px of white either side of the symbol, each dotted with pixels
        // no colour owns. As texture made background, the row lost its pattern.
        let labels = line(&[
            (0, 20),
            (white, 2),
            (0, 1),
            (white, 2),
            (green, 16),
            (white, 2),
            (0, 1),
            (white, 2),
            (0, 20),
        ]);
        let clean = f.clean(encode(&labels, 0));
        assert_eq!(
            shape(&clean),
            vec![(0, 20), (white, 5), (green, 16), (white, 5), (0, 20)]
        );
        assert_eq!(f.row_patterns(&clean).count(), 1);
        // Glints on the water, a few pixels in ten, stay background.
        let water = line(&[
            (0, 20),
            (white, 1),
            (0, 2),
            (white, 1),
            (0, 2),
            (white, 2),
            (0, 2),
            (green, 16),
        ]);
        let clean = f.clean(encode(&water, 0));
        assert_eq!(shape(&clean), vec![(0, 30), (green, 16)]);
        // Mostly white speckle beside the board's edge is background: the edge stays.
        let edge = line(&[(0, 20), (white, 20), (0, 1), (white, 2), (0, 1), (white, 2)]);
        let clean = f.clean(encode(&edge, 0));
        assert_eq!(shape(&clean), vec![(0, 20), (white, 20), (0, 6)]);
    }

    #[test]
    fn a_line_of_only_noise_is_kept() {
        let labels = line(&[(1, 2), (0, 1), (2, 2)]);
        let clean = RunFilter::new(2).clean(encode(&labels, 0));
        assert_eq!(clean.len(), 3);
    }

    #[test]
    fn placard_symbols_and_lamps_are_found_as_patterns() {
        let (w, b, k) = (
            label_of(Colour::White),
            label_of(Colour::Blue),
            label_of(Colour::Black),
        );
        let f = RunFilter::new(2);
        let row = f.clean(encode(
            &line(&[(0, 20), (w, 8), (b, 12), (w, 8), (0, 20)]),
            0,
        ));
        let m: Vec<_> = f.row_patterns(&row).collect();
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].kind, PatternKind::PlacardSymbol);
        assert_eq!(row[m[0].key].label, b);
        // A blurred edge between the board and the symbol is part of the pattern; a wide gap
        // is not.
        for (gap, found) in [(4, true), (8, true), (9, false), (20, false)] {
            let row = f.clean(encode(
                &line(&[(0, 20), (w, 8), (0, gap), (b, 12), (0, 3), (w, 8), (0, 20)]),
                0,
            ));
            let m: Vec<_> = f.row_patterns(&row).collect();
            assert_eq!(m.len(), usize::from(found), "gap {gap}: {row:?}");
            if found {
                assert_eq!(row[m[0].key].label, b);
                assert_eq!((m[0].first, m[0].end), (1, 6));
            }
        }
        let col = f.clean(encode(
            &line(&[(0, 20), (label_of(Colour::Green), 10), (k, 30), (0, 9)]),
            0,
        ));
        let m: Vec<_> = f.column_patterns(&col).collect();
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].kind, PatternKind::LampOnPost);
        // A white run alone, or red next to white, is no pattern.
        let plain = f.clean(encode(
            &line(&[(0, 20), (w, 8), (label_of(Colour::Red), 8), (0, 9)]),
            0,
        ));
        assert_eq!(f.row_patterns(&plain).count(), 0);
    }

    /// `X[a-z]+X` read directly: a long run, one or more short runs, a long run of its label.
    fn same_sides_by_hand(runs: &[Run], noise_len: u32) -> Option<(usize, usize)> {
        let long = |r: &Run| r.len > noise_len;
        (0..runs.len()).find_map(|i| {
            if !long(&runs[i]) {
                return None;
            }
            let j = (i + 1..runs.len())
                .find(|&k| long(&runs[k]))
                .unwrap_or(runs.len());
            (j > i + 1 && j < runs.len() && runs[j].label == runs[i].label).then_some((i, j + 1))
        })
    }

    proptest::proptest! {
        #[test]
        fn the_automaton_finds_what_the_pattern_says(
            spec in proptest::collection::vec((0u8..=7, 1u32..=5), 0..24),
        ) {
            let runs: Vec<Run> = spec
                .iter()
                .scan(0, |at, &(label, len)| {
                    let r = Run { label, start: *at, len };
                    *at += len;
                    Some(r)
                })
                .collect();
            let f = RunFilter::new(2);
            proptest::prop_assert_eq!(
                f.same_sides.find(&runs, f.noise_len),
                same_sides_by_hand(&runs, f.noise_len)
            );
        }
    }
}
