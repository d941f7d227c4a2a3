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
        let dir = std::env::temp_dir().join(format!("secure-bus-{}", std::process::id()));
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
