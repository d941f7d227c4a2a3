//! A path of waypoints turned into the reference trajectory q_d(t),
//! q̇_d(t), q̈_d(t) that the tracking law of eq. 7 follows (paper §2.4 asks for exactly these
//! three). [`super::planner`] produces the path around obstacles.
//!
//! The WAM-V has both thrusters at the stern, so it can make only a small sway force: it is
//! driven like a ship, bow first. A leg is therefore a turn on the spot towards the next
//! waypoint followed by a straight run along the leg, and a waypoint with a heading ends with a
//! turn to that heading. Legs shorter than [`TURN_FOR_LEGS_OVER_M`] are crabbed at the present
//! heading instead of turning twice for a metre.
//!
//! Every turn and run is a rest-to-rest move whose acceleration is a sin² pulse,
//! a(t) = A sin²(πt/T): acceleration, velocity and position are all continuous (the reference is
//! C², its jerk bounded by πA/T), the peak acceleration is exactly the limit A, and the peak
//! speed is the limit V (or √(LA/2) for a move too short to reach it). So the trajectory is
//! smooth and within the speed, acceleration, yaw-rate and yaw-acceleration limits everywhere,
//! which a property test checks by sampling.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shared::messages::NorthEast;
use shared::mission::LocalWaypoint;

use crate::kinematics::wrap_angle;

/// Legs shorter than this are driven at the present heading, without turning to face them.
pub const TURN_FOR_LEGS_OVER_M: f64 = 2.0;

/// Limits of the reference trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryLimits {
    /// Top speed along a leg, m/s.
    pub max_speed_mps: f64,
    /// Largest acceleration along a leg, m/s².
    pub max_accel_mps2: f64,
    /// Top yaw rate in a turn, rad/s.
    pub max_yaw_rate_radps: f64,
    /// Largest yaw acceleration, rad/s².
    pub max_yaw_accel_radps2: f64,
    /// Top speed going astern (backing out of a dock bay), m/s.
    #[serde(default = "default_max_astern_speed_mps")]
    pub max_astern_speed_mps: f64,
}

/// The WAM-V's propellers give 100 N astern against 250 N ahead, and holding a bay's centre
/// line in a beam wind already takes much of one propeller's astern thrust (the stern
/// thrusters' sway force turns the hull, and the turn is undone by running them apart). At
/// 0.3 m/s the hull's drag is 22 N of the 200 N astern; at 0.75 m/s (half the top speed, as
/// it was) it is 79 N, and in a 5.9 m/s beam wind the hull slid 1.3 m sideways onto a finger
/// while backing out (docking seed 6).
fn default_max_astern_speed_mps() -> f64 {
    0.3
}

impl Default for TrajectoryLimits {
    /// Well inside what the thrusters give the WAM-V model: 2 × 250 N against 51 + 72 u
    /// N of drag tops out near 2.3 m/s; 0.2 m/s² takes 40 N of 500; turning at 0.3 rad/s
    /// costs 120 N m of the ~500 N m the thrusters' 1 m lever arms give.
    fn default() -> Self {
        Self {
            max_speed_mps: 1.5,
            max_accel_mps2: 0.2,
            max_yaw_rate_radps: 0.3,
            max_yaw_accel_radps2: 0.15,
            max_astern_speed_mps: default_max_astern_speed_mps(),
        }
    }
}

/// The shortest acceleration pulse, s: a short move (a small heading correction) accelerates
/// more gently instead of faster, so that jerk stays below πA/T_min whatever the move.
pub const MIN_RAMP_S: f64 = 1.0;

/// A rest-to-rest move over `length` with sin² acceleration pulses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestToRest {
    length: f64,
    peak_speed: f64,
    peak_accel: f64,
    ramp_s: f64,
    cruise_s: f64,
}

impl RestToRest {
    /// The fastest such move of `length` ≥ 0 with speed ≤ `max_speed` and acceleration ≤
    /// `max_accel` (both positive).
    pub fn new(length: f64, max_speed: f64, max_accel: f64) -> Self {
        let length = length.max(0.0);
        if length == 0.0 {
            return Self {
                length,
                peak_speed: 0.0,
                peak_accel: max_accel,
                ramp_s: 0.0,
                cruise_s: 0.0,
            };
        }
        // One ramp to speed v takes T = 2v/A and covers v²/A = AT²/4.
        let peak_speed = max_speed.min((length * max_accel / 2.0).sqrt());
        let ramp_s = 2.0 * peak_speed / max_accel;
        if ramp_s < MIN_RAMP_S {
            // Ramps of T_min instead, each covering vT/2: at the top speed if the move is long
            // enough (A' = 2V/T_min), else peaking at L/T_min with no cruise (A' = 2L/T_min²).
            // Either way A' < A, since the nominal ramp 2v/A was shorter than T_min.
            let peak_speed = max_speed.min(length / MIN_RAMP_S);
            return Self {
                length,
                peak_speed,
                peak_accel: 2.0 * peak_speed / MIN_RAMP_S,
                ramp_s: MIN_RAMP_S,
                cruise_s: ((length - peak_speed * MIN_RAMP_S) / peak_speed).max(0.0),
            };
        }
        let ramp_m = peak_speed * peak_speed / max_accel;
        Self {
            length,
            peak_speed,
            peak_accel: max_accel,
            ramp_s,
            cruise_s: ((length - 2.0 * ramp_m) / peak_speed).max(0.0),
        }
    }

