//! Recorded sensor sequences: what a simulated vessel's sensors delivered, from the moment its
//! navigation filter started, with the filter's starting state. The reference test replays one
//! against filterpy, and `vessel bench` times the filter on one (and has filterpy time the
//! same readings). The JSON form is the one `vessel/tests/data/make_ukf_reference.py` reads.

use nalgebra::Vector3;
use serde_json::{Value, json};
use shared::geodesy::Geodetic;
use shared::messages::Command;
use shared::mission::{LocalWaypoint, MissionSpec, Waypoint};

use super::models::{NAV_STATES, NavCovariance, NavState};
use super::navigator::Navigator;
use super::ukf::SigmaParams;
use crate::config::VesselConfig;
use crate::sim::environment::EnvironmentConfig;
use crate::sim::headless::HeadlessVessel;
use crate::sim::sensors::{GpsFix, ImuReading, MagReading, Readings};
use crate::sim::world::WorldSpec;

/// A recorded sequence.
#[derive(Debug, Clone)]
pub struct Sequence {
    /// When the filter started, s.
    pub start_time_s: f64,
    /// Its initial state.
    pub start_x: NavState,
    /// Its initial covariance.
    pub start_p: NavCovariance,
    /// Every reading after the start, one per entry, in delivery order.
    pub readings: Vec<Readings>,
}

/// A navigation filter configured as `config`'s, in `world`.
pub fn navigator(config: &VesselConfig, world: &WorldSpec) -> Navigator {
    Navigator::new(
        config.estimator,
        config.sensors.imu_mount(),
        config.sensors.landmarks.camera(),
        Vector3::from(world.file().magnetic_field_ned_ut),
        Geodetic::from(world.file().datum),
    )
}

/// Feed one step's readings, as the stack does.
pub fn feed(nav: &mut Navigator, r: &Readings) {
    nav.on_readings(r);
}

/// The weather the recorded sequences (and the estimator's tests) sail in: 4 m/s of wind
/// with gusts and a 0.22 m/s current.
pub fn breeze() -> EnvironmentConfig {
    EnvironmentConfig {
        current_north_mps: 0.1,
        current_east_mps: 0.2,
        wind_speed_mps: 4.0,
        wind_from_deg: 200.0,
        gust_std_mps: 1.0,
        gust_direction_std_deg: 10.0,
        gust_time_constant_s: 8.0,
    }
}

/// Record `seconds` of a vessel (default config, default world, a breeze) setting off on a
/// leg to a waypoint 14 m away, so the sequence holds a turn and an acceleration.
pub fn record(seconds: f64, seed: u64) -> anyhow::Result<Sequence> {
    let config = VesselConfig::default();
    let world = WorldSpec::default_world();
    let mut v = HeadlessVessel::new(world.clone(), breeze(), config.clone().validate()?, seed)?;
    v.command(&Command::Arm)?;
    let q = v.navigation().q;
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: vec![Waypoint::Local(LocalWaypoint {
                north_m: q.x + 8.0,
                east_m: q.y + 12.0,
                yaw_rad: None,
            })],
        },
    })?;
    let mut nav = navigator(&config, &world);
    let mut start = None;
    let mut readings = Vec::new();
    v.run_for(seconds, |v| {
        let r = v.last_readings();
        if nav.initialised() {
            for one in split(&r) {
                readings.push(one);
            }
            feed(&mut nav, &r);
        } else {
            feed(&mut nav, &r);
            if let Some((x, p)) = nav.estimate() {
                start = Some((nav.time_s(), *x, *p));
            }
        }
    });
    let (start_time_s, start_x, start_p) =
        start.ok_or_else(|| anyhow::anyhow!("the filter never started"))?;
    Ok(Sequence {
        start_time_s,
        start_x,
        start_p,
        readings,
    })
}

/// One step's readings as single-reading entries, in feeding order.
fn split(r: &Readings) -> Vec<Readings> {
    let mut out = Vec::new();
    if r.mag.is_some() {
        out.push(Readings {
            mag: r.mag,
            ..Readings::default()
        });
    }
    if r.imu.is_some() {
        out.push(Readings {
            imu: r.imu,
            ..Readings::default()
        });
    }
    if r.gps.is_some() {
        out.push(Readings {
            gps: r.gps,
            ..Readings::default()
        });
    }
    out
}

fn v3(v: &Value) -> Option<Vector3<f64>> {
    let a = v.as_array()?;
    (a.len() == 3).then_some(())?;
    Some(Vector3::new(a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?))
}

