//! One vessel's onboard stack wired together, stepped by time: heartbeats, operator commands
//! and the navigation solution in; thruster demands and telemetry out. The e-stop
//! ([`crate::safety`]) gates everything. Below it, either RobotX remote operation (an operator's
//! thruster set points) or autonomy: the mission ([`crate::mission`]) gives a reference, the
//! tracking law of eq. 7 ([`crate::control`]) turns it into a generalised force τ, the SQP
//! allocator ([`crate::allocation`]) into thrust and steering per thruster, and the inverse of
//! eq. 17 ([`crate::thrust`]) into propeller speeds at the measured inflow.
//!
//! Two clocks are passed in: link time (monotonic seconds, for everything the radio link
//! decides: heartbeat loss, remote set-point lapse) and the vessel's own time (simulated or
//! real) for control. On a real boat they are the same clock.
//!
//! Mode rules: a mission command starts autonomy and cancels any remote set point; a remote set
//! point ends the mission; a kill ends both, and a re-armed vessel idles until told what to do.

use shared::geodesy::{Geodetic, LocalNed};
use shared::keys::VesselId;
use shared::messages::{
    Command, DriveMode, EstimatorHealth, GeodeticPosition, Health, Heartbeat, KillReason,
    NorthEast, SensorInnovations, StateSource, ThrusterSetpoint, ThrusterStatus,
};
use shared::mission::{Geofence, MissionSpec, MissionStatus};

use crate::allocation::{Allocation, AllocationError, ThrustAllocator, ThrusterGeometry};
use crate::config::{NavigationSource, VesselSettings};
use crate::control::{PlanarMotion, RiccatiError, TrackingController};
use crate::estimation::navigator::Navigator;
use crate::guidance::route::RoutePlanner;
use crate::guidance::trajectory::Pose2;
use crate::mapping::ObstacleMap;
use crate::mission::{Mission, MissionRefusal};
use crate::safety::{AfterKill, ArmRefusal, HeartbeatMonitor, SafetyState};
use crate::sim::sensors::Readings;
use crate::thrust::{PropellerModel, ThrusterDemand, ThrusterReading};
use crate::vision::pipeline::VisionDetection;

/// Why a command was refused; nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRefusal {
    /// Arming was refused by the e-stop monitor.
    #[error("cannot arm: {0}")]
    Arm(#[from] ArmRefusal),
    /// Driving commands while not armed.
    #[error("not armed ({state}): arm before driving")]
    NotArmed {
        /// Where the monitor is.
        state: &'static str,
    },
    /// Not one set point per thruster.
    #[error("expected 2 thruster set points (left, right), got {got}")]
    ThrusterCount {
        /// How many came.
        got: usize,
    },
    /// A set point outside what the thruster can do.
    #[error("thruster {index}: {what} {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// 0 left, 1 right.
        index: usize,
        /// Which quantity.
        what: &'static str,
        /// The value sent.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// The mission was refused.
    #[error("mission refused: {0}")]
    Mission(#[from] MissionRefusal),
}

/// Why the stack cannot be built from its settings.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    /// The LQR design failed.
    #[error("tracking controller: {0}")]
    Control(#[from] RiccatiError),
    /// The allocator could not be built.
    #[error("thrust allocator: {0}")]
    Allocation(#[from] AllocationError),
    /// The obstacle map or the planner could not be built.
    #[error("{0}")]
    Mapping(String),
}

/// Where the vessel operates: its NED datum and the geofence missions must stay inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// Origin of the NED frame.
    pub datum: GeodeticPosition,
    /// The operating area.
    pub geofence: Geofence,
    /// True in the simulator.
    pub simulated: bool,
    /// The Earth's magnetic field m^n here (north, east, down), µT.
    pub magnetic_field_ned_ut: [f64; 3],
}

impl Site {
    /// The site of a simulated world.
    pub fn simulated(spec: &crate::sim::world::WorldSpec) -> Self {
        let f = spec.file();
        Self {
            datum: f.datum,
            geofence: Geofence(f.geofence.clone()),
            simulated: true,
            magnetic_field_ned_ut: f.magnetic_field_ned_ut,
        }
    }
}

/// What the stack tells the thrusters at a control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorOutput {
    /// Motor and steering references, left then right.
    pub demands: [ThrusterDemand; 2],
    /// The e-stop contactor: closed only while armed.
    pub powered: bool,
    /// Commanded force, angle and speed, for telemetry.
    pub status: [ThrusterStatus; 2],
}

#[derive(Debug, Clone, Copy)]
struct RemoteSetpoint {
    thrusters: [ThrusterSetpoint; 2],
    received_link_s: f64,
}

/// The allocator searches the whole steering box for a demand it cannot meet only while the
/// reference moves no faster than this, m/s: at rest (on station, docked, at a survey or
/// approach point). At 0.5 m/s, which took in the dock bay's entry and exit, the navigator's
/// NEES test failed at the square's first corner (`ThrustAllocator::set_holding`) ...
pub const HOLDING_SPEED_MPS: f64 = 0.05;
/// ... and turns no faster than this, rad/s.
pub const HOLDING_YAW_RATE_RADPS: f64 = 0.02;

/// A pinger estimate nearer than this to the vessel is not stopped on before the vessel has
/// heard the pinger from places [`PROBE_SPAN_M`] apart, m.
pub const PROBE_NEAR_M: f64 = 6.0;
/// See [`PROBE_NEAR_M`], m.
pub const PROBE_SPAN_M: f64 = 5.0;
/// How far along the latest fix's bearing the vessel goes to hear the pinger from elsewhere
/// when the estimate is not yet trusted, m.
pub const PROBE_M: f64 = 10.0;

/// One vessel's onboard stack.
#[derive(Debug)]
pub struct VesselStack {
    id: VesselId,
    settings: VesselSettings,
    site: Site,
    safety: HeartbeatMonitor,
    propellers: [PropellerModel; 2],
    controller: TrackingController,
    allocator: ThrustAllocator,
    mission: Mission,
    navigator: Navigator,
    remote: Option<RemoteSetpoint>,
    nav: Option<PlanarMotion>,
    /// A kill paused the mission (`safety.after_kill = "resume"`): the re-arm resumes it.
    paused_by_kill: bool,
    autonomous_last_step: bool,
    allocation: Option<Allocation>,
    output: ActuatorOutput,
    map: ObstacleMap,
    map_link: crate::mapping::link::MapDeltas,
    route: RoutePlanner,
    /// Vessel time of the next check of the plan against the map, s.
    next_route_check_s: f64,
    /// When `map_update` last brought the planner's hulls up to date, s.
    hulls_updated_s: f64,
    /// The hydrophones' processing and the pinger's estimate (§2.9).
    acoustics: crate::acoustics::PingerTracker,
    /// Where a find-pinger mission was last sent.
    pinger_goal: Option<NorthEast>,
    /// Whether that was a probe along a ping's bearing (see [`PROBE_M`]).
    pinger_probe: bool,
    /// Where the vessel was at the first ping fused since the task began, and the farthest
    /// it has heard one from there since, m.
    pinger_heard: Option<(NorthEast, f64)>,
    /// What the cameras have found, as tracks (for the task behaviours).
    objects: crate::tasks::objects::ObjectTracker,
    /// The gates task, while a gates mission runs.
    gates: Option<crate::tasks::gates::GateRun>,
    /// Scan the code, while its mission runs.
    scan: Option<crate::tasks::light::ScanCode>,
    /// Docking, while its mission runs.
    dock: Option<crate::tasks::dock::DockRun>,
    /// The full course's tasks still to run after the present one.
    course: Option<std::collections::VecDeque<MissionSpec>>,
    /// What this mission's tasks have reported, for people (see `Report::summary`).
    reported: Vec<String>,
    /// The lamp as the last detection period saw it, and when, until the scan takes it.
    lamp: Option<(f64, Option<shared::messages::Colour>)>,
    /// Task reports for the Technical Director, oldest first, until taken.
    robotx_reports: Vec<crate::robotx::Report>,
    /// The shore's last bulk-telemetry back-off (`Heartbeat::bulk_backoff`, clamped).
    bulk_backoff: u8,
    /// The battery monitor's last report.
    battery: Option<shared::messages::BatteryStatus>,
}

