//! The simulator's referee: judges, on the simulation's truth, what a vessel does on a RobotX
//! course — the gates it passes, what its hull touches, how long it stays in which dock bay,
//! whether the code and the bay it reports are right, how near the pinger it gets. `vessel
//! score` scores its runs with it, and a simulated fleet publishes its verdict per vessel on
//! `fleet/{id}/task` (a [`TaskScore`]) for the dashboard.
//!
//! What it judges comes from the world alone:
//! - **Gates**: a red and a green buoy that are each other's nearest of the other colour and
//!   at most [`MAX_GATE_WIDTH_M`] apart, in the order of the red buoys in the world file. A
//!   gate is passed when the hull's centre crosses the line between the buoys, between them,
//!   with red to port ([`crate::tasks::gates::Gate`]'s direction); each counts once.
//! - **Contacts**: the hull's rectangle against every object (except those on a dock: its
//!   placards and finger posts) and against each dock's wall and fingers (one body per dock).
//! - **Docking**: per bay, the longest unbroken time the whole hull was inside it.
//! - **Reports**: the sequence in the last `$RXCOD` against the light buoy's; the bay in
//!   `$RXDOK` against the bay the hull stayed in longest (at least [`DOCKED_FOR_S`]).
//!
//! Pure: the caller passes the time and the true pose.

use shared::messages::{Colour, NorthEast, Symbol};
use shared::mission::{BayScore, GatePassed, TaskScore};

use super::world::{DockSpec, ObjectKind, WorldSpec};
use crate::kinematics::Pose;
use crate::robotx::Report;
use crate::tasks::gates::Gate;

/// The widest pair of red and green buoys that counts as a gate, m.
pub const MAX_GATE_WIDTH_M: f64 = 15.0;
/// How long the whole hull must stay inside a bay to have docked, s.
pub const DOCKED_FOR_S: f64 = 8.0;

/// The four corners of the hull (length × beam) at `pose`.
pub fn hull_corners(pose: &Pose, length_m: f64, beam_m: f64) -> [NorthEast; 4] {
    let (s, c) = pose.yaw_rad.sin_cos();
    [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)].map(|(x, y)| {
        let (bx, by) = (0.5 * length_m * x, 0.5 * beam_m * y);
        NorthEast {
            north_m: pose.north_m + c * bx - s * by,
            east_m: pose.east_m + s * bx + c * by,
        }
    })
}

/// The closest the hull's rectangle (length × beam about the centre, turned by yaw) comes to
/// the surface of a circle of `radius` at (north, east); negative when they overlap.
pub fn hull_clearance(
    pose: &Pose,
    length_m: f64,
    beam_m: f64,
    circle: (f64, f64),
    radius: f64,
) -> f64 {
    let (dn, de) = (circle.0 - pose.north_m, circle.1 - pose.east_m);
    let (c, s) = (pose.yaw_rad.cos(), pose.yaw_rad.sin());
    // The centre in the hull's axes (x forward, y starboard).
    let (x, y) = (c * dn + s * de, -s * dn + c * de);
    let ox = (x.abs() - length_m / 2.0).max(0.0);
    let oy = (y.abs() - beam_m / 2.0).max(0.0);
    ox.hypot(oy) - radius
}

/// Contacts between the hull and bodies on the water, each body a set of circles (a buoy is
/// one; a dock's wall and fingers are posts every 0.2 m): each contact counted once, when it
/// begins, and the closest approach of the hull's rectangle to any circle.
#[derive(Debug, Clone)]
pub struct Contacts {
    /// (north, east, radius) of each circle, and the body it belongs to.
    circles: Vec<(f64, f64, f64, usize)>,
    /// Whether each body is being touched.
    touching: Vec<bool>,
    /// Contacts so far.
    pub count: u32,
    /// The closest the hull came to a circle's edge, m (negative: overlapping).
    pub min_clearance_m: f64,
}

