//! The JSON API through `Router::oneshot`, against a real station session and a real simulated
//! vessel on loopback Zenoh.

mod common;

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::{TOKEN, call, setup, teardown};
use ground_station::web::AppState;
use serde_json::{Value, json};
use shared::bus::ZenohArgs;

/// Whether wamv-1 reports itself armed, once its health has had time to say so: up to 5 s for
/// an expected `true`, and a fixed 300 ms for an expected `false` (proving nothing changed).
async fn armed(state: &AppState, expect: bool) -> bool {
    let start = Instant::now();
    loop {
        tokio::time::sleep(Duration::from_millis(if expect { 25 } else { 300 })).await;
        let (_, v) = call(state, "GET", "/api/vessels/wamv-1", None, None).await;
        let armed = v["armed"] == true;
        if !expect || armed || start.elapsed() > Duration::from_secs(5) {
            return armed;
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn commands_need_the_token_and_answer_with_the_vessels_decision() {
    let s = setup().await;
    let st = &s.state;

    let (status, fleet) = call(st, "GET", "/api/fleet", None, None).await;
    assert_eq!(status, StatusCode::OK);
    let v = &fleet["vessels"][0];
    for field in [
        "id",
        "lat_deg",
        "lon_deg",
        "north_m",
        "east_m",
        "yaw_rad",
        "speed_mps",
        "armed",
        "killed",
        "heartbeat_age_s",
    ] {
        assert!(v.get(field).is_some(), "missing {field} in {v}");
    }
    assert!((v["lat_deg"].as_f64().expect("lat") - 1.2855).abs() < 0.01);

    // No token, a wrong token, a malformed header: 401 and nothing changes.
    for token in [None, Some("wrong"), Some("")] {
        let (status, body) = call(st, "POST", "/api/vessels/wamv-1/arm", token, None).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{token:?}: {body}");
    }
    assert!(!armed(st, false).await);

    // Arm with the token.
    let (status, body) = call(st, "POST", "/api/vessels/wamv-1/arm", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["status"], "acked");
    assert!(armed(st, true).await);

    // Malformed remote bodies are 400 before anything is sent.
    for bad in [
        "{",
        "{}",
        r#"{"thrusters":[{"force_n":1.0,"angle_rad":0.0}]}"#,
        r#"{"thrusters":[{"force_n":1.0},{"force_n":1.0,"angle_rad":0.0}]}"#,
        r#"{"thrusters":[{"force_n":NaN,"angle_rad":0.0},{"force_n":1.0,"angle_rad":0.0}]}"#,
        r#"{"thrusters":[{"force_n":1,"angle_rad":0,"turbo":1},{"force_n":1,"angle_rad":0}]}"#,
    ] {
        let (status, body) = call(
            st,
            "POST",
            "/api/vessels/wamv-1/remote",
            Some(TOKEN),
            Some(bad),
        )
        .await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad}: {body}");
    }
    // Out of the thrusters' range: the vessel refuses with a reason (409).
    let too_much = json!({"thrusters": [{"force_n": 5000.0, "angle_rad": 0.0}, {"force_n": 0.0, "angle_rad": 0.0}]});
    let (status, body) = call(
        st,
        "POST",
        "/api/vessels/wamv-1/remote",
        Some(TOKEN),
        Some(&too_much.to_string()),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        body["reason"].as_str().expect("reason").contains("force_n"),
        "{body}"
    );
    // A good set point is acked.
    let ok = json!({"thrusters": [{"force_n": 80.0, "angle_rad": 0.1}, {"force_n": 80.0, "angle_rad": 0.1}]});
    let (status, body) = call(
        st,
        "POST",
        "/api/vessels/wamv-1/remote",
        Some(TOKEN),
        Some(&ok.to_string()),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");

    // E-stop needs no token; afterwards driving is refused until re-armed.
    let (status, body) = call(st, "POST", "/api/vessels/wamv-1/estop", None, None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert!(!armed(st, false).await);
    let (_, v) = call(st, "GET", "/api/vessels/wamv-1", None, None).await;
    assert_eq!(v["killed"], true, "{v}");
    assert_eq!(v["estop_requested"], true, "{v}");
    let (status, _) = call(
        st,
        "POST",
        "/api/vessels/wamv-1/remote",
        Some(TOKEN),
        Some(&ok.to_string()),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
    let (status, _) = call(st, "POST", "/api/vessels/wamv-1/arm", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK);
    assert!(armed(st, true).await);

    // E-stop all, without a token.
    let (status, body) = call(st, "POST", "/api/estop", None, None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert!(!armed(st, false).await);

    // Unknown vessels are 404, with or without a token.
    for path in [
        "/api/vessels/nobody/arm",
        "/api/vessels/nobody/estop",
        "/api/vessels/NOT%20AN%20ID/estop",
    ] {
        let (status, _) = call(st, "POST", path, Some(TOKEN), None).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{path}");
    }
    teardown(s).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_vessel_that_never_answers_is_a_504() {
    let s = setup().await;
    // A "vessel" that announces itself but serves no commands.
    let ghost_config =
        ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![s.endpoint.clone()])
            .config(&[])
            .expect("config");
    let ghost = shared::bus::open(ghost_config)
        .await
        .expect("ghost session");
    let _token = ghost
        .liveliness()
        .declare_token("fleet/ghost-1/alive")
        .await
        .expect("token");
    let start = Instant::now();
    while call(&s.state, "GET", "/api/vessels/ghost-1", None, None)
        .await
        .0
        != StatusCode::OK
    {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "ghost never appeared"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (status, body) = call(
        &s.state,
        "POST",
        "/api/vessels/ghost-1/arm",
        Some(TOKEN),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::GATEWAY_TIMEOUT, "{body}");
    // E-stop still latches the kill flag for its heartbeats even though no ack came.
    let (status, _) = call(&s.state, "POST", "/api/vessels/ghost-1/estop", None, None).await;
    assert_eq!(status, StatusCode::GATEWAY_TIMEOUT);
    let (_, v) = call(&s.state, "GET", "/api/vessels/ghost-1", None, None).await;
    assert_eq!(v["estop_requested"], true, "{v}");
    ghost.close().await.expect("close");
    teardown(s).await;
}

/// wamv-1's summary once `pred` holds (up to 5 s).
async fn summary_when(state: &AppState, pred: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let (_, v) = call(state, "GET", "/api/vessels/wamv-1", None, None).await;
        if pred(&v) || start.elapsed() > Duration::from_secs(5) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn missions_are_checked_at_the_station_and_run_by_the_vessel() {
    let s = setup().await;
    let st = &s.state;
    let v = summary_when(st, |v| {
        v["mission"] == "idle" && v["north_m"].is_number() && v["state_source"] == "estimate"
    })
    .await;
    assert_eq!(v["mission"], "idle", "{v}");
    // The vessel publishes its navigation filter's estimate, with its uncertainty.
    assert_eq!(v["state_source"], "estimate", "{v}");
    let sigma = v["position_std_m"].as_f64().expect("σ with an estimate");
    assert!(sigma > 0.0 && sigma < 0.5, "{v}");
    let (n, e) = (
        v["north_m"].as_f64().expect("north"),
        v["east_m"].as_f64().expect("east"),
    );
    let ahead =
        json!({"type": "waypoints", "waypoints": [{"north_m": n + 10.0, "east_m": e}]}).to_string();

    // Not armed: the vessel refuses (409) with its reason.
    let path = "/api/vessels/wamv-1/mission";
    let (status, body) = call(st, "POST", path, Some(TOKEN), Some(&ahead)).await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        body["reason"]
            .as_str()
            .is_some_and(|r| r.contains("not armed")),
        "{body}"
    );
    let (status, _) = call(st, "POST", "/api/vessels/wamv-1/arm", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK);
    assert!(armed(st, true).await);

    // Without the token: 401.
    let (status, _) = call(st, "POST", path, None, Some(&ahead)).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // Bad missions are 400 with a reason, and nothing is sent.
    for (bad, says) in [
        ("{".to_owned(), "expected"),
        (r#"{"type":"fly"}"#.to_owned(), "expected"),
        (r#"{"type":"waypoints","waypoints":[]}"#.to_owned(), "at least one"),
        (r#"{"type":"waypoints","waypoints":[{"north_m":1e999,"east_m":0}]}"#.to_owned(), "expected"),
        (r#"{"type":"waypoints","waypoints":[{"north_m":NaN,"east_m":0}]}"#.to_owned(), "expected"),
        (r#"{"type":"waypoints","waypoints":[{"lat_deg":95,"lon_deg":103.8}]}"#.to_owned(), "lat_deg"),
        (
            json!({"type": "waypoints", "waypoints": [{"north_m": n + 10.0, "east_m": e}, {"north_m": 400.0, "east_m": 0.0}]}).to_string(),
            "outside the geofence",
        ),
        (
            json!({"type": "station_keep", "position": {"north_m": 0.0, "east_m": 900.0}}).to_string(),
            "outside the geofence",
        ),
        (r#"{"type":"gates","gates":0}"#.to_owned(), "1 to 9 gates"),
        (r#"{"type":"gates","gates":12}"#.to_owned(), "1 to 9 gates"),
        (r#"{"type":"gates","gates":-1}"#.to_owned(), "expected"),
        (r#"{"type":"gates"}"#.to_owned(), "missing field"),
        (r#"{"type":"dock","colour":"black","symbol":"circle"}"#.to_owned(), "placard symbols"),
        (r#"{"type":"dock","colour":"red","symbol":"star"}"#.to_owned(), "unknown variant"),
    ] {
        let (status, body) = call(st, "POST", path, Some(TOKEN), Some(&bad)).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad}: {body}");
        assert!(body["error"].as_str().is_some_and(|m| m.contains(says)), "{bad}: {body}");
    }
    let v = summary_when(st, |_| false).await;
    assert_eq!(
        v["mission"], "idle",
        "a refused mission changed something: {v}"
    );

    // A good one runs; abort holds where the vessel is.
    let (status, body) = call(st, "POST", path, Some(TOKEN), Some(&ahead)).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let v = summary_when(st, |v| v["mission"] == "waypoints").await;
    assert_eq!(v["mission"], "waypoints", "{v}");
    assert_eq!(v["mode"], "autonomous", "{v}");
    let (status, body) = call(st, "POST", path, Some(TOKEN), Some(r#"{"type":"abort"}"#)).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let v = summary_when(st, |v| v["mission"] == "station_keep").await;
    assert_eq!(v["mission"], "station_keep", "{v}");
    teardown(s).await;
}
