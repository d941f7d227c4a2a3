//! Session recording: a session recorded through the API from a real station and simulated
//! fleet on loopback Zenoh, read back with chunk CRCs checked, every message checked against
//! its schema; and a writer that dies mid-session, recovered up to its last flushed chunk.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::{TOKEN, call, setup_with, teardown};
use ground_station::recording::reader::{RecordedMessage, check, read_all};
use ground_station::recording::{
    Observation, SessionMeta, SessionWriter, recover, summary_statistics,
};
use ground_station::station::StationConfig;
use ground_station::web::app;
use shared::codec::{Envelope, encode};
use shared::keys::VesselId;
use shared::messages::Heartbeat;
use tower::ServiceExt;

/// A fresh directory under the system's temporary directory, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!(
            "gs-{tag}-{}-{:x}",
            std::process::id(),
            rand::random::<u64>()
        ));
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The checks every recording must pass: each message valid against its channel's schema
/// (publish time = the message's stamp), and the vessels' own sequence numbers on each
/// telemetry channel without a gap. Messages per topic.
fn check_recording(messages: &[RecordedMessage]) -> BTreeMap<String, u64> {
    let mut per_topic = BTreeMap::new();
    let mut seqs: BTreeMap<&str, Vec<u32>> = BTreeMap::new();
    for m in messages {
        if let Err(why) = check(m) {
            panic!("{} ({}): {why}", m.topic, m.schema_name);
        }
        *per_topic.entry(m.topic.clone()).or_default() += 1;
        let telemetry = m.topic.starts_with("fleet/")
            && !m.topic.ends_with("/heartbeat")
            && !m.topic.contains("/cmd/");
        if telemetry {
            seqs.entry(&m.topic).or_default().push(m.sequence);
        }
    }
    for (topic, s) in seqs {
        let distinct: BTreeSet<u32> = s.iter().copied().collect();
        assert_eq!(distinct.len(), s.len(), "{topic}: a message recorded twice");
        let (first, last) = (s[0], *s.last().expect("one"));
        assert_eq!(
            s.len() as u32,
            last - first + 1,
            "{topic}: sequence {first}..={last} has gaps ({} messages)",
            s.len()
        );
    }
    per_topic
}

fn logged(messages: &[RecordedMessage]) -> Vec<String> {
    messages
        .iter()
        .filter(|m| m.schema_name == "foxglove.Log")
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
            format!(
                "{}: {}",
                v["name"].as_str().unwrap_or(""),
                v["message"].as_str().unwrap_or("")
            )
        })
        .collect()
}

async fn download(state: &ground_station::web::AppState, path: &str) -> (StatusCode, Vec<u8>) {
    let req = Request::builder()
        .uri(path)
        .body(Body::empty())
        .expect("request");
    let resp = app(state.clone()).oneshot(req).await.expect("infallible");
    let status = resp.status();
    let bytes = axum::body::to_bytes(resp.into_body(), 256 << 20)
        .await
        .expect("body");
    (status, bytes.to_vec())
}

