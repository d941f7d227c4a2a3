//! The Foxglove channels a recording carries beside the native ones, derived from what the
//! station sees. Pure: messages and times in, Foxglove messages out.
//!
//! Frames: `map` is East-North-Up about the first vessel datum the recording saw; `{id}` is
//! East-North-Up about that vessel's datum (its NED frame with x east, y north, z up), placed
//! in `map` by a `foxglove.FrameTransform` on `/tf` with every health message; `{id}/base` is
//! the vessel's body (x forward, y port, z up), placed in `{id}` with every state message.
//! Datums of one course are a few hundred metres apart, so the frames' meridian convergence
//! (micro-radians) is ignored: `{id}` is not rotated in `map`.

use std::borrow::Cow;
use std::collections::BTreeMap;

use base64::Engine;
use shared::codec::{Envelope, decode};
use shared::geodesy::{Geodetic, LocalNed};
use shared::keys::{CommandName, Topic, VesselId};
use shared::map::MapMirror;
use shared::messages::{
    AcousticFix, Colour, CommandReply, Detections, Health, KillReason, MapUpdate, NorthEast,
    ObjectClass, PlannedPath, VesselState, WorldView,
};

use super::foxglove::{self as fg, WellKnown};

/// How often a vessel's occupancy grid is written whole (it changes slowly and is large).
pub const GRID_PERIOD_NS: i64 = 10_000_000_000;

/// How long a detection shows after the message that carried it (detections come at 5 Hz).
pub const DETECTION_LIFETIME_NS: i64 = 1_000_000_000;

/// Length of a bearing line drawn without a pinger estimate, m.
const BEARING_LINE_M: f64 = 60.0;

/// One Foxglove message to write.
#[derive(Debug, Clone, PartialEq)]
pub struct Derived {
    /// The channel's topic.
    pub topic: String,
    /// The schema name, e.g. `foxglove.LocationFix`.
    pub schema_name: &'static str,
    /// Foxglove's JSON Schema of it.
    pub schema: &'static str,
    /// The time the data refers to (the vessel's stamp), ns.
    pub stamp_ns: i64,
    /// The JSON message.
    pub json: Vec<u8>,
}

impl Derived {
    fn of<T: WellKnown>(topic: String, stamp_ns: i64, message: &T) -> Self {
        Self {
            topic,
            schema_name: T::SCHEMA_NAME,
            schema: T::SCHEMA,
            stamp_ns,
            // Serialising these plain structs cannot fail; a failure would be a bug in them.
            json: serde_json::to_vec(message).unwrap_or_default(),
        }
    }
}

/// How a command ended, for the event log.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandEnd<'a> {
    /// The vessel answered (the reply's payload, decoded here).
    Reply(&'a [u8]),
    /// No answer in time.
    TimedOut,
}

#[derive(Debug, Default)]
struct VesselView {
    datum: Option<Geodetic>,
    map: Option<MapMirror>,
    grid_written_ns: Option<i64>,
    armed: Option<bool>,
    killed: Option<(bool, Option<KillReason>)>,
}

/// The derivation state: each vessel's datum, map and safety state so far.
#[derive(Debug, Default)]
pub struct FoxgloveView {
    map_frame: Option<LocalNed>,
    vessels: BTreeMap<VesselId, VesselView>,
}

/// `topic` of the Foxglove channel of `what` for vessel `id`.
fn topic_of(id: &VesselId, what: &str) -> String {
    format!("/{id}/{what}")
}

/// The topic of the fleet's event log.
pub const LOG_TOPIC: &str = "/log";
/// The topic of the frame transforms.
pub const TF_TOPIC: &str = "/tf";

fn enu(p: NorthEast) -> fg::Vector3 {
    fg::Vector3 {
        x: p.east_m,
        y: p.north_m,
        z: 0.0,
    }
}

