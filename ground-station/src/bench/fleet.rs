//! `ground-station bench` rows for a fleet on the link to shore:
//!
//! - `downlink_per_vessel`: what one simulated vessel at the default rates puts on the radio
//!   (TCP bytes and UDP datagrams through the link emulator at `802.11g-good`, Zenoh's framing
//!   included), against the payload bytes its publishers handed to Zenoh in the same run.
//!   Goal: at most 200 kbit/s, so that 50 vessels fit in half of a real 802.11g link.
//! - `station_50_vessels`: the ground-station process's CPU and memory while 50 simulated
//!   vessels (one `vessel sim` process, vision off) report at full rates, against a bare Zenoh
//!   subscriber to `fleet/**` receiving the same fleet's traffic in this process, just before.
//! - `ws_fanout_20_clients`: `state` latency from the vessel's put to 20 WebSocket clients of
//!   that station at once, against one client alone, the same fleet running.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use futures::StreamExt;
use shared::bus::ZenohArgs;
use shared::codec::wall_clock_ns;
use vessel::bench::Row;
use vessel::services::{FleetOptions, Warp, run_fleet};

use crate::link::{LinkEmulator, LinkProfile};
use crate::station::StationConfig;

/// The per-vessel downlink budget of ARCHITECTURE.md, kbit/s.
pub const DOWNLINK_BUDGET_KBIT_S: f64 = 200.0;

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The TCP and UDP endpoints of `port` on loopback.
fn endpoints(port: u16) -> Vec<String> {
    vec![
        format!("tcp/127.0.0.1:{port}"),
        format!("udp/127.0.0.1:{port}"),
    ]
}

/// CPU seconds (user + system) process `pid` has used, from `/proc/{pid}/stat`.
fn cpu_s(pid: &str) -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .with_context(|| format!("reading /proc/{pid}/stat"))?;
    // The command (field 2) may hold spaces: count from its closing parenthesis.
    let after = stat.rsplit_once(')').context("an odd /proc stat line")?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // fields[0] is field 3; utime and stime are fields 14 and 15, in USER_HZ (100) ticks.
    let ticks = |i: usize| -> anyhow::Result<f64> {
        Ok(fields.get(i).context("a short /proc stat line")?.parse()?)
    };
    Ok((ticks(11)? + ticks(12)?) / 100.0)
}

/// Resident memory of process `pid`, MiB.
fn rss_mib(pid: &str) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .context("no VmRSS")?;
    Ok(kib / 1024.0)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// One simulated vessel at the default rates for `seconds` through the `802.11g-good` link
/// emulator to a station: the radio's bytes against the payloads'.
pub async fn downlink_row(seconds: f64) -> anyhow::Result<Row> {
    let port = free_port()?;
    let station = crate::cli::start(
        &ZenohArgs::loopback(endpoints(port), vec![]),
        "127.0.0.1:0".parse()?,
        "bench".into(),
        StationConfig::default(),
    )
    .await?;
    let emulator = LinkEmulator::start(
        "127.0.0.1:0".parse()?,
        format!("127.0.0.1:{port}").parse()?,
        LinkProfile::named("802.11g-good")?,
        1,
    )
    .await?;
    let mut options = FleetOptions::new(1);
    options.warp = Warp::Factor(1.0);
    options.duration_s = Some(seconds);
    options.zenoh = ZenohArgs::loopback(
        vec!["tcp/127.0.0.1:0".into()],
        endpoints(emulator.local_addr().port()),
    );
    let before = emulator.counters();
    let started = Instant::now();
    let report = run_fleet(options, Arc::new(AtomicBool::new(false))).await?;
    let wall_s = started.elapsed().as_secs_f64();
    let after = emulator.counters();
    station.station.close().await;
    // Vessel to shore is the emulator's "up" direction.
    let wire_bytes =
        (after.up_bytes - before.up_bytes) + (after.up_datagram_bytes - before.up_datagram_bytes);
    let wire_kbit_s = wire_bytes as f64 * 8e-3 / wall_s;
    let payload_kbit_s = report.bytes as f64 * 8e-3 / report.sim_time_s;
    Ok(Row {
        name: "downlink_per_vessel",
        figures: vec![
            ("kbit_s", wire_kbit_s),
            ("budget_kbit_s", DOWNLINK_BUDGET_KBIT_S),
            ("seconds", wall_s),
        ],
        baseline: "payload_bytes_handed_to_zenoh",
        baseline_figures: vec![("kbit_s", payload_kbit_s)],
        ratio: payload_kbit_s / wire_kbit_s,
    })
}

