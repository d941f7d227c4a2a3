//! The simulator's referee end to end: a one-vessel fleet in the Marina Bay world (one gate of
//! a red and a green buoy 30 m ahead, the light buoy, the pinger) and a ground station. Before
//! any mission the referee has nothing to judge; after a waypoint mission through the gate,
//! `GET /api/vessels/wamv-1/task` (the vessel's `fleet/wamv-1/task`, judged on the truth)
//! shows the gate passed, no contact, the light buoy's true code and the distance to the
//! pinger.

use std::time::Duration;

use fleet_tests::{free_ports, wait_for};
use serde_json::json;

const TOKEN: &str = "referee-operator-token";

#[tokio::test(flavor = "multi_thread")]
async fn the_referee_scores_a_mission_through_the_gate() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let gs_zenoh = free_ports(1)?;
    let vessel_zenoh = free_ports(1)?;
    let http = free_ports(1)?;
    let (_fleet, _station, api) = crate::fleet_and_station(
        &["--vessels", "1", "--warp", "5"],
        &[],
        vessel_zenoh,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    let task = || async {
        match api.get("/api/vessels/wamv-1/task").await {
            Some((200, body)) => Some(body),
            _ => None,
        }
    };
    // Before any mission: the world's gate, light buoy and pinger, nothing judged yet.
    let first = wait_for(Duration::from_secs(40), "a first task score", task).await?;
    assert_eq!(first["mission"], serde_json::Value::Null, "{first}");
    assert_eq!(first["gates_total"], 1, "{first}");
    assert_eq!(first["code_truth"], "RBG", "{first}");
    assert!(first["pinger_distance_m"].is_number(), "{first}");
    assert_eq!(first["bays"], json!([]), "{first}");
    assert_eq!(
        api.get("/api/vessels/nobody/task").await.map(|r| r.0),
        Some(404)
    );

    let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
    assert_eq!(status, 200, "{body}");
    // wamv-1 starts at 12 m west of the launch, heading north: through the gate's middle
    // (north 30, east 0) to 15 m beyond it.
    let mission = json!({
        "type": "waypoints",
        "waypoints": [
            { "north_m": 20.0, "east_m": 0.0 },
            { "north_m": 45.0, "east_m": 0.0 },
        ],
    });
    let (status, body) = api
        .post("/api/vessels/wamv-1/mission", Some(mission), true)
        .await?;
    assert_eq!(status, 200, "{body}");
    let passed = wait_for(Duration::from_secs(90), "the gate passed", || async {
        let t = task().await?;
        (t["gates_passed"].as_array().is_some_and(|g| g.len() == 1)).then_some(t)
    })
    .await?;
    assert_eq!(passed["mission"], "waypoints", "{passed}");
    assert_eq!(passed["gates_passed"][0]["gate"], 0, "{passed}");
    let at_s = passed["gates_passed"][0]["at_s"].as_f64().unwrap_or(-1.0);
    let elapsed = passed["elapsed_s"].as_f64().unwrap_or(-1.0);
    assert!(at_s > 5.0 && at_s <= elapsed, "{passed}");
    assert_eq!(passed["collisions"], 0, "{passed}");
    assert!(
        passed["closest_m"].as_f64().is_some_and(|c| c > 0.5),
        "{passed}"
    );
    Ok(())
}