fn colour_of(c: Colour) -> fg::Color {
    let (r, g, b) = match c {
        Colour::Red => (0.9, 0.1, 0.1),
        Colour::Green => (0.1, 0.75, 0.2),
        Colour::Blue => (0.15, 0.3, 0.95),
        Colour::Yellow => (0.95, 0.85, 0.1),
        Colour::White => (0.95, 0.95, 0.95),
        Colour::Black => (0.1, 0.1, 0.1),
        Colour::Orange => (1.0, 0.5, 0.05),
    };
    fg::Color { r, g, b, a: 1.0 }
}

const PATH_COLOUR: fg::Color = fg::Color {
    r: 0.2,
    g: 0.9,
    b: 1.0,
    a: 1.0,
};
const HULL_COLOUR: fg::Color = fg::Color {
    r: 1.0,
    g: 0.3,
    b: 0.3,
    a: 0.9,
};
const ACOUSTIC_COLOUR: fg::Color = fg::Color {
    r: 0.8,
    g: 0.4,
    b: 1.0,
    a: 0.9,
};

fn line(
    line_type: u8,
    points: Vec<fg::Vector3>,
    thickness: f64,
    color: fg::Color,
) -> fg::LinePrimitive {
    fg::LinePrimitive {
        line_type,
        pose: fg::Pose::at(0.0, 0.0, 0.0),
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn scene(entity: fg::SceneEntity) -> fg::SceneUpdate {
    fg::SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity],
    }
}

impl FoxgloveView {
    /// A view with no vessel yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The Foxglove messages of one telemetry message the station accepted. Messages that do
    /// not decode derive nothing.
    pub fn on_telemetry(&mut self, id: &VesselId, topic: Topic, payload: &[u8]) -> Vec<Derived> {
        match topic {
            Topic::State => decode::<VesselState>(payload)
                .map(|e| self.state(id, &e))
                .unwrap_or_default(),
            Topic::Health => decode::<Health>(payload)
                .map(|e| self.health(id, &e))
                .unwrap_or_default(),
            Topic::Map => decode::<MapUpdate>(payload)
                .map(|e| self.map(id, &e))
                .unwrap_or_default(),
            Topic::Detections => decode::<Detections>(payload)
                .map(|e| vec![detections(id, &e)])
                .unwrap_or_default(),
            Topic::Path => decode::<PlannedPath>(payload)
                .map(|e| vec![path(id, &e)])
                .unwrap_or_default(),
            Topic::Camera(n) => FrameRef::parse(payload)
                .map(|e| vec![image(id, n, &e)])
                .unwrap_or_default(),
            Topic::Acoustic => decode::<AcousticFix>(payload)
                .map(|e| vec![acoustic(id, &e)])
                .unwrap_or_default(),
            Topic::World => decode::<WorldView>(payload)
                .map(|e| vec![world(id, &e)])
                .unwrap_or_default(),
            Topic::Mission | Topic::Task => Vec::new(),
        }
    }

    fn vessel(&mut self, id: &VesselId) -> &mut VesselView {
        self.vessels.entry(id.clone()).or_default()
    }

    fn state(&mut self, id: &VesselId, e: &Envelope<VesselState>) -> Vec<Derived> {
        let s = &e.body;
        let t = fg::Time::from_ns(e.stamp_ns);
        let (position_covariance, position_covariance_type) = match s.horizontal_covariance_m2 {
            // [nn, ne, ee] in NED to ENU: east first.
            Some([nn, ne, ee]) => (
                [ee, ne, 0.0, ne, nn, 0.0, 0.0, 0.0, 0.0],
                fg::COVARIANCE_KNOWN,
            ),
            None => ([0.0; 9], fg::COVARIANCE_UNKNOWN),
        };
        let (sy, cy) = s.yaw_rad.sin_cos();
        let fix = fg::LocationFix {
            timestamp: t,
            frame_id: format!("{id}/base"),
            latitude: s.position.lat_deg,
            longitude: s.position.lon_deg,
            altitude: s.position.height_m,
            position_covariance,
            position_covariance_type,
            heading: s.yaw_rad,
            // Body velocity rotated by yaw into NED, then to ENU.
            velocity: fg::Vector3 {
                x: s.surge_mps * sy + s.sway_mps * cy,
                y: s.surge_mps * cy - s.sway_mps * sy,
                z: -s.heave_mps,
            },
        };
        // Body (x forward, y port, z up) in the vessel's ENU frame: a yaw of ψ from north
        // towards east is a rotation of π/2 − ψ about +z from east.
        let base = fg::FrameTransform {
            timestamp: t,
            parent_frame_id: id.to_string(),
            child_frame_id: format!("{id}/base"),
            translation: fg::Vector3 {
                x: s.east_m,
                y: s.north_m,
                z: -s.down_m,
            },
            rotation: fg::Quaternion::about_z(std::f64::consts::FRAC_PI_2 - s.yaw_rad),
        };
        vec![
            Derived::of(topic_of(id, "location"), e.stamp_ns, &fix),
            Derived::of(TF_TOPIC.into(), e.stamp_ns, &base),
        ]
    }

