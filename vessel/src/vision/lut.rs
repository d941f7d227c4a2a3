//! Colour classification by look-up table (paper §2.5.3), seeded from one or two operator hints
//! and extended automatically from the pixels inside detected shapes.
//!
//! A pixel's colour is converted to YUV (BT.601, full range, integer arithmetic) and each
//! channel quantised to 6 bits; the 18-bit index addresses a 256 KiB table of 8-bit labels:
//! 0 is "nothing of interest", `1 + i` is [`Colour::ALL`]`[i]`. Classifying a pixel is four
//! table reads: three 2 KiB tables, one per RGB channel, give its cell with the YUV arithmetic
//! folded in, and the fourth its label.
//!
//! A hint (a box around an object, or one pixel on it) labels every cell its pixels fall in, and
//! the cells next to those (one step in each of Y, U, V; in Y only for white and black, whose
//! neighbours in chroma are the sky and the water). White is widened four steps down in Y and
//! all the way up: a board's brightness follows the way it faces the sun, and a board turned
//! further towards it than the hint's is brighter at the same chroma until the sensor clips.
//!
//! Learning (§2.5.3) closes the loop with the shape detectors, in both directions. Each cell
//! keeps two counts: pixels seen inside fitted shapes (and in hints), and pixels seen in a band
//! just outside them, where only background can be. Pixels inside a fitted shape, away from its
//! edge, label their unlabelled cell with the shape's colour when the cell is within two steps
//! in Y and one in U and V of a cell already carrying that colour and has not been seen as
//! background as often as a quarter of its object sightings; a labelled cell seen outside
//! shapes twelve times, and four times as often as inside them, loses its label. So the
//! labelled region follows a colour as the light drifts (one small step per frame), gives back
//! the cells a widened hint took from the sky and the glare (a white board is as bright as
//! both), and a colour far from anything labelled (the water behind a mis-fit) is never taken;
//! cells of another colour are never relabelled. The counts halve every 200 learning steps, so
//! the table follows the light rather than its history.

use image::RgbImage;
use shared::messages::Colour;

/// Bits kept per YUV channel.
const BITS: u32 = 6;
const SIDE: usize = 1 << BITS;
const CELLS: usize = SIDE * SIDE * SIDE;

/// The label of a cell: 0 for nothing, else 1 + the index in [`Colour::ALL`].
pub type Label = u8;

/// The label of a colour.
pub fn label_of(colour: Colour) -> Label {
    Colour::ALL
        .iter()
        .position(|c| *c == colour)
        .map_or(0, |i| i as u8 + 1)
}

/// The colour of a label, `None` for 0 or an unknown label.
pub fn colour_of(label: Label) -> Option<Colour> {
    (label as usize)
        .checked_sub(1)
        .and_then(|i| Colour::ALL.get(i).copied())
}

/// YUV (BT.601 full range) of an RGB pixel, each 0-255.
pub fn yuv(rgb: [u8; 3]) -> [u8; 3] {
    let (r, g, b) = (i32::from(rgb[0]), i32::from(rgb[1]), i32::from(rgb[2]));
    let y = (77 * r + 150 * g + 29 * b + 128) >> 8;
    let u = ((-43 * r - 85 * g + 128 * b + 128) >> 8) + 128;
    let v = ((128 * r - 107 * g - 21 * b + 128) >> 8) + 128;
    [
        y.clamp(0, 255) as u8,
        u.clamp(0, 255) as u8,
        v.clamp(0, 255) as u8,
    ]
}

/// Bits of each of Y, U and V's field in a packed channel term.
const FIELD: u32 = 21;

