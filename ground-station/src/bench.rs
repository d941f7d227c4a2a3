//! `ground-station bench`: the recorder's throughput, each row beside a plain buffered write
//! of the same payload bytes to a file in the same directory, in the same run (`ratio` =
//! baseline time / ours, as in `vessel bench`); and the fleet on the link to shore
//! ([`fleet`]: downlink per vessel, the station under 50 vessels, WebSocket fan-out).

pub mod fleet;

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use shared::codec::{Envelope, encode};
use shared::keys::{Topic, VesselId};
use shared::messages::{CameraFrame, Heartbeat};
use vessel::bench::{Row, print_row};

use crate::recording::{Observation, Recorder, SessionMeta};

/// `ground-station bench` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// One JSON object per row.
    #[arg(long)]
    pub json: bool,
    /// Run only the rows whose names start with this.
    #[arg(long)]
    pub only: Option<String>,
    /// Where the benchmark's files go (removed afterwards); the system's temporary directory
    /// by default.
    #[arg(long)]
    pub dir: Option<std::path::PathBuf>,
    /// The vessel binary for the fleet rows; by default the one beside this binary.
    #[arg(long)]
    pub vessel: Option<std::path::PathBuf>,
    /// Seconds each fleet measurement runs.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
}

/// Record `payloads` (each `observation(k)`) through a [`Recorder`] into `dir`, from the first
/// observe to the file finished and synced: seconds, and the file's size.
fn time_recorder(
    dir: &Path,
    count: usize,
    observation: impl Fn(usize) -> Observation,
) -> anyhow::Result<(f64, u64, u64)> {
    let recorder = Recorder::new(
        dir.to_path_buf(),
        SessionMeta {
            station: "bench".into(),
            world: None,
        },
    );
    let made: Vec<Observation> = (0..count).map(observation).collect();
    let file = recorder.start()?;
    let start = Instant::now();
    let t0 = shared::codec::wall_clock_ns();
    for (k, o) in made.into_iter().enumerate() {
        // Log times advance 1 ms a message, so chunks close on the recorder's own schedule.
        recorder.observe(t0 + k as i64 * 1_000_000, || o);
    }
    let (_, stats) = recorder.stop()?;
    let elapsed = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(dir.join(&file))?.len();
    std::fs::remove_file(dir.join(&file))?;
    Ok((elapsed, bytes, stats.messages))
}

/// Write the same payloads with a `BufWriter` to a file and sync it: seconds.
fn time_plain_write(dir: &Path, payloads: &[Vec<u8>]) -> anyhow::Result<f64> {
    let path = dir.join("plain-write.bin");
    let start = Instant::now();
    let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
    for p in payloads {
        w.write_all(p)?;
    }
    let f = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    f.sync_all()?;
    let elapsed = start.elapsed().as_secs_f64();
    std::fs::remove_file(&path)?;
    Ok(elapsed)
}

/// Compress every payload twice (as the recorder writes a camera frame: native, then the
/// Foxglove image of the same base64 text) with zstd alone, at the recorder's level and
/// workers, into a file, synced: seconds. What the recorder's compressor costs by itself.
fn time_zstd_alone(dir: &Path, payloads: &[Vec<u8>]) -> anyhow::Result<f64> {
    let path = dir.join("zstd-alone.zst");
    let start = Instant::now();
    let file = std::io::BufWriter::new(std::fs::File::create(&path)?);
    let mut z = zstd::stream::write::Encoder::new(file, crate::recording::ZSTD_LEVEL)?;
    z.multithread(crate::recording::zstd_workers())?;
    for p in payloads {
        z.write_all(p)?;
        z.write_all(p)?;
    }
    let f = z
        .finish()?
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    f.sync_all()?;
    let elapsed = start.elapsed().as_secs_f64();
    std::fs::remove_file(&path)?;
    Ok(elapsed)
}

fn heartbeat_payload(k: usize) -> anyhow::Result<Vec<u8>> {
    // A station name that brings the envelope to 200 bytes.
    let t = 1_800_000_000_000_000_000i64 + k as i64 * 1_000_000;
    let envelope = |station: String| {
        Envelope::new(
            k as u64,
            t,
            t,
            Heartbeat {
                station,
                kill: false,
                bulk_backoff: 0,
            },
        )
    };
    let bare = encode(&envelope(String::new()))?.len();
    Ok(encode(&envelope(
        "s".repeat(200usize.saturating_sub(bare)),
    ))?)
}