    fn health(&mut self, id: &VesselId, e: &Envelope<Health>) -> Vec<Derived> {
        let h = &e.body;
        let datum = Geodetic::from(h.datum);
        let map_frame = *self.map_frame.get_or_insert_with(|| LocalNed::new(datum));
        let mut out = Vec::new();
        let v = self.vessel(id);
        v.datum = Some(datum);
        let at = map_frame.geodetic_to_ned(datum);
        out.push(Derived::of(
            TF_TOPIC.into(),
            e.stamp_ns,
            &fg::FrameTransform {
                timestamp: fg::Time::from_ns(e.stamp_ns),
                parent_frame_id: "map".into(),
                child_frame_id: id.to_string(),
                translation: fg::Vector3 {
                    x: at.east_m,
                    y: at.north_m,
                    z: -at.down_m,
                },
                rotation: fg::Quaternion::IDENTITY,
            },
        ));
        // Arm and kill changes go to the event log.
        let mut events = Vec::new();
        if v.armed != Some(h.armed) {
            if v.armed.is_some() || h.armed {
                events.push((
                    fg::LOG_INFO,
                    if h.armed { "armed" } else { "disarmed" }.to_owned(),
                ));
            }
            v.armed = Some(h.armed);
        }
        let killed = (h.killed, h.kill_reason);
        if v.killed != Some(killed) {
            if h.killed {
                let why = match h.kill_reason {
                    Some(KillReason::Estop) => "e-stop",
                    Some(KillReason::HeartbeatLost) => "heartbeat lost",
                    None => "no reason given",
                };
                events.push((fg::LOG_ERROR, format!("killed ({why})")));
            } else if v.killed.is_some_and(|(k, _)| k) {
                events.push((fg::LOG_INFO, "kill latch cleared".to_owned()));
            }
            v.killed = Some(killed);
        }
        for (level, text) in events {
            out.push(log(e.stamp_ns, level, id.as_str(), text));
        }
        out
    }

    fn map(&mut self, id: &VesselId, e: &Envelope<MapUpdate>) -> Vec<Derived> {
        let v = self.vessel(id);
        if MapMirror::apply(&mut v.map, &e.body).is_err() {
            return Vec::new();
        }
        let mut out = Vec::new();
        if let Some(hulls) = &e.body.hulls {
            let t = fg::Time::from_ns(e.stamp_ns);
            let mut entity = fg::SceneEntity::new(t, id.as_str(), "hulls", fg::Duration::FOREVER);
            entity.lines = hulls
                .iter()
                .filter(|h| h.len() >= 2)
                .map(|h| {
                    line(
                        fg::LINE_LOOP,
                        h.iter().copied().map(enu).collect(),
                        0.15,
                        HULL_COLOUR,
                    )
                })
                .collect();
            out.push(Derived::of(
                topic_of(id, "scene"),
                e.stamp_ns,
                &scene(entity),
            ));
        }
        let due = v
            .grid_written_ns
            .is_none_or(|t| e.stamp_ns - t >= GRID_PERIOD_NS);
        if due && let Some(grid) = v.map.as_ref().and_then(|m| grid(id, e.stamp_ns, m)) {
            v.grid_written_ns = Some(e.stamp_ns);
            out.push(Derived::of(topic_of(id, "grid"), e.stamp_ns, &grid));
        }
        out
    }

