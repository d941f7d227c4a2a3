//! The recorder as the station runs it: a writer thread per recording, fed through an
//! unbounded channel so neither the Zenoh callbacks nor the heartbeat loop ever wait on the
//! disk, and nothing the station saw is dropped on the way; the recordings directory, listed
//! with each file's size, span and message count read from its summary.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use serde::Serialize;
use shared::codec::wall_clock_ns;

use super::writer::{Observation, RecordingStats, SessionMeta, SessionWriter};

/// Why the recorder did not do what it was asked.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// A recording is running.
    #[error("already recording to {0}")]
    AlreadyRecording(String),
    /// No recording is running.
    #[error("not recording")]
    NotRecording,
    /// The file could not be made or written.
    #[error(transparent)]
    Io(#[from] anyhow::Error),
}

enum Input {
    Observe(i64, Observation),
    Stop,
}

#[derive(Debug)]
struct Active {
    file: PathBuf,
    started_ns: i64,
    tx: mpsc::Sender<Input>,
    written: Arc<AtomicU64>,
    thread: std::thread::JoinHandle<anyhow::Result<RecordingStats>>,
}

impl std::fmt::Debug for Input {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Input::Observe(t, _) => write!(f, "Observe({t})"),
            Input::Stop => f.write_str("Stop"),
        }
    }
}

/// The running recording, as the API reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStatus {
    /// Whether a recording runs.
    pub recording: bool,
    /// Its file name (in the recordings directory).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// When it started, ns since the Unix epoch.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started_ns: Option<i64>,
    /// Messages written so far.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<u64>,
}

/// One file in the recordings directory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingInfo {
    /// File name.
    pub file: String,
    /// Size on disk.
    pub bytes: u64,
    /// True when it has its summary (finished, or recovered); false while it is being written
    /// or if its writer died (see `ground-station recover`).
    pub complete: bool,
    /// Messages, from the summary.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<u64>,
    /// First message's log time, ns.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_ns: Option<i64>,
    /// Last message's log time minus the first's, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// The station's recorder.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    meta: SessionMeta,
    active: Mutex<Option<Active>>,
}

/// `{station}-{YYYYMMDD}T{HHMMSS}Z.mcap` for a recording started at `now_ns`, the station name
/// reduced to letters, digits, `-` and `_`.
pub fn file_name(station: &str, now_ns: i64) -> String {
    let t = vessel::robotx::CivilTime::from_unix_ns(now_ns, 0);
    let name: String = station
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
        .collect();
    let name = if name.is_empty() { "station" } else { &name };
    format!(
        "{name}-{:04}{:02}{:02}T{:02}{:02}{:02}Z.mcap",
        t.year, t.month, t.day, t.hour, t.minute, t.second
    )
}

