//! The wire messages of the key table in `docs/protocol.md`. Each is the `body` of an
//! [`Envelope`](crate::Envelope); units are in the field names, angles are radians, frames are
//! the paper's: NED earth frame {n} about the vessel's datum, body frame {b} x forward, y
//! starboard, z down.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::codec::Message;

/// A geodetic position on the WGS-84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GeodeticPosition {
    /// Geodetic latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Height above the ellipsoid, metres.
    pub height_m: f64,
}

/// A point in a local NED frame, horizontal components only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NorthEast {
    /// Metres north of the datum.
    pub north_m: f64,
    /// Metres east of the datum.
    pub east_m: f64,
}

/// Where a [`VesselState`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StateSource {
    /// The simulator's ground truth, published while no estimator runs (never on a real boat).
    SimulatedTruth,
    /// The onboard state estimator's output.
    Estimate,
}

/// `fleet/{id}/state`: the vessel's pose η and body velocity ν (paper eq. 1-2), 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VesselState {
    /// Truth or estimate.
    pub source: StateSource,
    /// Geodetic position of the body origin B.
    pub position: GeodeticPosition,
    /// North of the vessel's datum, metres.
    pub north_m: f64,
    /// East of the vessel's datum, metres.
    pub east_m: f64,
    /// Down from the datum, metres (heave).
    pub down_m: f64,
    /// Roll φ.
    pub roll_rad: f64,
    /// Pitch θ.
    pub pitch_rad: f64,
    /// Yaw ψ, from north towards east, in (-π, π].
    pub yaw_rad: f64,
    /// Surge u.
    pub surge_mps: f64,
    /// Sway v.
    pub sway_mps: f64,
    /// Heave w.
    pub heave_mps: f64,
    /// Roll rate p.
    pub roll_rate_radps: f64,
    /// Pitch rate q.
    pub pitch_rate_radps: f64,
    /// Yaw rate r.
    pub yaw_rate_radps: f64,
    /// Speed over ground.
    pub speed_mps: f64,
    /// Course over ground, from north towards east.
    pub course_rad: f64,
    /// With an estimate: the diagonal of its covariance, in the UKF's state order
    /// (N, E, D m²; φ, θ, ψ rad²; u, v, w (m/s)²; p, q, r (rad/s)²; body acceleration
    /// (m/s²)²; gyro bias (rad/s)²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance_diagonal: Option<Vec<f64>>,
    /// With an estimate: the horizontal position covariance [nn, ne, ee], m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizontal_covariance_m2: Option<[f64; 3]>,
    /// In simulation, the true pose beside the estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruePose>,
}

/// The simulator's true pose, sent beside an estimate so the shore can show both.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TruePose {
    /// North of the datum, m.
    pub north_m: f64,
    /// East of the datum, m.
    pub east_m: f64,
    /// Yaw, rad.
    pub yaw_rad: f64,
}

impl Message for VesselState {
    const KIND: &'static str = "state";
}

/// The colours RobotX objects come in: what the world files paint and the vision names.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Colour {
    /// Red (port gate buoys, totems, placard symbols, light buoy).
    Red,
    /// Green (starboard gate buoys, totems, placard symbols, light buoy).
    Green,
    /// Blue (markers, placard symbols, light buoy).
    Blue,
    /// Yellow (totems).
    Yellow,
    /// White (placard boards, markers).
    White,
    /// Black (obstacle buoys, the light buoy's post).
    Black,
    /// Orange (obstacle buoys).
    Orange,
}

impl Colour {
    /// Every colour, in label order.
    pub const ALL: [Colour; 7] = [
        Colour::Red,
        Colour::Green,
        Colour::Blue,
        Colour::Yellow,
        Colour::White,
        Colour::Black,
        Colour::Orange,
    ];

    /// The lower-case name, as in world files and on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Green => "green",
            Colour::Blue => "blue",
            Colour::Yellow => "yellow",
            Colour::White => "white",
            Colour::Black => "black",
            Colour::Orange => "orange",
        }
    }
}

/// The symbols on dock placards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Symbol {
    /// A filled circle.
    Circle,
    /// A filled triangle, point up.
    Triangle,
    /// A filled cross (plus sign).
    Cross,
}

/// What a detected object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObjectClass {
    /// A spherical buoy (gate or obstacle).
    Buoy,
    /// A cylindrical totem or marker.
    Totem,
    /// A docking placard with a symbol.
    Placard,
    /// The light buoy of the scan-the-code task.
    LightBuoy,
    /// Another vessel.
    Vessel,
    /// Anything else the map should avoid.
    Obstacle,
}

