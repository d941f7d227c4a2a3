//! Tracking control, paper §2.4, eq. 7:
//!
//! u = −B⁻¹A q̇_d + B⁻¹ q̈_d − K₁(q − q_d) − K₂(q̇ − q̇_d)
//!
//! on q = (x, y, ψ). The model is the simulator's hull (`sim::hull`) with its damping taken
//! linear: M q̈ + D q̇ = τ in axes aligned with the body, i.e. q̈ = A q̇ + B u with A = −M⁻¹D,
//! B = M⁻¹ and u = τ, the generalised force the allocator is asked for. Substituting the law
//! gives the error dynamics ë = A ė + B v with v = −K₁e − K₂ė, a linear system in x = [e; ė]
//! whose gains come from LQR. The law is evaluated in body-aligned axes at the current heading
//! (errors and references rotated by R(ψ)ᵀ), so τ comes out in the body frame.
//!
//! The gains are discrete-time LQR at the control period T: the error system is discretised
//! exactly (Van Loan: one matrix exponential), the discrete algebraic Riccati equation
//! X = Q + ΦᵀXΦ − ΦᵀXΓ(R + ΓᵀXΓ)⁻¹ΓᵀXΦ is solved by the structure-preserving doubling algorithm
//! (Chu, Fan, Lin & Wang 2004), and K = (R + ΓᵀXΓ)⁻¹ΓᵀXΦ = [K₁ K₂]. The solution is checked: its
//! residual and the closed loop's spectral radius are returned with the gains.

#![allow(non_snake_case)]

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::kinematics::wrap_angle;
use crate::sim::hull::HullConfig;

/// Why the Riccati equation has no usable solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// Sizes do not fit.
    #[error("dimension mismatch: {0}")]
    Dimensions(&'static str),
    /// A matrix to invert is singular (an uncontrollable or badly weighted problem).
    #[error("singular matrix in the doubling iteration")]
    Singular,
    /// No convergence.
    #[error("the doubling iteration did not converge in {0} steps")]
    NoConvergence(usize),
}

/// Solve the discrete algebraic Riccati equation for (Φ, Γ, Q, R) by doubling.
pub fn solve_dare(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = phi.nrows();
    if phi.ncols() != n
        || gamma.nrows() != n
        || q.shape() != (n, n)
        || r.shape() != (gamma.ncols(), gamma.ncols())
    {
        return Err(RiccatiError::Dimensions("Φ n×n, Γ n×m, Q n×n, R m×m"));
    }
    let r_inv = r.clone().try_inverse().ok_or(RiccatiError::Singular)?;
    let mut a = phi.clone();
    let mut g = gamma * &r_inv * gamma.transpose();
    let mut h = q.clone();
    let eye = DMatrix::<f64>::identity(n, n);
    const MAX: usize = 100;
    for _ in 0..MAX {
        let w = (&eye + &g * &h)
            .try_inverse()
            .ok_or(RiccatiError::Singular)?;
        let a_w = &a * &w;
        let a_next = &a_w * &a;
        let g_next = &g + &a_w * &g * a.transpose();
        let h_next = &h + a.transpose() * &h * &w * &a;
        let change = (&h_next - &h).norm() / h_next.norm().max(1e-300);
        a = a_next;
        g = g_next;
        h = h_next;
        if change < 1e-14 {
            // Symmetrise away rounding.
            return Ok((&h + h.transpose()) * 0.5);
        }
    }
    Err(RiccatiError::NoConvergence(MAX))
}

/// The DARE residual ‖Q + ΦᵀXΦ − ΦᵀXΓ(R + ΓᵀXΓ)⁻¹ΓᵀXΦ − X‖ / ‖X‖.
pub fn dare_residual(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> f64 {
    let s = r + gamma.transpose() * x * gamma;
    let Some(s_inv) = s.try_inverse() else {
        return f64::INFINITY;
    };
    let rhs = q + phi.transpose() * x * phi
        - phi.transpose() * x * gamma * s_inv * gamma.transpose() * x * phi;
    (rhs - x).norm() / x.norm().max(1e-300)
}

/// Discrete LQR gain K = (R + ΓᵀXΓ)⁻¹ΓᵀXΦ.
pub fn lqr_gain(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let s = r + gamma.transpose() * x * gamma;
    Ok(s.try_inverse().ok_or(RiccatiError::Singular)? * gamma.transpose() * x * phi)
}

/// Exact zero-order-hold discretisation of ẋ = F x + G u over `dt_s` (Van Loan's method).
pub fn discretise(f: &DMatrix<f64>, g: &DMatrix<f64>, dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (f.nrows(), g.ncols());
    let mut big = DMatrix::<f64>::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(f * dt_s));
    big.view_mut((0, n), (n, m)).copy_from(&(g * dt_s));
    let e = big.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Spectral radius of a square matrix.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

/// LQR weights of the tracking error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingConfig {
    /// Cost per m² of position error.
    pub position_weight: f64,
    /// Cost per rad² of heading error.
    pub heading_weight: f64,
    /// Cost per (m/s)² of velocity error.
    pub velocity_weight: f64,
    /// Cost per (rad/s)² of yaw-rate error.
    pub yaw_rate_weight: f64,
    /// Cost per N² of control force.
    pub force_weight: f64,
    /// Cost per (N m)² of control moment.
    pub moment_weight: f64,
}

