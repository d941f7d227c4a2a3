//! How messages travel: JSON, one [`Envelope`] per Zenoh sample or query payload, carrying the
//! schema version, the message kind, a per-publisher sequence number, the vessel's timestamp
//! of the data and the wall-clock time it was put on the wire. Zenoh samples carry the
//! encoding `application/json;<kind>/v<SCHEMA_VERSION>` (see [`encoding_schema`]).
//!
//! Decoding never panics and never half-succeeds: a payload either yields a whole, valid
//! envelope or a [`DecodeError`] that says what was wrong.

use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The version of every schema in [`crate::messages`]. Bump it on any incompatible change.
pub const SCHEMA_VERSION: u32 = 1;

/// Largest payload [`decode`] accepts (a JPEG thumbnail fits comfortably).
pub const MAX_PAYLOAD_BYTES: usize = 4 << 20;

/// A wire message body.
pub trait Message: Serialize + DeserializeOwned + JsonSchema + PartialEq {
    /// The kind name written into every envelope, checked on decode.
    const KIND: &'static str;
}

/// One message on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Envelope<T> {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema: u32,
    /// [`Message::KIND`] of the body.
    pub kind: String,
    /// Sequence number, counting up by one per message on this key from this sender, so the
    /// receiver can count losses from gaps.
    pub seq: u64,
    /// Time the data refers to on the sender's clock (simulated UTC for a simulated vessel),
    /// nanoseconds since the Unix epoch.
    pub stamp_ns: i64,
    /// Sender's wall-clock time when the message was put on the wire, nanoseconds since the
    /// Unix epoch; the receiver's latency is its wall clock minus this.
    pub sent_ns: i64,
    /// The message.
    pub body: T,
}

/// The part of an envelope read before the body, to report version and kind errors first.
#[derive(Deserialize)]
struct Header {
    schema: u32,
    kind: String,
}

/// Why a payload could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// More bytes than [`MAX_PAYLOAD_BYTES`].
    #[error("payload of {bytes} bytes exceeds the {max} byte limit")]
    TooLarge {
        /// Payload size.
        bytes: usize,
        /// The limit.
        max: usize,
    },
    /// Not a JSON envelope at all.
    #[error("malformed envelope: {0}")]
    Malformed(#[source] serde_json::Error),
    /// Written against another schema version.
    #[error("schema version {found} is not the supported version {expected}")]
    SchemaVersion {
        /// The sender's version.
        found: u32,
        /// Ours.
        expected: u32,
    },
    /// A different message than the key or caller expects.
    #[error("message kind {found:?} where {expected:?} was expected")]
    WrongKind {
        /// What the envelope says.
        found: String,
        /// What the caller asked for.
        expected: &'static str,
    },
    /// The envelope is well formed but the body is not a valid message of its kind (missing
    /// or unknown field, wrong type, a non-finite number written as `null`, ...).
    #[error("invalid {kind} body: {source}")]
    InvalidBody {
        /// The kind being decoded.
        kind: &'static str,
        /// What serde found.
        #[source]
        source: serde_json::Error,
    },
    /// The body parses but says something impossible (a map patch outside its grid, cells
    /// that do not inflate to the patch's size).
    #[error("invalid {kind} content: {reason}")]
    InvalidContent {
        /// The kind being decoded.
        kind: &'static str,
        /// What was wrong.
        reason: String,
    },
}

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// A number in the body is NaN or infinite, which JSON cannot carry.
    #[error("refusing to encode a non-finite number in a {kind} message")]
    NonFinite {
        /// The kind being encoded.
        kind: &'static str,
    },
    /// serde failed (cannot happen for the types of this crate; kept for foreign bodies).
    #[error("cannot encode {kind}: {source}")]
    Serde {
        /// The kind being encoded.
        kind: &'static str,
        /// What serde found.
        #[source]
        source: serde_json::Error,
    },
}

impl<T: Message> Envelope<T> {
    /// Wrap `body` with the current schema version and its kind.
    pub fn new(seq: u64, stamp_ns: i64, sent_ns: i64, body: T) -> Self {
        Self {
            schema: SCHEMA_VERSION,
            kind: T::KIND.to_owned(),
            seq,
            stamp_ns,
            sent_ns,
            body,
        }
    }
}

