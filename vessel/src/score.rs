//! `vessel score`: run a task headless in the simulator ([`crate::sim::headless`]) and score it
//! the way VRX does. The task (goal poses, weather) is drawn from the seed, so a seed names one
//! exact run.
//!
//! Pose error, VRX's: e = d + k^d · h with d the distance to the goal in metres, h the absolute
//! heading error in radians and k = 0.75 (heading counts fully when on the spot, less when far).
//!
//! - **Station keeping**: the goal is 5-10 m from the start with any heading; the vessel is sent
//!   a station-keep mission at t = 0 and the score is the mean of e over the run (lower is
//!   better). Success: no kill, and in the last [`SETTLED_WINDOW_S`] the vessel stayed within
//!   1 m and 10° of the goal.
//! - **Wayfinding**: four goal poses 10-40 m from the start; the vessel is sent them as one
//!   waypoint mission at t = 0, and the score is the mean over the goals of the smallest e
//!   reached. Success: no kill and every goal reached within e < 1 before the time limit.
//! - **Obstacle field** and **acoustic**: see [`obstacle_field`] and [`acoustic`].

use std::f64::consts::PI;

use anyhow::Context;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use shared::messages::{Command, NorthEast};
use shared::mission::{LocalWaypoint, MissionSpec, Waypoint};

use crate::config::VesselSettings;
use crate::kinematics::wrap_angle;
use crate::sim::cameras::VisionMode;
use crate::sim::environment::EnvironmentConfig;
use crate::sim::headless::HeadlessVessel;
use crate::sim::referee::Referee;
use crate::sim::world::WorldSpec;

/// VRX's heading discount base.
pub const POSE_ERROR_K: f64 = 0.75;
/// Station keeping: how long the run is, s.
pub const STATION_KEEPING_S: f64 = 180.0;
/// Station keeping: the window at the end over which success is judged, s.
pub const SETTLED_WINDOW_S: f64 = 60.0;
/// Wayfinding: the time limit, s.
pub const WAYFINDING_LIMIT_S: f64 = 420.0;

/// A scored task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Task {
    /// Hold a pose.
    StationKeeping,
    /// Visit poses in order.
    Wayfinding,
    /// Cross a field of buoys from the entry gate to the exit gate without touching one.
    ObstacleField,
    /// Find the acoustic pinger and stop within 1 m of its surface position.
    Acoustic,
    /// Find two gates by camera and pass through both, red to port.
    Navigation,
    /// Find the light buoy by camera and report its colour sequence.
    ScanCode,
    /// Find the dock bay of the wanted placard, dock in it and back out.
    Docking,
    /// The full course: the gates, scan the code, docking and the pinger, one after another.
    Full,
}

impl Task {
    /// The name in the JSON output.
    pub fn name(self) -> &'static str {
        match self {
            Task::StationKeeping => "station-keeping",
            Task::Wayfinding => "wayfinding",
            Task::ObstacleField => "obstacle-field",
            Task::Acoustic => "acoustic",
            Task::Navigation => "navigation",
            Task::ScanCode => "scan-code",
            Task::Docking => "docking",
            Task::Full => "full",
        }
    }
}

/// VRX's pose error.
pub fn pose_error(distance_m: f64, heading_error_rad: f64) -> f64 {
    distance_m + POSE_ERROR_K.powf(distance_m) * heading_error_rad.abs()
}

