//! Missions: what the vessel does in autonomous mode (RobotX mode 2). A pure core, time and
//! navigation passed in: it turns an operator's [`MissionSpec`] into a reference trajectory
//! ([`crate::guidance`]) and hands the tracking law one reference point per control step.
//!
//! - **Waypoints**: visit them in order, then hold the last one (station keeping).
//! - **Station keep**: go to a pose (or stay where the vessel is) and hold it.
//! - **Return home**: go back to where the vessel was first armed and hold there.
//! - **Find pinger**: hold and listen; each time the pinger's estimate moves, go to its
//!   surface position ([`Mission::seek`]) and hold there.
//! - **Gates**, **scan the code**, **dock**: hold; the task behaviours of [`crate::tasks`] send the
//!   vessel on with [`Mission::pursue`] as they find what they look for.
//! - **Abort**: hold where the vessel is now.
//!
//! A mission is refused, and nothing changes, if a waypoint is not finite, out of range, outside
//! the geofence, or on a straight leg that leaves it. While running, the mission aborts to
//! station keeping where the vessel is if the vessel leaves the geofence (wind or current pushed
//! it out) or makes no progress for [`MissionConfig::stall_abort_s`]; the reason is reported.
//!
//! The reference runs on its own clock τ, which a progress governor advances at a rate
//! ρ ∈ [0, 1] of vessel time: ρ = 1 while the vessel is within
//! [`MissionConfig::governor_full_rate_m`] of the reference, falling to 0 at
//! [`MissionConfig::governor_stop_m`] (heading error counts at
//! [`MissionConfig::heading_error_m_per_rad`]). A vessel held back by a head wind is waited
//! for instead of being chased by a reference that runs away; the reference's derivatives are
//! scaled by ρ and ρ² to match.

use serde::{Deserialize, Serialize};
use shared::geodesy::LocalNed;
use shared::messages::NorthEast;
use shared::mission::{
    Geofence, LocalWaypoint, MissionError, MissionKind, MissionSpec, MissionStatus,
    resolve_waypoints,
};

use crate::control::PlanarMotion;
use crate::guidance::trajectory::{Pose2, Reference, Trajectory, TrajectoryLimits};
use crate::kinematics::wrap_angle;

/// Mission tuning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// The reference runs at full rate while the tracking error is below this, m.
    pub governor_full_rate_m: f64,
    /// The reference waits for the vessel when the tracking error reaches this, m.
    pub governor_stop_m: f64,
    /// Metres of tracking error one radian of heading error counts as.
    pub heading_error_m_per_rad: f64,
    /// Abort to station keeping after this long without progress along the trajectory, s.
    pub stall_abort_s: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            governor_full_rate_m: 1.5,
            governor_stop_m: 4.0,
            heading_error_m_per_rad: 4.0,
            stall_abort_s: 60.0,
        }
    }
}

