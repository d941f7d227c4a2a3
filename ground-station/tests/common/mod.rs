//! The harness of the API tests: a real station session and real simulated vessels on
//! loopback Zenoh, requests through `Router::oneshot`.

#![allow(dead_code)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use ground_station::station::{Station, StationConfig};
use ground_station::web::{AppState, app};
use serde_json::Value;
use shared::bus::ZenohArgs;
use tower::ServiceExt;
use vessel::services::{FleetOptions, Warp, run_fleet};

pub const TOKEN: &str = "test-token";

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

pub struct Setup {
    pub state: AppState,
    pub stop: Arc<AtomicBool>,
    pub fleet: tokio::task::JoinHandle<anyhow::Result<vessel::services::FleetReport>>,
    pub endpoint: String,
}

pub async fn setup() -> Setup {
    setup_with(StationConfig::default(), 1).await
}

/// A station with `config` and `vessels` simulated vessels at real time, once wamv-1 has
/// reported its health.
pub async fn setup_with(config: StationConfig, vessels: usize) -> Setup {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let zenoh = ZenohArgs::loopback(vec![endpoint.clone()], vec![])
        .config(&[])
        .expect("config");
    let session = shared::bus::open(zenoh).await.expect("session");
    let station = Station::start(session, config).await.expect("station");
    let mut options = FleetOptions::new(vessels);
    options.warp = Warp::Factor(1.0);
    options.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint.clone()]);
    let stop = Arc::new(AtomicBool::new(false));
    let fleet = tokio::spawn(run_fleet(options, stop.clone()));
    let state = AppState {
        station,
        operator_token: TOKEN.into(),
    };
    // Wait until the vessel is known and has reported health.
    let start = Instant::now();
    loop {
        let (_, fleet) = call(&state, "GET", "/api/fleet", None, None).await;
        let ready = fleet["vessels"].as_array().is_some_and(|v| {
            v.iter()
                .any(|v| v["id"] == "wamv-1" && v["heartbeat_age_s"].is_number())
        });
        if ready {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "vessel never appeared: {fleet}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Setup {
        state,
        stop,
        fleet,
        endpoint,
    }
}

pub async fn teardown(s: Setup) {
    s.stop.store(true, Ordering::Relaxed);
    s.fleet.await.expect("fleet task").expect("fleet ran");
    s.state.station.close().await;
}

pub async fn call(
    state: &AppState,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: Option<&str>,
) -> (StatusCode, Value) {
    let mut req = Request::builder().method(method).uri(path);
    if let Some(t) = token {
        req = req.header("authorization", format!("Bearer {t}"));
    }
    let req = req
        .header("content-type", "application/json")
        .body(
            body.map(|b| Body::from(b.to_owned()))
                .unwrap_or_else(Body::empty),
        )
        .expect("request");
    let resp = app(state.clone()).oneshot(req).await.expect("infallible");
    let status = resp.status();
    let bytes = axum::body::to_bytes(resp.into_body(), 1 << 20)
        .await
        .expect("body");
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}
