//! The vessel's navigation filter: the UKF of [`super::ukf`] over x = (η, ν, a, b) with the
//! models of [`super::models`], fed by the IMU, magnetometer and GPS (and, once vision runs,
//! landmark bearings). A pure core: every reading carries its time and the filter predicts to
//! it first. It starts on the first GPS fix after a magnetometer reading (position from the
//! fix, heading from the field, the rest at zero with wide covariance).
//!
//! Every update is gated on its normalised innovation squared against the χ² quantile of
//! [`GATE_PROBABILITY`]; rejections are counted per sensor and reported, with the running
//! mean NIS that shows whether the filter's covariance is honest.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use shared::geodesy::{Geodetic, LocalNed, WGS84_A_M, WGS84_E2};

use super::models::{
    self, CameraMount, GPS_ANGLES, ImuMount, NAV_STATES, NavCovariance, NavState,
    ProcessNoiseConfig, STATE_ANGLES,
};
use super::ukf::{SigmaParams, Ukf, UkfError};
use crate::control::PlanarMotion;
use crate::mapping::beams::{self, BeamConfig, BeamScan};
use crate::mapping::grid::OccupancyGrid;
use crate::sim::sensors::{GpsFix, ImuReading, MagReading, Readings};

/// Updates are rejected when their NIS exceeds the χ² quantile at this probability.
pub const GATE_PROBABILITY: f64 = 0.999;
/// χ²(3) at 0.999.
const CHI2_3_999: f64 = 16.266;
/// χ²(6) at 0.999.
const CHI2_6_999: f64 = 22.458;
/// χ²(1) at 0.999.
const CHI2_1_999: f64 = 10.828;
/// The standard normal quantile at 0.999.
const Z_999: f64 = 3.090_232;

/// χ²(k) at 0.999 by Wilson and Hilferty's approximation, k (1 − 2/(9k) + z √(2/(9k)))³
/// (16.25 for k = 3 against the exact 16.27; closer as k grows).
pub fn chi2_999(k: usize) -> f64 {
    let k = k.max(1) as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + Z_999 * a.sqrt()).powi(3)
}

/// The longest single prediction step, s (longer gaps are split).
const MAX_PREDICT_STEP_S: f64 = 0.05;
/// After this many GPS fixes in a row fail the gate, the filter has lost its position (a
/// gate that rejects every fix can never recover): the position and velocity covariance is
/// reopened and the fix applied ungated. Counted in [`EstimatorStats::gps_resets`].
pub const GPS_REJECTIONS_BEFORE_RESET: u32 = 10;

/// Estimator tuning: the noise it assumes of each sensor (datasheet values) and the process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// White-noise-acceleration process model.
    pub process: ProcessNoiseConfig,
    /// Accelerometer σ, m/s².
    pub accel_std_mps2: f64,
    /// Gyro σ, rad/s.
    pub gyro_std_radps: f64,
    /// Magnetometer σ, µT.
    pub mag_std_ut: f64,
    /// GPS horizontal σ, m.
    pub gps_horizontal_std_m: f64,
    /// GPS vertical σ, m.
    pub gps_vertical_std_m: f64,
    /// Initial σ of the gyro bias, rad/s.
    pub initial_gyro_bias_std_radps: f64,
    /// σ of each component of a landmark bearing's unit vector.
    pub landmark_bearing_std: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            process: ProcessNoiseConfig::default(),
            accel_std_mps2: 0.03,
            gyro_std_radps: 0.003,
            mag_std_ut: 0.3,
            gps_horizontal_std_m: 0.1,
            gps_vertical_std_m: 0.2,
            initial_gyro_bias_std_radps: 0.01,
            landmark_bearing_std: 0.005,
        }
    }
}

/// Innovation statistics of one sensor.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SensorStats {
    /// Updates attempted.
    pub updates: u64,
    /// Updates the gate rejected.
    pub rejected: u64,
    /// Mean NIS over the updates (its expectation is the measurement size when consistent).
    pub nis_mean: f64,
    /// The last NIS.
    pub nis_last: f64,
}