/// The result of a run, printed as one JSON object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScoreReport {
    /// Which task.
    pub task: &'static str,
    /// The seed that drew it.
    pub seed: u64,
    /// Whether the run met the task's success condition.
    pub success: bool,
    /// VRX's score (mean pose error; lower is better).
    pub score: f64,
    /// Simulated time run, s.
    pub duration_s: f64,
    /// Mean wind speed, m/s.
    pub wind_speed_mps: f64,
    /// Wind direction (from), degrees.
    pub wind_from_deg: f64,
    /// Current speed, m/s.
    pub current_mps: f64,
    /// Times the e-stop killed the vessel (always 0 unless something is badly wrong).
    pub kills: u32,
    /// How the cameras saw (`detections` or `render`), in the tasks that use them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vision: Option<&'static str>,
    /// Station keeping: the worst distance in the settled window, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settled_max_distance_m: Option<f64>,
    /// Station keeping: the worst heading error in the settled window, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settled_max_heading_error_deg: Option<f64>,
    /// Station keeping: RMS distance in the settled window, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settled_rms_distance_m: Option<f64>,
    /// Wayfinding: the smallest pose error reached at each goal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_pose_errors: Option<Vec<f64>>,
    /// Wayfinding: when the mission reported the last goal reached, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub completion_time_s: Option<f64>,
    /// Obstacle field: the buoys in the field.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub buoys: Option<usize>,
    /// Obstacle field: times the hull touched a buoy (each contact counted once).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collisions: Option<u32>,
    /// Obstacle field: the gates passed between their buoys (entry, exit), 0-2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gates_passed: Option<u32>,
    /// Obstacle field: the closest the hull came to a buoy's surface, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_clearance_m: Option<f64>,
    /// Acoustic: the pinger's horizontal distance from the start and its depth, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pinger_range_depth_m: Option<[f64; 2]>,
    /// Acoustic: when the hull's centre first came within 1 m of the pinger's surface
    /// position, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_to_1m_s: Option<f64>,
    /// Acoustic: the distance from the pinger's surface position at the end, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_error_m: Option<f64>,
    /// Acoustic: the locator's horizontal error at the end, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pinger_estimate_error_m: Option<f64>,
    /// Acoustic: windows with a ping detected, fixes, fixes fused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pings_fixes_fused: Option<[u64; 3]>,
    /// Full course: gates, scan the code, docking, pinger, each done right.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tasks_passed: Option<[bool; 4]>,
    /// Docking: the longest time the whole hull stayed inside the wanted bay, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub docked_s: Option<f64>,
    /// Docking: whether the hull was ever wholly inside another bay.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wrong_bay: Option<bool>,
    /// Scan the code: the pattern reported (empty if none) and the buoy's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub code_decoded_truth: Option<[String; 2]>,
    /// The task reports sent to the Technical Director, as sentences.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub td_reports: Option<Vec<String>>,
    /// Why the mission stopped early, if it did (the mission's own report).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission_aborted: Option<String>,
    /// Distance sailed, m.
    pub distance_sailed_m: f64,
    /// Peak allocation slack (unmet generalised force) over the run, N.
    pub max_slack_n: f64,
    /// What the controller steered by: `estimate` or `truth`.
    pub navigation: &'static str,
    /// RMS horizontal error of the estimate against truth over the run, m.
    pub estimate_rms_error_m: f64,
    /// Largest horizontal error of the estimate against truth, m.
    pub estimate_max_error_m: f64,
    /// RMS heading error of the estimate, degrees.
    pub estimate_rms_heading_error_deg: f64,
    /// Times the estimator reopened its position after rejecting fix after fix.
    pub estimator_gps_resets: u64,
    /// The forced GPS outage, if any: start and length, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gps_outage_s: Option<[f64; 2]>,
    /// RMS horizontal error of the estimate during the outage, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_rms_error_m: Option<f64>,
    /// Largest horizontal error of the estimate during the outage, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_max_error_m: Option<f64>,
    /// Mean normalised horizontal position error during the outage, eᵀP⁻¹e with the
    /// filter's own 2×2 covariance: 2 when the filter is honest about its error, far more
    /// when it is overconfident.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_position_nees: Option<f64>,
    /// Grid SLAM updates the filter accepted (beams against the map, one per camera frame).
    pub beam_updates: u64,
}

/// What a run varies beyond the task and seed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunOptions {
    /// A GPS outage: from this time, for this long, s (`--gps-outage FROM:SECONDS`).
    pub gps_outage_s: Option<[f64; 2]>,
    /// How the cameras of the tasks that use them see (`--vision`): detections drawn from the
    /// world with the measured noise (the default), or rendered frames through the pixel
    /// pipeline.
    pub vision: VisionMode,
}

/// A GPS outage, `FROM:SECONDS`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsOutage(pub [f64; 2]);

impl std::str::FromStr for GpsOutage {
    type Err = String;

    /// `FROM:SECONDS`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (from, length) = s
            .split_once(':')
            .ok_or_else(|| format!("expected FROM:SECONDS, got {s:?}"))?;
        let number = |v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| format!("{v:?} is not a non-negative number of seconds"))
        };
        Ok(Self([number(from)?, number(length)?]))
    }
}

/// The task's weather, drawn from the seed: wind 2-6 m/s from anywhere with 1 m/s gusts, a
/// current of up to 0.3 m/s in any direction.
fn weather(rng: &mut ChaCha8Rng) -> EnvironmentConfig {
    let current = rng.random_range(0.0..0.3);
    let current_dir = rng.random_range(0.0..2.0 * PI);
    EnvironmentConfig {
        current_north_mps: current * current_dir.cos(),
        current_east_mps: current * current_dir.sin(),
        wind_speed_mps: rng.random_range(2.0..6.0),
        wind_from_deg: rng.random_range(0.0..360.0),
        gust_std_mps: 1.0,
        gust_direction_std_deg: 10.0,
        gust_time_constant_s: 8.0,
    }
}

fn goal_near(rng: &mut ChaCha8Rng, from: NorthEast, min_m: f64, max_m: f64) -> LocalWaypoint {
    let r = rng.random_range(min_m..max_m);
    let b = rng.random_range(0.0..2.0 * PI);
    LocalWaypoint {
        north_m: from.north_m + r * b.cos(),
        east_m: from.east_m + r * b.sin(),
        yaw_rad: Some(rng.random_range(-PI..PI)),
    }
}

