//! Missions as an operator sends them and a vessel reports them, and the checks both sides make
//! before one is accepted: waypoints finite and in range, at most [`MAX_WAYPOINTS`], and every
//! waypoint and every straight leg between them inside the geofence. The shore checks first so
//! the operator gets a 400 at once; the vessel checks again because it is the one that drives.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::codec::Message;
use crate::geodesy::{Geodetic, LocalNed};
use crate::messages::{Colour, NorthEast, Symbol};

/// The most waypoints one mission may carry.
pub const MAX_WAYPOINTS: usize = 200;

/// One waypoint as the operator gives it: in the vessel's local NED frame or as a geodetic
/// position, with an optional heading to hold on arrival.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum Waypoint {
    /// Metres north and east of the vessel's datum.
    Local(LocalWaypoint),
    /// WGS-84 latitude and longitude.
    Geodetic(GeodeticWaypoint),
}

/// A waypoint in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LocalWaypoint {
    /// Metres north of the datum.
    pub north_m: f64,
    /// Metres east of the datum.
    pub east_m: f64,
    /// Heading to hold on arrival, from north towards east; the leg's direction when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
}

/// A waypoint as a geodetic position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GeodeticWaypoint {
    /// Geodetic latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Heading to hold on arrival, from north towards east; the leg's direction when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
}

/// What an operator asks a vessel to do autonomously.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum MissionSpec {
    /// Visit the waypoints in order, then hold the last one.
    Waypoints {
        /// At least one, at most [`MAX_WAYPOINTS`].
        waypoints: Vec<Waypoint>,
    },
    /// Hold a pose: the one given, or where the vessel is now.
    StationKeep {
        /// Where to hold; the vessel's present pose when absent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        position: Option<Waypoint>,
    },
    /// Go back to where the vessel was first armed and hold there.
    ReturnHome,
    /// Listen for the acoustic pinger, go to its surface position as the estimate firms up,
    /// and hold there (the hydroacoustic task).
    FindPinger,
    /// Navigation and control (the RobotX gates task): find gates by camera, each a red buoy
    /// to port and a green to starboard, pass through `gates` of them in the order they come,
    /// and hold beyond the last (reporting `$RXGAT` to the Technical Director).
    Gates {
        /// How many gates to pass, 1-9.
        gates: u8,
    },
    /// Scan the code (the RobotX light buoy): find the light buoy by camera, watch it from a
    /// few metres off and report its colour sequence (`$RXCOD`), then hold.
    ScanCode,
    /// Identify symbols and dock: find the dock bay whose placard shows `symbol` in `colour`,
    /// enter it, stay docked a while, back out and report `$RXDOK`.
    Dock {
        /// The symbol's colour (red, green or blue).
        colour: Colour,
        /// The symbol.
        symbol: Symbol,
    },
    /// The full course: the gates (2), then scan the code, then dock at the bay of `colour`
    /// and `symbol`, then find the pinger; each task starts when the one before reports.
    Course {
        /// The dock bay's symbol colour.
        colour: Colour,
        /// The dock bay's symbol.
        symbol: Symbol,
    },
    /// Stop the mission and hold where the vessel is now.
    Abort,
    /// Hold where the vessel is now, keeping the running mission (and its task) to resume.
    Pause,
    /// Go on with the paused mission from where the vessel is.
    Resume,
}

impl MissionSpec {
    /// Its `type` on the wire, e.g. "gates".
    pub fn name(&self) -> &'static str {
        match self {
            MissionSpec::Waypoints { .. } => "waypoints",
            MissionSpec::StationKeep { .. } => "station_keep",
            MissionSpec::ReturnHome => "return_home",
            MissionSpec::FindPinger => "find_pinger",
            MissionSpec::Gates { .. } => "gates",
            MissionSpec::ScanCode => "scan_code",
            MissionSpec::Dock { .. } => "dock",
            MissionSpec::Course { .. } => "course",
            MissionSpec::Abort => "abort",
            MissionSpec::Pause => "pause",
            MissionSpec::Resume => "resume",
        }
    }

    /// The dock bay (colour, symbol) a dock or course mission asks for.
    pub fn wanted_bay(&self) -> Option<(Colour, Symbol)> {
        match self {
            MissionSpec::Dock { colour, symbol } | MissionSpec::Course { colour, symbol } => {
                Some((*colour, *symbol))
            }
            _ => None,
        }
    }

    /// The tasks of a full course, in order; `None` for any other mission.
    pub fn course_stages(&self) -> Option<Vec<MissionSpec>> {
        match self {
            MissionSpec::Course { colour, symbol } => Some(vec![
                MissionSpec::Gates { gates: 2 },
                MissionSpec::ScanCode,
                MissionSpec::Dock {
                    colour: *colour,
                    symbol: *symbol,
                },
                MissionSpec::FindPinger,
            ]),
            _ => None,
        }
    }
}

