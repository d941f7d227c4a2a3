//! The Zenoh key space. This module is the only place in the project where key expressions are
//! spelled; everything else calls these functions.
//!
//! ```text
//! fleet/{id}/state          vessel -> shore   10 Hz        Data, drop
//! fleet/{id}/detections     vessel -> shore    5 Hz        Data, drop
//! fleet/{id}/map            vessel -> shore    1 Hz        DataLow, drop
//! fleet/{id}/path           vessel -> shore    on change   Data, drop
//! fleet/{id}/health         vessel -> shore    1 Hz + on arm/kill change   Data, drop
//! fleet/{id}/camera/{n}     vessel -> shore   <=1 Hz       Background, drop
//! fleet/{id}/acoustic       vessel -> shore    per ping    Data, drop
//! fleet/{id}/mission        vessel -> shore    1 Hz + on change   Data, drop
//! fleet/{id}/task           vessel -> shore    1 Hz (simulated)   Data, drop
//! fleet/{id}/world          vessel -> shore    0.2 Hz (simulated) Background, drop
//! fleet/{id}/alive          liveliness token while the vessel runs
//! fleet/{id}/heartbeat      shore -> vessel   10 Hz        RealTime, express
//! fleet/{id}/cmd/{name}     shore -> vessel   query + ack  InteractiveHigh, block
//! ```

use std::fmt;

/// The root of every key.
pub const ROOT: &str = "fleet";
/// Everything any vessel publishes or receives.
pub const ALL: &str = "fleet/**";
/// Every vessel's liveliness token.
pub const ALL_ALIVE: &str = "fleet/*/alive";

/// A vessel identifier: lower-case ASCII letters, digits and `-`, 1 to 32 characters, so that it
/// is always one chunk of a key expression and safe in a URL path.
#[derive(
    Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(try_from = "String", into = "String")]
pub struct VesselId(String);

/// Why a string is not a [`VesselId`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid vessel id {id:?}: use 1-32 characters of a-z, 0-9 and '-'")]
pub struct InvalidVesselId {
    /// The rejected text.
    pub id: String,
}

impl VesselId {
    /// Validate `id` as a vessel identifier.
    pub fn new(id: impl Into<String>) -> Result<Self, InvalidVesselId> {
        let id = id.into();
        let ok = !id.is_empty()
            && id.len() <= 32
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if ok {
            Ok(Self(id))
        } else {
            Err(InvalidVesselId { id })
        }
    }

    /// The id of the `index`-th simulated vessel (0-based): `wamv-1`, `wamv-2`, ...
    pub fn simulated(index: usize) -> Self {
        Self(format!("wamv-{}", index + 1))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for VesselId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl TryFrom<String> for VesselId {
    type Error = InvalidVesselId;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        Self::new(s)
    }
}

impl From<VesselId> for String {
    fn from(id: VesselId) -> Self {
        id.0
    }
}

impl std::str::FromStr for VesselId {
    type Err = InvalidVesselId;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl schemars::JsonSchema for VesselId {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "VesselId".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "type": "string",
            "pattern": "^[a-z0-9-]{1,32}$",
        })
    }
}

/// A vessel-to-shore telemetry topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Pose and velocity, 10 Hz.
    State,
    /// Vision detections, 5 Hz.
    Detections,
    /// Occupancy-grid deltas, 1 Hz.
    Map,
    /// The planned path, on change.
    Path,
    /// Safety and actuator state, 1 Hz and on every arm/kill change.
    Health,
    /// A camera thumbnail, at most 1 Hz.
    Camera(u8),
    /// A hydroacoustic fix, per ping.
    Acoustic,
    /// Mission progress, 1 Hz and on change.
    Mission,
    /// The simulator's referee's task score, 1 Hz (simulated vessels only).
    Task,
    /// The simulated world's objects, every 5 simulated s (simulated vessels only).
    World,
}

impl Topic {
    /// The key suffix after `fleet/{id}/`.
    pub fn suffix(self) -> String {
        match self {
            Topic::State => "state".into(),
            Topic::Detections => "detections".into(),
            Topic::Map => "map".into(),
            Topic::Path => "path".into(),
            Topic::Health => "health".into(),
            Topic::Camera(n) => format!("camera/{n}"),
            Topic::Acoustic => "acoustic".into(),
            Topic::Mission => "mission".into(),
            Topic::Task => "task".into(),
            Topic::World => "world".into(),
        }
    }
}

/// A shore-to-vessel command, sent as a Zenoh query on `fleet/{id}/cmd/{name}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CommandName {
    /// Clear the kill latch and arm.
    Arm,
    /// Kill the thrusters and latch.
    Estop,
    /// Set thrust and steering per thruster (RobotX remote mode).
    Remote,
    /// Start, change or stop an autonomous mission.
    Mission,
}

impl CommandName {
    /// Every command, in key order.
    pub const ALL: [CommandName; 4] = [
        CommandName::Arm,
        CommandName::Estop,
        CommandName::Remote,
        CommandName::Mission,
    ];

