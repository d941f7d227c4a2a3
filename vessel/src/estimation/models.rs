//! The vessel's process and measurement models, paper §2.6.1-2.6.4, as pure functions of the
//! state x = (η, ν, b) ∈ ℝ¹⁵:
//!
//! ```text
//! x = [N, E, D, φ, θ, ψ,  u, v, w, p, q, r,  b_x, b_y, b_z]
//!      η (NED position, ZYX Euler angles)  ν (body velocities)  b (gyro bias)
//! ```
//!
//! One deviation from the paper as printed: eq. 27 writes the accelerometer's lever-arm term
//! as S(ω)r_{M/B}, which is a velocity, not an acceleration. The acceleration of a point M
//! fixed on the body is a_B + ω̇ × r + ω × (ω × r); ω̇ is, like a_B, part of the unknown input
//! of the white-noise-acceleration model, so the known part of the lever-arm term is the
//! centripetal S(ω)S(ω)r_{M/B}, which is what [`accelerometer`] uses (and the simulator's
//! accelerometer produces, along with the ω̇ × r term the model treats as noise).

use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use shared::geodesy::{LocalNed, Ned, ecef_to_geodetic};

use crate::kinematics::skew;

/// Number of states.
pub const NAV_STATES: usize = 15;
/// The state vector.
pub type NavState = SVector<f64, NAV_STATES>;
/// Its covariance.
pub type NavCovariance = SMatrix<f64, NAV_STATES, NAV_STATES>;

/// Index of the north position.
pub const NORTH: usize = 0;
/// Index of the east position.
pub const EAST: usize = 1;
/// Index of the down position.
pub const DOWN: usize = 2;
/// Index of roll φ.
pub const ROLL: usize = 3;
/// Index of pitch θ.
pub const PITCH: usize = 4;
/// Index of yaw ψ.
pub const YAW: usize = 5;
/// Index of surge u (ν starts here).
pub const SURGE: usize = 6;
/// Index of roll rate p.
pub const ROLL_RATE: usize = 9;
/// Index of the gyro bias b_x (b starts here).
pub const GYRO_BIAS: usize = 12;
/// The angle components of the state, for circular means and wrapped residuals.
pub const STATE_ANGLES: [usize; 3] = [ROLL, PITCH, YAW];

/// Standard gravity, m/s² (g^n = [0, 0, g] in NED).
pub const GRAVITY_MPS2: f64 = 9.806_65;

/// R_b^n(Θ) = Rz(ψ) Ry(θ) Rx(φ) (eq. 5).
pub fn rotation_nb(x: &NavState) -> Matrix3<f64> {
    Rotation3::from_euler_angles(x[ROLL], x[PITCH], x[YAW]).into_inner()
}

fn eta_nu(x: &NavState) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(x[SURGE], x[SURGE + 1], x[SURGE + 2]),
        Vector3::new(x[ROLL_RATE], x[ROLL_RATE + 1], x[ROLL_RATE + 2]),
    )
}

/// J(η) of eq. 4, with cos θ kept away from zero so a sigma point near ±90° pitch stays
/// finite (a surface vessel never gets there; a sigma point with a large spread might).
pub fn kinematic_jacobian(x: &NavState) -> SMatrix<f64, 6, 6> {
    let (sphi, cphi) = x[ROLL].sin_cos();
    let (sth, cth) = x[PITCH].sin_cos();
    let cth = if cth.abs() < 1e-6 {
        1e-6_f64.copysign(cth)
    } else {
        cth
    };
    let t = Matrix3::new(
        1.0,
        sphi * sth / cth,
        cphi * sth / cth,
        0.0,
        cphi,
        -sphi,
        0.0,
        sphi / cth,
        cphi / cth,
    );
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation_nb(x));
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&t);
    j
}

/// The deterministic part of eq. 22: η ← η + T J(η) ν, ν and b held.
pub fn predict_state(x: &NavState, dt_s: f64) -> NavState {
    let j = kinematic_jacobian(x);
    let nu = x.fixed_rows::<6>(SURGE).into_owned();
    let eta_dot = j * nu;
    let mut out = *x;
    for i in 0..6 {
        out[i] += dt_s * eta_dot[i];
    }
    out
}