/// Whether Python's `mcap` and `jsonschema` packages are there (`.ci/run` installs them).
fn python_checker() -> Option<PathBuf> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/scripts/check_recording.py");
    let ok = std::process::Command::new("python3")
        .args(["-c", "import mcap, jsonschema"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(script)
    } else if std::env::var_os("CI").is_some() {
        panic!("python3 with mcap and jsonschema is missing under CI: .ci/run must install them");
    } else {
        eprintln!(
            "\n*** SKIPPING the independent check of the recording: python3 with the `mcap` and \
             `jsonschema` packages is missing (pip install -r tests/scripts/requirements.txt; \
             .ci/run does) ***\n"
        );
        None
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_session_recorded_through_the_api_reads_back_whole() {
    let dir = TempDir::new("rec");
    let config = StationConfig {
        recordings_dir: dir.0.clone(),
        world: Some("built-in test world".into()),
        ..StationConfig::default()
    };
    let s = setup_with(config, 2).await;
    let st = &s.state;

    // Starting and stopping need the operator.
    let (status, _) = call(st, "POST", "/api/recording/start", None, None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let (status, _) = call(st, "POST", "/api/recording/stop", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::CONFLICT, "stop with nothing recording");
    let (status, started) = call(st, "POST", "/api/recording/start", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK, "{started}");
    let file = started["file"].as_str().expect("a file name").to_owned();
    let (status, again) = call(st, "POST", "/api/recording/start", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::CONFLICT, "{again}");
    let (_, running) = call(st, "GET", "/api/recording", None, None).await;
    assert_eq!(running["recording"], true, "{running}");
    assert_eq!(running["file"], file.as_str());

    // Commands and their answers, and an e-stop, during the recording.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (status, body) = call(st, "POST", "/api/vessels/wamv-1/arm", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (status, body) = call(st, "POST", "/api/vessels/wamv-2/estop", None, None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // Long enough for the simulator's world (every 5 s) to go out once.
    tokio::time::sleep(Duration::from_millis(4500)).await;

    let (status, stopped) = call(st, "POST", "/api/recording/stop", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK, "{stopped}");
    assert_eq!(stopped["file"], file.as_str());
    let total = stopped["messages"].as_u64().expect("a count");
    let (_, idle) = call(st, "GET", "/api/recording", None, None).await;
    assert_eq!(idle["recording"], false, "{idle}");

    // Listed with its summary's figures, and downloadable byte for byte.
    let (_, list) = call(st, "GET", "/api/recordings", None, None).await;
    let entry = list["recordings"]
        .as_array()
        .and_then(|l| l.iter().find(|r| r["file"] == file.as_str()))
        .unwrap_or_else(|| panic!("{file} not listed: {list}"))
        .clone();
    assert_eq!(entry["complete"], true, "{entry}");
    assert_eq!(entry["messages"].as_u64(), Some(total), "{entry}");
    let duration = entry["duration_s"].as_f64().expect("a duration");
    assert!((5.0..30.0).contains(&duration), "{entry}");
    let on_disk = std::fs::read(dir.0.join(&file)).expect("the file");
    assert_eq!(entry["bytes"].as_u64(), Some(on_disk.len() as u64));
    let (status, downloaded) = download(st, &format!("/api/recordings/{file}")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(downloaded == on_disk, "the download differs from the file");
    for bad in [
        "/api/recordings/..%2Fsecret.mcap",
        "/api/recordings/nothing.mcap",
        "/api/recordings/x.txt",
    ] {
        let (status, _) = download(st, bad).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{bad}");
    }
    teardown(s).await;

    // Read back with CRCs on: every message valid, no telemetry lost between first and last.
    let messages = read_all(&on_disk).expect("reads");
    assert_eq!(messages.len() as u64, total);
    let per_topic = check_recording(&messages);
    for topic in [
        "fleet/wamv-1/state",
        "fleet/wamv-1/health",
        "fleet/wamv-1/mission",
        "fleet/wamv-2/state",
        "fleet/wamv-1/heartbeat",
        "fleet/wamv-1/cmd/arm",
        "fleet/wamv-1/cmd/arm/reply",
        "fleet/wamv-2/cmd/estop",
        "fleet/wamv-1/world",
        "/wamv-1/scene",
        "/wamv-1/location",
        "/wamv-2/location",
        "/tf",
        "/log",
    ] {
        assert!(per_topic.contains_key(topic), "no {topic} in {per_topic:?}");
    }
    // One LocationFix per state; ~10 Hz of state and of heartbeats over the span.
    assert_eq!(
        per_topic["/wamv-1/location"],
        per_topic["fleet/wamv-1/state"]
    );
    let states = per_topic["fleet/wamv-1/state"] as f64;
    assert!(
        states > 7.0 * (duration - 1.0),
        "{states} states in {duration} s"
    );
    let beats = per_topic["fleet/wamv-1/heartbeat"] as f64;
    assert!(
        beats > 7.0 * (duration - 1.0),
        "{beats} heartbeats in {duration} s"
    );
    let log = logged(&messages);
    for line in [
        "shore: recording started",
        "wamv-1: arm command acked",
        "wamv-1: armed",
        "wamv-2: estop command acked",
        "wamv-2: killed (e-stop)",
        "shore: recording stopped",
    ] {
        assert!(log.iter().any(|l| l == line), "no {line:?} in {log:#?}");
    }
    // Log times never run backwards within a channel... and the summary indexes the chunks.
    let summary = mcap::Summary::read(&on_disk)
        .expect("summary")
        .expect("present");
    assert!(!summary.chunk_indexes.is_empty());
    assert_eq!(summary.stats.as_ref().map(|s| s.message_count), Some(total));
    let names: Vec<String> = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&on_disk, i).expect("metadata").name)
        .collect();
    for name in ["session", "vessel/wamv-1", "vessel/wamv-2", "world/wamv-1"] {
        assert!(
            names.iter().any(|n| n == name),
            "no metadata {name}: {names:?}"
        );
    }
    let session = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&on_disk, i).expect("metadata"))
        .find(|m| m.name == "session")
        .expect("session metadata");
    assert_eq!(session.metadata["world"], "built-in test world");

    replay_reproduces_the_recorded_states(&on_disk, &file, &messages).await;
    a_seek_from_a_keyframe_equals_a_refeed_from_the_start(&on_disk);

    // The independent reader: Python's mcap with CRCs, jsonschema against each channel's schema.
    if let Some(script) = python_checker() {
        let path = dir.0.join(&file);
        let out = std::process::Command::new("python3")
            .arg(&script)
            .arg(&path)
            .output()
            .expect("python3 runs");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let counted: serde_json::Value = serde_json::from_str(&stdout).expect("a JSON report");
        for (topic, n) in &per_topic {
            assert_eq!(
                counted["per_topic"][topic].as_u64(),
                Some(*n),
                "{topic}: {counted}"
            );
        }
        assert_eq!(counted["messages"].as_u64(), Some(total));
    }
}