/// The Zenoh encoding schema suffix for a message kind, e.g. `state/v1`.
pub fn encoding_schema<T: Message>() -> String {
    format!("{}/v{SCHEMA_VERSION}", T::KIND)
}

/// Serialise an envelope to JSON bytes, refusing NaN and infinities.
///
/// serde_json writes a non-finite `f64` as `null`, which a receiver would reject (or, in an
/// `Option<f64>`, silently read as `None`). The encoder therefore reads its own output back
/// and requires it to equal the input: NaN equals nothing, and `float_roundtrip` makes every
/// finite number come back bit-exact.
pub fn encode<T: Message>(envelope: &Envelope<T>) -> Result<Vec<u8>, EncodeError> {
    let serde_error = |source| EncodeError::Serde {
        kind: T::KIND,
        source,
    };
    let bytes = serde_json::to_vec(envelope).map_err(serde_error)?;
    match serde_json::from_slice::<Envelope<T>>(&bytes) {
        Ok(back) if back == *envelope => Ok(bytes),
        _ => Err(EncodeError::NonFinite { kind: T::KIND }),
    }
}

/// Decode a payload as an envelope of `T`, checking size, version, kind and body.
pub fn decode<T: Message>(payload: &[u8]) -> Result<Envelope<T>, DecodeError> {
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(DecodeError::TooLarge {
            bytes: payload.len(),
            max: MAX_PAYLOAD_BYTES,
        });
    }
    let header: Header = serde_json::from_slice(payload).map_err(DecodeError::Malformed)?;
    if header.schema != SCHEMA_VERSION {
        return Err(DecodeError::SchemaVersion {
            found: header.schema,
            expected: SCHEMA_VERSION,
        });
    }
    if header.kind != T::KIND {
        return Err(DecodeError::WrongKind {
            found: header.kind,
            expected: T::KIND,
        });
    }
    serde_json::from_slice(payload).map_err(|source| DecodeError::InvalidBody {
        kind: T::KIND,
        source,
    })
}

/// Counts sequence numbers for one publisher.
#[derive(Debug, Default, Clone)]
pub struct Sequencer {
    next: u64,
}

impl Sequencer {
    /// The next sequence number, starting at 0.
    pub fn next_seq(&mut self) -> u64 {
        let seq = self.next;
        self.next += 1;
        seq
    }
}

/// Wall-clock time now, nanoseconds since the Unix epoch. Only shells call this.
pub fn wall_clock_ns() -> i64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    i64::try_from(now.as_nanos()).unwrap_or(i64::MAX)
}

/// `x` rounded to `k` decimal places, for the wire: JSON writes the shortest decimal that
/// reads back as the same `f64`, so `decimals(0.123456789, 4)` goes out as `0.1235` rather
/// than seventeen digits. Telemetry is rounded to what its consumers can use (millimetres,
/// microradians) to keep within the link budget. Non-finite values pass through.
pub fn decimals(x: f64, k: i32) -> f64 {
    let scale = 10f64.powi(k);
    let r = (x * scale).round() / scale;
    if r.is_finite() { r } else { x }
}

/// `x` rounded to `digits` significant digits (see [`decimals`]).
pub fn significant(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let k = digits - 1 - x.abs().log10().floor() as i32;
    if k >= 0 {
        decimals(x, k)
    } else {
        let scale = 10f64.powi(-k);
        (x / scale).round() * scale
    }
}

/// serde adapter: `Vec<u8>` as a base64 string.
pub mod base64_bytes {
    use base64::Engine as _;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Serialise bytes as base64.
    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    /// Deserialise base64 into bytes.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::*;

    #[test]
    fn rounded_values_go_out_short() {
        let json = |x: f64| serde_json::to_string(&x).expect("json");
        assert_eq!(json(decimals(0.123456789, 4)), "0.1235");
        assert_eq!(json(decimals(103.856379750285, 9)), "103.85637975");
        assert_eq!(json(decimals(-2.5e-7, 6)), "-0.0");
        assert_eq!(json(significant(3.195490602976567e-6, 4)), "3.195e-6");
        assert_eq!(json(significant(1234567.0, 3)), "1230000.0");
        assert_eq!(json(significant(0.0013799305623380523, 4)), "0.00138");
        assert!(decimals(f64::NAN, 3).is_nan());
        assert_eq!(significant(f64::INFINITY, 3), f64::INFINITY);
        assert_eq!(significant(0.0, 3), 0.0);
    }

