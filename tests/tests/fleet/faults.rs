//! Faults with real processes: the ground station killed and restarted mid-mission, a vessel
//! process killed and restarted, and link outages of 1, 5 and 30 s through the link
//! emulator. For each: the vessels kill within 0.6 s of losing the shore, report zero thrust
//! for as long as they are killed (heard from an observer on the vessels' own endpoints, not
//! over the faulty path), stay killed when the shore comes back, and run again only once the
//! operator re-arms.

use std::time::{Duration, Instant};

use fleet_tests::{free_ports, observer_config, wait_for};
use serde_json::json;
use shared::codec::decode;
use shared::keys::{self, ParsedKey};
use shared::messages::{Health, KillReason};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

const TOKEN: &str = "faults-operator-token";

type HealthSub = Subscriber<FifoChannelHandler<Sample>>;

fn thrust_zero(h: &Health) -> bool {
    h.thrusters
        .iter()
        .all(|t| t.force_n == 0.0 && t.propeller_radps == 0.0)
}

/// Wait until every vessel in `ids` reports itself killed for heartbeat loss with zero
/// thrust: the time each took from `since`.
async fn kills(
    health: &HealthSub,
    ids: &[&str],
    since: Instant,
    limit: Duration,
) -> anyhow::Result<Vec<Duration>> {
    let mut out: Vec<Option<Duration>> = vec![None; ids.len()];
    while out.iter().any(Option::is_none) {
        let left = limit.saturating_sub(since.elapsed());
        let Ok(sample) = tokio::time::timeout(left, health.recv_async()).await else {
            anyhow::bail!("not every vessel killed within {limit:?}: {out:?}");
        };
        let sample = sample.map_err(|e| anyhow::anyhow!("{e}"))?;
        let Some(ParsedKey::Telemetry(id, _)) = keys::parse(sample.key_expr().as_str()) else {
            continue;
        };
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        if let Some(i) = ids.iter().position(|x| *x == id.as_str())
            && h.killed
            && out[i].is_none()
        {
            anyhow::ensure!(
                h.kill_reason == Some(KillReason::HeartbeatLost),
                "{id}: {h:?}"
            );
            anyhow::ensure!(thrust_zero(&h), "{id} killed with thrust: {h:?}");
            out[i] = Some(since.elapsed());
        }
    }
    Ok(out.into_iter().flatten().collect())
}

/// For `span`, every health heard must be killed with zero thrust: the count heard.
async fn stays_killed(health: &HealthSub, span: Duration) -> anyhow::Result<usize> {
    let until = Instant::now() + span;
    let mut heard = 0;
    while Instant::now() < until {
        let left = until.saturating_duration_since(Instant::now());
        let Ok(sample) = tokio::time::timeout(left, health.recv_async()).await else {
            break;
        };
        let sample = sample.map_err(|e| anyhow::anyhow!("{e}"))?;
        let h = decode::<Health>(&sample.payload().to_bytes())?.body;
        anyhow::ensure!(
            h.killed && !h.armed && thrust_zero(&h),
            "{}: moving or re-armed while killed: {h:?}",
            sample.key_expr()
        );
        heard += 1;
    }
    Ok(heard)
}

/// Wait up to 20 s until `n` vessels in `/api/fleet` satisfy `pred`.
async fn all_vessels(
    api: &fleet_tests::Api,
    n: usize,
    what: &str,
    pred: impl Fn(&serde_json::Value) -> bool,
) -> anyhow::Result<()> {
    wait_for(Duration::from_secs(20), what, || async {
        let fleet = api.fleet().await?;
        let count = fleet["vessels"]
            .as_array()?
            .iter()
            .filter(|v| pred(v))
            .count();
        (count == n).then_some(())
    })
    .await
}

