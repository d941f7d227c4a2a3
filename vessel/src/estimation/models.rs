//! The vessel's process and measurement models, paper §2.6.1-2.6.4, as pure functions of the
//! state x = (η, ν, a, b) ∈ ℝ¹⁸:
//!
//! ```text
//! x = [N, E, D, φ, θ, ψ,  u, v, w, p, q, r,  a_x, a_y, a_z,  b_x, b_y, b_z]
//!      η (NED position, ZYX Euler angles)  ν (body velocities)  a  b (gyro bias)
//! ```
//!
//! One extension of the paper's model: the body's translational acceleration a (the a_B^b of
//! eq. 27, inertial acceleration in body axes) is a state, driven by white jerk, instead of
//! white noise. With a as noise (eq. 22 as printed) the accelerometer informs only the
//! attitude, velocity is observed through GPS positions alone, and its estimate lags every
//! acceleration the controller makes: steering by it, the loop drifted metres through 3 s GPS
//! dropouts. With a as a state the accelerometer measures it directly (eq. 27 unchanged, a no
//! longer averaged out), velocity integrates it, and ν̇ = a − ω × ν holds the Coriolis term a
//! turning hull needs. Angular acceleration stays white noise, as in eq. 22.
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
pub const NAV_STATES: usize = 18;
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
/// Index of the body acceleration a_x (a starts here).
pub const ACCEL: usize = 12;
/// Index of the gyro bias b_x (b starts here).
pub const GYRO_BIAS: usize = 15;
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

/// The deterministic part of eq. 22 with the acceleration state: η ← η + T J(η) ν + ½T² R a,
/// v ← v + T (a − ω × v), ω, a and b held.
pub fn predict_state(x: &NavState, dt_s: f64) -> NavState {
    let j = kinematic_jacobian(x);
    let nu = x.fixed_rows::<6>(SURGE).into_owned();
    let (v, omega) = eta_nu(x);
    let a = Vector3::new(x[ACCEL], x[ACCEL + 1], x[ACCEL + 2]);
    let eta_dot = j * nu;
    let pos_accel = j.fixed_view::<3, 3>(0, 0) * a;
    let v_dot = a - omega.cross(&v);
    let mut out = *x;
    for i in 0..6 {
        out[i] += dt_s * eta_dot[i];
    }
    for i in 0..3 {
        out[i] += 0.5 * dt_s * dt_s * pos_accel[i];
        out[SURGE + i] += dt_s * v_dot[i];
    }
    out
}

/// Process noise: white jerk driving the translational acceleration state, white angular
/// acceleration (eq. 25), and a gyro-bias random walk (the paper holds b constant; a small walk
/// keeps the filter from becoming certain of a bias that drifts with temperature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessNoiseConfig {
    /// σ of surge, sway, heave jerk (the rate of change of a), m/s³.
    pub linear_jerk_std_mps3: [f64; 3],
    /// σ of roll, pitch, yaw angular acceleration, rad/s².
    pub angular_accel_std_radps2: [f64; 3],
    /// Gyro-bias random walk, rad/s per √s.
    pub gyro_bias_walk_radps_per_sqrt_s: f64,
}

impl Default for ProcessNoiseConfig {
    /// Angular accelerations of the order of the largest the WAM-V makes (the paper's rule):
    /// about 1 rad/s² in yaw from the thrusters, ~0.3 rad/s² of roll and pitch in the chop.
    /// Jerk: thrust changes over the motors' 0.2 s lag (full thrust is 2.6 m/s² in surge), and
    /// the chop's heave acceleration turns over at ~1.5 m/s³.
    fn default() -> Self {
        Self {
            linear_jerk_std_mps3: [5.0, 4.0, 2.0],
            angular_accel_std_radps2: [0.5, 0.5, 1.0],
            gyro_bias_walk_radps_per_sqrt_s: 1e-5,
        }
    }
}

impl ProcessNoiseConfig {
    /// The covariance of the driving noise w = [jerk; angular acceleration] (the analogue of
    /// Q_v, eq. 23).
    pub fn q_w(&self) -> SMatrix<f64, 6, 6> {
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            q[(i, i)] = self.linear_jerk_std_mps3[i].powi(2);
            q[(i + 3, i + 3)] = self.angular_accel_std_radps2[i].powi(2);
        }
        q
    }

    /// Q_ω̇ of eq. 25.
    pub fn q_omega_dot(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::from(self.angular_accel_std_radps2.map(|s| s * s)))
    }
}

/// Γ(η): how the driving noise [jerk; angular acceleration] enters the state over one step
/// (the analogue of Γ_a of eq. 22): jerk reaches position as T³/6 R, velocity as ½T², the
/// acceleration as T; angular acceleration reaches the angles as ½T² T_Θ and ω as T.
pub fn gamma_a(x: &NavState, dt_s: f64) -> SMatrix<f64, NAV_STATES, 6> {
    let j = kinematic_jacobian(x);
    let t = dt_s;
    let mut g = SMatrix::<f64, NAV_STATES, 6>::zeros();
    g.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(j.fixed_view::<3, 3>(0, 0) * (t * t * t / 6.0)));
    g.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(j.fixed_view::<3, 3>(3, 3) * (0.5 * t * t)));
    g.fixed_view_mut::<3, 3>(SURGE, 0)
        .copy_from(&(Matrix3::identity() * (0.5 * t * t)));
    g.fixed_view_mut::<3, 3>(ROLL_RATE, 3)
        .copy_from(&(Matrix3::identity() * t));
    g.fixed_view_mut::<3, 3>(ACCEL, 0)
        .copy_from(&(Matrix3::identity() * t));
    g
}