/// What every task measures along the run: kills, distance sailed, allocation slack and the
/// estimate's error against truth.
#[derive(Debug)]
struct RunStats {
    kills: u32,
    was_killed: bool,
    distance_sailed_m: f64,
    last: nalgebra::Vector3<f64>,
    max_slack_n: f64,
    est_sq: f64,
    est_h_sq: f64,
    est_n: u64,
    est_max: f64,
    outage: Option<[f64; 2]>,
    out_sq: f64,
    out_n: u64,
    out_max: f64,
    out_nees: f64,
}

impl RunStats {
    /// Starts measuring `v`, applying the options' GPS outage to its sensors.
    fn new(v: &mut HeadlessVessel, options: RunOptions) -> Self {
        if let Some([from, length]) = options.gps_outage_s {
            v.sensors_mut().gps_outage(from, length);
        }
        Self {
            kills: 0,
            was_killed: false,
            distance_sailed_m: 0.0,
            last: v.navigation().q,
            max_slack_n: 0.0,
            est_sq: 0.0,
            est_h_sq: 0.0,
            est_n: 0,
            est_max: 0.0,
            outage: options.gps_outage_s,
            out_sq: 0.0,
            out_n: 0,
            out_max: 0.0,
            out_nees: 0.0,
        }
    }

    fn observe(&mut self, v: &HeadlessVessel) {
        let q = v.navigation().q;
        if let Some(e) = v.stack().navigator().planar_motion() {
            let d2 = (e.q.x - q.x).powi(2) + (e.q.y - q.y).powi(2);
            self.est_sq += d2;
            self.est_max = self.est_max.max(d2.sqrt());
            self.est_h_sq += wrap_angle(e.q.z - q.z).powi(2);
            self.est_n += 1;
            let t = v.time_s();
            if self
                .outage
                .is_some_and(|[from, length]| (from..from + length).contains(&t))
            {
                self.out_sq += d2;
                self.out_n += 1;
                self.out_max = self.out_max.max(d2.sqrt());
                if let Some((_, p)) = v.stack().navigator().estimate() {
                    let e = nalgebra::Vector2::new(e.q.x - q.x, e.q.y - q.y);
                    let p2 = p.fixed_view::<2, 2>(0, 0).into_owned();
                    if let Some(inv) = p2.try_inverse() {
                        self.out_nees += e.dot(&(inv * e));
                    }
                }
            }
        }
        self.distance_sailed_m += (q.xy() - self.last.xy()).norm();
        self.last = q;
        let killed = matches!(
            v.stack().safety_state(),
            crate::safety::SafetyState::Killed(_)
        );
        if killed && !self.was_killed {
            self.kills += 1;
        }
        self.was_killed = killed;
        if let Some(a) = v.stack().last_allocation() {
            self.max_slack_n = self.max_slack_n.max(a.slack[0].hypot(a.slack[1]));
        }
    }

    /// The report with what every task has; the task fills in its own.
    fn report(
        &self,
        task: Task,
        seed: u64,
        duration_s: f64,
        env: &EnvironmentConfig,
        v: &HeadlessVessel,
    ) -> ScoreReport {
        let n = self.est_n.max(1) as f64;
        ScoreReport {
            task: task.name(),
            seed,
            success: false,
            score: f64::NAN,
            duration_s,
            wind_speed_mps: env.wind_speed_mps,
            wind_from_deg: env.wind_from_deg,
            current_mps: env.current_north_mps.hypot(env.current_east_mps),
            kills: self.kills,
            vision: v.vision().map(VisionMode::name),
            settled_max_distance_m: None,
            settled_max_heading_error_deg: None,
            settled_rms_distance_m: None,
            min_pose_errors: None,
            completion_time_s: None,
            buoys: None,
            collisions: None,
            gates_passed: None,
            min_clearance_m: None,
            pinger_range_depth_m: None,
            time_to_1m_s: None,
            final_error_m: None,
            pinger_estimate_error_m: None,
            pings_fixes_fused: None,
            td_reports: None,
            code_decoded_truth: None,
            docked_s: None,
            wrong_bay: None,
            tasks_passed: None,
            mission_aborted: v.stack().mission_status().aborted,
            distance_sailed_m: self.distance_sailed_m,
            max_slack_n: self.max_slack_n,
            navigation: match v.stack().navigation_source() {
                crate::config::NavigationSource::Estimate => "estimate",
                crate::config::NavigationSource::Truth => "truth",
            },
            estimate_rms_error_m: (self.est_sq / n).sqrt(),
            estimate_max_error_m: self.est_max,
            estimate_rms_heading_error_deg: (self.est_h_sq / n).sqrt().to_degrees(),
            estimator_gps_resets: v.stack().navigator().stats().gps_resets,
            gps_outage_s: self.outage,
            outage_rms_error_m: (self.out_n > 0).then(|| (self.out_sq / self.out_n as f64).sqrt()),
            outage_max_error_m: (self.out_n > 0).then_some(self.out_max),
            outage_position_nees: (self.out_n > 0).then(|| self.out_nees / self.out_n as f64),
            beam_updates: {
                let b = v.stack().navigator().stats().beams;
                b.updates - b.rejected
            },
        }
    }
}