/// Process noise of the white-noise-acceleration model (eq. 23-25), plus a gyro-bias random
/// walk (the paper holds b constant; a small walk keeps the filter from becoming certain of a
/// bias that drifts with temperature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessNoiseConfig {
    /// σ of surge, sway, heave acceleration, m/s².
    pub linear_accel_std_mps2: [f64; 3],
    /// σ of roll, pitch, yaw angular acceleration, rad/s².
    pub angular_accel_std_radps2: [f64; 3],
    /// Gyro-bias random walk, rad/s per √s.
    pub gyro_bias_walk_radps_per_sqrt_s: f64,
}

impl Default for ProcessNoiseConfig {
    /// Of the order of the largest accelerations the WAM-V can make (the paper's rule): full
    /// thrust, 500 N on ~190 kg, is 2.6 m/s² in surge; the steered thrusters give about 1.8
    /// m/s² in sway and 1 rad/s² in yaw; the chop heaves at ~0.5 m/s² and rolls and pitches
    /// at ~0.3 rad/s². The σ are a little below those peaks, which the vessel reaches only
    /// briefly.
    fn default() -> Self {
        Self {
            linear_accel_std_mps2: [2.5, 1.8, 1.0],
            angular_accel_std_radps2: [0.5, 0.5, 1.0],
            gyro_bias_walk_radps_per_sqrt_s: 1e-5,
        }
    }
}

impl ProcessNoiseConfig {
    /// Q_v of eq. 23.
    pub fn q_v(&self) -> SMatrix<f64, 6, 6> {
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            q[(i, i)] = self.linear_accel_std_mps2[i].powi(2);
            q[(i + 3, i + 3)] = self.angular_accel_std_radps2[i].powi(2);
        }
        q
    }

    /// Q_v̇ of eq. 24 (the translational block, used by eq. 30).
    pub fn q_vdot(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::from(self.linear_accel_std_mps2.map(|s| s * s)))
    }
}

/// Γ_a(η) of eq. 22.
pub fn gamma_a(x: &NavState, dt_s: f64) -> SMatrix<f64, NAV_STATES, 6> {
    let mut g = SMatrix::<f64, NAV_STATES, 6>::zeros();
    g.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&(kinematic_jacobian(x) * (0.5 * dt_s * dt_s)));
    g.fixed_view_mut::<6, 6>(SURGE, 0)
        .copy_from(&(SMatrix::<f64, 6, 6>::identity() * dt_s));
    g
}

/// Q_k = Γ_a(η) Q_v Γ_a(η)ᵀ (eq. 26), plus the bias walk.
pub fn process_noise(x: &NavState, dt_s: f64, noise: &ProcessNoiseConfig) -> NavCovariance {
    let g = gamma_a(x, dt_s);
    let q = g * noise.q_v() * g.transpose();
    let mut q = (q + q.transpose()) * 0.5;
    for i in 0..3 {
        q[(GYRO_BIAS + i, GYRO_BIAS + i)] += noise.gyro_bias_walk_radps_per_sqrt_s.powi(2) * dt_s;
    }
    q
}

/// Where the IMU sits: its axes {m} relative to the body (R_b^m) and its position r_{M/B}^b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuMount {
    /// R_b^m: body vectors into IMU axes.
    pub rotation_mb: Matrix3<f64>,
    /// r_{M/B}^b, m.
    pub lever_arm_m: Vector3<f64>,
}

impl Default for ImuMount {
    fn default() -> Self {
        Self {
            rotation_mb: Matrix3::identity(),
            lever_arm_m: Vector3::zeros(),
        }
    }
}

/// ŷ_acc of eq. 27 with the unknown acceleration input at its mean (zero) and the
/// centripetal lever-arm term (see the module note).
pub fn accelerometer(x: &NavState, mount: &ImuMount) -> Vector3<f64> {
    let (_, omega) = eta_nu(x);
    let g_n = Vector3::new(0.0, 0.0, GRAVITY_MPS2);
    let s = skew(&omega);
    mount.rotation_mb * (s * s * mount.lever_arm_m - rotation_nb(x).transpose() * g_n)
}

