//! Bad input at every endpoint: malformed JSON, wrong types, huge bodies, NaN and infinities,
//! unknown vessels and files, wrong methods and routes, wrong tokens, slow clients. Each gets
//! a 4xx with a JSON reason and changes nothing; the last part goes through real TCP to the
//! station's own HTTP server (body limit, header and request timeouts).

mod common;

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::{TOKEN, call, setup, teardown};
use ground_station::web::{AppState, MAX_BODY_BYTES, app, serve_http};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Method, path, token, body, the status wanted and a word its reason must contain.
type Case<'a> = (
    &'a str,
    &'a str,
    Option<&'a str>,
    Option<String>,
    StatusCode,
    &'a str,
);

/// What a refused request must leave as it was.
async fn snapshot(state: &AppState) -> Value {
    let (_, v) = call(state, "GET", "/api/vessels/wamv-1", None, None).await;
    let (_, fleet) = call(state, "GET", "/api/fleet", None, None).await;
    let (_, recording) = call(state, "GET", "/api/recording", None, None).await;
    let ids: Vec<Value> = fleet["vessels"]
        .as_array()
        .map(|vs| vs.iter().map(|v| v["id"].clone()).collect())
        .unwrap_or_default();
    json!({
        "armed": v["armed"], "killed": v["killed"], "mission": v["mission"], "mode": v["mode"],
        "remote_active": v["remote_active"], "vessels": ids, "recording": recording["recording"],
        "estop_requested": v["estop_requested"],
    })
}