/// The obstacle field's time limit, s.
pub const OBSTACLE_FIELD_LIMIT_S: f64 = 480.0;

/// The obstacle field of `seed` (see [`crate::sim::courses::obstacle_field`]): the vessel,
/// armed, is sent one waypoint mission through the entry gate's centre and the exit gate's
/// centre to a point 8 m beyond; it sees the field with its cameras (detections drawn from
/// the world with the measured noise), maps it and plans round it on its own estimate.
/// Success: no kill, both gates passed between their buoys, no contact with any buoy, and
/// the last point reached within the limit. Score: the time to reach it (lower is better).
fn obstacle_field(
    seed: u64,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    use crate::sim::courses::{ENTRY_NORTH_M, EXIT_NORTH_M};
    let (spec, buoys) = crate::sim::courses::obstacle_field(seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut referee = referee_of(&spec, &settings);
    let mut v = armed_with_cameras(spec, env, settings, seed, options.vision)?;
    let point = |north_m: f64| {
        Waypoint::Local(LocalWaypoint {
            north_m,
            east_m: 0.0,
            yaw_rad: None,
        })
    };
    let waypoints = vec![
        point(ENTRY_NORTH_M),
        point(EXIT_NORTH_M),
        point(EXIT_NORTH_M + 8.0),
    ];
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints { waypoints },
    })?;
    let mut common = RunStats::new(&mut v, options);
    referee.begin("waypoints", v.time_s(), None);
    let mut completion_time_s = None;
    // Until the last point is reached (the run ends there) or the limit.
    while v.time_s() < OBSTACLE_FIELD_LIMIT_S && completion_time_s.is_none() {
        v.step();
        common.observe(&v);
        referee.observe(v.time_s(), &v.world().vessels()[0].pose());
        if v.stack().mission_status().arrived {
            completion_time_s = Some(v.time_s());
        }
    }
    let gates_passed = referee.passed.len() as u32;
    let base = common.report(Task::ObstacleField, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0
            && referee.contacts.count == 0
            && referee.gate_order() == [0, 1]
            && completion_time_s.is_some(),
        score: completion_time_s.unwrap_or(OBSTACLE_FIELD_LIMIT_S),
        completion_time_s,
        buoys: Some(buoys),
        collisions: Some(referee.contacts.count),
        gates_passed: Some(gates_passed),
        min_clearance_m: Some(referee.contacts.min_clearance_m),
        ..base
    })
}

/// The acoustic task's time limit, s.
pub const ACOUSTIC_LIMIT_S: f64 = 300.0;
/// The acoustic task: how long the vessel must then hold over the pinger, s.
pub const ACOUSTIC_HOLD_S: f64 = 30.0;

/// The hydroacoustic course of `seed` (see [`crate::sim::courses::acoustic_course`]): the
/// vessel, armed, is sent a find-pinger mission at once; it hears the pinger through its four
/// simulated hydrophones, locates it on its own estimate and goes to it. The run ends
/// [`ACOUSTIC_HOLD_S`] after the hull's centre first comes within 1 m of the pinger's surface
/// position, or at the limit. Score (VRX's): the time to within 1 m (the limit if never).
/// Success: no kill and the final distance within 1 m.
fn acoustic(
    seed: u64,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    let spec = crate::sim::courses::acoustic_course(seed)?;
    let pinger = spec
        .file()
        .pinger
        .clone()
        .context("the acoustic course has a pinger")?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut v = HeadlessVessel::new(spec, env, settings, seed)?;
    v.enable_acoustics(seed);
    v.command(&Command::Arm)?;
    v.command(&Command::Mission {
        mission: MissionSpec::FindPinger,
    })?;
    let mut common = RunStats::new(&mut v, options);
    let start = v.navigation().q;
    let range = (start.x - pinger.north_m).hypot(start.y - pinger.east_m);
    let distance = |v: &HeadlessVessel| {
        let q = v.navigation().q;
        (q.x - pinger.north_m).hypot(q.y - pinger.east_m)
    };
    let mut time_to_1m_s = None;
    while v.time_s() < ACOUSTIC_LIMIT_S
        && time_to_1m_s.is_none_or(|t: f64| v.time_s() < t + ACOUSTIC_HOLD_S)
    {
        v.step();
        common.observe(&v);
        if time_to_1m_s.is_none() && distance(&v) < 1.0 {
            time_to_1m_s = Some(v.time_s());
        }
    }
    let final_error = distance(&v);
    let tracker = v.stack().acoustics();
    let stats = tracker.stats();
    let estimate_error = tracker
        .estimate()
        .map(|e| (e.position_ned_m.x - pinger.north_m).hypot(e.position_ned_m.y - pinger.east_m));
    let base = common.report(Task::Acoustic, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0 && final_error < 1.0,
        score: time_to_1m_s.unwrap_or(ACOUSTIC_LIMIT_S),
        pinger_range_depth_m: Some([range, pinger.depth_m]),
        time_to_1m_s,
        final_error_m: Some(final_error),
        pinger_estimate_error_m: estimate_error,
        pings_fixes_fused: Some([stats.pings, stats.fixes, stats.fused]),
        ..base
    })
}

