//! Session recording to MCAP (see `docs/recording.md`): [`writer`] writes one recording from
//! what the station observes, [`view`] derives the Foxglove channels, [`service`] runs a
//! recording on its own thread and lists the directory, and [`recover`] rewrites the readable
//! part of a recording whose writer died.

pub mod foxglove;
pub mod reader;
pub mod service;
pub mod view;
pub mod writer;

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

pub use service::{Recorder, RecorderError, RecorderStatus, RecordingInfo};
pub use writer::{Observation, RecordingStats, SessionMeta, SessionWriter};

/// zstd's level for the chunks: 1 had twice the small-message rate of the default 3 at the
/// same size (BENCHMARKS.md).
pub const ZSTD_LEVEL: i32 = 1;

/// zstd's worker threads for the chunks: one a core, so the writer thread only feeds them.
pub fn zstd_workers() -> u32 {
    std::thread::available_parallelism().map_or(1, |n| n.get() as u32)
}

/// MCAP's magic, at both ends of a complete file.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// Footer record: opcode, length, summary start, summary offset start, summary CRC.
const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;

/// The statistics record of a complete recording, read from its summary section alone (the
/// file's tail), so that listing a directory of large recordings stays cheap. `None` when the
/// file has no footer (still being written, or its writer died).
pub fn summary_statistics(path: &Path) -> anyhow::Result<Option<mcap::records::Statistics>> {
    let mut f = std::fs::File::open(path)?;
    let len = f.metadata()?.len();
    let tail = FOOTER_LEN + MAGIC.len() as u64;
    if len < tail + MAGIC.len() as u64 {
        return Ok(None);
    }
    let mut end = vec![0u8; tail as usize];
    f.seek(SeekFrom::Start(len - tail))?;
    f.read_exact(&mut end)?;
    if &end[FOOTER_LEN as usize..] != MAGIC || end[0] != mcap::records::op::FOOTER {
        return Ok(None);
    }
    let summary_start = u64::from_le_bytes(end[9..17].try_into()?);
    let footer_at = len - tail;
    if summary_start == 0 || summary_start >= footer_at {
        return Ok(None);
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    f.seek(SeekFrom::Start(summary_start))?;
    f.read_exact(&mut summary)?;
    for record in mcap::read::LinearReader::sans_magic(&summary) {
        if let mcap::records::Record::Statistics(s) = record? {
            return Ok(Some(s));
        }
    }
    Ok(None)
}

/// What [`recover`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// Messages rewritten.
    pub messages: u64,
    /// Metadata records rewritten.
    pub metadata: u64,
    /// Where reading stopped and why (`None`: the input was complete).
    pub stopped: Option<String>,
}

/// Rewrite every record of `input` up to its first unreadable one (a chunk cut short by a
/// crash, a CRC mismatch) into a complete recording at `output`, with summary and indexes.
pub fn recover(input: &Path, output: &Path) -> anyhow::Result<Recovered> {
    use mcap::read::Options;
    use mcap::records::Record;
    use std::collections::HashMap;

    let bytes =
        std::fs::read(input).map_err(|e| anyhow::anyhow!("reading {}: {e}", input.display()))?;
    let out = std::fs::File::create_new(output)
        .map_err(|e| anyhow::anyhow!("creating {}: {e}", output.display()))?;
    let mut w = mcap::WriteOptions::new()
        .profile(writer::PROFILE)
        .library(concat!(
            "ground-station ",
            env!("CARGO_PKG_VERSION"),
            " recover"
        ))
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(out))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let reader = mcap::read::ChunkFlattener::new_with_options(
        &bytes,
        Options::IgnoreEndMagic | Options::ValidateChunkCrcs,
    )
    .map_err(|e| anyhow::anyhow!("{}: not an MCAP file: {e}", input.display()))?;
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut found = Recovered {
        messages: 0,
        metadata: 0,
        stopped: None,
    };
    let e = |e: mcap::McapError| anyhow::anyhow!("writing {}: {e}", output.display());
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(err) => {
                found.stopped = Some(err.to_string());
                break;
            }
        };
        match record {
            Record::Schema { header, data } => {
                let id = w
                    .add_schema(&header.name, &header.encoding, &data)
                    .map_err(e)?;
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let schema = match c.schema_id {
                    0 => 0,
                    s => *schemas
                        .get(&s)
                        .ok_or_else(|| anyhow::anyhow!("channel {} before its schema", c.topic))?,
                };
                let id = w
                    .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(e)?;
                channels.insert(c.id, id);
            }
            Record::Message { header, data } => {
                let Some(channel_id) = channels.get(&header.channel_id) else {
                    found.stopped = Some(format!(
                        "a message on unknown channel {}",
                        header.channel_id
                    ));
                    break;
                };
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: *channel_id,
                        ..header
                    },
                    &data,
                )
                .map_err(e)?;
                found.messages += 1;
            }
            Record::Metadata(m) => {
                w.write_metadata(&m).map_err(e)?;
                found.metadata += 1;
            }
            // The summary of a complete input is rebuilt by the writer.
            Record::DataEnd(_) | Record::Footer(_) => break,
            _ => {}
        }
    }
    w.finish().map_err(e)?;
    Ok(found)
}