fn state_name(s: SafetyState) -> &'static str {
    match s {
        SafetyState::Disarmed => "disarmed",
        SafetyState::Armed => "armed",
        SafetyState::Killed(_) => "killed",
    }
}

impl VesselStack {
    /// A disarmed stack with its thrusters at rest, its controller designed and its allocator
    /// built for the configured control rate.
    pub fn new(id: VesselId, settings: VesselSettings, site: Site) -> Result<Self, StackError> {
        let c = settings.get();
        let dt_s = 1.0 / c.rates.control_hz;
        let controller = TrackingController::new(&c.hull, &c.tracking, dt_s)?;
        let allocator = ThrustAllocator::new(
            c.thrusters.map(|t| ThrusterGeometry::from_config(&t, dt_s)),
            c.allocation,
        )?;
        let frame = LocalNed::new(Geodetic::from(site.datum));
        let mission = Mission::new(site.geofence.clone(), frame, c.guidance, c.mission);
        let navigator = Navigator::new(
            c.estimator,
            c.sensors.imu_mount(),
            c.sensors.landmarks.camera(),
            nalgebra::Vector3::from(site.magnetic_field_ned_ut),
            Geodetic::from(site.datum),
        );
        let map = ObstacleMap::new(c.mapping.clone(), &c.cameras).map_err(StackError::Mapping)?;
        let route = RoutePlanner::new(c.planner.clone()).map_err(StackError::Mapping)?;
        let map_link =
            crate::mapping::link::MapDeltas::new(map.grid().size(), c.rates.map_budget_bytes);
        let acoustics = crate::acoustics::PingerTracker::new(&c.acoustics);
        let idle = ThrusterStatus {
            force_n: 0.0,
            angle_rad: 0.0,
            propeller_radps: 0.0,
        };
        Ok(Self {
            id,
            safety: HeartbeatMonitor::new(c.safety),
            propellers: c.thrusters.map(|t| PropellerModel::new(t.propeller)),
            controller,
            allocator,
            mission,
            navigator,
            settings,
            site,
            remote: None,
            nav: None,
            paused_by_kill: false,
            autonomous_last_step: false,
            allocation: None,
            output: ActuatorOutput {
                demands: [ThrusterDemand::default(); 2],
                powered: false,
                status: [idle; 2],
            },
            map,
            map_link,
            route,
            next_route_check_s: f64::NEG_INFINITY,
            hulls_updated_s: f64::NEG_INFINITY,
            acoustics,
            pinger_goal: None,
            pinger_probe: false,
            pinger_heard: None,
            objects: crate::tasks::objects::ObjectTracker::new(),
            gates: None,
            scan: None,
            dock: None,
            course: None,
            reported: Vec::new(),
            lamp: None,
            robotx_reports: Vec::new(),
            bulk_backoff: 0,
            battery: None,
        })
    }

    /// The validated configuration.
    pub fn settings(&self) -> &VesselSettings {
        &self.settings
    }

    /// The vessel's id.
    pub fn id(&self) -> &VesselId {
        &self.id
    }

    /// Where it operates.
    pub fn site(&self) -> &Site {
        &self.site
    }

    /// The e-stop state.
    pub fn safety_state(&self) -> SafetyState {
        self.safety.state()
    }

    /// The mission.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The navigation filter.
    pub fn navigator(&self) -> &Navigator {
        &self.navigator
    }

    /// The obstacle map.
    pub fn obstacle_map(&self) -> &ObstacleMap {
        &self.map
    }

    /// The hydrophones' processing and the pinger's estimate.
    pub fn acoustics(&self) -> &crate::acoustics::PingerTracker {
        &self.acoustics
    }

    /// One window of the four hydrophones, heard at the navigation filter's present pose (the
    /// window ends at most 20 ms before it). A fix that moves the pinger's estimate sends a
    /// find-pinger mission on to the new surface position.
    pub fn on_ping_window(
        &mut self,
        window: &crate::acoustics::signal::PingWindow,
    ) -> crate::acoustics::PingOutcome {
        use crate::estimation::models::{DOWN, EAST, NORTH, PITCH, ROLL, YAW};
        if !self.settings.get().acoustics.enabled {
            return crate::acoustics::PingOutcome::NoFix;
        }
        let Some((x, p)) = self.navigator.estimate() else {
            return crate::acoustics::PingOutcome::NoFix;
        };
        let pose = crate::acoustics::geometry::ArrayPose {
            position_ned_m: nalgebra::Vector3::new(x[NORTH], x[EAST], x[DOWN]),
            rpy_rad: [x[ROLL], x[PITCH], x[YAW]],
            position_cov: p.fixed_view::<3, 3>(NORTH, NORTH).into_owned(),
            rpy_std_rad: [ROLL, PITCH, YAW].map(|k| p[(k, k)].max(0.0).sqrt()),
        };
        let outcome = self.acoustics.on_window(window, &pose);
        if let crate::acoustics::PingOutcome::Fused(_, estimate) = outcome {
            let at = NorthEast {
                north_m: x[NORTH],
                east_m: x[EAST],
            };
            let (first, span) = self.pinger_heard.get_or_insert((at, 0.0));
            *span = span.max((at.north_m - first.north_m).hypot(at.east_m - first.east_m));
            self.seek_pinger(&estimate);
        }
        outcome
    }

