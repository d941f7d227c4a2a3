//! One simulated vessel and its full onboard stack, without a bus: the shore's heartbeats are
//! generated at 10 Hz of simulated time and commands go straight to the stack. Link time is
//! simulated time, so a run is deterministic for its seed and runs as fast as the CPU allows.
//! `vessel score` and the closed-loop mission tests use it; `vessel sim` runs the same stack
//! behind Zenoh.

use shared::messages::{Command, Heartbeat};
use shared::mission::Geofence;

use super::environment::EnvironmentConfig;
use super::world::{SimVessel, World, WorldSpec};
use crate::autonomy::{CommandRefusal, Site, StackError, VesselStack};
use crate::config::VesselSettings;
use crate::control::PlanarMotion;
use crate::services::fleet::PHYSICS_DT_S;
use shared::keys::VesselId;

/// Heartbeat period of the generated shore, s (the ground station's rate).
pub const HEARTBEAT_PERIOD_S: f64 = 0.1;

/// A vessel in a world, stepped by hand.
#[derive(Debug)]
pub struct HeadlessVessel {
    world: World,
    stack: VesselStack,
    control_every: u64,
    heartbeat_every: u64,
    steps: u64,
    /// False stops the generated heartbeats (to test the e-stop).
    pub heartbeats: bool,
}

impl HeadlessVessel {
    /// The first spawn of `spec`, in `environment`, randomness from `seed`.
    pub fn new(
        spec: WorldSpec,
        environment: EnvironmentConfig,
        settings: VesselSettings,
        seed: u64,
    ) -> Result<Self, StackError> {
        let c = settings.get().clone();
        let file = spec.file().clone();
        let site = Site {
            datum: file.datum,
            geofence: Geofence(file.geofence.clone()),
            simulated: true,
        };
        let stack = VesselStack::new(VesselId::simulated(0), settings, site)?;
        let sim = SimVessel::new(c.hull, c.thrusters, spec.spawn(0));
        let every = |period_s: f64| ((period_s / PHYSICS_DT_S).round() as u64).max(1);
        let mut v = Self {
            world: World::with_environment(spec, vec![sim], environment, seed),
            stack,
            control_every: every(1.0 / c.rates.control_hz),
            heartbeat_every: every(HEARTBEAT_PERIOD_S),
            steps: 0,
            heartbeats: true,
        };
        v.beat();
        // One control step so the stack has a navigation solution before any command.
        v.control();
        Ok(v)
    }

    fn beat(&mut self) {
        let hb = Heartbeat {
            station: "headless".into(),
            kill: false,
        };
        self.stack.on_heartbeat(self.world.time_s(), &hb);
    }

    fn control(&mut self) {
        let t = self.world.time_s();
        let nav = Some(self.navigation());
        let readings = self.world.vessels()[0].thruster_readings();
        let out = self.stack.control_step(t, t, nav, &readings);
        if let Some(sim) = self.world.vessel_mut(0) {
            sim.command(out.demands, out.powered);
        }
    }

    /// Send a command as the operator would.
    pub fn command(&mut self, command: &Command) -> Result<(), CommandRefusal> {
        self.stack.on_command(self.world.time_s(), command)
    }

    /// Advance one physics step.
    pub fn step(&mut self) {
        if self.heartbeats && self.steps.is_multiple_of(self.heartbeat_every) {
            self.beat();
        }
        if self.stack.tick_safety(self.world.time_s()).is_some() {
            let out = self.stack.output();
            if let Some(sim) = self.world.vessel_mut(0) {
                sim.command(out.demands, out.powered);
            }
        }
        if self.steps.is_multiple_of(self.control_every) {
            self.control();
        }
        self.world.step(PHYSICS_DT_S);
        self.steps += 1;
    }

    /// Advance `seconds`, calling `each` after every step.
    pub fn run_for(&mut self, seconds: f64, mut each: impl FnMut(&Self)) {
        let steps = (seconds / PHYSICS_DT_S).round() as u64;
        for _ in 0..steps {
            self.step();
            each(self);
        }
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.world.time_s()
    }

    /// The true planar motion.
    pub fn navigation(&self) -> PlanarMotion {
        self.world.vessels()[0].planar_motion(self.world.environment().current_ned())
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The onboard stack.
    pub fn stack(&self) -> &VesselStack {
        &self.stack
    }
}
