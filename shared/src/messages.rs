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

impl Symbol {
    /// The lower-case name, as in world files and on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Symbol::Circle => "circle",
            Symbol::Triangle => "triangle",
            Symbol::Cross => "cross",
        }
    }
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

/// Map cells travel as i8 log-odds in units of this (±4, the grid's clamp, is ±64).
pub const MAP_LOG_ODDS_PER_UNIT: f32 = 1.0 / 16.0;

/// The most cells one patch may hold (a decoder refuses more before inflating anything).
pub const MAP_PATCH_MAX_CELLS: u32 = 1 << 16;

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
    /// The cells' log-odds in units of [`MAP_LOG_ODDS_PER_UNIT`] as i8, row-major (north
    /// the slow index), zlib-compressed (RFC 1950) and base64-encoded (RFC 4648 with
    /// padding). Open water and unknown cells repeat, so a patch shrinks tens of times.
    pub cells: String,
}

/// Why a patch's cells cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MapPatchError {
    /// Zero rows or columns, or more than [`MAP_PATCH_MAX_CELLS`].
    #[error("patch of {rows}x{cols} cells: must be 1..={MAP_PATCH_MAX_CELLS} cells")]
    Size {
        /// Rows claimed.
        rows: u32,
        /// Columns claimed.
        cols: u32,
    },
    /// The cells are not base64.
    #[error("cells are not base64: {0}")]
    Base64(String),
    /// The cells are not a zlib stream, or it inflates to a different size than claimed.
    #[error("cells inflate to {got} bytes, expected {expected}")]
    Length {
        /// rows × cols.
        expected: usize,
        /// What the stream held (up to one more than expected).
        got: usize,
    },
    /// The zlib stream is corrupt.
    #[error("cells are not a zlib stream: {0}")]
    Zlib(String),
}

impl MapPatch {
    /// The patch of `rows` × `cols` cells at (`row`, `col`) holding `cells` (row-major).
    pub fn encode(
        row: u32,
        col: u32,
        rows: u32,
        cols: u32,
        cells: &[i8],
    ) -> Result<Self, MapPatchError> {
        let n = Self::checked_size(rows, cols)?;
        if cells.len() != n {
            return Err(MapPatchError::Length {
                expected: n,
                got: cells.len(),
            });
        }
        let bytes: Vec<u8> = cells.iter().map(|c| *c as u8).collect();
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut z, &bytes)
            .map_err(|e| MapPatchError::Zlib(e.to_string()))?;
        let packed = z.finish().map_err(|e| MapPatchError::Zlib(e.to_string()))?;
        use base64::Engine;
        Ok(Self {
            row,
            col,
            rows,
            cols,
            cells: base64::engine::general_purpose::STANDARD.encode(packed),
        })
    }

    fn checked_size(rows: u32, cols: u32) -> Result<usize, MapPatchError> {
        let n = u64::from(rows) * u64::from(cols);
        if n == 0 || n > u64::from(MAP_PATCH_MAX_CELLS) {
            return Err(MapPatchError::Size { rows, cols });
        }
        Ok(n as usize)
    }

    /// The cells, row-major; inflates at most one byte more than the patch claims.
    pub fn decode(&self) -> Result<Vec<i8>, MapPatchError> {
        let n = Self::checked_size(self.rows, self.cols)?;
        use base64::Engine;
        let packed = base64::engine::general_purpose::STANDARD
            .decode(&self.cells)
            .map_err(|e| MapPatchError::Base64(e.to_string()))?;
        let mut out = Vec::with_capacity(n + 1);
        let z = flate2::read::ZlibDecoder::new(packed.as_slice());
        std::io::Read::read_to_end(&mut std::io::Read::take(z, n as u64 + 1), &mut out)
            .map_err(|e| MapPatchError::Zlib(e.to_string()))?;
        if out.len() != n {
            return Err(MapPatchError::Length {
                expected: n,
                got: out.len(),
            });
        }
        Ok(out.into_iter().map(|b| b as i8).collect())
    }
}

