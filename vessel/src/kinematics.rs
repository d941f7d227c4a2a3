//! Vehicle kinematics, paper §2.3, eq. 1-6 (after Fossen 1994 and Perez et al. 2012).
//!
//! η = [r_B/N^n; Θ_b^n] (eq. 1) is the generalised position: north, east, down in metres and
//! the ZYX Euler angles roll φ, pitch θ, yaw ψ in radians. ν = [v_B/N^b; ω_B/N^b] (eq. 2) is
//! the body-fixed velocity: surge u, sway v, heave w in m/s and roll, pitch, yaw rates p, q, r
//! in rad/s. η̇ = J(η) ν (eq. 3) with J = diag(R_b^n, T_b^n) (eq. 4).

use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3, Vector6};

/// Generalised position η (eq. 1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// North of the datum.
    pub north_m: f64,
    /// East of the datum.
    pub east_m: f64,
    /// Down from the datum.
    pub down_m: f64,
    /// Roll φ.
    pub roll_rad: f64,
    /// Pitch θ.
    pub pitch_rad: f64,
    /// Yaw ψ.
    pub yaw_rad: f64,
}

/// Body-fixed velocity ν (eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyVelocity {
    /// Surge u.
    pub surge_mps: f64,
    /// Sway v.
    pub sway_mps: f64,
    /// Heave w.
    pub heave_mps: f64,
    /// Roll rate p.
    pub roll_rate_radps: f64,
    /// Pitch rate q.
    pub pitch_rate_radps: f64,
    /// Yaw rate r.
    pub yaw_rate_radps: f64,
}

impl Pose {
    /// η as a vector.
    pub fn to_vector(self) -> Vector6<f64> {
        Vector6::new(
            self.north_m,
            self.east_m,
            self.down_m,
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
        )
    }

    /// η from a vector.
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self {
            north_m: v[0],
            east_m: v[1],
            down_m: v[2],
            roll_rad: v[3],
            pitch_rad: v[4],
            yaw_rad: v[5],
        }
    }

    /// R_b^n of eq. 5.
    pub fn ned_from_body(&self) -> Matrix3<f64> {
        ned_from_body(self.roll_rad, self.pitch_rad, self.yaw_rad)
    }
}

impl BodyVelocity {
    /// ν as a vector.
    pub fn to_vector(self) -> Vector6<f64> {
        Vector6::new(
            self.surge_mps,
            self.sway_mps,
            self.heave_mps,
            self.roll_rate_radps,
            self.pitch_rate_radps,
            self.yaw_rate_radps,
        )
    }

    /// ν from a vector.
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self {
            surge_mps: v[0],
            sway_mps: v[1],
            heave_mps: v[2],
            roll_rate_radps: v[3],
            pitch_rate_radps: v[4],
            yaw_rate_radps: v[5],
        }
    }
}

/// The skew operator S(u) of footnote 4: S(u) v = u × v.
pub fn skew(u: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0)
}

/// R_b^n(Θ) = e^{ψ S(e3)} e^{θ S(e2)} e^{φ S(e1)} (eq. 5): the ZYX Euler rotation. Each
/// exponential of a skew matrix about a unit axis is the elementary rotation about that axis
/// (Rodrigues), so this is Rz(ψ) Ry(θ) Rx(φ).
pub fn ned_from_body(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Matrix3<f64> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), pitch_rad);
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), roll_rad);
    (rz * ry * rx).into_inner()
}

/// Why T_b^n (eq. 6) cannot be formed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("T_b^n is singular at pitch {pitch_rad} rad (|θ| = π/2)")]
pub struct GimbalLock {
    /// The offending pitch.
    pub pitch_rad: f64,
}

