//! The locked-down deployment (`config/zenoh/secure/`): the station as a TLS router with
//! user/password logins and access control, a vessel logging in as `wamv`, and intruders.
//! The shipped config files are the ones under test; only their certificate paths, port and
//! passwords are replaced with this test's own (certificates made by the shipped
//! `make-certs.sh`, which needs `openssl`).
//!
//! An authenticated `observer` may listen, but its heartbeats (with the kill flag), commands
//! and forged telemetry never reach anyone; a client without a valid login or without TLS
//! cannot even open a session. The shore's own heartbeats and commands still work.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::{TOKEN, call, free_port};
use ground_station::station::{Station, StationConfig};
use ground_station::web::AppState;
use shared::codec::{Envelope, decode, encode, wall_clock_ns};
use shared::keys::{self, CommandName, Topic, VesselId};
use shared::messages::{Command, Health, Heartbeat};
use vessel::services::{FleetOptions, Warp, run_fleet};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// This test's certificates, passwords and port in place of the shipped ones.
struct Deployment {
    dir: PathBuf,
    port: u16,
}

impl Deployment {
    fn new() -> Option<Self> {
        let openssl = std::env::var_os("PATH").is_some_and(|paths| {
            std::env::split_paths(&paths).any(|p| p.join("openssl").is_file())
        });
        if !openssl {
            if std::env::var_os("CI").is_some() {
                panic!("openssl is missing under CI: .ci/run must install it");
            }
            eprintln!("\n*** SKIPPED: openssl not found (apt-get install openssl) ***\n");
            return None;
        }
        // One directory per deployment: the tests of this file run at once in one process.
        static DEPLOYMENTS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = DEPLOYMENTS.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("secure-bus-{}-{n}", std::process::id()));
        let certs = dir.join("certs");
        let made = std::process::Command::new(repo().join("config/zenoh/secure/make-certs.sh"))
            .args(["127.0.0.1", &certs.to_string_lossy()])
            .status()
            .expect("make-certs.sh runs");
        assert!(made.success(), "make-certs.sh failed");
        std::fs::write(
            dir.join("users.txt"),
            "shore:test-shore-pw\nwamv:test-vessel-pw\nobserver:test-observer-pw\n",
        )
        .expect("dictionary");
        Some(Self {
            dir,
            port: free_port(),
        })
    }

    /// A shipped config file with this deployment's paths, port and passwords.
    fn config_file(&self, name: &str) -> PathBuf {
        let text = std::fs::read_to_string(repo().join("config/zenoh/secure").join(name))
            .expect("shipped config");
        let certs = self.dir.join("certs");
        let text = text
            .replace("config/zenoh/secure/certs", &certs.to_string_lossy())
            .replace(
                "config/zenoh/secure/users.txt",
                &self.dir.join("users.txt").to_string_lossy(),
            )
            .replace("127.0.0.1:7447", &format!("127.0.0.1:{}", self.port))
            .replace("change-me-vessel", "test-vessel-pw");
        let out = self.dir.join(name);
        std::fs::write(&out, text).expect("config written");
        out
    }

    /// A client config like the vessel's, logged in as `user` (none if `None`), over `proto`.
    fn client(&self, user: Option<(&str, &str)>, proto: &str) -> zenoh::Config {
        let mut c = zenoh::Config::from_file(self.config_file("vessel-client.json5"))
            .expect("client config");
        let endpoint = format!("[\"{proto}/127.0.0.1:{}\"]", self.port);
        c.insert_json5("connect/endpoints", &endpoint)
            .expect("endpoint");
        let auth = match user {
            Some((u, p)) => format!("{{\"user\":\"{u}\",\"password\":\"{p}\"}}"),
            None => "{}".into(),
        };
        c.insert_json5("transport/auth/usrpwd", &auth)
            .expect("auth");
        c
    }
}