/// Why a mission was refused; nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionRefusal {
    /// The mission itself is invalid.
    #[error(transparent)]
    Invalid(#[from] MissionError),
    /// Return home before home is known.
    #[error("no home position yet: it is set when the vessel is first armed with a position fix")]
    NoHome,
    /// No position fix to plan from.
    #[error("no navigation solution: cannot plan from an unknown position")]
    NoNavigation,
    /// A course is a sequence of missions, not one: started task by task.
    #[error("a course is run task by task by the onboard stack, not as one mission")]
    NotATask,
    /// Pause with no mission running, or while already paused.
    #[error("nothing to pause: {0}")]
    NothingToPause(&'static str),
    /// Resume with no paused mission.
    #[error("no paused mission to resume")]
    NotPaused,
}

#[derive(Debug, Clone)]
struct Active {
    kind: MissionKind,
    waypoints: Vec<LocalWaypoint>,
    trajectory: Trajectory,
    tau_s: f64,
    last_time_s: Option<f64>,
    stalled_s: f64,
    /// (position error m, heading error rad) at the last step.
    tracking: Option<(f64, f64)>,
    /// The mission waypoint the trajectory's first target after `via` is.
    first_waypoint: usize,
    /// Detour points the planner put before that waypoint.
    via: usize,
    /// The governor's rate at the last step.
    rate: f64,
    /// Driven straight at the start's heading (astern out of a dock bay).
    astern: bool,
}

/// A mission set aside by a pause: what it was, and the points still to visit.
#[derive(Debug, Clone)]
struct Paused {
    active: Active,
    remaining: Vec<LocalWaypoint>,
}

/// The mission state machine.
#[derive(Debug, Clone)]
pub struct Mission {
    fence: Geofence,
    frame: LocalNed,
    limits: TrajectoryLimits,
    config: MissionConfig,
    home: Option<NorthEast>,
    active: Option<Active>,
    /// The mission a pause set aside, while the vessel holds.
    paused: Option<Paused>,
    aborted: Option<String>,
    revision: u64,
}

impl Mission {
    /// No mission, in the frame of `frame`, bounded by `fence`.
    pub fn new(
        fence: Geofence,
        frame: LocalNed,
        limits: TrajectoryLimits,
        config: MissionConfig,
    ) -> Self {
        Self {
            fence,
            frame,
            limits,
            config,
            home: None,
            active: None,
            paused: None,
            aborted: None,
            revision: 0,
        }
    }

    /// Set the return-home point if it is not set yet.
    pub fn set_home_once(&mut self, at: NorthEast) {
        if self.home.is_none() {
            self.home = Some(at);
            self.revision += 1;
        }
    }

    /// The return-home point.
    pub fn home(&self) -> Option<NorthEast> {
        self.home
    }

    /// True while a mission (including holding a pose) is running.
    pub fn is_active(&self) -> bool {
        self.active.is_some()
    }

    /// Bumped on every change of plan, so a publisher can tell when to send the path again.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Start `spec` from the vessel's present pose `here`. On error nothing changes.
    pub fn start(&mut self, spec: &MissionSpec, here: Pose2) -> Result<(), MissionRefusal> {
        let (kind, waypoints) = match spec {
            MissionSpec::Waypoints { waypoints } => (
                MissionKind::Waypoints,
                resolve_waypoints(waypoints, &self.frame)?,
            ),
            MissionSpec::StationKeep {
                position: Some(position),
            } => (
                MissionKind::StationKeep,
                vec![position.to_local(0, &self.frame)?],
            ),
            MissionSpec::Course { .. } => {
                // The stack runs the course's tasks one by one (see `course_stages`).
                return Err(MissionRefusal::NotATask);
            }
            MissionSpec::StationKeep { position: None } | MissionSpec::Abort => {
                self.hold_here(here, None);
                return Ok(());
            }
            MissionSpec::Pause => return self.pause(here),
            MissionSpec::Resume => return self.resume(here),
            MissionSpec::FindPinger
            | MissionSpec::Gates { .. }
            | MissionSpec::ScanCode
            | MissionSpec::Dock { .. } => {
                // Hold; the stack's task behaviour sends the vessel on with `pursue` as it
                // finds its way (the pinger's estimate, the gates in view).
                let kind = match spec {
                    MissionSpec::Gates { gates } => {
                        shared::mission::check_gate_count(*gates)?;
                        MissionKind::Gates
                    }
                    MissionSpec::ScanCode => MissionKind::ScanCode,
                    MissionSpec::Dock { colour, .. } => {
                        shared::mission::check_dock_colour(*colour)?;
                        MissionKind::Dock
                    }
                    _ => MissionKind::FindPinger,
                };
                let hold = LocalWaypoint {
                    north_m: here.north_m,
                    east_m: here.east_m,
                    yaw_rad: Some(here.yaw_rad),
                };
                self.begin(kind, vec![hold], Trajectory::hold(here), None);
                return Ok(());
            }
            MissionSpec::ReturnHome => {
                let home = self.home.ok_or(MissionRefusal::NoHome)?;
                (
                    MissionKind::ReturnHome,
                    vec![LocalWaypoint {
                        north_m: home.north_m,
                        east_m: home.east_m,
                        yaw_rad: None,
                    }],
                )
            }
        };
        self.fence.check_route(here.north_east(), &waypoints)?;
        let trajectory = Trajectory::through(here, &waypoints, &self.limits);
        self.begin(kind, waypoints, trajectory, None);
        Ok(())
    }

    /// Hold where the vessel is, setting the running mission aside to [`Mission::resume`]
    /// (a task's behaviour is frozen meanwhile: see [`Mission::is_paused`]).
    pub fn pause(&mut self, here: Pose2) -> Result<(), MissionRefusal> {
        if self.paused.is_some() {
            return Err(MissionRefusal::NothingToPause("already paused"));
        }
        let Some(a) = self.active.take() else {
            return Err(MissionRefusal::NothingToPause("no mission is running"));
        };
        let remaining = a.waypoints[Self::target_of(&a)..].to_vec();
        let kind = a.kind;
        self.hold_here(here, None);
        if let Some(hold) = self.active.as_mut() {
            // The hold keeps the paused mission's name, for the operator and the behaviours.
            hold.kind = kind;
        }
        self.paused = Some(Paused {
            active: a,
            remaining,
        });
        Ok(())
    }

    /// Go on with the paused mission from `here`: through the points it still had to visit
    /// (or the plan its task behaviour made while paused), from rest.
    pub fn resume(&mut self, here: Pose2) -> Result<(), MissionRefusal> {
        let Some(p) = self.paused.take() else {
            return Err(MissionRefusal::NotPaused);
        };
        let a = p.active;
        let result = match (a.astern, p.remaining.last()) {
            (true, Some(to)) => {
                self.fence.check_route(here.north_east(), &p.remaining)?;
                Ok(Trajectory::astern(here, to.north_east(), &self.limits))
            }
            (_, Some(_)) => self
                .fence
                .check_route(here.north_east(), &p.remaining)
                .map(|()| Trajectory::through(here, &p.remaining, &self.limits)),
            (_, None) => Ok(Trajectory::hold(here)),
        };
        let trajectory = match result {
            Ok(t) => t,
            Err(e) => {
                // Still paused, holding: nothing changes.
                self.paused = Some(Paused {
                    active: a,
                    remaining: p.remaining,
                });
                return Err(e.into());
            }
        };
        let first_waypoint = a.waypoints.len().saturating_sub(p.remaining.len());
        let (kind, astern) = (a.kind, a.astern);
        self.begin(kind, a.waypoints, trajectory, None);
        if let Some(active) = self.active.as_mut() {
            active.first_waypoint = first_waypoint;
            active.astern = astern;
        }
        Ok(())
    }

    /// Whether a mission is paused (the vessel holding, the mission set aside).
    pub fn is_paused(&self) -> bool {
        self.paused.is_some()
    }

    /// End the mission (the vessel idles), recording why.
    pub fn stop(&mut self, why: impl Into<String>) {
        self.paused = None;
        if self.active.is_some() {
            self.active = None;
            self.aborted = Some(why.into());
            self.revision += 1;
        }
    }

    /// Hold where the vessel is, reporting why.
    pub fn hold(&mut self, here: Pose2, why: impl Into<String>) {
        self.hold_here(here, Some(why.into()));
    }

    fn hold_here(&mut self, here: Pose2, why: Option<String>) {
        let hold = LocalWaypoint {
            north_m: here.north_m,
            east_m: here.east_m,
            yaw_rad: Some(here.yaw_rad),
        };
        self.begin(
            MissionKind::StationKeep,
            vec![hold],
            Trajectory::hold(here),
            why,
        );
    }

    fn begin(
        &mut self,
        kind: MissionKind,
        waypoints: Vec<LocalWaypoint>,
        trajectory: Trajectory,
        aborted: Option<String>,
    ) {
        self.active = Some(Active {
            kind,
            waypoints,
            trajectory,
            tau_s: 0.0,
            last_time_s: None,
            stalled_s: 0.0,
            tracking: None,
            first_waypoint: 0,
            via: 0,
            rate: 1.0,
            astern: false,
        });
        self.paused = None;
        self.aborted = aborted;
        self.revision += 1;
    }

    /// The reference for the control step at vessel time `time_s`, given where the vessel is;
    /// `None` when there is no mission.
    pub fn reference(&mut self, time_s: f64, nav: &PlanarMotion) -> Option<Reference> {
        let here = Pose2::of(nav);
        let config = self.config;
        let moving = {
            let a = self.active.as_ref()?;
            a.tau_s < a.trajectory.duration_s()
        };
        if moving && !self.fence.contains(here.north_east()) {
            self.hold_here(
                here,
                Some(format!(
                    "left the geofence at north {:.1} m, east {:.1} m: holding there",
                    here.north_m, here.east_m
                )),
            );
        }
        let a = self.active.as_mut()?;
        let dt = a
            .last_time_s
            .map_or(0.0, |last| (time_s - last).clamp(0.0, 1.0));
        a.last_time_s = Some(time_s);
        let duration = a.trajectory.duration_s();
        let now = a.trajectory.sample(a.tau_s);
        let error_m = (nav.q.xy() - now.q.xy()).norm()
            + config.heading_error_m_per_rad * wrap_angle(nav.q.z - now.q.z).abs();
        let rate = ((config.governor_stop_m - error_m)
            / (config.governor_stop_m - config.governor_full_rate_m))
            .clamp(0.0, 1.0);
        a.tau_s = (a.tau_s + rate * dt).min(duration);
        let stalled = a.tau_s < duration && rate < 0.05;
        a.stalled_s = if stalled { a.stalled_s + dt } else { 0.0 };
        if a.stalled_s > config.stall_abort_s {
            let why = format!(
                "no progress for {:.0} s (tracking error {error_m:.1} m): holding where it is",
                config.stall_abort_s
            );
            self.hold_here(here, Some(why));
            return self.reference(time_s, nav);
        }
        a.rate = rate;
        let mut r = a.trajectory.sample(a.tau_s);
        r.q_dot *= rate;
        r.q_ddot *= rate * rate;
        a.tracking = Some((
            (nav.q.xy() - r.q.xy()).norm(),
            wrap_angle(nav.q.z - r.q.z).abs(),
        ));
        Some(r)
    }

    /// (arrived, active waypoint) without building the whole status: what a publisher checks
    /// every step to decide whether the status must go out at once.
    pub fn progress_marks(&self) -> (bool, Option<u32>) {
        match &self.active {
            None => (false, None),
            Some(a) => (
                a.tau_s >= a.trajectory.duration_s(),
                (a.kind == MissionKind::Waypoints).then(|| Self::target_of(a) as u32),
            ),
        }
    }

    /// The mission waypoint `a` is heading for (detour points count as the one they lead to).
    fn target_of(a: &Active) -> usize {
        let k = a.trajectory.waypoint_at(a.tau_s).saturating_sub(a.via);
        (a.first_waypoint + k).min(a.waypoints.len().saturating_sub(1))
    }

    /// While the vessel is still moving along a plan: where the reference is now, then every
    /// point the plan still stops at up to the waypoint being approached, for a planner to
    /// check against the map (later legs are checked when they come up: the vessel stops at
    /// every waypoint anyway).
    pub fn ahead(&self) -> Option<Vec<NorthEast>> {
        let a = self.active.as_ref()?;
        let last = a.via + (Self::target_of(a) - a.first_waypoint);
        (a.tau_s < a.trajectory.duration_s())
            .then(|| a.trajectory.remaining_polyline(a.tau_s, last))
    }

    /// The reference's velocity now (north, east m/s), which a new plan carries on from.
    fn velocity(&self) -> [f64; 2] {
        self.active.as_ref().map_or([0.0, 0.0], |a| {
            let v = a.trajectory.sample(a.tau_s).q_dot * a.rate;
            [v.x, v.y]
        })
    }

    /// Whether the present plan holds a planner's detour round obstacles.
    pub fn detoured(&self) -> bool {
        self.active.as_ref().is_some_and(|a| a.via > 0)
    }

    /// The mission waypoint being approached, while moving.
    pub fn target(&self) -> Option<NorthEast> {
        let a = self.active.as_ref()?;
        (a.tau_s < a.trajectory.duration_s()).then(|| a.waypoints[Self::target_of(a)].north_east())
    }

    /// Goes from `here` through `via` (a planner's detour, its last point the waypoint being
    /// approached) and on through the rest of the mission as before. A detour that leaves the
    /// geofence is refused and nothing changes.
    pub fn reroute(&mut self, here: Pose2, via: &[NorthEast]) -> Result<(), MissionRefusal> {
        let Some(a) = self.active.as_ref().filter(|_| self.paused.is_none()) else {
            return Ok(());
        };
        let target = Self::target_of(a);
        let detour = &via[..via.len().saturating_sub(1)];
        let mut points: Vec<LocalWaypoint> = detour
            .iter()
            .map(|p| LocalWaypoint {
                north_m: p.north_m,
                east_m: p.east_m,
                yaw_rad: None,
            })
            .collect();
        points.extend_from_slice(&a.waypoints[target..]);
        self.fence.check_route(here.north_east(), &points)?;
        let trajectory = Trajectory::carrying(here, self.velocity(), &points, &self.limits);
        let (kind, waypoints) = (a.kind, a.waypoints.clone());
        self.begin(kind, waypoints, trajectory, None);
        if let Some(a) = self.active.as_mut() {
            a.first_waypoint = target;
            a.via = detour.len();
        }
        Ok(())
    }

    /// What the running mission is.
    pub fn kind(&self) -> MissionKind {
        self.active.as_ref().map_or(MissionKind::Idle, |a| a.kind)
    }

    /// A find-pinger mission's goal: go from `here` to `goal` (the pinger's surface position
    /// as now estimated) and hold there (see [`Mission::pursue`]).
    pub fn seek(&mut self, here: Pose2, goal: NorthEast) -> Result<(), MissionRefusal> {
        if self.kind() != MissionKind::FindPinger {
            return Ok(());
        }
        let waypoint = LocalWaypoint {
            north_m: goal.north_m,
            east_m: goal.east_m,
            yaw_rad: None,
        };
        self.pursue(here, &[waypoint])
    }

    /// A task behaviour's new plan: from `here` through `waypoints`, holding the last. Only
    /// a mission a behaviour drives (find pinger, gates, scan the code) moves; a plan outside the geofence is
    /// refused and nothing changes.
    pub fn pursue(
        &mut self,
        here: Pose2,
        waypoints: &[LocalWaypoint],
    ) -> Result<(), MissionRefusal> {
        let kind = self.kind();
        let driven = matches!(
            kind,
            MissionKind::FindPinger
                | MissionKind::Gates
                | MissionKind::ScanCode
                | MissionKind::Dock
        );
        if !driven || waypoints.is_empty() {
            return Ok(());
        }
        self.fence.check_route(here.north_east(), waypoints)?;
        if let Some(p) = self.paused.as_mut() {
            // Kept for the resume; the vessel holds.
            p.active.waypoints = waypoints.to_vec();
            p.active.astern = false;
            p.remaining = waypoints.to_vec();
            return Ok(());
        }
        let trajectory = Trajectory::carrying(here, self.velocity(), waypoints, &self.limits);
        self.begin(kind, waypoints.to_vec(), trajectory, None);
        Ok(())
    }

    /// A task behaviour's move straight from `here` to `to` at the present heading (astern
    /// out of a dock bay), then holding; as [`Mission::pursue`] otherwise.
    pub fn pursue_astern(&mut self, here: Pose2, to: NorthEast) -> Result<(), MissionRefusal> {
        if self.kind() != MissionKind::Dock {
            return Ok(());
        }
        let waypoint = LocalWaypoint {
            north_m: to.north_m,
            east_m: to.east_m,
            yaw_rad: Some(here.yaw_rad),
        };
        self.fence.check_route(here.north_east(), &[waypoint])?;
        if let Some(p) = self.paused.as_mut() {
            p.active.waypoints = vec![waypoint];
            p.active.astern = true;
            p.remaining = vec![waypoint];
            return Ok(());
        }
        let trajectory = Trajectory::astern(here, to, &self.limits);
        self.begin(MissionKind::Dock, vec![waypoint], trajectory, None);
        if let Some(a) = self.active.as_mut() {
            a.astern = true;
        }
        Ok(())
    }

    /// The planned path: where the vessel started this plan, then each place it stops.
    pub fn planned_path(&self) -> Vec<NorthEast> {
        self.active
            .as_ref()
            .map(|a| a.trajectory.polyline())
            .unwrap_or_default()
    }

    /// The `mission` message.
    pub fn status(&self) -> MissionStatus {
        let base = MissionStatus {
            kind: MissionKind::Idle,
            arrived: false,
            active_waypoint: None,
            waypoints: Vec::new(),
            tracking_error_m: None,
            heading_error_rad: None,
            progress: 0.0,
            home: self.home,
            geofence: self.fence.clone(),
            aborted: self.aborted.clone(),
            paused: self.paused.is_some(),
            task: None,
            task_reports: Vec::new(),
        };
        let Some(a) = &self.active else {
            return base;
        };
        let duration = a.trajectory.duration_s();
        let (arrived, active_waypoint) = self.progress_marks();
        MissionStatus {
            kind: a.kind,
            arrived,
            active_waypoint,
            waypoints: a.waypoints.clone(),
            tracking_error_m: a.tracking.map(|t| t.0),
            heading_error_rad: a.tracking.map(|t| t.1),
            progress: if duration > 0.0 {
                (a.tau_s / duration).clamp(0.0, 1.0)
            } else {
                1.0
            },
            ..base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use shared::geodesy::Geodetic;
    use shared::mission::Waypoint;

    fn square_fence() -> Geofence {
        Geofence(
            [(-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)]
                .map(|(n, e)| NorthEast {
                    north_m: n,
                    east_m: e,
                })
                .to_vec(),
        )
    }

    fn mission() -> Mission {
        Mission::new(
            square_fence(),
            LocalNed::new(Geodetic::from_degrees(1.2855, 103.8565, 0.0)),
            TrajectoryLimits::default(),
            MissionConfig::default(),
        )
    }

    fn origin() -> Pose2 {
        Pose2 {
            north_m: 0.0,
            east_m: 0.0,
            yaw_rad: 0.0,
        }
    }

    fn waypoints(points: &[(f64, f64)]) -> MissionSpec {
        MissionSpec::Waypoints {
            waypoints: points
                .iter()
                .map(|&(n, e)| {
                    Waypoint::Local(LocalWaypoint {
                        north_m: n,
                        east_m: e,
                        yaw_rad: None,
                    })
                })
                .collect(),
        }
    }

    fn at(q: Vector3<f64>) -> PlanarMotion {
        PlanarMotion {
            q,
            q_dot: Vector3::zeros(),
        }
    }

    /// Runs `m`'s reference for `seconds` from `t`, the vessel exactly on it; returns the end
    /// time and where the vessel is.
    fn follow(m: &mut Mission, t: f64, seconds: f64) -> (f64, PlanarMotion) {
        let mut nav = at(Vector3::zeros());
        let mut time = t;
        if let Some(r) = m.reference(time, &nav) {
            nav = PlanarMotion {
                q: r.q,
                q_dot: r.q_dot,
            };
        }
        while time < t + seconds {
            time += 0.1;
            if let Some(r) = m.reference(time, &nav) {
                nav = PlanarMotion {
                    q: r.q,
                    q_dot: r.q_dot,
                };
            }
        }
        (time, nav)
    }

    #[test]
    fn a_paused_mission_holds_where_it_is_and_resumes_with_what_is_left() {
        let mut m = mission();
        assert_eq!(
            m.start(&MissionSpec::Pause, origin()),
            Err(MissionRefusal::NothingToPause("no mission is running"))
        );
        assert_eq!(
            m.start(&MissionSpec::Resume, origin()),
            Err(MissionRefusal::NotPaused)
        );
        m.start(&waypoints(&[(20.0, 0.0), (20.0, 20.0)]), origin())
            .expect("valid");
        let (t, nav) = follow(&mut m, 0.0, 12.0);
        assert!(nav.q.x > 2.0 && nav.q.x < 19.0, "part way: {}", nav.q);
        let here = Pose2::of(&nav);
        m.start(&MissionSpec::Pause, here).expect("pausable");
        let status = m.status();
        assert!(status.paused);
        assert_eq!(
            status.kind,
            MissionKind::Waypoints,
            "still the mission's name"
        );
        assert_eq!(
            m.start(&MissionSpec::Pause, here),
            Err(MissionRefusal::NothingToPause("already paused"))
        );
        // Holding: the reference stays where the pause found the vessel.
        let (t, held) = follow(&mut m, t, 30.0);
        assert!((held.q.xy() - nav.q.xy()).norm() < 1e-9, "{}", held.q);
        assert!(m.ahead().is_none());
        // Resumed: on to the first waypoint, then the second, waypoint numbering kept.
        m.start(&MissionSpec::Resume, here).expect("resumes");
        assert!(!m.status().paused);
        assert_eq!(m.progress_marks(), (false, Some(0)));
        let (_, end) = follow(&mut m, t, 120.0);
        assert!((end.q.xy() - nalgebra::Vector2::new(20.0, 20.0)).norm() < 1e-6);
        assert!(m.status().arrived);
    }

    #[test]
    fn a_detour_that_turns_gently_carries_the_speed_and_a_sharp_one_stops_first() {
        let ne = |north_m, east_m| NorthEast { north_m, east_m };
        let mut m = mission();
        m.start(&waypoints(&[(40.0, 0.0)]), origin())
            .expect("valid");
        let (t, nav) = follow(&mut m, 0.0, 20.0);
        let speed = nav.q_dot.xy().norm();
        assert!(speed > 1.0, "under way: {speed} m/s");
        let here = Pose2::of(&nav);
        // A detour point a few degrees off the course: on at the same speed along it.
        let mut gentle = m.clone();
        gentle
            .reroute(here, &[ne(nav.q.x + 12.0, 1.0), ne(40.0, 0.0)])
            .expect("inside");
        let r = gentle.reference(t, &nav).expect("moving");
        assert!(r.q_dot.xy().norm() > 0.9 * speed, "{}", r.q_dot);
        // One far to the side: the new plan starts from rest (stop, turn, go).
        let mut sharp = m.clone();
        sharp
            .reroute(here, &[ne(nav.q.x + 2.0, 12.0), ne(40.0, 0.0)])
            .expect("inside");
        let r = sharp.reference(t, &nav).expect("moving");
        assert!(r.q_dot.xy().norm() < 1e-9, "{}", r.q_dot);
    }

    #[test]
    fn a_task_plan_made_while_paused_waits_for_the_resume_and_a_kill_forgets_the_pause() {
        let mut m = mission();
        m.start(&MissionSpec::FindPinger, origin()).expect("valid");
        m.start(&MissionSpec::Pause, origin()).expect("pausable");
        let goal = NorthEast {
            north_m: 15.0,
            east_m: 5.0,
        };
        m.seek(origin(), goal).expect("kept for later");
        let (t, held) = follow(&mut m, 0.0, 20.0);
        assert!(held.q.xy().norm() < 1e-9, "still holding: {}", held.q);
        m.start(&MissionSpec::Resume, origin()).expect("resumes");
        assert_eq!(m.kind(), MissionKind::FindPinger);
        let (_, end) = follow(&mut m, t, 60.0);
        assert!((end.q.xy() - nalgebra::Vector2::new(15.0, 5.0)).norm() < 1e-6);
        // A pause ends with the mission when the vessel is killed.
        m.start(&MissionSpec::Pause, origin()).expect("pausable");
        m.stop("killed by e-stop");
        assert!(!m.is_paused());
        assert_eq!(
            m.start(&MissionSpec::Resume, origin()),
            Err(MissionRefusal::NotPaused)
        );
    }

    #[test]
    fn a_mission_crossing_the_fence_is_refused_and_changes_nothing() {
        let mut m = mission();
        m.start(&waypoints(&[(10.0, 0.0)]), origin())
            .expect("inside");
        let before = (m.status(), m.revision());
        for bad in [
            waypoints(&[(10.0, 10.0), (80.0, 0.0)]),
            waypoints(&[]),
            waypoints(&[(f64::NAN, 0.0)]),
        ] {
            assert!(m.start(&bad, origin()).is_err(), "{bad:?}");
        }
        assert_eq!((m.status(), m.revision()), before);
        assert_eq!(
            m.start(&MissionSpec::ReturnHome, origin()),
            Err(MissionRefusal::NoHome)
        );
    }

    #[test]
    fn a_detour_goes_before_the_waypoint_and_keeps_the_mission_s_numbering() {
        let ne = |north_m, east_m| NorthEast { north_m, east_m };
        let mut m = mission();
        m.start(&waypoints(&[(20.0, 0.0), (40.0, 0.0)]), origin())
            .expect("valid");
        assert!(!m.detoured());
        assert_eq!(m.target(), Some(ne(20.0, 0.0)));
        // Only the leg to the waypoint being approached is offered for checking.
        let ahead = m.ahead().expect("moving");
        assert_eq!(ahead.last(), Some(&ne(20.0, 0.0)));
        // The planner's way round: (10, 6), then the waypoint.
        m.reroute(origin(), &[ne(10.0, 6.0), ne(20.0, 0.0)])
            .expect("inside the fence");
        assert!(m.detoured());
        assert_eq!(m.status().active_waypoint, Some(0));
        assert_eq!(m.target(), Some(ne(20.0, 0.0)));
        assert_eq!(
            m.ahead().expect("moving")[1..],
            [ne(10.0, 6.0), ne(20.0, 0.0)]
        );
        let path = m.planned_path();
        assert_eq!(
            path,
            vec![ne(0.0, 0.0), ne(10.0, 6.0), ne(20.0, 0.0), ne(40.0, 0.0)]
        );
        // A perfect vessel follows it: waypoint 0, then 1, numbered as the operator sent them.
        let (mut t, mut r) = (
            0.0,
            m.reference(0.0, &at(Vector3::zeros())).expect("active"),
        );
        let mut seen = Vec::new();
        while t < 300.0 {
            t += 0.05;
            r = m.reference(t, &at(r.q)).expect("active");
            let w = m.status().active_waypoint;
            if seen.last() != Some(&w) {
                seen.push(w);
            }
        }
        assert_eq!(seen, vec![Some(0), Some(1)]);
        assert!(m.status().arrived);
        // A detour outside the fence is refused and the plan stays.
        let mut m = mission();
        m.start(&waypoints(&[(20.0, 0.0)]), origin())
            .expect("valid");
        let before = m.planned_path();
        assert!(
            m.reroute(origin(), &[ne(10.0, 70.0), ne(20.0, 0.0)])
                .is_err()
        );
        assert_eq!(m.planned_path(), before);
    }

    #[test]
    fn a_vessel_on_the_reference_follows_it_to_the_end_and_holds() {
        let mut m = mission();
        m.start(&waypoints(&[(20.0, 0.0), (20.0, 20.0)]), origin())
            .expect("valid");
        let (mut t, mut r) = (
            0.0,
            m.reference(0.0, &at(Vector3::zeros())).expect("active"),
        );
        while t < 200.0 {
            t += 0.05;
            // A perfect vessel: wherever the reference was.
            r = m.reference(t, &at(r.q)).expect("active");
        }
        let s = m.status();
        assert!(s.arrived && s.active_waypoint == Some(1), "{s:?}");
        assert!((r.q - Vector3::new(20.0, 20.0, std::f64::consts::FRAC_PI_2)).norm() < 1e-9);
        assert_eq!(m.planned_path().len(), 3);
    }

    #[test]
    fn the_reference_waits_for_a_vessel_that_falls_behind() {
        let mut m = mission();
        m.start(&waypoints(&[(40.0, 0.0)]), origin())
            .expect("valid");
        // A vessel stuck at the start: the reference advances only until it is 4 m ahead.
        let stuck = at(Vector3::zeros());
        let mut r = Reference::default();
        for i in 0..1200 {
            r = m.reference(i as f64 * 0.05, &stuck).expect("active");
        }
        assert!(r.q.x < 4.0 && r.q.x > 1.5, "reference at {}", r.q.x);
        // After 60 s without progress the mission aborts to holding where the vessel is.
        for i in 1200..2400 {
            r = m.reference(i as f64 * 0.05, &stuck).expect("active");
        }
        let s = m.status();
        assert_eq!(s.kind, MissionKind::StationKeep);
        assert!(s.aborted.is_some_and(|a| a.contains("no progress")));
        assert!(r.q.norm() < 1e-9);
    }

    #[test]
    fn leaving_the_fence_aborts_to_station_keeping() {
        let mut m = mission();
        m.start(&waypoints(&[(45.0, 0.0)]), origin())
            .expect("valid");
        m.reference(0.0, &at(Vector3::zeros()));
        let outside = at(Vector3::new(55.0, 0.0, 0.0));
        let r = m.reference(0.05, &outside).expect("holds");
        let s = m.status();
        assert_eq!(s.kind, MissionKind::StationKeep);
        assert!(s.aborted.is_some_and(|a| a.contains("geofence")));
        assert!((r.q - outside.q).norm() < 1e-9);
    }

    #[test]
    fn return_home_goes_to_where_the_vessel_was_first_armed() {
        let mut m = mission();
        m.set_home_once(NorthEast {
            north_m: -5.0,
            east_m: 3.0,
        });
        m.set_home_once(NorthEast {
            north_m: 30.0,
            east_m: 30.0,
        });
        let here = Pose2 {
            north_m: 20.0,
            east_m: 20.0,
            yaw_rad: 1.0,
        };
        m.start(&MissionSpec::ReturnHome, here).expect("home known");
        let s = m.status();
        assert_eq!(s.kind, MissionKind::ReturnHome);
        assert_eq!((s.waypoints[0].north_m, s.waypoints[0].east_m), (-5.0, 3.0));
        m.start(&MissionSpec::Abort, here).expect("abort");
        assert_eq!(m.status().kind, MissionKind::StationKeep);
        m.stop("killed");
        assert_eq!(m.status().kind, MissionKind::Idle);
        assert_eq!(m.status().aborted.as_deref(), Some("killed"));
    }
}
