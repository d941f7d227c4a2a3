//! One vessel's onboard stack wired together, stepped by time: heartbeats and operator
//! commands in, thruster demands and telemetry out. For now the stack is the e-stop
//! ([`crate::safety`]), RobotX remote operation and the propeller model ([`crate::thrust`]);
//! the controller, allocator, estimator and mission plug in here.
//!
//! Two clocks are passed in: link time (monotonic seconds, for everything the radio link
//! decides: heartbeat loss, remote set-point lapse) and the vessel's own time (simulated or
//! real) for control. On a real boat they are the same clock.

use shared::keys::VesselId;
use shared::messages::{
    Command, DriveMode, GeodeticPosition, Health, Heartbeat, ThrusterSetpoint, ThrusterStatus,
};

use crate::config::VesselSettings;
use crate::safety::{ArmRefusal, HeartbeatMonitor, SafetyState};
use crate::thrust::{PropellerModel, ThrusterDemand, ThrusterReading};

/// Why a command was refused; nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRefusal {
    /// Arming was refused by the e-stop monitor.
    #[error("cannot arm: {0}")]
    Arm(#[from] ArmRefusal),
    /// Remote set points while not armed.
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

/// One vessel's onboard stack.
#[derive(Debug)]
pub struct VesselStack {
    id: VesselId,
    settings: VesselSettings,
    safety: HeartbeatMonitor,
    propellers: [PropellerModel; 2],
    remote: Option<RemoteSetpoint>,
    output: ActuatorOutput,
}

fn state_name(s: SafetyState) -> &'static str {
    match s {
        SafetyState::Disarmed => "disarmed",
        SafetyState::Armed => "armed",
        SafetyState::Killed(_) => "killed",
    }
}

impl VesselStack {
    /// A disarmed stack with its thrusters at rest.
    pub fn new(id: VesselId, settings: VesselSettings) -> Self {
        let c = settings.get();
        let idle = ThrusterStatus {
            force_n: 0.0,
            angle_rad: 0.0,
            propeller_radps: 0.0,
        };
        Self {
            id,
            safety: HeartbeatMonitor::new(c.safety),
            propellers: c.thrusters.map(|t| PropellerModel::new(t.propeller)),
            settings,
            remote: None,
            output: ActuatorOutput {
                demands: [ThrusterDemand::default(); 2],
                powered: false,
                status: [idle; 2],
            },
        }
    }

    /// The vessel's id.
    pub fn id(&self) -> &VesselId {
        &self.id
    }

    /// The e-stop state.
    pub fn safety_state(&self) -> SafetyState {
        self.safety.state()
    }

    /// A heartbeat arrived at link time `link_s`.
    pub fn on_heartbeat(&mut self, link_s: f64, heartbeat: &Heartbeat) {
        self.safety.on_heartbeat(link_s, heartbeat.kill);
        self.apply_safety();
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
            }
            Command::Estop => {
                self.safety.on_estop();
                self.apply_safety();
            }
            Command::Remote { thrusters } => {
                let thrusters = self.validate_remote(thrusters)?;
                if !self.safety.thrust_allowed() {
                    return Err(CommandRefusal::NotArmed {
                        state: state_name(self.safety.state()),
                    });
                }
                self.remote = Some(RemoteSetpoint {
                    thrusters,
                    received_link_s: link_s,
                });
            }
        }
        Ok(())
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

    /// A control step at link time `link_s` with the thrusters' latest readings.
    pub fn control_step(&mut self, link_s: f64, readings: &[ThrusterReading; 2]) -> ActuatorOutput {
        self.safety.tick(link_s);
        let active = self.remote_active(link_s);
        let setpoints = match (active, self.remote) {
            (true, Some(r)) => r.thrusters,
            // Hold the last steering angle, zero thrust.
            _ => self.output.status.map(|s| ThrusterSetpoint {
                force_n: 0.0,
                angle_rad: s.angle_rad,
            }),
        };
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
        self.output.powered = self.safety.thrust_allowed();
        self.apply_safety();
        self.output
    }

    /// Zero every demand when thrust is not allowed: killed means zero thrust now.
    fn apply_safety(&mut self) {
        if !self.safety.thrust_allowed() {
            self.output.powered = false;
            self.remote = None;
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

    /// The `health` message at `link_s`.
    pub fn health(&self, link_s: f64, datum: GeodeticPosition, simulated: bool) -> Health {
        let state = self.safety.state();
        Health {
            mode: DriveMode::Remote,
            armed: state == SafetyState::Armed,
            killed: matches!(state, SafetyState::Killed(_)),
            kill_reason: match state {
                SafetyState::Killed(r) => Some(r),
                _ => None,
            },
            heartbeat_age_s: self.safety.heartbeat_age_s(link_s),
            remote_active: self.remote_active(link_s),
            thrusters: self.output.status.to_vec(),
            datum,
            simulated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::messages::KillReason;

    fn stack() -> VesselStack {
        VesselStack::new(VesselId::simulated(0), VesselSettings::default())
    }

    fn hb(kill: bool) -> Heartbeat {
        Heartbeat {
            station: "test".into(),
            kill,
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
        let out = s.control_step(0.05, &r);
        assert!(out.powered);
        assert!(out.demands[0].speed_radps > 0.0);
        assert!((out.status[1].force_n - 100.0).abs() < 1e-9);
        assert!((out.demands[1].angle_rad - 0.2).abs() < 1e-12);
        // Heartbeats keep coming but no new set point: thrust lapses after 1 s.
        for i in 1..=12 {
            s.on_heartbeat(i as f64 * 0.1, &hb(false));
        }
        let out = s.control_step(1.2, &r);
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
        let before = s.control_step(0.01, &[ThrusterReading::default(); 2]);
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
            s.control_step(0.03, &[ThrusterReading::default(); 2]),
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
            s.control_step(0.1, &[ThrusterReading::default(); 2])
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
        let h = s.health(
            0.51,
            GeodeticPosition {
                lat_deg: 0.0,
                lon_deg: 0.0,
                height_m: 0.0,
            },
            true,
        );
        assert!(h.killed && !h.armed);
        assert_eq!(h.kill_reason, Some(KillReason::HeartbeatLost));
        // A late heartbeat does not bring thrust back.
        s.on_heartbeat(0.6, &hb(false));
        assert!(
            !s.control_step(0.6, &[ThrusterReading::default(); 2])
                .powered
        );
    }

    #[test]
    fn heartbeat_kill_flag_cuts_thrust_immediately() {
        let mut s = stack();
        s.on_heartbeat(0.0, &hb(false));
        s.on_command(0.0, &Command::Arm).expect("arms");
        s.on_command(0.0, &drive(200.0, 0.0)).expect("drives");
        s.control_step(0.05, &[ThrusterReading::default(); 2]);
        s.on_heartbeat(0.1, &hb(true));
        assert!(!s.output().powered);
        assert_eq!(s.output().status[0].force_n, 0.0);
    }
}
