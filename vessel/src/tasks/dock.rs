//! Identify symbols and dock (RobotX): find the bay whose placard shows the wanted symbol in
//! the wanted colour, drive in bow first, stay docked for [`DWELL_S`], back out and report
//! `$RXDOK`.
//!
//! The placard is a confirmed track of class placard with the wanted colour and symbol that
//! has at least [`MIN_HITS`] detections and more than any differently labelled track within
//! [`SAME_PLACARD_M`] of it (the cameras mislabel a placard now and then: a lone wrong label
//! must not win). The dock faces the water the bays open onto: with two or more placards
//! tracked along it, the normal of the line through them, on the vessel's side; with one, the
//! direction from it to the vessel. Any placard track of [`WALL_HITS`] detections within
//! [`WALL_SPAN_M`] of the wanted one counts for the line, whatever its label: a neighbour
//! seen twice from afar places the wall as well as one read many times. The white posts at
//! the tips of the bay's fingers, tracked as white totems, give the bay's own axis, which
//! goes first: from their midpoint with both ([`bay_axis`]), and with one, from it and the
//! normal the placards give, which only has to be right to within 22°.
//!
//! - **Look**: hold until the placard is identified. Not identified after [`LOOK_WAIT_S`], the
//!   vessel searches: with any placard tracked (whatever its label), it closes to
//!   [`SURVEY_M`] of the nearest, facing it, where the wide cameras can read the symbols
//!   (out along the wall's normal once a neighbour places the wall, on the way from the
//!   vessel before), and waits there [`SURVEY_WAIT_S`]; still not identified, it surveys
//!   the next placard track, and with none left the places a bay to either side of the last
//!   one (the wanted bay may be one the cameras have not placed at all). With nothing to
//!   survey, it turns on the spot in steps of [`SWEEP_STEP_RAD`], holding each for
//!   [`SWEEP_DWELL_S`], so the long-focus camera sweeps the horizon.
//! - **Approach**: to [`APPROACH_M`] out from the placard along the normal, facing it;
//!   replanned (at most every [`REPLAN_PERIOD_S`]) when the placard moves by
//!   [`REPLAN_SHIFT_M`] or the normal turns by [`REPLAN_TURN_RAD`]. Arrived with only the one
//!   placard placing the wall and no pair of posts, the vessel holds there up to [`ALIGN_WAIT_S`] for the
//!   cameras to place a neighbour (the normal towards where it came from can be 15° off the
//!   wall's, enough to put the hull on a finger): it turns to face the place a bay
//!   ([`BAY_PITCH_M`]) to one side, then to the other, bringing it into the long-focus
//!   camera (from 10 m out a neighbour is 27° off the bow, between the long-focus camera's
//!   field and the bow cameras' edge), and squares up again before it goes in.
//! - **Enter**: bow first to [`DOCKED_M`] out (the bow 0.75 m off the placard), with the
//!   obstacle planner off: the bay's fingers are closer than its open-water margin. In, it
//!   moves on straight ahead (up to [`MAX_SETTLES`] times) while the docked point the
//!   placard's firmer track gives is more than [`SETTLE_M`] ahead along the hull.
//! - **Docked**: hold for [`DWELL_S`], report, then **leave** astern straight back along the
//!   hull's axis as far as the approach point is out, keeping the heading (no room to turn),
//!   and hold there.
//!
//! Pure: the caller passes the time, the pose and the tracks.

use shared::messages::{Colour, NorthEast, ObjectClass, Symbol};
use shared::mission::LocalWaypoint;

use super::objects::TrackedObject;
use crate::guidance::trajectory::Pose2;

/// Detections the wanted placard's track needs.
pub const MIN_HITS: u32 = 5;
/// Tracks this close are one placard under different labels, m.
pub const SAME_PLACARD_M: f64 = 1.5;
/// Where the vessel lines up, m out from the placard.
pub const APPROACH_M: f64 = 10.0;
/// Where the hull's centre stops inside the bay, m out from the placard: the hull is 4.9 m
/// long, so the bow is 0.75 m off the wall and the stern 0.35 m inside 6 m fingers (at 3.5 m
/// the stern sat on the fingers' line and a few centimetres of tracking error left it out).
pub const DOCKED_M: f64 = 3.2;
/// In the bay, the vessel moves on when the docked point the placard's track now gives is
/// more than this far ahead, m: the track was placed from afar (ranged 2-3% short or long
/// at 20 m), and on seeds 5 and 8 with rendered cameras it firmed up 0.45-1.1 m deeper once
/// the vessel was in: the stern stayed out past the fingers' tips.
pub const SETTLE_M: f64 = 0.2;
/// At most this many times.
pub const MAX_SETTLES: u32 = 2;
/// How long the vessel stays docked, s.
pub const DWELL_S: f64 = 10.0;
/// The approach is replanned when the placard moves this far, m ...
pub const REPLAN_SHIFT_M: f64 = 0.4;
/// ... or the normal turns this much, rad ...
pub const REPLAN_TURN_RAD: f64 = 0.05;
/// ... but not more often than this, s: each plan starts from rest, and from 40 m the normal
/// through two placards 5 m apart wavers by more than the threshold from frame to frame (the
/// vessel replanned every step and never left the start).
pub const REPLAN_PERIOD_S: f64 = 4.0;

/// Detections a placard track needs to place the wall (any label).
pub const WALL_HITS: u32 = 2;
/// How far along the wall from the wanted placard a track places it, m (two bays of 5 m,
/// and a margin; a placard track farther off is of something else).
pub const WALL_SPAN_M: f64 = 11.0;
/// How far from the line through the wall's placards a track may lie and count, m (the
/// tracks' scatter is a few tenths; a board of the next bay is 5 m along, not off the line).
pub const WALL_LINE_M: f64 = 0.8;
/// How long the vessel holds at the approach point for a second placard, s.
pub const ALIGN_WAIT_S: f64 = 12.0;

/// The posts at the tips of the fingers either side of a bay (white totems) are this far
/// from its placard, m: half a bay across and a finger's length out, 2.5 m and 6 m in the
/// RobotX dock, 6.5 m; the next bay's are 9.6 m off.
pub const FLANK_M: std::ops::Range<f64> = 5.0..8.0;
/// Two posts flank one bay if they are this far apart, m (a bay is 5 m wide) ...
pub const FLANK_PAIR_M: std::ops::Range<f64> = 3.5..6.5;
/// ... and the line between them is square to the placard's bearing to their midpoint
/// within this, rad.
pub const FLANK_SQUARE_RAD: f64 = 0.26;