/// The most gates a gates mission may ask for (RobotX reports gate numbers as one digit).
pub const MAX_GATES: u8 = 9;

/// `Err` unless a gates mission's count is 1 to [`MAX_GATES`].
pub fn check_gate_count(gates: u8) -> Result<(), MissionError> {
    if (1..=MAX_GATES).contains(&gates) {
        Ok(())
    } else {
        Err(MissionError::GateCount { got: gates })
    }
}

/// `Err` unless a dock mission's colour is one a placard symbol has (red, green, blue,
/// yellow: the letters `$RXDOK` can carry).
pub fn check_dock_colour(colour: Colour) -> Result<(), MissionError> {
    use Colour;
    match colour {
        Colour::Red | Colour::Green | Colour::Blue | Colour::Yellow => Ok(()),
        other => Err(MissionError::DockColour { got: other.name() }),
    }
}

/// Why a mission was refused; nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// A dock mission for a colour no placard symbol has.
    #[error("placard symbols are red, green, blue or yellow, not {got}")]
    DockColour {
        /// The colour asked for.
        got: &'static str,
    },
    /// A gates mission for no gates or too many.
    #[error("a gates mission passes 1 to {MAX_GATES} gates, not {got}")]
    GateCount {
        /// How many were asked for.
        got: u8,
    },
    /// No waypoints.
    #[error("a waypoint mission needs at least one waypoint")]
    Empty,
    /// Too many waypoints.
    #[error("{got} waypoints is more than the {MAX_WAYPOINTS} a mission may carry")]
    TooMany {
        /// How many came.
        got: usize,
    },
    /// NaN or infinity.
    #[error("waypoint {index}: {field} is not a finite number")]
    NonFinite {
        /// Which waypoint (0-based).
        index: usize,
        /// Which field.
        field: &'static str,
    },
    /// A latitude or longitude that is not one.
    #[error("waypoint {index}: {field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Which waypoint (0-based).
        index: usize,
        /// Which field.
        field: &'static str,
        /// The value sent.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Further than the frame's reach: a geodetic waypoint far from the datum.
    #[error(
        "waypoint {index} is {distance_m:.0} m from the datum, beyond the {limit_m:.0} m the local frame covers"
    )]
    TooFar {
        /// Which waypoint (0-based).
        index: usize,
        /// Its distance from the datum.
        distance_m: f64,
        /// The limit.
        limit_m: f64,
    },
    /// A waypoint outside the geofence.
    #[error("waypoint {index} (north {north_m:.1} m, east {east_m:.1} m) is outside the geofence")]
    OutsideFence {
        /// Which waypoint (0-based).
        index: usize,
        /// Where it is.
        north_m: f64,
        /// Where it is.
        east_m: f64,
    },
    /// A straight leg that leaves the geofence.
    #[error("the leg to waypoint {index} leaves the geofence")]
    LegLeavesFence {
        /// The waypoint the leg ends at (0-based).
        index: usize,
    },
}

/// Waypoints further than this from the datum are refused: the local tangent plane is an
/// approximation, and no RobotX course is larger than a few hundred metres.
pub const MAX_RANGE_FROM_DATUM_M: f64 = 20_000.0;

fn finite(index: usize, field: &'static str, v: f64) -> Result<(), MissionError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(MissionError::NonFinite { index, field })
    }
}

