//! A simulated world: a datum, a geofence, objects on the water, the weather, and the vessels
//! in it. Loaded from a TOML world file (`config/worlds/`), validated before use, and stepped
//! by time passed in; all randomness comes from one generator seeded from the run's seed.

use std::path::Path;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use shared::messages::{BatteryStatus, Colour, GeodeticPosition, NorthEast, ObjectClass, Symbol};

use super::battery::{BatteryConfig, SimBattery};
use super::environment::{Environment, EnvironmentConfig};
use super::hull::{HullConfig, HullModel, PlanarState};
use super::thruster::{SimThruster, ThrusterConfig};
use crate::kinematics::{BodyVelocity, Pose, wrap_angle};
use crate::thrust::{ThrusterDemand, ThrusterReading};

/// The default world: Marina Bay, Singapore, the 2014 Maritime RobotX Challenge venue.
pub const DEFAULT_WORLD_TOML: &str = include_str!("../../../config/worlds/marina-bay.toml");

/// Kinds of objects placed in a world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// A spherical buoy.
    Buoy,
    /// A cylindrical totem.
    Totem,
    /// A dock placard.
    Placard,
    /// The light buoy.
    LightBuoy,
}

impl ObjectKind {
    /// The class vision reports an object of this kind as.
    pub fn class(self) -> ObjectClass {
        match self {
            ObjectKind::Buoy => ObjectClass::Buoy,
            ObjectKind::Totem => ObjectClass::Totem,
            ObjectKind::Placard => ObjectClass::Placard,
            ObjectKind::LightBuoy => ObjectClass::LightBuoy,
        }
    }
}

/// An object on the water.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldObject {
    /// What it is.
    pub kind: ObjectKind,
    /// Its colour: a buoy's or totem's paint, a placard's symbol, the light buoy's post.
    pub colour: Colour,
    /// Position, m north of the datum.
    pub north_m: f64,
    /// Position, m east of the datum.
    pub east_m: f64,
    /// Radius, m: a buoy's sphere, a totem's cylinder, half a placard's width, the light
    /// buoy's lamp.
    pub radius_m: f64,
    /// Height above the water, m: a totem's top, a placard's top edge, the light buoy's lamp
    /// top. Defaults by kind (see [`WorldObject::height`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
    /// A placard's symbol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symbol: Option<Symbol>,
    /// The direction a placard faces (its outward normal), degrees clockwise from north.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub facing_deg: Option<f64>,
    /// The light buoy's colour sequence, one colour a second, then two seconds dark.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sequence: Vec<Colour>,
    /// Where the light buoy's cycle is at time 0, s (0 when absent: the first colour starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase_s: Option<f64>,
}

impl WorldObject {
    /// A buoy of `colour` and `radius_m` at (north, east).
    pub fn buoy(colour: Colour, north_m: f64, east_m: f64, radius_m: f64) -> Self {
        Self {
            kind: ObjectKind::Buoy,
            colour,
            north_m,
            east_m,
            radius_m,
            height_m: None,
            symbol: None,
            facing_deg: None,
            sequence: Vec::new(),
            phase_s: None,
        }
    }

    /// Height above the water, m: as written, or the kind's default (a totem 1.0 m, a placard's
    /// top edge 2.0 m, the light buoy's lamp top 2.0 m; a buoy's top is 1.5 radii, its centre
    /// floating half a radius above the water).
    pub fn height(&self) -> f64 {
        self.height_m.unwrap_or(match self.kind {
            ObjectKind::Buoy => 1.5 * self.radius_m,
            ObjectKind::Totem => 1.0,
            ObjectKind::Placard | ObjectKind::LightBuoy => 2.0,
        })
    }

    /// The light buoy's lamp colour at time `time_s`, or `None` while dark (and for anything
    /// that is not a light buoy).
    pub fn lamp_colour(&self, time_s: f64) -> Option<Colour> {
        if self.kind != ObjectKind::LightBuoy || self.sequence.is_empty() {
            return None;
        }
        let period = self.sequence.len() as f64 + 2.0;
        let slot = (time_s + self.phase_s.unwrap_or(0.0))
            .rem_euclid(period)
            .floor() as usize;
        self.sequence.get(slot).copied()
    }

