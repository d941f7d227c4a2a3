//! One recording: what the station sees, written to MCAP. Pure apart from the output stream:
//! every observation comes with its receive time.
//!
//! Native channels: one per Zenoh key (`fleet/{id}/state`, `fleet/{id}/heartbeat`,
//! `fleet/{id}/cmd/{name}`; a command's reply on `fleet/{id}/cmd/{name}/reply`), message
//! encoding `json`, the payload exactly as it travelled, and the JSON Schema of its envelope
//! generated from the Rust type (`fleet.{kind}`). Log time is when the station received (or
//! sent) the message; publish time is the vessel's stamp in it. Beside them, the Foxglove
//! channels of [`super::view`]. Chunks are zstd-compressed and closed at least every
//! [`FLUSH_PERIOD_NS`], so a crash loses at most the last second; `finish` writes the summary
//! with the message and chunk indexes so readers can seek.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

use serde::Deserialize;
use shared::keys::{self, CommandName, Topic, VesselId};

use super::foxglove::{LOG_INFO, LOG_WARNING};
use super::view::{self, CommandEnd, Derived, FoxgloveView};

/// The longest time a written message waits in an open chunk.
pub const FLUSH_PERIOD_NS: i64 = 1_000_000_000;

/// The profile written into the header.
pub const PROFILE: &str = "robotx-fleet";

/// One thing the station saw, to record.
#[derive(Debug, Clone, PartialEq)]
pub enum Observation {
    /// A vessel's message that the station accepted.
    Telemetry {
        /// Whose.
        id: VesselId,
        /// Which topic.
        topic: Topic,
        /// The payload, as received.
        payload: Vec<u8>,
    },
    /// A heartbeat the station sent.
    Heartbeat {
        /// To whom.
        id: VesselId,
        /// The payload, as sent.
        payload: Vec<u8>,
    },
    /// A command the station sent.
    Command {
        /// To whom.
        id: VesselId,
        /// Which command.
        name: CommandName,
        /// The payload, as sent.
        payload: Vec<u8>,
    },
    /// A vessel's answer to a command.
    Reply {
        /// Whose.
        id: VesselId,
        /// To which command.
        name: CommandName,
        /// The payload, as received.
        payload: Vec<u8>,
    },
    /// A command the vessel did not answer in time.
    Unanswered {
        /// Whose.
        id: VesselId,
        /// Which command.
        name: CommandName,
    },
    /// A vessel's liveliness token appeared or went.
    Liveliness {
        /// Whose.
        id: VesselId,
        /// Whether it appeared.
        alive: bool,
    },
}

/// What a recording is of, written as its `session` metadata.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionMeta {
    /// The station's name.
    pub station: String,
    /// The world file the simulated fleet runs, when the station knows it.
    pub world: Option<String>,
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordingStats {
    /// Messages written, all channels.
    pub messages: u64,
    /// Messages per channel topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Observations whose payload was not an envelope (recorded on no native channel).
    pub skipped: u64,
    /// First and last log time, ns.
    pub span_ns: Option<(i64, i64)>,
}

/// The envelope fields a recording needs; the station has already checked the whole message.
#[derive(Deserialize)]
struct Stamp<'a> {
    #[serde(borrow)]
    kind: Cow<'a, str>,
    seq: u64,
    stamp_ns: i64,
}

/// The writer of one recording.
pub struct SessionWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    native_schemas: HashMap<&'static str, String>,
    schema_ids: HashMap<String, u16>,
    channel_ids: HashMap<String, u16>,
    derived_seq: HashMap<u16, u32>,
    view: FoxgloveView,
    vessels_described: std::collections::BTreeSet<VesselId>,
    worlds_described: std::collections::BTreeSet<VesselId>,
    stats: RecordingStats,
    unflushed_since_ns: Option<i64>,
    station: String,
}