/// R of eq. 30: R_b^m Q_v̇ (R_b^m)ᵀ + R_acc.
pub fn accelerometer_noise(
    mount: &ImuMount,
    q_vdot: &Matrix3<f64>,
    r_acc: &Matrix3<f64>,
) -> Matrix3<f64> {
    mount.rotation_mb * q_vdot * mount.rotation_mb.transpose() + r_acc
}

/// ŷ_gyro of eq. 31: R_b^m (ω + b).
pub fn gyro(x: &NavState, mount: &ImuMount) -> Vector3<f64> {
    let (_, omega) = eta_nu(x);
    let b = Vector3::new(x[GYRO_BIAS], x[GYRO_BIAS + 1], x[GYRO_BIAS + 2]);
    mount.rotation_mb * (omega + b)
}

/// ŷ_mag of eq. 32: R_b^m (R_b^n)ᵀ m^n.
pub fn magnetometer(x: &NavState, mount: &ImuMount, field_ned: &Vector3<f64>) -> Vector3<f64> {
    mount.rotation_mb * rotation_nb(x).transpose() * field_ned
}

/// ŷ_GPS of eq. 40: Φ_e^g(R_n^e r^n + r_{N/O}^e) = [latitude rad, longitude rad, height m],
/// through the closed form of eq. 33-39 in `shared::geodesy`.
pub fn gps(x: &NavState, frame: &LocalNed) -> Vector3<f64> {
    let g = ecef_to_geodetic(frame.ned_to_ecef(Ned {
        north_m: x[NORTH],
        east_m: x[EAST],
        down_m: x[DOWN],
    }));
    Vector3::new(g.lat_rad, g.lon_rad, g.height_m)
}

/// The measurement angles of [`gps`]: longitude wraps at the antimeridian.
pub const GPS_ANGLES: [usize; 1] = [1];

/// Where a camera sits: its axes {c} (R_b^c) and its optical centre r_{C/B}^b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMount {
    /// R_b^c: body vectors into camera axes (z along the optical axis, x right, y down).
    pub rotation_cb: Matrix3<f64>,
    /// r_{C/B}^b, m.
    pub position_m: Vector3<f64>,
}

impl CameraMount {
    /// A camera looking along the body's x axis (forward), rotated `yaw_rad` towards
    /// starboard, at `position_m`.
    pub fn looking(yaw_rad: f64, position_m: Vector3<f64>) -> Self {
        // Camera axes in body terms for a forward camera: z = x_b, x = y_b, y = z_b.
        let forward = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad).into_inner();
        Self {
            rotation_cb: forward * turn.transpose(),
            position_m,
        }
    }
}