impl SensorStats {
    fn record(&mut self, nis: f64, accepted: bool) {
        self.updates += 1;
        if !accepted {
            self.rejected += 1;
        }
        self.nis_mean += (nis - self.nis_mean) / self.updates as f64;
        self.nis_last = nis;
    }
}

/// Per-sensor statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct EstimatorStats {
    /// IMU (accelerometer and gyro together, 6 components).
    pub imu: SensorStats,
    /// Magnetometer.
    pub magnetometer: SensorStats,
    /// GPS.
    pub gps: SensorStats,
    /// Landmark bearings.
    pub landmark: SensorStats,
    /// Grid SLAM's beams against the map (one update per camera frame).
    pub beams: SensorStats,
    /// Filter steps that failed (covariance lost definiteness, or a model went non-finite).
    pub failures: u64,
    /// Times the position was reopened after [`GPS_REJECTIONS_BEFORE_RESET`] rejections.
    pub gps_resets: u64,
}

/// The navigation filter.
#[derive(Debug, Clone)]
pub struct Navigator {
    config: EstimatorConfig,
    mount: ImuMount,
    camera: CameraMount,
    field_ned_ut: Vector3<f64>,
    frame: LocalNed,
    datum: Geodetic,
    ukf: Option<Ukf<NAV_STATES>>,
    time_s: f64,
    last_mag: Option<MagReading>,
    gps_rejections_in_a_row: u32,
    stats: EstimatorStats,
}

impl Navigator {
    /// A filter waiting for its first fix, for an IMU at `mount` and landmark bearings taken
    /// by `camera`.
    pub fn new(
        config: EstimatorConfig,
        mount: ImuMount,
        camera: CameraMount,
        field_ned_ut: Vector3<f64>,
        datum: Geodetic,
    ) -> Self {
        Self {
            config,
            mount,
            camera,
            field_ned_ut,
            frame: LocalNed::new(datum),
            datum,
            ukf: None,
            time_s: 0.0,
            last_mag: None,
            gps_rejections_in_a_row: 0,
            stats: EstimatorStats::default(),
        }
    }

    /// Start from a known state and covariance at `time_s` (tests, and a warm restart).
    pub fn start_at(&mut self, time_s: f64, x: NavState, p: NavCovariance) {
        self.ukf = Some(Ukf::new(x, p, SigmaParams::default(), &STATE_ANGLES));
        self.time_s = time_s;
    }

    /// True once the filter has started.
    pub fn initialised(&self) -> bool {
        self.ukf.is_some()
    }

    /// The estimate and its covariance.
    pub fn estimate(&self) -> Option<(&NavState, &NavCovariance)> {
        self.ukf.as_ref().map(|u| (&u.x, &u.p))
    }

    /// Time of the estimate, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Innovation statistics.
    pub fn stats(&self) -> &EstimatorStats {
        &self.stats
    }

    /// The tracking law's view of the estimate: (N, E, ψ) and their NED rates.
    pub fn planar_motion(&self) -> Option<PlanarMotion> {
        let (x, _) = self.estimate()?;
        let v_ned = models::rotation_nb(x) * Vector3::new(x[6], x[7], x[8]);
        let omega = Vector3::new(x[9], x[10], x[11]);
        let yaw_rate = models::kinematic_jacobian(x).fixed_view::<1, 3>(5, 3) * omega;
        Some(PlanarMotion {
            q: Vector3::new(x[0], x[1], x[5]),
            q_dot: Vector3::new(v_ned.x, v_ned.y, yaw_rate[0]),
        })
    }

