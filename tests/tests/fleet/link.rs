//! A vessel and the station over the emulated `802.11g-edge` link (1 Mbit/s, 25 ms, jitter,
//! loss bursts): heartbeats keep it armed with no false kill, commands are acked, and the
//! station measures the link's latency; a TCP stream held for 2 s (what a lost
//! retransmission does) does not kill, because the heartbeats' UDP copies still arrive; when
//! the link is cut the vessel kills itself within 0.6 s, and the station shows it killed as
//! soon as the link returns.

use std::time::{Duration, Instant};

use fleet_tests::wait_for;
use shared::codec::decode;
use shared::messages::{Health, KillReason};

const TOKEN: &str = "link-test-token";

#[tokio::test(flavor = "multi_thread")]
async fn over_an_edge_link_heartbeats_hold_and_a_cut_kills_within_600_ms() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let crate::OverLink {
        emulator,
        observer: _observer,
        health,
        api,
        station: _station,
        fleet: _fleet,
    } = crate::OverLink::start("802.11g-edge", 9, 2, TOKEN, &std::env::temp_dir(), &[]).await?;
    let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
    assert_eq!(status, 200, "arm over the edge link: {body}");

    // 15 s on the edge link: armed throughout, never killed.
    let until = Instant::now() + Duration::from_secs(15);
    let mut reports = 0;
    while Instant::now() < until {
        let Ok(Ok(sample)) =
            tokio::time::timeout(Duration::from_secs(3), health.recv_async()).await
        else {
            panic!("no health from the vessel for 3 s");
        };
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        assert!(!h.killed, "a false kill on the edge link: {h:?}");
        reports += 1;
    }
    assert!(reports >= 10, "{reports} health reports in 15 s");
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["armed"], true, "{v}");
    let latency = v["link"]["latency_p50_ms"].as_f64().unwrap_or(0.0);
    assert!(latency >= 25.0, "the station sees the link's latency: {v}");
    let c = emulator.counters();
    assert!(c.up_bytes > 10_000 && c.down_bytes > 1_000, "{c:?}");
    // The heartbeats' best-effort copies and their repeats came over the UDP link: 10 Hz each
    // for 15 s (300), less losses.
    assert!(c.down_datagrams >= 200, "{c:?}");

    // Hold the TCP stream for 2 s, four times the heartbeat timeout: still armed.
    emulator.set_stream_stall(true);
    let stalled = Instant::now();
    let before = emulator.counters();
    let mut reports = 0;
    while stalled.elapsed() < Duration::from_secs(2) {
        let Ok(Ok(sample)) =
            tokio::time::timeout(Duration::from_secs(3), health.recv_async()).await
        else {
            panic!("no health from the vessel for 3 s");
        };
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        assert!(!h.killed, "killed while only TCP stalled: {h:?}");
        reports += 1;
    }
    emulator.set_stream_stall(false);
    let during = emulator.counters();
    eprintln!(
        "TCP held 2 s: {reports} health reports, never killed; {} heartbeat datagrams arrived meanwhile",
        during.down_datagrams - before.down_datagrams
    );
    assert!(
        during.down_datagrams - before.down_datagrams >= 10,
        "{during:?}"
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["armed"], true, "{v}");

    // Cut the link: the vessel's heartbeat stops arriving and it kills itself.
    while health.try_recv().ok().flatten().is_some() {}
    emulator.set_cut(true);
    let cut_at = Instant::now();
    let killed_after = loop {
        let Ok(Ok(sample)) =
            tokio::time::timeout(Duration::from_secs(3), health.recv_async()).await
        else {
            panic!("no kill within 3 s of the cut");
        };
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        if h.killed {
            assert_eq!(h.kill_reason, Some(KillReason::HeartbeatLost));
            break cut_at.elapsed();
        }
    };
    eprintln!(
        "killed {:.0} ms after the cut",
        killed_after.as_secs_f64() * 1e3
    );
    assert!(
        killed_after <= Duration::from_millis(600),
        "{killed_after:?}"
    );
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["killed"], false, "the station cannot know yet: {v}");

    // The link returns: the station shows the kill within a few seconds, latched.
    emulator.set_cut(false);
    let restored = Instant::now();
    wait_for(
        Duration::from_secs(5),
        "the kill shown at the station",
        || async {
            let v = api.vessel("wamv-1").await?;
            (v["killed"] == true).then_some(())
        },
    )
    .await?;
    eprintln!(
        "shown {:.0} ms after the link returned",
        restored.elapsed().as_secs_f64() * 1e3
    );
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["killed"], true, "the kill stays latched: {v}");
    assert_eq!(v["armed"], false, "{v}");
    Ok(())
}

