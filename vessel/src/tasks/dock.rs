//! Identify symbols and dock (RobotX): find the bay whose placard shows the wanted symbol in
//! the wanted colour, drive in bow first, stay docked for [`DWELL_S`], back out and report
//! `$RXDOK`.
//!
//! The placard is a confirmed track of class placard with the wanted colour and symbol that
//! has at least [`MIN_HITS`] detections and more than any differently labelled track within
//! [`SAME_PLACARD_M`] of it (the cameras mislabel a placard now and then: a lone wrong label
//! must not win). The dock faces the water the bays open onto: with two or more placards
//! tracked, the normal of the line through them, on the vessel's side; with one, the direction
//! from it to the vessel.
//!
//! - **Look**: hold until the placard is identified. Not identified after [`LOOK_WAIT_S`], the
//!   vessel searches: with any placard tracked (whatever its label), it closes to
//!   [`SURVEY_M`] of the nearest, facing it, where the wide cameras can read the symbols;
//!   with none, it turns on the spot in steps of [`SWEEP_STEP_RAD`], holding each for
//!   [`SWEEP_DWELL_S`], so the long-focus camera sweeps the horizon.
//! - **Approach**: to [`APPROACH_M`] out from the placard along the normal, facing it;
//!   replanned (at most every [`REPLAN_PERIOD_S`]) when the placard moves by
//!   [`REPLAN_SHIFT_M`] or the normal turns by [`REPLAN_TURN_RAD`].
//! - **Enter**: bow first to [`DOCKED_M`] out (the bow 1 m off the placard), with the obstacle
//!   planner off: the bay's fingers are closer than its open-water margin.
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

/// How long the vessel looks from where it is before it searches, s.
pub const LOOK_WAIT_S: f64 = 5.0;
/// How far from a placard it cannot yet read the search takes it, m: the wide cameras find
/// placards inside about 10-20 m, the long-focus camera (40° wide) inside about 20-28 m.
pub const SURVEY_M: f64 = 12.0;
/// The survey point is re-planned when the placard it was planned for moves this far, m.
pub const SURVEY_REPLAN_M: f64 = 2.0;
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
    /// The placard the survey point was planned for.
    surveyed: Option<NorthEast>,
    /// Since when the sweep has held its present heading, s.
    sweep_held_since_s: Option<f64>,
}

fn distance(a: NorthEast, b: NorthEast) -> f64 {
    (a.north_m - b.north_m).hypot(a.east_m - b.east_m)
}

fn out_from(p: NorthEast, normal_rad: f64, metres: f64) -> NorthEast {
    NorthEast {
        north_m: p.north_m + metres * normal_rad.cos(),
        east_m: p.east_m + metres * normal_rad.sin(),
    }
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

/// The direction the dock faces at `placard`, rad from north, on the side of `vessel`: the
/// normal of the least-squares line through the placards' positions (merged within
/// [`SAME_PLACARD_M`]), or the bearing from the placard to the vessel with only one.
pub fn dock_normal<'a>(
    objects: impl IntoIterator<Item = &'a TrackedObject>,
    placard: NorthEast,
    vessel: NorthEast,
) -> f64 {
    let mut points: Vec<NorthEast> = Vec::new();
    for o in objects
        .into_iter()
        .filter(|o| o.class == ObjectClass::Placard && o.confirmed())
    {
        if points
            .iter()
            .all(|p| distance(*p, o.position) > SAME_PLACARD_M)
        {
            points.push(o.position);
        }
    }
    let to_vessel = (vessel.east_m - placard.east_m).atan2(vessel.north_m - placard.north_m);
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
    for p in &points {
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
            surveyed: None,
            sweep_held_since_s: None,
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
        let since = *self.look_since_s.get_or_insert(time_s);
        if self.phase != DockPhase::Look || time_s - since < LOOK_WAIT_S {
            return DockStep::Keep;
        }
        let position = here.north_east();
        let nearest = objects
            .into_iter()
            .filter(|o| o.class == ObjectClass::Placard && o.confirmed())
            .map(|o| o.position)
            .min_by(|a, b| distance(*a, position).total_cmp(&distance(*b, position)));
        if let Some(placard) = nearest {
            self.sweep_held_since_s = None;
            let far = distance(placard, position) > SURVEY_M + 1.0;
            let moved = self
                .surveyed
                .is_none_or(|p| distance(p, placard) > SURVEY_REPLAN_M);
            if !far || !moved {
                return DockStep::Keep;
            }
            self.surveyed = Some(placard);
            let towards =
                (placard.east_m - position.east_m).atan2(placard.north_m - position.north_m);
            let point = out_from(placard, towards + std::f64::consts::PI, SURVEY_M);
            return DockStep::Go(vec![LocalWaypoint {
                north_m: point.north_m,
                east_m: point.east_m,
                yaw_rad: Some(towards),
            }]);
        }
        if !plan_finished {
            return DockStep::Keep;
        }
        let held = *self.sweep_held_since_s.get_or_insert(time_s);
        if time_s - held < SWEEP_DWELL_S {
            return DockStep::Keep;
        }
        self.sweep_held_since_s = None;
        DockStep::Go(vec![LocalWaypoint {
            north_m: position.north_m,
            east_m: position.east_m,
            yaw_rad: Some(crate::kinematics::wrap_angle(here.yaw_rad + SWEEP_STEP_RAD)),
        }])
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
                let normal = dock_normal(objects, placard, position);
                let moved = self.planned.is_none_or(|(p, n)| {
                    distance(p, placard) > REPLAN_SHIFT_M
                        || crate::kinematics::wrap_angle(n - normal).abs() > REPLAN_TURN_RAD
                });
                let facing = crate::kinematics::wrap_angle(normal + std::f64::consts::PI);
                if self.phase == DockPhase::Approach && plan_finished && !moved {
                    self.phase = DockPhase::Enter;
                    let docked = out_from(placard, normal, DOCKED_M);
                    return DockStep::Go(vec![LocalWaypoint {
                        north_m: docked.north_m,
                        east_m: docked.east_m,
                        yaw_rad: Some(facing),
                    }]);
                }
                if !moved || time_s - self.planned_at_s < REPLAN_PERIOD_S {
                    return DockStep::Keep;
                }
                self.planned = Some((placard, normal));
                self.planned_at_s = time_s;
                self.phase = DockPhase::Approach;
                let approach = out_from(placard, normal, APPROACH_M);
                DockStep::Go(vec![LocalWaypoint {
                    north_m: approach.north_m,
                    east_m: approach.east_m,
                    yaw_rad: Some(facing),
                }])
            }
            DockPhase::Enter => {
                if plan_finished {
                    self.phase = DockPhase::Docked(time_s);
                }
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
        run.step(30.0, lined_up, true, &objects);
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
}