/// The recorded state of `vessel` at `t_ns`: its last state message logged by then.
fn recorded_state_at(
    messages: &[RecordedMessage],
    vessel: &str,
    t_ns: i64,
) -> Option<shared::messages::VesselState> {
    let topic = format!("fleet/{vessel}/state");
    messages
        .iter()
        .filter(|m| m.topic == topic && m.log_ns <= t_ns)
        .max_by_key(|m| m.log_ns)
        .and_then(|m| shared::codec::decode::<shared::messages::VesselState>(&m.data).ok())
        .map(|e| e.body)
}

/// Replay the file: seek forwards and backwards, and at each time the fleet view is the
/// recorded one; commands and recording are refused.
async fn replay_reproduces_the_recorded_states(
    bytes: &[u8],
    file: &str,
    messages: &[RecordedMessage],
) {
    use ground_station::station::{ReplayRequest, Station};
    let station =
        Station::replay(bytes, file.to_owned(), StationConfig::default()).expect("replays");
    let state = ground_station::web::AppState {
        station: station.clone(),
        operator_token: TOKEN.into(),
    };
    let (status, replay) = call(&state, "GET", "/api/replay", None, None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(replay["file"], file);
    assert_eq!(replay["playing"], false, "a replay starts paused");
    let start = replay["start_ns"].as_i64().expect("start");
    let end = replay["end_ns"].as_i64().expect("end");
    let span = end - start;
    for frac in [0.3, 0.9, 0.5, 0.05, 1.0] {
        let t = start + (span as f64 * frac) as i64;
        let body = serde_json::json!({ "seek_ns": t }).to_string();
        let (status, r) = call(&state, "POST", "/api/replay", None, Some(&body)).await;
        assert_eq!(status, StatusCode::OK, "{r}");
        assert_eq!(r["t_ns"].as_i64(), Some(t));
        let (_, fleet) = call(&state, "GET", "/api/fleet", None, None).await;
        assert_eq!(fleet["now_ns"].as_i64(), Some(t), "{fleet}");
        assert_eq!(fleet["replay"]["t_ns"].as_i64(), Some(t));
        for vessel in ["wamv-1", "wamv-2"] {
            let Some(want) = recorded_state_at(messages, vessel, t) else {
                continue;
            };
            let row = fleet["vessels"]
                .as_array()
                .and_then(|v| v.iter().find(|v| v["id"] == vessel))
                .unwrap_or_else(|| panic!("{vessel} missing at {frac}: {fleet}"));
            assert_eq!(
                row["lat_deg"].as_f64(),
                Some(want.position.lat_deg),
                "{vessel} at {frac}"
            );
            assert_eq!(
                row["lon_deg"].as_f64(),
                Some(want.position.lon_deg),
                "{vessel} at {frac}"
            );
            assert_eq!(
                row["yaw_rad"].as_f64(),
                Some(want.yaw_rad),
                "{vessel} at {frac}"
            );
            assert_eq!(row["alive"], true, "{vessel}");
        }
    }
    // At the end wamv-2 is killed by the station's e-stop, as recorded.
    let (_, fleet) = call(&state, "GET", "/api/fleet", None, None).await;
    let w2 = fleet["vessels"]
        .as_array()
        .and_then(|v| v.iter().find(|v| v["id"] == "wamv-2"))
        .expect("wamv-2")
        .clone();
    assert_eq!(w2["killed"], true, "{w2}");
    assert_eq!(
        w2["estop_requested"], true,
        "from the recorded heartbeats: {w2}"
    );
    // Bad requests change nothing.
    for bad in [
        r#"{"speed": 50}"#,
        r#"{"speed": 0.01}"#,
        r#"{"seek_ns": 5}"#,
        r#"{"speed": "fast"}"#,
        r#"{"rewind": true}"#,
        r#"not json"#,
    ] {
        let (status, body) = call(&state, "POST", "/api/replay", None, Some(bad)).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad}: {body}");
    }
    let (_, after) = call(&state, "GET", "/api/replay", None, None).await;
    assert_eq!(after["t_ns"].as_i64(), Some(end));
    assert_eq!(after["speed"].as_f64(), Some(1.0));
    // Playing at 20x moves the clock; nothing can be commanded or recorded.
    let play = ReplayRequest {
        play: Some(true),
        seek_ns: Some(start),
        speed: Some(20.0),
    };
    station
        .control_replay(&play)
        .expect("replaying")
        .expect("valid");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (_, playing) = call(&state, "GET", "/api/replay", None, None).await;
    let moved = playing["t_ns"].as_i64().expect("t") - start;
    assert!(moved >= 2_000_000_000, "{moved} ns in 0.2 s at 20x");
    for (path, token) in [
        ("/api/vessels/wamv-1/arm", Some(TOKEN)),
        ("/api/vessels/wamv-1/estop", None),
        ("/api/estop", None),
        ("/api/recording/start", Some(TOKEN)),
    ] {
        let (status, body) = call(&state, "POST", path, token, None).await;
        assert_eq!(status, StatusCode::CONFLICT, "{path}: {body}");
    }
}