    fn state() -> VesselState {
        VesselState {
            source: StateSource::SimulatedTruth,
            position: GeodeticPosition {
                lat_deg: 21.3099,
                lon_deg: -157.8899,
                height_m: 0.5,
            },
            north_m: 12.5,
            east_m: -3.25,
            down_m: 0.0,
            roll_rad: 0.01,
            pitch_rad: -0.02,
            yaw_rad: 1.0,
            surge_mps: 1.5,
            sway_mps: 0.1,
            heave_mps: 0.0,
            roll_rate_radps: 0.0,
            pitch_rate_radps: 0.0,
            yaw_rate_radps: 0.05,
            speed_mps: 1.503,
            course_rad: 1.07,
            covariance_diagonal: Some(vec![0.01; 15]),
            horizontal_covariance_m2: Some([0.01, 0.001, 0.012]),
            truth: Some(TruePose {
                north_m: 12.4,
                east_m: -3.3,
                yaw_rad: 1.001,
            }),
        }
    }

    fn round_trip<T: Message + PartialEq + std::fmt::Debug>(body: T) {
        let env = Envelope::new(7, 1_000, 2_000, body);
        let bytes = encode(&env).expect("encodes");
        let back: Envelope<T> = decode(&bytes).expect("decodes");
        assert_eq!(back, env);
    }

    #[test]
    fn every_message_round_trips() {
        round_trip(state());
        round_trip(Detections {
            camera: Some(2),
            objects: vec![Detection {
                class: ObjectClass::Placard,
                colour: Colour::Red,
                symbol: Some(Symbol::Cross),
                camera: 2,
                ray_camera: [0.1, 0.02, 0.99],
                bearing_rad: 0.3,
                base_declination_rad: 0.01,
                angular_width_rad: 0.06,
                angular_height_rad: 0.05,
                range_m: Some(20.0),
                range_variance_m2: Some(0.3),
                position: Some(NorthEast {
                    north_m: 1.0,
                    east_m: 2.0,
                }),
                confidence: 0.9,
            }],
        });
        round_trip(MapUpdate {
            resolution_m: 0.25,
            origin: NorthEast {
                north_m: -100.0,
                east_m: -100.0,
            },
            rows: 800,
            cols: 800,
            full: false,
            patches: vec![MapPatch::encode(10, 20, 1, 2, &[-5, 90]).expect("2 cells")],
            hulls: Some(vec![vec![
                NorthEast {
                    north_m: 1.0,
                    east_m: 2.0,
                },
                NorthEast {
                    north_m: 3.0,
                    east_m: 2.0,
                },
                NorthEast {
                    north_m: 2.0,
                    east_m: 4.0,
                },
            ]]),
            margin_m: 2.5,
        });
        round_trip(PlannedPath {
            planner: "d*lite".into(),
            waypoints: vec![NorthEast {
                north_m: 3.0,
                east_m: 4.0,
            }],
        });
        round_trip(Health {
            mode: DriveMode::Remote,
            armed: false,
            killed: true,
            kill_reason: Some(KillReason::HeartbeatLost),
            heartbeat_age_s: Some(0.61),
            remote_active: false,
            thrusters: vec![ThrusterStatus {
                force_n: 0.0,
                angle_rad: 0.1,
                propeller_radps: 0.0,
            }],
            datum: GeodeticPosition {
                lat_deg: 21.3,
                lon_deg: -157.9,
                height_m: 0.0,
            },
            simulated: true,
            steering_by: Some(StateSource::Estimate),
            estimator: Some(EstimatorHealth {
                sensors: vec![SensorInnovations {
                    sensor: "gps".into(),
                    updates: 100,
                    rejected: 1,
                    nis_mean: 3.1,
                    nis_last: 2.2,
                }],
                gps_resets: 0,
                failures: 0,
            }),
            rejected: Some(InboundRejects {
                heartbeats: 2,
                commands: 1,
            }),
            bulk_backoff: Some(2),
            battery: Some(BatteryStatus {
                charge_fraction: 0.8,
                voltage_v: 27.5,
                power_w: 640.0,
            }),
        });
        round_trip(CameraFrame {
            camera: 0,
            width_px: 2,
            height_px: 1,
            jpeg: vec![0xff, 0xd8, 0x00, 0xff, 0xd9],
        });
        round_trip(AcousticFix {
            origin: NorthEast {
                north_m: 1.0,
                east_m: -2.0,
            },
            bearing_rad: 0.5,
            bearing_std_rad: 0.01,
            elevation_rad: 0.2,
            elevation_std_rad: 0.03,
            snr_db: 31.0,
            range_m: None,
            fused: true,
            pinger: Some(NorthEast {
                north_m: 30.0,
                east_m: 12.0,
            }),
            pinger_depth_m: Some(3.0),
            covariance_m2: Some([1.0, 0.1, 2.0]),
            pings: 3,
        });
        round_trip(Heartbeat {
            station: "shore".into(),
            kill: false,
            bulk_backoff: 0,
        });
        round_trip(Command::Arm);
        round_trip(Command::Remote {
            thrusters: vec![ThrusterSetpoint {
                force_n: 50.0,
                angle_rad: -0.2,
            }],
        });
        round_trip(CommandReply::Refused {
            command_seq: 3,
            reason: "no heartbeat".into(),
        });
    }