    fn predict_to(&mut self, t: f64) -> Result<(), UkfError> {
        let process = self.config.process;
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(());
        };
        while t > self.time_s + 1e-12 {
            let dt = (t - self.time_s).min(MAX_PREDICT_STEP_S);
            let q = models::process_noise(&ukf.x, dt, &process);
            ukf.predict(|x| models::predict_state(x, dt), &q)?;
            self.time_s += dt;
        }
        Ok(())
    }

    fn note(&mut self, r: Result<(), UkfError>) {
        if r.is_err() {
            self.stats.failures += 1;
        }
    }

    /// One step's sensor readings, in time order: magnetometer, IMU, GPS, landmark bearings.
    pub fn on_readings(&mut self, readings: &Readings) {
        if let Some(m) = &readings.mag {
            self.on_mag(m);
        }
        if let Some(i) = &readings.imu {
            self.on_imu(i);
        }
        if let Some(g) = &readings.gps {
            self.on_gps(g);
        }
        let (camera, std) = (self.camera, self.config.landmark_bearing_std);
        for l in readings.landmarks.iter().flatten() {
            self.on_landmark(l.time_s, &camera, &l.landmark_ned_m, &l.bearing, std);
        }
    }

    /// An IMU sample: predict to its time, then one 6-D update (eq. 27 with the noise of
    /// [`models::accelerometer_noise`], and eq. 31).
    pub fn on_imu(&mut self, reading: &ImuReading) {
        let r = self.imu(reading);
        self.note(r);
    }

    fn imu(&mut self, reading: &ImuReading) -> Result<(), UkfError> {
        self.predict_to(reading.time_s)?;
        let c = self.config;
        let mount = self.mount;
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(());
        };
        let mut y = SVector::<f64, 6>::zeros();
        y.fixed_rows_mut::<3>(0).copy_from(&reading.accel_mps2);
        y.fixed_rows_mut::<3>(3).copy_from(&reading.gyro_radps);
        let mut r = SMatrix::<f64, 6, 6>::zeros();
        r.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&models::accelerometer_noise(
                &mount,
                &c.process.q_omega_dot(),
                &(Matrix3::identity() * c.accel_std_mps2.powi(2)),
            ));
        r.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * c.gyro_std_radps.powi(2)));
        let h = |x: &NavState| {
            let mut out = SVector::<f64, 6>::zeros();
            out.fixed_rows_mut::<3>(0)
                .copy_from(&models::accelerometer(x, &mount));
            out.fixed_rows_mut::<3>(3)
                .copy_from(&models::gyro(x, &mount));
            out
        };
        let inn = ukf.update(&y, h, &r, &[], Some(CHI2_6_999))?;
        self.stats.imu.record(inn.nis, inn.accepted);
        Ok(())
    }

    /// A magnetometer sample (eq. 32).
    pub fn on_mag(&mut self, reading: &MagReading) {
        self.last_mag = Some(*reading);
        let r = self.mag(reading);
        self.note(r);
    }

    fn mag(&mut self, reading: &MagReading) -> Result<(), UkfError> {
        self.predict_to(reading.time_s)?;
        let (mount, field) = (self.mount, self.field_ned_ut);
        let r = Matrix3::identity() * self.config.mag_std_ut.powi(2);
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(());
        };
        let inn = ukf.update(
            &reading.field_ut,
            |x| models::magnetometer(x, &mount, &field),
            &r,
            &[],
            Some(CHI2_3_999),
        )?;
        self.stats.magnetometer.record(inn.nis, inn.accepted);
        Ok(())
    }

    /// A GPS fix (eq. 40). The first one, after a magnetometer sample, starts the filter.
    pub fn on_gps(&mut self, fix: &GpsFix) {
        if self.ukf.is_none() {
            self.initialise(fix);
            return;
        }
        let r = self.gps(fix);
        self.note(r);
    }

    /// R_GPS in the measurement's units: metres turned into radians of latitude and longitude
    /// through the meridian and prime-vertical radii at the datum.
    fn gps_noise(&self) -> Matrix3<f64> {
        let lat = self.datum.lat_rad;
        let s2 = lat.sin().powi(2);
        let n = WGS84_A_M / (1.0 - WGS84_E2 * s2).sqrt();
        let m = WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2).powf(1.5);
        let h = self.datum.height_m;
        let c = self.config;
        Matrix3::from_diagonal(&Vector3::new(
            (c.gps_horizontal_std_m / (m + h)).powi(2),
            (c.gps_horizontal_std_m / ((n + h) * lat.cos())).powi(2),
            c.gps_vertical_std_m.powi(2),
        ))
    }

    fn gps(&mut self, fix: &GpsFix) -> Result<(), UkfError> {
        self.predict_to(fix.time_s)?;
        let r = self.gps_noise();
        let frame = self.frame;
        let c = self.config;
        let reset = self.gps_rejections_in_a_row >= GPS_REJECTIONS_BEFORE_RESET;
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(());
        };
        if reset {
            // Reopen position and velocity: the fix decides where the vessel is again.
            let mut p = ukf.p;
            for i in 0..3 {
                for j in 0..NAV_STATES {
                    for (row, col) in [(i, j), (j, i), (6 + i, j), (j, 6 + i)] {
                        if row != col {
                            p[(row, col)] = 0.0;
                        }
                    }
                }
            }
            for i in 0..3 {
                p[(i, i)] += (10.0 * c.gps_horizontal_std_m.max(c.gps_vertical_std_m)).powi(2);
                p[(6 + i, 6 + i)] += 1.0;
            }
            ukf.p = p;
            self.stats.gps_resets += 1;
        }
        let y = Vector3::new(fix.lat_rad, fix.lon_rad, fix.height_m);
        let gate = (!reset).then_some(CHI2_3_999);
        let inn = ukf.update(&y, |x| models::gps(x, &frame), &r, &GPS_ANGLES, gate)?;
        self.gps_rejections_in_a_row = if inn.accepted {
            0
        } else {
            self.gps_rejections_in_a_row + 1
        };
        self.stats.gps.record(inn.nis, inn.accepted);
        Ok(())
    }

    /// A bearing to a known landmark (eq. 41-42) from `camera`, measured at `time_s` with σ
    /// `std` per component of the unit vector.
    pub fn on_landmark(
        &mut self,
        time_s: f64,
        camera: &CameraMount,
        landmark_ned: &Vector3<f64>,
        bearing: &Vector3<f64>,
        std: f64,
    ) {
        let r = self.landmark(time_s, camera, landmark_ned, bearing, std);
        self.note(r);
    }

    fn landmark(
        &mut self,
        time_s: f64,
        camera: &CameraMount,
        landmark_ned: &Vector3<f64>,
        bearing: &Vector3<f64>,
        std: f64,
    ) -> Result<(), UkfError> {
        self.predict_to(time_s)?;
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(());
        };
        let inn = ukf.update(
            bearing,
            |x| models::landmark_bearing(x, camera, landmark_ned),
            &(Matrix3::identity() * std * std),
            &[],
            Some(CHI2_3_999),
        )?;
        self.stats.landmark.record(inn.nis, inn.accepted);
        Ok(())
    }

    /// One camera frame's beams (eq. 47) against the obstacle map `grid` (grid SLAM): the
    /// beams that met a detected obstacle are predicted by casting them through the map from
    /// every sigma point (position and heading), and those whose prediction met a mapped
    /// obstacle from every point (so no point straddles an obstacle's edge) and passes its own
    /// χ²(1) gate form one joint update. Returns how many beams it used (0: none, or the
    /// update was gated out).
    pub fn on_beams(
        &mut self,
        time_s: f64,
        scan: &BeamScan,
        grid: &OccupancyGrid,
        config: &BeamConfig,
    ) -> usize {
        match self.beams(time_s, scan, grid, config) {
            Ok(used) => used,
            Err(e) => {
                self.note(Err(e));
                0
            }
        }
    }

    fn beams(
        &mut self,
        time_s: f64,
        scan: &BeamScan,
        grid: &OccupancyGrid,
        config: &BeamConfig,
    ) -> Result<usize, UkfError> {
        self.predict_to(time_s)?;
        let Some(ukf) = self.ukf.as_mut() else {
            return Ok(0);
        };
        let hits: Vec<usize> = scan.hits().collect();
        if hits.is_empty() {
            return Ok(0);
        }
        let points = ukf.sigma_points()?.to_vec();
        let mut predicted = nalgebra::DMatrix::<f64>::zeros(hits.len(), points.len());
        for (i, x) in points.iter().enumerate() {
            let at = nalgebra::Vector2::new(x[models::NORTH], x[models::EAST]);
            let column = beams::predict(grid, config, scan, &hits, at, x[models::YAW]);
            predicted.set_column(i, &nalgebra::DVector::from_vec(column));
        }
        let wm = ukf.mean_weights().to_vec();
        let spread_weights = ukf.covariance_weights().to_vec();
        let keep: Vec<usize> = (0..hits.len())
            .filter(|&k| {
                let row = predicted.row(k);
                // The beam must meet a mapped obstacle from the estimate itself.
                if row[0] <= 0.0 {
                    return false;
                }
                let mean: f64 = row.iter().zip(&wm).map(|(p, w)| p * w).sum();
                let spread: f64 = row
                    .iter()
                    .zip(&spread_weights)
                    .map(|(p, w)| w * (p - mean).powi(2))
                    .sum();
                let j = hits[k];
                let s = scan.covariance[(j, j)] + spread;
                (scan.inverse_depth[j] - mean).powi(2) / s <= CHI2_1_999
            })
            .collect();
        if keep.is_empty() {
            return Ok(0);
        }
        let y = nalgebra::DVector::from_iterator(
            keep.len(),
            keep.iter().map(|&k| scan.inverse_depth[hits[k]]),
        );
        let rows = predicted.select_rows(&keep);
        let r = nalgebra::DMatrix::from_fn(keep.len(), keep.len(), |a, b| {
            scan.covariance[(hits[keep[a]], hits[keep[b]])]
        });
        let inn = ukf.update_predicted(&y, &rows, &r, Some(chi2_999(keep.len())))?;
        self.stats.beams.record(inn.nis, inn.accepted);
        Ok(if inn.accepted { keep.len() } else { 0 })
    }

    fn initialise(&mut self, fix: &GpsFix) {
        let Some(mag) = self.last_mag else {
            return;
        };
        let ned = self.frame.geodetic_to_ned(Geodetic {
            lat_rad: fix.lat_rad,
            lon_rad: fix.lon_rad,
            height_m: fix.height_m,
        });
        // Level: the body sees the field's horizontal part rotated by −ψ.
        let b = self.mount.rotation_mb.transpose() * mag.field_ut;
        let m = self.field_ned_ut;
        let yaw = (-b.y).atan2(b.x) + m.y.atan2(m.x);
        let mut x = NavState::zeros();
        x[models::NORTH] = ned.north_m;
        x[models::EAST] = ned.east_m;
        x[models::DOWN] = ned.down_m;
        x[models::YAW] = crate::kinematics::wrap_angle(yaw);
        let c = self.config;
        let mut sd = [0.0; NAV_STATES];
        sd[..3].copy_from_slice(&[
            3.0 * c.gps_horizontal_std_m,
            3.0 * c.gps_horizontal_std_m,
            3.0 * c.gps_vertical_std_m,
        ]);
        sd[3..6].copy_from_slice(&[5f64.to_radians(), 5f64.to_radians(), 10f64.to_radians()]);
        sd[6..9].copy_from_slice(&[1.0, 1.0, 0.3]);
        sd[9..12].copy_from_slice(&[0.1, 0.1, 0.1]);
        sd[12..15].copy_from_slice(&[0.5, 0.5, 0.5]);
        sd[15..18].fill(c.initial_gyro_bias_std_radps);
        let p = NavCovariance::from_diagonal(&SVector::from(sd.map(|s| s * s)));
        self.start_at(fix.time_s, x, p);
    }
}