    /// The last chunk of the command's key.
    pub fn as_str(self) -> &'static str {
        match self {
            CommandName::Arm => "arm",
            CommandName::Estop => "estop",
            CommandName::Remote => "remote",
            CommandName::Mission => "mission",
        }
    }

    /// The command named by a key chunk.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == name)
    }
}

/// `fleet/{id}/{topic}`.
pub fn telemetry(id: &VesselId, topic: Topic) -> String {
    format!("{ROOT}/{id}/{}", topic.suffix())
}

/// `fleet/{id}/alive`, the vessel's liveliness token.
pub fn alive(id: &VesselId) -> String {
    format!("{ROOT}/{id}/alive")
}

/// `fleet/{id}/heartbeat`.
pub fn heartbeat(id: &VesselId) -> String {
    format!("{ROOT}/{id}/heartbeat")
}

/// `fleet/{id}/cmd/{name}`.
pub fn command(id: &VesselId, name: CommandName) -> String {
    format!("{ROOT}/{id}/cmd/{}", name.as_str())
}

/// `fleet/{id}/cmd/**`, what a vessel answers.
pub fn all_commands(id: &VesselId) -> String {
    format!("{ROOT}/{id}/cmd/**")
}

/// What a concrete key names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParsedKey {
    /// A telemetry topic of a vessel.
    Telemetry(VesselId, Topic),
    /// A vessel's liveliness token.
    Alive(VesselId),
    /// A heartbeat to a vessel.
    Heartbeat(VesselId),
    /// A command to a vessel.
    Command(VesselId, CommandName),
}

impl ParsedKey {
    /// The vessel the key belongs to.
    pub fn vessel(&self) -> &VesselId {
        match self {
            ParsedKey::Telemetry(id, _)
            | ParsedKey::Alive(id)
            | ParsedKey::Heartbeat(id)
            | ParsedKey::Command(id, _) => id,
        }
    }
}

/// Parse a concrete key into what it names, or `None` for a key outside the contract.
pub fn parse(key: &str) -> Option<ParsedKey> {
    let mut parts = key.split('/');
    if parts.next()? != ROOT {
        return None;
    }
    let id = VesselId::new(parts.next()?).ok()?;
    let rest: Vec<&str> = parts.collect();
    let parsed = match rest.as_slice() {
        ["state"] => ParsedKey::Telemetry(id, Topic::State),
        ["detections"] => ParsedKey::Telemetry(id, Topic::Detections),
        ["map"] => ParsedKey::Telemetry(id, Topic::Map),
        ["path"] => ParsedKey::Telemetry(id, Topic::Path),
        ["health"] => ParsedKey::Telemetry(id, Topic::Health),
        ["acoustic"] => ParsedKey::Telemetry(id, Topic::Acoustic),
        ["mission"] => ParsedKey::Telemetry(id, Topic::Mission),
        ["task"] => ParsedKey::Telemetry(id, Topic::Task),
        ["world"] => ParsedKey::Telemetry(id, Topic::World),
        ["camera", n] => ParsedKey::Telemetry(id, Topic::Camera(n.parse().ok()?)),
        ["alive"] => ParsedKey::Alive(id),
        ["heartbeat"] => ParsedKey::Heartbeat(id),
        ["cmd", name] => ParsedKey::Command(id, CommandName::parse(name)?),
        _ => return None,
    };
    Some(parsed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id() -> VesselId {
        VesselId::simulated(0)
    }

    #[test]
    fn every_key_parses_back_to_what_built_it() {
        let topics = [
            Topic::State,
            Topic::Detections,
            Topic::Map,
            Topic::Path,
            Topic::Health,
            Topic::Camera(3),
            Topic::Acoustic,
            Topic::Mission,
            Topic::Task,
            Topic::World,
        ];
        for t in topics {
            assert_eq!(
                parse(&telemetry(&id(), t)),
                Some(ParsedKey::Telemetry(id(), t))
            );
        }
        for c in CommandName::ALL {
            assert_eq!(parse(&command(&id(), c)), Some(ParsedKey::Command(id(), c)));
        }
        assert_eq!(parse(&alive(&id())), Some(ParsedKey::Alive(id())));
        assert_eq!(parse(&heartbeat(&id())), Some(ParsedKey::Heartbeat(id())));
    }

    #[test]
    fn keys_outside_the_contract_are_rejected() {
        for k in [
            "fleet",
            "fleet/wamv-1",
            "fleet/WAMV/state",
            "fleet/wamv-1/state/extra",
            "fleet/wamv-1/cmd/selfdestruct",
            "fleet/wamv-1/camera/x",
            "other/wamv-1/state",
        ] {
            assert_eq!(parse(k), None, "{k}");
        }
    }

    #[test]
    fn vessel_ids_are_single_safe_chunks() {
        assert!(VesselId::new("wamv-1").is_ok());
        for bad in ["", "a/b", "A", "x*", "é", &"a".repeat(33)] {
            assert!(VesselId::new(bad).is_err(), "{bad:?}");
        }
    }
}