    /// A line in the event log about `name` (a vessel id or the station).
    pub fn event(&self, stamp_ns: i64, level: u8, name: &str, text: String) -> Derived {
        log(stamp_ns, level, name, text)
    }

    /// The event-log line of a command's end.
    pub fn command_end(
        &self,
        stamp_ns: i64,
        id: &VesselId,
        name: CommandName,
        end: CommandEnd<'_>,
    ) -> Derived {
        let (level, text) = match end {
            CommandEnd::TimedOut => (
                fg::LOG_ERROR,
                format!("{} command: no answer", name.as_str()),
            ),
            CommandEnd::Reply(payload) => match decode::<CommandReply>(payload) {
                Ok(r) => match r.body {
                    CommandReply::Ack { .. } => {
                        (fg::LOG_INFO, format!("{} command acked", name.as_str()))
                    }
                    CommandReply::Refused { reason, .. } => (
                        fg::LOG_WARNING,
                        format!("{} command refused: {reason}", name.as_str()),
                    ),
                },
                Err(e) => (
                    fg::LOG_ERROR,
                    format!("{} command: undecodable reply ({e})", name.as_str()),
                ),
            },
        };
        log(stamp_ns, level, id.as_str(), text)
    }
}

fn log(stamp_ns: i64, level: u8, name: &str, message: String) -> Derived {
    Derived::of(
        LOG_TOPIC.into(),
        stamp_ns,
        &fg::Log {
            timestamp: fg::Time::from_ns(stamp_ns),
            level,
            message,
            name: name.to_owned(),
            file: module_path!().to_owned(),
            line: 0,
        },
    )
}

/// The known part of a mirrored grid (the bounding box of its non-zero cells) as one Grid in
/// the vessel's frame, one INT8 field `log_odds` in the wire's units; `None` if nothing is
/// known yet.
pub fn grid(id: &VesselId, stamp_ns: i64, m: &MapMirror) -> Option<fg::Grid> {
    let cols = m.cols as usize;
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for (k, _) in m.cells.iter().enumerate().filter(|(_, c)| **c != 0) {
        let (r, c) = (k / cols, k % cols);
        r0 = r0.min(r);
        r1 = r1.max(r);
        c0 = c0.min(c);
        c1 = c1.max(c);
    }
    if r0 == usize::MAX {
        return None;
    }
    let width = c1 - c0 + 1;
    let mut data = Vec::with_capacity((r1 - r0 + 1) * width);
    for r in r0..=r1 {
        data.extend(
            m.cells[r * cols + c0..r * cols + c0 + width]
                .iter()
                .map(|c| *c as u8),
        );
    }
    let res = m.resolution_m;
    Some(fg::Grid {
        timestamp: fg::Time::from_ns(stamp_ns),
        frame_id: id.to_string(),
        // Rows run north (y), columns east (x): the grid's own layout, with no rotation.
        pose: fg::Pose::at(
            m.origin.east_m + c0 as f64 * res,
            m.origin.north_m + r0 as f64 * res,
            0.0,
        ),
        column_count: width as u32,
        cell_size: fg::Vector2 { x: res, y: res },
        row_stride: width as u32,
        cell_stride: 1,
        fields: vec![fg::PackedElementField {
            name: "log_odds".into(),
            offset: 0,
            numeric_type: fg::NUMERIC_INT8,
        }],
        data: base64::engine::general_purpose::STANDARD.encode(data),
    })
}