#[tokio::test(flavor = "multi_thread")]
async fn every_endpoint_refuses_bad_input_with_a_reason_and_changes_nothing() {
    let s = setup().await;
    let st = &s.state;
    let before = snapshot(st).await;

    let big = format!(
        r#"{{"type":"waypoints","waypoints":[{}]}}"#,
        vec![r#"{"north_m":1.0,"east_m":1.0}"#; 4000].join(",")
    );
    assert!(big.len() > MAX_BODY_BYTES);
    let remote = "/api/vessels/wamv-1/remote";
    let mission = "/api/vessels/wamv-1/mission";
    let t = Some(TOKEN);
    let long_id = format!("/api/vessels/{}", "x".repeat(5000));
    #[rustfmt::skip]
    let cases: Vec<Case> = vec![
        // Malformed JSON and wrong types.
        ("POST", remote, t, Some("{".into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", remote, t, Some("[]".into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", remote, t, Some("\u{0}\u{ff}".into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", remote, t, Some(r#"{"thrusters":"full ahead"}"#.into()), StatusCode::BAD_REQUEST, "invalid type"),
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":"10","angle_rad":0},{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::BAD_REQUEST, "invalid type"),
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::BAD_REQUEST, "expected 2 thrusters"),
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":10,"angle_rad":0},{"force_n":10,"angle_rad":0}],"boost":true}"#.into()), StatusCode::BAD_REQUEST, "unknown field"),
        // NaN and infinities are not JSON; a huge exponent is out of range.
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":NaN,"angle_rad":0},{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":1e999,"angle_rad":0},{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::BAD_REQUEST, "number out of range"),
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":Infinity,"angle_rad":0},{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::BAD_REQUEST, "expected"),
        // Out of the thrusters' range: the vessel refuses with its reason.
        ("POST", remote, t, Some(r#"{"thrusters":[{"force_n":5000,"angle_rad":0},{"force_n":10,"angle_rad":0}]}"#.into()), StatusCode::CONFLICT, ""),
        ("POST", mission, t, Some(r#"{"type":"waypoints","waypoints":[{"north_m":"ten","east_m":0}]}"#.into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", mission, t, Some(r#"{"type":"waypoints","waypoints":[{"north_m":10,"east_m":0,"yaw_rad":1e400}]}"#.into()), StatusCode::BAD_REQUEST, "expected"),
        ("POST", mission, t, Some(r#"{"type":"station_keep","position":{"north_m":0,"east_m":900}}"#.into()), StatusCode::BAD_REQUEST, "outside the geofence"),
        // Too large: 413 before anything is parsed.
        ("POST", mission, t, Some(big.clone()), StatusCode::PAYLOAD_TOO_LARGE, "length limit"),
        ("POST", remote, t, Some(" ".repeat(MAX_BODY_BYTES + 1)), StatusCode::PAYLOAD_TOO_LARGE, "length limit"),
        // Unknown vessels, including ids that are not ids at all.
        ("POST", "/api/vessels/wamv-9/arm", t, None, StatusCode::NOT_FOUND, "no vessel"),
        ("POST", "/api/vessels/wamv-9/estop", None, None, StatusCode::NOT_FOUND, "no vessel"),
        ("POST", "/api/vessels/wamv-9/remote", t, Some(r#"{"thrusters":[]}"#.into()), StatusCode::NOT_FOUND, "no vessel"),
        ("POST", "/api/vessels/wamv-9/mission", t, Some(r#"{"type":"abort"}"#.into()), StatusCode::NOT_FOUND, "no vessel"),
        ("GET", "/api/vessels/wamv-9", None, None, StatusCode::NOT_FOUND, "no vessel"),
        ("GET", "/api/vessels/wamv-9/map", None, None, StatusCode::NOT_FOUND, "no vessel"),
        ("GET", "/api/vessels/wamv-9/task", None, None, StatusCode::NOT_FOUND, "no vessel"),
        ("GET", "/api/vessels/..%2F..%2Fetc/map", None, None, StatusCode::NOT_FOUND, "no vessel"),
        ("GET", &long_id, None, None, StatusCode::NOT_FOUND, "no vessel"),
        // Unknown or unsafe recording names.
        ("GET", "/api/recordings/nothing.mcap", None, None, StatusCode::NOT_FOUND, "no recording"),
        ("GET", "/api/recordings/..%2F..%2Fetc%2Fpasswd", None, None, StatusCode::NOT_FOUND, "no recording"),
        ("GET", "/api/recordings/.hidden.mcap", None, None, StatusCode::NOT_FOUND, "no recording"),
        // Wrong or missing credentials.
        ("POST", "/api/vessels/wamv-1/arm", None, None, StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", "/api/vessels/wamv-1/arm", Some("test-toke"), None, StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", "/api/vessels/wamv-1/arm", Some("test-tokenn"), None, StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", "/api/vessels/wamv-1/arm", Some(""), None, StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", mission, Some("wrong"), Some(r#"{"type":"abort"}"#.into()), StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", "/api/recording/start", Some("wrong"), None, StatusCode::UNAUTHORIZED, "operator token"),
        ("POST", "/api/recording/stop", None, None, StatusCode::UNAUTHORIZED, "operator token"),
        // Nothing to stop; a live station has no replay.
        ("POST", "/api/recording/stop", t, None, StatusCode::CONFLICT, "not recording"),
        ("POST", "/api/replay", None, Some(r#"{"play":"yes"}"#.into()), StatusCode::BAD_REQUEST, "invalid type"),
        ("POST", "/api/replay", None, Some(r#"{"seek_ns":0}"#.into()), StatusCode::NOT_FOUND, "live"),
        // Wrong methods and routes answer JSON too.
        ("GET", "/api/estop", None, None, StatusCode::METHOD_NOT_ALLOWED, "method not allowed"),
        ("DELETE", "/api/vessels/wamv-1", t, None, StatusCode::METHOD_NOT_ALLOWED, "method not allowed"),
        ("GET", "/api/nothing", None, None, StatusCode::NOT_FOUND, "no such page"),
    ];
    for (method, path, token, body, want, says) in &cases {
        let (status, reply) = call(st, method, path, *token, body.as_deref()).await;
        let short = &path[..path.len().min(60)];
        assert_eq!(status, *want, "{method} {short}: {reply}");
        let reason = reply["error"].as_str().unwrap_or_default();
        assert!(
            !reason.is_empty() && reason.to_lowercase().contains(&says.to_lowercase()),
            "{method} {short}: {reply}"
        );
        assert!(!reason.contains(TOKEN), "the token leaked into {reply}");
    }
    // Nothing changed: not armed, no mission, no remote drive, no e-stop, no ghost vessel,
    // no recording.
    assert_eq!(snapshot(st).await, before);
    teardown(s).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn the_http_server_limits_body_size_and_slow_clients() {
    let s = setup().await;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(serve_http(listener, app(s.state.clone())));

    // A body announced larger than the limit is refused without reading it.
    let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST /api/vessels/wamv-1/mission HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        100 * MAX_BODY_BYTES
    );
    c.write_all(head.as_bytes()).await.expect("write");
    let reply = read_reply(&mut c, Duration::from_secs(5)).await;
    assert!(reply.starts_with("HTTP/1.1 413"), "{reply}");
    assert!(reply.contains("\"error\""), "{reply}");

    // A client that stops halfway through its headers is cut off.
    let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
    c.write_all(b"GET /api/fleet HTTP/1.1\r\nHost: x\r\n")
        .await
        .expect("write");
    let start = Instant::now();
    let mut buf = [0u8; 256];
    let n = tokio::time::timeout(Duration::from_secs(20), c.read(&mut buf))
        .await
        .expect("the server closes a stalled client");
    assert!(
        start.elapsed() >= Duration::from_secs(9),
        "{:?}",
        start.elapsed()
    );
    // Closed (0 bytes or a reset), or a 408 before closing.
    if let Ok(n) = n {
        let text = String::from_utf8_lossy(&buf[..n]);
        assert!(n == 0 || text.starts_with("HTTP/1.1 408"), "{text}");
    }

    // A client that sends its headers but trickles its body gets 408.
    let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST /api/vessels/wamv-1/mission HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\n\
         Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"type\""
    );
    c.write_all(head.as_bytes()).await.expect("write");
    let reply = read_reply(&mut c, Duration::from_secs(20)).await;
    assert!(reply.starts_with("HTTP/1.1 408"), "{reply}");
    assert!(reply.contains("\"error\""), "{reply}");

    // And the server still serves everyone else.
    let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
    c.write_all(b"GET /api/fleet HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .expect("write");
    let reply = read_reply(&mut c, Duration::from_secs(5)).await;
    assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");
    server.abort();
    teardown(s).await;
}

/// Read until the peer closes or `limit` passes, or a complete small JSON reply arrived.
async fn read_reply(c: &mut tokio::net::TcpStream, limit: Duration) -> String {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        match tokio::time::timeout_at(deadline, c.read(&mut buf)).await {
            Ok(Ok(0)) | Err(_) | Ok(Err(_)) => break,
            Ok(Ok(n)) => out.extend_from_slice(&buf[..n]),
        }
        let text = String::from_utf8_lossy(&out);
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let len = head
                .lines()
                .find_map(|l| {
                    l.to_lowercase()
                        .strip_prefix("content-length: ")
                        .map(str::to_owned)
                })
                .and_then(|v| v.trim().parse::<usize>().ok());
            if len.is_some_and(|n| body.len() >= n) {
                break;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[tokio::test(flavor = "multi_thread")]
async fn malformed_zenoh_messages_on_every_key_are_counted_and_dropped() {
    use shared::keys::{CommandName, Topic, VesselId};
    let s = setup().await;
    let st = &s.state;
    let zenoh =
        shared::bus::ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![s.endpoint.clone()])
            .config(&[])
            .expect("config");
    let intruder = shared::bus::open(zenoh).await.expect("session");
    let health = intruder
        .declare_subscriber("fleet/wamv-1/health")
        .await
        .expect("subscriber");
    // Wait until this session has found its way to the vessel (gossip tells it where the
    // vessel listens): the vessel's own reports arrive.
    let found = tokio::time::timeout(Duration::from_secs(10), async {
        while let Ok(sample) = health.recv_async().await {
            if shared::codec::decode::<shared::messages::Health>(&sample.payload().to_bytes())
                .is_ok()
            {
                return;
            }
        }
    })
    .await;
    assert!(
        found.is_ok(),
        "the foreign session never reached the vessel"
    );
    let before = snapshot(st).await;
    let (_, row) = call(st, "GET", "/api/vessels/wamv-1", None, None).await;
    let errors_before = row["decode_errors"].as_u64().expect("count");

    let id = VesselId::simulated(0);
    let topics = [
        Topic::State,
        Topic::Detections,
        Topic::Map,
        Topic::Path,
        Topic::Health,
        Topic::Camera(0),
        Topic::Acoustic,
        Topic::Mission,
        Topic::Task,
        Topic::World,
    ];
    let garbage: [&[u8]; 3] = [
        b"{",
        b"\xff\x00\xfe",
        br#"{"schema":1,"kind":"state","seq":"x"}"#,
    ];
    for topic in topics {
        for g in garbage {
            intruder
                .put(shared::keys::telemetry(&id, topic), g.to_vec())
                .await
                .expect("put");
        }
    }
    // Under ids the station does not know, and on keys that are not ours at all.
    let ghost = VesselId::new("ghost-7").expect("id");
    intruder
        .put(shared::keys::telemetry(&ghost, Topic::State), b"{".to_vec())
        .await
        .expect("put");
    intruder
        .put("fleet/%%%/state", b"{".to_vec())
        .await
        .expect("put");
    intruder.put("fleet", b"{".to_vec()).await.expect("put");
    // At the vessel: garbage heartbeats and commands.
    for g in garbage {
        intruder
            .put(shared::keys::heartbeat(&id), g.to_vec())
            .await
            .expect("put");
    }
    for name in CommandName::ALL {
        let replies = intruder
            .get(shared::keys::command(&id, name))
            .payload(b"{".to_vec())
            .timeout(Duration::from_secs(2))
            .await
            .expect("query");
        let reply = replies.recv_async().await.expect("an answer");
        let sample = reply.result().expect("a reply sample");
        let refused =
            shared::codec::decode::<shared::messages::CommandReply>(&sample.payload().to_bytes())
                .expect("a command reply");
        assert!(
            matches!(refused.body, shared::messages::CommandReply::Refused { .. }),
            "{name:?}: {refused:?}"
        );
    }

    // Counted at the station, against the vessel; the stray counted apart; no ghost.
    let start = Instant::now();
    let row = loop {
        let (_, row) = call(st, "GET", "/api/vessels/wamv-1", None, None).await;
        let n = row["decode_errors"].as_u64().expect("count") - errors_before;
        if n >= (topics.len() * garbage.len()) as u64 {
            break row;
        }
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "{n} counted: {row}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(row["health_age_s"].is_number(), "{row}");
    let (_, fleet) = call(st, "GET", "/api/fleet", None, None).await;
    assert_eq!(fleet["strays"]["malformed_from_unknown"], 1, "{fleet}");
    assert_eq!(snapshot(st).await, before, "garbage changed something");

    // Counted at the vessel, which goes on reporting.
    let start = Instant::now();
    loop {
        let sample = tokio::time::timeout(Duration::from_secs(3), health.recv_async())
            .await
            .expect("the vessel still reports")
            .expect("sample");
        // (This session hears its own garbage on `health` too.)
        let Ok(env) =
            shared::codec::decode::<shared::messages::Health>(&sample.payload().to_bytes())
        else {
            continue;
        };
        let h = env.body;
        let r = h.rejected.expect("counts");
        if r.heartbeats >= garbage.len() as u64 && r.commands >= CommandName::ALL.len() as u64 {
            assert!(!h.armed && !h.killed, "{h:?}");
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(5), "{r:?}");
    }
    intruder.close().await.expect("close");
    teardown(s).await;
}