/// How long the vessel looks from where it is before it searches, s.
pub const LOOK_WAIT_S: f64 = 5.0;
/// How far from a placard it cannot yet read the search takes it, m: the wide cameras find
/// placards inside about 10-20 m, the long-focus camera (40° wide) inside about 20-28 m.
pub const SURVEY_M: f64 = 12.0;
/// The survey point is re-planned when the placard it was planned for moves this far, m.
pub const SURVEY_REPLAN_M: f64 = 2.0;
/// How long the vessel waits at a survey point for the placard to be read, s.
pub const SURVEY_WAIT_S: f64 = 8.0;
/// How far apart the dock's placards are, m (one bay): where the survey looks for the bays
/// either side of a placard with no neighbour tracked.
pub const BAY_PITCH_M: f64 = 5.0;
/// Each turn of the sweep, rad: under the long-focus camera's 40°.
pub const SWEEP_STEP_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// How long the sweep holds each heading, s (the cameras take turns, so the long-focus one
/// sees a few frames).
pub const SWEEP_DWELL_S: f64 = 4.0;

/// Where the task is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DockPhase {
    /// Identifying the placard.
    Look,
    /// Lining up in front of the bay.
    Approach,
    /// Driving in.
    Enter,
    /// In the bay since this time, s.
    Docked(f64),
    /// Backing out.
    Leave,
    /// Out, reported.
    Done,
}

/// What the behaviour wants done.
#[derive(Debug, Clone, PartialEq)]
pub enum DockStep {
    /// Carry on.
    Keep,
    /// Go from here through these points (bow first) and hold the last.
    Go(Vec<LocalWaypoint>),
    /// Move straight to this point keeping the heading, and hold.
    Astern(NorthEast),
    /// Docked long enough: report (sent once; the vessel then leaves).
    Report,
}

/// A survey under way.
#[derive(Debug, Clone, Copy)]
struct Survey {
    /// The placard track's position, or the place a bay should be.
    target: NorthEast,
    /// Since when the vessel has waited at the survey point, s.
    waiting_since_s: Option<f64>,
    /// Whether a placard was tracked there.
    tracked: bool,
}

/// A placard or place surveyed without the wanted placard being read.
#[derive(Debug, Clone, Copy)]
struct Surveyed {
    /// Where.
    at: NorthEast,
    /// The way it was looked at from (rad from north, from it towards the vessel).
    from_rad: f64,
    /// Whether a placard was tracked there (the bays either side are surveyed from these).
    tracked: bool,
}

/// The task's state.
#[derive(Debug, Clone)]
pub struct DockRun {
    colour: Colour,
    symbol: Symbol,
    phase: DockPhase,
    /// The placard and the normal the approach was planned with.
    planned: Option<(NorthEast, f64)>,
    /// When the approach was last planned, s.
    planned_at_s: f64,
    /// When looking began, s.
    look_since_s: Option<f64>,
    /// The present survey: the placard or place it is for, since when the vessel has waited
    /// there (s), and whether a placard was tracked there.
    survey: Option<Survey>,
    /// The placards and places surveyed and not read.
    surveyed: Vec<Surveyed>,
    /// Since when the sweep has held its present heading, s.
    sweep_held_since_s: Option<f64>,
    /// Since when the vessel has held at the approach point for a second placard, s.
    align_since_s: Option<f64>,
    /// While it holds there: the place a neighbour would be that it has turned to look at,
    /// and on which side (+1 clockwise of the normal, -1 anticlockwise).
    looking_aside: Option<(NorthEast, f64)>,
    /// How many times the vessel has moved on in the bay ([`SETTLE_M`]).
    settles: u32,
}

fn distance(a: NorthEast, b: NorthEast) -> f64 {
    (a.north_m - b.north_m).hypot(a.east_m - b.east_m)
}

/// The bearing from `from` to `to`, rad from north.
fn bearing(from: NorthEast, to: NorthEast) -> f64 {
    (to.east_m - from.east_m).atan2(to.north_m - from.north_m)
}

fn out_from(p: NorthEast, normal_rad: f64, metres: f64) -> NorthEast {
    NorthEast {
        north_m: p.north_m + metres * normal_rad.cos(),
        east_m: p.east_m + metres * normal_rad.sin(),
    }
}

/// Go to `point` bow first and hold it, heading `yaw_rad`.
fn go_to(point: NorthEast, yaw_rad: f64) -> DockStep {
    DockStep::Go(vec![LocalWaypoint {
        north_m: point.north_m,
        east_m: point.east_m,
        yaw_rad: Some(yaw_rad),
    }])
}

/// The wanted placard among `objects`, if identified: its position.
pub fn identify<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject> + Clone,
    colour: Colour,
    symbol: Symbol,
) -> Option<NorthEast> {
    let placards: Vec<&TrackedObject> = objects
        .into_iter()
        .filter(|o| o.class == ObjectClass::Placard && o.confirmed())
        .collect();
    placards
        .iter()
        .filter(|o| o.colour == colour && o.symbol == Some(symbol) && o.hits >= MIN_HITS)
        .filter(|o| {
            placards.iter().all(|other| {
                (other.colour == colour && other.symbol == Some(symbol))
                    || distance(other.position, o.position) > SAME_PLACARD_M
                    || other.hits < o.hits
            })
        })
        .max_by_key(|o| o.hits)
        .map(|o| o.position)
}

/// The placards along the wall at `placard`: of the tracks of [`WALL_HITS`] or more within
/// [`WALL_SPAN_M`] of it, whatever their label, merged within [`SAME_PLACARD_M`] (the one
/// with more hits placing each), those on the line through `placard` that most detections
/// agree on (within [`WALL_LINE_M`]), `placard` first. A stray track of two detections
/// (a misread board seen from afar, a phantom short of the dock) turned the line through all
/// of them 34° off the wall's, and the approach point put the hull onto a finger.
pub fn wall_placards<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    placard: NorthEast,
) -> Vec<NorthEast> {
    let others = distinct_tracks(objects, placard, |o| {
        o.class == ObjectClass::Placard
            && o.hits >= WALL_HITS
            && distance(o.position, placard) <= WALL_SPAN_M
    });
    // Each line through the placard and one of the others, scored by the detections of the
    // tracks near it; the first (most seen) wins ties.
    let near = |through: NorthEast, p: NorthEast| {
        let along = bearing(placard, through);
        let (dn, de) = (p.north_m - placard.north_m, p.east_m - placard.east_m);
        (de * along.cos() - dn * along.sin()).abs() <= WALL_LINE_M
    };
    // (max_by_key keeps the last of equals, so the candidates go in reverse.)
    let best = others.iter().rev().map(|(q, _)| *q).max_by_key(|q| {
        others
            .iter()
            .filter(|(p, _)| near(*q, *p))
            .map(|(_, hits)| hits)
            .sum::<u32>()
    });
    let mut points = vec![placard];
    if let Some(q) = best {
        points.extend(others.iter().map(|(p, _)| *p).filter(|p| near(q, *p)));
    }
    points
}