    /// How long the move takes.
    pub fn duration_s(&self) -> f64 {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// The distance covered.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// (s, ṡ, s̈) of the first ramp at `t` in [0, T].
    fn ramp(&self, t: f64) -> (f64, f64, f64) {
        let (a, big_t) = (self.peak_accel, self.ramp_s);
        let w = 2.0 * std::f64::consts::PI / big_t;
        let (sin, cos) = (w * t).sin_cos();
        (
            a / 2.0 * (t * t / 2.0 + (cos - 1.0) / (w * w)),
            a / 2.0 * (t - sin / w),
            a / 2.0 * (1.0 - cos),
        )
    }

    /// (s, ṡ, s̈) at `t`, clamped to the ends of the move.
    pub fn sample(&self, t: f64) -> (f64, f64, f64) {
        if self.duration_s() <= 0.0 || t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let end = self.duration_s();
        if t >= end {
            return (self.length, 0.0, 0.0);
        }
        if t < self.ramp_s {
            return self.ramp(t);
        }
        if t <= self.ramp_s + self.cruise_s {
            let ramp_m = self.peak_speed * self.peak_speed / self.peak_accel;
            return (
                ramp_m + self.peak_speed * (t - self.ramp_s),
                self.peak_speed,
                0.0,
            );
        }
        let (s, v, a) = self.ramp(end - t);
        (self.length - s, v, -a)
    }
}

/// A move over `length` that starts at speed `start_speed` (a plan replacing one the vessel
/// is already moving along) and ends at rest: a sin² acceleration pulse from the start speed
/// up to the peak, a cruise, and a pulse down to rest as [`RestToRest`] ends. No pulse is
/// shorter than [`MIN_RAMP_S`]: a gain in speed that would take less is not made (the move
/// holds the speed it has), and a stop from so low a speed decelerates more gently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FromSpeed {
    length: f64,
    start_speed: f64,
    peak_speed: f64,
    /// The up pulse's peak acceleration, m/s².
    up_accel: f64,
    /// The down pulse's peak deceleration, m/s².
    down_accel: f64,
    /// The pulse from the start speed to the peak, s (0 when the start is the peak).
    up_s: f64,
    cruise_s: f64,
    /// The pulse from the peak to rest, s.
    down_s: f64,
}

impl FromSpeed {
    /// The fastest such move with speed ≤ `max_speed`, acceleration ≤ `max_accel` and no
    /// pulse shorter than [`MIN_RAMP_S`], or `None` when `length` is too short to stop in
    /// from `start_speed` within the limits.
    pub fn new(length: f64, start_speed: f64, max_speed: f64, max_accel: f64) -> Option<Self> {
        let start_speed = start_speed.clamp(0.0, max_speed);
        // A pulse from v to rest lasts T = max(2v/A, T_min) and covers vT/2.
        let down_s = |v: f64| (2.0 * v / max_accel).max(MIN_RAMP_S);
        if !(length.is_finite() && length > start_speed * down_s(start_speed) / 2.0) {
            return None;
        }
        // Up from v0 to v at A covers (v² − v0²)/A, down from v to rest v²/A.
        let mut peak_speed = max_speed
            .min(((length * max_accel + start_speed * start_speed) / 2.0).sqrt())
            .max(start_speed);
        let mut up_s = 2.0 * (peak_speed - start_speed) / max_accel;
        if up_s < MIN_RAMP_S {
            // A gain of under A·T_min/2: hold the start speed instead. An up pulse exists
            // only with v ≥ v0 + A·T_min/2, so then the down pulse is 2v/A, at A.
            (peak_speed, up_s) = (start_speed, 0.0);
        }
        let up_m = (peak_speed * peak_speed - start_speed * start_speed) / max_accel;
        let down_s = down_s(peak_speed);
        let down_m = peak_speed * down_s / 2.0;
        Some(Self {
            length,
            start_speed,
            peak_speed,
            up_accel: max_accel,
            down_accel: 2.0 * peak_speed / down_s,
            up_s,
            cruise_s: ((length - up_m - down_m) / peak_speed).max(0.0),
            down_s,
        })
    }

    /// How long the move takes.
    pub fn duration_s(&self) -> f64 {
        self.up_s + self.cruise_s + self.down_s
    }

    /// (s, ṡ, s̈) of a pulse of length `big_t` and peak acceleration `a` from speed `v0` at
    /// `t` in [0, T].
    fn pulse(v0: f64, a: f64, big_t: f64, t: f64) -> (f64, f64, f64) {
        let w = 2.0 * std::f64::consts::PI / big_t;
        let (sin, cos) = (w * t).sin_cos();
        (
            v0 * t + a / 2.0 * (t * t / 2.0 + (cos - 1.0) / (w * w)),
            v0 + a / 2.0 * (t - sin / w),
            a / 2.0 * (1.0 - cos),
        )
    }

