//! Simulated sensors, each with a rate, noise, bias and latency from config and its own seeded
//! generator: a 3-axis accelerometer and gyro (the IMU at point M, with the lever-arm and
//! gravity terms of eq. 27 and the constant gyro bias of eq. 31), a magnetometer in the world's
//! field (eq. 32), and a GPS receiver giving geodetic latitude, longitude and height (eq. 40,
//! through the WGS-84 conversion of `shared`) with PPP-grade noise and dropouts.
//!
//! The truth they measure is the planar hull motion with the wave-driven roll, pitch and heave
//! of [`super::waves`] laid over it: a full 6-DOF η and ν. Accelerations come from differencing
//! the true velocities between samples, so the accelerometer sees every acceleration the
//! simulated hull makes, including the ω̇ × r term the estimator's model treats as noise.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use shared::geodesy::{LocalNed, Ned, ecef_to_geodetic};

use super::waves::WaveState;
use super::world::SimVessel;
use crate::estimation::models::{
    CameraMount, GRAVITY_MPS2, ImuMount, NavState, landmark_bearing, rotation_nb,
};
use crate::kinematics::skew;

/// The inertial measurement unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSensorConfig {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Accelerometer white noise σ per sample, m/s².
    pub accel_noise_std_mps2: f64,
    /// Gyro white noise σ per sample, rad/s.
    pub gyro_noise_std_radps: f64,
    /// σ of the constant gyro bias drawn per run and axis, rad/s.
    pub gyro_bias_std_radps: f64,
    /// r_{M/B}^b: where the IMU sits relative to the body origin, m.
    pub lever_arm_m: [f64; 3],
    /// Delivery delay, s.
    pub latency_s: f64,
}

impl Default for ImuSensorConfig {
    /// A MEMS IMU of the class the paper's vessel carried, 100 Hz, mounted in the electronics
    /// box half a metre ahead of and above the body origin.
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            accel_noise_std_mps2: 0.03,
            gyro_noise_std_radps: 0.003,
            gyro_bias_std_radps: 0.005,
            lever_arm_m: [0.5, 0.0, -0.6],
            latency_s: 0.0,
        }
    }
}

/// The magnetometer (collocated with the IMU).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagnetometerConfig {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// White noise σ per axis, µT.
    pub noise_std_ut: f64,
    /// Delivery delay, s.
    pub latency_s: f64,
}

impl Default for MagnetometerConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            noise_std_ut: 0.3,
            latency_s: 0.0,
        }
    }
}

/// The GPS receiver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    /// Fix rate, Hz.
    pub rate_hz: f64,
    /// Horizontal σ per axis, m (PPP grade: about 0.1 m).
    pub horizontal_std_m: f64,
    /// Vertical σ, m.
    pub vertical_std_m: f64,
    /// Dropouts start at this rate, per second.
    pub dropouts_per_s: f64,
    /// Mean dropout length, s (exponentially distributed).
    pub dropout_mean_s: f64,
    /// Delivery delay, s.
    pub latency_s: f64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            horizontal_std_m: 0.1,
            vertical_std_m: 0.2,
            dropouts_per_s: 1.0 / 300.0,
            dropout_mean_s: 2.0,
            latency_s: 0.0,
        }
    }
}

/// Bearings to known landmarks (the world's buoys and totems) from the forward camera: a
/// stand-in for the vision stage (issue 5), which will produce the same readings from images.
/// Data association is given (the simulator knows which buoy it sees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LandmarkSensorConfig {
    /// Sample rate, Hz (0 turns the sensor off).
    pub rate_hz: f64,
    /// Landmarks further than this are not seen, m.
    pub range_m: f64,
    /// Half the camera's horizontal and vertical field of view, degrees.
    pub half_fov_deg: f64,
    /// σ of each component of the measured unit vector (≈ rad of bearing).
    pub bearing_std: f64,
    /// The camera's optical centre r_{C/B}^b, m (it looks along the bow).
    pub camera_position_m: [f64; 3],
}

impl Default for LandmarkSensorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            range_m: 40.0,
            half_fov_deg: 35.0,
            bearing_std: 0.005,
            camera_position_m: [1.5, 0.0, -1.2],
        }
    }
}

impl LandmarkSensorConfig {
    /// The camera the bearings are measured in.
    pub fn camera(&self) -> CameraMount {
        CameraMount::looking(0.0, Vector3::from(self.camera_position_m))
    }
}