impl TrackingConfig {
    /// The LQR weights as matrices: Q over [e; ė] (north, east, yaw, then their rates) and R
    /// over the generalised force [X, Y, N].
    pub fn weight_matrices(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            self.position_weight,
            self.position_weight,
            self.heading_weight,
            self.velocity_weight,
            self.velocity_weight,
            self.yaw_rate_weight,
        ]));
        let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            self.force_weight,
            self.force_weight,
            self.moment_weight,
        ]));
        (q, r)
    }
}

impl Default for TrackingConfig {
    /// Bryson's rule: 1/(acceptable value)² with 0.5 m, 5°, 0.3 m/s, 5°/s, 150 N and 300 N m.
    /// These hold station to 0.16 m on the simulator's truth. Steering by the UKF's estimate
    /// they make the loop fight the estimator's velocity lag; 2 m and 1 m/s were the tightest
    /// weights tried that stayed consistent then (`vessel/tests/estimation.rs`).
    fn default() -> Self {
        Self {
            position_weight: 1.0 / (0.5 * 0.5),
            heading_weight: 1.0 / 5f64.to_radians().powi(2),
            velocity_weight: 1.0 / (0.3 * 0.3),
            yaw_rate_weight: 1.0 / 5f64.to_radians().powi(2),
            force_weight: 1.0 / (150.0 * 150.0),
            moment_weight: 1.0 / (300.0 * 300.0),
        }
    }
}

/// The tracking law of eq. 7 with its LQR gains.
#[derive(Debug, Clone)]
pub struct TrackingController {
    /// A = −M⁻¹D.
    pub A: Matrix3<f64>,
    /// B = M⁻¹.
    pub B: Matrix3<f64>,
    B_inv: Matrix3<f64>,
    /// Position/heading gain.
    pub K1: Matrix3<f64>,
    /// Velocity gain.
    pub K2: Matrix3<f64>,
    /// Relative residual of the Riccati solution.
    pub riccati_residual: f64,
    /// Spectral radius of the discrete closed loop Φ − ΓK (< 1 is stable).
    pub closed_loop_radius: f64,
}

/// A reference or measured (q, q̇) pair, q = (north, east, yaw).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarMotion {
    /// (north m, east m, yaw rad).
    pub q: Vector3<f64>,
    /// Their rates in NED.
    pub q_dot: Vector3<f64>,
}

impl TrackingController {
    /// Design for `hull` at control period `dt_s`.
    pub fn new(
        hull: &HullConfig,
        weights: &TrackingConfig,
        dt_s: f64,
    ) -> Result<Self, RiccatiError> {
        let m = Vector3::new(
            hull.mass_kg + hull.added_mass_surge_kg,
            hull.mass_kg + hull.added_mass_sway_kg,
            hull.yaw_inertia_kg_m2 + hull.added_inertia_yaw_kg_m2,
        );
        let d = Vector3::new(
            hull.surge_damping_linear,
            hull.sway_damping_linear,
            hull.yaw_damping_linear,
        );
        let A = Matrix3::from_diagonal(&Vector3::new(-d.x / m.x, -d.y / m.y, -d.z / m.z));
        let B = Matrix3::from_diagonal(&m.map(|v| 1.0 / v));
        let B_inv = Matrix3::from_diagonal(&m);
        // Error system x = [e; ė]: ẋ = [[0, I], [0, A]] x + [0; B] v.
        let mut F = DMatrix::<f64>::zeros(6, 6);
        F.view_mut((0, 3), (3, 3)).copy_from(&Matrix3::identity());
        F.view_mut((3, 3), (3, 3)).copy_from(&A);
        let mut G = DMatrix::<f64>::zeros(6, 3);
        G.view_mut((3, 0), (3, 3)).copy_from(&B);
        let (phi, gamma) = discretise(&F, &G, dt_s);
        let (Q, R) = weights.weight_matrices();
        let X = solve_dare(&phi, &gamma, &Q, &R)?;
        let K = lqr_gain(&phi, &gamma, &R, &X)?;
        let closed = &phi - &gamma * &K;
        let K1 = Matrix3::from_fn(|i, j| K[(i, j)]);
        let K2 = Matrix3::from_fn(|i, j| K[(i, j + 3)]);
        Ok(Self {
            A,
            B,
            B_inv,
            K1,
            K2,
            riccati_residual: dare_residual(&phi, &gamma, &Q, &R, &X),
            closed_loop_radius: spectral_radius(&closed),
        })
    }