/// 200-byte messages (heartbeat envelopes on one native channel).
pub fn small_messages_row(dir: &Path, count: usize) -> anyhow::Result<Row> {
    let payloads = (0..count)
        .map(heartbeat_payload)
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mean_len = payloads.iter().map(Vec::len).sum::<usize>() as f64 / count as f64;
    let id = VesselId::simulated(0);
    let plain = time_plain_write(dir, &payloads)?;
    let (ours, bytes, written) = time_recorder(dir, count, |k| Observation::Heartbeat {
        id: id.clone(),
        payload: payloads[k].clone(),
    })?;
    Ok(Row {
        name: "recorder_200b_messages",
        figures: vec![
            ("messages_per_s", count as f64 / ours),
            ("payload_bytes_mean", mean_len),
            ("messages_written", written as f64),
            ("file_bytes_per_message", bytes as f64 / count as f64),
        ],
        baseline: "BufWriter<File> of the same payloads, synced",
        baseline_figures: vec![("messages_per_s", count as f64 / plain)],
        ratio: plain / ours,
    })
}

/// 100 kB payloads: camera frames of incompressible bytes, which the recorder also writes
/// again as `foxglove.CompressedImage`.
pub fn large_payloads_row(dir: &Path, count: usize) -> anyhow::Result<Row> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let payloads = (0..count)
        .map(|k| {
            // 75 000 bytes are 100 000 in base64.
            let jpeg: Vec<u8> = (0..75_000).map(|_| rng.random()).collect();
            let t = 1_800_000_000_000_000_000i64 + k as i64 * 1_000_000;
            Ok(encode(&Envelope::new(
                k as u64,
                t,
                t,
                CameraFrame {
                    camera: 0,
                    width_px: 640,
                    height_px: 360,
                    jpeg,
                },
            ))?)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let total: usize = payloads.iter().map(Vec::len).sum();
    let mb = total as f64 / 1e6;
    let id = VesselId::simulated(0);
    let plain = time_plain_write(dir, &payloads)?;
    let zstd_alone = time_zstd_alone(dir, &payloads)?;
    let (ours, bytes, _) = time_recorder(dir, count, |k| Observation::Telemetry {
        id: id.clone(),
        topic: Topic::Camera(0),
        payload: payloads[k].clone(),
    })?;
    Ok(Row {
        name: "recorder_100kb_payloads",
        figures: vec![
            ("payload_mb_per_s", mb / ours),
            ("payload_bytes_mean", total as f64 / count as f64),
            ("file_bytes_per_payload_byte", bytes as f64 / total as f64),
            // The same two copies through zstd alone: the compressor's own ceiling.
            ("zstd_alone_payload_mb_per_s", mb / zstd_alone),
            ("of_zstd_alone", zstd_alone / ours),
        ],
        baseline: "BufWriter<File> of the same payloads, synced",
        baseline_figures: vec![("payload_mb_per_s", mb / plain)],
        ratio: plain / ours,
    })
}

/// Run the rows.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("gs-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let wanted = |name: &str| args.only.as_deref().is_none_or(|p| name.starts_with(p));
    let result = (|| {
        if wanted("recorder_200b") {
            print_row(&small_messages_row(&dir, 200_000)?, args.json);
        }
        if wanted("recorder_100kb") {
            print_row(&large_payloads_row(&dir, 2_000)?, args.json);
        }
        // The fleet rows run on this (blocking) thread in the caller's runtime.
        let runtime = tokio::runtime::Handle::current();
        if wanted("downlink_per_vessel") {
            let row = runtime.block_on(fleet::downlink_row(args.seconds.max(10.0)))?;
            print_row(&row, args.json);
        }
        if wanted("station_50_vessels") || wanted("ws_fanout") {
            let vessel = match &args.vessel {
                Some(p) => p.clone(),
                None => std::env::current_exe()?.with_file_name("vessel"),
            };
            let (load, fanout) =
                runtime.block_on(fleet::station_rows(&vessel, 50, 20, args.seconds))?;
            print_row(&load, args.json);
            print_row(&fanout, args.json);
        }
        anyhow::Ok(())
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