    #[test]
    fn malformed_payloads_are_typed_errors() {
        let good = encode(&Envelope::new(1, 0, 0, state())).expect("encodes");
        let good_text = String::from_utf8(good).expect("utf8");

        assert!(matches!(
            decode::<VesselState>(b"not json"),
            Err(DecodeError::Malformed(_))
        ));
        assert!(matches!(
            decode::<VesselState>(b""),
            Err(DecodeError::Malformed(_))
        ));
        assert!(matches!(
            decode::<VesselState>(b"{\"schema\":1}"),
            Err(DecodeError::Malformed(_))
        ));

        let v2 = good_text.replacen("\"schema\":1", "\"schema\":2", 1);
        assert!(matches!(
            decode::<VesselState>(v2.as_bytes()),
            Err(DecodeError::SchemaVersion {
                found: 2,
                expected: 1
            })
        ));
        assert!(matches!(
            decode::<Health>(good_text.as_bytes()),
            Err(DecodeError::WrongKind {
                expected: "health",
                ..
            })
        ));
        let nan = good_text.replacen("\"north_m\":12.5", "\"north_m\":null", 1);
        assert!(matches!(
            decode::<VesselState>(nan.as_bytes()),
            Err(DecodeError::InvalidBody { .. })
        ));
        let missing = good_text.replacen("\"north_m\":12.5,", "", 1);
        assert!(matches!(
            decode::<VesselState>(missing.as_bytes()),
            Err(DecodeError::InvalidBody { .. })
        ));
        let extra = good_text.replacen("\"north_m\":12.5", "\"north_m\":12.5,\"warp\":9", 1);
        assert!(matches!(
            decode::<VesselState>(extra.as_bytes()),
            Err(DecodeError::InvalidBody { .. })
        ));
        let huge = vec![b' '; MAX_PAYLOAD_BYTES + 1];
        assert!(matches!(
            decode::<VesselState>(&huge),
            Err(DecodeError::TooLarge { .. })
        ));
        let bad_cmd = br#"{"schema":1,"kind":"command","seq":0,"stamp_ns":0,"sent_ns":0,"body":{"type":"self_destruct"}}"#;
        assert!(matches!(
            decode::<Command>(bad_cmd),
            Err(DecodeError::InvalidBody { .. })
        ));
    }

    #[test]
    fn non_finite_numbers_are_refused_on_encode() {
        let mut s = state();
        s.yaw_rad = f64::NAN;
        assert!(matches!(
            encode(&Envelope::new(0, 0, 0, s)),
            Err(EncodeError::NonFinite { kind: "state" })
        ));
        let mut s = state();
        s.speed_mps = f64::INFINITY;
        assert!(encode(&Envelope::new(0, 0, 0, s)).is_err());
    }

    #[test]
    fn sequencer_counts_from_zero() {
        let mut s = Sequencer::default();
        assert_eq!((s.next_seq(), s.next_seq(), s.next_seq()), (0, 1, 2));
    }
}
