//! Replay in a real browser: a session is recorded from a station and a simulated vessel on a
//! waypoint mission, then served by a replaying station; headless Chromium plays it, changes
//! the speed, pauses, seeks back with the slider and plays on from the keyboard, and at each
//! step the page shows the recorded state at the replay's time.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use fantoccini::Locator;
use fleet_tests::{Api, Browser, free_ports, wait_for};
use ground_station::cli::{serve, start};
use ground_station::recording::reader::{RecordedMessage, read_all};
use ground_station::station::{Station, StationConfig};
use serde_json::{Value, json};
use shared::bus::ZenohArgs;
use vessel::services::{FleetOptions, Warp, run_fleet};

const TOKEN: &str = "replay-token";

/// Record ~8 s of one vessel driving a waypoint mission; the file's bytes and name.
async fn record_a_session(dir: &std::path::Path) -> anyhow::Result<(Vec<u8>, String)> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_ports(1)?);
    let running = start(
        &ZenohArgs::loopback(vec![endpoint.clone()], vec![]),
        "127.0.0.1:0".parse()?,
        TOKEN.into(),
        StationConfig {
            recordings_dir: dir.to_path_buf(),
            ..StationConfig::default()
        },
    )
    .await?;
    let mut fleet = FleetOptions::new(1);
    fleet.warp = Warp::Factor(1.0);
    fleet.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    let stop = Arc::new(AtomicBool::new(false));
    let sim = tokio::spawn(run_fleet(fleet, stop.clone()));
    let api = Api::new(format!("http://{}", running.http), TOKEN.into());
    let v = wait_for(Duration::from_secs(30), "wamv-1 estimating", || async {
        let v = api.vessel("wamv-1").await?;
        (v["state_source"] == "estimate" && v["health_age_s"].is_number()).then_some(v)
    })
    .await?;
    let (status, body) = api.post("/api/recording/start", None, true).await?;
    anyhow::ensure!(status == 200, "start: {body}");
    let file = body["file"].as_str().unwrap_or_default().to_owned();
    let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
    anyhow::ensure!(status == 200, "arm: {body}");
    let north = v["north_m"].as_f64().unwrap_or(0.0);
    let east = v["east_m"].as_f64().unwrap_or(0.0);
    let mission =
        json!({"type": "waypoints", "waypoints": [{"north_m": north + 30.0, "east_m": east}]});
    let (status, body) = api
        .post("/api/vessels/wamv-1/mission", Some(mission), true)
        .await?;
    anyhow::ensure!(status == 200, "mission: {body}");
    tokio::time::sleep(Duration::from_secs(8)).await;
    let (status, body) = api.post("/api/recording/stop", None, true).await?;
    anyhow::ensure!(status == 200, "stop: {body}");
    stop.store(true, Ordering::Relaxed);
    sim.await??;
    running.station.close().await;
    Ok((std::fs::read(dir.join(&file))?, file))
}

/// The last recorded state of wamv-1 logged by `t_ns`: (north, east) in its frame.
fn state_at(messages: &[RecordedMessage], t_ns: i64) -> Option<(f64, f64)> {
    messages
        .iter()
        .filter(|m| m.topic == "fleet/wamv-1/state" && m.log_ns <= t_ns)
        .max_by_key(|m| m.log_ns)
        .and_then(|m| shared::codec::decode::<shared::messages::VesselState>(&m.data).ok())
        .map(|e| (e.body.north_m, e.body.east_m))
}

async fn replay_status(api: &Api) -> Option<Value> {
    api.get("/api/replay").await.map(|(_, v)| v)
}

