//! The navigation filter against an independent UKF: filterpy's `UnscentedKalmanFilter` with
//! the same models written again in numpy, the same sigma-point parameters and tuning, run
//! over a sensor sequence recorded from the simulator (`data/nav_sequence.json`) by
//! `data/make_ukf_reference.py` into `data/nav_filterpy.json`.
//!
//! Regenerate: `cargo test -p vessel --test ukf_reference -- --ignored record_sequence`, then
//! `python3 vessel/tests/data/make_ukf_reference.py` (pip install filterpy==1.4.* or 2.*
//! numpy scipy).

use nalgebra::Vector3;
use serde_json::{Value, json};
use shared::geodesy::Geodetic;
use shared::messages::Command;
use shared::mission::{LocalWaypoint, MissionSpec, Waypoint};
use vessel::config::VesselConfig;
use vessel::estimation::models::{NAV_STATES, NavCovariance, NavState};
use vessel::estimation::navigator::Navigator;
use vessel::estimation::ukf::SigmaParams;
use vessel::kinematics::wrap_angle;
use vessel::sim::environment::EnvironmentConfig;
use vessel::sim::headless::HeadlessVessel;
use vessel::sim::sensors::{GpsFix, ImuReading, MagReading, Readings};
use vessel::sim::world::WorldSpec;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn navigator(config: &VesselConfig, world: &WorldSpec) -> Navigator {
    Navigator::new(
        config.estimator,
        config.sensors.imu_mount(),
        Vector3::from(world.file().magnetic_field_ned_ut),
        Geodetic::from(world.file().datum),
    )
}

fn v3(v: &Value) -> Vector3<f64> {
    Vector3::from_iterator(
        v.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("number")),
    )
}

fn readings(sequence: &Value) -> Vec<Readings> {
    sequence["readings"]
        .as_array()
        .expect("readings")
        .iter()
        .map(|r| {
            let t = r["t"].as_f64().expect("t");
            let mut out = Readings::default();
            match r["kind"].as_str().expect("kind") {
                "imu" => {
                    out.imu = Some(ImuReading {
                        time_s: t,
                        accel_mps2: v3(&r["acc"]),
                        gyro_radps: v3(&r["gyro"]),
                    })
                }
                "mag" => {
                    out.mag = Some(MagReading {
                        time_s: t,
                        field_ut: v3(&r["field"]),
                    })
                }
                "gps" => {
                    out.gps = Some(GpsFix {
                        time_s: t,
                        lat_rad: r["lat"].as_f64().expect("lat"),
                        lon_rad: r["lon"].as_f64().expect("lon"),
                        height_m: r["h"].as_f64().expect("h"),
                    })
                }
                k => panic!("unknown reading {k}"),
            }
            out
        })
        .collect()
}

fn feed(nav: &mut Navigator, r: &Readings) {
    // The stack's order: magnetometer, IMU, GPS.
    if let Some(m) = &r.mag {
        nav.on_mag(m);
    }
    if let Some(i) = &r.imu {
        nav.on_imu(i);
    }
    if let Some(g) = &r.gps {
        nav.on_gps(g);
    }
}