    /// (s, ṡ, s̈) at `t`, clamped to the ends of the move.
    pub fn sample(&self, t: f64) -> (f64, f64, f64) {
        let t = t.max(0.0);
        let end = self.duration_s();
        if t >= end {
            return (self.length, 0.0, 0.0);
        }
        if t < self.up_s {
            return Self::pulse(self.start_speed, self.up_accel, self.up_s, t);
        }
        let up_m = (self.peak_speed.powi(2) - self.start_speed.powi(2)) / self.up_accel;
        if t <= self.up_s + self.cruise_s {
            return (
                up_m + self.peak_speed * (t - self.up_s),
                self.peak_speed,
                0.0,
            );
        }
        let (s, v, a) = Self::pulse(0.0, self.down_accel, self.down_s, end - t);
        (self.length - s, v, -a)
    }
}

/// The speed profile of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Profile {
    Rest(RestToRest),
    Carried(FromSpeed),
}

impl Profile {
    fn duration_s(&self) -> f64 {
        match self {
            Self::Rest(p) => p.duration_s(),
            Self::Carried(p) => p.duration_s(),
        }
    }

    fn length(&self) -> f64 {
        match self {
            Self::Rest(p) => p.length(),
            Self::Carried(p) => p.length,
        }
    }

    fn sample(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Self::Rest(p) => p.sample(t),
            Self::Carried(p) => p.sample(t),
        }
    }
}

/// A replan carries the vessel's speed only if its first leg turns from the way the vessel is
/// going, and from its heading, by at most this, rad; a sharper turn stops and turns on the
/// spot as a plan from rest does.
pub const CARRY_MAX_TURN_RAD: f64 = 0.35;
/// Below this speed a replan starts from rest, m/s.
pub const CARRY_MIN_SPEED_MPS: f64 = 0.2;

/// The quintic smoothstep falling from 1 at x = 0 to 0 at x = 1, with its first two
/// derivatives: zero slope and curvature at both ends, so a heading blended with it is C².
fn fall(x: f64) -> (f64, f64, f64) {
    if x >= 1.0 {
        return (0.0, 0.0, 0.0);
    }
    let x = x.max(0.0);
    let (x2, x3) = (x * x, x * x * x);
    (
        1.0 - (10.0 * x3 - 15.0 * x2 * x2 + 6.0 * x3 * x2),
        -(30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2),
        -(60.0 * x - 180.0 * x2 + 120.0 * x3),
    )
}

/// The largest |fall'| and |fall''|: 15/8 at x = 1/2 and 10/√3 at x = 1/2 ± √3/6.
const FALL_SLOPE_MAX: f64 = 1.875;
const FALL_CURVATURE_MAX: f64 = 5.773_502_691_896_258;

/// A point of the reference: q = (north m, east m, yaw rad) and its first two time derivatives
/// in the NED frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// q_d.
    pub q: Vector3<f64>,
    /// q̇_d.
    pub q_dot: Vector3<f64>,
    /// q̈_d.
    pub q_ddot: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// Rotate on the spot at `at` from `from_yaw` by `sign · profile.length()`.
    Turn {
        at: NorthEast,
        from_yaw: f64,
        sign: f64,
    },
    /// Run in a straight line from `from` along the unit vector `dir` holding `yaw`; a line
    /// that carries speed from an earlier plan starts at heading `yaw + yaw_offset` and
    /// blends into `yaw` over its first `blend_m` (`yaw_offset` is 0 otherwise).
    Line {
        from: NorthEast,
        dir: (f64, f64),
        yaw: f64,
        yaw_offset: f64,
        blend_m: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    start_s: f64,
    motion: Motion,
    profile: Profile,
    /// The waypoint this segment leads to.
    waypoint: usize,
}

impl Segment {
    fn sample(&self, t: f64) -> Reference {
        let (s, v, a) = self.profile.sample(t - self.start_s);
        match self.motion {
            Motion::Turn { at, from_yaw, sign } => Reference {
                q: Vector3::new(at.north_m, at.east_m, from_yaw + sign * s),
                q_dot: Vector3::new(0.0, 0.0, sign * v),
                q_ddot: Vector3::new(0.0, 0.0, sign * a),
            },
            Motion::Line {
                from,
                dir,
                yaw,
                yaw_offset,
                blend_m,
            } => {
                let mut r = Reference {
                    q: Vector3::new(from.north_m + dir.0 * s, from.east_m + dir.1 * s, yaw),
                    q_dot: Vector3::new(dir.0 * v, dir.1 * v, 0.0),
                    q_ddot: Vector3::new(dir.0 * a, dir.1 * a, 0.0),
                };
                if yaw_offset != 0.0 {
                    // ψ = yaw + Δ f(s/b): ψ̇ = Δ f' ṡ/b, ψ̈ = Δ (f'' ṡ²/b² + f' s̈/b).
                    let (f, f1, f2) = fall(s / blend_m);
                    r.q.z += yaw_offset * f;
                    r.q_dot.z = yaw_offset * f1 * v / blend_m;
                    r.q_ddot.z = yaw_offset * (f2 * v * v / (blend_m * blend_m) + f1 * a / blend_m);
                }
                r
            }
        }
    }

    fn end_s(&self) -> f64 {
        self.start_s + self.profile.duration_s()
    }

    /// Where a straight run ends (a turn on the spot has no end point of its own).
    fn line_end(&self) -> Option<NorthEast> {
        match self.motion {
            Motion::Line { from, dir, .. } => {
                let l = self.profile.length();
                Some(NorthEast {
                    north_m: from.north_m + dir.0 * l,
                    east_m: from.east_m + dir.1 * l,
                })
            }
            Motion::Turn { .. } => None,
        }
    }
}

