//! The navigation filter against an independent UKF: filterpy's `UnscentedKalmanFilter` with
//! the same models written again in numpy, the same sigma-point parameters, tuning and gate,
//! run over a sensor sequence recorded from the simulator (`data/nav_sequence.json`) by
//! `data/make_ukf_reference.py` into `data/nav_filterpy.json`.
//!
//! Regenerate: `cargo test -p vessel --test ukf_reference -- --ignored record_sequence`, then
//! `python3 vessel/tests/data/make_ukf_reference.py` (pip install filterpy numpy scipy).

use serde_json::Value;
use vessel::config::VesselConfig;
use vessel::estimation::models::NAV_STATES;
use vessel::estimation::sequence::{Sequence, feed, record};
use vessel::kinematics::wrap_angle;
use vessel::sim::world::WorldSpec;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

#[test]
#[ignore = "regenerates the committed sequence"]
fn record_sequence() {
    let sequence = record(20.0, 11).expect("records");
    let json = sequence.to_json(&VesselConfig::default(), &WorldSpec::default_world());
    std::fs::write(
        format!("{DATA}/nav_sequence.json"),
        serde_json::to_string(&json).expect("json"),
    )
    .expect("write");
    eprintln!("wrote {DATA}/nav_sequence.json; now run make_ukf_reference.py");
}

fn load(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(format!("{DATA}/{name}")).expect(name))
        .expect("json")
}

#[test]
fn recorded_sequence_matches_filterpy() {
    let sequence = Sequence::from_json(&load("nav_sequence.json")).expect("sequence");
    let reference = load("nav_filterpy.json");
    let mut nav = sequence.started_navigator(&VesselConfig::default(), &WorldSpec::default_world());
    let checkpoints = reference["checkpoints"].as_array().expect("checkpoints");
    let mut k = 0;
    let (mut worst_x, mut worst_p) = (0.0f64, 0.0f64);
    for r in &sequence.readings {
        feed(&mut nav, r);
        if r.gps.is_some() {
            let c = &checkpoints[k];
            k += 1;
            let (x, p) = nav.estimate().expect("running");
            for i in 0..NAV_STATES {
                let xr = c["x"][i].as_f64().expect("x");
                let d = if (3..6).contains(&i) {
                    wrap_angle(x[i] - xr)
                } else {
                    x[i] - xr
                };
                worst_x = worst_x.max(d.abs());
                let pr = c["p_diag"][i].as_f64().expect("p");
                worst_p = worst_p.max(((p[(i, i)] - pr) / pr).abs());
            }
        }
    }
    let stats = nav.stats();
    eprintln!(
        "{k} checkpoints: worst state difference {worst_x:.3e}, worst relative covariance difference {worst_p:.3e}; {stats:?}"
    );
    assert_eq!(k, checkpoints.len(), "every checkpoint compared");
    assert!(k > 150);
    // Both gate, and reject the same readings.
    let rej = &reference["rejected"];
    assert_eq!(
        [
            stats.imu.rejected,
            stats.magnetometer.rejected,
            stats.gps.rejected
        ],
        [&rej["imu"], &rej["mag"], &rej["gps"]].map(|v| v.as_u64().expect("count")),
    );
    assert!(worst_x < 1e-7, "state differs by {worst_x}");
    assert!(worst_p < 1e-6, "covariance differs by {worst_p}");
}
