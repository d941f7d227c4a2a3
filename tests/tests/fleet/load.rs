//! Load: 50 simulated vessels at full telemetry rates, armed, and 20 WebSocket clients on the
//! station, for `LOAD_SECONDS` (60 by default; the figure is 600). Reported: the
//! station's memory (resident set) after warm-up and at the end, telemetry latency (each
//! vessel's p99 as the station measures it), frames per WebSocket client. Checked: the
//! station's memory stops growing, every vessel stays armed and unkilled (no heartbeat gap
//! reached 0.5 s), every client keeps receiving to the end.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use fleet_tests::{free_ports, wait_for};
use futures::StreamExt;

const TOKEN: &str = "load-operator-token";
const VESSELS: usize = 50;
const CLIENTS_DEFAULT: usize = 20;

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

#[tokio::test(flavor = "multi_thread")]
async fn fifty_vessels_and_twenty_dashboards_hold_steady() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let seconds: u64 = std::env::var("LOAD_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    let clients_n: usize = std::env::var("LOAD_CLIENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CLIENTS_DEFAULT);
    let gs_zenoh = free_ports(1)?;
    let vessel_base = free_ports(VESSELS as u16)?;
    let http = free_ports(1)?;
    let vessels = VESSELS.to_string();
    let (_fleet, station, api) = crate::fleet_and_station(
        &["--vessels", &vessels, "--seed", "8", "--vision", "off"],
        &[],
        vessel_base,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    let pid = station.pid().expect("station runs");
    wait_for(
        Duration::from_secs(60),
        "all 50 vessels reporting",
        || async {
            let fleet = api.fleet().await?;
            let n = fleet["vessels"]
                .as_array()?
                .iter()
                .filter(|v| v["health_age_s"].is_number() && v["state_age_s"].is_number())
                .count();
            (n == VESSELS).then_some(())
        },
    )
    .await?;
    // Armed straight away: fifty vessels starting as peers used to mesh with each other
    // (1,275 links) and stall the heartbeats for seconds (docs/reliability.md).
    for i in 1..=VESSELS {
        let (status, body) = api
            .post(&format!("/api/vessels/wamv-{i}/arm"), None, true)
            .await?;
        assert_eq!(status, 200, "arming wamv-{i}: {body}");
    }

    // Twenty dashboards on the WebSocket.
    let frames: Arc<Vec<AtomicU64>> = Arc::new((0..clients_n).map(|_| AtomicU64::new(0)).collect());
    let last_frame: Arc<Vec<AtomicU64>> =
        Arc::new((0..clients_n).map(|_| AtomicU64::new(0)).collect());
    let t0 = Instant::now();
    let mut clients = Vec::new();
    for c in 0..clients_n {
        let (mut ws, _) =
            tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{http}/ws")).await?;
        let (frames, last_frame) = (frames.clone(), last_frame.clone());
        clients.push(tokio::spawn(async move {
            while let Some(Ok(_)) = ws.next().await {
                frames[c].fetch_add(1, Ordering::Relaxed);
                last_frame[c].store(t0.elapsed().as_millis() as u64, Ordering::Relaxed);
            }
        }));
    }

    let warm_up = t0 + Duration::from_secs(seconds / 3);
    let mut lost = Vec::new();
    while Instant::now() < warm_up {
        tokio::time::sleep(Duration::from_secs(1)).await;
        let fleet = api.fleet().await.expect("the station answers under load");
        for v in fleet["vessels"].as_array().expect("vessels") {
            if (v["armed"] != true || v["killed"] != false) && !lost.contains(&v["id"]) {
                eprintln!("warming up, at {:.1} s: {v}", t0.elapsed().as_secs_f64());
                lost.push(v["id"].clone());
            }
        }
    }
    let rss_warm = rss_kib(pid).expect("station memory");
    let mut peak = rss_warm;
    let until = t0 + Duration::from_secs(seconds);
    while Instant::now() < until {
        tokio::time::sleep(Duration::from_secs(2)).await;
        peak = peak.max(rss_kib(pid).unwrap_or(0));
        let fleet = api.fleet().await.expect("the station answers under load");
        for v in fleet["vessels"].as_array().expect("vessels") {
            if (v["armed"] != true || v["killed"] != false) && !lost.contains(&v["id"]) {
                eprintln!("at {:.1} s: {v}", t0.elapsed().as_secs_f64());
                lost.push(v["id"].clone());
            }
        }
    }
    assert!(
        lost.is_empty(),
        "vessels that lost their heartbeat under load: {lost:?}"
    );
    let rss_end = rss_kib(pid).expect("station memory");
    let fleet = api.fleet().await.expect("fleet");
    let mut p99: Vec<f64> = fleet["vessels"]
        .as_array()
        .expect("vessels")
        .iter()
        .filter_map(|v| v["link"]["latency_p99_ms"].as_f64())
        .collect();
    p99.sort_by(f64::total_cmp);
    let elapsed_ms = t0.elapsed().as_millis() as u64;
    let counts: Vec<u64> = frames.iter().map(|f| f.load(Ordering::Relaxed)).collect();
    eprintln!(
        "load: {VESSELS} vessels, {clients_n} WebSocket clients, {seconds} s: station RSS {} MiB \
         after warm-up, {} MiB peak, {} MiB at the end; telemetry p99 latency per vessel: \
         median {:.1} ms, worst {:.1} ms; frames per client {}-{}",
        rss_warm / 1024,
        peak / 1024,
        rss_end / 1024,
        p99[p99.len() / 2],
        p99[p99.len() - 1],
        counts.iter().min().unwrap_or(&0),
        counts.iter().max().unwrap_or(&0),
    );
    assert_eq!(p99.len(), VESSELS);
    // Memory levels off: the last two thirds add at most a quarter (and 16 MiB of slack).
    assert!(
        rss_end <= rss_warm + rss_warm / 4 + 16 * 1024,
        "station memory grew from {rss_warm} to {rss_end} KiB"
    );
    for (c, last) in last_frame.iter().enumerate() {
        let last = last.load(Ordering::Relaxed);
        assert!(
            elapsed_ms - last < 3000,
            "client {c} stopped receiving {} ms before the end",
            elapsed_ms - last
        );
    }
    for c in clients {
        c.abort();
    }
    Ok(())
}