/// Every sensor of a vessel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Accelerometer and gyro.
    pub imu: ImuSensorConfig,
    /// Magnetometer.
    pub magnetometer: MagnetometerConfig,
    /// GPS.
    pub gps: GpsConfig,
    /// Landmark bearings.
    pub landmarks: LandmarkSensorConfig,
}

impl SensorsConfig {
    /// The IMU mount the estimator should assume (axes aligned with the body).
    pub fn imu_mount(&self) -> ImuMount {
        ImuMount {
            rotation_mb: Matrix3::identity(),
            lever_arm_m: Vector3::from(self.imu.lever_arm_m),
        }
    }
}

/// One IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// When it was measured, s.
    pub time_s: f64,
    /// Specific force in IMU axes, m/s².
    pub accel_mps2: Vector3<f64>,
    /// Angular rate in IMU axes, rad/s.
    pub gyro_radps: Vector3<f64>,
}

/// One magnetometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagReading {
    /// When it was measured, s.
    pub time_s: f64,
    /// Field in IMU axes, µT.
    pub field_ut: Vector3<f64>,
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// When it was measured, s.
    pub time_s: f64,
    /// Geodetic latitude, rad.
    pub lat_rad: f64,
    /// Longitude, rad.
    pub lon_rad: f64,
    /// Height above the ellipsoid, m.
    pub height_m: f64,
}

/// A bearing to a known landmark (eq. 41).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkBearing {
    /// When it was measured, s.
    pub time_s: f64,
    /// Where the landmark is, NED m.
    pub landmark_ned_m: Vector3<f64>,
    /// The measured unit vector from the camera to it, camera axes (with noise).
    pub bearing: Vector3<f64>,
}

/// At most this many landmark bearings per sample (the nearest in view).
pub const MAX_LANDMARKS_PER_SAMPLE: usize = 4;

/// What the sensors delivered at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readings {
    /// An IMU sample, if one was delivered.
    pub imu: Option<ImuReading>,
    /// A magnetometer sample.
    pub mag: Option<MagReading>,
    /// A GPS fix.
    pub gps: Option<GpsFix>,
    /// Bearings to landmarks in view.
    pub landmarks: [Option<LandmarkBearing>; MAX_LANDMARKS_PER_SAMPLE],
}

/// The true 6-DOF motion of a simulated vessel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueMotion {
    /// η = (N, E, D, φ, θ, ψ).
    pub eta: [f64; 6],
    /// Velocity over ground in NED, m/s.
    pub velocity_ned_mps: Vector3<f64>,
    /// Body angular velocity ω, rad/s.
    pub omega_radps: Vector3<f64>,
}

impl TrueMotion {
    /// The hull's planar motion with the waves laid over it.
    pub fn of(sim: &SimVessel, waves: &WaveState, current_ned: (f64, f64)) -> Self {
        let planar = sim.planar_motion(current_ned);
        let (phi, phi_dot, _) = waves.roll;
        let (theta, theta_dot, _) = waves.pitch;
        let (z, z_dot, _) = waves.heave;
        let psi_dot = planar.q_dot.z;
        let (sphi, cphi) = phi.sin_cos();
        let (sth, cth) = theta.sin_cos();
        // ω = T⁻¹(Θ) Θ̇ (the inverse of eq. 6).
        let omega = Vector3::new(
            phi_dot - psi_dot * sth,
            theta_dot * cphi + psi_dot * cth * sphi,
            -theta_dot * sphi + psi_dot * cth * cphi,
        );
        Self {
            eta: [planar.q.x, planar.q.y, z, phi, theta, planar.q.z],
            velocity_ned_mps: Vector3::new(planar.q_dot.x, planar.q_dot.y, z_dot),
            omega_radps: omega,
        }
    }

    /// As a navigation state, with the body acceleration `accel_body` (inertial acceleration
    /// in body axes) and the given gyro bias.
    pub fn nav_state(&self, accel_body: &Vector3<f64>, gyro_bias: &Vector3<f64>) -> NavState {
        use crate::estimation::models::{ACCEL, GYRO_BIAS, ROLL_RATE, SURGE};
        let mut x = NavState::zeros();
        for i in 0..6 {
            x[i] = self.eta[i];
        }
        let nu = rotation_nb(&x).transpose() * self.velocity_ned_mps;
        for i in 0..3 {
            x[SURGE + i] = nu[i];
            x[ROLL_RATE + i] = self.omega_radps[i];
            x[ACCEL + i] = accel_body[i];
            x[GYRO_BIAS + i] = gyro_bias[i];
        }
        x
    }
}

