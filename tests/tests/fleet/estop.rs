//! The walking skeleton end to end, as separate processes on loopback: a ground station and a
//! two-vessel simulated fleet. Arm, drive in remote mode, then kill the ground station and see
//! every thruster of every vessel at zero within 0.6 s, from a third Zenoh session that
//! listens to the vessels directly.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use fleet_tests::{free_ports, observer_config, wait_for};
use serde_json::json;
use shared::codec::decode;
use shared::keys::{self, ParsedKey};
use shared::messages::Health;

const TOKEN: &str = "e2e-operator-token";

#[tokio::test(flavor = "multi_thread")]
async fn heartbeat_loss_stops_every_thruster_within_600_ms() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let gs_zenoh = free_ports(1)?;
    let vessel_base = free_ports(2)?;
    let http = free_ports(1)?;
    let vessel_endpoints: Vec<String> = (0..2)
        .map(|i| format!("tcp/127.0.0.1:{}", vessel_base + i))
        .collect();

    let (_fleet, mut station, api) = crate::fleet_and_station(
        &["--vessels", "2", "--seed", "3"],
        &[],
        vessel_base,
        gs_zenoh,
        http,
        TOKEN,
    )?;

    // An independent observer on the vessels' own endpoints, which outlives the station.
    let observer = zenoh::open(observer_config(&vessel_endpoints)?)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let health = observer
        .declare_subscriber("fleet/*/health")
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;

    let ids = ["wamv-1", "wamv-2"];
    wait_for(
        Duration::from_secs(30),
        "both vessels reporting health",
        || async {
            let fleet = api.fleet().await?;
            let vessels = fleet["vessels"].as_array()?;
            let ready = ids.iter().all(|id| {
                vessels
                    .iter()
                    .any(|v| v["id"] == *id && v["alive"] == true && v["health_age_s"].is_number())
            });
            ready.then_some(())
        },
    )
    .await?;

    // Commands need the token; without it nothing changes.
    let (status, _) = api.post("/api/vessels/wamv-1/arm", None, false).await?;
    assert_eq!(status, 401);
    let drive = json!({"thrusters": [{"force_n": 150.0, "angle_rad": 0.1}, {"force_n": 150.0, "angle_rad": 0.1}]});
    let (status, _) = api
        .post("/api/vessels/wamv-1/remote", Some(drive.clone()), false)
        .await?;
    assert_eq!(status, 401);
    // Driving before arming is refused by the vessel.
    let (status, body) = api
        .post("/api/vessels/wamv-1/remote", Some(drive.clone()), true)
        .await?;
    assert_eq!(status, 409, "{body}");

    for id in ids {
        let (status, body) = api
            .post(&format!("/api/vessels/{id}/arm"), None, true)
            .await?;
        assert_eq!(status, 200, "arming {id}: {body}");
    }
    // Drive for two seconds, refreshing the set point as an operator's stick would.
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        for id in ids {
            let (status, body) = api
                .post(
                    &format!("/api/vessels/{id}/remote"),
                    Some(drive.clone()),
                    true,
                )
                .await?;
            assert_eq!(status, 200, "driving {id}: {body}");
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    for id in ids {
        let v = api.vessel(id).await.expect("vessel row");
        assert_eq!(v["armed"], true, "{v}");
        assert!(
            v["speed_mps"].as_f64().unwrap_or(0.0) > 0.3,
            "{id} is moving: {v}"
        );
        assert!(
            v["thrusters"][0]["force_n"].as_f64().unwrap_or(0.0) > 100.0,
            "{v}"
        );
    }
    // The observer sees the thrusters running.
    let mut running = BTreeMap::new();
    wait_for(Duration::from_secs(5), "observer sees thrust", || {
        while let Ok(Some(sample)) = health.try_recv() {
            if let (Some(ParsedKey::Telemetry(id, _)), Ok(env)) = (
                keys::parse(sample.key_expr().as_str()),
                decode::<Health>(&sample.payload().to_bytes()),
            ) {
                running.insert(
                    id.to_string(),
                    env.body.thrusters.iter().any(|t| t.force_n > 0.0),
                );
            }
        }
        let all = ids.iter().all(|id| running.get(*id) == Some(&true));
        async move { all.then_some(()) }
    })
    .await?;

    // Keep driving right up to the moment the station dies, then kill it.
    for id in ids {
        api.post(
            &format!("/api/vessels/{id}/remote"),
            Some(drive.clone()),
            true,
        )
        .await?;
    }
    while health.try_recv().ok().flatten().is_some() {}
    station.kill().await?;
    let killed_at = Instant::now();

    let mut stopped: BTreeMap<String, Duration> = BTreeMap::new();
    while stopped.len() < ids.len() && killed_at.elapsed() < Duration::from_secs(3) {
        let Ok(sample) =
            tokio::time::timeout(Duration::from_millis(100), health.recv_async()).await
        else {
            continue;
        };
        let sample = sample.map_err(|e| anyhow::anyhow!("{e}"))?;
        let Some(ParsedKey::Telemetry(id, _)) = keys::parse(sample.key_expr().as_str()) else {
            continue;
        };
        let env = decode::<Health>(&sample.payload().to_bytes())?;
        let h = env.body;
        if h.killed
            && !h.armed
            && h.thrusters
                .iter()
                .all(|t| t.force_n == 0.0 && t.propeller_radps == 0.0)
        {
            stopped.entry(id.to_string()).or_insert(killed_at.elapsed());
        }
    }
    for id in ids {
        let t = stopped
            .get(id)
            .unwrap_or_else(|| panic!("{id} never reported its thrusters stopped"));
        assert!(*t <= Duration::from_millis(600), "{id} stopped after {t:?}");
        eprintln!("{id}: thrusters at zero {t:?} after the ground station died");
    }
    observer.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