/// Q_k = Γ(η) Q_w Γ(η)ᵀ (the form of eq. 26), plus the bias walk.
pub fn process_noise(x: &NavState, dt_s: f64, noise: &ProcessNoiseConfig) -> NavCovariance {
    let g = gamma_a(x, dt_s);
    let q = g * noise.q_w() * g.transpose();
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

/// ŷ_acc of eq. 27: R_b^m (a + S(ω)S(ω) r_{M/B} − (R_b^n)ᵀ g^n), with a the acceleration
/// state and the centripetal lever-arm term (see the module note).
pub fn accelerometer(x: &NavState, mount: &ImuMount) -> Vector3<f64> {
    let (_, omega) = eta_nu(x);
    let a = Vector3::new(x[ACCEL], x[ACCEL + 1], x[ACCEL + 2]);
    let g_n = Vector3::new(0.0, 0.0, GRAVITY_MPS2);
    let s = skew(&omega);
    mount.rotation_mb * (a + s * s * mount.lever_arm_m - rotation_nb(x).transpose() * g_n)
}

/// The accelerometer's noise in the form of eq. 28-30, with the unknown input now the
/// angular acceleration at the lever arm: ω̇ × r = −S(r) ω̇, so
/// R = R_b^m S(r) Q_ω̇ S(r)ᵀ (R_b^m)ᵀ + R_acc.
pub fn accelerometer_noise(
    mount: &ImuMount,
    q_omega_dot: &Matrix3<f64>,
    r_acc: &Matrix3<f64>,
) -> Matrix3<f64> {
    let s = mount.rotation_mb * skew(&mount.lever_arm_m);
    s * q_omega_dot * s.transpose() + r_acc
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

pub use crate::vision::camera::CameraMount;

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
    fn process_model_is_eq22_with_the_acceleration_state_and_its_noise_eq26() {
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
        // Turning at r = 0.3 with u = 2 and no acceleration: v̇ = −ω × v = (0, −0.6, 0).
        assert_relative_eq!(next[SURGE], 2.0, epsilon = 1e-12);
        assert_relative_eq!(next[SURGE + 1], -0.06, epsilon = 1e-12);
        // Accelerating at 1 m/s² in surge, heading east: ½T² more east and T more surge.
        let mut accel = state([0.0; 6], [0.0; 6]);
        accel[YAW] = std::f64::consts::FRAC_PI_2;
        accel[ACCEL] = 1.0;
        let next = predict_state(&accel, 0.1);
        assert_relative_eq!(next[EAST], 0.005, epsilon = 1e-12);
        assert_relative_eq!(next[SURGE], 0.1, epsilon = 1e-12);
        assert_eq!(next[ACCEL], 1.0);
        let noise = ProcessNoiseConfig::default();
        let t = 0.05;
        let q = process_noise(&x, t, &noise);
        let qw = noise.q_w();
        // Acceleration block: T² Q_jerk; velocity: ¼T⁴ Q_jerk; ω: T² Q_ω̇; ω-Θ: ½T³ T_Θ Q_ω̇.
        let j = kinematic_jacobian(&x);
        let qj = qw.fixed_view::<3, 3>(0, 0).into_owned();
        let qo = qw.fixed_view::<3, 3>(3, 3).into_owned();
        assert_relative_eq!(
            q.fixed_view::<3, 3>(ACCEL, ACCEL).into_owned(),
            qj * t * t,
            epsilon = 1e-18
        );
        assert_relative_eq!(
            q.fixed_view::<3, 3>(SURGE, SURGE).into_owned(),
            qj * (0.25 * t.powi(4)),
            epsilon = 1e-18
        );
        assert_relative_eq!(
            q.fixed_view::<3, 3>(ROLL_RATE, ROLL_RATE).into_owned(),
            qo * t * t,
            epsilon = 1e-18
        );
        assert_relative_eq!(
            q.fixed_view::<3, 3>(ROLL, ROLL_RATE).into_owned(),
            j.fixed_view::<3, 3>(3, 3) * qo * (0.5 * t.powi(3)),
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
        // Accelerating at the acceleration state's value.
        let mut surging = level;
        surging[ACCEL] = 0.7;
        assert_relative_eq!(accelerometer(&surging, &m).x, 0.7, epsilon = 1e-12);
        // The noise of eq. 28-30 with ω̇ the unknown input: an IMU 1 m ahead sees yaw
        // acceleration as sway, roll acceleration not at all along x.
        let q = Matrix3::from_diagonal(&Vector3::new(0.25, 0.09, 0.04));
        let r = accelerometer_noise(&arm, &q, &(Matrix3::identity() * 0.01));
        assert_relative_eq!(r[(0, 0)], 0.01, epsilon = 1e-12);
        assert_relative_eq!(r[(1, 1)], 0.05, epsilon = 1e-12);
        assert_relative_eq!(r[(2, 2)], 0.1, epsilon = 1e-12);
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