#[tokio::test(flavor = "multi_thread")]
async fn the_replay_bar_plays_pauses_seeks_and_changes_speed() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let Some(handle) = Browser::start("replay").await? else {
        return Ok(());
    };
    let dir = std::env::temp_dir().join(format!("fleet-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = async {
        let (bytes, file) = record_a_session(&dir).await?;
        let messages = read_all(&bytes)?;
        let station = Station::replay(&bytes, file.clone(), StationConfig::default())?;
        let running = serve(station, "127.0.0.1:0".parse()?, TOKEN.into()).await?;
        let api = Api::new(format!("http://{}", running.http), TOKEN.into());
        let browser = &handle.client;
        browser.goto(&format!("http://{}/", running.http)).await?;

        // The bar shows the file, paused at the start; play brings the vessel on screen.
        let bar = browser
            .wait()
            .at_most(Duration::from_secs(10))
            .for_element(Locator::Css("#replay-bar:not([hidden])"))
            .await?;
        assert!(bar.text().await?.contains(&file), "{}", bar.text().await?);
        let r = replay_status(&api).await.expect("replaying");
        let (start_ns, end_ns) = (
            r["start_ns"].as_i64().unwrap_or(0),
            r["end_ns"].as_i64().unwrap_or(0),
        );
        assert_eq!(r["playing"], false);
        browser.find(Locator::Id("replay-play")).await?.click().await?;
        browser
            .wait()
            .at_most(Duration::from_secs(10))
            .for_element(Locator::Css("[data-vessel=\"wamv-1\"][data-alive=\"true\"]"))
            .await?;

        // 5x from the speed menu: time runs five times as fast.
        browser
            .find(Locator::Css("#replay-speed option[value=\"5\"]"))
            .await?
            .click()
            .await?;
        wait_for(Duration::from_secs(5), "speed 5", || async {
            (replay_status(&api).await?["speed"].as_f64()? == 5.0).then_some(())
        })
        .await?;
        let t0 = replay_status(&api).await.expect("status")["t_ns"].as_i64().unwrap_or(0);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let t1 = replay_status(&api).await.expect("status")["t_ns"].as_i64().unwrap_or(0);
        let rate = (t1 - t0) as f64 / 0.4e9;
        assert!((3.0..7.0).contains(&rate), "{rate}x of recording time");

        // Pause: time stands; the page shows the recorded position at the replay's time.
        browser.find(Locator::Id("replay-play")).await?.click().await?;
        let paused = wait_for(Duration::from_secs(5), "paused", || async {
            let r = replay_status(&api).await?;
            (r["playing"] == false).then_some(r["t_ns"].as_i64()?)
        })
        .await?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let still = replay_status(&api).await.expect("status")["t_ns"].as_i64();
        assert_eq!(still, Some(paused), "paused time stands");
        let shown = |browser: &fantoccini::Client| {
            let browser = browser.clone();
            async move {
                let js = "const v = window.dashboard.vessels.get('wamv-1'); \
                          return v && v.state ? [v.state.north_m, v.state.east_m, v.trail.length] : null;";
                let v = browser.execute(js, vec![]).await.ok()?;
                Some((v[0].as_f64()?, v[1].as_f64()?, v[2].as_u64()?))
            }
        };
        let want = state_at(&messages, paused).expect("a state by then");
        let (n, e, trail_before) = wait_for(Duration::from_secs(5), "the paused state shown", || async {
            let s = shown(browser).await?;
            ((s.0, s.1) == want).then_some(s)
        })
        .await?;
        eprintln!("paused at +{:.1} s: north {n:.2} east {e:.2}, trail {trail_before}", (paused - start_ns) as f64 / 1e9);

        // Seek back to 20 % with the slider: the page starts over from the recording's state
        // there (a short trail, the recorded position).
        browser
            .execute(
                "const s = document.getElementById('replay-seek'); s.value = 200; \
                 s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change'));",
                vec![],
            )
            .await?;
        let sought = wait_for(Duration::from_secs(5), "sought", || async {
            let t = replay_status(&api).await?["t_ns"].as_i64()?;
            (t < paused).then_some(t)
        })
        .await?;
        let expected = start_ns + (end_ns - start_ns) / 5;
        assert!((sought - expected).abs() < 50_000_000, "sought {sought} for {expected}");
        let want = state_at(&messages, sought).expect("a state by then");
        let (_, _, trail_after) = wait_for(Duration::from_secs(5), "the sought state shown", || async {
            let s = shown(browser).await?;
            ((s.0, s.1) == want).then_some(s)
        })
        .await?;
        assert!(
            trail_after < trail_before,
            "the trail started over: {trail_after} points after, {trail_before} before"
        );

        // P plays on from the keyboard; commands are refused while replaying.
        browser.find(Locator::Css("body")).await?.send_keys("p").await?;
        wait_for(Duration::from_secs(5), "playing again", || async {
            (replay_status(&api).await?["playing"] == true).then_some(())
        })
        .await?;
        let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
        assert_eq!(status, 409, "{body}");
        let shot = browser.screenshot().await?;
        std::fs::write(std::env::temp_dir().join("fleet-replay.png"), shot)?;
        anyhow::Ok(())
    }
    .await;
    handle.close().await;
    let _ = std::fs::remove_dir_all(&dir);
    result
}