/// The direction the dock faces at `placard`, rad from north, on the side of `vessel`: the
/// normal of the least-squares line through the placards along the wall
/// ([`wall_placards`]), or the bearing from the placard to the vessel with only one.
pub fn dock_normal<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    placard: NorthEast,
    vessel: NorthEast,
) -> f64 {
    wall_normal(&wall_placards(objects, placard), placard, vessel)
}

/// [`dock_normal`] from the placards along the wall, `points` ([`wall_placards`]).
fn wall_normal(points: &[NorthEast], placard: NorthEast, vessel: NorthEast) -> f64 {
    let to_vessel = bearing(placard, vessel);
    if points.len() < 2 {
        return to_vessel;
    }
    // The line's direction: the principal axis of the points.
    let n = points.len() as f64;
    let (mn, me) = (
        points.iter().map(|p| p.north_m).sum::<f64>() / n,
        points.iter().map(|p| p.east_m).sum::<f64>() / n,
    );
    let (mut snn, mut see, mut sne) = (0.0, 0.0, 0.0);
    for p in points {
        let (a, b) = (p.north_m - mn, p.east_m - me);
        snn += a * a;
        see += b * b;
        sne += a * b;
    }
    let along = 0.5 * (2.0 * sne).atan2(snn - see);
    // Of the two normals, the one on the vessel's side.
    let normal = along + std::f64::consts::FRAC_PI_2;
    if crate::kinematics::wrap_angle(normal - to_vessel).abs() <= std::f64::consts::FRAC_PI_2 {
        crate::kinematics::wrap_angle(normal)
    } else {
        crate::kinematics::wrap_angle(normal + std::f64::consts::PI)
    }
}

/// The tracks `keep` passes, most seen first, each farther than [`SAME_PLACARD_M`] from
/// `placard` and from every one before it (a track split in two counts once): positions and
/// hits.
fn distinct_tracks<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    placard: NorthEast,
    keep: impl Fn(&TrackedObject) -> bool,
) -> Vec<(NorthEast, u32)> {
    let mut tracks: Vec<&TrackedObject> = objects.into_iter().filter(|o| keep(o)).collect();
    tracks.sort_by_key(|o| std::cmp::Reverse(o.hits));
    let mut kept: Vec<(NorthEast, u32)> = Vec::new();
    for o in tracks {
        if distance(placard, o.position) > SAME_PLACARD_M
            && kept
                .iter()
                .all(|(p, _)| distance(*p, o.position) > SAME_PLACARD_M)
        {
            kept.push((o.position, o.hits));
        }
    }
    kept
}

/// The white post tracks of [`WALL_HITS`] or more that flank the bay at `placard`
/// ([`FLANK_M`] from it), most seen first, merged within [`SAME_PLACARD_M`].
fn flanking_posts<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    placard: NorthEast,
) -> Vec<NorthEast> {
    distinct_tracks(objects, placard, |o| {
        o.class == ObjectClass::Totem
            && o.colour == Colour::White
            && o.hits >= WALL_HITS
            && FLANK_M.contains(&distance(o.position, placard))
    })
    .into_iter()
    .map(|(p, _)| p)
    .collect()
}

/// The bay's axis at `placard` from the posts at its fingers' tips ([`flanking_posts`]), rad
/// from north, out of the bay: with a pair of them [`FLANK_PAIR_M`] apart and square to it,
/// the bearing from the placard to their midpoint; with one, the bearing to it turned by the
/// angle half a bay subtends there, to whichever side lies nearer `guess` (the normal the
/// placards give, right to within that angle). `None` without a post; the flag says whether
/// a pair gave it.
fn bay_axis(posts: &[NorthEast], placard: NorthEast, guess: f64) -> Option<(f64, bool)> {
    let wrap = crate::kinematics::wrap_angle;
    for (i, a) in posts.iter().enumerate() {
        for b in &posts[i + 1..] {
            let mid = NorthEast {
                north_m: (a.north_m + b.north_m) / 2.0,
                east_m: (a.east_m + b.east_m) / 2.0,
            };
            let axis = bearing(placard, mid);
            let across = wrap(bearing(*a, *b) - axis);
            if FLANK_PAIR_M.contains(&distance(*a, *b))
                && (across.abs() - std::f64::consts::FRAC_PI_2).abs() <= FLANK_SQUARE_RAD
            {
                return Some((axis, true));
            }
        }
    }
    let post = *posts.first()?;
    let off = (BAY_PITCH_M / 2.0 / distance(placard, post))
        .min(1.0)
        .asin();
    let to_post = bearing(placard, post);
    [to_post + off, to_post - off]
        .into_iter()
        .map(wrap)
        .min_by(|x, y| wrap(x - guess).abs().total_cmp(&wrap(y - guess).abs()))
        .map(|axis| (axis, false))
}

/// Where a placard track at `target` is surveyed from (rad from north, from it): out along
/// the wall's normal when a neighbour places the wall ([`wall_placards`]); with none, `None`
/// (on the way from the vessel). A point on the line from the vessel after an oblique
/// approach stands a few metres off the fingers' tips, and the turn there touched one.
fn placard_survey_from<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    target: NorthEast,
    position: NorthEast,
) -> Option<f64> {
    let wall = wall_placards(objects, target);
    (wall.len() >= 2).then(|| wall_normal(&wall, target, position))
}

impl DockRun {
    /// Dock at the bay marked by `symbol` in `colour`.
    pub fn new(colour: Colour, symbol: Symbol) -> Self {
        Self {
            colour,
            symbol,
            phase: DockPhase::Look,
            planned: None,
            planned_at_s: f64::NEG_INFINITY,
            look_since_s: None,
            survey: None,
            surveyed: Vec::new(),
            sweep_held_since_s: None,
            align_since_s: None,
            looking_aside: None,
            settles: 0,
        }
    }