    /// Sends a find-pinger mission to `estimate`'s surface position when it has moved by
    /// 0.3 m or a fifth of the way still to go since the mission was last sent (each new plan
    /// starts from rest: replanning on every ping's jitter would keep the vessel turning).
    ///
    /// An estimate within [`PROBE_NEAR_M`] of the vessel before it has heard the pinger from
    /// places [`PROBE_SPAN_M`] apart is not trusted: from one place the wavefront's curvature
    /// is all that ranges, and slipped cycles fit a shallow pinger a metre off as well as a
    /// far one (held-out acoustic seed 16 sat on such a fit for 300 s, the pinger 25 m away).
    /// The vessel goes [`PROBE_M`] along the latest fix's bearing instead, to hear the pinger
    /// from somewhere else, and keeps that goal until it has.
    fn seek_pinger(&mut self, estimate: &crate::acoustics::locator::PingerEstimate) {
        let Some(nav) = self.nav else {
            return;
        };
        let mut goal = NorthEast {
            north_m: estimate.position_ned_m.x,
            east_m: estimate.position_ned_m.y,
        };
        let to_go = (goal.north_m - nav.q.x).hypot(goal.east_m - nav.q.y);
        let unproven = to_go < PROBE_NEAR_M
            && self
                .pinger_heard
                .is_none_or(|(_, span)| span < PROBE_SPAN_M);
        let probe = self
            .acoustics
            .last_fix()
            .filter(|_| unproven)
            .map(|fix| fix.bearing_rad);
        if let Some(bearing) = probe {
            // A probe already under way is kept until the pinger has been heard from afar.
            if self.pinger_probe {
                return;
            }
            goal = NorthEast {
                north_m: nav.q.x + PROBE_M * bearing.cos(),
                east_m: nav.q.y + PROBE_M * bearing.sin(),
            };
        } else if let (Some(g), false) = (self.pinger_goal, self.pinger_probe) {
            let moved = (g.north_m - goal.north_m).hypot(g.east_m - goal.east_m);
            if moved < (0.2 * to_go).max(0.3) {
                return;
            }
        }
        let here = Pose2::of(&nav);
        if self.mission.kind() == shared::mission::MissionKind::FindPinger
            && self.mission.seek(here, goal).is_ok()
        {
            self.pinger_goal = Some(goal);
            self.pinger_probe = probe.is_some();
        }
    }

    /// The next `map` message at vessel time `time_s`: the grid's changes and a refresh
    /// within the link budget, and the planner's hulls (see [`crate::mapping::link`]).
    pub fn map_update(&mut self, time_s: f64) -> shared::messages::MapUpdate {
        // Idle, the route check does not run: bring the hulls up to date with the map here,
        // every few seconds (clustering the whole grid costs milliseconds).
        if time_s - self.hulls_updated_s >= crate::mapping::link::HULL_REFRESH_S {
            self.hulls_updated_s = time_s;
            if let Err(e) = self.route.update_map(self.map.grid(), self.map.revision()) {
                tracing::warn!(vessel = %self.id, "planner: {e}");
            }
        }
        let hulls: Vec<Vec<NorthEast>> = self
            .route
            .clusters()
            .iter()
            .map(|c| {
                c.hull
                    .iter()
                    .map(|p| NorthEast {
                        north_m: p.x,
                        east_m: p.y,
                    })
                    .collect()
            })
            .collect();
        let revision = self.route.map_revision().unwrap_or(0);
        let margin = self.route.config().obstacles.margin_m;
        self.map_link
            .next(self.map.grid(), time_s, (revision, &hulls), margin)
    }

    /// The planner (its clusters and cost grid).
    pub fn route_planner(&self) -> &RoutePlanner {
        &self.route
    }

    /// Camera `camera` delivered a frame's detections at vessel time `time_s` (every frame,
    /// also an empty one). When the map is due an update from this camera: with grid SLAM
    /// on and steering by the estimate, the frame's beams first correct the pose against the
    /// map as it stands (eq. 47); then the map takes the frame, placed by the corrected
    /// estimate (or, in simulation with navigation by truth, by `truth`: position and
    /// attitude). Before the filter has a pose and without truth, nothing is mapped.
    pub fn on_camera_frame(
        &mut self,
        camera: usize,
        time_s: f64,
        detections: &[VisionDetection],
        truth: Option<(nalgebra::Vector3<f64>, [f64; 3])>,
    ) {
        self.track_objects(camera, time_s, detections, truth);
        if !self.map.due(camera, time_s) {
            return;
        }
        let c = self.settings.get();
        let by_estimate = c.navigation == NavigationSource::Estimate;
        if by_estimate
            && c.slam.enabled
            && let (Some((x, _)), Some(rig)) = (self.navigator.estimate(), self.map.camera(camera))
        {
            let scan = crate::mapping::beams::measure(rig, &c.slam, [x[3], x[4]], detections);
            self.navigator
                .on_beams(time_s, &scan, self.map.grid(), &c.slam);
        }
        let pose = match (by_estimate, self.navigator.estimate()) {
            (false, _) => truth,
            (true, Some((x, _))) => {
                Some((nalgebra::Vector3::new(x[0], x[1], x[2]), [x[3], x[4], x[5]]))
            }
            (true, None) => None,
        };
        if let Some((position, rpy)) = pose {
            self.map.on_frame(camera, time_s, detections, position, rpy);
        }
    }

    /// Every ranged detection of camera `camera` at `time_s` joins the object tracks, placed
    /// from the camera's centre by the estimated pose (or by `truth` when steering by it).
    fn track_objects(
        &mut self,
        camera: usize,
        time_s: f64,
        detections: &[VisionDetection],
        truth: Option<(nalgebra::Vector3<f64>, [f64; 3])>,
    ) {
        use crate::tasks::objects::PlacedDetection;
        let c = self.settings.get();
        let Some(mount) = c.cameras.get(camera).map(|k| k.mount()) else {
            return;
        };
        let (position, rpy, pose_variance_m2) =
            match (c.navigation, self.navigator.estimate(), truth) {
                (NavigationSource::Estimate, Some((x, p)), _) => (
                    nalgebra::Vector3::new(x[0], x[1], x[2]),
                    [x[3], x[4], x[5]],
                    0.5 * (p[(0, 0)] + p[(1, 1)]),
                ),
                (NavigationSource::Truth, _, Some((position, rpy))) => (position, rpy, 0.0),
                _ => return,
            };
        let centre = crate::vision::camera::CameraPose::of(&mount, position, rpy).position_ned_m;
        let from = NorthEast {
            north_m: centre.x,
            east_m: centre.y,
        };
        for d in detections {
            if let Some(r) = &d.range {
                let placed = PlacedDetection::place(
                    d.class,
                    d.colour,
                    d.symbol,
                    from,
                    rpy[2] + d.bearing_rad,
                    r.range_m,
                    r.variance_m2,
                    pose_variance_m2,
                );
                self.objects.on_detection(time_s, &placed);
            }
        }
    }

    /// What the cameras have found.
    pub fn objects(&self) -> &crate::tasks::objects::ObjectTracker {
        &self.objects
    }

    /// The docking task, while a dock mission runs.
    pub fn dock_run(&self) -> Option<&crate::tasks::dock::DockRun> {
        self.dock.as_ref()
    }

    /// The gates task, while a gates mission runs.
    pub fn gate_run(&self) -> Option<&crate::tasks::gates::GateRun> {
        self.gates.as_ref()
    }

