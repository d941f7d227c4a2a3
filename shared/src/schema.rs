//! JSON Schemas of every wire message, generated from the Rust types so they cannot drift.
//! The committed copies in `docs/schemas/` are checked against these by a test; the MCAP
//! recorder embeds them as channel schemas.

use schemars::Schema;

use crate::codec::{Envelope, Message};
use crate::messages::*;

/// The schema of an envelope carrying `T`, titled with the message kind.
pub fn envelope_schema<T: Message>() -> Schema {
    let mut schema = schemars::schema_for!(Envelope<T>);
    schema.insert("title".into(), format!("fleet.{}", T::KIND).into());
    schema
}

/// Every message kind and its envelope schema.
pub fn all() -> Vec<(&'static str, Schema)> {
    vec![
        (VesselState::KIND, envelope_schema::<VesselState>()),
        (Detections::KIND, envelope_schema::<Detections>()),
        (MapUpdate::KIND, envelope_schema::<MapUpdate>()),
        (PlannedPath::KIND, envelope_schema::<PlannedPath>()),
        (Health::KIND, envelope_schema::<Health>()),
        (CameraFrame::KIND, envelope_schema::<CameraFrame>()),
        (AcousticFix::KIND, envelope_schema::<AcousticFix>()),
        (WorldView::KIND, envelope_schema::<WorldView>()),
        (
            crate::mission::MissionStatus::KIND,
            envelope_schema::<crate::mission::MissionStatus>(),
        ),
        (
            crate::mission::TaskScore::KIND,
            envelope_schema::<crate::mission::TaskScore>(),
        ),
        (Heartbeat::KIND, envelope_schema::<Heartbeat>()),
        (Command::KIND, envelope_schema::<Command>()),
        (CommandReply::KIND, envelope_schema::<CommandReply>()),
    ]
}