impl Waypoint {
    /// Check the numbers and resolve to the local frame of `datum`.
    pub fn to_local(&self, index: usize, frame: &LocalNed) -> Result<LocalWaypoint, MissionError> {
        let local = match *self {
            Waypoint::Local(w) => {
                finite(index, "north_m", w.north_m)?;
                finite(index, "east_m", w.east_m)?;
                w
            }
            Waypoint::Geodetic(w) => {
                finite(index, "lat_deg", w.lat_deg)?;
                finite(index, "lon_deg", w.lon_deg)?;
                for (field, value, limit) in
                    [("lat_deg", w.lat_deg, 90.0), ("lon_deg", w.lon_deg, 180.0)]
                {
                    if value.abs() > limit {
                        return Err(MissionError::OutOfRange {
                            index,
                            field,
                            value,
                            min: -limit,
                            max: limit,
                        });
                    }
                }
                let ned = frame.geodetic_to_ned(Geodetic::from_degrees(
                    w.lat_deg,
                    w.lon_deg,
                    frame.origin().height_m,
                ));
                LocalWaypoint {
                    north_m: ned.north_m,
                    east_m: ned.east_m,
                    yaw_rad: w.yaw_rad,
                }
            }
        };
        if let Some(y) = local.yaw_rad {
            finite(index, "yaw_rad", y)?;
        }
        let distance_m = local.north_m.hypot(local.east_m);
        if distance_m > MAX_RANGE_FROM_DATUM_M {
            return Err(MissionError::TooFar {
                index,
                distance_m,
                limit_m: MAX_RANGE_FROM_DATUM_M,
            });
        }
        Ok(local)
    }
}

/// Resolve and check a list of waypoints: non-empty, bounded, finite, in range.
pub fn resolve_waypoints(
    waypoints: &[Waypoint],
    frame: &LocalNed,
) -> Result<Vec<LocalWaypoint>, MissionError> {
    if waypoints.is_empty() {
        return Err(MissionError::Empty);
    }
    if waypoints.len() > MAX_WAYPOINTS {
        return Err(MissionError::TooMany {
            got: waypoints.len(),
        });
    }
    waypoints
        .iter()
        .enumerate()
        .map(|(i, w)| w.to_local(i, frame))
        .collect()
}

/// The operating area: a simple polygon in the local NED frame (even-odd rule).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(transparent)]
pub struct Geofence(pub Vec<NorthEast>);

fn cross(o: NorthEast, a: NorthEast, b: NorthEast) -> f64 {
    (a.north_m - o.north_m) * (b.east_m - o.east_m)
        - (a.east_m - o.east_m) * (b.north_m - o.north_m)
}

/// True when the closed segments pq and ab share a point.
fn segments_touch(p: NorthEast, q: NorthEast, a: NorthEast, b: NorthEast) -> bool {
    let (d1, d2) = (cross(a, b, p), cross(a, b, q));
    let (d3, d4) = (cross(p, q, a), cross(p, q, b));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |o: NorthEast, s: NorthEast, e: NorthEast, d: f64| {
        d == 0.0
            && o.north_m.min(e.north_m) <= s.north_m
            && s.north_m <= o.north_m.max(e.north_m)
            && o.east_m.min(e.east_m) <= s.east_m
            && s.east_m <= o.east_m.max(e.east_m)
    };
    on(a, p, b, d1) || on(a, q, b, d2) || on(p, a, q, d3) || on(p, b, q, d4)
}

impl Geofence {
    /// The vertices.
    pub fn vertices(&self) -> &[NorthEast] {
        &self.0
    }