    /// A task's report: queued for the Technical Director and kept for the `mission` message.
    fn report(&mut self, report: crate::robotx::Report) {
        self.reported.push(report.summary());
        self.robotx_reports.push(report);
    }

    /// The task reports for the Technical Director since the last call, oldest first.
    pub fn take_robotx_reports(&mut self) -> Vec<crate::robotx::Report> {
        std::mem::take(&mut self.robotx_reports)
    }

    /// Steps the gates task while a gates mission runs, and follows its plan.
    fn run_gates(&mut self, time_s: f64, nav: &PlanarMotion) {
        use crate::tasks::gates::GateStep;
        if self.mission.kind() != shared::mission::MissionKind::Gates {
            self.gates = None;
            return;
        }
        let Some(run) = self.gates.as_mut() else {
            return;
        };
        let here = Pose2::of(nav);
        let finished = self.mission.progress_marks().0;
        self.objects.prune(time_s);
        let step = run.step(time_s, here, finished, self.objects.confirmed());
        match step {
            GateStep::Keep => {}
            GateStep::Go(points) => {
                if let Err(e) = self.mission.pursue(here, &points) {
                    self.gates = None;
                    self.mission.hold(here, format!("gates task: {e}"));
                }
            }
            GateStep::Done { entrance, exit } => {
                self.report(crate::robotx::Report::Gates { entrance, exit });
            }
        }
    }

    /// Steps the docking task while its mission runs, and follows its plan.
    fn run_dock(&mut self, time_s: f64, nav: &PlanarMotion) {
        use crate::tasks::dock::DockStep;
        if self.mission.kind() != shared::mission::MissionKind::Dock {
            self.dock = None;
            return;
        }
        let Some(dock) = self.dock.as_mut() else {
            return;
        };
        let here = Pose2::of(nav);
        let finished = self.mission.progress_marks().0;
        let result = match dock.step(time_s, here, finished, self.objects.tracks()) {
            DockStep::Keep => Ok(()),
            DockStep::Go(points) => self.mission.pursue(here, &points),
            DockStep::Astern(to) => self.mission.pursue_astern(here, to),
            DockStep::Report => {
                let (colour, symbol) = dock.target();
                self.report(crate::robotx::Report::Dock { colour, symbol });
                Ok(())
            }
        };
        if let Err(e) = result {
            self.dock = None;
            self.mission.hold(here, format!("docking: {e}"));
        }
    }

    /// Steps scan-the-code while its mission runs, and follows its plan.
    fn run_scan(&mut self, nav: &PlanarMotion) {
        use crate::tasks::light::ScanStep;
        let lamp = self.lamp.take();
        if self.mission.kind() != shared::mission::MissionKind::ScanCode {
            self.scan = None;
            return;
        }
        let Some(scan) = self.scan.as_mut() else {
            return;
        };
        let here = Pose2::of(nav);
        let finished = self.mission.progress_marks().0;
        match scan.step(here, finished, self.objects.confirmed(), lamp) {
            ScanStep::Keep => {}
            ScanStep::Go(watch) => {
                if let Err(e) = self.mission.pursue(here, &[watch]) {
                    self.scan = None;
                    self.mission.hold(here, format!("scan the code: {e}"));
                }
            }
            ScanStep::Done(pattern) => {
                self.report(crate::robotx::Report::Code { pattern });
            }
        }
    }

    /// One detection period's frames: `cameras` took a frame each at `time_s`, and `seen` is
    /// what they detected, each with its camera's index (see [`Self::on_camera_frame`]).
    pub fn on_camera_frames(
        &mut self,
        time_s: f64,
        cameras: std::ops::Range<usize>,
        seen: &[(u8, VisionDetection)],
        truth: Option<(nalgebra::Vector3<f64>, [f64; 3])>,
    ) {
        for k in cameras.clone() {
            let mine: Vec<VisionDetection> = seen
                .iter()
                .filter(|(c, _)| usize::from(*c) == k)
                .map(|(_, d)| d.clone())
                .collect();
            self.on_camera_frame(k, time_s, &mine, truth);
        }
        // Only scan-the-code reads the lamp.
        self.lamp = match self.scan {
            Some(_) => self.lamp_seen(cameras, seen).map(|l| (time_s, l)),
            None => None,
        };
    }