/// The navigation task's time limit, s.
pub const NAVIGATION_LIMIT_S: f64 = 240.0;

/// The navigation course of `seed` (see [`crate::sim::courses::navigation_course`]): the
/// vessel, armed, is sent a gates mission for two gates and nothing else; it finds the gates
/// with its cameras (detections drawn from the world with the measured noise), on its own
/// estimate. The run ends 5 s after the task reports it is done, or at the limit. Success: no
/// kill, no contact with a buoy, the true track through gate 1 and then gate 2 (red to port),
/// and `$RXGAT` with entrance 1 and exit 2 reported. Score: the time the second gate was
/// passed (lower is better; the limit if never).
fn navigation(
    seed: u64,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    let (spec, _) = crate::sim::courses::navigation_course(seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut log = TdLog::new(&settings);
    let mut referee = referee_of(&spec, &settings);
    let mut v = armed_with_cameras(spec, env, settings, seed, options.vision)?;
    v.command(&Command::Mission {
        mission: MissionSpec::Gates { gates: 2 },
    })?;
    let mut common = RunStats::new(&mut v, options);
    referee.begin("gates", v.time_s(), None);
    let mut done_s: Option<f64> = None;
    while v.time_s() < NAVIGATION_LIMIT_S && done_s.is_none_or(|t| v.time_s() < t + 5.0) {
        v.step();
        common.observe(&v);
        referee.observe(v.time_s(), &v.world().vessels()[0].pose());
        for report in log.take(&mut v, &mut referee)? {
            if let crate::robotx::Report::Gates { .. } = report {
                done_s.get_or_insert(v.time_s());
            }
        }
    }
    // The second gate's time, if passed after the first.
    let last_gate_s = (referee.gate_order() == [0, 1]).then(|| referee.passed[1].1);
    let base = common.report(Task::Navigation, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0
            && referee.contacts.count == 0
            && last_gate_s.is_some()
            && referee.gates_reported == Some((1, 2)),
        score: last_gate_s.unwrap_or(NAVIGATION_LIMIT_S),
        completion_time_s: last_gate_s,
        collisions: Some(referee.contacts.count),
        gates_passed: Some(referee.passed.len() as u32),
        min_clearance_m: Some(referee.contacts.min_clearance_m),
        td_reports: Some(log.lines()),
        ..base
    })
}

/// The scan-the-code task's time limit, s.
pub const SCAN_CODE_LIMIT_S: f64 = 180.0;

/// The scan-the-code course of `seed` (see [`crate::sim::courses::scan_code_course`]): the
/// vessel, armed, is sent a scan-code mission and nothing else; it finds the light buoy with
/// its cameras, watches it from 12 m and decodes its lamp. The run ends 2 s after the report
/// or at the limit. Success: no kill, no contact with the buoy, and the `$RXCOD` pattern equal
/// to the buoy's sequence. Score: the time of the report (the limit if none).
fn scan_code(
    seed: u64,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    let (spec, _) = crate::sim::courses::scan_code_course(seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut log = TdLog::new(&settings);
    let mut referee = referee_of(&spec, &settings);
    let mut v = armed_with_cameras(spec, env, settings, seed, options.vision)?;
    v.command(&Command::Mission {
        mission: MissionSpec::ScanCode,
    })?;
    let mut common = RunStats::new(&mut v, options);
    referee.begin("scan_code", v.time_s(), None);
    let mut reported_s: Option<f64> = None;
    while v.time_s() < SCAN_CODE_LIMIT_S && reported_s.is_none_or(|t| v.time_s() < t + 2.0) {
        v.step();
        common.observe(&v);
        referee.observe(v.time_s(), &v.world().vessels()[0].pose());
        for report in log.take(&mut v, &mut referee)? {
            if let crate::robotx::Report::Code { .. } = &report {
                reported_s.get_or_insert(v.time_s());
            }
        }
    }
    let base = common.report(Task::ScanCode, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0 && referee.contacts.count == 0 && referee.code_correct(),
        score: reported_s.unwrap_or(SCAN_CODE_LIMIT_S),
        completion_time_s: reported_s,
        collisions: Some(referee.contacts.count),
        min_clearance_m: Some(referee.contacts.min_clearance_m),
        code_decoded_truth: Some([
            referee.code_reported.clone().unwrap_or_default(),
            referee.code_truth().unwrap_or_default().to_owned(),
        ]),
        td_reports: Some(log.lines()),
        ..base
    })
}

/// The docking task's time limit, s.
pub const DOCKING_LIMIT_S: f64 = 300.0;
/// Docking: how long the hull must stay wholly inside the bay, s.
pub use crate::sim::referee::DOCKED_FOR_S;