impl<W: Write + Seek> std::fmt::Debug for SessionWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionWriter")
            .field("channels", &self.channel_ids.len())
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

fn fail(e: mcap::McapError) -> anyhow::Error {
    anyhow::anyhow!("writing the recording: {e}")
}

impl<W: Write + Seek> SessionWriter<W> {
    /// Start a recording on `out` at `now_ns`: header and session metadata.
    pub fn new(out: W, meta: &SessionMeta, now_ns: i64) -> anyhow::Result<Self> {
        let mcap = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("ground-station ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(super::ZSTD_LEVEL as u32)
            .compression_threads(super::zstd_workers())
            // Large enough that zstd's workers get whole jobs under a burst; in normal
            // traffic the one-second flush closes chunks long before (BENCHMARKS.md).
            .chunk_size(Some(16 << 20))
            .create(out)
            .map_err(fail)?;
        let native_schemas = shared::schema::all()
            .into_iter()
            .map(|(kind, schema)| {
                let text = serde_json::to_string(&schema).unwrap_or_default();
                (kind, text)
            })
            .collect();
        let mut w = Self {
            mcap,
            native_schemas,
            schema_ids: HashMap::new(),
            channel_ids: HashMap::new(),
            derived_seq: HashMap::new(),
            view: FoxgloveView::new(),
            vessels_described: Default::default(),
            worlds_described: Default::default(),
            stats: RecordingStats::default(),
            unflushed_since_ns: None,
            station: meta.station.clone(),
        };
        let mut session = BTreeMap::from([
            ("station".to_owned(), meta.station.clone()),
            ("started_ns".to_owned(), now_ns.to_string()),
            (
                "software".to_owned(),
                concat!("robotx-fleet ", env!("CARGO_PKG_VERSION")).to_owned(),
            ),
        ]);
        if let Some(world) = &meta.world {
            session.insert("world".into(), world.clone());
        }
        w.mcap
            .write_metadata(&mcap::records::Metadata {
                name: "session".into(),
                metadata: session,
            })
            .map_err(fail)?;
        let started = w
            .view
            .event(now_ns, LOG_INFO, &meta.station, "recording started".into());
        w.write_derived(now_ns, started)?;
        Ok(w)
    }

    /// What has been written so far.
    pub fn stats(&self) -> &RecordingStats {
        &self.stats
    }

    fn schema_id(&mut self, name: &str, text: &str) -> anyhow::Result<u16> {
        if let Some(id) = self.schema_ids.get(name) {
            return Ok(*id);
        }
        let id = self
            .mcap
            .add_schema(name, "jsonschema", text.as_bytes())
            .map_err(fail)?;
        self.schema_ids.insert(name.to_owned(), id);
        Ok(id)
    }

    fn channel_id(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        vessel: Option<&VesselId>,
    ) -> anyhow::Result<u16> {
        if let Some(id) = self.channel_ids.get(topic) {
            return Ok(*id);
        }
        let schema_id = self.schema_id(schema_name, schema)?;
        let metadata = vessel
            .map(|v| BTreeMap::from([("vessel".to_owned(), v.to_string())]))
            .unwrap_or_default();
        let id = self
            .mcap
            .add_channel(schema_id, topic, "json", &metadata)
            .map_err(fail)?;
        self.channel_ids.insert(topic.to_owned(), id);
        Ok(id)
    }

    fn write_message(
        &mut self,
        channel_id: u16,
        topic: &str,
        sequence: u32,
        log_ns: i64,
        publish_ns: i64,
        bytes: &[u8],
    ) -> anyhow::Result<()> {
        self.mcap
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time: log_ns.max(0) as u64,
                    publish_time: publish_ns.max(0) as u64,
                },
                bytes,
            )
            .map_err(fail)?;
        let s = &mut self.stats;
        s.messages += 1;
        match s.per_topic.get_mut(topic) {
            Some(n) => *n += 1,
            None => {
                s.per_topic.insert(topic.to_owned(), 1);
            }
        }
        s.span_ns = Some(match s.span_ns {
            Some((a, b)) => (a.min(log_ns), b.max(log_ns)),
            None => (log_ns, log_ns),
        });
        self.unflushed_since_ns.get_or_insert(log_ns);
        Ok(())
    }

    /// Write a native message on `key`, its schema chosen by the envelope's kind.
    fn write_native(
        &mut self,
        log_ns: i64,
        key: &str,
        vessel: &VesselId,
        payload: &[u8],
    ) -> anyhow::Result<()> {
        match serde_json::from_slice::<Stamp>(payload) {
            Ok(stamp) => self.write_stamped(log_ns, key, vessel, &stamp, payload),
            Err(_) => {
                self.stats.skipped += 1;
                Ok(())
            }
        }
    }

    /// [`write_native`](Self::write_native) with the envelope already read.
    fn write_stamped(
        &mut self,
        log_ns: i64,
        key: &str,
        vessel: &VesselId,
        stamp: &Stamp<'_>,
        payload: &[u8],
    ) -> anyhow::Result<()> {
        let Some((kind, _)) = self.native_schemas.get_key_value(stamp.kind.as_ref()) else {
            self.stats.skipped += 1;
            return Ok(());
        };
        // The schema text is only needed (and copied) for a channel's first message.
        let channel = match self.channel_ids.get(key) {
            Some(id) => *id,
            None => {
                let kind = *kind;
                let schema = self.native_schemas[kind].clone();
                self.channel_id(key, &format!("fleet.{kind}"), &schema, Some(vessel))?
            }
        };
        // MCAP sequences are 32-bit; the envelope's counts on past them modulo 2³².
        self.write_message(
            channel,
            key,
            stamp.seq as u32,
            log_ns,
            stamp.stamp_ns,
            payload,
        )
    }

    fn write_derived(&mut self, log_ns: i64, d: Derived) -> anyhow::Result<()> {
        let channel = self.channel_id(&d.topic, d.schema_name, d.schema, None)?;
        let seq = self.derived_seq.entry(channel).or_default();
        let sequence = *seq;
        *seq = seq.wrapping_add(1);
        self.write_message(channel, &d.topic, sequence, log_ns, d.stamp_ns, &d.json)
    }

    /// Describe a vessel in the metadata the first time its health shows its datum.
    fn describe_vessel(&mut self, id: &VesselId, payload: &[u8]) -> anyhow::Result<()> {
        if self.vessels_described.contains(id) {
            return Ok(());
        }
        let Ok(h) = shared::codec::decode::<shared::messages::Health>(payload) else {
            return Ok(());
        };
        self.vessels_described.insert(id.clone());
        let d = h.body.datum;
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: format!("vessel/{id}"),
                metadata: BTreeMap::from([
                    ("id".to_owned(), id.to_string()),
                    ("simulated".to_owned(), h.body.simulated.to_string()),
                    ("datum_lat_deg".to_owned(), d.lat_deg.to_string()),
                    ("datum_lon_deg".to_owned(), d.lon_deg.to_string()),
                    ("datum_height_m".to_owned(), d.height_m.to_string()),
                ]),
            })
            .map_err(fail)
    }

    /// Name a simulated vessel's world in the metadata the first time the vessel sends it.
    fn describe_world(&mut self, id: &VesselId, payload: &[u8]) -> anyhow::Result<()> {
        if self.worlds_described.contains(id) {
            return Ok(());
        }
        let Ok(w) = shared::codec::decode::<shared::messages::WorldView>(payload) else {
            return Ok(());
        };
        self.worlds_described.insert(id.clone());
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: format!("world/{id}"),
                metadata: BTreeMap::from([
                    ("vessel".to_owned(), id.to_string()),
                    ("world".to_owned(), w.body.name),
                    ("objects".to_owned(), w.body.objects.len().to_string()),
                ]),
            })
            .map_err(fail)
    }

    /// Record one observation received (or sent) at `log_ns`.
    pub fn record(&mut self, log_ns: i64, observation: &Observation) -> anyhow::Result<()> {
        match observation {
            Observation::Telemetry {
                id,
                topic: topic @ Topic::Camera(n),
                payload,
            } => {
                let key = keys::telemetry(id, *topic);
                // One parse for the native channel's stamp and the Foxglove image.
                match view::FrameRef::parse(payload) {
                    Ok(frame) => {
                        let stamp = Stamp {
                            kind: frame.kind.clone(),
                            seq: frame.seq,
                            stamp_ns: frame.stamp_ns,
                        };
                        self.write_stamped(log_ns, &key, id, &stamp, payload)?;
                        self.write_derived(log_ns, view::image(id, *n, &frame))?;
                    }
                    // Stored raw by the registry (not a frame it can read): native only.
                    Err(_) => self.write_native(log_ns, &key, id, payload)?,
                }
            }
            Observation::Telemetry { id, topic, payload } => {
                match topic {
                    Topic::Health => self.describe_vessel(id, payload)?,
                    Topic::World => self.describe_world(id, payload)?,
                    _ => {}
                }
                self.write_native(log_ns, &keys::telemetry(id, *topic), id, payload)?;
                for d in self.view.on_telemetry(id, *topic, payload) {
                    self.write_derived(log_ns, d)?;
                }
            }
            Observation::Heartbeat { id, payload } => {
                self.write_native(log_ns, &keys::heartbeat(id), id, payload)?;
            }
            Observation::Command { id, name, payload } => {
                self.write_native(log_ns, &keys::command(id, *name), id, payload)?;
            }
            Observation::Reply { id, name, payload } => {
                let key = format!("{}/reply", keys::command(id, *name));
                self.write_native(log_ns, &key, id, payload)?;
                let d = self
                    .view
                    .command_end(log_ns, id, *name, CommandEnd::Reply(payload));
                self.write_derived(log_ns, d)?;
            }
            Observation::Unanswered { id, name } => {
                let d = self
                    .view
                    .command_end(log_ns, id, *name, CommandEnd::TimedOut);
                self.write_derived(log_ns, d)?;
            }
            Observation::Liveliness { id, alive } => {
                let (level, text) = if *alive {
                    (LOG_INFO, "joined")
                } else {
                    (LOG_WARNING, "left")
                };
                let d = self.view.event(log_ns, level, id.as_str(), text.into());
                self.write_derived(log_ns, d)?;
            }
        }
        self.flush_if_due(log_ns)?;
        Ok(())
    }

    /// Close the open chunk and flush the stream if its oldest message is
    /// [`FLUSH_PERIOD_NS`] old at `now_ns`. True if it flushed.
    pub fn flush_if_due(&mut self, now_ns: i64) -> anyhow::Result<bool> {
        match self.unflushed_since_ns {
            Some(t) if now_ns - t >= FLUSH_PERIOD_NS => {
                self.flush()?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    /// When the open chunk must be closed, if anything is in it.
    pub fn flush_due_ns(&self) -> Option<i64> {
        self.unflushed_since_ns.map(|t| t + FLUSH_PERIOD_NS)
    }

    /// Close the open chunk and flush the stream now.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.mcap.flush().map_err(fail)?;
        self.unflushed_since_ns = None;
        Ok(())
    }

    /// Write the summary section and footer; the recording is complete.
    pub fn finish(mut self, now_ns: i64) -> anyhow::Result<(RecordingStats, W)> {
        let stopped = self
            .view
            .event(now_ns, LOG_INFO, &self.station, "recording stopped".into());
        self.write_derived(now_ns, stopped)?;
        self.mcap.finish().map_err(fail)?;
        let stats = std::mem::take(&mut self.stats);
        Ok((stats, self.mcap.into_inner()))
    }
}
