//! A generic unscented Kalman filter (Van der Merwe & Wan 2001; Van der Merwe 2004, §3.5.1):
//! scaled sigma points with parameters α, β, κ, additive process and measurement noise (the
//! form of paper eq. 21), fixed-size state `N` and measurement `M`, all working memory
//! allocated once at construction.
//!
//! Angles in the state or a measurement are declared by index: their sigma-point means are
//! circular (atan2 of the weighted sines and cosines) and their residuals wrapped to (−π, π].
//!
//! The covariance update is the symmetric "Joseph-like" form
//! P⁺ = P⁻ − K P_xyᵀ − P_xy Kᵀ + K S Kᵀ, then symmetrised. In exact arithmetic it equals the
//! textbook P⁻ − K S Kᵀ, but it is a sum of terms that stay symmetric in floating point, and a
//! failed Cholesky factorisation (a covariance that lost positive definiteness) is reported as
//! an error with the filter left as it was, never silently propagated. A square-root UKF would
//! make that failure impossible by construction, but its rank-one downdates with the negative
//! zeroth weight that small α gives can fail themselves, and it costs a QR per step; with 15
//! states and a Cholesky per step this form is cheaper, and the property test and the
//! consistency runs check that P stays symmetric positive definite.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::kinematics::wrap_angle;

/// Scaled sigma-point parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaParams {
    /// Spread of the points about the mean (small, e.g. 1e-3 … 1).
    pub alpha: f64,
    /// Prior knowledge of the distribution (2 is optimal for a Gaussian).
    pub beta: f64,
    /// Secondary scaling (0 or 3 − n).
    pub kappa: f64,
}

impl Default for SigmaParams {
    /// α = 0.5 keeps the points within the filter's attitude linearity on a boat (a few
    /// degrees of spread) without the large negative zeroth weight of α = 1e-3.
    fn default() -> Self {
        Self {
            alpha: 0.5,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

/// Why a filter step failed; the filter is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum UkfError {
    /// The state covariance is not positive definite.
    #[error("state covariance is not positive definite")]
    NotPositiveDefinite,
    /// The innovation covariance is not positive definite.
    #[error("innovation covariance is not positive definite")]
    InnovationNotPositiveDefinite,
    /// A model produced NaN or infinity.
    #[error("a model produced a non-finite value")]
    NonFinite,
    /// Predictions, measurement and noise of different sizes.
    #[error("measurement, predictions and noise differ in size")]
    SizeMismatch,
}

/// The result of an update of a measurement whose size is known only at run time.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicInnovation {
    /// y − ŷ.
    pub residual: DVector<f64>,
    /// Normalised innovation squared (χ² with the measurement's size when consistent).
    pub nis: f64,
    /// False when the gate rejected the measurement (the state was not changed).
    pub accepted: bool,
}

/// The result of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<const M: usize> {
    /// y − ŷ (angles wrapped).
    pub residual: SVector<f64, M>,
    /// Innovation covariance S.
    pub covariance: SMatrix<f64, M, M>,
    /// Normalised innovation squared, νᵀS⁻¹ν (χ²(M) when consistent).
    pub nis: f64,
    /// False when the gate rejected the measurement (the state was not changed).
    pub accepted: bool,
}

/// An unscented Kalman filter with `N` states.
#[derive(Debug, Clone)]
pub struct Ukf<const N: usize> {
    /// State estimate.
    pub x: SVector<f64, N>,
    /// State covariance.
    pub p: SMatrix<f64, N, N>,
    lambda: f64,
    wm: Vec<f64>,
    wc: Vec<f64>,
    sigmas: Vec<SVector<f64, N>>,
    /// Predicted measurements of the sigma points, column after column (any M).
    predicted: Vec<f64>,
    state_angles: Vec<usize>,
}

/// Measurement sizes up to this need no allocation after construction.
pub const MAX_PREALLOCATED_MEASUREMENT: usize = 16;

/// The weighted mean of the points `point(0..weights.len())`, circular for the indices in
/// `angles`.
fn weighted_mean<const D: usize>(
    point: impl Fn(usize) -> SVector<f64, D>,
    weights: &[f64],
    angles: &[usize],
) -> SVector<f64, D> {
    let mut mean = SVector::<f64, D>::zeros();
    for (i, w) in weights.iter().enumerate() {
        mean += point(i) * *w;
    }
    for &a in angles {
        let (mut s, mut c) = (0.0, 0.0);
        for (i, w) in weights.iter().enumerate() {
            let v = point(i)[a];
            s += w * v.sin();
            c += w * v.cos();
        }
        mean[a] = s.atan2(c);
    }
    mean
}