impl Drop for Deployment {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

async fn vessel_health(state: &AppState) -> serde_json::Value {
    call(state, "GET", "/api/vessels/wamv-1", None, None)
        .await
        .1
}

#[tokio::test(flavor = "multi_thread")]
async fn only_the_shore_may_command_and_strangers_cannot_connect() {
    let Some(d) = Deployment::new() else { return };
    let router = zenoh::Config::from_file(d.config_file("shore-router.json5")).expect("router");
    let session = shared::bus::open(router).await.expect("router session");
    let station = Station::start(session, StationConfig::default())
        .await
        .expect("station");
    let state = AppState {
        station,
        operator_token: TOKEN.into(),
    };
    let mut options = FleetOptions::new(1);
    options.warp = Warp::Factor(1.0);
    options.zenoh.config_file = Some(d.config_file("vessel-client.json5"));
    let stop = Arc::new(AtomicBool::new(false));
    let fleet = tokio::spawn(run_fleet(options, stop.clone()));

    // The vessel logs in over TLS and the shore's heartbeats and commands reach it.
    let start = Instant::now();
    loop {
        let v = vessel_health(&state).await;
        if v["heartbeat_age_s"].as_f64().is_some_and(|a| a < 0.5) && v["north_m"].is_number() {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no vessel: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (status, body) = call(&state, "POST", "/api/vessels/wamv-1/arm", Some(TOKEN), None).await;
    assert_eq!(status, StatusCode::OK, "the shore arms: {body}");

    // An authenticated observer may listen...
    let observer = zenoh::open(d.client(Some(("observer", "test-observer-pw")), "tls"))
        .await
        .expect("the observer logs in");
    let health = observer
        .declare_subscriber(keys::telemetry(&VesselId::simulated(0), Topic::Health))
        .await
        .expect("subscriber");
    let sample = tokio::time::timeout(Duration::from_secs(5), health.recv_async())
        .await
        .expect("the observer hears the vessel")
        .expect("sample");
    assert!(decode::<Health>(&sample.payload().to_bytes()).is_ok());

    // ...but not command: e-stop heartbeats, commands and forged telemetry go nowhere.
    let id = VesselId::simulated(0);
    for seq in 0..20u64 {
        let now = wall_clock_ns();
        let kill = Heartbeat {
            station: "intruder".into(),
            kill: true,
            bulk_backoff: 0,
        };
        let bytes = encode(&Envelope::new(seq, now, now, kill)).expect("encodes");
        observer
            .put(keys::heartbeat(&id), bytes)
            .await
            .expect("put leaves the intruder");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    for (name, command) in [
        (CommandName::Estop, Command::Estop),
        (CommandName::Arm, Command::Arm),
    ] {
        let now = wall_clock_ns();
        let bytes = encode(&Envelope::new(1, now, now, command)).expect("encodes");
        let replies = observer
            .get(keys::command(&id, name))
            .payload(bytes)
            .timeout(Duration::from_secs(1))
            .await
            .expect("query leaves the intruder");
        assert!(
            replies.recv_async().await.is_err(),
            "{name:?} from the observer was answered"
        );
    }
    // Telemetry under the vessel's name, and a stand-in vessel's liveliness token.
    let errors_before = vessel_health(&state).await["decode_errors"].clone();
    for _ in 0..5 {
        observer
            .put(
                keys::telemetry(&id, Topic::State),
                b"{\"forged\":true}".to_vec(),
            )
            .await
            .expect("put leaves the intruder");
    }
    let _token = observer
        .liveliness()
        .declare_token(keys::alive(&VesselId::simulated(7)))
        .await
        .expect("token");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let v = vessel_health(&state).await;
    assert_eq!(
        v["decode_errors"], errors_before,
        "forged telemetry arrived: {v}"
    );
    let (_, listed) = call(&state, "GET", "/api/fleet", None, None).await;
    assert_eq!(
        listed["vessels"].as_array().map(Vec::len),
        Some(1),
        "{listed}"
    );
    assert_eq!(
        v["armed"], true,
        "an intruder's kill heartbeats were obeyed: {v}"
    );
    assert_eq!(v["killed"], false, "{v}");

    // Logins that fail, and clear TCP to a TLS listener, get no session at all.
    for (what, config) in [
        ("no login", d.client(None, "tls")),
        (
            "a wrong password",
            d.client(Some(("shore", "guess")), "tls"),
        ),
        ("an unknown user", d.client(Some(("mallory", "x")), "tls")),
        (
            "no TLS",
            d.client(Some(("observer", "test-observer-pw")), "tcp"),
        ),
    ] {
        match zenoh::open(config).await {
            Err(_) => {}
            Ok(s) => {
                // Some failures surface only as no route: nothing may reach the vessel.
                let now = wall_clock_ns();
                let bytes = encode(&Envelope::new(1, now, now, Command::Estop)).expect("encodes");
                let replies = s
                    .get(keys::command(&id, CommandName::Estop))
                    .payload(bytes)
                    .timeout(Duration::from_secs(1))
                    .await
                    .expect("query");
                assert!(replies.recv_async().await.is_err(), "{what}: answered");
                let _ = s.close().await;
            }
        }
    }
    let v = vessel_health(&state).await;
    assert_eq!(v["armed"], true, "{v}");

    // The shore's own e-stop still works.
    let (status, body) = call(&state, "POST", "/api/vessels/wamv-1/estop", None, None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let start = Instant::now();
    while vessel_health(&state).await["killed"] != true {
        assert!(
            start.elapsed() < Duration::from_secs(3),
            "the shore's e-stop did not kill"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    observer.close().await.expect("close");
    stop.store(true, Ordering::Relaxed);
    fleet.await.expect("fleet task").expect("fleet ran");
    state.station.close().await;
}

/// The payload of message `seq` in direction `dir`: every byte depends on both, so a message
/// cut, spliced or delivered twice does not pass for another.
fn duplex_payload(dir: u8, seq: u32, len: usize) -> Vec<u8> {
    let mut state = u64::from(seq) << 8 | u64::from(dir);
    (0..len)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 56) as u8
        })
        .collect()
}

/// Both directions of one TLS link at once, as every zenoh link runs (its RX task reads while
/// its TX task writes), with both sides sending as fast as the link takes it (congestion
/// control `Block`: nothing may drop). Every message must arrive, in order, byte for byte, and
/// neither direction may stall. The published zenoh-link-tls 1.10.2 let the two directions
/// race on one rustls connection; against it this test failed in each of 15 runs, a message
/// lost within the first 150 of one direction or the other (and once, in CI, the race crashed
/// this binary). Our patched copy (third_party/zenoh-link-tls/PATCHED.md) passes.
#[tokio::test(flavor = "multi_thread")]
async fn a_tls_link_carries_both_directions_at_once_intact() {
    use zenoh::qos::CongestionControl;
    const MESSAGES: u32 = 600;
    const LEN: usize = 48 * 1024;
    let Some(d) = Deployment::new() else { return };
    let router = zenoh::Config::from_file(d.config_file("shore-router.json5")).expect("router");
    let shore = shared::bus::open(router).await.expect("router session");
    let vessel = zenoh::open(d.client(Some(("wamv", "test-vessel-pw")), "tls"))
        .await
        .expect("the vessel logs in");
    let (up, down) = ("duplex-test/up", "duplex-test/down");
    let shore_hears = shore.declare_subscriber(up).await.expect("subscriber");
    let vessel_hears = vessel.declare_subscriber(down).await.expect("subscriber");
    // Each side sends a probe until the other hears one, so the routes exist before the
    // counted messages go.
    let start = Instant::now();
    for (from, key, to) in [(&vessel, up, &shore_hears), (&shore, down, &vessel_hears)] {
        loop {
            from.put(key, vec![0xff]).await.expect("probe");
            if let Ok(Ok(s)) =
                tokio::time::timeout(Duration::from_millis(200), to.recv_async()).await
            {
                assert_eq!(s.payload().to_bytes().as_ref(), [0xff]);
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "no route on {key}"
            );
        }
    }
    // Drain probes still in flight.
    tokio::time::sleep(Duration::from_millis(300)).await;
    while shore_hears.try_recv().ok().flatten().is_some() {}
    while vessel_hears.try_recv().ok().flatten().is_some() {}

    // A put under `Block` waits, on its thread, for room in the link's queue: the senders run
    // on threads of their own, or they would hold the runtime's workers that the receivers
    // need, and the test would deadlock on its own scheduling.
    let send = |session: zenoh::Session, key: &'static str, dir: u8| {
        tokio::task::spawn_blocking(move || {
            use zenoh::Wait;
            let publisher = session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Block)
                .wait()
                .expect("publisher");
            for seq in 0..MESSAGES {
                publisher
                    .put(duplex_payload(dir, seq, LEN))
                    .wait()
                    .expect("put");
            }
        })
    };
    let receive = |subscriber: zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >,
                   dir: u8| {
        tokio::spawn(async move {
            for seq in 0..MESSAGES {
                let sample = tokio::time::timeout(Duration::from_secs(60), subscriber.recv_async())
                    .await
                    .unwrap_or_else(|_| panic!("direction {dir} stalled before message {seq}"))
                    .expect("sample");
                let bytes = sample.payload().to_bytes();
                if bytes.as_ref() != duplex_payload(dir, seq, LEN).as_slice() {
                    let other = (0..MESSAGES)
                        .find(|&k| bytes.as_ref() == duplex_payload(dir, k, LEN).as_slice());
                    panic!(
                        "direction {dir}: message {seq} is not the one sent: {} bytes, {}",
                        bytes.len(),
                        other.map_or("not any message sent".into(), |k| format!("message {k}"))
                    );
                }
            }
        })
    };
    let tasks = [
        receive(shore_hears, 0),
        receive(vessel_hears, 1),
        send(vessel.clone(), up, 0),
        send(shore.clone(), down, 1),
    ];
    for t in tasks {
        t.await.expect("a direction failed");
    }
    vessel.close().await.expect("close");
    shore.close().await.expect("close");
}