/// Each of Y, U and V before its final shift, as the sum of one term per RGB channel, packed
/// into three [`FIELD`]-bit fields of a `u64` so one addition adds all three. Every term is
/// made non-negative (the U and V biases moved into the terms that would go below zero), so no
/// field borrows from the next: Y = 77r + 150g + 29b + 128, U = 43(255 - r) + 85(255 - g) +
/// 128b + 256, V = 128r + 107(255 - g) + 21(255 - b) + 256, which are [`yuv`]'s sums plus 32768
/// (its `+ 128` after the shift, moved before it) and so lie in 0..=65536.
const fn channel_terms(channel: usize) -> [u64; 256] {
    let mut terms = [0u64; 256];
    let mut x = 0;
    while x < 256 {
        let c = x as u64;
        let (y, u, v) = match channel {
            0 => (77 * c + 128, 43 * (255 - c) + 256, 128 * c + 256),
            1 => (150 * c, 85 * (255 - c), 107 * (255 - c)),
            _ => (29 * c, 128 * c, 21 * (255 - c)),
        };
        terms[x] = y | (u << FIELD) | (v << (2 * FIELD));
        x += 1;
    }
    terms
}
static TERMS: [[u64; 256]; 3] = [channel_terms(0), channel_terms(1), channel_terms(2)];

/// The cell of a pixel: [`yuv`] quantised to [`BITS`] per channel, by three table reads and
/// two additions. Every pixel is classified through here: it takes 14 instructions where the
/// arithmetic took 38 (callgrind, over the bench's frames). Equal to [`yuv`] shifted right by
/// `8 - BITS` per channel, for every colour (tested exhaustively).
#[inline]
fn cell_of(rgb: [u8; 3]) -> usize {
    let sum = TERMS[0][usize::from(rgb[0])]
        + TERMS[1][usize::from(rgb[1])]
        + TERMS[2][usize::from(rgb[2])];
    // The field's value shifted down by 8 (to 0-255) and 8 - BITS more; U and V reach 256
    // before the shift (the clamp in `yuv`), so their 6-bit cell is clamped to the top.
    let s = 8 + 8 - BITS;
    let top = SIDE as u64 - 1;
    let y = (sum >> s) & top;
    let u = ((sum >> (FIELD + s)) & (2 * SIDE as u64 - 1)).min(top);
    let v = ((sum >> (2 * FIELD + s)) & (2 * SIDE as u64 - 1)).min(top);
    ((y << (2 * BITS)) | (u << BITS) | v) as usize
}

fn cell_coords(cell: usize) -> [i32; 3] {
    [
        (cell >> (2 * BITS)) as i32,
        ((cell >> BITS) & (SIDE - 1)) as i32,
        (cell & (SIDE - 1)) as i32,
    ]
}

fn cell_at(c: [i32; 3]) -> Option<usize> {
    c.iter()
        .all(|v| (0..SIDE as i32).contains(v))
        .then(|| ((c[0] as usize) << (2 * BITS)) | ((c[1] as usize) << BITS) | c[2] as usize)
}

/// An operator's hint: where in an image an object of a colour is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hint {
    /// Every pixel in the box (u0, v0, u1, v1), inclusive, is the colour.
    Box(u32, u32, u32, u32),
    /// This pixel is the colour; so is the region around it that shades smoothly from it (a
    /// flood fill that stops at edges).
    Pixel(u32, u32),
}

/// The look-up table, with the evidence it learns from.
#[derive(Clone)]
pub struct ColourLut {
    /// A fixed-size array, so that [`Self::classify`]'s masked index needs no bounds check.
    labels: Box<[Label; CELLS]>,
    /// Per cell: pixels seen inside fitted shapes (and in hints), aged.
    object: Vec<u16>,
    /// Per cell: pixels seen just outside fitted shapes, where only background can be, aged.
    background: Vec<u16>,
    /// Learning steps since the evidence last aged.
    since_aged: u32,
}

/// What one learning step changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Learned {
    /// Cells that took the shape's colour.
    pub added: usize,
    /// Cells that lost their label to the background.
    pub removed: usize,
}

impl std::fmt::Debug for ColourLut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColourLut")
            .field("labelled_cells", &self.labelled_cells())
            .finish()
    }
}

impl Default for ColourLut {
    fn default() -> Self {
        Self::new()
    }
}