impl Contacts {
    /// Each entry of `bodies` one body made of its circles.
    pub fn of_bodies(bodies: impl IntoIterator<Item = Vec<(f64, f64, f64)>>) -> Self {
        let mut circles = Vec::new();
        let mut count = 0;
        for (k, body) in bodies.into_iter().enumerate() {
            circles.extend(body.into_iter().map(|(n, e, r)| (n, e, r, k)));
            count = k + 1;
        }
        Self {
            circles,
            touching: vec![false; count],
            count: 0,
            min_clearance_m: f64::INFINITY,
        }
    }

    /// The hull (length × beam) at `pose`.
    pub fn observe(&mut self, pose: &Pose, length_m: f64, beam_m: f64) {
        let mut now = vec![false; self.touching.len()];
        for &(n, e, r, body) in &self.circles {
            let c = hull_clearance(pose, length_m, beam_m, (n, e), r);
            self.min_clearance_m = self.min_clearance_m.min(c);
            now[body] |= c < 0.0;
        }
        for (was, is) in self.touching.iter_mut().zip(now) {
            if is && !*was {
                self.count += 1;
            }
            *was = is;
        }
    }
}

/// Whether the hull's centre moved from `a` to `b` through `gate`: across the line between
/// its buoys, between them, with red to port.
pub fn crossed_gate(gate: &Gate, a: NorthEast, b: NorthEast) -> bool {
    let (before, _) = gate.frame_of(a);
    let (after, lateral) = gate.frame_of(b);
    before < 0.0 && after >= 0.0 && lateral.abs() < 0.5 * gate.width_m()
}

/// The gates of a world: red and green buoys that are each other's nearest of the other
/// colour, at most [`MAX_GATE_WIDTH_M`] apart, in the order of the red buoys.
pub fn gates_of(spec: &WorldSpec) -> Vec<Gate> {
    let buoys = |colour: Colour| -> Vec<NorthEast> {
        spec.file()
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Buoy && o.colour == colour)
            .map(|o| NorthEast {
                north_m: o.north_m,
                east_m: o.east_m,
            })
            .collect()
    };
    let (reds, greens) = (buoys(Colour::Red), buoys(Colour::Green));
    let d = |a: NorthEast, b: NorthEast| (a.north_m - b.north_m).hypot(a.east_m - b.east_m);
    let nearest = |p: NorthEast, among: &[NorthEast]| {
        among
            .iter()
            .enumerate()
            .min_by(|x, y| d(p, *x.1).total_cmp(&d(p, *y.1)))
            .map(|(k, _)| k)
    };
    reds.iter()
        .enumerate()
        .filter_map(|(i, &red)| {
            let j = nearest(red, &greens)?;
            let green = greens[j];
            (nearest(green, &reds) == Some(i) && d(red, green) <= MAX_GATE_WIDTH_M)
                .then_some(Gate { red, green })
        })
        .collect()
}

/// What the hull did at one dock: contacts with its wall and fingers are counted by
/// [`Contacts`]; this keeps, per bay, the longest unbroken time wholly inside it.
#[derive(Debug, Clone)]
pub struct DockWatch {
    /// The dock.
    pub spec: DockSpec,
    /// Each bay's placard (colour, symbol), if it has one.
    pub placards: Vec<Option<(Colour, Symbol)>>,
    inside: Option<(usize, f64)>,
    /// The longest unbroken time wholly inside each bay, s.
    pub longest_s: Vec<f64>,
}

impl DockWatch {
    /// Watching `spec`, whose placards are among `world`'s objects.
    pub fn new(spec: DockSpec, world: &WorldSpec) -> Self {
        let placards = (0..spec.bays)
            .map(|k| {
                world
                    .file()
                    .objects
                    .iter()
                    .filter(|o| o.kind == ObjectKind::Placard)
                    .find(|o| {
                        let (along, out) = spec.frame_of(NorthEast {
                            north_m: o.north_m,
                            east_m: o.east_m,
                        });
                        (along - spec.bay_along(k)).abs() < 0.5 * spec.bay_width_m
                            && out.abs() < 1.0
                    })
                    .and_then(|o| o.symbol.map(|s| (o.colour, s)))
            })
            .collect();
        Self {
            spec,
            placards,
            inside: None,
            longest_s: vec![0.0; spec.bays],
        }
    }

