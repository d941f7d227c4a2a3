//! A ground station recording with `--record` is killed with SIGKILL mid-session: the file it
//! leaves has no summary, and `ground-station recover` rewrites everything up to its last
//! flushed chunk (at most about a second before the kill) into a complete, valid recording.

use std::time::Duration;

use fleet_tests::{free_ports, wait_for};
use ground_station::recording::reader::{check, read_all};
use ground_station::recording::summary_statistics;
use shared::codec::wall_clock_ns;

const TOKEN: &str = "recording-test-token";

#[tokio::test(flavor = "multi_thread")]
async fn a_station_killed_mid_recording_leaves_a_recoverable_file() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let dir = std::env::temp_dir().join(format!("gs-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let dir_arg = dir.display().to_string();

    let gs_zenoh = free_ports(1)?;
    let vessel_zenoh = free_ports(1)?;
    let http = free_ports(1)?;
    let (_fleet, mut station, api) = crate::fleet_and_station(
        &["--vessels", "1", "--seed", "2"],
        &["--record", &dir_arg],
        vessel_zenoh,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    wait_for(
        Duration::from_secs(30),
        "wamv-1 reporting health",
        || async {
            let fleet = api.fleet().await?;
            let known = fleet["vessels"]
                .as_array()?
                .iter()
                .any(|v| v["id"] == "wamv-1" && v["health_age_s"].is_number());
            known.then_some(())
        },
    )
    .await?;
    let (status, running) = api.get("/api/recording").await.unwrap_or_default();
    assert_eq!(status, 200);
    assert_eq!(
        running["recording"], true,
        "--record starts at launch: {running}"
    );
    tokio::time::sleep(Duration::from_secs(4)).await;

    let killed_ns = wall_clock_ns();
    station.kill().await?;

    let files: Vec<_> = std::fs::read_dir(&dir)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let crashed = &files[0];
    assert!(
        summary_statistics(crashed)?.is_none(),
        "a killed writer wrote no summary"
    );

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fleet-ground-station"))
        .arg("recover")
        .arg(crashed)
        .output()?;
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let recovered = crashed.with_file_name(
        crashed
            .file_name()
            .and_then(|n| n.to_str())
            .map(|n| n.replace(".mcap", ".recovered.mcap"))
            .unwrap_or_default(),
    );
    let stats = summary_statistics(&recovered)?.expect("the recovered file is complete");
    let messages = read_all(&std::fs::read(&recovered)?)?;
    assert_eq!(messages.len() as u64, stats.message_count);
    for m in &messages {
        if let Err(why) = check(m) {
            panic!("{}: {why}", m.topic);
        }
    }
    // Chunks close every second: what is lost is the last second or so before the kill (two
    // allowed here, on a loaded machine).
    let last = messages.iter().map(|m| m.log_ns).max().unwrap_or(0);
    let lost_s = (killed_ns - last) as f64 / 1e9;
    eprintln!(
        "recovered {} messages; the last {lost_s:.2} s before the kill lost",
        messages.len()
    );
    assert!(lost_s < 2.0, "{lost_s} s lost: {said}");
    let states: Vec<u32> = messages
        .iter()
        .filter(|m| m.topic == "fleet/wamv-1/state")
        .map(|m| m.sequence)
        .collect();
    assert!(states.len() > 20, "{} states", states.len());
    assert!(
        states.windows(2).all(|w| w[1] == w[0] + 1),
        "states recorded in order without a gap"
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