/// A start pose (north m, east m, yaw rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// m north.
    pub north_m: f64,
    /// m east.
    pub east_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// Where `motion` is: its position and heading.
    pub fn of(motion: &crate::control::PlanarMotion) -> Self {
        Self {
            north_m: motion.q.x,
            east_m: motion.q.y,
            yaw_rad: motion.q.z,
        }
    }

    /// The horizontal position.
    pub fn north_east(&self) -> NorthEast {
        NorthEast {
            north_m: self.north_m,
            east_m: self.east_m,
        }
    }
}

/// A reference trajectory through waypoints, to rest (from rest, or carrying the speed of the
/// plan it replaces), in its own time (0 at the start).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    start: Pose2,
    segments: Vec<Segment>,
    /// Where each waypoint is reached, s.
    arrivals_s: Vec<f64>,
    end: Pose2,
}

impl Trajectory {
    /// Hold `pose`: a trajectory of no motion.
    pub fn hold(pose: Pose2) -> Self {
        Self {
            start: pose,
            segments: Vec::new(),
            arrivals_s: vec![0.0],
            end: pose,
        }
    }

    /// From `start` at rest through `waypoints`, stopping at each, within `limits`.
    pub fn through(start: Pose2, waypoints: &[LocalWaypoint], limits: &TrajectoryLimits) -> Self {
        Self::build(start, None, waypoints, limits)
    }

    /// As [`Trajectory::through`], for a vessel already moving at `velocity` (north, east m/s):
    /// when the first leg turns from its course and heading by at most
    /// [`CARRY_MAX_TURN_RAD`] and is long enough to stop in, the vessel runs on along it at
    /// its present speed (projected on the leg), blending its heading into the leg's instead
    /// of stopping to turn on the spot; otherwise the plan starts from rest.
    pub fn carrying(
        start: Pose2,
        velocity: [f64; 2],
        waypoints: &[LocalWaypoint],
        limits: &TrajectoryLimits,
    ) -> Self {
        Self::build(start, Some(velocity), waypoints, limits)
    }

    /// The first leg of a plan from `start` moving at `velocity` to `to`, carrying the speed,
    /// if it can: the line and its profile.
    fn carried_line(
        start: Pose2,
        velocity: [f64; 2],
        to: &LocalWaypoint,
        limits: &TrajectoryLimits,
    ) -> Option<(Motion, Profile)> {
        let speed = velocity[0].hypot(velocity[1]);
        let (dn, de) = (to.north_m - start.north_m, to.east_m - start.east_m);
        let length = dn.hypot(de);
        if speed < CARRY_MIN_SPEED_MPS || length <= TURN_FOR_LEGS_OVER_M {
            return None;
        }
        let leg_yaw = de.atan2(dn);
        let course = velocity[1].atan2(velocity[0]);
        let yaw_offset = wrap_angle(start.yaw_rad - leg_yaw);
        if wrap_angle(course - leg_yaw).abs() > CARRY_MAX_TURN_RAD
            || yaw_offset.abs() > CARRY_MAX_TURN_RAD
        {
            return None;
        }
        let dir = (dn / length, de / length);
        let along = velocity[0] * dir.0 + velocity[1] * dir.1;
        // The blend's length keeps ψ̇ = Δ f' ṡ/b and ψ̈ = Δ (f'' ṡ²/b² + f' s̈/b) within the
        // yaw limits at any speed up to the limit.
        let (d, v, a) = (
            yaw_offset.abs(),
            limits.max_speed_mps,
            limits.max_accel_mps2,
        );
        let (w, alpha) = (limits.max_yaw_rate_radps, limits.max_yaw_accel_radps2);
        let for_rate = d * FALL_SLOPE_MAX * v / w;
        let b1 = d * FALL_SLOPE_MAX * a;
        let for_accel =
            (b1 + (b1 * b1 + 4.0 * alpha * d * FALL_CURVATURE_MAX * v * v).sqrt()) / (2.0 * alpha);
        let blend_m = for_rate.max(for_accel).max(1.0);
        if blend_m > length {
            return None;
        }
        let profile = FromSpeed::new(length, along, limits.max_speed_mps, limits.max_accel_mps2)?;
        Some((
            Motion::Line {
                from: start.north_east(),
                dir,
                yaw: leg_yaw,
                yaw_offset,
                blend_m,
            },
            Profile::Carried(profile),
        ))
    }