impl Sequence {
    /// The JSON the reference script reads, with `config`'s tuning and `world`'s site.
    pub fn to_json(&self, config: &VesselConfig, world: &WorldSpec) -> Value {
        let d = world.file().datum;
        let e = config.estimator;
        let p = SigmaParams::default();
        let mut readings = Vec::with_capacity(self.readings.len());
        for r in &self.readings {
            if let Some(m) = r.mag {
                readings
                    .push(json!({"kind": "mag", "t": m.time_s, "field": m.field_ut.as_slice()}));
            }
            if let Some(i) = r.imu {
                readings.push(json!({"kind": "imu", "t": i.time_s, "acc": i.accel_mps2.as_slice(), "gyro": i.gyro_radps.as_slice()}));
            }
            if let Some(g) = r.gps {
                readings.push(json!({"kind": "gps", "t": g.time_s, "lat": g.lat_rad, "lon": g.lon_rad, "h": g.height_m}));
            }
        }
        json!({
            "datum": {"lat_rad": d.lat_deg.to_radians(), "lon_rad": d.lon_deg.to_radians(), "height_m": d.height_m},
            "field_ned_ut": world.file().magnetic_field_ned_ut,
            "lever_arm_m": config.sensors.imu.lever_arm_m,
            "estimator": {
                "linear_jerk_std_mps3": e.process.linear_jerk_std_mps3,
                "angular_accel_std_radps2": e.process.angular_accel_std_radps2,
                "gyro_bias_walk_radps_per_sqrt_s": e.process.gyro_bias_walk_radps_per_sqrt_s,
                "accel_std_mps2": e.accel_std_mps2,
                "gyro_std_radps": e.gyro_std_radps,
                "mag_std_ut": e.mag_std_ut,
                "gps_horizontal_std_m": e.gps_horizontal_std_m,
                "gps_vertical_std_m": e.gps_vertical_std_m,
            },
            "sigma": {"alpha": p.alpha, "beta": p.beta, "kappa": p.kappa},
            "start": {
                "time_s": self.start_time_s,
                "x": self.start_x.as_slice(),
                "p": (0..NAV_STATES).map(|i| self.start_p.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
            },
            "readings": readings,
        })
    }

    /// Read the JSON form back.
    pub fn from_json(v: &Value) -> anyhow::Result<Self> {
        let bad = || anyhow::anyhow!("malformed sensor sequence");
        let start = &v["start"];
        let xs = start["x"].as_array().ok_or_else(bad)?;
        anyhow::ensure!(
            xs.len() == NAV_STATES,
            "start state has {} entries",
            xs.len()
        );
        let start_x = NavState::from_iterator(xs.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)));
        let start_p = NavCovariance::from_fn(|i, j| start["p"][i][j].as_f64().unwrap_or(f64::NAN));
        anyhow::ensure!(
            start_x.iter().chain(start_p.iter()).all(|x| x.is_finite()),
            "start state or covariance is not finite"
        );
        let mut readings = Vec::new();
        for r in v["readings"].as_array().ok_or_else(bad)? {
            let t = r["t"].as_f64().ok_or_else(bad)?;
            let mut out = Readings::default();
            match r["kind"].as_str().ok_or_else(bad)? {
                "imu" => {
                    out.imu = Some(ImuReading {
                        time_s: t,
                        accel_mps2: v3(&r["acc"]).ok_or_else(bad)?,
                        gyro_radps: v3(&r["gyro"]).ok_or_else(bad)?,
                    })
                }
                "mag" => {
                    out.mag = Some(MagReading {
                        time_s: t,
                        field_ut: v3(&r["field"]).ok_or_else(bad)?,
                    })
                }
                "gps" => {
                    out.gps = Some(GpsFix {
                        time_s: t,
                        lat_rad: r["lat"].as_f64().ok_or_else(bad)?,
                        lon_rad: r["lon"].as_f64().ok_or_else(bad)?,
                        height_m: r["h"].as_f64().ok_or_else(bad)?,
                    })
                }
                k => anyhow::bail!("unknown reading kind {k:?}"),
            }
            readings.push(out);
        }
        Ok(Self {
            start_time_s: start["time_s"].as_f64().ok_or_else(bad)?,
            start_x,
            start_p,
            readings,
        })
    }

    /// A navigation filter at the sequence's start.
    pub fn started_navigator(&self, config: &VesselConfig, world: &WorldSpec) -> Navigator {
        let mut nav = navigator(config, world);
        nav.start_at(self.start_time_s, self.start_x, self.start_p);
        nav
    }
}