    fn check(&self) -> Result<(), String> {
        let finite = [self.north_m, self.east_m, self.radius_m]
            .iter()
            .chain(self.height_m.iter())
            .chain(self.facing_deg.iter())
            .chain(self.phase_s.iter())
            .all(|v| v.is_finite());
        if !(finite && self.radius_m > 0.0 && self.radius_m <= 5.0) {
            return Err(format!("object {self:?} has a bad position or radius"));
        }
        if !(self.height() > 0.0 && self.height() <= 10.0) {
            return Err(format!("object {self:?}: height must be in (0, 10] m"));
        }
        match self.kind {
            ObjectKind::Placard if self.symbol.is_none() || self.facing_deg.is_none() => {
                Err(format!(
                    "placard at {} N {} E needs a symbol and facing_deg",
                    self.north_m, self.east_m
                ))
            }
            ObjectKind::Placard if self.height() < 2.0 * self.radius_m => Err(format!(
                "placard at {} N {} E: its top ({} m) is below its bottom",
                self.north_m,
                self.east_m,
                self.height()
            )),
            ObjectKind::LightBuoy if self.sequence.is_empty() => Err(format!(
                "light buoy at {} N {} E needs a colour sequence",
                self.north_m, self.east_m
            )),
            _ => Ok(()),
        }
    }
}

/// A dock (RobotX "identify symbols and dock"): a straight wall with `bays` bays side by
/// side, each `bay_width_m` wide between fingers reaching `finger_m` out from the wall. The
/// bays' placards are objects of kind placard on the wall; a white post at each finger's tip
/// is a totem.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DockSpec {
    /// The middle of the wall, m north of the datum.
    pub north_m: f64,
    /// The middle of the wall, m east of the datum.
    pub east_m: f64,
    /// The direction the bays open towards, degrees clockwise from north.
    pub facing_deg: f64,
    /// How many bays.
    #[serde(default = "DockSpec::default_bays")]
    pub bays: usize,
    /// A bay's width between fingers, m.
    #[serde(default = "DockSpec::default_bay_width")]
    pub bay_width_m: f64,
    /// How far the fingers reach out from the wall, m.
    #[serde(default = "DockSpec::default_finger")]
    pub finger_m: f64,
}

impl DockSpec {
    fn default_bays() -> usize {
        3
    }
    fn default_bay_width() -> f64 {
        5.0
    }
    fn default_finger() -> f64 {
        6.0
    }

    /// A three-bay dock of the default size at (north, east) facing `facing_deg`.
    pub fn new(north_m: f64, east_m: f64, facing_deg: f64) -> Self {
        Self {
            north_m,
            east_m,
            facing_deg,
            bays: Self::default_bays(),
            bay_width_m: Self::default_bay_width(),
            finger_m: Self::default_finger(),
        }
    }

    /// The direction the bays open towards, rad from north.
    pub fn normal_rad(&self) -> f64 {
        self.facing_deg.to_radians()
    }

    /// A point `along` metres along the wall from its middle (to the right facing the dock
    /// from the water is negative) and `out` metres out from it.
    pub fn at(&self, along: f64, out: f64) -> NorthEast {
        let n = self.normal_rad();
        let a = n + std::f64::consts::FRAC_PI_2;
        NorthEast {
            north_m: self.north_m + along * a.cos() + out * n.cos(),
            east_m: self.east_m + along * a.sin() + out * n.sin(),
        }
    }

    /// (along, out) of `p` in the dock's frame.
    pub fn frame_of(&self, p: NorthEast) -> (f64, f64) {
        let n = self.normal_rad();
        let a = n + std::f64::consts::FRAC_PI_2;
        let (dn, de) = (p.north_m - self.north_m, p.east_m - self.east_m);
        (dn * a.cos() + de * a.sin(), dn * n.cos() + de * n.sin())
    }

    /// Half the wall's length, m.
    pub fn half_length_m(&self) -> f64 {
        0.5 * self.bays as f64 * self.bay_width_m
    }

    /// Where bay `k`'s centre line is, m along the wall.
    pub fn bay_along(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.bay_width_m - self.half_length_m()
    }

    /// Where finger `f` (0 to `bays`) is, m along the wall.
    pub fn finger_along(&self, f: usize) -> f64 {
        f as f64 * self.bay_width_m - self.half_length_m()
    }

    /// The bay that wholly holds the points `corners` (a hull's), if one does.
    pub fn bay_holding(&self, corners: &[NorthEast]) -> Option<usize> {
        let local: Vec<(f64, f64)> = corners.iter().map(|&p| self.frame_of(p)).collect();
        (0..self.bays).find(|&k| {
            local.iter().all(|&(along, out)| {
                (along - self.bay_along(k)).abs() < 0.5 * self.bay_width_m
                    && out > 0.0
                    && out < self.finger_m
            })
        })
    }

