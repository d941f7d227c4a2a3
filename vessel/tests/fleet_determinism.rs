//! `vessel sim` is deterministic for a seed: two runs with the same seed publish the same
//! states (compared message by message, by sequence number, as a Zenoh subscriber receives
//! them), and another seed does not.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use shared::bus::ZenohArgs;
use shared::codec::decode;
use shared::messages::VesselState;
use vessel::services::{FleetOptions, Warp, run_fleet};

type States = BTreeMap<(String, u64), VesselState>;

async fn run(seed: u64) -> States {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let observer = shared::bus::open(
        ZenohArgs::loopback(vec![endpoint.clone()], vec![])
            .config(&[])
            .expect("config"),
    )
    .await
    .expect("observer");
    let states: Arc<Mutex<States>> = Arc::default();
    let sink = states.clone();
    let _sub = observer
        .declare_subscriber("fleet/*/state")
        .callback(move |s| {
            let env = decode::<VesselState>(&s.payload().to_bytes()).expect("valid state");
            let key = (s.key_expr().as_str().to_owned(), env.seq);
            sink.lock().expect("lock").insert(key, env.body);
        })
        .await
        .expect("subscriber");
    let mut options = FleetOptions::new(2);
    options.seed = seed;
    // Fast but paced, so no sample is dropped on the way.
    options.warp = Warp::Factor(50.0);
    options.duration_s = Some(20.0);
    options.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    run_fleet(options, Arc::new(AtomicBool::new(false)))
        .await
        .expect("fleet runs");
    tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    observer.close().await.expect("close");
    states.lock().expect("lock").clone()
}

#[tokio::test(flavor = "multi_thread")]
async fn same_seed_same_states_other_seed_other_states() {
    let a = run(11).await;
    let b = run(11).await;
    let c = run(12).await;
    let common: Vec<_> = a.keys().filter(|k| b.contains_key(*k)).collect();
    assert!(
        common.len() > 300,
        "only {} states seen in both runs",
        common.len()
    );
    for k in &common {
        assert_eq!(a[*k], b[*k], "{k:?} differs between two runs of seed 11");
    }
    // The wind gusts differ with the seed, so the drift does too.
    let last = common.last().expect("some");
    assert_ne!(
        a[*last], c[*last],
        "seed 12 gave the same state as seed 11 at {last:?}"
    );
}