    /// Forget the times so far (a hull inside a bay counts from `t`).
    fn restart(&mut self, t: f64) {
        self.longest_s.iter_mut().for_each(|s| *s = 0.0);
        self.inside = self.inside.map(|(k, _)| (k, t));
    }

    /// The bay whose placard shows `colour` and `symbol`.
    pub fn bay_of(&self, colour: Colour, symbol: Symbol) -> Option<usize> {
        self.placards
            .iter()
            .position(|p| *p == Some((colour, symbol)))
    }

    /// The hull's corners `corners` at time `t`.
    pub fn observe(&mut self, corners: &[NorthEast], t: f64) {
        let bay = self.spec.bay_holding(corners);
        self.inside = match (self.inside, bay) {
            (Some((k, since)), Some(b)) if k == b => Some((k, since)),
            (_, Some(b)) => Some((b, t)),
            (_, None) => None,
        };
        if let Some((k, since)) = self.inside {
            self.longest_s[k] = self.longest_s[k].max(t - since);
        }
    }

    /// The bay the hull stayed in longest, if it docked there (for [`DOCKED_FOR_S`]).
    pub fn docked_bay(&self) -> Option<usize> {
        self.longest_s
            .iter()
            .enumerate()
            .filter(|(_, s)| **s >= DOCKED_FOR_S)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, _)| k)
    }

    /// Whether the hull was ever wholly inside a bay other than `wanted`.
    pub fn entered_other_than(&self, wanted: usize) -> bool {
        self.longest_s
            .iter()
            .enumerate()
            .any(|(k, s)| k != wanted && *s > 0.0)
    }
}

/// The referee of one vessel.
#[derive(Debug, Clone)]
pub struct Referee {
    length_m: f64,
    beam_m: f64,
    /// Contacts with the world's objects and docks.
    pub contacts: Contacts,
    /// The world's gates.
    pub gates: Vec<Gate>,
    /// The gates passed (index, time), in order, each once.
    pub passed: Vec<(usize, f64)>,
    /// The world's docks.
    pub docks: Vec<DockWatch>,
    code_truth: Option<String>,
    pinger: Option<NorthEast>,
    last: Option<NorthEast>,
    /// The mission being scored and when it began, s.
    mission: Option<(String, f64)>,
    /// The wanted bay's colour and symbol, for a dock mission.
    wanted: Option<(Colour, Symbol)>,
    /// The last `$RXCOD` sequence, as letters.
    pub code_reported: Option<String>,
    /// The last `$RXDOK` bay.
    pub dock_reported: Option<(Colour, Symbol)>,
    /// The last `$RXGAT` (entrance, exit).
    pub gates_reported: Option<(u8, u8)>,
    time_s: f64,
}

impl Referee {
    /// A referee of a hull `length_m` × `beam_m` in `spec`.
    pub fn new(spec: &WorldSpec, length_m: f64, beam_m: f64) -> Self {
        let docks: Vec<DockWatch> = spec
            .file()
            .docks
            .iter()
            .map(|d| DockWatch::new(*d, spec))
            .collect();
        let on_a_dock = |p: NorthEast| docks.iter().any(|d| d.spec.covers(p));
        let mut bodies: Vec<Vec<(f64, f64, f64)>> = spec
            .file()
            .objects
            .iter()
            .filter(|o| {
                !on_a_dock(NorthEast {
                    north_m: o.north_m,
                    east_m: o.east_m,
                })
            })
            .map(|o| vec![(o.north_m, o.east_m, o.radius_m)])
            .collect();
        bodies.extend(docks.iter().map(|d| d.spec.structure()));
        let code_truth = spec
            .file()
            .objects
            .iter()
            .find(|o| o.kind == ObjectKind::LightBuoy)
            .and_then(|o| crate::robotx::pattern_letters(&o.sequence).ok());
        Self {
            length_m,
            beam_m,
            contacts: Contacts::of_bodies(bodies),
            gates: gates_of(spec),
            passed: Vec::new(),
            docks,
            code_truth,
            pinger: spec.file().pinger.as_ref().map(|p| NorthEast {
                north_m: p.north_m,
                east_m: p.east_m,
            }),
            last: None,
            mission: None,
            wanted: None,
            code_reported: None,
            dock_reported: None,
            gates_reported: None,
            time_s: 0.0,
        }
    }

