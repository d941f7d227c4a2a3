//! Foxglove's well-known message types, as the recorder writes them in JSON beside the native
//! channels so a recording opens in Foxglove with no plug-in. Field names and meanings follow
//! the JSON Schemas in `schemas/` (Foxglove's own, embedded as the channel schemas); `bytes`
//! fields are base64 strings, as Foxglove's JSON encoding has them. Every field a schema
//! requires is always written.

use serde::{Deserialize, Serialize};

/// The schema name and its JSON Schema text of a Foxglove type.
pub trait WellKnown: Serialize {
    /// `foxglove.LocationFix`, ...
    const SCHEMA_NAME: &'static str;
    /// Foxglove's JSON Schema of it.
    const SCHEMA: &'static str;
}

macro_rules! well_known {
    ($ty:ty, $name:literal) => {
        impl WellKnown for $ty {
            const SCHEMA_NAME: &'static str = concat!("foxglove.", $name);
            const SCHEMA: &'static str = include_str!(concat!("schemas/foxglove.", $name, ".json"));
        }
    };
}

well_known!(LocationFix, "LocationFix");
well_known!(Grid, "Grid");
well_known!(SceneUpdate, "SceneUpdate");
well_known!(CompressedImage, "CompressedImage");
well_known!(Log, "Log");
well_known!(FrameTransform, "FrameTransform");

/// A point in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds since the Unix epoch.
    pub sec: u32,
    /// Nanoseconds past `sec`.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds since the Unix epoch (clamped to the representable range).
    pub fn from_ns(ns: i64) -> Self {
        let ns = ns.clamp(0, i64::from(u32::MAX) * 1_000_000_000 + 999_999_999);
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A span of time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`.
    pub nsec: u32,
}

impl Duration {
    /// Forever (an entity that lives until replaced or deleted).
    pub const FOREVER: Duration = Duration { sec: 0, nsec: 0 };

    /// From nanoseconds (non-negative).
    pub fn from_ns(ns: i64) -> Self {
        let ns = ns.clamp(0, i64::from(i32::MAX) * 1_000_000_000);
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A 2-vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector2 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
}

/// A 3-vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A rotation quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// A rotation by `angle` about +z.
    pub fn about_z(angle: f64) -> Self {
        let (s, c) = (angle / 2.0).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// A position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// At (`x`, `y`, `z`), unrotated.
    pub fn at(x: f64, y: f64, z: f64) -> Self {
        Self {
            position: Vector3 { x, y, z },
            orientation: Quaternion::IDENTITY,
        }
    }
}

/// An RGBA colour, components in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Opacity.
    pub a: f64,
}

/// A string key and value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.PositionCovarianceType`: the covariance is known.
pub const COVARIANCE_KNOWN: u8 = 3;
/// `foxglove.PositionCovarianceType`: no covariance.
pub const COVARIANCE_UNKNOWN: u8 = 0;

/// `foxglove.LocationFix`: a geodetic position with its covariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocationFix {
    /// When.
    pub timestamp: Time,
    /// The frame of the sensor.
    pub frame_id: String,
    /// Degrees north.
    pub latitude: f64,
    /// Degrees east.
    pub longitude: f64,
    /// Metres above the ellipsoid.
    pub altitude: f64,
    /// Row-major 3×3 in East, North, Up, m².
    pub position_covariance: [f64; 9],
    /// [`COVARIANCE_KNOWN`] or [`COVARIANCE_UNKNOWN`].
    pub position_covariance_type: u8,
    /// Heading, clockwise from north, rad.
    pub heading: f64,
    /// Velocity in East, North, Up, m/s.
    pub velocity: Vector3,
}

/// `foxglove.NumericType` INT8.
pub const NUMERIC_INT8: u8 = 2;

/// One field of a packed grid cell.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PackedElementField {
    /// Field name.
    pub name: String,
    /// Byte offset within the cell.
    pub offset: u32,
    /// `foxglove.NumericType`.
    #[serde(rename = "type")]
    pub numeric_type: u8,
}