/// The Technical Director sentences a headless run's tasks sent, stamped with the
/// simulation's clock.
#[derive(Debug, Clone)]
struct TdLog {
    team: String,
    sentences: Vec<String>,
}

impl TdLog {
    fn new(settings: &VesselSettings) -> Self {
        Self {
            team: settings.get().robotx.team.clone(),
            sentences: Vec::new(),
        }
    }

    /// The reports `v`'s stack produced since the last call, each encoded and kept and
    /// shown to `referee`.
    fn take(
        &mut self,
        v: &mut HeadlessVessel,
        referee: &mut Referee,
    ) -> anyhow::Result<Vec<crate::robotx::Report>> {
        let reports = v.stack_mut().take_robotx_reports();
        let at = crate::robotx::CivilTime::from_unix_ns((v.time_s() * 1e9) as i64, 0);
        for report in &reports {
            self.sentences
                .push(crate::robotx::encode(&self.team, &at, report)?);
            referee.on_report(report);
        }
        Ok(reports)
    }

    /// The sentences without their line ends.
    fn lines(&self) -> Vec<String> {
        self.sentences
            .iter()
            .map(|r| r.trim_end().to_owned())
            .collect()
    }
}

/// The referee of a hull of `settings` in `spec`.
fn referee_of(spec: &WorldSpec, settings: &VesselSettings) -> Referee {
    let hull = settings.get().hull;
    Referee::new(spec, hull.length_m, hull.beam_m)
}

/// A vessel in `spec` with its cameras seeing as `vision` says, armed.
fn armed_with_cameras(
    spec: WorldSpec,
    env: EnvironmentConfig,
    settings: VesselSettings,
    seed: u64,
    vision: VisionMode,
) -> anyhow::Result<HeadlessVessel> {
    let mut v = HeadlessVessel::new(spec, env, settings, seed)?;
    v.enable_cameras(vision, seed)
        .map_err(|e| anyhow::anyhow!("cameras: {e}"))?;
    v.command(&Command::Arm)?;
    Ok(v)
}

/// The docking course of `seed` (see [`crate::sim::courses::docking_course`]): the vessel,
/// armed, is sent a dock mission for the wanted bay's colour and symbol; it finds the placards
/// with its cameras (detections drawn from the world with the measured noise, mislabels
/// included), identifies the bay, docks and backs out. The run ends when the hull has left
/// the bays after docking, or at the limit. Success: no kill, no contact with the wall or a
/// finger, the whole hull inside the wanted bay for [`DOCKED_FOR_S`] without a break and
/// never inside another, `$RXDOK` with the wanted colour and symbol, and out again. Score: the
/// time it was out (the limit if never).
fn docking(
    seed: u64,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    let (spec, dock) = crate::sim::courses::docking_course(seed)?;
    let (_, colour, symbol) = dock.placards[dock.wanted];
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut log = TdLog::new(&settings);
    let mut referee = referee_of(&spec, &settings);
    let mut v = armed_with_cameras(spec, env, settings, seed, options.vision)?;
    v.command(&Command::Mission {
        mission: MissionSpec::Dock { colour, symbol },
    })?;
    let mut common = RunStats::new(&mut v, options);
    referee.begin("dock", v.time_s(), Some((colour, symbol)));
    let mut out_s = None;
    while v.time_s() < DOCKING_LIMIT_S && out_s.is_none() {
        v.step();
        common.observe(&v);
        let t = v.time_s();
        let pose = v.world().vessels()[0].pose();
        referee.observe(t, &pose);
        let out = dock.spec.frame_of(NorthEast {
            north_m: pose.north_m,
            east_m: pose.east_m,
        });
        let docked = referee.wanted_bay().is_some_and(|(s, _)| s >= DOCKED_FOR_S);
        if docked && out.1 > dock.spec.finger_m + 1.0 {
            out_s = Some(t);
        }
        log.take(&mut v, &mut referee)?;
    }
    let (docked_s, wrong_bay) = referee.wanted_bay().unwrap_or((0.0, false));
    let base = common.report(Task::Docking, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0
            && referee.contacts.count == 0
            && docked_s >= DOCKED_FOR_S
            && !wrong_bay
            && referee.dock_reported == Some((colour, symbol))
            && out_s.is_some(),
        score: out_s.unwrap_or(DOCKING_LIMIT_S),
        completion_time_s: out_s,
        collisions: Some(referee.contacts.count),
        min_clearance_m: Some(referee.contacts.min_clearance_m),
        docked_s: Some(docked_s),
        wrong_bay: Some(wrong_bay),
        td_reports: Some(log.lines()),
        ..base
    })
}

/// The full course's time limit, s.
pub const FULL_LIMIT_S: f64 = 900.0;