/// ŷ_L of eq. 41-42: the unit vector from the camera to landmark L, in camera axes.
pub fn landmark_bearing(
    x: &NavState,
    camera: &CameraMount,
    landmark_ned: &Vector3<f64>,
) -> Vector3<f64> {
    let r_bn = Vector3::new(x[NORTH], x[EAST], x[DOWN]);
    let r = camera.rotation_cb
        * (rotation_nb(x).transpose() * (landmark_ned - r_bn) - camera.position_m);
    let norm = r.norm();
    if norm > 0.0 { r / norm } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::ned_from_body;
    use approx::assert_relative_eq;
    use shared::geodesy::{Geodetic, WGS84_A_M, WGS84_B_M};

    fn state(eta: [f64; 6], nu: [f64; 6]) -> NavState {
        let mut x = NavState::zeros();
        for i in 0..6 {
            x[i] = eta[i];
            x[SURGE + i] = nu[i];
        }
        x
    }

    #[test]
    fn rotation_is_eq5() {
        let x = state([0.0, 0.0, 0.0, 0.1, -0.2, 2.5], [0.0; 6]);
        assert_relative_eq!(
            rotation_nb(&x),
            ned_from_body(0.1, -0.2, 2.5),
            epsilon = 1e-15
        );
    }

    #[test]
    fn process_model_is_eq22_and_its_noise_eq26() {
        // Surging at 2 m/s heading east for 0.1 s: 0.2 m east.
        let x = state(
            [1.0, 2.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
            [2.0, 0.0, 0.0, 0.0, 0.0, 0.3],
        );
        let next = predict_state(&x, 0.1);
        assert_relative_eq!(next[EAST], 2.2, epsilon = 1e-12);
        assert_relative_eq!(next[NORTH], 1.0, epsilon = 1e-12);
        assert_relative_eq!(
            next[YAW],
            std::f64::consts::FRAC_PI_2 + 0.03,
            epsilon = 1e-12
        );
        assert_eq!(next.fixed_rows::<9>(SURGE), x.fixed_rows::<9>(SURGE));
        let noise = ProcessNoiseConfig::default();
        let t = 0.05;
        let q = process_noise(&x, t, &noise);
        let qv = noise.q_v();
        // ν block: T² Q_v; η-ν block: ½T³ J Q_v; η block: ¼T⁴ J Q_v Jᵀ.
        let j = kinematic_jacobian(&x);
        assert_relative_eq!(
            q.fixed_view::<6, 6>(SURGE, SURGE).into_owned(),
            qv * t * t,
            epsilon = 1e-18
        );
        assert_relative_eq!(
            q.fixed_view::<6, 6>(0, SURGE).into_owned(),
            j * qv * (0.5 * t * t * t),
            epsilon = 1e-18
        );
        assert_relative_eq!(
            q.fixed_view::<6, 6>(0, 0).into_owned(),
            j * qv * j.transpose() * (0.25 * t.powi(4)),
            epsilon = 1e-18
        );
        assert!((q - q.transpose()).norm() == 0.0);
    }

    #[test]
    fn accelerometer_is_eq27() {
        let m = ImuMount::default();
        // Level and at rest: the specific force points up, −g on body z.
        let level = state([0.0; 6], [0.0; 6]);
        assert_relative_eq!(
            accelerometer(&level, &m),
            Vector3::new(0.0, 0.0, -GRAVITY_MPS2),
            epsilon = 1e-12
        );
        // Nose up by θ: +g sin θ along x, −g cos θ along z.
        let th: f64 = 0.3;
        let pitched = state([0.0, 0.0, 0.0, 0.0, th, 1.0], [0.0; 6]);
        assert_relative_eq!(
            accelerometer(&pitched, &m),
            Vector3::new(GRAVITY_MPS2 * th.sin(), 0.0, -GRAVITY_MPS2 * th.cos()),
            epsilon = 1e-12
        );
        // Turning at r with the IMU 1 m ahead of B: centripetal −r² towards B.
        let arm = ImuMount {
            lever_arm_m: Vector3::new(1.0, 0.0, 0.0),
            ..m
        };
        let turning = state([0.0; 6], [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]);
        assert_relative_eq!(
            accelerometer(&turning, &arm),
            Vector3::new(-0.25, 0.0, -GRAVITY_MPS2),
            epsilon = 1e-12
        );
        // Eq. 30 with the IMU yawed 90°: the surge and sway variances swap.
        let yawed = ImuMount {
            rotation_mb: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.5 * std::f64::consts::PI)
                .into_inner(),
            ..m
        };
        let q = Matrix3::from_diagonal(&Vector3::new(0.25, 0.09, 0.25));
        let r = accelerometer_noise(&yawed, &q, &(Matrix3::identity() * 0.01));
        assert_relative_eq!(r[(0, 0)], 0.1, epsilon = 1e-12);
        assert_relative_eq!(r[(1, 1)], 0.26, epsilon = 1e-12);
    }

    #[test]
    fn gyro_and_magnetometer_are_eq31_and_eq32() {
        let m = ImuMount::default();
        let mut x = state(
            [0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
            [0.0, 0.0, 0.0, 0.01, -0.02, 0.3],
        );
        x[GYRO_BIAS] = 0.001;
        x[GYRO_BIAS + 2] = -0.002;
        assert_relative_eq!(
            gyro(&x, &m),
            Vector3::new(0.011, -0.02, 0.298),
            epsilon = 1e-15
        );
        // Heading east, the north component of the field comes in from port: −y in the body.
        let field = Vector3::new(40.0, 0.5, -11.0);
        assert_relative_eq!(
            magnetometer(&x, &m, &field),
            Vector3::new(0.5, -40.0, -11.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn gps_is_eq40() {
        let datum = Geodetic::from_degrees(1.2855, 103.8565, 5.0);
        let frame = LocalNed::new(datum);
        let at_datum = gps(&NavState::zeros(), &frame);
        assert_relative_eq!(at_datum[0], datum.lat_rad, epsilon = 1e-15);
        assert_relative_eq!(at_datum[1], datum.lon_rad, epsilon = 1e-15);
        assert_relative_eq!(at_datum[2], 5.0, epsilon = 1e-6);
        // 10 m north, 10 m east and 2 m up: Δφ = 10/M, Δλ = 10/(N cos φ) with the meridian
        // and prime-vertical radii at φ (a first-order check that the frame is not rotated).
        let a = WGS84_A_M;
        let e2 = 1.0 - (WGS84_B_M / a).powi(2);
        let s2 = datum.lat_rad.sin().powi(2);
        let n = a / (1.0 - e2 * s2).sqrt();
        let m = a * (1.0 - e2) / (1.0 - e2 * s2).powf(1.5);
        let mut x = NavState::zeros();
        x[NORTH] = 10.0;
        x[EAST] = 10.0;
        x[DOWN] = -2.0;
        let y = gps(&x, &frame);
        assert_relative_eq!(y[0] - datum.lat_rad, 10.0 / (m + 5.0), max_relative = 1e-5);
        assert_relative_eq!(
            y[1] - datum.lon_rad,
            10.0 / ((n + 5.0) * datum.lat_rad.cos()),
            max_relative = 1e-5
        );
        assert_relative_eq!(y[2], 7.0, epsilon = 1e-4);
    }

    #[test]
    fn landmark_bearing_is_eq41_and_eq42() {
        let cam = CameraMount::looking(0.0, Vector3::new(1.0, 0.0, -1.0));
        // 10 m dead ahead of the camera at its height: straight down the optical axis.
        let x = state([0.0; 6], [0.0; 6]);
        let ahead = Vector3::new(11.0, 0.0, -1.0);
        assert_relative_eq!(
            landmark_bearing(&x, &cam, &ahead),
            Vector3::new(0.0, 0.0, 1.0),
            epsilon = 1e-12
        );
        // 45° to starboard: camera x (right) and z equal.
        let right = Vector3::new(11.0, 10.0, -1.0);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert_relative_eq!(
            landmark_bearing(&x, &cam, &right),
            Vector3::new(h, 0.0, h),
            epsilon = 1e-12
        );
        // Heading east, a landmark due east is dead ahead; a camera turned 90° to starboard
        // sees a landmark due south (on the starboard beam) dead ahead.
        let east = state(
            [0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
            [0.0; 6],
        );
        assert_relative_eq!(
            landmark_bearing(&east, &cam, &Vector3::new(0.0, 11.0, -1.0)),
            Vector3::new(0.0, 0.0, 1.0),
            epsilon = 1e-12
        );
        let beam = CameraMount::looking(std::f64::consts::FRAC_PI_2, Vector3::zeros());
        assert_relative_eq!(
            landmark_bearing(&east, &beam, &Vector3::new(-10.0, 0.0, 0.0)),
            Vector3::new(0.0, 0.0, 1.0),
            epsilon = 1e-12
        );
        // A landmark below the camera's height appears below the axis (+y, down).
        let low = landmark_bearing(&x, &cam, &Vector3::new(11.0, 0.0, 0.0));
        assert!(low.y > 0.0 && (low.norm() - 1.0).abs() < 1e-12);
    }
}