/// Whether `name` is a plain file name of a recording (no path, `.mcap`), so that a name from
/// a request can never reach outside the recordings directory.
pub fn is_recording_name(name: &str) -> bool {
    name.ends_with(".mcap")
        && name.len() > ".mcap".len()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

impl Recorder {
    /// A recorder writing into `dir` (made on the first start), describing its sessions with
    /// `meta`.
    pub fn new(dir: PathBuf, meta: SessionMeta) -> Self {
        Self {
            dir,
            meta,
            active: Mutex::new(None),
        }
    }

    /// The recordings directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn active(&self) -> MutexGuard<'_, Option<Active>> {
        self.active.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Record what `observation` makes, received at `log_ns`, if a recording runs (the
    /// observation is not even built otherwise).
    pub fn observe(&self, log_ns: i64, observation: impl FnOnce() -> Observation) {
        if let Some(a) = self.active().as_ref() {
            // A send fails only when the writer thread died; its error surfaces on stop.
            let _ = a.tx.send(Input::Observe(log_ns, observation()));
        }
    }

    /// Start a new recording; its file name.
    pub fn start(&self) -> Result<String, RecorderError> {
        let mut active = self.active();
        if let Some(a) = active.as_ref() {
            return Err(RecorderError::AlreadyRecording(display_name(&a.file)));
        }
        std::fs::create_dir_all(&self.dir)
            .map_err(|e| anyhow::anyhow!("making {}: {e}", self.dir.display()))?;
        let now = wall_clock_ns();
        let base = file_name(&self.meta.station, now);
        let (file, out) = create_unique(&self.dir, &base)?;
        let writer = SessionWriter::new(std::io::BufWriter::new(out), &self.meta, now)?;
        let (tx, rx) = mpsc::channel();
        let written = Arc::new(AtomicU64::new(0));
        let counter = written.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_loop(writer, rx, counter))
            .map_err(|e| anyhow::anyhow!("starting the recorder thread: {e}"))?;
        let name = display_name(&file);
        tracing::info!("recording to {}", file.display());
        *active = Some(Active {
            file,
            started_ns: now,
            tx,
            written,
            thread,
        });
        Ok(name)
    }

    /// Stop the recording: everything observed before this call is written, then the summary.
    pub fn stop(&self) -> Result<(String, RecordingStats), RecorderError> {
        let a = self.active().take().ok_or(RecorderError::NotRecording)?;
        let _ = a.tx.send(Input::Stop);
        let stats = a
            .thread
            .join()
            .map_err(|_| anyhow::anyhow!("the recorder thread panicked"))??;
        tracing::info!(
            "recorded {} messages to {}",
            stats.messages,
            a.file.display()
        );
        Ok((display_name(&a.file), stats))
    }

    /// What runs now.
    pub fn status(&self) -> RecorderStatus {
        match self.active().as_ref() {
            Some(a) => RecorderStatus {
                recording: true,
                file: Some(display_name(&a.file)),
                started_ns: Some(a.started_ns),
                messages: Some(a.written.load(Ordering::Relaxed)),
            },
            None => RecorderStatus {
                recording: false,
                file: None,
                started_ns: None,
                messages: None,
            },
        }
    }

    /// Every recording in the directory, newest name last.
    pub fn list(&self) -> anyhow::Result<Vec<RecordingInfo>> {
        let entries = match std::fs::read_dir(&self.dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => anyhow::bail!("reading {}: {e}", self.dir.display()),
        };
        let mut out = Vec::new();
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if !is_recording_name(&name) {
                continue;
            }
            let path = entry.path();
            let bytes = entry.metadata().map(|m| m.len()).unwrap_or(0);
            let stats = super::summary_statistics(&path).ok().flatten();
            out.push(RecordingInfo {
                file: name,
                bytes,
                complete: stats.is_some(),
                messages: stats.as_ref().map(|s| s.message_count),
                start_ns: stats.as_ref().map(|s| s.message_start_time as i64),
                duration_s: stats
                    .as_ref()
                    .map(|s| s.message_end_time.saturating_sub(s.message_start_time) as f64 / 1e9),
            });
        }
        out.sort_by(|a, b| a.file.cmp(&b.file));
        Ok(out)
    }

    /// The path of recording `name`, if it is a recording's name and exists.
    pub fn path_of(&self, name: &str) -> Option<PathBuf> {
        if !is_recording_name(name) {
            return None;
        }
        let path = self.dir.join(name);
        path.is_file().then_some(path)
    }
}

impl Drop for Recorder {
    /// A station shutting down finishes its recording rather than leaving it to recovery.
    fn drop(&mut self) {
        if self.active().is_some()
            && let Err(e) = self.stop()
        {
            tracing::error!("finishing the recording: {e}");
        }
    }
}

fn display_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Create `dir/base`, or `dir/base-2.mcap`, ... if it exists: never overwrite a recording.
fn create_unique(dir: &Path, base: &str) -> anyhow::Result<(PathBuf, std::fs::File)> {
    let stem = base.trim_end_matches(".mcap");
    for k in 1..1000 {
        let name = if k == 1 {
            base.to_owned()
        } else {
            format!("{stem}-{k}.mcap")
        };
        let path = dir.join(&name);
        match std::fs::File::create_new(&path) {
            Ok(f) => return Ok((path, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => anyhow::bail!("creating {}: {e}", path.display()),
        }
    }
    anyhow::bail!("no free recording name for {base} in {}", dir.display())
}

fn write_loop(
    mut writer: SessionWriter<std::io::BufWriter<std::fs::File>>,
    rx: mpsc::Receiver<Input>,
    written: Arc<AtomicU64>,
) -> anyhow::Result<RecordingStats> {
    loop {
        // Wake in time to close a chunk that has waited its second.
        let wait = writer
            .flush_due_ns()
            .map(|due| Duration::from_nanos((due - wall_clock_ns()).max(0) as u64))
            .unwrap_or(Duration::from_secs(1));
        match rx.recv_timeout(wait) {
            Ok(Input::Observe(t, o)) => {
                writer.record(t, &o)?;
                written.store(writer.stats().messages, Ordering::Relaxed);
            }
            Ok(Input::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                writer.flush_if_due(wall_clock_ns())?;
            }
        }
    }
    let (stats, out) = writer.finish(wall_clock_ns())?;
    let file = out
        .into_inner()
        .map_err(|e| anyhow::anyhow!("flushing the recording: {e}"))?;
    file.sync_all()
        .map_err(|e| anyhow::anyhow!("syncing the recording: {e}"))?;
    Ok(stats)
}
