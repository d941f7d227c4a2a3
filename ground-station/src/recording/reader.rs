//! Reading a recording back: every message with its channel, chunk CRCs checked, and each
//! message checked against the type its channel's schema names.

use shared::codec::{DecodeError, decode};
use shared::messages::*;
use shared::mission::{MissionStatus, TaskScore};

use super::foxglove as fg;

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// The channel's topic.
    pub topic: String,
    /// The channel's schema name (`fleet.state`, `foxglove.LocationFix`, ...).
    pub schema_name: String,
    /// The channel's metadata `vessel`, if any.
    pub vessel: Option<String>,
    /// The message's sequence number.
    pub sequence: u32,
    /// When the station received it, ns.
    pub log_ns: i64,
    /// The vessel's stamp, ns.
    pub publish_ns: i64,
    /// The JSON message.
    pub data: Vec<u8>,
}

/// Every message of a complete recording in file order, with chunk CRCs checked.
pub fn read_all(bytes: &[u8]) -> anyhow::Result<Vec<RecordedMessage>> {
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())
            .map_err(|e| anyhow::anyhow!("not an MCAP file: {e}"))?;
    let mut out = Vec::new();
    for m in stream {
        let m = m.map_err(|e| anyhow::anyhow!("reading the recording: {e}"))?;
        out.push(RecordedMessage {
            topic: m.channel.topic.clone(),
            schema_name: m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            vessel: m.channel.metadata.get("vessel").cloned(),
            sequence: m.sequence,
            log_ns: m.log_time as i64,
            publish_ns: m.publish_time as i64,
            data: m.data.into_owned(),
        });
    }
    Ok(out)
}

fn native<T: shared::codec::Message>(data: &[u8]) -> Result<i64, String> {
    decode::<T>(data)
        .map(|e| e.stamp_ns)
        .map_err(|e: DecodeError| e.to_string())
}

fn foxglove<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<(), String> {
    serde_json::from_slice::<T>(data)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Check a message against the type its schema names: a native message must decode as that
/// kind and carry its publish time as its stamp; a Foxglove one must have every field of its
/// type. The reason, if not.
pub fn check(m: &RecordedMessage) -> Result<(), String> {
    let d = &m.data;
    let stamp = match m.schema_name.as_str() {
        "fleet.state" => native::<VesselState>(d)?,
        "fleet.detections" => native::<Detections>(d)?,
        "fleet.map" => native::<MapUpdate>(d)?,
        "fleet.path" => native::<PlannedPath>(d)?,
        "fleet.health" => native::<Health>(d)?,
        "fleet.camera" => native::<CameraFrame>(d)?,
        "fleet.acoustic" => native::<AcousticFix>(d)?,
        "fleet.mission" => native::<MissionStatus>(d)?,
        "fleet.task" => native::<TaskScore>(d)?,
        "fleet.world" => native::<WorldView>(d)?,
        "fleet.heartbeat" => native::<Heartbeat>(d)?,
        "fleet.command" => native::<Command>(d)?,
        "fleet.command_reply" => native::<CommandReply>(d)?,
        "foxglove.LocationFix" => return foxglove::<fg::LocationFix>(d),
        "foxglove.Grid" => return foxglove::<fg::Grid>(d),
        "foxglove.SceneUpdate" => return foxglove::<fg::SceneUpdate>(d),
        "foxglove.CompressedImage" => return foxglove::<fg::CompressedImage>(d),
        "foxglove.Log" => return foxglove::<fg::Log>(d),
        "foxglove.FrameTransform" => return foxglove::<fg::FrameTransform>(d),
        other => return Err(format!("unknown schema {other:?}")),
    };
    if stamp.max(0) != m.publish_ns {
        return Err(format!(
            "publish time {} is not the message's stamp {stamp}",
            m.publish_ns
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_native_kind_is_checked() {
        for (kind, _) in shared::schema::all() {
            let m = RecordedMessage {
                topic: "t".into(),
                schema_name: format!("fleet.{kind}"),
                vessel: None,
                sequence: 0,
                log_ns: 0,
                publish_ns: 0,
                data: b"{}".to_vec(),
            };
            let why = check(&m).expect_err("an empty object is no message");
            assert!(!why.contains("unknown schema"), "{kind}: {why}");
        }
    }
}