    /// The camera a running task watches through, if one: while scanning the code, the one
    /// that has the tracked light buoy nearest its axis (well inside its field of view);
    /// while docking, the one with the wanted placard (once identified), or with the place
    /// a neighbouring bay's placard would be while the task looks for one. A compute-limited
    /// vision scheduler gives that camera more of its frames.
    pub fn camera_attention(&self) -> Option<usize> {
        use shared::messages::ObjectClass;
        let target = if self.scan.is_some() {
            self.objects
                .confirmed()
                .find(|o| o.class == ObjectClass::LightBuoy)
                .map(|o| o.position)
        } else if let Some(dock) = &self.dock {
            let (colour, symbol) = dock.target();
            dock.looking_aside()
                .or_else(|| crate::tasks::dock::identify(self.objects.tracks(), colour, symbol))
        } else {
            None
        }?;
        self.view_offsets(target)?
            .into_iter()
            .enumerate()
            .filter(|(_, off)| *off < 1.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
    }

    /// How far off each camera's axis `target` is, on the navigation estimate, as a fraction
    /// of the camera's half field of view less 5°: below 1 is well inside its view (infinite
    /// for a camera narrower than 10°). `None` without an estimate.
    fn view_offsets(&self, target: NorthEast) -> Option<Vec<f64>> {
        let (x, _) = self.navigator.estimate()?;
        let bearing = (target.east_m - x[1]).atan2(target.north_m - x[0]);
        let offsets = self.settings.get().cameras.iter().map(|c| {
            let off = crate::kinematics::wrap_angle(bearing - x[5] - c.yaw_deg.to_radians());
            let margin = 0.5 * c.horizontal_fov_deg.to_radians() - 5f64.to_radians();
            if margin > 0.0 {
                off.abs() / margin
            } else {
                f64::INFINITY
            }
        });
        Some(offsets.collect())
    }

    /// What this period's frames say of the light buoy's lamp: `Some(Some(colour))` when a
    /// camera saw it lit (the colour most detections gave), `Some(None)` when a camera that
    /// took a frame had the tracked buoy well inside its field of view and saw nothing, `None`
    /// when no frame looked its way (or no light buoy is tracked).
    fn lamp_seen(
        &self,
        cameras: std::ops::Range<usize>,
        seen: &[(u8, VisionDetection)],
    ) -> Option<Option<shared::messages::Colour>> {
        use shared::messages::{Colour, ObjectClass};
        let mut votes = [0u32; Colour::ALL.len()];
        for (_, d) in seen
            .iter()
            .filter(|(_, d)| d.class == ObjectClass::LightBuoy)
        {
            if let Some(i) = Colour::ALL.iter().position(|c| *c == d.colour) {
                votes[i] += 1;
            }
        }
        if let Some((i, _)) = votes
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .max_by_key(|(_, n)| **n)
        {
            return Some(Some(Colour::ALL[i]));
        }
        let buoy = self
            .objects
            .confirmed()
            .find(|o| o.class == ObjectClass::LightBuoy)?;
        let offsets = self.view_offsets(buoy.position)?;
        let in_view = cameras.filter_map(|k| offsets.get(k)).any(|off| *off < 1.0);
        in_view.then_some(None)
    }

    /// Checks the plan ahead against the map every `planner.replan_period_s`; when a leg
    /// crosses a blocked cell, plans round the obstacles to the waypoint being approached and
    /// reroutes the mission. No way round, or a detour outside the geofence: the vessel holds
    /// where it is, and the reason is reported.
    fn check_route(&mut self, time_s: f64, nav: &PlanarMotion) {
        if time_s < self.next_route_check_s {
            return;
        }
        if self.dock.as_ref().is_some_and(|d| !d.route_checks()) {
            // Inside a dock bay its fingers are nearer than the open-water margin.
            return;
        }
        self.next_route_check_s = time_s + self.route.config().replan_period_s;
        let (Some(ahead), Some(target)) = (self.mission.ahead(), self.mission.target()) else {
            return;
        };
        let grid = self.map.grid();
        if let Err(e) = self.route.update_map(grid, self.map.revision()) {
            tracing::warn!(vessel = %self.id, "planner: {e}");
            return;
        }
        if ahead
            .windows(2)
            .all(|w| self.route.is_clear(grid, w[0], w[1]))
        {
            return;
        }
        let here = Pose2::of(nav);
        let rerouted = self
            .route
            .route(grid, here.north_east(), target)
            .map_err(|e| e.to_string())
            .and_then(|via| self.mission.reroute(here, &via).map_err(|e| e.to_string()));
        if let Err(why) = rerouted {
            self.mission
                .hold(here, format!("replanning round obstacles: {why}"));
        }
    }

    /// Sensor readings arrived: the navigation filter takes them, in time order.
    pub fn on_readings(&mut self, readings: &Readings) {
        self.navigator.on_readings(readings);
    }

    /// What the controller is configured to steer by.
    pub fn navigation_source(&self) -> NavigationSource {
        self.settings.get().navigation
    }

    /// What the controller steers by now: the estimate, or (in simulation, when configured)
    /// the truth passed to [`VesselStack::control_step`].
    pub fn navigation(&self, truth: Option<PlanarMotion>) -> Option<PlanarMotion> {
        match self.settings.get().navigation {
            NavigationSource::Estimate => self.navigator.planar_motion(),
            NavigationSource::Truth => truth,
        }
    }

    /// The allocator's report from the last autonomous control step.
    pub fn last_allocation(&self) -> Option<Allocation> {
        self.allocation
    }

    /// A heartbeat arrived at link time `link_s`.
    pub fn on_heartbeat(&mut self, link_s: f64, heartbeat: &Heartbeat) {
        self.safety.on_heartbeat(link_s, heartbeat.kill);
        self.bulk_backoff = heartbeat
            .bulk_backoff
            .min(shared::messages::MAX_BULK_BACKOFF);
        self.apply_safety();
    }

    /// How far to hold back bulk telemetry (map updates, camera thumbnails): their periods
    /// times 2^this, as the shore last asked.
    pub fn bulk_backoff(&self) -> u8 {
        self.bulk_backoff
    }

    /// Advance the e-stop monitor to `link_s` (every physics step, so a loss of signal cuts
    /// the contactor within one step of the timeout). Returns the output if it changed.
    pub fn tick_safety(&mut self, link_s: f64) -> Option<ActuatorOutput> {
        let before = self.safety.state();
        self.safety.tick(link_s);
        (self.safety.state() != before).then(|| {
            self.apply_safety();
            self.output
        })
    }

    /// An operator's command at link time `link_s`.
    pub fn on_command(&mut self, link_s: f64, command: &Command) -> Result<(), CommandRefusal> {
        match command {
            Command::Arm => {
                self.safety.on_arm(link_s)?;
                self.remote = None;
                if std::mem::take(&mut self.paused_by_kill)
                    && let Some(nav) = self.nav
                    && let Err(e) = self.mission.resume(Pose2::of(&nav))
                {
                    // Armed all the same: the mission stays paused, holding, for the operator.
                    tracing::warn!(
                        "{}: the mission paused by the kill cannot resume: {e}",
                        self.id
                    );
                }
            }
            Command::Estop => {
                self.safety.on_estop();
                self.apply_safety();
            }
            Command::Remote { thrusters } => {
                let thrusters = self.validate_remote(thrusters)?;
                self.require_armed()?;
                self.remote = Some(RemoteSetpoint {
                    thrusters,
                    received_link_s: link_s,
                });
                self.mission.stop("remote control took over");
            }
            Command::Mission { mission } => {
                self.require_armed()?;
                let nav = self.nav.ok_or(MissionRefusal::NoNavigation)?;
                let here = Pose2::of(&nav);
                if matches!(mission, MissionSpec::Pause | MissionSpec::Resume) {
                    // The mission and its task behaviour stay as they are.
                    return Ok(self.mission.start(mission, here)?);
                }
                self.reported.clear();
                match mission.course_stages() {
                    Some(stages) => {
                        if let MissionSpec::Course { colour, .. } = mission {
                            shared::mission::check_dock_colour(*colour)
                                .map_err(MissionRefusal::Invalid)?;
                        }
                        let mut stages: std::collections::VecDeque<MissionSpec> = stages.into();
                        let first = stages.pop_front().ok_or(MissionRefusal::NotATask)?;
                        self.begin_task(&first, here)?;
                        self.course = Some(stages);
                    }
                    None => {
                        self.begin_task(mission, here)?;
                        self.course = None;
                    }
                }
            }
        }
        Ok(())
    }

    /// Starts `mission` from `here`, with the task behaviour it needs.
    fn begin_task(&mut self, mission: &MissionSpec, here: Pose2) -> Result<(), MissionRefusal> {
        self.mission.start(mission, here)?;
        self.remote = None;
        self.pinger_goal = None;
        self.pinger_probe = false;
        self.pinger_heard = None;
        self.gates = match mission {
            MissionSpec::Gates { gates } => {
                Some(crate::tasks::gates::GateRun::new(*gates, here.yaw_rad))
            }
            _ => None,
        };
        self.scan =
            matches!(mission, MissionSpec::ScanCode).then(crate::tasks::light::ScanCode::new);
        self.dock = match mission {
            MissionSpec::Dock { colour, symbol } => {
                Some(crate::tasks::dock::DockRun::new(*colour, *symbol))
            }
            _ => None,
        };
        if let Some(estimate) = self.acoustics.estimate().copied() {
            self.seek_pinger(&estimate);
        }
        Ok(())
    }

    /// On a full course, starts the next task when the present one has finished (the gates
    /// passed, the code read, the vessel docked and out again).
    fn advance_course(&mut self, nav: &PlanarMotion) {
        let Some(stages) = self.course.as_mut() else {
            return;
        };
        let finished = self.gates.as_ref().is_some_and(|g| g.done())
            || self.scan.as_ref().is_some_and(|s| s.done())
            || self.dock.as_ref().is_some_and(|d| {
                d.phase() == crate::tasks::dock::DockPhase::Done && self.mission.progress_marks().0
            });
        if !finished {
            return;
        }
        let Some(next) = stages.pop_front() else {
            self.course = None;
            return;
        };
        let here = Pose2::of(nav);
        if let Err(e) = self.begin_task(&next, here) {
            self.course = None;
            self.mission.hold(here, format!("course: {e}"));
        }
    }

    fn require_armed(&self) -> Result<(), CommandRefusal> {
        if self.safety.thrust_allowed() {
            Ok(())
        } else {
            Err(CommandRefusal::NotArmed {
                state: state_name(self.safety.state()),
            })
        }
    }

    fn validate_remote(
        &self,
        thrusters: &[ThrusterSetpoint],
    ) -> Result<[ThrusterSetpoint; 2], CommandRefusal> {
        let sp: [ThrusterSetpoint; 2] =
            thrusters
                .try_into()
                .map_err(|_| CommandRefusal::ThrusterCount {
                    got: thrusters.len(),
                })?;
        for (index, (s, t)) in sp.iter().zip(&self.settings.get().thrusters).enumerate() {
            let model = &self.propellers[index];
            let max = model.config().max_speed_radps;
            let (min_f, max_f) = (model.thrust_n(-max, 0.0), model.thrust_n(max, 0.0));
            if !(s.force_n.is_finite() && (min_f..=max_f).contains(&s.force_n)) {
                return Err(CommandRefusal::OutOfRange {
                    index,
                    what: "force_n",
                    value: s.force_n,
                    min: min_f,
                    max: max_f,
                });
            }
            if !(s.angle_rad.is_finite() && s.angle_rad.abs() <= t.max_angle_rad) {
                return Err(CommandRefusal::OutOfRange {
                    index,
                    what: "angle_rad",
                    value: s.angle_rad,
                    min: -t.max_angle_rad,
                    max: t.max_angle_rad,
                });
            }
        }
        Ok(sp)
    }

    /// True while a remote set point is in force at `link_s`.
    pub fn remote_active(&self, link_s: f64) -> bool {
        self.safety.thrust_allowed()
            && self
                .remote
                .is_some_and(|r| link_s - r.received_link_s <= self.settings.get().remote.timeout_s)
    }

    /// How the vessel is being driven.
    pub fn mode(&self) -> DriveMode {
        if self.mission.is_active() {
            DriveMode::Autonomous
        } else {
            DriveMode::Remote
        }
    }

    /// The Technical Director heartbeat (`$RXHRB`): the estimated position as latitude and
    /// longitude, and the mode, killed unless armed. `None` until the estimator has a fix
    /// (the server is told where the vessel is, never a guess).
    pub fn robotx_heartbeat(&self) -> Option<crate::robotx::Report> {
        let (x, _) = self.navigator.estimate()?;
        let frame = LocalNed::new(Geodetic::from(self.site.datum));
        let at = frame.ned_to_geodetic(shared::geodesy::Ned {
            north_m: x[0],
            east_m: x[1],
            down_m: 0.0,
        });
        Some(crate::robotx::Report::Heartbeat {
            lat_deg: at.lat_rad.to_degrees(),
            lon_deg: at.lon_rad.to_degrees(),
            mode: crate::robotx::SystemMode::of(self.safety.state(), self.mode()),
            uav: self.settings.get().robotx.uav,
        })
    }

    /// A control step at link time `link_s` and vessel time `time_s`, with the thrusters'
    /// latest readings. The controller steers by [`VesselStack::navigation`]: the estimate,
    /// or `truth` (simulation only) when so configured; with neither, thrust stays at zero.
    pub fn control_step(
        &mut self,
        link_s: f64,
        time_s: f64,
        truth: Option<PlanarMotion>,
        readings: &[ThrusterReading; 2],
    ) -> ActuatorOutput {
        self.safety.tick(link_s);
        let nav = self.navigation(truth);
        self.nav = nav;
        let armed = self.safety.thrust_allowed();
        if let (true, Some(n)) = (armed, nav) {
            self.mission.set_home_once(NorthEast {
                north_m: n.q.x,
                east_m: n.q.y,
            });
        }
        let hold = self.output.status.map(|s| ThrusterSetpoint {
            force_n: 0.0,
            angle_rad: s.angle_rad,
        });
        let mut autonomous = false;
        let setpoints = if let (true, Some(r)) = (self.remote_active(link_s), self.remote) {
            r.thrusters
        } else if let (true, Some(n)) = (armed, nav) {
            if !self.mission.is_paused() {
                // Paused: the task behaviours wait with the mission.
                self.run_gates(time_s, &n);
                self.run_scan(&n);
                self.run_dock(time_s, &n);
                self.advance_course(&n);
                self.check_route(time_s, &n);
            }
            match self.mission.reference(time_s, &n) {
                Some(reference) => {
                    if !self.autonomous_last_step {
                        self.allocator
                            .reset(readings.map(|r| r.force_n), readings.map(|r| r.angle_rad));
                    }
                    autonomous = true;
                    let desired = PlanarMotion {
                        q: reference.q,
                        q_dot: reference.q_dot,
                    };
                    let tau = self.controller.control(&n, &desired, &reference.q_ddot);
                    let speed = reference.q_dot.x.hypot(reference.q_dot.y);
                    self.allocator.set_holding(
                        speed <= HOLDING_SPEED_MPS
                            && reference.q_dot.z.abs() <= HOLDING_YAW_RATE_RADPS,
                    );
                    let a = self.allocator.allocate([tau.x, tau.y, tau.z]);
                    self.allocation = Some(a);
                    std::array::from_fn(|i| ThrusterSetpoint {
                        force_n: a.forces_n[i],
                        angle_rad: a.angles_rad[i],
                    })
                }
                None => hold,
            }
        } else {
            hold
        };
        self.autonomous_last_step = autonomous;
        for i in 0..2 {
            let sp = self.propellers[i]
                .speed_for_thrust(setpoints[i].force_n, readings[i].axial_inflow_mps);
            let speed = if setpoints[i].force_n == 0.0 {
                0.0
            } else {
                sp.speed_radps
            };
            self.output.demands[i] = ThrusterDemand {
                speed_radps: speed,
                angle_rad: setpoints[i].angle_rad,
            };
            self.output.status[i] = ThrusterStatus {
                force_n: if speed == 0.0 { 0.0 } else { sp.force_n },
                angle_rad: setpoints[i].angle_rad,
                propeller_radps: speed,
            };
        }
        self.output.powered = armed;
        self.apply_safety();
        self.output
    }

    /// Zero every demand when thrust is not allowed: killed means zero thrust now, and the
    /// mission and any remote set point end (a re-armed vessel idles until told otherwise).
    fn apply_safety(&mut self) {
        if !self.safety.thrust_allowed() {
            self.output.powered = false;
            self.remote = None;
            self.autonomous_last_step = false;
            let why = match self.safety.state() {
                SafetyState::Killed(KillReason::Estop) => "killed by e-stop",
                SafetyState::Killed(KillReason::HeartbeatLost) => "killed: heartbeat lost",
                _ => "disarmed",
            };
            let killed = matches!(self.safety.state(), SafetyState::Killed(_));
            let resume = killed && self.settings.get().safety.after_kill == AfterKill::Resume;
            if resume && self.mission.is_paused() {
                // Paused by this kill (or by the operator before it): kept as it is.
            } else if resume
                && self.mission.is_active()
                && let Some(nav) = self.nav
                && self.mission.pause(Pose2::of(&nav)).is_ok()
            {
                self.paused_by_kill = true;
            } else {
                self.paused_by_kill = false;
                self.mission.stop(why);
            }
            for (d, s) in self.output.demands.iter_mut().zip(&mut self.output.status) {
                d.speed_radps = 0.0;
                s.force_n = 0.0;
                s.propeller_radps = 0.0;
            }
        }
    }

    /// The last actuator output.
    pub fn output(&self) -> ActuatorOutput {
        self.output
    }

    /// The `mission` message.
    pub fn mission_status(&self) -> MissionStatus {
        MissionStatus {
            task: self.task_text(),
            task_reports: self.reported.clone(),
            ..self.mission.status()
        }
    }

    /// The running task's progress in words, with the course's stage when on one.
    fn task_text(&self) -> Option<String> {
        use crate::tasks::dock::DockPhase;
        let text = if let Some(g) = &self.gates {
            let passed = g.passed().len();
            let doing = if g.done() {
                "holding beyond the last"
            } else if g.target().is_some() {
                "approaching the next"
            } else {
                "searching"
            };
            format!("gates: {passed} of {} passed, {doing}", g.wanted())
        } else if let Some(s) = &self.scan {
            let cycles = s.decoder().cycles().len();
            let doing = if s.done() {
                "read".to_owned()
            } else if s.watching() {
                format!("watching the lamp, {cycles} whole cycles seen")
            } else {
                "going to the light buoy".to_owned()
            };
            format!("scan the code: {doing}")
        } else if let Some(d) = &self.dock {
            let (colour, symbol) = d.target();
            let doing = match d.phase() {
                DockPhase::Look => "looking for its placard",
                DockPhase::Approach => "lining up",
                DockPhase::Enter => "driving in",
                DockPhase::Docked(_) => "docked",
                DockPhase::Leave | DockPhase::Done => "backing out",
            };
            format!(
                "dock at the {} {}: {doing}",
                colour.name(),
                format!("{symbol:?}").to_lowercase()
            )
        } else if self.mission.kind() == shared::mission::MissionKind::FindPinger {
            match self.acoustics.estimate() {
                Some(_) => "find the pinger: going to the estimate".to_owned(),
                None => "find the pinger: listening".to_owned(),
            }
        } else {
            return None;
        };
        Some(match &self.course {
            Some(rest) => format!("course {}/4 · {text}", 4 - rest.len()),
            None => text,
        })
    }

    /// The `health` message at `link_s`.
    pub fn health(&self, link_s: f64) -> Health {
        let state = self.safety.state();
        Health {
            mode: self.mode(),
            armed: state == SafetyState::Armed,
            killed: matches!(state, SafetyState::Killed(_)),
            kill_reason: match state {
                SafetyState::Killed(r) => Some(r),
                _ => None,
            },
            heartbeat_age_s: self.safety.heartbeat_age_s(link_s),
            remote_active: self.remote_active(link_s),
            thrusters: self.output.status.to_vec(),
            datum: self.site.datum,
            simulated: self.site.simulated,
            steering_by: Some(match self.navigation_source() {
                NavigationSource::Estimate => StateSource::Estimate,
                NavigationSource::Truth => StateSource::SimulatedTruth,
            }),
            estimator: self.navigator.initialised().then(|| {
                let s = self.navigator.stats();
                let row = |sensor: &str, x: &crate::estimation::navigator::SensorStats| {
                    SensorInnovations {
                        sensor: sensor.into(),
                        updates: x.updates,
                        rejected: x.rejected,
                        nis_mean: x.nis_mean,
                        nis_last: x.nis_last,
                    }
                };
                EstimatorHealth {
                    sensors: vec![
                        row("imu", &s.imu),
                        row("magnetometer", &s.magnetometer),
                        row("gps", &s.gps),
                        row("landmark", &s.landmark),
                        row("beams", &s.beams),
                    ],
                    gps_resets: s.gps_resets,
                    failures: s.failures,
                }
            }),
            // The node's decoders count these; the shell fills them in.
            rejected: None,
            bulk_backoff: (self.bulk_backoff > 0).then_some(self.bulk_backoff),
            battery: self.battery,
        }
    }

    /// The battery monitor's report, for the next `health` message.
    pub fn on_battery(&mut self, status: shared::messages::BatteryStatus) {
        self.battery = Some(status);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack() -> VesselStack {
        VesselStack::new(
            VesselId::simulated(0),
            VesselSettings::default(),
            test_site(),
        )
        .expect("default settings build")
    }

    fn test_site() -> Site {
        Site {
            datum: GeodeticPosition {
                lat_deg: 1.2855,
                lon_deg: 103.8565,
                height_m: 0.0,
            },
            geofence: Geofence(
                [
                    (-100.0, -100.0),
                    (100.0, -100.0),
                    (100.0, 100.0),
                    (-100.0, 100.0),
                ]
                .map(|(north_m, east_m)| NorthEast { north_m, east_m })
                .to_vec(),
            ),
            simulated: true,
            magnetic_field_ned_ut: [40.0, 0.14, -11.5],
        }
    }

    fn hb(kill: bool) -> Heartbeat {
        Heartbeat {
            station: "test".into(),
            kill,
            bulk_backoff: 0,
        }
    }

    fn drive(force_n: f64, angle_rad: f64) -> Command {
        Command::Remote {
            thrusters: vec![ThrusterSetpoint { force_n, angle_rad }; 2],
        }
    }

    #[test]
    fn remote_drive_needs_arming_and_lapses_after_its_timeout() {
        let mut s = stack();
        let r = [ThrusterReading::default(); 2];
        assert!(matches!(
            s.on_command(0.0, &drive(100.0, 0.0)),
            Err(CommandRefusal::NotArmed { .. })
        ));
        s.on_heartbeat(0.0, &hb(false));
        s.on_command(0.0, &Command::Arm).expect("arms");
        s.on_command(0.0, &drive(100.0, 0.2)).expect("drives");
        let out = s.control_step(0.05, 0.05, None, &r);
        assert!(out.powered);
        assert!(out.demands[0].speed_radps > 0.0);
        assert!((out.status[1].force_n - 100.0).abs() < 1e-9);
        assert!((out.demands[1].angle_rad - 0.2).abs() < 1e-12);
        // Heartbeats keep coming but no new set point: thrust lapses after 1 s.
        for i in 1..=12 {
            s.on_heartbeat(i as f64 * 0.1, &hb(false));
        }
        let out = s.control_step(1.2, 1.2, None, &r);
        assert!(out.powered, "still armed");
        assert_eq!(out.status[0].force_n, 0.0);
        assert_eq!(out.demands[0].speed_radps, 0.0);
        assert!(
            (out.demands[0].angle_rad - 0.2).abs() < 1e-12,
            "steering held"
        );
    }

    #[test]
    fn out_of_range_and_non_finite_set_points_are_refused_and_change_nothing() {
        let mut s = stack();
        s.on_heartbeat(0.0, &hb(false));
        s.on_command(0.0, &Command::Arm).expect("arms");
        s.on_command(0.0, &drive(50.0, 0.1)).expect("drives");
        let before = s.control_step(0.01, 0.01, None, &[ThrusterReading::default(); 2]);
        for bad in [
            drive(1000.0, 0.0),
            drive(-500.0, 0.0),
            drive(f64::NAN, 0.0),
            drive(10.0, 2.0),
            drive(10.0, f64::INFINITY),
            Command::Remote { thrusters: vec![] },
        ] {
            assert!(s.on_command(0.02, &bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            s.control_step(0.03, 0.03, None, &[ThrusterReading::default(); 2]),
            before
        );
    }

    #[test]
    fn loss_of_heartbeat_zeroes_thrust_at_the_next_step() {
        let mut s = stack();
        s.on_heartbeat(0.0, &hb(false));
        s.on_command(0.0, &Command::Arm).expect("arms");
        s.on_command(0.0, &drive(200.0, 0.0)).expect("drives");
        assert!(
            s.control_step(0.1, 0.1, None, &[ThrusterReading::default(); 2])
                .powered
        );
        assert!(s.tick_safety(0.5).is_none());
        let out = s.tick_safety(0.51).expect("state changed");
        assert!(!out.powered);
        assert!(
            out.status
                .iter()
                .all(|t| t.force_n == 0.0 && t.propeller_radps == 0.0)
        );
        let h = s.health(0.51);
        assert!(h.killed && !h.armed);
        assert_eq!(h.kill_reason, Some(KillReason::HeartbeatLost));
        // A late heartbeat does not bring thrust back.
        s.on_heartbeat(0.6, &hb(false));
        assert!(
            !s.control_step(0.6, 0.6, None, &[ThrusterReading::default(); 2])
                .powered
        );
    }

    /// A stack steering by the simulated truth, with `after_kill`, armed and on its way to a
    /// waypoint 30 m north: the stack and the link time reached.
    fn on_a_mission(after_kill: AfterKill) -> (VesselStack, f64) {
        let mut c = crate::config::VesselConfig {
            navigation: NavigationSource::Truth,
            ..Default::default()
        };
        c.safety.after_kill = after_kill;
        let mut s = VesselStack::new(
            VesselId::simulated(0),
            c.validate().expect("valid"),
            test_site(),
        )
        .expect("builds");
        let at_origin = PlanarMotion {
            q: nalgebra::Vector3::zeros(),
            q_dot: nalgebra::Vector3::zeros(),
        };
        let r = [ThrusterReading::default(); 2];
        s.on_heartbeat(0.0, &hb(false));
        s.control_step(0.0, 0.0, Some(at_origin), &r);
        s.on_command(0.0, &Command::Arm).expect("arms");
        let go = Command::Mission {
            mission: MissionSpec::Waypoints {
                waypoints: vec![shared::mission::Waypoint::Local(
                    shared::mission::LocalWaypoint {
                        north_m: 30.0,
                        east_m: 0.0,
                        yaw_rad: None,
                    },
                )],
            },
        };
        s.on_command(0.0, &go).expect("mission starts");
        s.control_step(0.05, 0.05, Some(at_origin), &r);
        assert_eq!(s.mission().kind(), shared::mission::MissionKind::Waypoints);
        (s, 0.05)
    }

    #[test]
    fn a_kill_aborts_the_mission_or_pauses_it_for_the_re_arm_as_configured() {
        let r = [ThrusterReading::default(); 2];
        let moved = PlanarMotion {
            q: nalgebra::Vector3::new(5.0, 0.0, 0.0),
            q_dot: nalgebra::Vector3::zeros(),
        };
        // Abort (the default): killed by heartbeat loss, re-armed, idle.
        let (mut s, t) = on_a_mission(AfterKill::Abort);
        let out = s.control_step(t + 0.6, t + 0.6, Some(moved), &r);
        assert!(!out.powered);
        assert!(!s.mission().is_active());
        s.on_heartbeat(1.0, &hb(false));
        s.on_command(1.0, &Command::Arm).expect("re-arms");
        assert!(!s.mission().is_active(), "an aborted mission stays ended");

        // Resume: paused while killed (no thrust), resumed by the operator's re-arm.
        let (mut s, t) = on_a_mission(AfterKill::Resume);
        let out = s.control_step(t + 0.6, t + 0.6, Some(moved), &r);
        assert!(!out.powered, "killed means no thrust, whatever the mission");
        assert!(s.mission().is_paused());
        // Heartbeats return: still killed and paused until the operator re-arms.
        s.on_heartbeat(1.0, &hb(false));
        let out = s.control_step(1.0, 1.0, Some(moved), &r);
        assert!(!out.powered && s.mission().is_paused());
        s.on_command(1.0, &Command::Arm).expect("re-arms");
        assert!(!s.mission().is_paused());
        assert_eq!(s.mission().kind(), shared::mission::MissionKind::Waypoints);
        let out = s.control_step(1.05, 1.05, Some(moved), &r);
        assert!(out.powered);
        assert_eq!(s.mission().target().map(|p| p.north_m), Some(30.0));

        // An e-stop pauses the same way; a mission the operator paused stays paused.
        s.on_command(
            1.1,
            &Command::Mission {
                mission: MissionSpec::Pause,
            },
        )
        .expect("pauses");
        s.on_command(1.1, &Command::Estop).expect("e-stop");
        s.on_heartbeat(1.2, &hb(false));
        s.on_command(1.2, &Command::Arm).expect("re-arms");
        assert!(s.mission().is_paused(), "the operator's pause is kept");
    }

    #[test]
    fn heartbeat_kill_flag_cuts_thrust_immediately() {
        let mut s = stack();
        s.on_heartbeat(0.0, &hb(false));
        s.on_command(0.0, &Command::Arm).expect("arms");
        s.on_command(0.0, &drive(200.0, 0.0)).expect("drives");
        s.control_step(0.05, 0.05, None, &[ThrusterReading::default(); 2]);
        s.on_heartbeat(0.1, &hb(true));
        assert!(!s.output().powered);
        assert_eq!(s.output().status[0].force_n, 0.0);
    }
}