/// The link throttled below a vessel's default telemetry: the station sees the queues grow,
/// tells the vessel (in its heartbeats) to back off, and the vessel stretches its thumbnail
/// and map periods, staying armed throughout; freed again, the level comes back down.
#[tokio::test(flavor = "multi_thread")]
async fn a_throttled_downlink_makes_the_vessel_back_off_its_bulk_telemetry() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let dir = std::env::temp_dir().join(format!("link-throttled-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let crate::OverLink {
        emulator,
        observer,
        health,
        api,
        station: _station,
        fleet: _fleet,
    } = crate::OverLink::start("802.11g-good", 5, 3, TOKEN, &dir, &[]).await?;
    // Thumbnails counted as the vessel sends them, on its own endpoint (not over the link).
    let thumbnails = observer
        .declare_subscriber("fleet/wamv-1/camera/*")
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let count = |sub: &zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >| {
        let mut n = 0;
        while let Ok(Some(_)) = sub.try_recv() {
            n += 1;
        }
        n
    };
    let per_s = |n: usize, since: Instant| n as f64 / since.elapsed().as_secs_f64();

    // Full rates on a good link: a thumbnail a second, no back-off.
    count(&thumbnails);
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(6)).await;
    let before = per_s(count(&thumbnails), t0);
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["bulk_backoff"], 0, "{v}");

    // Throttled to 150 kbit/s, below the ~180 of the default telemetry: the station raises
    // the level within seconds, and the vessel reports applying it.
    emulator.set_bandwidth(150.0);
    let throttled = Instant::now();
    let backed_off = wait_for(
        Duration::from_secs(30),
        "the vessel backing off",
        || async {
            let v = api.vessel("wamv-1").await?;
            let asked = v["bulk_backoff"].as_u64()?;
            let applied = v["bulk_backoff_applied"].as_u64()?;
            (asked >= 2 && applied >= 2).then_some(v)
        },
    )
    .await?;
    eprintln!(
        "throttled: level {} after {:.1} s, link {}",
        backed_off["bulk_backoff"],
        throttled.elapsed().as_secs_f64(),
        backed_off["link"]
    );
    count(&thumbnails);
    let t1 = Instant::now();
    tokio::time::sleep(Duration::from_secs(8)).await;
    let after = per_s(count(&thumbnails), t1);
    eprintln!("thumbnails: {before:.2}/s at full rate, {after:.2}/s backed off");
    // A thumbnail a second at most (none while no camera has a frame worth sending).
    assert!(before >= 0.4, "{before} thumbnails/s before");
    assert!(after <= before / 2.0, "{after} thumbnails/s backed off");

    // Freed: ten clean seconds per level down.
    emulator.set_bandwidth(20_000.0);
    let freed = Instant::now();
    let level = backed_off["bulk_backoff"].as_u64().unwrap_or(0);
    wait_for(Duration::from_secs(40), "the level coming down", || async {
        let v = api.vessel("wamv-1").await?;
        (v["bulk_backoff"].as_u64()? < level).then_some(())
    })
    .await?;
    eprintln!(
        "freed: a level down after {:.1} s",
        freed.elapsed().as_secs_f64()
    );

    // Heartbeats kept their priority: armed and never killed all along.
    let mut reports = 0;
    while let Ok(Some(sample)) = health.try_recv() {
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        assert!(!h.killed, "killed on a throttled link: {h:?}");
        reports += 1;
    }
    assert!(reports > 10, "{reports} health reports");
    let v = api.vessel("wamv-1").await.expect("row");
    assert_eq!(v["armed"], true, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
