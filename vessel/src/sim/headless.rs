//! One simulated vessel and its full onboard stack, without a bus: the shore's heartbeats are
//! generated at 10 Hz of simulated time, commands go straight to the stack, and the simulated
//! sensors feed its navigation filter every physics step. Link time is
//! simulated time, so a run is deterministic for its seed and runs as fast as the CPU allows.
//! `vessel score` and the closed-loop mission tests use it; `vessel sim` runs the same stack
//! behind Zenoh.

use nalgebra::Vector3;
use shared::geodesy::{Geodetic, LocalNed};
use shared::messages::{Command, Heartbeat};

use super::acoustics::PingSchedule;
use super::cameras::{SimulatedCameras, View, VisionMode};
use super::environment::EnvironmentConfig;
use super::sensors::{Readings, SensorSuite, TrueMotion};
use super::waves::WaveMotion;
use super::world::{SimVessel, World, WorldSpec};
use crate::autonomy::{CommandRefusal, Site, StackError, VesselStack};
use crate::config::VesselSettings;
use crate::control::PlanarMotion;
use crate::estimation::models::NavState;
use crate::services::fleet::PHYSICS_DT_S;
use shared::keys::VesselId;

/// Heartbeat period of the generated shore, s (the ground station's rate).
pub const HEARTBEAT_PERIOD_S: f64 = 0.1;

/// A vessel in a world, stepped by hand.
#[derive(Debug)]
pub struct HeadlessVessel {
    world: World,
    stack: VesselStack,
    sensors: SensorSuite,
    waves: WaveMotion,
    last_readings: Readings,
    control_every: u64,
    heartbeat_every: u64,
    steps: u64,
    /// False stops the generated heartbeats (to test the e-stop).
    pub heartbeats: bool,
    /// The cameras, once [`HeadlessVessel::enable_cameras`] is called.
    cameras: Option<SimulatedCameras>,
    detections_every: u64,
    /// The hydrophones, once [`HeadlessVessel::enable_acoustics`] is called in a world with a
    /// pinger.
    acoustics: Option<PingSchedule>,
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
        let stack = VesselStack::new(VesselId::simulated(0), settings, Site::simulated(&spec))?;
        let sensors = SensorSuite::new(
            c.sensors,
            Vector3::from(file.magnetic_field_ned_ut),
            LocalNed::new(Geodetic::from(file.datum)),
            seed,
        )
        .with_landmarks(spec.landmarks());
        let waves = WaveMotion::new(&file.waves, seed);
        let sim = SimVessel::new(c.hull, c.thrusters, spec.spawn(0)).with_battery(c.battery);
        let every = |period_s: f64| ((period_s / PHYSICS_DT_S).round() as u64).max(1);
        let mut v = Self {
            world: World::with_environment(spec, vec![sim], environment, seed),
            stack,
            sensors,
            waves,
            last_readings: Readings::default(),
            control_every: every(1.0 / c.rates.control_hz),
            heartbeat_every: every(HEARTBEAT_PERIOD_S),
            steps: 0,
            heartbeats: true,
            cameras: None,
            detections_every: every(1.0 / c.rates.detections_hz),
            acoustics: None,
        };
        v.beat();
        // Run the sensors until the navigation filter has started (its first GPS fix after a
        // magnetometer sample, well under a second), so commands find a position.
        for _ in 0..200 {
            v.sense();
            if v.stack.navigator().initialised() {
                break;
            }
        }
        v.control();
        Ok(v)
    }

    /// Gives the vessel its cameras at fidelity `mode` (seeded with the vessel's seed): every
    /// detection period their frames go to the stack's obstacle map.
    pub fn enable_cameras(&mut self, mode: VisionMode, seed: u64) -> Result<(), String> {
        let c = self.stack.settings().get();
        self.cameras = Some(SimulatedCameras::new(mode, &c.cameras, &c.vision, seed)?);
        Ok(())
    }

    /// How the cameras see, if it has them.
    pub fn vision(&self) -> Option<VisionMode> {
        self.cameras.as_ref().map(SimulatedCameras::mode)
    }

    /// Gives the vessel its hydrophones (noise from `seed`) if the world has a pinger: each
    /// ping's window goes to the stack once it has been heard whole. False without a pinger.
    pub fn enable_acoustics(&mut self, seed: u64) -> bool {
        let Some(pinger) = self.world.spec().file().pinger.clone() else {
            return false;
        };
        let config = &self.stack.settings().get().acoustics;
        self.acoustics = Some(PingSchedule::new(config, pinger, seed));
        true
    }

    fn listen(&mut self) {
        let t = self.world.time_s();
        let truth = self.true_motion();
        if let Some(window) = self
            .acoustics
            .as_mut()
            .and_then(|a| a.due(t, &truth, &self.waves))
        {
            self.stack.on_ping_window(&window);
        }
    }

    fn look(&mut self) {
        let Some(cameras) = self.cameras.as_mut() else {
            return;
        };
        let time_s = self.world.time_s();
        let pose = self.world.vessels()[0].pose();
        let w = self.waves.at(time_s);
        let position = Vector3::new(pose.north_m, pose.east_m, w.heave.0);
        let rpy = [w.roll.0, w.pitch.0, pose.yaw_rad];
        let view = View {
            objects: &self.world.spec().file().objects,
            others: &[],
            position_ned_m: position,
            rpy_rad: rpy,
            time_s,
            lighting: self.world.spec().file().lighting.after(time_s),
        };
        let seen = cameras.frames(&view, self.stack.camera_attention());
        self.stack.on_camera_frames(
            time_s,
            cameras.last_frame_cameras(),
            &seen,
            Some((position, rpy)),
        );
    }

    fn beat(&mut self) {
        let hb = Heartbeat {
            station: "headless".into(),
            kill: false,
            bulk_backoff: 0,
        };
        self.stack.on_heartbeat(self.world.time_s(), &hb);
    }

    fn sense(&mut self) {
        let t = self.world.time_s();
        let truth = self.true_motion();
        let readings = self.sensors.sample(t, &truth);
        self.stack.on_readings(&readings);
        self.last_readings = readings;
    }

    /// What the sensors delivered at the last step (to record a sequence).
    pub fn last_readings(&self) -> Readings {
        self.last_readings
    }

    /// The true 6-DOF motion now.
    pub fn true_motion(&self) -> TrueMotion {
        let t = self.world.time_s();
        TrueMotion::of(
            &self.world.vessels()[0],
            &self.waves.at(t),
            self.world.environment().current_ned(),
        )
    }

    /// The true navigation state now (η, ν, the body acceleration over the last step and the
    /// sensors' true gyro bias).
    pub fn true_state(&self) -> NavState {
        self.true_motion()
            .nav_state(&self.sensors.true_accel_body(), &self.sensors.gyro_bias())
    }

    /// The sensors.
    pub fn sensors(&self) -> &SensorSuite {
        &self.sensors
    }

    /// The sensors (to force a GPS outage, say).
    pub fn sensors_mut(&mut self) -> &mut SensorSuite {
        &mut self.sensors
    }

    fn control(&mut self) {
        let t = self.world.time_s();
        let nav = Some(self.navigation());
        let readings = self.world.vessels()[0].thruster_readings();
        self.stack.on_battery(self.world.vessels()[0].battery());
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
        self.sense();
        self.listen();
        if self.steps.is_multiple_of(self.detections_every) {
            self.look();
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

    /// The true planar motion (what scoring measures).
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

    /// The onboard stack, to take what it produced (its Technical Director reports).
    pub fn stack_mut(&mut self) -> &mut VesselStack {
        &mut self.stack
    }
}