/// Everything of a registry the dashboard can see at a time, version counters aside: the fleet
/// rows (as JSON), every last message as received (vessel, topic, payload, receive time), and
/// the rebuilt maps' cells.
type RegistryView = (
    String,
    Vec<(String, String, String, i64)>,
    Vec<Option<Vec<i8>>>,
);

/// The [`RegistryView`] of `reg` at `t_ns`.
fn registry_view(reg: &ground_station::registry::FleetRegistry, t_ns: i64) -> RegistryView {
    let rows = serde_json::to_string(&reg.summaries(t_ns)).expect("rows");
    let mut raw = Vec::new();
    let mut maps = Vec::new();
    for id in reg.ids() {
        let r = reg.get(id).expect("listed");
        for (topic, e) in &r.topics {
            raw.push((
                id.to_string(),
                topic.clone(),
                e.raw.to_string(),
                e.received_ns,
            ));
        }
        maps.push(r.map.as_ref().map(|m| m.cells.clone()));
    }
    (rows, raw, maps)
}

/// Seeks that restart from a keyframe (one every 20 messages here, under a budget that forces
/// thinning) leave the registry exactly as feeding it from the start does, at many times in
/// both directions; versions only go up.
fn a_seek_from_a_keyframe_equals_a_refeed_from_the_start(bytes: &[u8]) {
    use ground_station::registry::FleetRegistry;
    use ground_station::replay::Timeline;
    let fresh = Timeline::load(bytes).expect("loads");
    let (start, end) = fresh.span();
    assert!(fresh.len() > 200, "{} messages", fresh.len());
    // A budget of six copies of the whole session's registry (the largest one) cannot hold a
    // keyframe every 20 messages.
    let mut whole = FleetRegistry::new(None);
    fresh.clone().advance(end, &mut whole);
    let budget = 6 * whole.snapshot_bytes();
    let mut keyed = fresh.clone().with_keyframes(20, budget);
    let mut reg = FleetRegistry::new(None);
    keyed.advance(end, &mut reg);
    let (held, every, _) = keyed.keyframes();
    assert!(held >= 2, "{held} keyframes");
    assert!(every > 20, "the budget thinned them: one every {every}");
    let mut rng_state = 12345u64;
    let mut last_version = reg.version();
    for k in 0..40 {
        rng_state = rng_state.wrapping_mul(6364136223846793005).wrapping_add(1);
        let frac = (rng_state >> 11) as f64 / (1u64 << 53) as f64;
        let t = if k == 0 {
            start
        } else {
            start + ((end - start) as f64 * frac) as i64
        };
        keyed.advance(t, &mut reg);
        assert!(reg.version() >= last_version, "versions never go back");
        last_version = reg.version();
        let mut truth_reg = FleetRegistry::new(None);
        fresh.clone().advance(t, &mut truth_reg);
        assert_eq!(
            registry_view(&reg, t),
            registry_view(&truth_reg, t),
            "seek {k} to {:.3} of the recording",
            (t - start) as f64 / (end - start) as f64
        );
    }
}