/// Counts what a bare subscriber to `fleet/**` receives.
struct Tally {
    samples: AtomicU64,
}

/// A WebSocket client of the station at `http`: each `state` frame's latency from the vessel's
/// put, ms, into `out`, until `stop`.
async fn ws_client(
    http: std::net::SocketAddr,
    out: Arc<std::sync::Mutex<Vec<f64>>>,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let url = format!("ws://{http}/ws");
    let (mut ws, _) = tokio_tungstenite::connect_async(url.as_str())
        .await
        .with_context(|| format!("connecting to {url}"))?;
    while !stop.load(Ordering::Relaxed) {
        let Ok(Some(msg)) = tokio::time::timeout(Duration::from_secs(5), ws.next()).await else {
            bail!("no frame on {url} for 5 s");
        };
        let tokio_tungstenite::tungstenite::Message::Text(text) = msg? else {
            continue;
        };
        let now = wall_clock_ns();
        // Only `state` frames are parsed: cheap to find, and what the plots follow.
        if !text.contains("\"topic\":\"state\"") {
            continue;
        }
        let frame: serde_json::Value = serde_json::from_str(&text)?;
        if frame["type"] != "telemetry" || frame["topic"] != "state" {
            continue;
        }
        if let Some(sent) = frame["msg"]["sent_ns"].as_i64() {
            out.lock()
                .unwrap_or_else(|p| p.into_inner())
                .push((now - sent) as f64 / 1e6);
        }
    }
    Ok(())
}