/// The full course of `seed` (see [`crate::sim::courses::full_course`]): the vessel, armed,
/// is sent one course mission (the dock bay's colour and symbol), and runs the four tasks
/// one after another on its own perception: through the two gates, reading the light buoy,
/// docking and backing out, then finding the pinger. The run ends 30 s after the hull first
/// comes within 1 m of the pinger's surface position, or at the limit. Each task is judged as
/// in its own run; success is all four with no kill. Score: the time the pinger was reached
/// (the limit if never). `tasks_passed` counts the tasks done right.
fn full(seed: u64, settings: VesselSettings, options: RunOptions) -> anyhow::Result<ScoreReport> {
    let (spec, _, _, dock) = crate::sim::courses::full_course(seed)?;
    let (_, colour, symbol) = dock.placards[dock.wanted];
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let mut log = TdLog::new(&settings);
    let mut referee = referee_of(&spec, &settings);
    let mut v = armed_with_cameras(spec, env, settings, seed, options.vision)?;
    v.enable_acoustics(seed);
    v.command(&Command::Mission {
        mission: MissionSpec::Course { colour, symbol },
    })?;
    let mut common = RunStats::new(&mut v, options);
    referee.begin("course", v.time_s(), Some((colour, symbol)));
    let mut time_to_1m_s: Option<f64> = None;
    while v.time_s() < FULL_LIMIT_S && time_to_1m_s.is_none_or(|t| v.time_s() < t + ACOUSTIC_HOLD_S)
    {
        v.step();
        common.observe(&v);
        let t = v.time_s();
        referee.observe(t, &v.world().vessels()[0].pose());
        let dock_reported = referee.dock_reported == Some((colour, symbol));
        if time_to_1m_s.is_none()
            && dock_reported
            && referee.pinger_distance_m().is_some_and(|d| d < 1.0)
        {
            time_to_1m_s = Some(t);
        }
        log.take(&mut v, &mut referee)?;
    }
    let final_error = referee.pinger_distance_m().unwrap_or(f64::INFINITY);
    let (docked_s, wrong_bay) = referee.wanted_bay().unwrap_or((0.0, false));
    let tasks = [
        referee.gate_order() == [0, 1] && referee.gates_reported == Some((1, 2)),
        referee.code_correct(),
        docked_s >= DOCKED_FOR_S && !wrong_bay && referee.dock_reported == Some((colour, symbol)),
        final_error < 1.0,
    ];
    let base = common.report(Task::Full, seed, v.time_s(), &env, &v);
    Ok(ScoreReport {
        success: common.kills == 0 && referee.contacts.count == 0 && tasks.iter().all(|t| *t),
        score: time_to_1m_s.unwrap_or(FULL_LIMIT_S),
        completion_time_s: time_to_1m_s,
        tasks_passed: Some(tasks),
        gates_passed: Some(referee.passed.len() as u32),
        collisions: Some(referee.contacts.count),
        min_clearance_m: Some(referee.contacts.min_clearance_m),
        docked_s: Some(docked_s),
        wrong_bay: Some(wrong_bay),
        code_decoded_truth: Some([
            referee.code_reported.clone().unwrap_or_default(),
            referee.code_truth().unwrap_or_default().to_owned(),
        ]),
        final_error_m: Some(final_error),
        time_to_1m_s,
        td_reports: Some(log.lines()),
        ..base
    })
}

/// The world `task` of `seed` is scored in, and for a docking task the bay it asks for
/// (station keeping and wayfinding run in the default world).
pub fn course(
    task: Task,
    seed: u64,
) -> anyhow::Result<(
    WorldSpec,
    Option<(shared::messages::Colour, shared::messages::Symbol)>,
)> {
    use crate::sim::courses;
    let bay = |dock: &courses::CourseDock| {
        let (_, colour, symbol) = dock.placards[dock.wanted];
        Some((colour, symbol))
    };
    Ok(match task {
        Task::StationKeeping | Task::Wayfinding => (WorldSpec::default_world(), None),
        Task::ObstacleField => (courses::obstacle_field(seed)?.0, None),
        Task::Acoustic => (courses::acoustic_course(seed)?, None),
        Task::Navigation => (courses::navigation_course(seed)?.0, None),
        Task::ScanCode => (courses::scan_code_course(seed)?.0, None),
        Task::Docking => {
            let (spec, dock) = courses::docking_course(seed)?;
            (spec, bay(&dock))
        }
        Task::Full => {
            let (spec, _, _, dock) = courses::full_course(seed)?;
            (spec, bay(&dock))
        }
    })
}

/// Run `task` drawn from `seed` in `spec` with `settings` (the obstacle field and the
/// acoustic task draw their own courses from the seed and ignore `spec`).
pub fn run(
    task: Task,
    seed: u64,
    spec: WorldSpec,
    settings: VesselSettings,
) -> anyhow::Result<ScoreReport> {
    run_with(task, seed, spec, settings, RunOptions::default())
}