    /// True when the point is strictly inside (even-odd rule; an empty fence contains nothing).
    pub fn contains(&self, p: NorthEast) -> bool {
        let poly = &self.0;
        let n = poly.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + n - 1) % n]);
            if (a.north_m > p.north_m) != (b.north_m > p.north_m) {
                let t = (p.north_m - a.north_m) / (b.north_m - a.north_m);
                if p.east_m < a.east_m + t * (b.east_m - a.east_m) {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// True when the whole straight segment from `a` to `b` is inside: both ends inside and
    /// no edge of the fence touched (which, for a simple polygon, is the whole condition).
    pub fn contains_segment(&self, a: NorthEast, b: NorthEast) -> bool {
        let poly = &self.0;
        let n = poly.len();
        self.contains(a)
            && self.contains(b)
            && (0..n).all(|i| !segments_touch(a, b, poly[i], poly[(i + 1) % n]))
    }

    /// Check a route from `start` through `waypoints`: every waypoint inside, every leg inside.
    /// The first leg is only checked when `start` itself is inside (a vessel that has drifted
    /// out must still be allowed to come back in).
    pub fn check_route(
        &self,
        start: NorthEast,
        waypoints: &[LocalWaypoint],
    ) -> Result<(), MissionError> {
        let mut from = start;
        for (index, w) in waypoints.iter().enumerate() {
            let to = w.north_east();
            if !self.contains(to) {
                return Err(MissionError::OutsideFence {
                    index,
                    north_m: w.north_m,
                    east_m: w.east_m,
                });
            }
            let check_leg = index > 0 || self.contains(from);
            if check_leg && !self.contains_segment(from, to) {
                return Err(MissionError::LegLeavesFence { index });
            }
            from = to;
        }
        Ok(())
    }
}

impl LocalWaypoint {
    /// The horizontal position.
    pub fn north_east(&self) -> NorthEast {
        NorthEast {
            north_m: self.north_m,
            east_m: self.east_m,
        }
    }
}

/// What a vessel's mission is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MissionKind {
    /// No mission: the thrusters idle unless driven remotely.
    Idle,
    /// Following waypoints.
    Waypoints,
    /// Holding a pose.
    StationKeep,
    /// Going home.
    ReturnHome,
    /// Going to (or holding over) the pinger's estimated position.
    FindPinger,
    /// Looking for and passing through gates.
    Gates,
    /// Watching the light buoy.
    ScanCode,
    /// Docking at a bay.
    Dock,
}

/// `fleet/{id}/mission`: the mission's progress, 1 Hz and at once when it changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MissionStatus {
    /// What the mission is.
    pub kind: MissionKind,
    /// True once the last waypoint is reached (the vessel then holds it).
    pub arrived: bool,
    /// The waypoint being approached (0-based), while following waypoints.
    pub active_waypoint: Option<u32>,
    /// The mission's waypoints in the local frame; the held pose when station keeping.
    pub waypoints: Vec<LocalWaypoint>,
    /// Distance from the vessel to the trajectory's reference point.
    pub tracking_error_m: Option<f64>,
    /// Heading error against the reference.
    pub heading_error_rad: Option<f64>,
    /// Fraction of the trajectory's duration elapsed, in [0, 1].
    pub progress: f64,
    /// Where the vessel was first armed, the return-home point.
    pub home: Option<NorthEast>,
    /// The geofence missions are checked against.
    pub geofence: Geofence,
    /// Why the last mission was aborted, if it was.
    pub aborted: Option<String>,
    /// A task mission's progress in words (e.g. "gates: 1 of 2 passed, approaching the next").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    /// Paused by the operator: holding where it was, `kind` the mission to resume.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub paused: bool,
    /// What the tasks of this mission have reported to the Technical Director, in order (the
    /// sentence id and its task fields, e.g. "RXGAT 1,2").
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_reports: Vec<String>,
}

impl Message for MissionStatus {
    const KIND: &'static str = "mission";
}

/// A gate the hull passed, red to port, between its buoys.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GatePassed {
    /// Which of the world's gates (0-based, in the world's order).
    pub gate: u32,
    /// When, s since the scored mission began.
    pub at_s: f64,
}

/// A dock bay as the referee saw the hull in it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BayScore {
    /// Which dock of the world (0-based).
    pub dock: u32,
    /// Which bay of it (0-based along the wall).
    pub bay: u32,
    /// Its placard's colour and symbol, if it has one.
    pub colour: Option<Colour>,
    /// Its placard's symbol.
    pub symbol: Option<Symbol>,
    /// Whether the scored mission asked for this bay.
    pub wanted: bool,
    /// The longest the whole hull stayed inside it without a break, s.
    pub docked_s: f64,
}