    /// The search while the placard is not identified (see the module's Look).
    fn search<'a>(
        &mut self,
        time_s: f64,
        here: Pose2,
        plan_finished: bool,
        objects: impl IntoIterator<Item = &'a TrackedObject>,
    ) -> DockStep {
        let objects: Vec<&TrackedObject> = objects.into_iter().collect();
        let since = *self.look_since_s.get_or_insert(time_s);
        if self.phase != DockPhase::Look || time_s - since < LOOK_WAIT_S {
            return DockStep::Keep;
        }
        let position = here.north_east();
        let placards: Vec<NorthEast> = objects
            .iter()
            .filter(|o| o.class == ObjectClass::Placard && o.confirmed())
            .map(|o| o.position)
            .collect();
        // The present survey: follow its placard's track while it moves; once there, wait.
        if let Some(survey) = self.survey {
            let moved_to = placards
                .iter()
                .copied()
                .filter(|p| distance(*p, survey.target) <= SURVEY_REPLAN_M)
                .min_by(|a, b| distance(*a, survey.target).total_cmp(&distance(*b, survey.target)));
            if survey.waiting_since_s.is_none() {
                if let Some(p) = moved_to
                    && survey.tracked
                    && distance(p, survey.target) > SURVEY_REPLAN_M / 2.0
                {
                    let from = placard_survey_from(objects.iter().copied(), p, position);
                    return self.survey_at(p, position, from, true);
                }
                if !plan_finished {
                    return DockStep::Keep;
                }
            }
            let since = *self
                .survey
                .as_mut()
                .map(|s| s.waiting_since_s.get_or_insert(time_s))
                .expect("a survey under way");
            if time_s - since < SURVEY_WAIT_S {
                return DockStep::Keep;
            }
            let t = survey.target;
            self.surveyed.push(Surveyed {
                at: t,
                from_rad: bearing(t, position),
                tracked: survey.tracked,
            });
            self.survey = None;
        }
        let fresh = |p: &NorthEast, surveyed: &[Surveyed]| {
            surveyed.iter().all(|s| distance(s.at, *p) > SAME_PLACARD_M)
        };
        let nearest = |a: &NorthEast, b: &NorthEast| {
            distance(*a, position).total_cmp(&distance(*b, position))
        };
        // The next: the nearest placard track not yet surveyed; with none, a bay either side
        // of a placard surveyed, along the wall as it looked from where it was surveyed.
        let track = placards
            .iter()
            .copied()
            .filter(|p| fresh(p, &self.surveyed))
            .min_by(nearest);
        if let Some(target) = track {
            self.sweep_held_since_s = None;
            let from = placard_survey_from(objects.iter().copied(), target, position);
            return self.survey_at(target, position, from, true);
        }
        let beside = self
            .surveyed
            .iter()
            .filter(|s| s.tracked)
            .flat_map(|s| {
                [1.0, -1.0].map(|side| {
                    let at = out_from(
                        s.at,
                        s.from_rad + side * std::f64::consts::FRAC_PI_2,
                        BAY_PITCH_M,
                    );
                    (at, s.from_rad)
                })
            })
            .filter(|(p, _)| fresh(p, &self.surveyed))
            .min_by(|a, b| nearest(&a.0, &b.0));
        if let Some((target, from)) = beside {
            self.sweep_held_since_s = None;
            return self.survey_at(target, position, Some(from), false);
        }
        if !plan_finished {
            return DockStep::Keep;
        }
        let held = *self.sweep_held_since_s.get_or_insert(time_s);
        if time_s - held < SWEEP_DWELL_S {
            return DockStep::Keep;
        }
        self.sweep_held_since_s = None;
        go_to(
            position,
            crate::kinematics::wrap_angle(here.yaw_rad + SWEEP_STEP_RAD),
        )
    }

    /// Survey `target`, a placard track (`tracked`) or the place a bay should be: from
    /// [`SURVEY_M`] out from it towards `from_rad` (rad from north), or with `None`, on the
    /// way from `position` (or from `position`, if nearer). Facing it, either way.
    fn survey_at(
        &mut self,
        target: NorthEast,
        position: NorthEast,
        from_rad: Option<f64>,
        tracked: bool,
    ) -> DockStep {
        self.survey = Some(Survey {
            target,
            waiting_since_s: None,
            tracked,
        });
        let point = match from_rad {
            Some(from) => out_from(target, from, SURVEY_M),
            None if distance(target, position) > SURVEY_M => {
                out_from(target, bearing(target, position), SURVEY_M)
            }
            None => position,
        };
        go_to(point, bearing(point, target))
    }

    /// Where the cameras should look: while holding for a neighbour, where one would be;
    /// otherwise `None` (the wanted placard, once identified).
    pub fn looking_aside(&self) -> Option<NorthEast> {
        self.looking_aside.map(|(p, _)| p)
    }

    /// Where the task is.
    pub fn phase(&self) -> DockPhase {
        self.phase
    }

    /// What is to be reported: the colour and symbol.
    pub fn target(&self) -> (Colour, Symbol) {
        (self.colour, self.symbol)
    }

    /// Whether the obstacle planner may reroute the present plan (not inside the bay).
    pub fn route_checks(&self) -> bool {
        matches!(self.phase, DockPhase::Look | DockPhase::Approach)
    }

    /// One step at `time_s` from `here` with the tracks `objects`; `plan_finished` says the
    /// vessel has reached the end of the present plan.
    pub fn step<'a>(
        &mut self,
        time_s: f64,
        here: Pose2,
        plan_finished: bool,
        objects: impl IntoIterator<Item = &'a TrackedObject> + Clone,
    ) -> DockStep {
        let position = here.north_east();
        match self.phase {
            DockPhase::Look | DockPhase::Approach => {
                let Some(placard) = identify(objects.clone(), self.colour, self.symbol) else {
                    return self.search(time_s, here, plan_finished, objects);
                };
                let wall = wall_placards(objects.clone(), placard);
                let posts = flanking_posts(objects, placard);
                // The bay's own posts give its axis; without them the wall's line, or the
                // way the vessel came.
                let normal = wall_normal(&wall, placard, position);
                let (normal, paired) = bay_axis(&posts, placard, normal).unwrap_or((normal, false));
                let moved = self.planned.is_none_or(|(p, n)| {
                    distance(p, placard) > REPLAN_SHIFT_M
                        || crate::kinematics::wrap_angle(n - normal).abs() > REPLAN_TURN_RAD
                });
                let facing = crate::kinematics::wrap_angle(normal + std::f64::consts::PI);
                let approach = out_from(placard, normal, APPROACH_M);
                if self.phase == DockPhase::Approach && plan_finished && !moved {
                    let alone = wall.len() < 2 && !paired;
                    let since = *self.align_since_s.get_or_insert(time_s);
                    if alone && time_s - since < ALIGN_WAIT_S {
                        // Look at where a neighbour would be, one side, then the other.
                        let side = if time_s - since < ALIGN_WAIT_S / 2.0 {
                            1.0
                        } else {
                            -1.0
                        };
                        let place = out_from(
                            placard,
                            normal + side * std::f64::consts::FRAC_PI_2,
                            BAY_PITCH_M,
                        );
                        if self.looking_aside.is_none_or(|(_, s)| s != side) {
                            self.looking_aside = Some((place, side));
                            return go_to(approach, bearing(approach, place));
                        }
                        return DockStep::Keep;
                    }
                    if self.looking_aside.take().is_some() {
                        // Square to the wall again before going in.
                        return go_to(approach, facing);
                    }
                    self.phase = DockPhase::Enter;
                    return go_to(out_from(placard, normal, DOCKED_M), facing);
                }
                if !moved || time_s - self.planned_at_s < REPLAN_PERIOD_S {
                    return DockStep::Keep;
                }
                self.planned = Some((placard, normal));
                self.planned_at_s = time_s;
                self.looking_aside = None;
                self.phase = DockPhase::Approach;
                go_to(approach, facing)
            }
            DockPhase::Enter => {
                if !plan_finished {
                    return DockStep::Keep;
                }
                // In: the placard's track has firmed up from near sightings. Still more than
                // [`SETTLE_M`] short of the docked point it now gives, along the hull's axis,
                // the vessel moves that far straight ahead. Past it, it stays: the bow has
                // 0.75 m to the wall, and a short move astern in a crosswind slid the hull
                // 0.5 m sideways onto a finger (seed 3 in detections mode).
                let placard = identify(objects, self.colour, self.symbol);
                let along = match (placard, self.planned) {
                    (Some(p), Some((_, normal))) => {
                        let docked = out_from(p, normal, DOCKED_M);
                        let (dn, de) = (
                            docked.north_m - position.north_m,
                            docked.east_m - position.east_m,
                        );
                        dn * here.yaw_rad.cos() + de * here.yaw_rad.sin()
                    }
                    _ => 0.0,
                };
                if along > SETTLE_M && self.settles < MAX_SETTLES {
                    self.settles += 1;
                    return go_to(out_from(position, here.yaw_rad, along), here.yaw_rad);
                }
                self.phase = DockPhase::Docked(time_s);
                DockStep::Keep
            }
            DockPhase::Docked(since) => {
                if time_s - since < DWELL_S {
                    return DockStep::Keep;
                }
                self.phase = DockPhase::Leave;
                DockStep::Report
            }
            DockPhase::Leave => {
                // Straight back along the hull's own axis: it lies along the bay now, while
                // the line to the approach point was planned from older estimates and may cut
                // across a finger.
                self.phase = DockPhase::Done;
                DockStep::Astern(out_from(
                    position,
                    here.yaw_rad + std::f64::consts::PI,
                    APPROACH_M - DOCKED_M,
                ))
            }
            DockPhase::Done => DockStep::Keep,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(north_m: f64, east_m: f64) -> NorthEast {
        NorthEast { north_m, east_m }
    }

    fn placard(colour: Colour, symbol: Symbol, p: NorthEast, hits: u32) -> TrackedObject {
        TrackedObject {
            class: ObjectClass::Placard,
            colour,
            symbol: Some(symbol),
            position: p,
            variance_m2: 0.1,
            hits,
            first_seen_s: 0.0,
            last_seen_s: 0.0,
        }
    }

    fn dock() -> Vec<TrackedObject> {
        // A dock wall along east at north 30, bays opening south: three placards 5 m apart.
        vec![
            placard(Colour::Red, Symbol::Circle, at(30.0, -5.0), 20),
            placard(Colour::Blue, Symbol::Triangle, at(30.0, 0.0), 20),
            placard(Colour::Green, Symbol::Cross, at(30.0, 5.0), 20),
        ]
    }

    #[test]
    fn the_wanted_placard_is_found_and_a_lone_wrong_label_does_not_win() {
        let mut objects = dock();
        assert_eq!(
            identify(&objects, Colour::Blue, Symbol::Triangle),
            Some(at(30.0, 0.0))
        );
        assert_eq!(identify(&objects, Colour::Red, Symbol::Triangle), None);
        // The red circle mislabelled as a blue triangle a few times: the real one still wins,
        // and the mislabel, outvoted where it sits, is never the answer.
        objects.push(placard(Colour::Blue, Symbol::Triangle, at(30.2, -5.1), 6));
        assert_eq!(
            identify(&objects, Colour::Blue, Symbol::Triangle),
            Some(at(30.0, 0.0))
        );
        objects.retain(|o| o.position != at(30.0, 0.0));
        assert_eq!(identify(&objects, Colour::Blue, Symbol::Triangle), None);
    }

    #[test]
    fn the_normal_is_square_to_the_dock_on_the_vessels_side() {
        let objects = dock();
        let n = dock_normal(&objects, at(30.0, 0.0), at(5.0, 12.0));
        assert!(
            (crate::kinematics::wrap_angle(n - std::f64::consts::PI)).abs() < 1e-9,
            "{n}"
        );
        let n = dock_normal(&objects, at(30.0, 0.0), at(50.0, -12.0));
        assert!(n.abs() < 1e-9, "{n}");
        // One placard: towards the vessel.
        let n = dock_normal(&objects[..1], at(30.0, -5.0), at(30.0, -15.0));
        assert!((n + std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{n}");
    }

    #[test]
    fn the_wall_is_placed_by_neighbours_seen_twice_under_any_label_not_by_far_off_tracks() {
        let wanted = at(30.0, 0.0);
        let mut objects = vec![placard(Colour::Blue, Symbol::Triangle, wanted, 20)];
        // A neighbour seen twice, misread, and one seen once; a track 25 m off.
        objects.push(placard(Colour::Green, Symbol::Circle, at(30.1, 5.0), 2));
        objects.push(placard(Colour::Red, Symbol::Cross, at(29.9, -5.0), 1));
        objects.push(placard(Colour::Red, Symbol::Triangle, at(5.0, 1.0), 6));
        assert_eq!(wall_placards(&objects, wanted), vec![wanted, at(30.1, 5.0)]);
        // The wall's normal, not the bearing to a vessel off to the side.
        let n = dock_normal(&objects, wanted, at(10.0, 10.0));
        let square = std::f64::consts::PI - (0.1f64).atan2(5.0);
        assert!(
            crate::kinematics::wrap_angle(n - square).abs() < 1e-9,
            "{n} against {square}"
        );
    }

    /// Seed 7 with rendered cameras: a misread board seen twice, 4 m in front of the wall,
    /// pulled the line through all the tracks 34° round. The line most detections agree on
    /// leaves it out; with only it and the wanted one, it is all there is.
    #[test]
    fn a_stray_track_off_the_wall_does_not_turn_it() {
        let wanted = at(30.0, 0.0);
        let mut objects = vec![
            placard(Colour::Blue, Symbol::Cross, wanted, 60),
            placard(Colour::Red, Symbol::Triangle, at(30.0, -2.0 - 3.0), 2),
        ];
        let stray = at(26.0, -3.0);
        objects.push(placard(Colour::Red, Symbol::Triangle, stray, 2));
        objects.push(placard(Colour::Green, Symbol::Circle, at(30.2, 5.0), 80));
        assert_eq!(
            wall_placards(&objects, wanted),
            vec![wanted, at(30.2, 5.0), at(30.0, -5.0)]
        );
        let n = dock_normal(&objects, wanted, at(10.0, 0.0));
        assert!(
            crate::kinematics::wrap_angle(n - std::f64::consts::PI).abs() < 0.05,
            "{n}"
        );
        // Alone with the stray, the stray places it (nothing to outvote it).
        let two = [objects[0].clone(), objects[2].clone()];
        assert_eq!(wall_placards(&two, wanted), vec![wanted, stray]);
    }

    /// Lined up with only the wanted placard placing the wall, the vessel holds for a second
    /// one; one found, the approach turns square to the wall; none, it enters after the wait.
    #[test]
    fn lined_up_on_one_placard_it_holds_for_a_neighbour_before_it_enters() {
        let wanted = at(30.0, 0.0);
        let one = vec![placard(Colour::Blue, Symbol::Triangle, wanted, 20)];
        // From a start 15° off the wall's normal.
        let start = Pose2 {
            north_m: 30.0 - 25.0 * 15f64.to_radians().cos(),
            east_m: -25.0 * 15f64.to_radians().sin(),
            yaw_rad: 15f64.to_radians(),
        };
        let mut run = DockRun::new(Colour::Blue, Symbol::Triangle);
        let DockStep::Go(points) = run.step(0.0, start, true, &one) else {
            panic!("an approach");
        };
        let lined_up = Pose2 {
            north_m: points[0].north_m,
            east_m: points[0].east_m,
            yaw_rad: points[0].yaw_rad.expect("facing"),
        };
        // It turns to look where a neighbour would be, a bay to one side, then the other,
        // and the cameras' attention goes there.
        let look = |run: &mut DockRun, t: f64, objects: &[TrackedObject]| {
            let DockStep::Go(p) = run.step(t, lined_up, true, objects) else {
                panic!("a turn to look aside at {t}");
            };
            assert!(distance(at(p[0].north_m, p[0].east_m), lined_up.north_east()) < 1e-9);
            let place = run.looking_aside().expect("looking aside");
            let seen_at = p[0].yaw_rad.expect("a heading");
            assert!((bearing(lined_up.north_east(), place) - seen_at).abs() < 1e-9);
            place
        };
        let first = look(&mut run, 20.0, &one);
        let turned = Pose2 {
            yaw_rad: bearing(lined_up.north_east(), first),
            ..lined_up
        };
        assert_eq!(run.step(21.0, turned, true, &one), DockStep::Keep);
        let second = look(&mut run, 20.0 + ALIGN_WAIT_S / 2.0, &one);
        // A bay either side of the placard, along the wall as the vessel sees it.
        for p in [first, second] {
            assert!((distance(p, wanted) - BAY_PITCH_M).abs() < 1e-9, "{p:?}");
        }
        assert!((distance(first, second) - 2.0 * BAY_PITCH_M).abs() < 1e-9);
        assert_eq!(
            run.step(20.0 + ALIGN_WAIT_S - 1.0, lined_up, true, &one),
            DockStep::Keep
        );
        assert_eq!(run.phase(), DockPhase::Approach);
        // A neighbour on the wall: a new approach, square to it (facing north).
        let mut two = one.clone();
        two.push(placard(Colour::Red, Symbol::Circle, at(30.0, 5.0), 2));
        let DockStep::Go(points) = run.step(20.0 + ALIGN_WAIT_S - 0.5, lined_up, true, &two) else {
            panic!("the approach square to the wall");
        };
        assert!((points[0].north_m - (30.0 - APPROACH_M)).abs() < 1e-9);
        assert!(points[0].east_m.abs() < 1e-9);
        assert_eq!(run.looking_aside(), None);
        // Without one, it squares up to the placard when the wait is up, then goes in.
        let mut run = DockRun::new(Colour::Blue, Symbol::Triangle);
        run.step(0.0, start, true, &one);
        look(&mut run, 20.0, &one);
        let DockStep::Go(p) = run.step(20.0 + ALIGN_WAIT_S, turned, true, &one) else {
            panic!("square up after the wait");
        };
        assert_eq!(
            p[0].yaw_rad,
            lined_up.yaw_rad.into(),
            "facing the placard again"
        );
        assert_eq!(run.phase(), DockPhase::Approach);
        let DockStep::Go(_) = run.step(20.0 + ALIGN_WAIT_S + 3.0, lined_up, true, &one) else {
            panic!("in after the wait");
        };
        assert_eq!(run.phase(), DockPhase::Enter);
    }

    /// Seed 7 with rendered cameras: surveyed from the line to the vessel after an oblique
    /// approach, the turn at the survey point touched a finger. With a neighbour placing the
    /// wall, the survey point stands out along the wall's normal; without, on that line.
    #[test]
    fn a_placard_is_surveyed_from_in_front_of_the_wall_once_a_neighbour_places_it() {
        let oblique = Pose2 {
            north_m: 10.0,
            east_m: 25.0,
            yaw_rad: 0.0,
        };
        let survey = |objects: &[TrackedObject]| {
            let mut run = DockRun::new(Colour::Green, Symbol::Cross);
            run.step(0.0, oblique, true, objects);
            let DockStep::Go(p) = run.step(LOOK_WAIT_S, oblique, true, objects) else {
                panic!("a survey point");
            };
            (
                at(p[0].north_m, p[0].east_m),
                p[0].yaw_rad.expect("a heading"),
            )
        };
        let wall = vec![
            placard(Colour::Red, Symbol::Circle, at(30.0, 0.0), 6),
            placard(Colour::Blue, Symbol::Triangle, at(30.0, 5.0), 3),
        ];
        // The nearest, the blue triangle, from 12 m south of it, facing north.
        let (point, yaw) = survey(&wall);
        assert!(
            distance(point, at(30.0 - SURVEY_M, 5.0)) < 1e-9,
            "{point:?}"
        );
        assert!(yaw.abs() < 1e-9, "{yaw}");
        // Alone, from the way the vessel came.
        let (point, _) = survey(&wall[1..]);
        let back = bearing(at(30.0, 5.0), oblique.north_east());
        assert!(
            distance(point, out_from(at(30.0, 5.0), back, SURVEY_M)) < 1e-9,
            "{point:?}"
        );
    }

    /// Surveyed and still not read: after the wait the next placard track, then the bays
    /// either side of the last one (from in front of the wall), then the sweep.
    #[test]
    fn a_survey_that_reads_nothing_moves_on_to_the_next_placard_then_the_bays_beside_it() {
        let mut run = DockRun::new(Colour::Green, Symbol::Cross);
        let start = Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        let none: Vec<TrackedObject> = Vec::new();
        run.step(0.0, start, true, &none);
        // The red circle read, 30 m north: survey it.
        let one = vec![placard(Colour::Red, Symbol::Circle, at(30.0, 0.0), 6)];
        let DockStep::Go(p) = run.step(LOOK_WAIT_S, start, true, &one) else {
            panic!("a survey point");
        };
        assert!(distance(at(p[0].north_m, p[0].east_m), at(30.0 - SURVEY_M, 0.0)) < 1e-9);
        let there = Pose2 {
            north_m: 30.0 - SURVEY_M,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        // There: it waits for the reading ...
        let t = LOOK_WAIT_S + 30.0;
        assert_eq!(run.step(t, there, true, &one), DockStep::Keep);
        assert_eq!(
            run.step(t + SURVEY_WAIT_S - 0.1, there, true, &one),
            DockStep::Keep
        );
        // ... then, with no other track, surveys the bay beside it, from in front of the wall.
        let DockStep::Go(p) = run.step(t + SURVEY_WAIT_S, there, true, &one) else {
            panic!("the bay beside");
        };
        let beside = at(p[0].north_m, p[0].east_m);
        assert!(
            distance(beside, at(30.0 - SURVEY_M, BAY_PITCH_M)) < 1e-9
                || distance(beside, at(30.0 - SURVEY_M, -BAY_PITCH_M)) < 1e-9,
            "{beside:?}"
        );
        assert!(
            p[0].yaw_rad.is_some_and(|y| y.abs() < 1e-9),
            "facing the wall"
        );
        // A second placard tracked meanwhile comes first: it is a real one.
        let two = vec![
            one[0].clone(),
            placard(Colour::Blue, Symbol::Triangle, at(30.0, 5.0), 3),
        ];
        let at_beside = Pose2 {
            north_m: beside.north_m,
            east_m: beside.east_m,
            yaw_rad: 0.0,
        };
        let t = t + SURVEY_WAIT_S + 20.0;
        assert_eq!(run.step(t, at_beside, true, &two), DockStep::Keep);
        let DockStep::Go(p) = run.step(t + SURVEY_WAIT_S, at_beside, true, &two) else {
            panic!("the blue triangle");
        };
        let towards = at(p[0].north_m, p[0].east_m);
        assert!(
            distance(towards, at(30.0, 5.0)) <= SURVEY_M + 1e-9,
            "{towards:?}"
        );
        // Read at last: the wanted cross, two bays along.
        let mut three = two.clone();
        three.push(placard(Colour::Green, Symbol::Cross, at(30.0, -5.0), 6));
        let DockStep::Go(_) = run.step(t + SURVEY_WAIT_S + 1.0, at_beside, true, &three) else {
            panic!("the approach");
        };
        assert_eq!(run.phase(), DockPhase::Approach);
    }

    /// Nothing identified: the vessel looks from where it is, then sweeps on the spot in
    /// steps, holding each; a placard seen far off with the wrong or no reading draws it to
    /// the survey distance, facing it; near it, it waits; identified, it approaches.
    #[test]
    fn unidentified_it_sweeps_then_closes_on_any_placard_then_approaches() {
        let mut run = DockRun::new(Colour::Green, Symbol::Cross);
        let here = Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.5,
        };
        let none: Vec<TrackedObject> = Vec::new();
        assert_eq!(run.step(10.0, here, true, &none), DockStep::Keep);
        assert_eq!(
            run.step(10.0 + LOOK_WAIT_S / 2.0, here, true, &none),
            DockStep::Keep
        );
        let t = 10.0 + LOOK_WAIT_S;
        // The first sweep step holds the present heading for the dwell, then turns.
        assert_eq!(run.step(t, here, true, &none), DockStep::Keep);
        let DockStep::Go(turn) = run.step(t + SWEEP_DWELL_S, here, true, &none) else {
            panic!("a turn on the spot");
        };
        assert_eq!((turn[0].north_m, turn[0].east_m), (0.0, 0.0));
        let yaw = turn[0].yaw_rad.expect("a heading");
        assert!((yaw - (0.5 + SWEEP_STEP_RAD)).abs() < 1e-9, "{yaw}");
        // Turning: nothing new until the turn is done and held.
        assert_eq!(
            run.step(t + SWEEP_DWELL_S + 1.0, here, false, &none),
            DockStep::Keep
        );
        assert_eq!(run.phase(), DockPhase::Look);
        // A placard 28 m north read as the wrong bay: go to 12 m short of it, facing it.
        let far = vec![placard(Colour::Red, Symbol::Circle, at(28.0, 0.0), 4)];
        let DockStep::Go(survey) = run.step(t + 8.0, here, false, &far) else {
            panic!("a survey point");
        };
        assert!((survey[0].north_m - (28.0 - SURVEY_M)).abs() < 1e-9);
        assert!(survey[0].east_m.abs() < 1e-9);
        assert!(survey[0].yaw_rad.is_some_and(|y| y.abs() < 1e-9));
        // Not re-planned while the placard stays put, nor once there.
        assert_eq!(run.step(t + 9.0, here, false, &far), DockStep::Keep);
        let there = Pose2 {
            north_m: 28.0 - SURVEY_M,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        assert_eq!(run.step(t + 20.0, there, true, &far), DockStep::Keep);
        assert_eq!(run.phase(), DockPhase::Look);
        // Read at last: the approach.
        let DockStep::Go(_) = run.step(t + 25.0, there, true, &dock()) else {
            panic!("the approach");
        };
        assert_eq!(run.phase(), DockPhase::Approach);
    }

    #[test]
    fn the_run_approaches_enters_dwells_reports_and_backs_out() {
        let objects = dock();
        let mut run = DockRun::new(Colour::Green, Symbol::Cross);
        let here = Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        let step = run.step(0.0, here, true, &objects);
        let DockStep::Go(points) = step else {
            panic!("an approach: {step:?}");
        };
        assert!((points[0].north_m - (30.0 - APPROACH_M)).abs() < 1e-9);
        assert!((points[0].east_m - 5.0).abs() < 1e-9);
        assert!(
            points[0].yaw_rad.is_some_and(|y| y.abs() < 1e-9),
            "facing north"
        );
        assert_eq!(run.phase(), DockPhase::Approach);
        assert!(run.route_checks());
        assert_eq!(run.step(1.0, here, false, &objects), DockStep::Keep);
        let lined_up = Pose2 {
            north_m: 20.0,
            east_m: 5.0,
            yaw_rad: 0.0,
        };
        let DockStep::Go(points) = run.step(20.0, lined_up, true, &objects) else {
            panic!("in");
        };
        assert!((points[0].north_m - (30.0 - DOCKED_M)).abs() < 1e-9);
        assert_eq!(run.phase(), DockPhase::Enter);
        assert!(!run.route_checks());
        let in_bay = Pose2 {
            north_m: 30.0 - DOCKED_M,
            ..lined_up
        };
        run.step(30.0, in_bay, true, &objects);
        assert_eq!(run.phase(), DockPhase::Docked(30.0));
        assert_eq!(run.step(35.0, lined_up, true, &objects), DockStep::Keep);
        assert_eq!(run.step(40.0, lined_up, true, &objects), DockStep::Report);
        let docked = Pose2 {
            north_m: 30.0 - DOCKED_M,
            east_m: 5.2,
            yaw_rad: 0.05,
        };
        let DockStep::Astern(out) = run.step(40.1, docked, true, &objects) else {
            panic!("out astern");
        };
        // Straight back along the hull's axis, as far as the approach point is out.
        let back = APPROACH_M - DOCKED_M;
        let want = at(
            docked.north_m - back * 0.05f64.cos(),
            5.2 - back * 0.05f64.sin(),
        );
        assert!(distance(out, want) < 1e-9, "{out:?}");
        assert_eq!(run.phase(), DockPhase::Done);
    }

    /// Seeds 5 and 8 with rendered cameras: the placard's track, placed from afar, firmed up
    /// deeper once the vessel was in, and the stern stayed out past the fingers. In the bay
    /// the vessel moves on along its axis to the docked point the track now gives, if it is
    /// ahead, a bounded number of times, and not for a few centimetres.
    #[test]
    fn in_the_bay_it_moves_on_to_where_the_firmer_track_puts_the_docked_point() {
        let enter = |objects: &[TrackedObject]| {
            let mut run = DockRun::new(Colour::Green, Symbol::Cross);
            let lined_up = Pose2 {
                north_m: 30.0 - APPROACH_M,
                east_m: 5.0,
                yaw_rad: 0.0,
            };
            run.step(0.0, lined_up, true, objects);
            run.step(1.0, lined_up, true, objects);
            assert_eq!(run.phase(), DockPhase::Enter);
            run
        };
        let in_bay = Pose2 {
            north_m: 30.0 - DOCKED_M,
            east_m: 5.1,
            yaw_rad: 0.0,
        };
        let deeper = |by: f64| {
            let mut objects = dock();
            objects[2].position.north_m += by;
            objects
        };
        // 0.45 m deeper: on, straight ahead (not sideways), then docked there.
        let mut run = enter(&dock());
        let objects = deeper(0.45);
        let DockStep::Go(p) = run.step(20.0, in_bay, true, &objects) else {
            panic!("on into the bay");
        };
        assert!((p[0].north_m - (30.45 - DOCKED_M)).abs() < 1e-9, "{p:?}");
        assert!((p[0].east_m - 5.1).abs() < 1e-9);
        assert_eq!(p[0].yaw_rad, Some(0.0));
        let on = Pose2 {
            north_m: p[0].north_m,
            ..in_bay
        };
        assert_eq!(run.step(25.0, on, true, &objects), DockStep::Keep);
        assert_eq!(run.phase(), DockPhase::Docked(25.0));
        // Nearer than planned: it stays (a move astern slides in a crosswind).
        let mut run = enter(&dock());
        assert_eq!(run.step(20.0, in_bay, true, &deeper(-0.3)), DockStep::Keep);
        assert_eq!(run.phase(), DockPhase::Docked(20.0));
        // Within SETTLE_M: docked where it is.
        let mut run = enter(&dock());
        assert_eq!(run.step(20.0, in_bay, true, &deeper(0.15)), DockStep::Keep);
        assert_eq!(run.phase(), DockPhase::Docked(20.0));
        // A track that keeps moving: at most MAX_SETTLES moves, then docked.
        let mut run = enter(&dock());
        for k in 0..MAX_SETTLES {
            let step = run.step(20.0 + k as f64, in_bay, true, &deeper(0.5));
            assert!(matches!(step, DockStep::Go(_)), "{step:?}");
        }
        assert_eq!(run.step(30.0, in_bay, true, &deeper(0.5)), DockStep::Keep);
        assert!(matches!(run.phase(), DockPhase::Docked(_)));
    }

    fn post(p: NorthEast, hits: u32) -> TrackedObject {
        TrackedObject {
            class: ObjectClass::Totem,
            colour: Colour::White,
            symbol: None,
            ..placard(Colour::White, Symbol::Circle, p, hits)
        }
    }

    /// Seed 1 with rendered cameras: only the wanted placard tracked, the approach lay on the
    /// line from the vessel, 15.6° off the bay's axis, and the hull touched a finger's post.
    /// The posts at its fingers' tips give the axis: both, their midpoint; one, with the
    /// placard's bearing to the vessel to pick the side.
    #[test]
    fn the_posts_at_the_fingers_tips_square_the_approach_to_the_bay() {
        let wanted = at(30.0, 0.0);
        // The bay opens south; its posts 6 m out, 2.5 m either side; the next bay's 9.6 m off.
        let (west, east) = (at(24.0, -2.5), at(24.1, 2.5));
        let mut objects = vec![
            placard(Colour::Blue, Symbol::Triangle, wanted, 20),
            post(west, 4),
            post(east, 3),
            post(at(24.0, 7.5), 6),
            post(at(24.0, 2.8), 1),
        ];
        let south = std::f64::consts::PI;
        let wrap = crate::kinematics::wrap_angle;
        // From 15° off the axis.
        let start = Pose2 {
            north_m: 30.0 - 25.0 * 15f64.to_radians().cos(),
            east_m: -25.0 * 15f64.to_radians().sin(),
            yaw_rad: 15f64.to_radians(),
        };
        let posts = flanking_posts(&objects, wanted);
        assert_eq!(
            posts,
            vec![west, east],
            "the next bay's and a post seen once left out"
        );
        let (axis, paired) =
            bay_axis(&posts, wanted, bearing(wanted, start.north_east())).expect("an axis");
        assert!(paired && wrap(axis - south).abs() < 0.01, "{axis}");
        let mut run = DockRun::new(Colour::Blue, Symbol::Triangle);
        let DockStep::Go(points) = run.step(0.0, start, true, &objects) else {
            panic!("an approach");
        };
        let approach = out_from(wanted, axis, APPROACH_M);
        assert!(distance(at(points[0].north_m, points[0].east_m), approach) < 1e-9);
        // Lined up with a pair of posts, it goes in without holding for a neighbour.
        let lined_up = Pose2 {
            north_m: approach.north_m,
            east_m: approach.east_m,
            yaw_rad: wrap(axis + std::f64::consts::PI),
        };
        let DockStep::Go(points) = run.step(20.0, lined_up, true, &objects) else {
            panic!("in");
        };
        assert_eq!(run.phase(), DockPhase::Enter);
        assert!(
            distance(
                at(points[0].north_m, points[0].east_m),
                out_from(wanted, axis, DOCKED_M)
            ) < 1e-9
        );
        // One post: the side the vessel's bearing is nearer, from either side of the axis
        // within 22°.
        objects.retain(|o| o.position != east);
        let posts = flanking_posts(&objects, wanted);
        for off_deg in [-20.0f64, -10.0, 0.0, 10.0, 20.0] {
            let guess = south + off_deg.to_radians();
            let (axis, paired) = bay_axis(&posts, wanted, guess).expect("an axis");
            assert!(
                !paired && wrap(axis - south).abs() < 1e-9,
                "{off_deg}: {axis}"
            );
        }
        // Two posts that do not flank one bay (too far apart, or not square to the placard):
        // the nearer alone.
        let skew = [west, at(27.0, 4.5)];
        let guess = south + 0.1;
        assert_eq!(
            bay_axis(&skew, wanted, guess),
            bay_axis(&skew[..1], wanted, guess)
        );
        assert_eq!(bay_axis(&[], wanted, guess), None);
    }
}