    fn build(
        start: Pose2,
        velocity: Option<[f64; 2]>,
        waypoints: &[LocalWaypoint],
        limits: &TrajectoryLimits,
    ) -> Self {
        let mut segments = Vec::new();
        let mut arrivals_s = Vec::with_capacity(waypoints.len());
        let mut t = 0.0;
        let (mut at, mut yaw) = (start.north_east(), start.yaw_rad);
        fn push(
            segments: &mut Vec<Segment>,
            t: &mut f64,
            motion: Motion,
            profile: Profile,
            waypoint: usize,
        ) {
            if profile.duration_s() > 0.0 {
                segments.push(Segment {
                    start_s: *t,
                    motion,
                    profile,
                    waypoint,
                });
                *t += profile.duration_s();
            }
        }
        let turn = |at, from_yaw: f64, to_yaw: f64| {
            let delta = wrap_angle(to_yaw - from_yaw);
            (
                Motion::Turn {
                    at,
                    from_yaw,
                    sign: delta.signum(),
                },
                Profile::Rest(RestToRest::new(
                    delta.abs(),
                    limits.max_yaw_rate_radps,
                    limits.max_yaw_accel_radps2,
                )),
                from_yaw + delta,
            )
        };
        for (i, w) in waypoints.iter().enumerate() {
            let (dn, de) = (w.north_m - at.north_m, w.east_m - at.east_m);
            let length = dn.hypot(de);
            let carried = velocity
                .filter(|_| i == 0)
                .and_then(|v| Self::carried_line(start, v, w, limits));
            if let Some((motion, profile)) = carried {
                push(&mut segments, &mut t, motion, profile, i);
                yaw = de.atan2(dn);
                at = w.north_east();
            } else if length > 1e-9 {
                if length > TURN_FOR_LEGS_OVER_M {
                    let (motion, profile, new_yaw) = turn(at, yaw, de.atan2(dn));
                    push(&mut segments, &mut t, motion, profile, i);
                    yaw = new_yaw;
                }
                let profile = Profile::Rest(RestToRest::new(
                    length,
                    limits.max_speed_mps,
                    limits.max_accel_mps2,
                ));
                let motion = Motion::Line {
                    from: at,
                    dir: (dn / length, de / length),
                    yaw,
                    yaw_offset: 0.0,
                    blend_m: 1.0,
                };
                push(&mut segments, &mut t, motion, profile, i);
                at = w.north_east();
            }
            if let Some(final_yaw) = w.yaw_rad {
                let (motion, profile, new_yaw) = turn(at, yaw, final_yaw);
                push(&mut segments, &mut t, motion, profile, i);
                yaw = new_yaw;
            }
            arrivals_s.push(t);
        }
        if arrivals_s.is_empty() {
            arrivals_s.push(0.0);
        }
        Self {
            start,
            segments,
            arrivals_s,
            end: Pose2 {
                north_m: at.north_m,
                east_m: at.east_m,
                yaw_rad: yaw,
            },
        }
    }

    /// From `start` at rest straight to `to` holding the start's heading (astern when `to` is
    /// behind: backing out of a dock bay, where there is no room to turn), at no more than
    /// [`TrajectoryLimits::max_astern_speed_mps`] (the hull and the propellers are built to
    /// go ahead).
    pub fn astern(start: Pose2, to: NorthEast, limits: &TrajectoryLimits) -> Self {
        let (dn, de) = (to.north_m - start.north_m, to.east_m - start.east_m);
        let length = dn.hypot(de);
        let mut segments = Vec::new();
        if length > 1e-9 {
            segments.push(Segment {
                start_s: 0.0,
                motion: Motion::Line {
                    from: start.north_east(),
                    dir: (dn / length, de / length),
                    yaw: start.yaw_rad,
                    yaw_offset: 0.0,
                    blend_m: 1.0,
                },
                profile: Profile::Rest(RestToRest::new(
                    length,
                    limits.max_astern_speed_mps.min(limits.max_speed_mps),
                    limits.max_accel_mps2,
                )),
                waypoint: 0,
            });
        }
        let end = Pose2 {
            north_m: to.north_m,
            east_m: to.east_m,
            yaw_rad: start.yaw_rad,
        };
        let mut t = Self {
            start,
            segments,
            arrivals_s: vec![0.0],
            end,
        };
        t.arrivals_s = vec![t.duration_s()];
        t
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.segments.last().map_or(0.0, Segment::end_s)
    }

    /// The pose held at the end.
    pub fn end(&self) -> Pose2 {
        self.end
    }

    /// The waypoint being approached at `t` (the last one once arrived).
    pub fn waypoint_at(&self, t: f64) -> usize {
        self.arrivals_s
            .iter()
            .position(|&a| t < a)
            .unwrap_or(self.arrivals_s.len() - 1)
    }

    /// The reference at `t` (the start before 0, the end pose at rest after the end).
    pub fn sample(&self, t: f64) -> Reference {
        let at_rest = |p: Pose2| Reference {
            q: Vector3::new(p.north_m, p.east_m, p.yaw_rad),
            ..Reference::default()
        };
        if t >= self.duration_s() {
            return at_rest(self.end);
        }
        // Few segments per mission: a linear scan from the end is cheap and simple.
        match self.segments.iter().rev().find(|s| s.start_s <= t) {
            Some(s) => s.sample(t),
            None => at_rest(self.start),
        }
    }

    /// The rest of the path from `t` up to waypoint `last`: where the reference is at `t`,
    /// then each point after it where the trajectory stops moving.
    pub fn remaining_polyline(&self, t: f64, last: usize) -> Vec<NorthEast> {
        let now = self.sample(t).q;
        let mut out = vec![NorthEast {
            north_m: now.x,
            east_m: now.y,
        }];
        out.extend(
            self.segments
                .iter()
                .filter(|s| s.end_s() > t && s.waypoint <= last)
                .filter_map(Segment::line_end),
        );
        out
    }