/// One vessel's sensors.
#[derive(Debug, Clone)]
pub struct SensorSuite {
    config: SensorsConfig,
    mount: ImuMount,
    field_ned_ut: Vector3<f64>,
    frame: LocalNed,
    rng: ChaCha8Rng,
    gyro_bias: Vector3<f64>,
    previous: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    accel_body: Vector3<f64>,
    next_imu_s: f64,
    next_mag_s: f64,
    next_gps_s: f64,
    gps_out_until_s: f64,
    /// A forced outage: [from, until), s.
    gps_outage_s: [f64; 2],
    landmarks: Vec<Vector3<f64>>,
    next_landmark_s: f64,
    imu_queue: VecDeque<(f64, ImuReading)>,
    mag_queue: VecDeque<(f64, MagReading)>,
    gps_queue: VecDeque<(f64, GpsFix)>,
}

fn gaussian3(rng: &mut ChaCha8Rng, std: f64) -> Vector3<f64> {
    Vector3::from_fn(|_, _| std * rng.sample::<f64, _>(StandardNormal))
}

fn pop_due<T: Copy>(queue: &mut VecDeque<(f64, T)>, t: f64) -> Option<T> {
    // Only the newest due reading is returned; at these rates at most one is due per step.
    let mut out = None;
    while queue.front().is_some_and(|(due, _)| *due <= t + 1e-9) {
        out = queue.pop_front().map(|(_, r)| r);
    }
    out
}