    /// A mission command `name` was accepted at `t`: judging starts again from here; `wanted`
    /// is the bay a dock (or course) mission asks for.
    pub fn begin(&mut self, name: &str, t: f64, wanted: Option<(Colour, Symbol)>) {
        self.mission = Some((name.to_owned(), t));
        self.wanted = wanted;
        self.time_s = t;
        self.contacts.count = 0;
        self.contacts.min_clearance_m = f64::INFINITY;
        self.passed.clear();
        for d in &mut self.docks {
            d.restart(t);
        }
        self.code_reported = None;
        self.dock_reported = None;
        self.gates_reported = None;
    }

    /// The hull's true pose at time `t`.
    pub fn observe(&mut self, t: f64, pose: &Pose) {
        self.time_s = t;
        self.contacts.observe(pose, self.length_m, self.beam_m);
        let here = NorthEast {
            north_m: pose.north_m,
            east_m: pose.east_m,
        };
        if let Some(last) = self.last {
            for (k, g) in self.gates.iter().enumerate() {
                if crossed_gate(g, last, here) && !self.passed.iter().any(|p| p.0 == k) {
                    self.passed.push((k, t));
                }
            }
        }
        self.last = Some(here);
        let corners = hull_corners(pose, self.length_m, self.beam_m);
        for d in &mut self.docks {
            d.observe(&corners, t);
        }
    }

    /// A report the vessel sent the Technical Director.
    pub fn on_report(&mut self, report: &Report) {
        match report {
            Report::Gates { entrance, exit } => self.gates_reported = Some((*entrance, *exit)),
            Report::Code { pattern } => {
                self.code_reported = crate::robotx::pattern_letters(pattern).ok();
            }
            Report::Dock { colour, symbol } => self.dock_reported = Some((*colour, *symbol)),
            Report::Heartbeat { .. } => {}
        }
    }

    /// The gates passed, by index, in order.
    pub fn gate_order(&self) -> Vec<usize> {
        self.passed.iter().map(|p| p.0).collect()
    }

    /// Whether the last `$RXCOD` is the light buoy's sequence.
    pub fn code_correct(&self) -> bool {
        self.code_reported.is_some() && self.code_reported == self.code_truth
    }

    /// The light buoy's sequence as letters.
    pub fn code_truth(&self) -> Option<&str> {
        self.code_truth.as_deref()
    }

    /// Whether the `$RXDOK` bay is where the hull docked (for [`DOCKED_FOR_S`]).
    pub fn dock_report_correct(&self) -> Option<bool> {
        let (colour, symbol) = self.dock_reported?;
        Some(self.docks.iter().any(|d| {
            d.docked_bay()
                .is_some_and(|k| d.placards[k] == Some((colour, symbol)))
        }))
    }

    /// The longest the hull stayed in the wanted bay, s, and whether it entered another bay
    /// of that dock (for a dock mission; `None` if no bay shows the wanted placard).
    pub fn wanted_bay(&self) -> Option<(f64, bool)> {
        let (colour, symbol) = self.wanted?;
        self.docks.iter().find_map(|d| {
            let k = d.bay_of(colour, symbol)?;
            Some((d.longest_s[k], d.entered_other_than(k)))
        })
    }