/// `foxglove.Grid`: a 2-D grid of packed cells in the x-y plane of `pose`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// When.
    pub timestamp: Time,
    /// The frame of `pose`.
    pub frame_id: String,
    /// The corner of cell (0, 0).
    pub pose: Pose,
    /// Cells per row (along x).
    pub column_count: u32,
    /// Cell size along x and y.
    pub cell_size: Vector2,
    /// Bytes per row.
    pub row_stride: u32,
    /// Bytes per cell.
    pub cell_stride: u32,
    /// What a cell holds.
    pub fields: Vec<PackedElementField>,
    /// The cells, row-major from the origin corner, base64.
    pub data: String,
}

/// `foxglove.CompressedImage`: a compressed image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// When.
    pub timestamp: Time,
    /// The camera's frame.
    pub frame_id: String,
    /// The image file, base64.
    pub data: String,
    /// `jpeg`, `png`, ...
    pub format: String,
}

/// `foxglove.LogLevel` INFO.
pub const LOG_INFO: u8 = 2;
/// `foxglove.LogLevel` WARNING.
pub const LOG_WARNING: u8 = 3;
/// `foxglove.LogLevel` ERROR.
pub const LOG_ERROR: u8 = 4;

/// `foxglove.Log`: one log line.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Log {
    /// When.
    pub timestamp: Time,
    /// `foxglove.LogLevel`.
    pub level: u8,
    /// The text.
    pub message: String,
    /// Who logged it (a vessel id or the station).
    pub name: String,
    /// Source file (the recorder's module).
    pub file: String,
    /// Source line (0: not from a source line).
    pub line: u32,
}

/// `foxglove.FrameTransform`: where `child_frame_id` is in `parent_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// When.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// The child's origin in the parent.
    pub translation: Vector3,
    /// The child's orientation in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.SceneEntityDeletionType` MATCHING_ID.
pub const DELETE_MATCHING_ID: u8 = 0;

/// Removes entities.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    /// When.
    pub timestamp: Time,
    /// [`DELETE_MATCHING_ID`] or ALL (1).
    #[serde(rename = "type")]
    pub deletion_type: u8,
    /// The entity id, for MATCHING_ID.
    pub id: String,
}

/// A sphere (or ellipsoid) centred at `pose`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpherePrimitive {
    /// Centre.
    pub pose: Pose,
    /// Diameters along x, y, z.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder centred at `pose`, its axis along z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CylinderPrimitive {
    /// Centre.
    pub pose: Pose,
    /// Diameters along x and y, height along z.
    pub size: Vector3,
    /// Bottom diameter as a share of the size.
    pub bottom_scale: f64,
    /// Top diameter as a share of the size.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// A box centred at `pose`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubePrimitive {
    /// Centre.
    pub pose: Pose,
    /// Edge lengths.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LineType` LINE_STRIP.
pub const LINE_STRIP: u8 = 0;
/// `foxglove.LineType` LINE_LOOP.
pub const LINE_LOOP: u8 = 1;
/// `foxglove.LineType` LINE_LIST.
pub const LINE_LIST: u8 = 2;

/// A polyline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    /// [`LINE_STRIP`], [`LINE_LOOP`] or [`LINE_LIST`].
    #[serde(rename = "type")]
    pub line_type: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Width.
    pub thickness: f64,
    /// Width in pixels instead of metres.
    pub scale_invariant: bool,
    /// Vertices.
    pub points: Vec<Vector3>,
    /// Colour of the whole line.
    pub color: Color,
    /// Per-vertex colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Vertex order (empty: in order).
    pub indices: Vec<u32>,
}