fn detections(id: &VesselId, e: &Envelope<Detections>) -> Derived {
    let t = fg::Time::from_ns(e.stamp_ns);
    let entity_id = match e.body.camera {
        Some(n) => format!("detections/{n}"),
        None => "detections".to_owned(),
    };
    let mut entity = fg::SceneEntity::new(
        t,
        id.as_str(),
        &entity_id,
        fg::Duration::from_ns(DETECTION_LIFETIME_NS),
    );
    for d in &e.body.objects {
        let Some(p) = d.position else { continue };
        // Size from the angular extent at the fused range, within sane bounds.
        let width = d
            .range_m
            .map(|r| 2.0 * r * (d.angular_width_rad / 2.0).tan())
            .filter(|w| w.is_finite())
            .unwrap_or(0.5)
            .clamp(0.2, 5.0);
        let height = d
            .range_m
            .map(|r| 2.0 * r * (d.angular_height_rad / 2.0).tan())
            .filter(|h| h.is_finite())
            .unwrap_or(width)
            .clamp(0.2, 5.0);
        let centre = fg::Pose::at(p.east_m, p.north_m, height / 2.0);
        let color = colour_of(d.colour);
        match d.class {
            ObjectClass::Buoy | ObjectClass::LightBuoy | ObjectClass::Obstacle => {
                entity.spheres.push(fg::SpherePrimitive {
                    pose: centre,
                    size: fg::Vector3 {
                        x: width,
                        y: width,
                        z: width,
                    },
                    color,
                })
            }
            ObjectClass::Totem => entity.cylinders.push(fg::CylinderPrimitive {
                pose: centre,
                size: fg::Vector3 {
                    x: width,
                    y: width,
                    z: height,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            }),
            ObjectClass::Placard | ObjectClass::Vessel => entity.cubes.push(fg::CubePrimitive {
                pose: centre,
                size: fg::Vector3 {
                    x: width,
                    y: width,
                    z: height,
                },
                color,
            }),
        }
        if let Some(symbol) = d.symbol {
            entity.texts.push(fg::TextPrimitive {
                pose: fg::Pose::at(p.east_m, p.north_m, height + 0.5),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color,
                text: format!("{} {}", d.colour.name(), symbol.name()),
            });
        }
    }
    Derived::of(topic_of(id, "scene"), e.stamp_ns, &scene(entity))
}

/// The simulated world's objects as the entity `world`, drawn as they are (translucent, so
/// the detections inside them show).
fn world(id: &VesselId, e: &Envelope<WorldView>) -> Derived {
    let t = fg::Time::from_ns(e.stamp_ns);
    let mut entity = fg::SceneEntity::new(t, id.as_str(), "world", fg::Duration::FOREVER);
    entity.metadata.push(fg::KeyValuePair {
        key: "world".into(),
        value: e.body.name.clone(),
    });
    for o in &e.body.objects {
        let mut color = colour_of(o.colour);
        color.a = 0.5;
        let (x, y) = (o.position.east_m, o.position.north_m);
        let d = 2.0 * o.radius_m;
        match o.class {
            ObjectClass::Buoy | ObjectClass::Obstacle => entity.spheres.push(fg::SpherePrimitive {
                pose: fg::Pose::at(x, y, o.radius_m),
                size: fg::Vector3 { x: d, y: d, z: d },
                color,
            }),
            ObjectClass::Totem | ObjectClass::LightBuoy | ObjectClass::Vessel => {
                entity.cylinders.push(fg::CylinderPrimitive {
                    pose: fg::Pose::at(x, y, o.height_m / 2.0),
                    size: fg::Vector3 {
                        x: d,
                        y: d,
                        z: o.height_m,
                    },
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color,
                })
            }
            ObjectClass::Placard => entity.cubes.push(fg::CubePrimitive {
                pose: fg::Pose::at(x, y, o.height_m - o.radius_m),
                size: fg::Vector3 { x: d, y: d, z: d },
                color,
            }),
        }
    }
    if let Some(p) = e.body.pinger {
        entity.cylinders.push(fg::CylinderPrimitive {
            pose: fg::Pose::at(p.east_m, p.north_m, 0.0),
            size: fg::Vector3 {
                x: 0.6,
                y: 0.6,
                z: 0.05,
            },
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: ACOUSTIC_COLOUR,
        });
    }
    Derived::of(topic_of(id, "scene"), e.stamp_ns, &scene(entity))
}

fn path(id: &VesselId, e: &Envelope<PlannedPath>) -> Derived {
    let t = fg::Time::from_ns(e.stamp_ns);
    let mut entity = fg::SceneEntity::new(t, id.as_str(), "path", fg::Duration::FOREVER);
    entity.metadata.push(fg::KeyValuePair {
        key: "planner".into(),
        value: e.body.planner.clone(),
    });
    if e.body.waypoints.len() >= 2 {
        entity.lines.push(line(
            fg::LINE_STRIP,
            e.body.waypoints.iter().copied().map(enu).collect(),
            0.2,
            PATH_COLOUR,
        ));
    }
    Derived::of(topic_of(id, "scene"), e.stamp_ns, &scene(entity))
}

fn acoustic(id: &VesselId, e: &Envelope<AcousticFix>) -> Derived {
    let f = &e.body;
    let t = fg::Time::from_ns(e.stamp_ns);
    let mut entity = fg::SceneEntity::new(t, id.as_str(), "acoustic", fg::Duration::FOREVER);
    let length = f
        .pinger
        .map(|p| (p.north_m - f.origin.north_m).hypot(p.east_m - f.origin.east_m))
        .unwrap_or(BEARING_LINE_M);
    let (s, c) = f.bearing_rad.sin_cos();
    let end = NorthEast {
        north_m: f.origin.north_m + length * c,
        east_m: f.origin.east_m + length * s,
    };
    entity.lines.push(line(
        fg::LINE_STRIP,
        vec![enu(f.origin), enu(end)],
        0.1,
        ACOUSTIC_COLOUR,
    ));
    if let Some(p) = f.pinger {
        // One-sigma ellipse radii from the covariance's eigenvalues, as a flattened sphere.
        let [nn, ne, ee] = f.covariance_m2.unwrap_or([1.0, 0.0, 1.0]);
        let mean = (nn + ee) / 2.0;
        let spread = (((nn - ee) / 2.0).powi(2) + ne * ne).sqrt();
        let major = (mean + spread).max(0.0).sqrt();
        let minor = (mean - spread).max(0.0).sqrt();
        // The major axis's angle from north towards east, as a rotation from east about +z.
        let angle = 0.5 * (2.0 * ne).atan2(nn - ee);
        let mut pose = fg::Pose::at(p.east_m, p.north_m, 0.0);
        pose.orientation = fg::Quaternion::about_z(std::f64::consts::FRAC_PI_2 - angle);
        entity.spheres.push(fg::SpherePrimitive {
            pose,
            size: fg::Vector3 {
                x: (2.0 * major).max(0.1),
                y: (2.0 * minor).max(0.1),
                z: 0.1,
            },
            color: ACOUSTIC_COLOUR,
        });
    }
    Derived::of(topic_of(id, "scene"), e.stamp_ns, &scene(entity))
}

/// A camera frame's envelope as the recorder needs it, its JPEG left as the base64 text it
/// travels as (Foxglove's JSON carries bytes as the same standard base64, so the image is
/// copied, not decoded and re-encoded). The station has checked the whole message before it is
/// recorded. One parse serves the native channel's stamp and the image: a frame's 100 kB of
/// text are scanned once.
#[derive(Debug, serde::Deserialize)]
pub struct FrameRef<'a> {
    /// The envelope's kind.
    #[serde(borrow)]
    pub kind: Cow<'a, str>,
    /// The envelope's sequence number.
    pub seq: u64,
    /// The vessel's stamp.
    pub stamp_ns: i64,
    #[serde(borrow)]
    body: FrameBodyRef<'a>,
}