/// acc += a bᵀ w, in place. Each element is rounded as `a * b.transpose() * w` rounds it
/// ((a_i b_j) w, then the sum), so the filter's numbers do not change; the expression
/// builds two temporary matrices per sigma point, and those copies were a fifth of
/// `predict`.
fn add_weighted_outer<const R: usize, const C: usize>(
    acc: &mut SMatrix<f64, R, C>,
    a: &SVector<f64, R>,
    b: &SVector<f64, C>,
    w: f64,
) {
    // Column-major: each column of acc is a scaled by one b_j.
    for (column, &bj) in acc.as_mut_slice().chunks_exact_mut(R).zip(b.iter()) {
        for (x, &ai) in column.iter_mut().zip(a.iter()) {
            *x += ai * bj * w;
        }
    }
}

/// a − b, wrapped for the indices in `angles`.
fn residual<const D: usize>(
    a: &SVector<f64, D>,
    b: &SVector<f64, D>,
    angles: &[usize],
) -> SVector<f64, D> {
    let mut d = a - b;
    for &i in angles {
        d[i] = wrap_angle(d[i]);
    }
    d
}

impl<const N: usize> Ukf<N> {
    /// A filter at `x` with covariance `p`; `state_angles` lists the angle components.
    pub fn new(
        x: SVector<f64, N>,
        p: SMatrix<f64, N, N>,
        params: SigmaParams,
        state_angles: &[usize],
    ) -> Self {
        let n = N as f64;
        let lambda = params.alpha * params.alpha * (n + params.kappa) - n;
        let mut wm = vec![1.0 / (2.0 * (n + lambda)); 2 * N + 1];
        let mut wc = wm.clone();
        wm[0] = lambda / (n + lambda);
        wc[0] = wm[0] + (1.0 - params.alpha * params.alpha + params.beta);
        Self {
            x,
            p,
            lambda,
            wm,
            wc,
            sigmas: vec![SVector::zeros(); 2 * N + 1],
            predicted: Vec::with_capacity((2 * N + 1) * MAX_PREALLOCATED_MEASUREMENT),
            state_angles: state_angles.to_vec(),
        }
    }

    /// The mean weights (for tests and reference implementations).
    pub fn mean_weights(&self) -> &[f64] {
        &self.wm
    }

    /// The covariance weights.
    pub fn covariance_weights(&self) -> &[f64] {
        &self.wc
    }

    fn draw_sigmas(&mut self) -> Result<(), UkfError> {
        let scaled = self.p * (N as f64 + self.lambda);
        let l = scaled.cholesky().ok_or(UkfError::NotPositiveDefinite)?.l();
        self.sigmas[0] = self.x;
        for i in 0..N {
            let col = l.column(i);
            self.sigmas[1 + i] = self.x + col;
            self.sigmas[1 + N + i] = self.x - col;
        }
        Ok(())
    }

    /// Predict through `f` with additive process noise `q`.
    pub fn predict(
        &mut self,
        f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
        q: &SMatrix<f64, N, N>,
    ) -> Result<(), UkfError> {
        self.draw_sigmas()?;
        for s in self.sigmas.iter_mut() {
            *s = f(s);
        }
        if self.sigmas.iter().any(|s| !s.iter().all(|v| v.is_finite())) {
            return Err(UkfError::NonFinite);
        }
        let x = weighted_mean(|i| self.sigmas[i], &self.wm, &self.state_angles);
        let mut p = *q;
        for (s, w) in self.sigmas.iter().zip(&self.wc) {
            let d = residual(s, &x, &self.state_angles);
            add_weighted_outer(&mut p, &d, &d, *w);
        }
        self.x = x;
        self.p = (p + p.transpose()) * 0.5;
        Ok(())
    }