    /// The wall and the fingers as posts every 0.2 m, (north, east, radius 0.1 m): what a
    /// hull can touch.
    pub fn structure(&self) -> Vec<(f64, f64, f64)> {
        let mut posts = Vec::new();
        let wall = (2.0 * self.half_length_m() / 0.2).round() as usize;
        for k in 0..=wall {
            let p = self.at(-self.half_length_m() + 0.2 * k as f64, 0.0);
            posts.push((p.north_m, p.east_m, 0.1));
        }
        let finger = (self.finger_m / 0.2).round() as usize;
        for f in 0..=self.bays {
            for k in 0..=finger {
                let p = self.at(self.finger_along(f), 0.2 * k as f64);
                posts.push((p.north_m, p.east_m, 0.1));
            }
        }
        posts
    }

    /// Whether `p` lies on the dock (within 0.5 m of its wall, fingers or the water between
    /// them): where its placards and finger posts are.
    pub fn covers(&self, p: NorthEast) -> bool {
        let (along, out) = self.frame_of(p);
        along.abs() <= self.half_length_m() + 0.5 && (-0.5..=self.finger_m + 0.5).contains(&out)
    }

    fn check(&self) -> Result<(), String> {
        let finite = [
            self.north_m,
            self.east_m,
            self.facing_deg,
            self.bay_width_m,
            self.finger_m,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !(finite
            && (1..=8).contains(&self.bays)
            && (3.0..=20.0).contains(&self.bay_width_m)
            && (2.0..=20.0).contains(&self.finger_m))
        {
            return Err(format!(
                "dock {self:?}: needs a finite position and facing, 1-8 bays 3-20 m wide and fingers 2-20 m long"
            ));
        }
        Ok(())
    }
}

/// Where a vessel starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spawn {
    /// m north of the datum.
    pub north_m: f64,
    /// m east of the datum.
    pub east_m: f64,
    /// Heading, degrees clockwise from north.
    pub yaw_deg: f64,
}

/// A world file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// A name for people.
    pub name: String,
    /// Origin of the NED frame.
    pub datum: GeodeticPosition,
    /// Weather.
    #[serde(default)]
    pub environment: EnvironmentConfig,
    /// The light at the start (the time of day moves on with simulated time).
    #[serde(default)]
    pub lighting: super::render::Lighting,
    /// The operating area, a simple polygon in NED (at least 3 vertices).
    pub geofence: Vec<NorthEast>,
    /// Objects on the water.
    #[serde(default)]
    pub objects: Vec<WorldObject>,
    /// Docks (their placards and finger posts are among the objects).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub docks: Vec<DockSpec>,
    /// Start poses, used in order; vessels beyond the list start in a row behind the last.
    #[serde(default)]
    pub spawns: Vec<Spawn>,
    /// Wave-driven roll, pitch and heave.
    #[serde(default)]
    pub waves: super::waves::WaveConfig,
    /// The Earth's magnetic field m^n at the site (north, east, down), µT.
    #[serde(default = "default_magnetic_field")]
    pub magnetic_field_ned_ut: [f64; 3],
    /// An acoustic pinger on the bottom (the hydroacoustic task), if there is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinger: Option<super::acoustics::PingerSpec>,
}

/// The field at Marina Bay, Singapore (WMM, rounded): 41.6 µT, inclination −16°, declination
/// 0.2° east.
fn default_magnetic_field() -> [f64; 3] {
    [40.0, 0.14, -11.5]
}