    /// The path as a polyline: the start and each point where the trajectory stops moving.
    pub fn polyline(&self) -> Vec<NorthEast> {
        let mut out = vec![self.start.north_east()];
        out.extend(self.segments.iter().filter_map(Segment::line_end));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wp(north_m: f64, east_m: f64, yaw_rad: Option<f64>) -> LocalWaypoint {
        LocalWaypoint {
            north_m,
            east_m,
            yaw_rad,
        }
    }

    #[test]
    fn backing_out_keeps_the_heading_and_the_astern_speed_limit() {
        let limits = TrajectoryLimits::default();
        let start = Pose2 {
            north_m: 10.0,
            east_m: 5.0,
            yaw_rad: 0.5,
        };
        // 6.8 m straight behind the hull.
        let to = NorthEast {
            north_m: 10.0 - 6.8 * 0.5f64.cos(),
            east_m: 5.0 - 6.8 * 0.5f64.sin(),
        };
        let t = Trajectory::astern(start, to, &limits);
        let (mut top, mut ahead) = (0.0f64, 0.0f64);
        let mut time = 0.0;
        while time <= t.duration_s() {
            let r = t.sample(time);
            assert_eq!(r.q.z, 0.5, "the heading is held at {time}");
            top = top.max(r.q_dot.x.hypot(r.q_dot.y));
            // The velocity along the hull's axis: never forward.
            ahead = ahead.max(r.q_dot.x * 0.5f64.cos() + r.q_dot.y * 0.5f64.sin());
            time += 0.05;
        }
        assert!(top <= limits.max_astern_speed_mps * (1.0 + 1e-12), "{top}");
        assert!(top > 0.9 * limits.max_astern_speed_mps, "{top}");
        assert!(ahead <= 1e-12, "{ahead}");
        let end = t.sample(t.duration_s() + 1.0).q;
        assert!((end.x - to.north_m).hypot(end.y - to.east_m) < 1e-9);
        // A configured astern limit above the top speed is held to the top speed.
        let fast = TrajectoryLimits {
            max_astern_speed_mps: 9.0,
            ..limits
        };
        let t = Trajectory::astern(start, to, &fast);
        let top = (0..2000)
            .map(|k| t.sample(k as f64 * 0.05).q_dot.xy().norm())
            .fold(0.0, f64::max);
        assert!(top <= fast.max_speed_mps * (1.0 + 1e-12), "{top}");
    }

    #[test]
    fn a_long_move_cruises_at_the_limit_and_a_short_one_peaks_below_it() {
        let long = RestToRest::new(100.0, 1.5, 0.2);
        // Ramps of 2V/A = 15 s covering V²/A = 11.25 m each; 77.5 m of cruise at 1.5 m/s.
        assert!((long.duration_s() - (30.0 + 77.5 / 1.5)).abs() < 1e-12);
        assert_eq!(long.sample(40.0).1, 1.5);
        let (s, v, a) = long.sample(7.5);
        assert!((a - 0.2).abs() < 1e-12, "peak acceleration mid-ramp");
        assert!((v - 0.75).abs() < 1e-12);
        // s(T/2) = A/2 (T²/8 − T²/(2π²)).
        let pi2 = std::f64::consts::PI.powi(2);
        assert!((s - 0.1 * (225.0 / 8.0 - 225.0 / (2.0 * pi2))).abs() < 1e-12);
        assert_eq!(long.sample(1e9), (100.0, 0.0, 0.0));
        let short = RestToRest::new(2.0, 1.5, 0.2);
        assert!(
            (short.sample(short.duration_s() / 2.0).1 - (2.0f64 * 0.2 / 2.0).sqrt()).abs() < 1e-12
        );
        assert_eq!(RestToRest::new(0.0, 1.5, 0.2).duration_s(), 0.0);
        // Moves whose nominal ramp is shorter than T_min: slower pulses, never harder ones.
        for (l, v, a) in [(0.01, 0.3, 0.15), (50.0, 0.1, 1.0), (0.5, 0.1, 1.0)] {
            let m = RestToRest::new(l, v, a);
            assert!(
                m.peak_accel <= a && m.peak_speed <= v && m.ramp_s == MIN_RAMP_S,
                "{m:?}"
            );
            assert!(
                (m.sample(m.duration_s() - 1e-9).0 - l).abs() < 1e-6,
                "{m:?}"
            );
            let mid = m.sample(m.duration_s() / 2.0);
            assert!(mid.1 <= v * (1.0 + 1e-12));
        }
    }

    #[test]
    fn turns_then_runs_then_takes_the_final_heading() {
        let start = Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        let t = Trajectory::through(
            start,
            &[
                wp(0.0, 20.0, None),
                wp(20.0, 20.0, Some(std::f64::consts::PI)),
            ],
            &TrajectoryLimits::default(),
        );
        // Turn to east, run east, turn north, run north, turn to south.
        assert_eq!(t.segments.len(), 5);
        let end = t.sample(t.duration_s() + 1.0);
        assert!((end.q - Vector3::new(20.0, 20.0, std::f64::consts::PI)).norm() < 1e-9);
        assert_eq!(end.q_dot, Vector3::zeros());
        assert_eq!(t.waypoint_at(0.0), 0);
        assert_eq!(t.waypoint_at(t.duration_s() - 0.1), 1);
        assert_eq!(t.polyline().len(), 3);
        assert!(
            (t.sample(t.arrivals_s[0]).q.xy() - nalgebra::Vector2::new(0.0, 20.0)).norm() < 1e-9
        );
    }

    #[test]
    fn a_move_from_speed_starts_there_and_stops_at_the_end() {
        // From 1 m/s over 50 m: up to 1.5 in 2(0.5)/0.2 = 5 s covering (2.25 − 1)/0.2 = 6.25 m,
        // down in 15 s covering 11.25 m, 32.5 m of cruise.
        let m = FromSpeed::new(50.0, 1.0, 1.5, 0.2).expect("room to stop");
        assert_eq!(m.sample(0.0), (0.0, 1.0, 0.0));
        assert!((m.duration_s() - (5.0 + 32.5 / 1.5 + 15.0)).abs() < 1e-12);
        let (_, v, a) = m.sample(2.5);
        assert!((v - 1.25).abs() < 1e-12 && (a - 0.2).abs() < 1e-12);
        assert_eq!(m.sample(10.0).1, 1.5);
        assert_eq!(m.sample(1e9), (50.0, 0.0, 0.0));
        let (s, v, _) = m.sample(m.duration_s() - 1e-9);
        assert!((s - 50.0).abs() < 1e-9 && v.abs() < 1e-9);
        // Too short to reach the limit: the peak (LA + v0²)/2 under the square root.
        let short = FromSpeed::new(10.0, 1.0, 1.5, 0.2).expect("room to stop");
        let peak = ((10.0 * 0.2 + 1.0) / 2.0f64).sqrt();
        assert!((short.peak_speed - peak).abs() < 1e-12 && short.cruise_s < 1e-9);
        assert!((short.sample(short.duration_s() - 1e-9).0 - 10.0).abs() < 1e-9);
        // No room to stop from 1.5 m/s in 10 m at 0.2 m/s² (it needs 11.25 m).
        assert_eq!(FromSpeed::new(10.0, 1.5, 1.5, 0.2), None);
        // Room for a gain of 0.01 m/s only, whose pulse would last 0.1 s: the move holds
        // 1 m/s for the 0.2 m beyond its 5 m stop instead.
        let hold = FromSpeed::new(5.2, 1.0, 1.5, 0.2).expect("room to stop");
        assert_eq!((hold.peak_speed, hold.up_s), (1.0, 0.0));
        assert!((hold.cruise_s - 0.2).abs() < 1e-9 && hold.down_s == 10.0);
        // From 5 cm/s the stop would last 0.5 s at 0.2 m/s²: it lasts T_min, at 0.1 m/s²,
        // over 2.5 cm.
        let creep = FromSpeed::new(0.03, 0.05, 1.5, 0.2).expect("room to stop");
        assert_eq!((creep.down_s, creep.up_s), (MIN_RAMP_S, 0.0));
        assert!((creep.down_accel - 0.1).abs() < 1e-12 && (creep.cruise_s - 0.1).abs() < 1e-9);
        assert!((creep.sample(creep.duration_s() - 1e-9).0 - 0.03).abs() < 1e-9);
        assert_eq!(FromSpeed::new(0.02, 0.05, 1.5, 0.2), None);
    }

    #[test]
    fn a_replan_carries_the_speed_into_a_gentle_turn_and_stops_for_a_sharp_one() {
        let limits = TrajectoryLimits::default();
        let start = Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.0,
        };
        // Moving north at 1.2 m/s; the new first leg is 10° to starboard.
        let gentle = [wp(30.0 * 0.17f64.cos(), 30.0 * 0.17f64.sin(), None)];
        let t = Trajectory::carrying(start, [1.2, 0.0], &gentle, &limits);
        assert_eq!(t.segments.len(), 1, "no turn on the spot");
        let r = t.sample(0.0);
        assert!(
            (r.q.z - 0.0).abs() < 1e-12,
            "starts at the vessel's heading"
        );
        assert!((r.q_dot.xy().norm() - 1.2 * 0.17f64.cos()).abs() < 1e-9);
        assert!(
            (t.end().yaw_rad - 0.17).abs() < 1e-9,
            "ends on the leg's heading"
        );
        let rest = Trajectory::through(start, &gentle, &limits);
        assert!(t.duration_s() < rest.duration_s() - 5.0);
        // A sharp turn, or no speed: as from rest.
        let sharp = [wp(0.0, 30.0, None)];
        assert_eq!(
            Trajectory::carrying(start, [1.2, 0.0], &sharp, &limits),
            Trajectory::through(start, &sharp, &limits)
        );
        assert_eq!(
            Trajectory::carrying(start, [0.05, 0.0], &gentle, &limits),
            rest
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn any_path_gives_a_continuous_reference_within_the_limits(
            start_yaw in -3.0f64..3.0,
            points in prop::collection::vec((-60.0f64..60.0, -60.0f64..60.0, prop::option::of(-3.0f64..3.0)), 1..5),
        ) {
            let limits = TrajectoryLimits::default();
            let start = Pose2 { north_m: 0.0, east_m: 0.0, yaw_rad: start_yaw };
            let wps: Vec<_> = points.iter().map(|&(n, e, y)| wp(n, e, y)).collect();
            let t = Trajectory::through(start, &wps, &limits);
            let dt = 0.01;
            let mut prev = t.sample(0.0);
            let mut time = dt;
            while time <= t.duration_s() + 1.0 {
                let r = t.sample(time);
                let speed = r.q_dot.xy().norm();
                let accel = r.q_ddot.xy().norm();
                prop_assert!(speed <= limits.max_speed_mps * (1.0 + 1e-9), "speed {speed}");
                prop_assert!(accel <= limits.max_accel_mps2 * (1.0 + 1e-9), "accel {accel}");
                prop_assert!(r.q_dot.z.abs() <= limits.max_yaw_rate_radps * (1.0 + 1e-9));
                prop_assert!(r.q_ddot.z.abs() <= limits.max_yaw_accel_radps2 * (1.0 + 1e-9));
                // Continuity of q, q̇, q̈ and consistency of the derivatives (trapezoid rule).
                let dq = r.q - prev.q;
                prop_assert!((dq - (r.q_dot + prev.q_dot) * dt / 2.0).norm() < 1e-5, "q̇ is not dq/dt at {time}");
                prop_assert!(((r.q_dot - prev.q_dot) - (r.q_ddot + prev.q_ddot) * dt / 2.0).norm() < 1e-5, "q̈ is not dq̇/dt at {time}");
                // Jerk at most πA/T_min per axis.
                let jerk = (r.q_ddot - prev.q_ddot) / dt;
                let pi = std::f64::consts::PI;
                prop_assert!(jerk.xy().norm() <= pi * limits.max_accel_mps2 / MIN_RAMP_S * 1.01, "jerk {jerk} at {time}");
                prop_assert!(jerk.z.abs() <= pi * limits.max_yaw_accel_radps2 / MIN_RAMP_S * 1.01, "yaw jerk {jerk} at {time}");
                prev = r;
                time += dt;
            }
            let last = wps[wps.len() - 1];
            let end = t.sample(t.duration_s());
            prop_assert!((end.q.xy() - nalgebra::Vector2::new(last.north_m, last.east_m)).norm() < 1e-9);
            if let Some(y) = last.yaw_rad {
                prop_assert!(wrap_angle(end.q.z - y).abs() < 1e-9);
            }
            prop_assert_eq!(end.q_dot, Vector3::zeros());
        }

        #[test]
        fn a_plan_carrying_speed_is_continuous_and_within_the_limits(
            start_yaw in -0.3f64..0.3,
            course in -0.3f64..0.3,
            speed in 0.0f64..1.5,
            points in prop::collection::vec((-60.0f64..60.0, -60.0f64..60.0, prop::option::of(-3.0f64..3.0)), 1..4),
        ) {
            let limits = TrajectoryLimits::default();
            let start = Pose2 { north_m: 0.0, east_m: 0.0, yaw_rad: start_yaw };
            let wps: Vec<_> = points.iter().map(|&(n, e, y)| wp(n, e, y)).collect();
            let velocity = [speed * course.cos(), speed * course.sin()];
            let t = Trajectory::carrying(start, velocity, &wps, &limits);
            let first = t.sample(0.0);
            prop_assert!(wrap_angle(first.q.z - start_yaw).abs() < 1e-9, "starts at the heading");
            prop_assert!(first.q_dot.xy().norm() <= speed + 1e-9, "never faster than it was");
            let dt = 0.01;
            let mut prev = first;
            let mut time = dt;
            while time <= t.duration_s() + 1.0 {
                let r = t.sample(time);
                prop_assert!(r.q_dot.xy().norm() <= limits.max_speed_mps * (1.0 + 1e-9));
                prop_assert!(r.q_ddot.xy().norm() <= limits.max_accel_mps2 * (1.0 + 1e-9));
                prop_assert!(r.q_dot.z.abs() <= limits.max_yaw_rate_radps * (1.0 + 1e-9), "yaw rate {} at {time}", r.q_dot.z);
                prop_assert!(r.q_ddot.z.abs() <= limits.max_yaw_accel_radps2 * (1.0 + 1e-9), "yaw accel {} at {time}", r.q_ddot.z);
                let dq = r.q - prev.q;
                prop_assert!((dq - (r.q_dot + prev.q_dot) * dt / 2.0).norm() < 1e-5, "q̇ is not dq/dt at {time}");
                // The heading blend is C² (a quintic): its jerk, at most ~3 rad/s³ for the
                // shortest blends, steps to zero where it ends, which the trapezoid rule sees
                // as up to J·dt²/8 ≈ 4e-5 in one step.
                prop_assert!(((r.q_dot - prev.q_dot) - (r.q_ddot + prev.q_ddot) * dt / 2.0).norm() < 5e-5, "q̈ is not dq̇/dt at {time}");
                // Along the line, jerk at most πA/T_min, as from rest.
                let jerk = (r.q_ddot - prev.q_ddot).xy().norm() / dt;
                prop_assert!(jerk <= std::f64::consts::PI * limits.max_accel_mps2 / MIN_RAMP_S * 1.01, "jerk {jerk} at {time}");
                prev = r;
                time += dt;
            }
            let last = wps[wps.len() - 1];
            let end = t.sample(t.duration_s());
            prop_assert!((end.q.xy() - nalgebra::Vector2::new(last.north_m, last.east_m)).norm() < 1e-9);
            prop_assert_eq!(end.q_dot, Vector3::zeros());
        }
    }
}