impl SensorSuite {
    /// The sensors of one vessel in a world with magnetic field `field_ned_ut` and NED frame
    /// `frame`, randomness (bias, noise, dropouts) from `seed`.
    pub fn new(
        config: SensorsConfig,
        field_ned_ut: Vector3<f64>,
        frame: LocalNed,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5e25_0125);
        let gyro_bias = gaussian3(&mut rng, config.imu.gyro_bias_std_radps);
        Self {
            mount: config.imu_mount(),
            config,
            field_ned_ut,
            frame,
            rng,
            gyro_bias,
            previous: None,
            accel_body: Vector3::zeros(),
            next_imu_s: 0.0,
            next_mag_s: 0.0,
            next_gps_s: 0.0,
            gps_out_until_s: f64::NEG_INFINITY,
            gps_outage_s: [f64::NEG_INFINITY; 2],
            landmarks: Vec::new(),
            next_landmark_s: 0.0,
            imu_queue: VecDeque::new(),
            mag_queue: VecDeque::new(),
            gps_queue: VecDeque::new(),
        }
    }

    /// The landmarks the camera can see (NED positions).
    pub fn with_landmarks(mut self, landmarks: Vec<Vector3<f64>>) -> Self {
        self.landmarks = landmarks;
        self
    }

    /// The true gyro bias of this run (for scoring the estimator).
    pub fn gyro_bias(&self) -> Vector3<f64> {
        self.gyro_bias
    }

    /// The true body acceleration (inertial, in body axes) at the last sample.
    pub fn true_accel_body(&self) -> Vector3<f64> {
        self.accel_body
    }

    /// True while the GPS is in a dropout or the forced outage at `t`.
    pub fn gps_out(&self, t: f64) -> bool {
        let [from, until] = self.gps_outage_s;
        t < self.gps_out_until_s || (from..until).contains(&t)
    }

    /// Force a GPS outage from `from_s` for `duration_s` (tests, rehearsals; replaces an
    /// earlier forced one).
    pub fn gps_outage(&mut self, from_s: f64, duration_s: f64) {
        self.gps_outage_s = [from_s, from_s + duration_s];
    }

    /// Measure the motion at `t` (call every physics step); returns what is delivered now.
    pub fn sample(&mut self, t: f64, truth: &TrueMotion) -> Readings {
        let c = self.config;
        let mut x = NavState::zeros();
        for i in 0..6 {
            x[i] = truth.eta[i];
        }
        let r_nb = rotation_nb(&x);
        let omega = truth.omega_radps;
        let (accel_ned, omega_dot) = match self.previous {
            Some((t0, v0, w0)) if t > t0 => (
                (truth.velocity_ned_mps - v0) / (t - t0),
                (omega - w0) / (t - t0),
            ),
            _ => (Vector3::zeros(), Vector3::zeros()),
        };
        self.previous = Some((t, truth.velocity_ned_mps, omega));
        self.accel_body = r_nb.transpose() * accel_ned;

        if t + 1e-9 >= self.next_imu_s {
            self.next_imu_s += 1.0 / c.imu.rate_hz;
            let g_n = Vector3::new(0.0, 0.0, GRAVITY_MPS2);
            let r = self.mount.lever_arm_m;
            let s = skew(&omega);
            let specific = r_nb.transpose() * (accel_ned - g_n) + omega_dot.cross(&r) + s * s * r;
            let reading = ImuReading {
                time_s: t,
                accel_mps2: self.mount.rotation_mb * specific
                    + gaussian3(&mut self.rng, c.imu.accel_noise_std_mps2),
                gyro_radps: self.mount.rotation_mb * (omega + self.gyro_bias)
                    + gaussian3(&mut self.rng, c.imu.gyro_noise_std_radps),
            };
            self.imu_queue.push_back((t + c.imu.latency_s, reading));
        }
        if t + 1e-9 >= self.next_mag_s {
            self.next_mag_s += 1.0 / c.magnetometer.rate_hz;
            let reading = MagReading {
                time_s: t,
                field_ut: self.mount.rotation_mb * r_nb.transpose() * self.field_ned_ut
                    + gaussian3(&mut self.rng, c.magnetometer.noise_std_ut),
            };
            self.mag_queue
                .push_back((t + c.magnetometer.latency_s, reading));
        }
        if t + 1e-9 >= self.next_gps_s {
            let period = 1.0 / c.gps.rate_hz;
            self.next_gps_s += period;
            // A dropout starts with probability rate × period per fix.
            if !self.gps_out(t) && self.rng.random::<f64>() < c.gps.dropouts_per_s * period {
                let u: f64 = self.rng.random_range(1e-12..1.0);
                self.gps_out_until_s = t - c.gps.dropout_mean_s * u.ln();
            }
            if !self.gps_out(t) {
                let noise = Vector3::new(
                    c.gps.horizontal_std_m * self.rng.sample::<f64, _>(StandardNormal),
                    c.gps.horizontal_std_m * self.rng.sample::<f64, _>(StandardNormal),
                    c.gps.vertical_std_m * self.rng.sample::<f64, _>(StandardNormal),
                );
                let g = ecef_to_geodetic(self.frame.ned_to_ecef(Ned {
                    north_m: truth.eta[0] + noise.x,
                    east_m: truth.eta[1] + noise.y,
                    down_m: truth.eta[2] + noise.z,
                }));
                let fix = GpsFix {
                    time_s: t,
                    lat_rad: g.lat_rad,
                    lon_rad: g.lon_rad,
                    height_m: g.height_m,
                };
                self.gps_queue.push_back((t + c.gps.latency_s, fix));
            }
        }
        let mut landmarks = [None; MAX_LANDMARKS_PER_SAMPLE];
        let lc = c.landmarks;
        if lc.rate_hz > 0.0 && !self.landmarks.is_empty() && t + 1e-9 >= self.next_landmark_s {
            self.next_landmark_s += 1.0 / lc.rate_hz;
            let camera = lc.camera();
            let here = Vector3::new(truth.eta[0], truth.eta[1], truth.eta[2]);
            let cos_fov = lc.half_fov_deg.to_radians().cos();
            let mut seen: Vec<(f64, Vector3<f64>, Vector3<f64>)> = self
                .landmarks
                .iter()
                .filter_map(|l| {
                    let range = (l - here).norm();
                    let b = landmark_bearing(&x, &camera, l);
                    // In front, inside the field of view both ways, and in range.
                    let in_view = b.z > 0.0
                        && b.z / (b.x * b.x + b.z * b.z).sqrt() >= cos_fov
                        && b.z / (b.y * b.y + b.z * b.z).sqrt() >= cos_fov;
                    (range <= lc.range_m && in_view).then_some((range, *l, b))
                })
                .collect();
            seen.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (slot, (_, l, b)) in landmarks.iter_mut().zip(seen) {
                *slot = Some(LandmarkBearing {
                    time_s: t,
                    landmark_ned_m: l,
                    bearing: b + gaussian3(&mut self.rng, lc.bearing_std),
                });
            }
        }
        Readings {
            imu: pop_due(&mut self.imu_queue, t),
            mag: pop_due(&mut self.mag_queue, t),
            gps: pop_due(&mut self.gps_queue, t),
            landmarks,
        }
    }
}