/// Record 20 s of a vessel turning and accelerating through a chop, and the filter's start.
#[test]
#[ignore = "regenerates the committed sequence"]
fn record_sequence() {
    let config = VesselConfig::default();
    let world = WorldSpec::default_world();
    let env = EnvironmentConfig {
        current_north_mps: 0.1,
        current_east_mps: 0.2,
        wind_speed_mps: 4.0,
        wind_from_deg: 200.0,
        gust_std_mps: 1.0,
        gust_direction_std_deg: 10.0,
        gust_time_constant_s: 8.0,
    };
    let mut v = HeadlessVessel::new(
        world.clone(),
        env,
        config.clone().validate().expect("valid"),
        11,
    )
    .expect("stack");
    v.command(&Command::Arm).expect("arm");
    let q = v.navigation().q;
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: vec![Waypoint::Local(LocalWaypoint {
                north_m: q.x + 8.0,
                east_m: q.y + 12.0,
                yaw_rad: None,
            })],
        },
    })
    .expect("mission");
    let mut recorded = Vec::new();
    let mut nav = navigator(&config, &world);
    let mut start = None;
    v.run_for(20.0, |v| {
        let r = v.last_readings();
        let was = nav.initialised();
        feed(&mut nav, &r);
        if !was && nav.initialised() {
            let (x, p) = nav.estimate().expect("started");
            start = Some(json!({
                "time_s": nav.time_s(),
                "x": x.as_slice(),
                "p": (0..NAV_STATES).map(|i| p.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
            }));
            return;
        }
        if !nav.initialised() {
            return;
        }
        if let Some(m) = r.mag {
            recorded.push(json!({"kind": "mag", "t": m.time_s, "field": m.field_ut.as_slice()}));
        }
        if let Some(i) = r.imu {
            recorded.push(json!({"kind": "imu", "t": i.time_s, "acc": i.accel_mps2.as_slice(), "gyro": i.gyro_radps.as_slice()}));
        }
        if let Some(g) = r.gps {
            recorded.push(json!({"kind": "gps", "t": g.time_s, "lat": g.lat_rad, "lon": g.lon_rad, "h": g.height_m}));
        }
    });
    let d = world.file().datum;
    let e = config.estimator;
    let p = SigmaParams::default();
    let sequence = json!({
        "datum": {"lat_rad": d.lat_deg.to_radians(), "lon_rad": d.lon_deg.to_radians(), "height_m": d.height_m},
        "field_ned_ut": world.file().magnetic_field_ned_ut,
        "lever_arm_m": config.sensors.imu.lever_arm_m,
        "estimator": {
            "linear_accel_std_mps2": e.process.linear_accel_std_mps2,
            "angular_accel_std_radps2": e.process.angular_accel_std_radps2,
            "gyro_bias_walk_radps_per_sqrt_s": e.process.gyro_bias_walk_radps_per_sqrt_s,
            "accel_std_mps2": e.accel_std_mps2,
            "gyro_std_radps": e.gyro_std_radps,
            "mag_std_ut": e.mag_std_ut,
            "gps_horizontal_std_m": e.gps_horizontal_std_m,
            "gps_vertical_std_m": e.gps_vertical_std_m,
        },
        "sigma": {"alpha": p.alpha, "beta": p.beta, "kappa": p.kappa},
        "start": start.expect("the filter started"),
        "readings": recorded,
    });
    std::fs::write(
        format!("{DATA}/nav_sequence.json"),
        serde_json::to_string(&sequence).expect("json"),
    )
    .expect("write");
    eprintln!("wrote {DATA}/nav_sequence.json; now run make_ukf_reference.py");
}

#[test]
fn recorded_sequence_matches_filterpy() {
    let sequence: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{DATA}/nav_sequence.json")).expect("sequence"),
    )
    .expect("json");
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{DATA}/nav_filterpy.json")).expect("reference"),
    )
    .expect("json");
    let config = VesselConfig::default();
    let world = WorldSpec::default_world();
    let mut nav = navigator(&config, &world);
    let start = &sequence["start"];
    let x0 = NavState::from_iterator(
        start["x"]
            .as_array()
            .expect("x")
            .iter()
            .map(|v| v.as_f64().expect("number")),
    );
    let p0 = NavCovariance::from_fn(|i, j| start["p"][i][j].as_f64().expect("number"));
    nav.start_at(start["time_s"].as_f64().expect("t"), x0, p0);
    let checkpoints = reference["checkpoints"].as_array().expect("checkpoints");
    let mut k = 0;
    let (mut worst_x, mut worst_p) = (0.0f64, 0.0f64);
    for r in readings(&sequence) {
        feed(&mut nav, &r);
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