impl ColourLut {
    /// How far (cells) extension reaches from a labelled cell in Y: light changes brightness
    /// most.
    pub const EXTEND_REACH: i32 = 2;
    /// How far (cells) extension reaches in U and V.
    pub const EXTEND_REACH_CHROMA: i32 = 1;

    /// How much more often a cell must be seen as one thing than the other for it to count.
    pub const ODDS: u32 = 4;
    /// Sightings outside shapes before a labelled cell can be forgotten.
    pub const FORGET_AFTER: u32 = 12;
    /// Learning steps over which evidence halves.
    pub const HALF_LIFE: u32 = 200;

    /// An empty table: nothing is of interest.
    pub fn new() -> Self {
        Self {
            labels: vec![0; CELLS]
                .into_boxed_slice()
                .try_into()
                .expect("CELLS labels"),
            object: vec![0; CELLS],
            background: vec![0; CELLS],
            since_aged: 0,
        }
    }

    /// The label of a pixel.
    #[inline]
    pub fn classify(&self, rgb: [u8; 3]) -> Label {
        // Every cell is below CELLS (tested exhaustively): the mask only tells the compiler so.
        self.labels[cell_of(rgb) & (CELLS - 1)]
    }

    /// How many cells carry a label.
    pub fn labelled_cells(&self) -> usize {
        self.labels.iter().filter(|l| **l != 0).count()
    }