    /// How far the hull's centre is from the pinger's surface position, m.
    pub fn pinger_distance_m(&self) -> Option<f64> {
        let (p, here) = (self.pinger?, self.last?);
        Some((here.north_m - p.north_m).hypot(here.east_m - p.east_m))
    }

    /// The verdict so far; `pinger_estimate` is where the vessel believes the pinger is.
    pub fn score(&self, pinger_estimate: Option<NorthEast>) -> TaskScore {
        let started = self.mission.as_ref().map_or(0.0, |m| m.1);
        let bays = self
            .docks
            .iter()
            .enumerate()
            .flat_map(|(i, d)| {
                (0..d.spec.bays).map(move |k| BayScore {
                    dock: i as u32,
                    bay: k as u32,
                    colour: d.placards[k].map(|p| p.0),
                    symbol: d.placards[k].map(|p| p.1),
                    wanted: self.wanted.is_some() && d.placards[k] == self.wanted,
                    docked_s: d.longest_s[k],
                })
            })
            .collect();
        TaskScore {
            mission: self.mission.as_ref().map(|m| m.0.clone()),
            elapsed_s: self.time_s - started,
            collisions: self.contacts.count,
            closest_m: self
                .contacts
                .min_clearance_m
                .is_finite()
                .then_some(self.contacts.min_clearance_m),
            gates_total: self.gates.len() as u32,
            gates_passed: self
                .passed
                .iter()
                .map(|&(k, t)| GatePassed {
                    gate: k as u32,
                    at_s: t - started,
                })
                .collect(),
            bays,
            code_truth: self.code_truth.clone(),
            code_reported: self.code_reported.clone(),
            dock_report_correct: self.dock_report_correct(),
            pinger_distance_m: self.pinger_distance_m(),
            pinger_error_m: self
                .pinger
                .zip(pinger_estimate)
                .map(|(p, e)| (p.north_m - e.north_m).hypot(p.east_m - e.east_m)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::courses::{docking_course, navigation_course};

    fn pose(p: NorthEast, yaw_rad: f64) -> Pose {
        Pose {
            north_m: p.north_m,
            east_m: p.east_m,
            yaw_rad,
            ..Pose::default()
        }
    }

    /// The hull 4.9 m × 2.4 m, as the WAM-V.
    fn referee(spec: &WorldSpec) -> Referee {
        Referee::new(spec, 4.9, 2.4)
    }

    #[test]
    fn a_gate_counts_once_through_the_middle_the_right_way_and_contacts_once_each() {
        let (spec, gates) = navigation_course(3).expect("course");
        let mut r = referee(&spec);
        assert_eq!(r.gates.len(), 2);
        r.begin("gates", 0.0, None);
        let g = r.gates[0];
        let (dn, de) = g.direction();
        let heading = de.atan2(dn);
        let m = g.mid();
        let at = |s: f64| NorthEast {
            north_m: m.north_m + s * dn,
            east_m: m.east_m + s * de,
        };
        // Backwards through it: nothing; then forwards twice: one pass.
        for (k, s) in [4.0, -4.0, -8.0, 4.0, -4.0, 4.0].iter().enumerate() {
            r.observe(k as f64, &pose(at(*s), heading));
        }
        assert_eq!(r.passed, vec![(0, 3.0)]);
        assert_eq!(r.contacts.count, 0);
        assert!(r.contacts.min_clearance_m > 2.0);
        // Onto the red buoy and off again, twice: two contacts.
        for k in 0..4 {
            let p = if k % 2 == 0 { gates[0].red } else { at(-8.0) };
            r.observe(10.0 + k as f64, &pose(p, heading));
        }
        assert_eq!(r.contacts.count, 2);
        let score = r.score(None);
        assert_eq!(score.mission.as_deref(), Some("gates"));
        assert_eq!((score.collisions, score.gates_total), (2, 2));
        assert_eq!(score.gates_passed.len(), 1);
        assert_eq!(score.elapsed_s, 13.0);
        // A new mission starts the count again.
        r.begin("gates", 20.0, None);
        let score = r.score(None);
        assert_eq!((score.collisions, score.gates_passed.len()), (0, 0));
        assert_eq!(score.elapsed_s, 0.0);
    }

    #[test]
    fn a_red_buoy_with_no_green_of_its_own_is_no_gate() {
        use super::super::world::WorldObject;
        let mut file = WorldSpec::default_world().file().clone();
        file.objects = vec![
            WorldObject::buoy(Colour::Red, 0.0, 0.0, 0.4),
            WorldObject::buoy(Colour::Green, 0.0, 10.0, 0.4),
            // Nearer that green than the first red: it takes the green.
            WorldObject::buoy(Colour::Red, 0.0, 12.0, 0.4),
            // Too far from any green.
            WorldObject::buoy(Colour::Red, 80.0, 0.0, 0.4),
        ];
        let spec = WorldSpec::from_file(file).expect("valid");
        let gates = gates_of(&spec);
        assert_eq!(gates.len(), 1);
        assert_eq!(gates[0].red.east_m, 12.0);
    }

    #[test]
    fn docking_is_timed_per_bay_and_the_report_judged_against_it() {
        let (spec, dock) = docking_course(2).expect("course");
        let mut r = referee(&spec);
        let (_, colour, symbol) = dock.placards[dock.wanted];
        r.begin("dock", 0.0, Some((colour, symbol)));
        let d = dock.spec;
        let facing = d.normal_rad() + std::f64::consts::PI;
        // The placard objects sit on the wall: not counted as things to hit.
        assert_eq!(r.docks.len(), 1);
        assert_eq!(r.docks[0].placards.len(), 3);
        assert_eq!(r.docks[0].bay_of(colour, symbol), Some(dock.wanted));
        // 3.2 m out on the wanted bay's centre line for 10 s.
        let inside = d.at(d.bay_along(dock.wanted), 3.2);
        for k in 0..=100 {
            r.observe(0.1 * f64::from(k), &pose(inside, facing));
        }
        assert_eq!(r.contacts.count, 0, "{}", r.contacts.min_clearance_m);
        let (docked_s, elsewhere) = r.wanted_bay().expect("the wanted bay exists");
        assert!((docked_s - 10.0).abs() < 1e-9 && !elsewhere);
        assert_eq!(r.docks[0].docked_bay(), Some(dock.wanted));
        r.on_report(&Report::Dock { colour, symbol });
        assert_eq!(r.dock_report_correct(), Some(true));
        let other = dock.placards[(dock.wanted + 1) % 3];
        r.on_report(&Report::Dock {
            colour: other.1,
            symbol: other.2,
        });
        // (Two bays may share a colour and symbol only if the course drew them so.)
        assert_eq!(
            r.dock_report_correct(),
            Some((other.1, other.2) == (colour, symbol))
        );
        // Pushed sideways onto a finger: one contact with the dock.
        let on_finger = d.at(d.finger_along(dock.wanted), 3.0);
        r.observe(11.0, &pose(on_finger, facing));
        assert_eq!(r.contacts.count, 1);
        let score = r.score(None);
        assert_eq!(score.bays.len(), 3);
        assert!(score.bays[dock.wanted].wanted);
        assert!(score.bays[dock.wanted].docked_s >= DOCKED_FOR_S);
    }

    #[test]
    fn the_code_is_judged_against_the_light_buoys_sequence() {
        let (spec, sequence) = crate::sim::courses::scan_code_course(4).expect("course");
        let mut r = referee(&spec);
        let truth = crate::robotx::pattern_letters(&sequence).expect("letters");
        assert_eq!(r.code_truth(), Some(truth.as_str()));
        assert!(!r.code_correct());
        let mut wrong = sequence.clone();
        wrong.reverse();
        if wrong != sequence {
            r.on_report(&Report::Code { pattern: wrong });
            assert!(!r.code_correct());
        }
        r.on_report(&Report::Code { pattern: sequence });
        assert!(r.code_correct());
        assert_eq!(r.score(None).code_reported, Some(truth));
    }
}