/// One detected object, as the vision stage of paper §2.5 reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Detection {
    /// What it is.
    pub class: ObjectClass,
    /// Its colour (a placard's symbol, the light buoy's lamp).
    pub colour: Colour,
    /// A placard's symbol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symbol: Option<Symbol>,
    /// Which camera saw it (the rig's order).
    pub camera: u8,
    /// Unit ray to the object's centre in the camera's axes (z forward, x right, y down).
    pub ray_camera: [f64; 3],
    /// Bearing in the horizontal plane from the bow, towards starboard.
    pub bearing_rad: f64,
    /// Declination of the ray to the object's base, below the horizon positive.
    pub base_declination_rad: f64,
    /// Angular width.
    pub angular_width_rad: f64,
    /// Angular height.
    pub angular_height_rad: f64,
    /// Horizontal range from the camera to the object's axis (§2.5.5), if ranged.
    pub range_m: Option<f64>,
    /// Its variance, m².
    pub range_variance_m2: Option<f64>,
    /// Position in the vessel's NED frame, if ranged and the vessel's pose is known.
    pub position: Option<NorthEast>,
    /// Share of the edge points the fitted shape explains, in [0, 1].
    pub confidence: f64,
}

/// `fleet/{id}/detections`: what the vision stage saw, 5 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Detections {
    /// Which camera, or `None` when fused over all cameras.
    pub camera: Option<u8>,
    /// The detected objects.
    pub objects: Vec<Detection>,
}

impl Message for Detections {
    const KIND: &'static str = "detections";
}

/// A rectangular block of occupancy-grid cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MapPatch {
    /// First row (north index) of the patch.
    pub row: u32,
    /// First column (east index) of the patch.
    pub col: u32,
    /// Rows in the patch.
    pub rows: u32,
    /// Columns in the patch.
    pub cols: u32,
    /// Log-odds per cell, quantised to i8, row-major.
    pub log_odds: Vec<i8>,
}

/// `fleet/{id}/map`: occupancy-grid changes since the last message, 1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MapUpdate {
    /// Cell edge length.
    pub resolution_m: f64,
    /// The NED position of cell (0, 0)'s south-west corner.
    pub origin: NorthEast,
    /// Grid rows (north).
    pub rows: u32,
    /// Grid columns (east).
    pub cols: u32,
    /// True when the patches cover the whole grid (a key frame), false for a delta.
    pub full: bool,
    /// Changed cells.
    pub patches: Vec<MapPatch>,
}

impl Message for MapUpdate {
    const KIND: &'static str = "map";
}

/// `fleet/{id}/path`: the planned path, published when it changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlannedPath {
    /// Which planner made it.
    pub planner: String,
    /// The path, first point nearest the vessel.
    pub waypoints: Vec<NorthEast>,
}

impl Message for PlannedPath {
    const KIND: &'static str = "path";
}

/// How the vessel is being driven, as in the RobotX heartbeat sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DriveMode {
    /// Thrust and steering set by an operator (RobotX mode 1).
    Remote,
    /// Thrust and steering set by the onboard autonomy (RobotX mode 2).
    Autonomous,
}

/// Why the thrusters are killed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum KillReason {
    /// An operator pressed e-stop (kill flag in the heartbeat or an e-stop command).
    Estop,
    /// No heartbeat arrived within the timeout.
    HeartbeatLost,
}

/// One thruster's commanded set point and what it produces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ThrusterStatus {
    /// Commanded thrust along the thruster axis (zero whenever killed or disarmed).
    pub force_n: f64,
    /// Commanded steering angle, positive turns the thrust towards starboard.
    pub angle_rad: f64,
    /// Commanded propeller speed ω from the inverse of eq. 17.
    pub propeller_radps: f64,
}

/// `fleet/{id}/health`: safety and actuator state, 1 Hz and at once on every arm/kill change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Health {
    /// Remote or autonomous.
    pub mode: DriveMode,
    /// Armed: thrust is allowed.
    pub armed: bool,
    /// Killed and latched until an operator re-arms.
    pub killed: bool,
    /// Why killed, when killed.
    pub kill_reason: Option<KillReason>,
    /// Seconds since the last heartbeat arrived, `None` before the first.
    pub heartbeat_age_s: Option<f64>,
    /// True while an operator's remote set point is in force (not yet timed out).
    pub remote_active: bool,
    /// Left and right thrusters, in that order.
    pub thrusters: Vec<ThrusterStatus>,
    /// The origin of the vessel's NED frame.
    pub datum: GeodeticPosition,
    /// True when this vessel is simulated.
    pub simulated: bool,
    /// What the controller steers by.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steering_by: Option<StateSource>,
    /// The navigation filter's health, once it runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<EstimatorHealth>,
}