#[derive(Debug, serde::Deserialize)]
struct FrameBodyRef<'a> {
    /// Borrowed when the text holds no escape sequence (the usual case): then, being parsed
    /// JSON, it holds no control character either and is a JSON string's contents as it
    /// stands. Owned (unescaped) when a sender escaped something, e.g. `\/`.
    #[serde(borrow)]
    jpeg: Cow<'a, str>,
}

impl<'a> FrameRef<'a> {
    /// Read a camera frame's payload.
    pub fn parse(payload: &'a [u8]) -> serde_json::Result<Self> {
        serde_json::from_slice(payload)
    }
}

/// The frame as `foxglove.CompressedImage`. Written by hand around the base64 text, which needs
/// no escaping, rather than through serde, whose escape scan of 100 kB a frame was the
/// recorder's largest cost; the bytes equal serde's (tested).
pub fn image(id: &VesselId, n: u8, e: &FrameRef<'_>) -> Derived {
    let timestamp = fg::Time::from_ns(e.stamp_ns);
    let frame_id = format!("{id}/camera/{n}");
    let mut json = Vec::with_capacity(e.body.jpeg.len() + frame_id.len() + 96);
    json.extend_from_slice(b"{\"timestamp\":");
    // Serialising a time and a string into a Vec cannot fail.
    let _ = serde_json::to_writer(&mut json, &timestamp);
    json.extend_from_slice(b",\"frame_id\":");
    let _ = serde_json::to_writer(&mut json, &frame_id);
    json.extend_from_slice(b",\"data\":");
    match &e.body.jpeg {
        Cow::Borrowed(text) => {
            json.push(b'"');
            json.extend_from_slice(text.as_bytes());
            json.push(b'"');
        }
        Cow::Owned(text) => {
            let _ = serde_json::to_writer(&mut json, text);
        }
    }
    json.extend_from_slice(b",\"format\":\"jpeg\"}");
    Derived {
        topic: topic_of(id, &format!("camera/{n}")),
        schema_name: <fg::CompressedImage as WellKnown>::SCHEMA_NAME,
        schema: <fg::CompressedImage as WellKnown>::SCHEMA,
        stamp_ns: e.stamp_ns,
        json,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::codec::encode;
    use shared::messages::CameraFrame;

    fn frame_payload() -> Vec<u8> {
        let jpeg: Vec<u8> = (0..3000u32).map(|k| (k * 7919 % 251) as u8).collect();
        let t = 1_800_000_000_123_456_789;
        encode(&Envelope::new(
            42,
            t,
            t,
            CameraFrame {
                camera: 2,
                width_px: 64,
                height_px: 36,
                jpeg,
            },
        ))
        .expect("encodes")
    }

    fn by_serde(id: &VesselId, payload: &[u8]) -> Vec<u8> {
        let e = decode::<CameraFrame>(payload).expect("decodes");
        serde_json::to_vec(&fg::CompressedImage {
            timestamp: fg::Time::from_ns(e.stamp_ns),
            frame_id: format!("{id}/camera/2"),
            data: base64::engine::general_purpose::STANDARD.encode(&e.body.jpeg),
            format: "jpeg".into(),
        })
        .expect("serialises")
    }

    #[test]
    fn the_hand_written_image_equals_serdes() {
        let id = VesselId::simulated(1);
        let payload = frame_payload();
        let frame = FrameRef::parse(&payload).expect("parses");
        assert!(matches!(frame.body.jpeg, Cow::Borrowed(_)));
        let d = image(&id, 2, &frame);
        assert_eq!(d.json, by_serde(&id, &payload));
        assert_eq!(d.schema_name, "foxglove.CompressedImage");
        assert_eq!((frame.seq, frame.stamp_ns), (42, 1_800_000_000_123_456_789));
        assert_eq!(frame.kind, "camera");
    }

    #[test]
    fn an_escaped_jpeg_is_unescaped_into_the_image() {
        // JSON lets a sender write `/` as `\/`; the frame cannot be borrowed then.
        let id = VesselId::simulated(1);
        let payload = frame_payload();
        let text = String::from_utf8(payload.clone()).expect("utf-8");
        assert!(text.contains('/'), "the base64 has a slash to escape");
        let escaped = text.replace('/', "\\/");
        let frame = FrameRef::parse(escaped.as_bytes()).expect("parses");
        assert!(matches!(frame.body.jpeg, Cow::Owned(_)));
        let d = image(&id, 2, &frame);
        assert_eq!(d.json, by_serde(&id, &payload));
    }
}
