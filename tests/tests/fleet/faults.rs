//! Faults with real processes: the ground station killed and restarted mid-mission, a vessel
//! process killed and restarted, the shore's Zenoh router killed and restarted, and link
//! outages of 1, 5 and 30 s through the link emulator. For each: the vessels kill within 0.6 s of losing the shore, report zero thrust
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

/// Nothing recorded is lost up to a fault: in the recording `file` (read back with CRCs, every
/// message valid against its schema) each vessel's `state` and `health` sequence numbers run
/// without a gap through every stretch of `up` (log times, ns), with at least as many messages
/// as their rates promise (`state` at 10 Hz, `health` at 1 Hz and on change).
fn recorded_without_gaps(
    file: &std::path::Path,
    ids: &[&str],
    up: &[(i64, i64)],
) -> anyhow::Result<()> {
    use ground_station::recording::reader;
    let messages = reader::read_all(&std::fs::read(file)?)?;
    for m in &messages {
        reader::check(m).map_err(|e| anyhow::anyhow!("{}: {e}", m.topic))?;
    }
    for id in ids {
        for (kind, per_s) in [("state", 7.0), ("health", 1.0)] {
            let topic = format!("fleet/{id}/{kind}");
            for (i, (from, to)) in up.iter().enumerate() {
                let seqs: Vec<u32> = messages
                    .iter()
                    .filter(|m| m.topic == topic && (*from..*to).contains(&m.log_ns))
                    .map(|m| m.sequence)
                    .collect();
                let least = (per_s * (to - from) as f64 * 1e-9).floor() as usize;
                anyhow::ensure!(
                    seqs.len() >= least.max(1),
                    "{topic}, stretch {i}: {} recorded, expected {least}: {seqs:?}",
                    seqs.len()
                );
                let gaps = seqs.windows(2).filter(|w| w[1] != w[0] + 1).count();
                eprintln!(
                    "{topic}, stretch {i} of working bus: {} recorded, {gaps} gaps",
                    seqs.len()
                );
                anyhow::ensure!(gaps == 0, "{topic}, stretch {i}: {seqs:?}");
            }
        }
    }
    Ok(())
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

/// An observer on the vessels' own `endpoints` (not over the faulty path), listening to
/// every vessel's `health`.
async fn observe_health(endpoints: &[String]) -> anyhow::Result<(zenoh::Session, HealthSub)> {
    let observer = zenoh::open(observer_config(endpoints)?)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let health = observer
        .declare_subscriber("fleet/*/health")
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok((observer, health))
}

/// Arm `id` and send it `metres` north; the mission is accepted.
async fn arm_and_send_north(api: &fleet_tests::Api, id: &str, metres: f64) -> anyhow::Result<()> {
    arm_when_possible(api, id, Duration::from_secs(5)).await?;
    let v = api.vessel(id).await.expect("row");
    let (n, e) = (
        v["north_m"].as_f64().unwrap_or(0.0),
        v["east_m"].as_f64().unwrap_or(0.0),
    );
    let go = json!({"type": "waypoints", "waypoints": [{"north_m": n + metres, "east_m": e}]});
    let (status, body) = api
        .post(&format!("/api/vessels/{id}/mission"), Some(go), true)
        .await?;
    anyhow::ensure!(status == 200, "{id}: {body}");
    Ok(())
}

/// Every vessel in `ids` killed within 0.6 s of `since` (when `what` happened), each time
/// printed.
async fn killed_in_time(
    health: &HealthSub,
    ids: &[&str],
    since: Instant,
    what: &str,
) -> anyhow::Result<()> {
    let times = kills(health, ids, since, Duration::from_secs(3)).await?;
    for (id, t) in ids.iter().zip(&times) {
        eprintln!("{id}: killed {:.0} ms after {what}", t.as_secs_f64() * 1e3);
        anyhow::ensure!(*t <= Duration::from_millis(600), "{id}: {t:?}");
    }
    Ok(())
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
    let recordings = dir.join("recordings");
    let recordings_arg = recordings.to_string_lossy().into_owned();
    let (_fleet, mut gs, api) = crate::fleet_and_station(
        &["--vessels", "2", "--seed", "4", "--config", &config_arg],
        &["--record", &recordings_arg],
        vessel_base,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    let endpoints: Vec<String> = (0..2)
        .map(|i| format!("tcp/127.0.0.1:{}", vessel_base + i))
        .collect();
    let (observer, health) = observe_health(&endpoints).await?;
    let ids = ["wamv-1", "wamv-2"];
    let mut recorded_from = None;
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
        recorded_from.get_or_insert_with(shared::codec::wall_clock_ns);
        arm_and_send_north(&api, id, 25.0).await?;
    }
    all_vessels(&api, 2, "both vessels under way", |v| {
        v["speed_mps"].as_f64().unwrap_or(0.0) > 0.3 && v["mission"] == "waypoints"
    })
    .await?;

    // The station dies mid-mission.
    // Long enough under way for the recording to hold a few chunks before the kill.
    tokio::time::sleep(Duration::from_secs(4)).await;
    while health.try_recv().ok().flatten().is_some() {}
    let died_ns = shared::codec::wall_clock_ns();
    gs.kill().await?;
    killed_in_time(&health, &ids, Instant::now(), "the station died").await?;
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

    // The killed station's recording, recovered, holds everything up to its last flushed
    // chunk: a SIGKILL costs the chunk still open, at most the last second.
    let crashed = std::fs::read_dir(&recordings)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("the first station's recording");
    let recovered = dir.join("recovered.mcap");
    ground_station::recording::recover(&crashed, &recovered)?;
    let from = recorded_from.expect("set once the vessels estimate");
    recorded_without_gaps(&recovered, &ids, &[(from, died_ns - 1_500_000_000)])?;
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
    let recordings = std::env::temp_dir().join(format!("faults-vessel-{}", std::process::id()));
    let recordings_arg = recordings.to_string_lossy().into_owned();
    let (mut fleet, _gs, api) = crate::fleet_and_station(
        &sim_args,
        &["--recordings", &recordings_arg],
        vessel_zenoh,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    wait_for(Duration::from_secs(30), "wamv-1 reporting", || async {
        let v = api.vessel("wamv-1").await?;
        (v["health_age_s"].is_number() && v["state_age_s"].is_number()).then_some(())
    })
    .await?;
    let (status, body) = api.post("/api/recording/start", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let first_from = shared::codec::wall_clock_ns();
    arm_when_possible(&api, "wamv-1", Duration::from_secs(5)).await?;
    tokio::time::sleep(Duration::from_secs(3)).await;

    let first_to = shared::codec::wall_clock_ns();
    fleet.kill().await?;
    // Gone when its Zenoh lease (10 s) expires: its UDP link has no connection to close.
    let t = wait_for(Duration::from_secs(25), "wamv-1 shown gone", || async {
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
    let back_ns = shared::codec::wall_clock_ns();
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
    tokio::time::sleep(Duration::from_secs(3)).await;

    // The recording holds both lives of the vessel whole: the restarted process numbers its
    // messages afresh, and neither stretch has a gap.
    let (status, body) = api.post("/api/recording/stop", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let file = recordings.join(body["file"].as_str().expect("file name"));
    let second_from = back_ns;
    recorded_without_gaps(
        &file,
        &["wamv-1"],
        &[
            (first_from, first_to),
            (second_from, shared::codec::wall_clock_ns()),
        ],
    )?;
    drop(fleet2);
    let _ = std::fs::remove_dir_all(&recordings);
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
    } = crate::OverLink::start("802.11g-good", 21, 6, TOKEN, &recordings, &[]).await?;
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

    // Nothing recorded is lost up to each fault.
    let (status, body) = api.post("/api/recording/stop", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let file = recordings.join(body["file"].as_str().expect("file name"));
    recorded_without_gaps(&file, &["wamv-1"], &up_intervals)?;
    let _ = std::fs::remove_dir_all(&recordings);
    Ok(())
}

/// `ground-station router` on `port`, once it accepts connections (a client station started
/// before its router exits: Zenoh's clients give up when no router answers).
async fn spawn_router(port: u16) -> anyhow::Result<fleet_tests::Child> {
    let router = fleet_tests::Child::spawn(
        "zenoh router",
        env!("CARGO_BIN_EXE_fleet-ground-station"),
        &[
            "router".into(),
            "--listen".into(),
            format!("tcp/127.0.0.1:{port}"),
            "--listen".into(),
            format!("udp/127.0.0.1:{port}"),
        ],
        &[],
    )?;
    wait_for(Duration::from_secs(20), "the router listening", || async {
        tokio::net::TcpStream::connect(("127.0.0.1", port))
            .await
            .ok()
            .map(drop)
    })
    .await?;
    Ok(router)
}

#[tokio::test(flavor = "multi_thread")]
async fn the_shore_router_restarted_mid_mission_kills_the_vessels_until_re_armed_and_loses_no_record()
-> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let router_port = free_ports(1)?;
    let vessel_base = free_ports(2)?;
    let http = free_ports(1)?;
    let dir = std::env::temp_dir().join(format!("faults-router-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let router_at = format!("tcp/127.0.0.1:{router_port}");
    let mut router = spawn_router(router_port).await?;
    // The station is a client of the router: every heartbeat and every report goes through it.
    let recordings = dir.to_string_lossy().into_owned();
    let _station = fleet_tests::Child::spawn(
        "ground-station",
        env!("CARGO_BIN_EXE_fleet-ground-station"),
        &[
            "--zenoh-mode".into(),
            "client".into(),
            "--connect".into(),
            router_at.clone(),
            "--connect".into(),
            format!("udp/127.0.0.1:{router_port}"),
            "--http".into(),
            format!("127.0.0.1:{http}"),
            "--recordings".into(),
            recordings,
        ],
        &[("GS_OPERATOR_TOKEN", TOKEN)],
    )?;
    // The vessels reach the shore only through the router (a simulation's vessels connect to
    // routers, not to other peers) and listen for the observer; the default after a kill:
    // the mission is aborted.
    let _fleet = crate::spawn_fleet(&["--vessels", "2", "--seed", "8"], vessel_base, &router_at)?;
    let api = fleet_tests::Api::new(format!("http://127.0.0.1:{http}"), TOKEN.into());
    let endpoints: Vec<String> = (0..2)
        .map(|i| format!("tcp/127.0.0.1:{}", vessel_base + i))
        .collect();
    let (observer, health) = observe_health(&endpoints).await?;
    let ids = ["wamv-1", "wamv-2"];
    all_vessels(&api, 2, "both vessels heard through the router", |v| {
        v["state_source"] == "estimate" && v["north_m"].is_number()
    })
    .await?;
    let (status, body) = api.post("/api/recording/start", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let recording_from = shared::codec::wall_clock_ns();
    for id in ids {
        arm_and_send_north(&api, id, 30.0).await?;
    }
    all_vessels(&api, 2, "both vessels under way", |v| {
        v["speed_mps"].as_f64().unwrap_or(0.0) > 0.3 && v["mission"] == "waypoints"
    })
    .await?;
    tokio::time::sleep(Duration::from_secs(2)).await;

    // The router dies mid-mission: no heartbeat reaches the vessels.
    while health.try_recv().ok().flatten().is_some() {}
    let fault_at = shared::codec::wall_clock_ns();
    router.kill().await?;
    killed_in_time(&health, &ids, Instant::now(), "the router died").await?;
    let heard = stays_killed(&health, Duration::from_secs(3)).await?;
    assert!(
        heard >= 4,
        "{heard} health reports while the router was down"
    );
    for id in ids {
        let v = api.vessel(id).await.expect("row kept");
        assert!(
            v["health_age_s"].as_f64().unwrap_or(0.0) > 2.0,
            "shown stale while the router is down: {v}"
        );
    }

    // It comes back on the same port: every session reconnects, the station shows the
    // vessels fresh and killed, and they stay killed with heartbeats flowing again.
    let _router = spawn_router(router_port).await?;
    let back = Instant::now();
    all_vessels(&api, 2, "both vessels back, shown killed", |v| {
        v["health_age_s"].as_f64().is_some_and(|a| a < 1.5) && v["killed"] == true
    })
    .await?;
    eprintln!(
        "the station shows both vessels killed {:.1} s after the router returned",
        back.elapsed().as_secs_f64()
    );
    stays_killed(&health, Duration::from_secs(2)).await?;
    for id in ids {
        let v = api.vessel(id).await.expect("row");
        assert_eq!(v["armed"], false, "{v}");
        assert!(v["mission_aborted"].is_string(), "aborted by the kill: {v}");
    }

    // The operator re-arms; the aborted missions stay ended, so nothing drives.
    for id in ids {
        arm_when_possible(&api, id, Duration::from_secs(5)).await?;
    }
    all_vessels(&api, 2, "both re-armed", |v| v["armed"] == true).await?;
    tokio::time::sleep(Duration::from_secs(1)).await;
    for id in ids {
        let v = api.vessel(id).await.expect("row");
        assert!(v["mission_aborted"].is_string(), "{v}");
        for t in v["thrusters"].as_array().expect("thrusters") {
            assert_eq!(t["force_n"].as_f64(), Some(0.0), "idle after abort: {v}");
        }
    }
    observer.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;

    // Everything up to the fault is in the recording.
    let (status, body) = api.post("/api/recording/stop", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let file = dir.join(body["file"].as_str().expect("file name"));
    recorded_without_gaps(&file, &ids, &[(recording_from, fault_at)])?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