/// A text label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextPrimitive {
    /// Where.
    pub pose: Pose,
    /// Always faces the camera.
    pub billboard: bool,
    /// Size.
    pub font_size: f64,
    /// Size in pixels instead of metres.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// One thing in a 3-D scene, made of primitives; a later entity with the same id replaces it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// When.
    pub timestamp: Time,
    /// The frame of its primitives.
    pub frame_id: String,
    /// Its id within the topic.
    pub id: String,
    /// How long it shows ([`Duration::FOREVER`]: until replaced).
    pub lifetime: Duration,
    /// Moves with its frame.
    pub frame_locked: bool,
    /// Free-form key-value pairs.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (unused: always empty).
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangle lists (unused: always empty).
    pub triangles: Vec<serde_json::Value>,
    /// Labels.
    pub texts: Vec<TextPrimitive>,
    /// Meshes (unused: always empty).
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    /// An empty entity.
    pub fn new(timestamp: Time, frame_id: &str, id: &str, lifetime: Duration) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.to_owned(),
            id: id.to_owned(),
            lifetime,
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneUpdate`: entities to remove and entities to add or replace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Removals, applied first.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Additions and replacements.
    pub entities: Vec<SceneEntity>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every property our types write is one the embedded schema declares, and every property
    /// the schema requires is written (the full validation against the schemas runs in
    /// `.ci/run` with an independent validator over a recorded session).
    fn assert_fits<T: WellKnown>(value: &T) {
        let schema: serde_json::Value = serde_json::from_str(T::SCHEMA).expect("schema parses");
        assert_eq!(schema["title"], T::SCHEMA_NAME);
        let ours = serde_json::to_value(value).expect("serialises");
        let props = schema["properties"].as_object().expect("properties");
        for key in ours.as_object().expect("an object").keys() {
            assert!(
                props.contains_key(key),
                "{}: no property {key}",
                T::SCHEMA_NAME
            );
        }
        for req in schema["required"].as_array().expect("required") {
            let req = req.as_str().expect("a name");
            assert!(ours.get(req).is_some(), "{}: {req} missing", T::SCHEMA_NAME);
        }
    }

    #[test]
    fn time_splits_nanoseconds() {
        assert_eq!(
            Time::from_ns(1_700_000_000_123_456_789),
            Time {
                sec: 1_700_000_000,
                nsec: 123_456_789
            }
        );
        assert_eq!(Time::from_ns(-5), Time { sec: 0, nsec: 0 });
        assert_eq!(
            Duration::from_ns(2_500_000_000),
            Duration {
                sec: 2,
                nsec: 500_000_000
            }
        );
    }

    #[test]
    fn each_type_writes_what_its_schema_declares() {
        let t = Time::from_ns(1_000_000_000);
        assert_fits(&LocationFix {
            timestamp: t,
            frame_id: "wamv-1".into(),
            latitude: -33.0,
            longitude: 151.0,
            altitude: 0.0,
            position_covariance: [0.0; 9],
            position_covariance_type: COVARIANCE_UNKNOWN,
            heading: 0.0,
            velocity: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
        });
        assert_fits(&Grid {
            timestamp: t,
            frame_id: "wamv-1".into(),
            pose: Pose::at(0.0, 0.0, 0.0),
            column_count: 1,
            cell_size: Vector2 { x: 0.25, y: 0.25 },
            row_stride: 1,
            cell_stride: 1,
            fields: vec![PackedElementField {
                name: "log_odds".into(),
                offset: 0,
                numeric_type: NUMERIC_INT8,
            }],
            data: "AA==".into(),
        });
        assert_fits(&CompressedImage {
            timestamp: t,
            frame_id: "c".into(),
            data: String::new(),
            format: "jpeg".into(),
        });
        assert_fits(&Log {
            timestamp: t,
            level: LOG_INFO,
            message: "m".into(),
            name: "n".into(),
            file: "f".into(),
            line: 0,
        });
        assert_fits(&FrameTransform {
            timestamp: t,
            parent_frame_id: "map".into(),
            child_frame_id: "wamv-1".into(),
            translation: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            rotation: Quaternion::IDENTITY,
        });
        let update = SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: t,
                deletion_type: DELETE_MATCHING_ID,
                id: "x".into(),
            }],
            entities: vec![SceneEntity::new(t, "wamv-1", "path", Duration::FOREVER)],
        };
        assert_fits(&update);
        // The entity's own fields against the schema's definition of an entity.
        let schema: serde_json::Value =
            serde_json::from_str(SceneUpdate::SCHEMA).expect("schema parses");
        let entity = &schema["properties"]["entities"]["items"];
        let ours = serde_json::to_value(&update.entities[0]).expect("serialises");
        for req in entity["required"].as_array().expect("required") {
            assert!(
                ours.get(req.as_str().expect("name")).is_some(),
                "entity: {req}"
            );
        }
    }
}