/// An in-memory file both the writer and the test can see, as a crash would leave it.
#[derive(Clone, Default)]
struct SharedFile(Arc<Mutex<Cursor<Vec<u8>>>>);

impl SharedFile {
    fn bytes(&self) -> Vec<u8> {
        self.0.lock().expect("lock").get_ref().clone()
    }
}

impl Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("lock").write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for SharedFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0.lock().expect("lock").seek(pos)
    }
}

#[test]
fn a_writer_that_dies_leaves_every_flushed_chunk_recoverable() {
    let dir = TempDir::new("recover");
    let file = SharedFile::default();
    let meta = SessionMeta {
        station: "shore".into(),
        world: None,
    };
    let t0 = 1_800_000_000_000_000_000_i64;
    let mut w = SessionWriter::new(file.clone(), &meta, t0).expect("writer");
    let id = VesselId::simulated(0);
    let mut flushed = 0;
    // 3.45 s of heartbeats at 10 Hz: chunks close at each second.
    for k in 0..35 {
        let t = t0 + k * 100_000_000;
        let payload = encode(&Envelope::new(
            k as u64,
            t,
            t,
            Heartbeat {
                station: "shore".into(),
                kill: false,
                bulk_backoff: 0,
            },
        ))
        .expect("encodes");
        w.record(
            t,
            &Observation::Heartbeat {
                id: id.clone(),
                payload,
            },
        )
        .expect("records");
        if w.flush_due_ns().is_none() {
            flushed = w.stats().messages;
        }
    }
    assert!(flushed >= 30, "{flushed} messages flushed by 3.4 s");
    assert!(w.stats().messages > flushed, "the last chunk is still open");

    // The process dies here: the file is what reached it, with no summary.
    let crashed = dir.0.join("crashed.mcap");
    std::fs::write(&crashed, file.bytes()).expect("write");
    assert!(summary_statistics(&crashed).expect("reads").is_none());
    assert!(
        read_all(&file.bytes()).is_err(),
        "a strict reader refuses it"
    );

    let out = dir.0.join("recovered.mcap");
    let found = recover(&crashed, &out).expect("recovers");
    assert_eq!(found.messages, flushed, "{found:?}");
    assert_eq!(found.metadata, 1, "the session metadata");
    let stats = summary_statistics(&out).expect("reads").expect("complete");
    assert_eq!(stats.message_count, flushed);
    let messages = read_all(&std::fs::read(&out).expect("read")).expect("reads strictly");
    assert_eq!(messages.len() as u64, flushed);
    for m in &messages {
        check(m).expect("valid");
    }
    assert_eq!(
        messages[0].topic, "/log",
        "the recording-started line first"
    );
    // Heartbeats in order, none lost before the cut.
    let seqs: Vec<u32> = messages
        .iter()
        .filter(|m| m.topic == "fleet/wamv-1/heartbeat")
        .map(|m| m.sequence)
        .collect();
    assert_eq!(seqs, (0..seqs.len() as u32).collect::<Vec<_>>());

    // A complete file recovers to itself (same messages), and recover never overwrites.
    let (stats, _) = w.finish(t0 + 4_000_000_000).expect("finishes");
    let whole = dir.0.join("whole.mcap");
    std::fs::write(&whole, file.bytes()).expect("write");
    let again = dir.0.join("again.mcap");
    let found = recover(&whole, &again).expect("recovers");
    assert_eq!(found.messages, stats.messages);
    assert_eq!(found.stopped, None);
    assert!(recover(&whole, &again).is_err(), "the output exists");
    let a = read_all(&std::fs::read(&whole).expect("read")).expect("reads");
    let b = read_all(&std::fs::read(&again).expect("read")).expect("reads");
    assert_eq!(a, b);
}