/// `fleet/{id}/task`: the simulator's referee, judging on the simulation's truth what the
/// vessel did since its last mission command (gates passed, contacts, docking, the code it
/// reported, how near the pinger it is). Simulated vessels only, 1 Hz; a real vessel has no
/// referee on board.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskScore {
    /// The mission being scored (the last mission command), e.g. "gates", "dock"; `None`
    /// before the first.
    pub mission: Option<String>,
    /// Simulated time since that command, s.
    pub elapsed_s: f64,
    /// Contacts between the hull and anything on the water (a buoy, a post, a dock's wall or
    /// fingers), each counted when it begins.
    pub collisions: u32,
    /// The closest the hull has come to anything, m (negative: overlapping).
    pub closest_m: Option<f64>,
    /// How many gates the world has (red and green buoy pairs).
    pub gates_total: u32,
    /// The gates passed in the right direction, in order, each once.
    pub gates_passed: Vec<GatePassed>,
    /// Every dock bay and how long the hull stayed in it.
    pub bays: Vec<BayScore>,
    /// The light buoy's true sequence, as letters (e.g. "RBG"), if the world has one.
    pub code_truth: Option<String>,
    /// The sequence the vessel last reported (`$RXCOD`).
    pub code_reported: Option<String>,
    /// The bay the vessel reported docking at (`$RXDOK`): whether it is the one the hull
    /// stayed in longest, for at least the docking time.
    pub dock_report_correct: Option<bool>,
    /// How far the hull's centre is from the pinger's surface position, m, if there is one.
    pub pinger_distance_m: Option<f64>,
    /// How far the vessel's estimate of the pinger is from the truth, m.
    pub pinger_error_m: Option<f64>,
}

impl Message for TaskScore {
    const KIND: &'static str = "task";
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ne(north_m: f64, east_m: f64) -> NorthEast {
        NorthEast { north_m, east_m }
    }

    fn wp(north_m: f64, east_m: f64) -> LocalWaypoint {
        LocalWaypoint {
            north_m,
            east_m,
            yaw_rad: None,
        }
    }

    /// A U shape: a notch cut into the north side between east 4 and 6.
    fn u_fence() -> Geofence {
        Geofence(vec![
            ne(0.0, 0.0),
            ne(10.0, 0.0),
            ne(10.0, 4.0),
            ne(2.0, 4.0),
            ne(2.0, 6.0),
            ne(10.0, 6.0),
            ne(10.0, 10.0),
            ne(0.0, 10.0),
        ])
    }

    fn frame() -> LocalNed {
        LocalNed::new(Geodetic::from_degrees(1.2855, 103.8565, 0.0))
    }

    #[test]
    fn a_missions_name_is_its_type_on_the_wire() {
        let dock = (Colour::Red, Symbol::Cross);
        for spec in [
            MissionSpec::Waypoints { waypoints: vec![] },
            MissionSpec::StationKeep { position: None },
            MissionSpec::ReturnHome,
            MissionSpec::FindPinger,
            MissionSpec::Gates { gates: 2 },
            MissionSpec::ScanCode,
            MissionSpec::Dock {
                colour: dock.0,
                symbol: dock.1,
            },
            MissionSpec::Course {
                colour: dock.0,
                symbol: dock.1,
            },
            MissionSpec::Abort,
            MissionSpec::Pause,
            MissionSpec::Resume,
        ] {
            let json = serde_json::to_value(&spec).expect("serialises");
            assert_eq!(json["type"], spec.name());
            let wants = matches!(spec, MissionSpec::Dock { .. } | MissionSpec::Course { .. });
            assert_eq!(spec.wanted_bay(), wants.then_some(dock));
        }
    }