    /// Of the cells within `radius` cells of `yuv`'s (in each of Y, U and V) that carry one of
    /// `labels`, the label of the nearest (Euclidean, in cells).
    pub fn nearest_of(&self, yuv: [u8; 3], labels: &[Label], radius: i32) -> Option<Label> {
        let s = 8 - BITS;
        let centre = yuv.map(|x| i32::from(x >> s));
        let mut best: Option<(i32, Label)> = None;
        for dy in -radius..=radius {
            for du in -radius..=radius {
                for dv in -radius..=radius {
                    let c = [centre[0] + dy, centre[1] + du, centre[2] + dv];
                    let Some(cell) = cell_at(c) else { continue };
                    let l = self.labels[cell];
                    let d = dy * dy + du * du + dv * dv;
                    if labels.contains(&l) && best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, l));
                    }
                }
            }
        }
        best.map(|(_, l)| l)
    }

    /// How many cells carry `colour`.
    pub fn cells_of(&self, colour: Colour) -> usize {
        let l = label_of(colour);
        self.labels.iter().filter(|x| **x == l).count()
    }

    /// Teach the table `colour` from a hint in `image`; returns the cells labelled. Cells
    /// already labelled with another colour keep their label.
    pub fn seed(&mut self, image: &RgbImage, hint: Hint, colour: Colour) -> usize {
        let pixels = match hint {
            Hint::Box(u0, v0, u1, v1) => {
                let mut p = Vec::new();
                for v in v0..=v1.min(image.height().saturating_sub(1)) {
                    for u in u0..=u1.min(image.width().saturating_sub(1)) {
                        p.push(image.get_pixel(u, v).0);
                    }
                }
                p
            }
            Hint::Pixel(u, v) => flood(image, u, v),
        };
        let label = label_of(colour);
        // Cells the hint's pixels fall in, but only those holding at least 0.2% of them (and
        // two): the tails of the sensor noise would reach into the neighbours' colours.
        let mut cells: Vec<usize> = pixels.into_iter().map(cell_of).collect();
        cells.sort_unstable();
        let floor = (cells.len() / 500).max(2);
        let mut seeded = Vec::new();
        for run in cells.chunk_by(|a, b| a == b) {
            if run.len() >= floor {
                seeded.push(run[0]);
                // The hint is evidence, as much as the pixels it labelled; the cells it is
                // widened to below are not seen, and the background can take them back.
                let n = u16::try_from(run.len()).unwrap_or(u16::MAX);
                self.object[run[0]] = self.object[run[0]].saturating_add(n);
            }
        }
        // Neutral colours (white, black) sit next to the sky and the water in chroma: they
        // are not widened in U and V.
        let neutral = matches!(colour, Colour::White | Colour::Black);
        let chroma = i32::from(!neutral);
        // A white board's brightness follows the way it faces the sun: widen it in Y, and
        // up to the top, since a board turned further towards the sun than the hint's is
        // brighter at the same chroma until the sensor clips.
        let luma = if colour == Colour::White { 4 } else { 3 };
        let mut count = 0;
        for &c in &seeded {
            let [y, u, v] = cell_coords(c);
            let top = if colour == Colour::White {
                SIDE as i32 - 1 - y
            } else {
                luma
            };
            for dy in -luma..=top {
                for du in -chroma..=chroma {
                    for dv in -chroma..=chroma {
                        if let Some(n) = cell_at([y + dy, u + du, v + dv])
                            && self.labels[n] == 0
                        {
                            self.labels[n] = label;
                            count += 1;
                        }
                    }
                }
            }
        }
        count
    }

    /// Extend `colour` from pixels known (by a fitted shape) to be that colour, with no
    /// background seen: [`Self::learn`] with nothing outside. Returns the cells added.
    pub fn extend(&mut self, pixels: impl IntoIterator<Item = [u8; 3]>, colour: Colour) -> usize {
        let inside: Vec<[u8; 3]> = pixels.into_iter().collect();
        self.learn(&inside, colour, &[]).added
    }

    /// One learning step from a fitted shape of `colour`: `inside` are pixels within it, away
    /// from its edge; `outside` pixels of a band just beyond its edge, where only background
    /// can be. Every pixel adds to its cell's evidence; then
    ///
    /// - an unlabelled cell seen inside, within [`Self::EXTEND_REACH`] of a `colour` cell,
    ///   takes `colour` unless its background evidence is at least 1/[`Self::ODDS`] of its
    ///   object evidence;
    /// - a labelled cell seen outside at least [`Self::FORGET_AFTER`] times, and
    ///   [`Self::ODDS`] times more often than inside shapes and hints, loses its label.
    ///
    /// Cells of another colour are never relabelled. Evidence halves every
    /// [`Self::HALF_LIFE`] steps, so the table follows the light rather than its history.
    pub fn learn(&mut self, inside: &[[u8; 3]], colour: Colour, outside: &[[u8; 3]]) -> Learned {
        let label = label_of(colour);
        let mut out = Learned::default();
        for &rgb in outside {
            let c = cell_of(rgb);
            self.background[c] = self.background[c].saturating_add(1);
            let (b, o) = (u32::from(self.background[c]), u32::from(self.object[c]));
            if self.labels[c] != 0 && b >= Self::FORGET_AFTER && b >= Self::ODDS * o {
                self.labels[c] = 0;
                out.removed += 1;
            }
        }
        for &rgb in inside {
            let c = cell_of(rgb);
            self.object[c] = self.object[c].saturating_add(1);
            if self.labels[c] != 0 {
                continue;
            }
            let (b, o) = (u32::from(self.background[c]), u32::from(self.object[c]));
            if Self::ODDS * b < o && self.near(c, label) {
                self.labels[c] = label;
                out.added += 1;
            }
        }
        self.since_aged += 1;
        if self.since_aged >= Self::HALF_LIFE {
            self.since_aged = 0;
            for e in self.object.iter_mut().chain(self.background.iter_mut()) {
                *e /= 2;
            }
        }
        out
    }

    /// Whether a cell within extension reach of `c` carries `label`.
    fn near(&self, c: usize, label: Label) -> bool {
        let [y, u, v] = cell_coords(c);
        let (ry, rc) = (Self::EXTEND_REACH, Self::EXTEND_REACH_CHROMA);
        (-ry..=ry).any(|dy| {
            (-rc..=rc).any(|du| {
                (-rc..=rc).any(|dv| {
                    cell_at([y + dy, u + du, v + dv]).is_some_and(|n| self.labels[n] == label)
                })
            })
        })
    }
}