/// Why a world file is unusable.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// Not readable.
    #[error("reading world file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The failure.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML for a world.
    #[error("parsing world file: {0}")]
    Parse(#[from] toml::de::Error),
    /// Parsed but wrong.
    #[error("invalid world {name:?}: {reason}")]
    Invalid {
        /// World name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// A validated world description.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldSpec {
    file: WorldFile,
}

impl WorldSpec {
    /// Parse and validate TOML text.
    pub fn from_toml(text: &str) -> Result<Self, WorldError> {
        let file: WorldFile = toml::from_str(text)?;
        Self::validate(file)
    }

    /// Read, parse and validate a file.
    pub fn load(path: &Path) -> Result<Self, WorldError> {
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// The world as TOML, in the form [`WorldSpec::from_toml`] reads.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(&self.file)
    }

    /// The built-in default world.
    pub fn default_world() -> Self {
        match Self::from_toml(DEFAULT_WORLD_TOML) {
            Ok(w) => w,
            // The file is compiled in and checked by a test; reaching this is a build defect.
            Err(e) => panic!("the embedded default world is invalid: {e}"),
        }
    }

    /// A world from its description, checked as a file would be.
    pub fn from_file(file: WorldFile) -> Result<Self, WorldError> {
        Self::validate(file)
    }

    fn validate(file: WorldFile) -> Result<Self, WorldError> {
        let bad = |reason: String| WorldError::Invalid {
            name: file.name.clone(),
            reason,
        };
        let d = &file.datum;
        if !(d.lat_deg.is_finite()
            && d.lat_deg.abs() <= 90.0
            && d.lon_deg.is_finite()
            && d.lon_deg.abs() <= 180.0
            && d.height_m.is_finite())
        {
            return Err(bad(format!("datum {d:?} is not a position on Earth")));
        }
        file.lighting
            .check()
            .map_err(|e| bad(format!("lighting: {e}")))?;
        if let Some(p) = &file.pinger {
            p.validate().map_err(bad)?;
        }
        if file.geofence.len() < 3 {
            return Err(bad("the geofence needs at least 3 vertices".into()));
        }
        if file
            .geofence
            .iter()
            .any(|p| !p.north_m.is_finite() || !p.east_m.is_finite())
        {
            return Err(bad("geofence vertex is not finite".into()));
        }
        let w = &file.waves;
        let wave_values = [
            w.roll_amplitude_deg,
            w.pitch_amplitude_deg,
            w.heave_amplitude_m,
            w.period_s,
        ];
        if wave_values.iter().any(|v| !v.is_finite() || *v < 0.0)
            || w.roll_amplitude_deg > 30.0
            || w.pitch_amplitude_deg > 30.0
            || (w.period_s == 0.0 && wave_values[..3].iter().any(|a| *a > 0.0))
        {
            return Err(bad(format!(
                "waves {w:?}: amplitudes must be 0-30° (roll, pitch), heave ≥ 0, and the period positive when anything moves"
            )));
        }
        if file.magnetic_field_ned_ut.iter().any(|v| !v.is_finite())
            || Vector3::from(file.magnetic_field_ned_ut).norm() < 1.0
        {
            return Err(bad(format!(
                "magnetic field {:?} µT is not finite or implausibly weak",
                file.magnetic_field_ned_ut
            )));
        }
        let e = &file.environment;
        let env_values = [
            e.current_north_mps,
            e.current_east_mps,
            e.wind_speed_mps,
            e.wind_from_deg,
            e.gust_std_mps,
            e.gust_direction_std_deg,
            e.gust_time_constant_s,
        ];
        if env_values.iter().any(|v| !v.is_finite())
            || e.wind_speed_mps < 0.0
            || e.gust_std_mps < 0.0
            || e.gust_direction_std_deg < 0.0
            || e.gust_time_constant_s <= 0.0
        {
            return Err(bad(format!(
                "environment {e:?} has a negative or non-finite value"
            )));
        }
        for o in &file.objects {
            o.check().map_err(bad)?;
        }
        for d in &file.docks {
            d.check().map_err(bad)?;
        }
        let spec = Self { file };
        for s in &spec.file.spawns {
            if !spec.in_geofence(s.north_m, s.east_m) {
                return Err(WorldError::Invalid {
                    name: spec.file.name.clone(),
                    reason: format!("spawn {s:?} is outside the geofence"),
                });
            }
        }
        Ok(spec)
    }

    /// The world as the simulator publishes it on `fleet/{id}/world`: its name, every
    /// object's class, colour, position and size, and the pinger's surface position.
    pub fn view(&self) -> shared::messages::WorldView {
        let f = &self.file;
        shared::messages::WorldView {
            name: f.name.clone(),
            objects: f
                .objects
                .iter()
                .map(|o| shared::messages::WorldItem {
                    class: o.kind.class(),
                    colour: o.colour,
                    symbol: o.symbol,
                    position: NorthEast {
                        north_m: o.north_m,
                        east_m: o.east_m,
                    },
                    radius_m: o.radius_m,
                    height_m: o.height(),
                })
                .collect(),
            pinger: f.pinger.as_ref().map(|p| NorthEast {
                north_m: p.north_m,
                east_m: p.east_m,
            }),
        }
    }

    /// The world file.
    pub fn file(&self) -> &WorldFile {
        &self.file
    }

    /// The positions of the buoys and totems a camera can take bearings to (NED, at the
    /// waterline).
    pub fn landmarks(&self) -> Vec<Vector3<f64>> {
        self.file
            .objects
            .iter()
            .filter(|o| matches!(o.kind, ObjectKind::Buoy | ObjectKind::Totem))
            .map(|o| Vector3::new(o.north_m, o.east_m, 0.0))
            .collect()
    }

    /// True when (north, east) is inside the geofence polygon (even-odd rule).
    pub fn in_geofence(&self, north_m: f64, east_m: f64) -> bool {
        point_in_polygon(&self.file.geofence, north_m, east_m)
    }

    /// The start pose of the `index`-th vessel.
    pub fn spawn(&self, index: usize) -> Spawn {
        let spawns = &self.file.spawns;
        match spawns.get(index) {
            Some(s) => *s,
            None => {
                let last = spawns.last().copied().unwrap_or(Spawn {
                    north_m: 0.0,
                    east_m: 0.0,
                    yaw_deg: 0.0,
                });
                let extra = (index + 1).saturating_sub(spawns.len()) as f64;
                Spawn {
                    north_m: last.north_m - 8.0 * extra,
                    ..last
                }
            }
        }
    }
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(polygon: &[NorthEast], north_m: f64, east_m: f64) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for i in 0..n {
        let (a, b) = (polygon[i], polygon[(i + n - 1) % n]);
        if (a.north_m > north_m) != (b.north_m > north_m) {
            let t = (north_m - a.north_m) / (b.north_m - a.north_m);
            if east_m < a.east_m + t * (b.east_m - a.east_m) {
                inside = !inside;
            }
        }
    }
    inside
}

/// One simulated hull with its two thrusters.
#[derive(Debug, Clone)]
pub struct SimVessel {
    hull: HullModel,
    state: PlanarState,
    thrusters: [SimThruster; 2],
    battery: SimBattery,
}

impl SimVessel {
    /// A vessel at rest at `spawn`.
    pub fn new(hull: HullConfig, thrusters: [ThrusterConfig; 2], spawn: Spawn) -> Self {
        Self {
            hull: HullModel::new(hull),
            state: PlanarState {
                north_m: spawn.north_m,
                east_m: spawn.east_m,
                yaw_rad: spawn.yaw_deg.to_radians(),
                ..PlanarState::default()
            },
            thrusters: thrusters.map(SimThruster::new),
            battery: SimBattery::new(BatteryConfig::default()),
        }
    }

    /// The same vessel with its battery drawn from `config`.
    pub fn with_battery(mut self, config: BatteryConfig) -> Self {
        self.battery = SimBattery::new(config);
        self
    }

    /// What its battery monitor reports.
    pub fn battery(&self) -> BatteryStatus {
        self.battery.status()
    }

    /// Set both thrusters' references and the e-stop contactor.
    pub fn command(&mut self, demands: [ThrusterDemand; 2], powered: bool) {
        // A flat pack's monitor cuts the thrusters.
        let powered = powered && !self.battery.flat();
        for (t, d) in self.thrusters.iter_mut().zip(demands) {
            t.command(d, powered);
        }
    }

    /// The thrusters' readings, left then right.
    pub fn thruster_readings(&self) -> [ThrusterReading; 2] {
        [self.thrusters[0].reading(), self.thrusters[1].reading()]
    }

    /// Kinetic energy relative to the water, J.
    pub fn kinetic_energy_j(&self) -> f64 {
        self.hull.kinetic_energy_j(&self.nu_r())
    }

    fn nu_r(&self) -> Vector3<f64> {
        Vector3::new(
            self.state.surge_rel_mps,
            self.state.sway_rel_mps,
            self.state.yaw_rate_radps,
        )
    }

    /// True pose η (3-DOF: heave, roll and pitch are zero until waves are modelled).
    pub fn pose(&self) -> Pose {
        Pose {
            north_m: self.state.north_m,
            east_m: self.state.east_m,
            yaw_rad: wrap_angle(self.state.yaw_rad),
            ..Pose::default()
        }
    }

    /// True body velocity over ground ν, given the world's current.
    pub fn velocity(&self, current_ned: (f64, f64)) -> BodyVelocity {
        let (s, c) = self.state.yaw_rad.sin_cos();
        let (cu, cv) = (
            c * current_ned.0 + s * current_ned.1,
            -s * current_ned.0 + c * current_ned.1,
        );
        BodyVelocity {
            surge_mps: self.state.surge_rel_mps + cu,
            sway_mps: self.state.sway_rel_mps + cv,
            yaw_rate_radps: self.state.yaw_rate_radps,
            ..BodyVelocity::default()
        }
    }

    /// True planar motion q = (north, east, yaw) and q̇ in NED, the tracking law's view.
    pub fn planar_motion(&self, current_ned: (f64, f64)) -> crate::control::PlanarMotion {
        let pose = self.pose();
        let nu = self.velocity(current_ned);
        let (s, c) = pose.yaw_rad.sin_cos();
        crate::control::PlanarMotion {
            q: Vector3::new(pose.north_m, pose.east_m, pose.yaw_rad),
            q_dot: Vector3::new(
                c * nu.surge_mps - s * nu.sway_mps,
                s * nu.surge_mps + c * nu.sway_mps,
                nu.yaw_rate_radps,
            ),
        }
    }

    fn step(&mut self, env: &Environment, dt_s: f64) {
        let nu_r = self.nu_r();
        let mut tau = Vector3::zeros();
        for t in &mut self.thrusters {
            tau += t.step(&nu_r, dt_s);
        }
        let shaft_w: f64 = self.thrusters.iter().map(SimThruster::shaft_power_w).sum();
        self.battery.draw(shaft_w, dt_s);
        if self.battery.flat() {
            for t in &mut self.thrusters {
                t.cut();
            }
        }
        let v = self.velocity(env.current_ned());
        tau += env.wind_force(
            self.hull.config(),
            self.state.yaw_rad,
            v.surge_mps,
            v.sway_mps,
        );
        self.state = self.hull.step(&self.state, &tau, env.current_ned(), dt_s);
    }
}

/// Everything simulated, stepped together.
#[derive(Debug)]
pub struct World {
    spec: WorldSpec,
    environment: Environment,
    vessels: Vec<SimVessel>,
    rng: ChaCha8Rng,
    time_s: f64,
}

impl World {
    /// A world with `vessels` at their spawns, randomness from `seed`.
    pub fn new(spec: WorldSpec, vessels: Vec<SimVessel>, seed: u64) -> Self {
        Self {
            environment: Environment::new(spec.file.environment),
            spec,
            vessels,
            rng: ChaCha8Rng::seed_from_u64(seed),
            time_s: 0.0,
        }
    }

    /// A world like [`World::new`] but with `environment` in place of the world file's.
    pub fn with_environment(
        spec: WorldSpec,
        vessels: Vec<SimVessel>,
        environment: EnvironmentConfig,
        seed: u64,
    ) -> Self {
        let mut world = Self::new(spec, vessels, seed);
        world.environment = Environment::new(environment);
        world
    }

    /// The description.
    pub fn spec(&self) -> &WorldSpec {
        &self.spec
    }

    /// Simulated seconds since start.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The weather.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The vessels.
    pub fn vessels(&self) -> &[SimVessel] {
        &self.vessels
    }

    /// One vessel, mutably (to command it).
    pub fn vessel_mut(&mut self, index: usize) -> Option<&mut SimVessel> {
        self.vessels.get_mut(index)
    }

    /// Advance everything by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        self.environment.step(dt_s, &mut self.rng);
        for v in &mut self.vessels {
            v.step(&self.environment, dt_s);
        }
        self.time_s += dt_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thrust::PropellerModel;
    use approx::assert_relative_eq;

    fn calm_world(vessels: usize) -> World {
        let mut spec = WorldSpec::default_world();
        spec.file.environment = EnvironmentConfig::default();
        let v = (0..vessels)
            .map(|i| SimVessel::new(HullConfig::default(), wamv_thrusters(), spec.spawn(i)))
            .collect();
        World::new(spec, v, 1)
    }

    fn wamv_thrusters() -> [ThrusterConfig; 2] {
        use super::super::thruster::Side;
        [
            ThrusterConfig::wamv(Side::Left),
            ThrusterConfig::wamv(Side::Right),
        ]
    }

    #[test]
    fn the_published_view_holds_every_object_and_the_pinger() {
        let spec = WorldSpec::default_world();
        let view = spec.view();
        let file = spec.file();
        assert_eq!(view.name, file.name);
        assert_eq!(view.objects.len(), file.objects.len());
        for (o, v) in file.objects.iter().zip(&view.objects) {
            assert_eq!(v.class, o.kind.class());
            assert_eq!(v.colour, o.colour);
            assert_eq!(
                (v.position.north_m, v.position.east_m),
                (o.north_m, o.east_m)
            );
            assert_eq!(v.height_m, o.height());
        }
        let pinger = file
            .pinger
            .as_ref()
            .expect("the default world has a pinger");
        assert_eq!(
            view.pinger,
            Some(NorthEast {
                north_m: pinger.north_m,
                east_m: pinger.east_m
            })
        );
        // Small enough to repeat every few seconds inside the link budget.
        let bytes =
            shared::codec::encode(&shared::codec::Envelope::new(0, 0, 0, view)).expect("encodes");
        assert!(bytes.len() < 8_000, "{} bytes", bytes.len());
    }

    #[test]
    fn the_default_world_is_valid_and_its_spawns_are_distinct() {
        let spec = WorldSpec::default_world();
        for i in 0..10 {
            for j in 0..i {
                let (a, b) = (spec.spawn(i), spec.spawn(j));
                assert!((a.north_m - b.north_m).hypot(a.east_m - b.east_m) > 5.0);
            }
        }
    }

    #[test]
    fn steady_speed_under_constant_propeller_speed_matches_damping_and_eq17() {
        let mut world = calm_world(1);
        let omega = 120.0;
        let v = world.vessel_mut(0).expect("one vessel");
        v.command(
            [ThrusterDemand {
                speed_radps: omega,
                angle_rad: 0.0,
            }; 2],
            true,
        );
        for _ in 0..12_000 {
            world.step(0.01);
        }
        let v = &world.vessels()[0];
        let u = v.velocity((0.0, 0.0)).surge_mps;
        let hull = HullConfig::default();
        // Hydrodynamic damping plus the air drag of moving through still air.
        let air_drag = -world.environment().wind_force(&hull, 0.0, u, 0.0).x;
        assert!(air_drag > 0.0);
        let damping =
            hull.surge_damping_linear * u + hull.surge_damping_quadratic * u * u + air_drag;
        let model = PropellerModel::new(wamv_thrusters()[0].propeller);
        let thrust = 2.0 * model.thrust_n(omega, u);
        assert!(u > 1.0 && u < 3.0, "plausible WAM-V cruise speed, got {u}");
        assert_relative_eq!(thrust, damping, max_relative = 1e-4);
        assert_relative_eq!(v.thruster_readings()[0].axial_inflow_mps, u, epsilon = 1e-6);
        assert!(v.velocity((0.0, 0.0)).sway_mps.abs() < 1e-9 && v.pose().yaw_rad.abs() < 1e-9);
    }

    #[test]
    fn the_battery_pays_for_the_shaft_power_and_a_flat_one_cuts_the_thrusters() {
        let mut world = calm_world(1);
        let omega = 120.0;
        let demand = [ThrusterDemand {
            speed_radps: omega,
            angle_rad: 0.0,
        }; 2];
        let v = world.vessel_mut(0).expect("one vessel");
        v.command(demand, true);
        for _ in 0..12_000 {
            world.step(0.01);
        }
        // At steady speed each propeller's shaft power is its thrust times ℓ n / 2π.
        let v = &world.vessels()[0];
        let battery = BatteryConfig::default();
        let pitch_speed =
            omega * wamv_thrusters()[0].propeller.lead_m_per_rev / std::f64::consts::TAU;
        let shaft: f64 = v
            .thruster_readings()
            .iter()
            .map(|r| r.force_n * pitch_speed)
            .sum();
        let status = v.battery();
        assert_relative_eq!(
            status.power_w,
            battery.hotel_load_w + shaft / battery.motor_efficiency,
            max_relative = 1e-9
        );
        assert!(status.charge_fraction < 1.0 && status.charge_fraction > 0.9);

        // The same demand on a flat pack: no thrust, and the hull coasts down.
        let v = world.vessel_mut(0).expect("one vessel");
        *v = SimVessel::new(
            HullConfig::default(),
            wamv_thrusters(),
            Spawn {
                north_m: 0.0,
                east_m: 0.0,
                yaw_deg: 0.0,
            },
        )
        .with_battery(BatteryConfig {
            initial_charge: 0.0,
            ..battery
        });
        v.command(demand, true);
        world.step(0.01);
        let v = &world.vessels()[0];
        assert!(
            v.thruster_readings()
                .iter()
                .all(|r| r.force_n == 0.0 && r.speed_radps == 0.0)
        );
        assert_eq!(v.battery().charge_fraction, 0.0);
    }

    #[test]
    fn steering_both_thrusters_turns_a_steady_circle_to_port() {
        let mut world = calm_world(1);
        let v = world.vessel_mut(0).expect("one vessel");
        v.command(
            [ThrusterDemand {
                speed_radps: 120.0,
                angle_rad: 0.3,
            }; 2],
            true,
        );
        for _ in 0..20_000 {
            world.step(0.01);
        }
        let r1 = world.vessels()[0].velocity((0.0, 0.0)).yaw_rate_radps;
        for _ in 0..1_000 {
            world.step(0.01);
        }
        let v = &world.vessels()[0];
        let r2 = v.velocity((0.0, 0.0)).yaw_rate_radps;
        assert!(r1 < -0.05, "turns to port: r = {r1}");
        assert_relative_eq!(r1, r2, epsilon = 1e-6);
        let speed = v
            .velocity((0.0, 0.0))
            .surge_mps
            .hypot(v.velocity((0.0, 0.0)).sway_mps);
        let radius = speed / r2.abs();
        assert!(radius > 2.0 && radius < 60.0, "turning radius {radius} m");
    }

    #[test]
    fn differential_thrust_turns_towards_the_slower_side() {
        let mut world = calm_world(1);
        let v = world.vessel_mut(0).expect("one vessel");
        v.command(
            [
                ThrusterDemand {
                    speed_radps: 120.0,
                    angle_rad: 0.0,
                },
                ThrusterDemand {
                    speed_radps: 40.0,
                    angle_rad: 0.0,
                },
            ],
            true,
        );
        for _ in 0..3000 {
            world.step(0.01);
        }
        assert!(
            world.vessels()[0].velocity((0.0, 0.0)).yaw_rate_radps > 0.02,
            "turns to starboard"
        );
    }

    #[test]
    fn unpowered_hulls_lose_energy_and_drift_with_wind_and_current() {
        let mut world = calm_world(1);
        world.vessel_mut(0).expect("one").command(
            [ThrusterDemand {
                speed_radps: 150.0,
                angle_rad: 0.2,
            }; 2],
            true,
        );
        for _ in 0..1000 {
            world.step(0.01);
        }
        world
            .vessel_mut(0)
            .expect("one")
            .command([ThrusterDemand::default(); 2], false);
        let mut e = world.vessels()[0].kinetic_energy_j();
        for _ in 0..1000 {
            world.step(0.01);
            let e2 = world.vessels()[0].kinetic_energy_j();
            assert!(e2 <= e + 1e-9);
            e = e2;
        }
        let drift = |environment: EnvironmentConfig| {
            let mut world = calm_world(1);
            world.environment = Environment::new(environment);
            let start = world.vessels()[0].pose();
            for _ in 0..6000 {
                world.step(0.01);
            }
            let end = world.vessels()[0].pose();
            (end.north_m - start.north_m, end.east_m - start.east_m)
        };
        let (n, e) = drift(EnvironmentConfig {
            current_east_mps: 0.4,
            ..EnvironmentConfig::default()
        });
        // Air drag on the hull moving with the water is the only other force: 24 m east, nearly.
        assert!(
            (e - 24.0).abs() < 0.5 && n.abs() < 0.1,
            "current drift ({n}, {e})"
        );
        let (n, e) = drift(EnvironmentConfig {
            wind_speed_mps: 8.0,
            wind_from_deg: 0.0,
            ..EnvironmentConfig::default()
        });
        assert!(n < -10.0, "a northerly blows the hull south: ({n}, {e})");
    }

    #[test]
    fn same_seed_same_run() {
        let run = |seed| {
            let spec = WorldSpec::default_world();
            let v = vec![SimVessel::new(
                HullConfig::default(),
                wamv_thrusters(),
                spec.spawn(0),
            )];
            let mut w = World::new(spec, v, seed);
            w.vessel_mut(0).expect("one").command(
                [ThrusterDemand {
                    speed_radps: 100.0,
                    angle_rad: 0.1,
                }; 2],
                true,
            );
            for _ in 0..3000 {
                w.step(0.01);
            }
            w.vessels()[0].pose()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn world_files_with_bad_values_are_rejected() {
        let good = DEFAULT_WORLD_TOML;
        assert!(WorldSpec::from_toml(good).is_ok());
        let cases = [
            good.replacen("lat_deg = 1.2", "lat_deg = 91.2", 1),
            good.replacen("wind_speed_mps = ", "wind_speed_mps = -", 1),
            good.replacen("[environment]", "[environment]\nwarp = 3", 1),
            format!("{good}\n[[spawns]]\nnorth_m = 5000.0\neast_m = 0.0\nyaw_deg = 0.0\n"),
        ];
        for c in cases {
            assert!(WorldSpec::from_toml(&c).is_err(), "accepted:\n{c}");
        }
    }

    #[test]
    fn point_in_polygon_square() {
        let sq = [(0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0)].map(|(n, e)| NorthEast {
            north_m: n,
            east_m: e,
        });
        assert!(point_in_polygon(&sq, 5.0, 5.0));
        assert!(!point_in_polygon(&sq, 15.0, 5.0));
        assert!(!point_in_polygon(&sq, -0.1, 5.0));
    }
}