/// Innovation statistics of one sensor in the navigation filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorInnovations {
    /// `imu`, `magnetometer`, `gps` or `landmark`.
    pub sensor: String,
    /// Updates attempted.
    pub updates: u64,
    /// Updates the innovation gate rejected.
    pub rejected: u64,
    /// Mean normalised innovation squared (its expectation is the measurement size).
    pub nis_mean: f64,
    /// The last NIS.
    pub nis_last: f64,
}

/// The navigation filter's health.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EstimatorHealth {
    /// Per sensor.
    pub sensors: Vec<SensorInnovations>,
    /// Times the filter reopened its position after rejecting fix after fix.
    pub gps_resets: u64,
    /// Filter steps that failed (and were skipped).
    pub failures: u64,
}

impl Message for Health {
    const KIND: &'static str = "health";
}

/// `fleet/{id}/camera/{n}`: a JPEG thumbnail, at most 1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraFrame {
    /// Camera index.
    pub camera: u8,
    /// Image width.
    pub width_px: u32,
    /// Image height.
    pub height_px: u32,
    /// The JPEG file, base64 on the wire.
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String")]
    pub jpeg: Vec<u8>,
}

impl Message for CameraFrame {
    const KIND: &'static str = "camera";
}

/// `fleet/{id}/acoustic`: one pinger fix, per ping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AcousticFix {
    /// Bearing to the pinger in the body frame.
    pub bearing_rad: f64,
    /// Elevation of the pinger (negative is below the array).
    pub elevation_rad: f64,
    /// Range from amplitude ranging, if resolved.
    pub range_m: Option<f64>,
    /// The fused pinger position estimate.
    pub pinger: Option<NorthEast>,
    /// Covariance of the fused estimate: [nn, ne, ee], m².
    pub covariance_m2: Option<[f64; 3]>,
    /// Pings fused so far.
    pub pings: u32,
}

impl Message for AcousticFix {
    const KIND: &'static str = "acoustic";
}

/// `fleet/{id}/heartbeat`: the shore's e-stop heartbeat, 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Heartbeat {
    /// Name of the station sending it.
    pub station: String,
    /// True when the operator has pressed e-stop for this vessel.
    pub kill: bool,
}

impl Message for Heartbeat {
    const KIND: &'static str = "heartbeat";
}

/// A set point for one steerable thruster.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ThrusterSetpoint {
    /// Thrust along the thruster axis, negative is astern.
    pub force_n: f64,
    /// Steering angle, positive turns the thrust towards starboard.
    pub angle_rad: f64,
}

/// A command to a vessel, carried as the payload of a query on `fleet/{id}/cmd/{name}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Command {
    /// Clear the kill latch and arm; refused unless heartbeats are fresh and not killing.
    Arm,
    /// Kill and latch.
    Estop,
    /// Drive in RobotX remote mode: one set point per thruster, left then right, valid for
    /// the vessel's remote timeout.
    Remote {
        /// Left and right set points.
        thrusters: Vec<ThrusterSetpoint>,
    },
    /// Start, change or stop an autonomous mission (RobotX mode 2); a remote set point
    /// afterwards takes over and ends the mission.
    Mission {
        /// What to do.
        mission: crate::mission::MissionSpec,
    },
}

impl Command {
    /// The key chunk this command travels under.
    pub fn name(&self) -> crate::keys::CommandName {
        use crate::keys::CommandName;
        match self {
            Command::Arm => CommandName::Arm,
            Command::Estop => CommandName::Estop,
            Command::Remote { .. } => CommandName::Remote,
            Command::Mission { .. } => CommandName::Mission,
        }
    }
}

impl Message for Command {
    const KIND: &'static str = "command";
}

/// The vessel's answer to a [`Command`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "status", rename_all = "snake_case", deny_unknown_fields)]
pub enum CommandReply {
    /// Done.
    Ack {
        /// The sequence number of the command's envelope.
        command_seq: u64,
    },
    /// Not done, and nothing changed.
    Refused {
        /// The sequence number of the command's envelope.
        command_seq: u64,
        /// Why, for the operator.
        reason: String,
    },
}

impl Message for CommandReply {
    const KIND: &'static str = "command_reply";
}