    /// Update with measurement `y` of model `h` with additive noise `r`; `measurement_angles`
    /// lists the angle components of y. With `gate = Some(g)`, a measurement whose NIS exceeds
    /// `g` is rejected: the innovation is returned with `accepted = false` and the state is
    /// left as it was.
    pub fn update<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
        r: &SMatrix<f64, M, M>,
        measurement_angles: &[usize],
        gate: Option<f64>,
    ) -> Result<Innovation<M>, UkfError> {
        self.draw_sigmas()?;
        self.predicted.clear();
        for sig in &self.sigmas {
            self.predicted.extend_from_slice(h(sig).as_slice());
        }
        if !self.predicted.iter().all(|c| c.is_finite()) {
            return Err(UkfError::NonFinite);
        }
        let predicted = &self.predicted;
        let y_at = |i: usize| SVector::<f64, M>::from_column_slice(&predicted[i * M..(i + 1) * M]);
        let y_hat = weighted_mean(y_at, &self.wm, measurement_angles);
        let mut s = *r;
        let mut pxy = SMatrix::<f64, N, M>::zeros();
        for (i, (sig, w)) in self.sigmas.iter().zip(&self.wc).enumerate() {
            let dy = residual(&y_at(i), &y_hat, measurement_angles);
            let dx = residual(sig, &self.x, &self.state_angles);
            add_weighted_outer(&mut s, &dy, &dy, *w);
            add_weighted_outer(&mut pxy, &dx, &dy, *w);
        }
        let s = (s + s.transpose()) * 0.5;
        let chol = s
            .cholesky()
            .ok_or(UkfError::InnovationNotPositiveDefinite)?;
        let nu = residual(y, &y_hat, measurement_angles);
        let nis = nu.dot(&chol.solve(&nu));
        let accepted = gate.is_none_or(|g| nis <= g);
        if accepted {
            // K = P_xy S⁻¹, via S Kᵀ = P_xyᵀ.
            let k = chol.solve(&pxy.transpose()).transpose();
            let mut x = self.x + k * nu;
            for &i in &self.state_angles {
                x[i] = wrap_angle(x[i]);
            }
            let kp = k * pxy.transpose();
            let p = self.p - kp - kp.transpose() + k * s * k.transpose();
            let p = (p + p.transpose()) * 0.5;
            if p.cholesky().is_none() {
                return Err(UkfError::NotPositiveDefinite);
            }
            self.x = x;
            self.p = p;
        }
        Ok(Innovation {
            residual: nu,
            covariance: s,
            nis,
            accepted,
        })
    }
}

impl<const N: usize> Ukf<N> {
    /// The sigma points of the present estimate, for a measurement model evaluated outside
    /// the filter (one whose size, or whose components, depend on what the model returns at
    /// the points, like the beams of grid SLAM). Hand the predictions to
    /// [`Self::update_predicted`] before anything else changes the filter.
    pub fn sigma_points(&mut self) -> Result<&[SVector<f64, N>], UkfError> {
        self.draw_sigmas()?;
        Ok(&self.sigmas)
    }