/// T_b^n(Θ) of eq. 6: maps body angular rates to Euler angle rates, Θ̇ = T ω.
///
/// Eq. 6 writes it as the inverse of [e1, e^{-φS(e1)} e2, e^{-φS(e1)} e^{-θS(e2)} e3]; its
/// closed form (Fossen 2011, eq. 2.41) is used here and the test checks the two agree.
pub fn euler_rates_from_body_rates(
    roll_rad: f64,
    pitch_rad: f64,
) -> Result<Matrix3<f64>, GimbalLock> {
    let (sphi, cphi) = roll_rad.sin_cos();
    let (sth, cth) = pitch_rad.sin_cos();
    if cth.abs() < 1e-9 {
        return Err(GimbalLock { pitch_rad });
    }
    let tth = sth / cth;
    Ok(Matrix3::new(
        1.0,
        sphi * tth,
        cphi * tth,
        0.0,
        cphi,
        -sphi,
        0.0,
        sphi / cth,
        cphi / cth,
    ))
}

/// J(η) of eq. 4.
pub fn jacobian(pose: &Pose) -> Result<Matrix6<f64>, GimbalLock> {
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&pose.ned_from_body());
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rates_from_body_rates(pose.roll_rad, pose.pitch_rad)?);
    Ok(j)
}

/// η̇ = J(η) ν (eq. 3).
pub fn pose_rate(pose: &Pose, velocity: &BodyVelocity) -> Result<Vector6<f64>, GimbalLock> {
    Ok(jacobian(pose)? * velocity.to_vector())
}

/// Wrap an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn exp_skew(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
        // Matrix exponential by its power series, independent of Rotation3.
        let a = skew(&axis) * angle;
        let mut term = Matrix3::identity();
        let mut sum = Matrix3::identity();
        for k in 1..30 {
            term = term * a / k as f64;
            sum += term;
        }
        sum
    }

    proptest! {
        #[test]
        fn eq5_is_the_product_of_matrix_exponentials(phi in -3.0f64..3.0, theta in -1.5f64..1.5, psi in -3.0f64..3.0) {
            let r = ned_from_body(phi, theta, psi);
            let e = exp_skew(Vector3::z(), psi) * exp_skew(Vector3::y(), theta) * exp_skew(Vector3::x(), phi);
            prop_assert!((r - e).norm() < 1e-10);
            prop_assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn eq6_closed_form_inverts_the_printed_matrix(phi in -3.0f64..3.0, theta in -1.5f64..1.5) {
            let t = euler_rates_from_body_rates(phi, theta).expect("not at gimbal lock");
            let rx_inv = exp_skew(Vector3::x(), -phi);
            let ry_inv = exp_skew(Vector3::y(), -theta);
            let mut printed = Matrix3::zeros();
            printed.set_column(0, &Vector3::x());
            printed.set_column(1, &(rx_inv * Vector3::y()));
            printed.set_column(2, &(rx_inv * ry_inv * Vector3::z()));
            prop_assert!((t * printed - Matrix3::identity()).norm() < 1e-8);
        }

        #[test]
        fn skew_is_the_cross_product(u in prop::array::uniform3(-10.0f64..10.0), v in prop::array::uniform3(-10.0f64..10.0)) {
            let (u, v) = (Vector3::from(u), Vector3::from(v));
            prop_assert!((skew(&u) * v - u.cross(&v)).norm() < 1e-12);
        }

        #[test]
        fn wrap_lands_in_half_open_interval(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            prop_assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn surging_at_yaw_90_moves_east() {
        let pose = Pose {
            yaw_rad: std::f64::consts::FRAC_PI_2,
            ..Pose::default()
        };
        let nu = BodyVelocity {
            surge_mps: 2.0,
            yaw_rate_radps: 0.1,
            ..BodyVelocity::default()
        };
        let eta_dot = pose_rate(&pose, &nu).expect("level");
        assert_relative_eq!(eta_dot[0], 0.0, epsilon = 1e-12);
        assert_relative_eq!(eta_dot[1], 2.0, epsilon = 1e-12);
        assert_relative_eq!(eta_dot[5], 0.1, epsilon = 1e-12);
    }

    #[test]
    fn gimbal_lock_is_an_error_not_a_nan() {
        assert!(euler_rates_from_body_rates(0.0, std::f64::consts::FRAC_PI_2).is_err());
    }
}