/// [`run`] with `options`.
pub fn run_with(
    task: Task,
    seed: u64,
    spec: WorldSpec,
    settings: VesselSettings,
    options: RunOptions,
) -> anyhow::Result<ScoreReport> {
    match task {
        Task::ObstacleField => return obstacle_field(seed, settings, options),
        Task::Acoustic => return acoustic(seed, settings, options),
        Task::Navigation => return navigation(seed, settings, options),
        Task::ScanCode => return scan_code(seed, settings, options),
        Task::Docking => return docking(seed, settings, options),
        Task::Full => return full(seed, settings, options),
        Task::StationKeeping | Task::Wayfinding => {}
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5c0_7e5);
    let env = weather(&mut rng);
    let spawn = spec.spawn(0);
    let start = NorthEast {
        north_m: spawn.north_m,
        east_m: spawn.east_m,
    };
    let goals: Vec<LocalWaypoint> = match task {
        Task::StationKeeping => vec![goal_near(&mut rng, start, 5.0, 10.0)],
        Task::Wayfinding
        | Task::ObstacleField
        | Task::Acoustic
        | Task::Navigation
        | Task::ScanCode
        | Task::Docking
        | Task::Full => (0..4)
            .map(|_| goal_near(&mut rng, start, 10.0, 40.0))
            .collect(),
    };
    let mut v = HeadlessVessel::new(spec, env, settings, seed)?;
    v.command(&Command::Arm)?;
    let mission = match task {
        Task::StationKeeping => MissionSpec::StationKeep {
            position: Some(Waypoint::Local(goals[0])),
        },
        Task::Wayfinding
        | Task::ObstacleField
        | Task::Acoustic
        | Task::Navigation
        | Task::ScanCode
        | Task::Docking
        | Task::Full => MissionSpec::Waypoints {
            waypoints: goals.iter().copied().map(Waypoint::Local).collect(),
        },
    };
    v.command(&Command::Mission { mission })?;

    let duration_s = match task {
        Task::StationKeeping => STATION_KEEPING_S,
        Task::Wayfinding
        | Task::ObstacleField
        | Task::Acoustic
        | Task::Navigation
        | Task::ScanCode
        | Task::Docking
        | Task::Full => WAYFINDING_LIMIT_S,
    };
    let errors = |v: &HeadlessVessel, g: &LocalWaypoint| {
        let q = v.navigation().q;
        let d = (q.x - g.north_m).hypot(q.y - g.east_m);
        let h = wrap_angle(q.z - g.yaw_rad.unwrap_or(q.z)).abs();
        (d, h)
    };
    let mut sum_e = 0.0;
    let mut samples = 0u64;
    let mut min_e = vec![f64::INFINITY; goals.len()];
    let (mut settled_max_d, mut settled_max_h, mut settled_sq, mut settled_n) =
        (0.0f64, 0.0f64, 0.0, 0u64);
    let mut common = RunStats::new(&mut v, options);
    let mut completion_time_s = None;
    v.run_for(duration_s, |v| {
        common.observe(v);
        let t = v.time_s();
        match task {
            Task::StationKeeping => {
                let (d, h) = errors(v, &goals[0]);
                sum_e += pose_error(d, h);
                samples += 1;
                if t > duration_s - SETTLED_WINDOW_S {
                    settled_max_d = settled_max_d.max(d);
                    settled_max_h = settled_max_h.max(h);
                    settled_sq += d * d;
                    settled_n += 1;
                }
            }
            Task::Wayfinding
            | Task::ObstacleField
            | Task::Acoustic
            | Task::Navigation
            | Task::ScanCode
            | Task::Docking
            | Task::Full => {
                for (m, g) in min_e.iter_mut().zip(&goals) {
                    let (d, h) = errors(v, g);
                    *m = m.min(pose_error(d, h));
                }
                let status = v.stack().mission_status();
                if completion_time_s.is_none() && status.arrived {
                    completion_time_s = Some(t);
                }
            }
        }
    });

    let base = common.report(task, seed, duration_s, &env, &v);
    Ok(match task {
        Task::StationKeeping => ScoreReport {
            success: common.kills == 0
                && settled_max_d <= 1.0
                && settled_max_h <= 10f64.to_radians(),
            score: sum_e / samples.max(1) as f64,
            settled_max_distance_m: Some(settled_max_d),
            settled_max_heading_error_deg: Some(settled_max_h.to_degrees()),
            settled_rms_distance_m: Some((settled_sq / settled_n.max(1) as f64).sqrt()),
            ..base
        },
        Task::Wayfinding
        | Task::ObstacleField
        | Task::Acoustic
        | Task::Navigation
        | Task::ScanCode
        | Task::Docking
        | Task::Full => ScoreReport {
            success: common.kills == 0
                && completion_time_s.is_some()
                && min_e.iter().all(|&e| e < 1.0),
            score: min_e.iter().sum::<f64>() / min_e.len() as f64,
            min_pose_errors: Some(min_e),
            completion_time_s,
            ..base
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_error_is_vrx_s() {
        assert_eq!(pose_error(0.0, 0.3), 0.3);
        assert!((pose_error(2.0, 1.0) - (2.0 + 0.5625)).abs() < 1e-12);
        assert_eq!(pose_error(1.0, -0.2), pose_error(1.0, 0.2));
    }
}