async fn arm_when_possible(
    api: &fleet_tests::Api,
    id: &str,
    limit: Duration,
) -> anyhow::Result<()> {
    wait_for(limit, &format!("{id} armed by the operator"), || async {
        let (status, _) = api
            .post(&format!("/api/vessels/{id}/arm"), None, true)
            .await
            .ok()?;
        (status == 200).then_some(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread")]
async fn a_station_restarted_mid_mission_leaves_vessels_killed_until_re_armed_then_they_resume()
-> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let gs_zenoh = free_ports(1)?;
    let vessel_base = free_ports(2)?;
    let http = free_ports(1)?;
    let dir = std::env::temp_dir().join(format!("faults-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let config = dir.join("vessel.toml");
    std::fs::write(
        &config,
        "[safety]\nheartbeat_timeout_s = 0.5\nafter_kill = \"resume\"\n[rates]\nhealth_hz = 5.0\n",
    )?;
    let config_arg = config.to_string_lossy().into_owned();
    let (_fleet, mut gs, api) = crate::fleet_and_station(
        &["--vessels", "2", "--seed", "4", "--config", &config_arg],
        &[],
        vessel_base,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    let endpoints: Vec<String> = (0..2)
        .map(|i| format!("tcp/127.0.0.1:{}", vessel_base + i))
        .collect();
    let observer = zenoh::open(observer_config(&endpoints)?)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let health = observer
        .declare_subscriber("fleet/*/health")
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let ids = ["wamv-1", "wamv-2"];
    for id in ids {
        wait_for(
            Duration::from_secs(30),
            &format!("{id} estimating"),
            || async {
                let v = api.vessel(id).await?;
                (v["state_source"] == "estimate" && v["north_m"].is_number()).then_some(())
            },
        )
        .await?;
        arm_when_possible(&api, id, Duration::from_secs(5)).await?;
        let v = api.vessel(id).await.expect("row");
        let (n, e) = (
            v["north_m"].as_f64().unwrap_or(0.0),
            v["east_m"].as_f64().unwrap_or(0.0),
        );
        let go = json!({"type": "waypoints", "waypoints": [{"north_m": n + 25.0, "east_m": e}]});
        let (status, body) = api
            .post(&format!("/api/vessels/{id}/mission"), Some(go), true)
            .await?;
        assert_eq!(status, 200, "{id}: {body}");
    }
    all_vessels(&api, 2, "both vessels under way", |v| {
        v["speed_mps"].as_f64().unwrap_or(0.0) > 0.3 && v["mission"] == "waypoints"
    })
    .await?;

    // The station dies mid-mission.
    while health.try_recv().ok().flatten().is_some() {}
    gs.kill().await?;
    let died = Instant::now();
    let times = kills(&health, &ids, died, Duration::from_secs(3)).await?;
    for (id, t) in ids.iter().zip(&times) {
        eprintln!(
            "{id}: killed {:.0} ms after the station died",
            t.as_secs_f64() * 1e3
        );
        assert!(*t <= Duration::from_millis(600), "{id}: {t:?}");
    }
    let heard = stays_killed(&health, Duration::from_secs(3)).await?;
    assert!(
        heard >= 10,
        "{heard} health reports while the station was down"
    );

    // It comes back: the vessels are shown, killed and latched, heartbeats or not.
    let _gs = crate::spawn_station(gs_zenoh, http, TOKEN, &[])?;
    for id in ids {
        wait_for(
            Duration::from_secs(30),
            &format!("{id} back at the station"),
            || async {
                let v = api.vessel(id).await?;
                (v["health_age_s"].is_number() && v["killed"] == true).then_some(())
            },
        )
        .await?;
    }
    stays_killed(&health, Duration::from_secs(2)).await?;
    for id in ids {
        let v = api.vessel(id).await.expect("row");
        assert_eq!(v["armed"], false, "{v}");
        assert_eq!(v["mission"], "waypoints", "kept paused for the resume: {v}");
    }

    // The operator re-arms: each resumes its mission and moves again.
    for id in ids {
        arm_when_possible(&api, id, Duration::from_secs(5)).await?;
    }
    all_vessels(&api, 2, "both vessels under way again", |v| {
        v["armed"] == true
            && v["mission"] == "waypoints"
            && v["thrusters"][0]["force_n"].as_f64().unwrap_or(0.0).abs() > 1.0
    })
    .await?;
    observer.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[tokio::test(flavor = "multi_thread")]
async fn a_vessel_process_restarted_comes_back_disarmed_and_the_station_sees_it_return()
-> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let gs_zenoh = free_ports(1)?;
    let vessel_zenoh = free_ports(1)?;
    let http = free_ports(1)?;
    let sim_args = ["--vessels", "1", "--seed", "5"];
    let (mut fleet, _gs, api) =
        crate::fleet_and_station(&sim_args, &[], vessel_zenoh, gs_zenoh, http, TOKEN)?;
    wait_for(Duration::from_secs(30), "wamv-1 reporting", || async {
        let v = api.vessel("wamv-1").await?;
        (v["health_age_s"].is_number() && v["state_age_s"].is_number()).then_some(())
    })
    .await?;
    arm_when_possible(&api, "wamv-1", Duration::from_secs(5)).await?;

    fleet.kill().await?;
    let t = wait_for(Duration::from_secs(15), "wamv-1 shown gone", || async {
        let v = api.vessel("wamv-1").await?;
        (v["alive"] == false).then_some(v)
    })
    .await?;
    eprintln!("after the vessel died the station shows {t}");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let v = api.vessel("wamv-1").await.expect("row kept");
    for age in ["state_age_s", "health_age_s"] {
        assert!(v[age].as_f64().unwrap_or(0.0) > 1.5, "stale: {v}");
    }

    // Restarted on the same endpoint: back, fresh, and disarmed until the operator arms.
    let fleet2 = crate::spawn_fleet(
        &sim_args,
        vessel_zenoh,
        &format!("tcp/127.0.0.1:{gs_zenoh}"),
    )?;
    let v = wait_for(Duration::from_secs(30), "wamv-1 back and fresh", || async {
        let v = api.vessel("wamv-1").await?;
        let fresh = v["alive"] == true && v["state_age_s"].as_f64().is_some_and(|a| a < 1.0);
        (fresh && v["health_age_s"].as_f64().is_some_and(|a| a < 2.0)).then_some(v)
    })
    .await?;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let v2 = api.vessel("wamv-1").await.expect("row");
    for row in [&v, &v2] {
        assert_eq!(
            row["armed"], false,
            "a restarted vessel comes back disarmed: {row}"
        );
        assert_eq!(row["killed"], false, "{row}");
    }
    arm_when_possible(&api, "wamv-1", Duration::from_secs(5)).await?;
    drop(fleet2);
    Ok(())
}

#[tokio::test(flavor = "multi_thread")]
async fn link_outages_of_1_5_and_30_s_kill_within_600_ms_and_need_the_operator_to_re_arm()
-> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let recordings = std::env::temp_dir().join(format!("faults-outages-{}", std::process::id()));
    std::fs::create_dir_all(&recordings)?;
    let crate::OverLink {
        emulator,
        observer,
        health,
        api,
        station: _station,
        fleet: _fleet,
    } = crate::OverLink::start("802.11g-good", 21, 6, TOKEN, &recordings).await?;
    let (status, body) = api.post("/api/recording/start", None, true).await?;
    assert_eq!(status, 200, "{body}");
    // When each outage began and the link came back, on the recording's clock.
    let mut up_intervals: Vec<(i64, i64)> = Vec::new();
    let mut up_since = shared::codec::wall_clock_ns();
    let drive = json!({"thrusters": [{"force_n": 80.0, "angle_rad": 0.0}, {"force_n": 80.0, "angle_rad": 0.0}]});
    for outage in [1u64, 5, 30] {
        arm_when_possible(&api, "wamv-1", Duration::from_secs(30)).await?;
        // Three seconds of driving on a working link, the set point refreshed as a stick
        // would, so that each stretch of link has telemetry to account for.
        let driving = Instant::now();
        while driving.elapsed() < Duration::from_secs(3) {
            let (status, body) = api
                .post("/api/vessels/wamv-1/remote", Some(drive.clone()), true)
                .await?;
            assert_eq!(status, 200, "{body}");
            tokio::time::sleep(Duration::from_millis(400)).await;
        }
        while health.try_recv().ok().flatten().is_some() {}
        up_intervals.push((up_since, shared::codec::wall_clock_ns()));
        emulator.set_cut(true);
        let cut = Instant::now();
        let t = kills(&health, &["wamv-1"], cut, Duration::from_secs(3)).await?[0];
        eprintln!(
            "{outage} s outage: killed {:.0} ms after the cut",
            t.as_secs_f64() * 1e3
        );
        assert!(t <= Duration::from_millis(600), "{outage} s outage: {t:?}");
        let left = Duration::from_secs(outage).saturating_sub(cut.elapsed());
        stays_killed(&health, left).await?;
        emulator.set_cut(false);
        let back = Instant::now();
        // What the link held during the outage arrives first; the stretch starts after it.
        up_since = shared::codec::wall_clock_ns() + 1_000_000_000;
        // The station sees the vessel again (after a long outage Zenoh has reconnected) and
        // shows it killed; it stays killed while the heartbeats flow again.
        wait_for(
            Duration::from_secs(30),
            "the kill shown after the outage",
            || async {
                let v = api.vessel("wamv-1").await?;
                let fresh = v["health_age_s"].as_f64().is_some_and(|a| a < 1.5);
                (fresh && v["killed"] == true).then_some(())
            },
        )
        .await?;
        eprintln!(
            "{outage} s outage: shown killed {:.1} s after the link returned",
            back.elapsed().as_secs_f64()
        );
        stays_killed(&health, Duration::from_secs(1)).await?;
        let v = api.vessel("wamv-1").await.expect("row");
        assert_eq!(v["armed"], false, "{v}");
    }
    arm_when_possible(&api, "wamv-1", Duration::from_secs(30)).await?;
    observer.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;

    // Nothing recorded is lost up to each fault: in the recording (CRCs checked) the
    // vessel's `state` and `health` sequence numbers run without a gap through every stretch
    // of link that was up, and every message is valid against its schema.
    let (status, body) = api.post("/api/recording/stop", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let file = recordings.join(body["file"].as_str().expect("file name"));
    let messages = ground_station::recording::reader::read_all(&std::fs::read(&file)?)?;
    // At least this many in each 3 s stretch: `state` at 10 Hz, `health` at 1 Hz and on change.
    for (topic, least) in [("fleet/wamv-1/state", 20), ("fleet/wamv-1/health", 3)] {
        for (i, (from, to)) in up_intervals.iter().enumerate() {
            let seqs: Vec<u32> = messages
                .iter()
                .filter(|m| m.topic == topic && (*from..*to).contains(&m.log_ns))
                .map(|m| m.sequence)
                .collect();
            assert!(seqs.len() >= least, "{topic}, stretch {i}: {seqs:?}");
            let gaps = seqs.windows(2).filter(|w| w[1] != w[0] + 1).count();
            eprintln!(
                "{topic}, link-up stretch {i}: {} recorded, {gaps} gaps",
                seqs.len()
            );
            assert_eq!(gaps, 0, "{topic}, stretch {i}: {seqs:?}");
        }
    }
    for m in &messages {
        ground_station::recording::reader::check(m).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let _ = std::fs::remove_dir_all(&recordings);
    Ok(())
}