    /// Eq. 7 at the measured `state` for the reference `desired` with acceleration
    /// `desired_accel` (NED). Returns τ = [X N, Y N, N N m] in the body frame.
    pub fn control(
        &self,
        state: &PlanarMotion,
        desired: &PlanarMotion,
        desired_accel: &Vector3<f64>,
    ) -> Vector3<f64> {
        let yaw = state.q.z;
        let to_body = |v: &Vector3<f64>| {
            let (s, c) = yaw.sin_cos();
            Vector3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z)
        };
        let mut e = state.q - desired.q;
        e.z = wrap_angle(e.z);
        let e = to_body(&e);
        let e_dot = to_body(&(state.q_dot - desired.q_dot));
        let qd_dot = to_body(&desired.q_dot);
        let qd_ddot = to_body(desired_accel);
        -self.B_inv * self.A * qd_dot + self.B_inv * qd_ddot - self.K1 * e - self.K2 * e_dot
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn scalar_dare_matches_its_closed_form() {
        // x = q + a²x − a²b²x²/(r + b²x)  ⇔  b²x² + (r − a²r − qb²)x − qr = 0.
        let (a, b, q, r) = (1.2, 0.5, 2.0, 0.7);
        let x = solve_dare(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .expect("solves");
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let expected = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert_relative_eq!(x[(0, 0)], expected, epsilon = 1e-12);
    }

    #[test]
    fn double_integrator_textbook_case() {
        // ẍ = u, Q = I, R = 1: as T → 0 the discrete gain tends to the continuous one,
        // K = [1, √3] (the classic result, e.g. Anderson & Moore, Optimal Control).
        let f = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let g = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let t = 1e-3;
        let (phi, gamma) = discretise(&f, &g, t);
        assert_relative_eq!(phi[(0, 1)], t, epsilon = 1e-15);
        assert_relative_eq!(gamma[(0, 0)], t * t / 2.0, epsilon = 1e-15);
        // Discrete weights equivalent to the continuous cost: Q T, R T.
        let q = DMatrix::identity(2, 2) * t;
        let r = DMatrix::from_element(1, 1, t);
        let x = solve_dare(&phi, &gamma, &q, &r).expect("solves");
        let k = lqr_gain(&phi, &gamma, &r, &x).expect("gain");
        assert_relative_eq!(k[(0, 0)], 1.0, epsilon = 2e-3);
        assert_relative_eq!(k[(0, 1)], 3f64.sqrt(), epsilon = 2e-3);
        assert!(dare_residual(&phi, &gamma, &q, &r, &x) < 1e-9);
    }

    #[test]
    fn wamv_tracking_gains_are_stabilising_and_solve_the_riccati_equation() {
        let c = TrackingController::new(&HullConfig::default(), &TrackingConfig::default(), 0.05)
            .expect("designs");
        assert!(c.riccati_residual < 1e-9, "residual {}", c.riccati_residual);
        assert!(
            c.closed_loop_radius < 1.0,
            "radius {}",
            c.closed_loop_radius
        );
        // Decoupled axes: surge, sway and yaw gains are diagonal and positive.
        for i in 0..3 {
            assert!(c.K1[(i, i)] > 0.0 && c.K2[(i, i)] > 0.0);
        }
        assert!(c.K1[(0, 1)].abs() < 1e-9 && c.K2[(1, 2)].abs() < 1e-9);
    }

    #[test]
    fn at_rest_on_the_reference_the_law_asks_for_nothing() {
        let c = TrackingController::new(&HullConfig::default(), &TrackingConfig::default(), 0.05)
            .expect("designs");
        let here = PlanarMotion {
            q: Vector3::new(3.0, -2.0, 0.4),
            q_dot: Vector3::zeros(),
        };
        assert!(c.control(&here, &here, &Vector3::zeros()).norm() < 1e-12);
        // 1 m north of the reference, heading north: pushed back south (negative surge).
        let ahead = PlanarMotion {
            q: Vector3::new(4.0, -2.0, 0.0),
            q_dot: Vector3::zeros(),
        };
        let reference = PlanarMotion {
            q: Vector3::new(3.0, -2.0, 0.0),
            q_dot: Vector3::zeros(),
        };
        let tau = c.control(&ahead, &reference, &Vector3::zeros());
        assert!(
            tau.x < 0.0 && tau.y.abs() < 1e-9 && tau.z.abs() < 1e-9,
            "{tau}"
        );
        // Cruising on the reference at 1.5 m/s north: the feed-forward balances the damping.
        let cruise = PlanarMotion {
            q: Vector3::zeros(),
            q_dot: Vector3::new(1.5, 0.0, 0.0),
        };
        let tau = c.control(&cruise, &cruise, &Vector3::zeros());
        assert_relative_eq!(
            tau.x,
            HullConfig::default().surge_damping_linear * 1.5,
            epsilon = 1e-9
        );
    }
}