/// `fleet/{id}/map`: occupancy-grid changes, 1 Hz, within a byte budget: the tiles that
/// changed most since they were last sent, then known tiles again in turn (so a receiver
/// that joined late or lost a message converges), and the planner's obstacle hulls.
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
    /// True when the patches cover every cell the vessel has seen (cells outside them are
    /// unknown), false for a delta.
    pub full: bool,
    /// Changed cells.
    pub patches: Vec<MapPatch>,
    /// The planner's obstacle clusters (paper §2.8.1): each a convex hull, counter-clockwise
    /// (north, east), before the safety margin; absent when unchanged since the last update
    /// that carried them (they are sent on change and every few seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hulls: Option<Vec<Vec<NorthEast>>>,
    /// The margin the planner keeps from every hull, m.
    pub margin_m: f64,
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
    /// Inbound samples the vessel could not decode and dropped, since it started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejected: Option<InboundRejects>,
    /// The bulk-telemetry back-off the vessel applies (the station's advice, see
    /// [`Heartbeat::bulk_backoff`]), when not 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_backoff: Option<u8>,
    /// The propulsion battery, where the vessel has a monitor on it (simulated vessels do).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery: Option<BatteryStatus>,
}

/// What a vessel's battery monitor reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BatteryStatus {
    /// Charge left, 0 (empty) to 1 (full).
    pub charge_fraction: f64,
    /// Terminal voltage, V.
    pub voltage_v: f64,
    /// Power drawn by the thrusters and the electronics, W.
    pub power_w: f64,
}

/// Counts of undecodable samples a vessel received and dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InboundRejects {
    /// On `heartbeat`.
    pub heartbeats: u64,
    /// On `cmd/**` (each answered with a refusal).
    pub commands: u64,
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

/// `fleet/{id}/acoustic`: one ping's fix and the pinger's estimate, per ping that gave a fix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AcousticFix {
    /// Where the array (hydrophone 0) was when the ping arrived, in the vessel's frame, m.
    pub origin: NorthEast,
    /// Bearing to the pinger, from north towards east, rad.
    pub bearing_rad: f64,
    /// Its sigma (the delays' and the heading's), rad.
    pub bearing_std_rad: f64,
    /// Angle of the pinger below the horizontal, rad.
    pub elevation_rad: f64,
    /// Its sigma, rad.
    pub elevation_std_rad: f64,
    /// In-band signal-to-noise ratio, dB.
    pub snr_db: f64,
    /// Range by amplitude ranging (eq. 49), when the amplitudes gave one, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_m: Option<f64>,
    /// Whether the locator fused it (false: it disagreed with the estimate).
    pub fused: bool,
    /// The pinger's estimated surface position, once there is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinger: Option<NorthEast>,
    /// Its estimated depth, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinger_depth_m: Option<f64>,
    /// The estimate's horizontal covariance: [nn, ne, ee], m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance_m2: Option<[f64; 3]>,
    /// Pings in the estimate.
    pub pings: u32,
}

impl Message for AcousticFix {
    const KIND: &'static str = "acoustic";
}

/// One object of a simulated world, as the simulator placed it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WorldItem {
    /// What it is.
    pub class: ObjectClass,
    /// Its colour (a placard's symbol's, the light buoy's post's).
    pub colour: Colour,
    /// A placard's symbol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symbol: Option<Symbol>,
    /// Where, in the vessel's NED frame.
    pub position: NorthEast,
    /// Its radius, m (half a placard's width).
    pub radius_m: f64,
    /// Its height above the water, m.
    pub height_m: f64,
}

/// `fleet/{id}/world`: the simulator's truth of the course (never on a real vessel, never
/// used by the autonomy), every 5 simulated s, for the dashboard and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WorldView {
    /// The world's name.
    pub name: String,
    /// The objects on the water.
    pub objects: Vec<WorldItem>,
    /// The pinger's surface position, if the world has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinger: Option<NorthEast>,
}