/// `clients` WebSocket clients for `seconds`: every `state` latency they saw, sorted.
async fn fan_out(
    http: std::net::SocketAddr,
    clients: usize,
    seconds: f64,
) -> anyhow::Result<Vec<f64>> {
    let out = Arc::new(std::sync::Mutex::new(Vec::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let tasks: Vec<_> = (0..clients)
        .map(|_| tokio::spawn(ws_client(http, out.clone(), stop.clone())))
        .collect();
    // The first second fills the clients' views (snapshots): not counted.
    tokio::time::sleep(Duration::from_secs(1)).await;
    out.lock().unwrap_or_else(|p| p.into_inner()).clear();
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    stop.store(true, Ordering::Relaxed);
    for t in tasks {
        t.await??;
    }
    let mut v = std::mem::take(&mut *out.lock().unwrap_or_else(|p| p.into_inner()));
    v.sort_by(f64::total_cmp);
    Ok(v)
}

/// The two rows over one 50-vessel fleet: the station's CPU and memory against a bare
/// subscriber's CPU, then WebSocket fan-out to `clients` against one client.
pub async fn station_rows(
    vessel_binary: &Path,
    vessels: usize,
    clients: usize,
    seconds: f64,
) -> anyhow::Result<(Row, Row)> {
    if !vessel_binary.is_file() {
        bail!(
            "vessel binary not found at {} (build it with `cargo build --release -p vessel`, \
             or pass --vessel PATH)",
            vessel_binary.display()
        );
    }
    let port = free_port()?;
    let http_port = free_port()?;
    let me = std::process::id().to_string();

    // The baseline first: this process as a bare subscriber on the station's endpoints.
    let session =
        shared::bus::open(ZenohArgs::loopback(endpoints(port), vec![]).config(&[])?).await?;
    let tally = Arc::new(Tally {
        samples: AtomicU64::new(0),
    });
    let t = tally.clone();
    let subscriber = session
        .declare_subscriber("fleet/**")
        .callback(move |_| {
            t.samples.fetch_add(1, Ordering::Relaxed);
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut args = vec![
        "sim".to_owned(),
        "--vessels".into(),
        vessels.to_string(),
        "--vision".into(),
        "off".into(),
        "--listen".into(),
        "tcp/127.0.0.1:0".into(),
    ];
    for e in endpoints(port) {
        args.extend(["--connect".into(), e]);
    }
    let mut fleet = tokio::process::Command::new(vessel_binary)
        .args(&args)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", vessel_binary.display()))?;
    // Warm up until every vessel reports (about 15 samples a second each with vision off).
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let n0 = tally.samples.load(Ordering::Relaxed);
        tokio::time::sleep(Duration::from_secs(1)).await;
        let rate = tally.samples.load(Ordering::Relaxed) - n0;
        if rate as usize >= vessels * 10 {
            break;
        }
        if Instant::now() > deadline {
            bail!("the fleet never reached the bare subscriber ({rate} samples/s)");
        }
    }
    let (cpu0, n0, t0) = (
        cpu_s(&me)?,
        tally.samples.load(Ordering::Relaxed),
        Instant::now(),
    );
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let bare_cpu = (cpu_s(&me)? - cpu0) / t0.elapsed().as_secs_f64();
    let bare_rate =
        (tally.samples.load(Ordering::Relaxed) - n0) as f64 / t0.elapsed().as_secs_f64();
    drop(subscriber);
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;

    // Then the station, a process of its own on the same endpoints; the vessels reconnect.
    let exe = std::env::current_exe()?;
    let mut station_args = vec![
        "--http".to_owned(),
        format!("127.0.0.1:{http_port}"),
        "--operator-token".into(),
        "bench".into(),
    ];
    for e in endpoints(port) {
        station_args.extend(["--listen".into(), e]);
    }
    let mut station = tokio::process::Command::new(&exe)
        .args(&station_args)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", exe.display()))?;
    let pid = station
        .id()
        .context("the station exited at once")?
        .to_string();
    let fleet_url = format!("http://127.0.0.1:{http_port}/api/fleet");
    let http = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    let fresh = loop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        let fresh = match http.get(&fleet_url).send().await {
            Ok(r) => r
                .json::<serde_json::Value>()
                .await
                .ok()
                .and_then(|f| {
                    f["vessels"].as_array().map(|vs| {
                        vs.iter()
                            .filter(|v| v["state_age_s"].as_f64().is_some_and(|a| a < 1.0))
                            .count()
                    })
                })
                .unwrap_or(0),
            Err(_) => 0,
        };
        if fresh == vessels {
            break fresh;
        }
        if Instant::now() > deadline {
            bail!("the station heard {fresh} of {vessels} vessels");
        }
    };
    tokio::time::sleep(Duration::from_secs(3)).await;
    let (cpu0, t0) = (cpu_s(&pid)?, Instant::now());
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let station_cpu = (cpu_s(&pid)? - cpu0) / t0.elapsed().as_secs_f64();
    let station_rss = rss_mib(&pid)?;

    // Fan-out: one client, then `clients` at once.
    let http_addr: std::net::SocketAddr = format!("127.0.0.1:{http_port}").parse()?;
    let one = fan_out(http_addr, 1, seconds).await?;
    let many = fan_out(http_addr, clients, seconds).await?;
    let rss_after_clients = rss_mib(&pid)?;
    let _ = station.kill().await;
    let _ = fleet.kill().await;

    let load = Row {
        name: "station_50_vessels",
        figures: vec![
            ("vessels", fresh as f64),
            ("cpu_cores", station_cpu),
            ("rss_mib", station_rss),
            ("rss_mib_with_clients", rss_after_clients),
        ],
        baseline: "bare_zenoh_subscriber_fleet_all",
        baseline_figures: vec![("cpu_cores", bare_cpu), ("samples_per_s", bare_rate)],
        ratio: bare_cpu / station_cpu,
    };
    let (p50_1, p99_1) = (percentile(&one, 0.5), percentile(&one, 0.99));
    let (p50_n, p99_n) = (percentile(&many, 0.5), percentile(&many, 0.99));
    let fanout = Row {
        name: "ws_fanout_20_clients",
        figures: vec![
            ("clients", clients as f64),
            ("p50_ms", p50_n),
            ("p99_ms", p99_n),
            ("samples", many.len() as f64),
        ],
        baseline: "one_client",
        baseline_figures: vec![
            ("p50_ms", p50_1),
            ("p99_ms", p99_1),
            ("samples", one.len() as f64),
        ],
        ratio: p50_1 / p50_n,
    };
    Ok((load, fanout))
}