/// The pixels 4-connected to (u, v) through neighbours of similar colour (a step of at most
/// 12 in Y and 6 in U and V, so a shading gradient is followed and an edge is not), whose
/// chroma stays within 24 of the hint's, at most 4096.
fn flood(image: &RgbImage, u: u32, v: u32) -> Vec<[u8; 3]> {
    let (w, h) = image.dimensions();
    if u >= w || v >= h {
        return Vec::new();
    }
    let seed = yuv(image.get_pixel(u, v).0);
    let diff = |a: [u8; 3], b: [u8; 3], k: usize| (i32::from(a[k]) - i32::from(b[k])).abs();
    let mut seen = vec![false; (w * h) as usize];
    let mut stack = vec![(u, v)];
    let mut out = Vec::new();
    seen[(v * w + u) as usize] = true;
    while let Some((x, y)) = stack.pop() {
        let p = image.get_pixel(x, y).0;
        let here = yuv(p);
        out.push(p);
        if out.len() >= 4096 {
            break;
        }
        let neighbours = [
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y.wrapping_sub(1)),
            (x, y + 1),
        ];
        for (nx, ny) in neighbours {
            if nx < w && ny < h && !seen[(ny * w + nx) as usize] {
                let q = yuv(image.get_pixel(nx, ny).0);
                let step = diff(q, here, 0) <= 12 && diff(q, here, 1) <= 6 && diff(q, here, 2) <= 6;
                let near_seed = diff(q, seed, 1) <= 24 && diff(q, seed, 2) <= 24;
                if step && near_seed {
                    seen[(ny * w + nx) as usize] = true;
                    stack.push((nx, ny));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuv_matches_bt601_at_known_colours() {
        assert_eq!(yuv([0, 0, 0]), [0, 128, 128]);
        assert_eq!(yuv([255, 255, 255]), [255, 128, 128]);
        // Pure red: Y = 0.299·255 = 76, U = 128 − 0.169·255 = 85, V = 128 + 0.5·255 = 255.
        let [y, u, v] = yuv([255, 0, 0]);
        assert!((i32::from(y) - 76).abs() <= 1 && (i32::from(u) - 85).abs() <= 1 && v == 255);
        let [y, u, v] = yuv([0, 0, 255]);
        assert!((i32::from(y) - 29).abs() <= 1 && u == 255 && (i32::from(v) - 107).abs() <= 1);
    }

    /// The cell of a pixel from its YUV: what [`cell_of`] finds with tables.
    fn cell_of_yuv([y, u, v]: [u8; 3]) -> usize {
        let s = 8 - BITS;
        (usize::from(y >> s) << (2 * BITS)) | (usize::from(u >> s) << BITS) | usize::from(v >> s)
    }

    #[test]
    fn the_table_driven_cell_is_the_quantised_yuv_of_every_colour() {
        for r in 0..=255u8 {
            for g in 0..=255u8 {
                for b in 0..=255u8 {
                    let rgb = [r, g, b];
                    assert_eq!(cell_of(rgb), cell_of_yuv(yuv(rgb)), "{rgb:?}");
                }
            }
        }
    }

    #[test]
    fn labels_round_trip_through_colours() {
        for c in Colour::ALL {
            assert_eq!(colour_of(label_of(c)), Some(c));
        }
        assert_eq!(colour_of(0), None);
        assert_eq!(colour_of(200), None);
    }

    #[test]
    fn a_box_hint_teaches_its_colour_and_extension_follows_a_drift() {
        let mut img = RgbImage::new(40, 20);
        for (x, _, p) in img.enumerate_pixels_mut() {
            *p = if x < 20 {
                image::Rgb([170, 30, 25])
            } else {
                image::Rgb([40, 80, 90])
            };
        }
        let mut lut = ColourLut::new();
        assert!(lut.seed(&img, Hint::Box(2, 2, 10, 10), Colour::Red) > 0);
        assert_eq!(lut.classify([170, 30, 25]), label_of(Colour::Red));
        assert_eq!(lut.classify([40, 80, 90]), 0, "water is not red");
        // A darker red (dusk) is outside the seeded cells...
        let dusk = [120, 20, 12];
        assert_eq!(lut.classify(dusk), 0);
        // ...and is reached in small steps, as the light drifts, by extension.
        let mut shade = [170.0f64, 30.0, 25.0];
        for _ in 0..40 {
            shade = [shade[0] - 1.25, shade[1] - 0.25, shade[2] - 0.33];
            let px = shade.map(|c| c.round() as u8);
            lut.extend([px], Colour::Red);
        }
        assert_eq!(lut.classify(dusk), label_of(Colour::Red));
        // A colour far from any red cell is never taken by red.
        assert_eq!(lut.extend([[40, 80, 90]], Colour::Red), 0);
        assert_eq!(lut.classify([40, 80, 90]), 0);
    }

    #[test]
    fn background_evidence_takes_back_a_widened_cell_but_not_what_the_hint_saw() {
        let board = [200u8, 200, 200];
        let img = RgbImage::from_pixel(20, 20, image::Rgb(board));
        let mut lut = ColourLut::new();
        lut.seed(&img, Hint::Box(0, 0, 19, 19), Colour::White);
        let white = label_of(Colour::White);
        // Brighter glare of the board's chroma is white by the widening, not by sight.
        let glare = [236u8, 236, 236];
        assert_eq!(lut.classify(glare), white);
        assert_ne!(cell_of(glare), cell_of(board));
        // Seen just outside shapes: not forgotten before FORGET_AFTER sightings...
        for _ in 0..ColourLut::FORGET_AFTER - 1 {
            assert_eq!(lut.learn(&[], Colour::White, &[glare]).removed, 0);
        }
        assert_eq!(lut.classify(glare), white);
        // ...then it is background.
        assert_eq!(lut.learn(&[], Colour::White, &[glare]).removed, 1);
        assert_eq!(lut.classify(glare), 0);
        // The hint's own cell, seen 400 times in the hint, needs four times that outside.
        for _ in 0..100 {
            lut.learn(&[], Colour::White, &[board]);
        }
        assert_eq!(lut.classify(board), white);
        // A forgotten cell is not taken back by a pixel inside a shape while the background
        // evidence outweighs it, and is when the shape evidence grows.
        for _ in 0..2 {
            assert_eq!(lut.learn(&[glare], Colour::White, &[]).added, 0);
        }
        let mut added = 0;
        for _ in 0..60 {
            added += lut.learn(&[glare], Colour::White, &[]).added;
        }
        assert_eq!(added, 1);
        assert_eq!(lut.classify(glare), white);
    }

    #[test]
    fn evidence_halves_so_old_light_is_forgotten() {
        let img = RgbImage::from_pixel(4, 4, image::Rgb([20u8, 120, 40]));
        let mut lut = ColourLut::new();
        lut.seed(&img, Hint::Box(0, 0, 3, 3), Colour::Green);
        let c = cell_of([20, 120, 40]);
        let seen = lut.object[c];
        for _ in 0..ColourLut::HALF_LIFE {
            lut.learn(&[], Colour::Green, &[]);
        }
        assert_eq!(lut.object[c], seen / 2);
    }

    #[test]
    fn a_pixel_hint_floods_its_object_only() {
        let mut img = RgbImage::from_pixel(30, 30, image::Rgb([40, 80, 90]));
        for y in 10..20 {
            for x in 10..20 {
                img.put_pixel(x, y, image::Rgb([20, 120, 40]));
            }
        }
        let mut lut = ColourLut::new();
        lut.seed(&img, Hint::Pixel(15, 15), Colour::Green);
        assert_eq!(lut.classify([20, 120, 40]), label_of(Colour::Green));
        assert_eq!(lut.classify([40, 80, 90]), 0);
    }
}