    #[test]
    fn points_and_legs_in_a_non_convex_fence() {
        let f = u_fence();
        assert!(f.contains(ne(5.0, 2.0)) && f.contains(ne(5.0, 8.0)));
        assert!(!f.contains(ne(5.0, 5.0)), "in the notch");
        assert!(!f.contains(ne(-1.0, 5.0)));
        // Both ends inside, but the straight leg crosses the notch.
        assert!(!f.contains_segment(ne(5.0, 2.0), ne(5.0, 8.0)));
        assert!(f.contains_segment(ne(1.0, 2.0), ne(1.0, 8.0)));
        assert_eq!(
            f.check_route(ne(1.0, 1.0), &[wp(5.0, 2.0), wp(5.0, 8.0)]),
            Err(MissionError::LegLeavesFence { index: 1 })
        );
        assert_eq!(
            f.check_route(ne(1.0, 1.0), &[wp(1.0, 8.0), wp(5.0, 5.0)]),
            Err(MissionError::OutsideFence {
                index: 1,
                north_m: 5.0,
                east_m: 5.0
            })
        );
        assert!(
            f.check_route(ne(1.0, 1.0), &[wp(1.0, 8.0), wp(8.0, 8.0)])
                .is_ok()
        );
        // A vessel outside may come back in.
        assert!(f.check_route(ne(-5.0, 5.0), &[wp(1.0, 5.0)]).is_ok());
    }

    #[test]
    fn waypoints_parse_in_either_frame_and_bad_ones_are_named() {
        let spec: MissionSpec = serde_json::from_str(
            r#"{"type":"waypoints","waypoints":[{"north_m":10,"east_m":-3},{"lat_deg":1.2856,"lon_deg":103.8566,"yaw_rad":0.5}]}"#,
        )
        .expect("parses");
        let MissionSpec::Waypoints { waypoints } = spec else {
            panic!("wrong variant")
        };
        let local = resolve_waypoints(&waypoints, &frame()).expect("valid");
        assert_eq!(local[0], wp(10.0, -3.0));
        // 0.0001° of latitude is about 11 m north, of longitude about 11 m east at 1.3° N.
        assert!((local[1].north_m - 11.06).abs() < 0.05, "{:?}", local[1]);
        assert!((local[1].east_m - 11.13).abs() < 0.05, "{:?}", local[1]);
        assert_eq!(local[1].yaw_rad, Some(0.5));

        for bad in [
            r#"{"type":"waypoints","waypoints":[{"north_m":1,"east_m":2,"lat_deg":3}]}"#,
            r#"{"type":"waypoints","waypoints":[{"north_m":1}]}"#,
            r#"{"type":"waypoints"}"#,
            r#"{"type":"fly"}"#,
        ] {
            assert!(serde_json::from_str::<MissionSpec>(bad).is_err(), "{bad}");
        }
        let cases: [(Vec<Waypoint>, MissionError); 4] = [
            (vec![], MissionError::Empty),
            (
                vec![Waypoint::Local(wp(f64::NAN, 0.0))],
                MissionError::NonFinite {
                    index: 0,
                    field: "north_m",
                },
            ),
            (
                vec![
                    Waypoint::Local(wp(0.0, 0.0)),
                    Waypoint::Geodetic(GeodeticWaypoint {
                        lat_deg: 95.0,
                        lon_deg: 0.0,
                        yaw_rad: None,
                    }),
                ],
                MissionError::OutOfRange {
                    index: 1,
                    field: "lat_deg",
                    value: 95.0,
                    min: -90.0,
                    max: 90.0,
                },
            ),
            (
                vec![Waypoint::Local(LocalWaypoint {
                    yaw_rad: Some(f64::INFINITY),
                    ..wp(1.0, 1.0)
                })],
                MissionError::NonFinite {
                    index: 0,
                    field: "yaw_rad",
                },
            ),
        ];
        for (w, e) in cases {
            assert_eq!(resolve_waypoints(&w, &frame()), Err(e));
        }
        let many = vec![Waypoint::Local(wp(1.0, 1.0)); MAX_WAYPOINTS + 1];
        assert!(matches!(
            resolve_waypoints(&many, &frame()),
            Err(MissionError::TooMany { .. })
        ));
        let far = [Waypoint::Geodetic(GeodeticWaypoint {
            lat_deg: 1.2855,
            lon_deg: -76.0,
            yaw_rad: None,
        })];
        assert!(matches!(
            resolve_waypoints(&far, &frame()),
            Err(MissionError::TooFar { .. })
        ));
    }
}