impl Message for WorldView {
    const KIND: &'static str = "world";
}

/// `fleet/{id}/heartbeat`: the shore's e-stop heartbeat, 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Heartbeat {
    /// Name of the station sending it.
    pub station: String,
    /// True when the operator has pressed e-stop for this vessel.
    pub kill: bool,
    /// How far the vessel should hold back its bulk telemetry because the station sees its
    /// downlink congested: the periods of map updates and camera thumbnails times 2^level,
    /// from 0 (full rates; left out of the message) to [`MAX_BULK_BACKOFF`].
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bulk_backoff: u8,
}

/// The highest [`Heartbeat::bulk_backoff`]: bulk telemetry at a sixteenth of its rates.
pub const MAX_BULK_BACKOFF: u8 = 4;

fn is_zero(level: &u8) -> bool {
    *level == 0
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_patch_of_open_water_compresses_and_bad_patches_are_refused() {
        // A 32×32 tile of open water with one buoy: 1024 cells in well under 100 bytes.
        let mut cells = vec![-64i8; 32 * 32];
        for k in [400, 401, 432, 433] {
            cells[k] = 64;
        }
        let p = MapPatch::encode(3, 4, 32, 32, &cells).expect("valid");
        assert!(p.cells.len() < 100, "{} bytes", p.cells.len());
        assert_eq!(p.decode().expect("decodes"), cells);

        assert!(matches!(
            MapPatch::encode(0, 0, 2, 2, &[1, 2, 3]),
            Err(MapPatchError::Length { .. })
        ));
        assert!(matches!(
            MapPatch::encode(0, 0, 0, 2, &[]),
            Err(MapPatchError::Size { .. })
        ));
        let bad = |f: &dyn Fn(&mut MapPatch)| {
            let mut q = p.clone();
            f(&mut q);
            q.decode()
        };
        assert!(matches!(
            bad(&|q| q.cells = "not base64!".into()),
            Err(MapPatchError::Base64(_))
        ));
        assert!(matches!(
            bad(&|q| q.cells = "AAAA".into()),
            Err(MapPatchError::Zlib(_))
        ));
        // Claims fewer or more cells than the stream holds.
        assert!(matches!(
            bad(&|q| q.rows = 16),
            Err(MapPatchError::Length {
                expected: 512,
                got: 513
            })
        ));
        assert!(matches!(
            bad(&|q| q.rows = 33),
            Err(MapPatchError::Length {
                expected: 1056,
                got: 1024
            })
        ));
        assert!(matches!(
            bad(&|q| q.cols = 1 << 20),
            Err(MapPatchError::Size { .. })
        ));
    }

    #[test]
    fn a_zip_bomb_inflates_no_further_than_the_patch_claims() {
        // 64 MiB of zeros compress to about 64 kB; a patch claiming 4 cells reads 5 bytes.
        let zeros = vec![0u8; 64 << 20];
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        std::io::Write::write_all(&mut z, &zeros).expect("write");
        use base64::Engine;
        let p = MapPatch {
            row: 0,
            col: 0,
            rows: 2,
            cols: 2,
            cells: base64::engine::general_purpose::STANDARD.encode(z.finish().expect("zlib")),
        };
        assert_eq!(
            p.decode(),
            Err(MapPatchError::Length {
                expected: 4,
                got: 5
            })
        );
    }

    proptest! {
        #[test]
        fn patches_round_trip(rows in 1u32..40, cols in 1u32..40, seed in any::<u64>()) {
            let n = (rows * cols) as usize;
            let cells: Vec<i8> = (0..n)
                .map(|k| (((seed.rotate_left(k as u32 % 64) ^ k as u64) % 129) as i16 - 64) as i8)
                .collect();
            let p = MapPatch::encode(7, 9, rows, cols, &cells).expect("valid");
            prop_assert_eq!(p.decode().expect("decodes"), cells);
        }
    }
}