    /// Update with measurement `y` (no angle components) whose model, evaluated at the
    /// points of [`Self::sigma_points`], gave `predicted` (one column per point, in their
    /// order), with additive noise `r`; the gate as in [`Self::update`]. The same equations
    /// as [`Self::update`], in run-time sized matrices.
    pub fn update_predicted(
        &mut self,
        y: &DVector<f64>,
        predicted: &DMatrix<f64>,
        r: &DMatrix<f64>,
        gate: Option<f64>,
    ) -> Result<DynamicInnovation, UkfError> {
        let m = y.len();
        if predicted.shape() != (m, 2 * N + 1) || r.shape() != (m, m) {
            return Err(UkfError::SizeMismatch);
        }
        if !predicted.iter().chain(y.iter()).all(|v| v.is_finite()) {
            return Err(UkfError::NonFinite);
        }
        // The points `predicted` was evaluated at: the present (x, P) draws them again.
        self.draw_sigmas()?;
        let y_hat = predicted * DVector::from_column_slice(&self.wm);
        let mut s = r.clone();
        let mut pxy = DMatrix::<f64>::zeros(N, m);
        for (i, (sig, w)) in self.sigmas.iter().zip(&self.wc).enumerate() {
            let dy = predicted.column(i) - &y_hat;
            let dx = residual(sig, &self.x, &self.state_angles);
            s += &dy * dy.transpose() * *w;
            pxy += DVector::from_column_slice(dx.as_slice()) * dy.transpose() * *w;
        }
        let s = (&s + s.transpose()) * 0.5;
        let chol = s
            .clone()
            .cholesky()
            .ok_or(UkfError::InnovationNotPositiveDefinite)?;
        let nu = y - &y_hat;
        let nis = nu.dot(&chol.solve(&nu));
        let accepted = gate.is_none_or(|g| nis <= g);
        if accepted {
            let k = chol.solve(&pxy.transpose()).transpose();
            let mut x = self.x + SVector::<f64, N>::from_column_slice((&k * &nu).as_slice());
            for &i in &self.state_angles {
                x[i] = wrap_angle(x[i]);
            }
            let kp = &k * pxy.transpose();
            let change = &kp + kp.transpose() - &k * &s * k.transpose();
            let p = self.p - SMatrix::<f64, N, N>::from_column_slice(change.as_slice());
            let p = (p + p.transpose()) * 0.5;
            if p.cholesky().is_none() {
                return Err(UkfError::NotPositiveDefinite);
            }
            self.x = x;
            self.p = p;
        }
        Ok(DynamicInnovation {
            residual: nu,
            nis,
            accepted,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
    use proptest::prelude::*;

    proptest! {
        /// The in-place sum rounds every element as the matrix expression does, to the bit.
        #[test]
        fn the_in_place_outer_sum_equals_the_expression_to_the_bit(
            a in proptest::array::uniform18(-1e3f64..1e3),
            b in proptest::array::uniform6(-1e3f64..1e3),
            w in -2.0f64..2.0,
            start in -1e3f64..1e3,
        ) {
            let (a, b) = (SVector::<f64, 18>::from(a), SVector::<f64, 6>::from(b));
            let mut acc = SMatrix::<f64, 18, 6>::from_element(start);
            let mut want = acc;
            add_weighted_outer(&mut acc, &a, &b, w);
            want += a * b.transpose() * w;
            for (x, y) in acc.iter().zip(want.iter()) {
                prop_assert_eq!(x.to_bits(), y.to_bits());
            }
        }
    }

    /// A constant-velocity target in 2-D, position measured: linear, so the UKF must equal
    /// the Kalman filter exactly (up to rounding).
    #[test]
    fn on_a_linear_model_the_ukf_is_the_kalman_filter() {
        let dt = 0.1;
        let f = Matrix4::new(
            1.0, 0.0, dt, 0.0, //
            0.0, 1.0, 0.0, dt, //
            0.0, 0.0, 1.0, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        );
        let h = nalgebra::Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let q = Matrix4::from_diagonal(&Vector4::new(1e-3, 1e-3, 1e-2, 1e-2));
        let r = Matrix2::from_diagonal(&Vector2::new(0.25, 0.16));
        let x0 = Vector4::new(1.0, -2.0, 0.5, 0.3);
        let p0 = Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 1.0, 1.0));
        // With α = 1e-3 the weights are ±1/(α²n) ≈ ±2.5·10⁵ and the sums cancel, so that case
        // agrees to 1e-6 only: one reason the default α is 0.5.
        for (params, tolerance) in [
            (SigmaParams::default(), 1e-9),
            (
                SigmaParams {
                    alpha: 1.0,
                    beta: 0.0,
                    kappa: -1.0,
                },
                1e-9,
            ),
            (
                SigmaParams {
                    alpha: 1e-3,
                    beta: 2.0,
                    kappa: 0.0,
                },
                1e-6,
            ),
        ] {
            let mut ukf = Ukf::new(x0, p0, params, &[]);
            let (mut x, mut p) = (x0, p0);
            for k in 0..50 {
                let y = Vector2::new((k as f64 * 0.37).sin() * 3.0, k as f64 * 0.05);
                ukf.predict(|s| f * s, &q).expect("predict");
                x = f * x;
                p = f * p * f.transpose() + q;
                let inn = ukf.update(&y, |s| h * s, &r, &[], None).expect("update");
                let s = h * p * h.transpose() + r;
                let k_gain = p * h.transpose() * s.try_inverse().expect("S invertible");
                let nu = y - h * x;
                x += k_gain * nu;
                p = (Matrix4::identity() - k_gain * h) * p;
                assert!((inn.residual - nu).norm() < tolerance);
                assert!(
                    (ukf.x - x).norm() < tolerance,
                    "{params:?} step {k}: {} vs {x}",
                    ukf.x
                );
                assert!((ukf.p - p).norm() < tolerance, "{params:?} step {k}");
            }
        }
    }

    #[test]
    fn angles_average_across_the_wrap_and_gating_rejects_without_changing_anything() {
        let x0 = Vector2::new(3.1, 0.0);
        let p0 = Matrix2::from_diagonal(&Vector2::new(0.01, 1.0));
        let mut ukf = Ukf::new(x0, p0, SigmaParams::default(), &[0]);
        // Rotate by 0.1 rad: the mean crosses +π and lands near −3.08, not near 0.
        ukf.predict(|s| Vector2::new(s[0] + 0.1, s[1]), &Matrix2::zeros())
            .expect("predict");
        assert!((ukf.x[0] - wrap_angle(3.2)).abs() < 1e-9, "{}", ukf.x[0]);
        assert!(ukf.p[(0, 0)] < 0.0101, "spread did not blow up: {}", ukf.p);
        let before = (ukf.x, ukf.p);
        let inn = ukf
            .update(
                &nalgebra::Vector1::new(50.0),
                |s| nalgebra::Vector1::new(s[1]),
                &nalgebra::Matrix1::new(0.01),
                &[],
                Some(9.0),
            )
            .expect("update");
        assert!(!inn.accepted && inn.nis > 9.0);
        assert_eq!((ukf.x, ukf.p), before);
        // A measurement of the angle across the wrap: small residual, not 2π.
        let inn = ukf
            .update(
                &nalgebra::Vector1::new(3.13),
                |s| nalgebra::Vector1::new(s[0]),
                &nalgebra::Matrix1::new(0.01),
                &[0],
                None,
            )
            .expect("update");
        assert!(inn.residual[0].abs() < 0.1, "{}", inn.residual[0]);
    }

    /// The run-time sized update equals the fixed-size one on the same nonlinear model.
    #[test]
    fn an_update_from_predictions_equals_the_fixed_size_update() {
        let x0 = Vector4::new(3.0, -1.0, 0.2, 0.1);
        let p0 = Matrix4::from_diagonal(&Vector4::new(0.5, 0.7, 0.1, 0.2));
        let h = |s: &Vector4<f64>| Vector2::new(s[0].hypot(s[1]), s[0] * s[2] + s[3].sin());
        let r = Matrix2::new(0.04, 0.01, 0.01, 0.09);
        let y = Vector2::new(3.3, 0.9);
        let mut fixed = Ukf::new(x0, p0, SigmaParams::default(), &[]);
        let mut dynamic = fixed.clone();
        let inn = fixed.update(&y, h, &r, &[], None).expect("update");
        let points = dynamic.sigma_points().expect("points").to_vec();
        let mut predicted = DMatrix::zeros(2, points.len());
        for (i, p) in points.iter().enumerate() {
            predicted.set_column(i, &h(p));
        }
        let dr = DMatrix::from_column_slice(2, 2, r.as_slice());
        let dy = DVector::from_column_slice(y.as_slice());
        let dinn = dynamic
            .update_predicted(&dy, &predicted, &dr, None)
            .expect("update");
        assert!((dinn.nis - inn.nis).abs() < 1e-12);
        assert!((dynamic.x - fixed.x).norm() < 1e-12);
        assert!((dynamic.p - fixed.p).norm() < 1e-12);
        // Gated out: nothing changes; sizes that disagree are refused.
        let before = (dynamic.x, dynamic.p);
        let far = DVector::from_column_slice(&[30.0, 0.9]);
        let g = dynamic
            .update_predicted(&far, &predicted, &dr, Some(9.0))
            .expect("update");
        assert!(!g.accepted);
        assert_eq!((dynamic.x, dynamic.p), before);
        assert_eq!(
            dynamic.update_predicted(&DVector::zeros(3), &predicted, &dr, None),
            Err(UkfError::SizeMismatch)
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn covariance_stays_symmetric_positive_definite(
            seed in prop::collection::vec((-10.0f64..10.0, 1e-4f64..10.0), 8),
            measurements in prop::collection::vec(-100.0f64..100.0, 20),
        ) {
            // A nonlinear 4-state model (range and bearing of a moving point).
            let x0 = Vector4::new(seed[0].0, seed[1].0, seed[2].0 * 0.1, seed[3].0 * 0.1);
            let p0 = Matrix4::from_diagonal(&Vector4::new(seed[4].1, seed[5].1, seed[6].1, seed[7].1));
            let mut ukf = Ukf::new(x0 + Vector4::new(20.0, 0.0, 0.0, 0.0), p0, SigmaParams::default(), &[]);
            let q = Matrix4::from_diagonal(&Vector4::new(1e-4, 1e-4, 1e-3, 1e-3));
            let r = Matrix2::from_diagonal(&Vector2::new(0.5, 0.01));
            for (i, m) in measurements.iter().enumerate() {
                ukf.predict(|s| Vector4::new(s[0] + 0.1 * s[2], s[1] + 0.1 * s[3], s[2], s[3]), &q).expect("predict");
                let y = Vector2::new(m.abs() + 1.0, (i as f64 * 0.3).sin());
                let h = |s: &Vector4<f64>| Vector2::new(s[0].hypot(s[1]), s[1].atan2(s[0]));
                if let Err(e) = ukf.update(&y, h, &r, &[1], None) {
                    prop_assert!(false, "{e}");
                }
                prop_assert!((ukf.p - ukf.p.transpose()).norm() <= 1e-12 * ukf.p.norm());
                prop_assert!(ukf.p.cholesky().is_some(), "P lost positive definiteness: {}", ukf.p);
            }
        }
    }
}
