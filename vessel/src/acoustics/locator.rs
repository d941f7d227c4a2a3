//! The pinger's position from every ping so far.
//!
//! A ping's delays fix a direction, not a range (at fifty metres the wavefront's curvature
//! across a metre of array is a few millimetres and eq. 49's ranges are far too loose); the
//! range comes from pings heard from different places as the vessel moves, from the depth
//! prior when the pinger is seen steeply, and from the wavefront's curvature and the
//! amplitude ranges near it. So the locator keeps the last [`AcousticsConfig::max_pings`]
//! pings with the vessel's pose at each, and fits the pinger's position s to all of them by
//! Levenberg-Marquardt on the exact spherical-wave model:
//!
//! τ_c(s) = (|s − h_c| − |s − h₀|) / c, with the hydrophones h at that ping's pose,
//!
//! each ping weighted by its delays' covariance plus what the pose's own uncertainty does to
//! them (position, roll, pitch and yaw, by finite differences), its eq. 49 range when it has
//! one, a Gaussian prior on the depth ([`AcousticsConfig::depth_prior_m`]), and Huber weights
//! so a ping whose cycles slipped pulls with bounded force. The covariance is the inverse of
//! the normal matrix at the solution.
//!
//! A new ping is gated against the estimate (χ²(3) at 0.999 on its delays) once the estimate
//! has [`GATE_AFTER_PINGS`]; [`RESET_AFTER_REJECTIONS`] rejections in a row mean the estimate,
//! not the pings, is wrong, and the locator starts again from the latest pings.
//!
//! Shortcoming, stated: the heading error is mostly a bias shared by successive pings, and
//! treating it as independent per ping makes the covariance of many pings too small by up to
//! the heading sigma times the range.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};

use super::geometry::{ArrayPose, PingFix, ResolvedDelays, rotation};
use super::{AcousticsConfig, HYDROPHONES};
use crate::estimation::navigator::chi2_999;

/// Pings before new ones are gated against the estimate.
pub const GATE_AFTER_PINGS: usize = 8;
/// Rejections in a row after which the locator starts again.
pub const RESET_AFTER_REJECTIONS: u32 = 4;
/// Huber's threshold on a ping's normalised residual.
pub const HUBER_K: f64 = 3.0;
/// The pinger is at least this deep, m: it sits on the bottom (RobotX's are metres down),
/// and the solutions that a few pings' delays allow just under the array (a shallow pinger
/// a few metres off fits one ping's wavefront curvature) are ruled out.
pub const MIN_DEPTH_M: f64 = 1.5;

/// One ping as the locator keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingRecord {
    /// When it arrived, s.
    pub time_s: f64,
    /// The vessel's pose then.
    pub pose: ArrayPose,
    /// Its delays and their covariance.
    pub delays: ResolvedDelays,
    /// Its eq. 49 range from hydrophone 0 and sigma, m.
    pub range_m: Option<(f64, f64)>,
}

/// The pinger's estimated position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingerEstimate {
    /// NED, m (down is the depth).
    pub position_ned_m: Vector3<f64>,
    /// Its covariance, m².
    pub covariance: Matrix3<f64>,
    /// Pings in the fit.
    pub pings: usize,
}

/// Why a ping was not fused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejected {
    /// Its delays disagree with the estimate.
    #[error("delays {mahalanobis2:.1} (χ²₃) from the estimate's prediction")]
    Gate {
        /// The squared Mahalanobis distance.
        mahalanobis2: f64,
    },
}

/// The batch filter over the pinger's position.
#[derive(Debug, Clone)]
pub struct PingerLocator {
    config: AcousticsConfig,
    pings: VecDeque<PingRecord>,
    estimate: Option<PingerEstimate>,
    rejected_in_row: u32,
    /// Pings fused.
    pub accepted: u64,
    /// Pings gated out.
    pub rejected: u64,
    /// Times the locator started again.
    pub resets: u64,
}

impl PingerLocator {
    /// No pings yet.
    pub fn new(config: &AcousticsConfig) -> Self {
        Self {
            config: config.clone(),
            pings: VecDeque::new(),
            estimate: None,
            rejected_in_row: 0,
            accepted: 0,
            rejected: 0,
            resets: 0,
        }
    }

    /// The estimate, once there is one.
    pub fn estimate(&self) -> Option<&PingerEstimate> {
        self.estimate.as_ref()
    }

    /// The pings in the fit.
    pub fn pings(&self) -> impl Iterator<Item = &PingRecord> {
        self.pings.iter()
    }

    /// The delays `pose` would hear from the estimate, with their covariance (the estimate's
    /// through the model), for resolving a new ping's cycles; `None` before an estimate.
    pub fn predict(&self, pose: &ArrayPose) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let e = self.estimate.as_ref()?;
        let h = pose.hydrophones_ned(&self.config.hydrophones_m);
        let (tau, j) = model(&e.position_ned_m, &h, self.config.sound_speed_mps);
        Some((tau, j * e.covariance * j.transpose()))
    }

    /// Fuses one ping's fix: gated, then the whole window refitted.
    pub fn add(
        &mut self,
        fix: &PingFix,
        delays: &ResolvedDelays,
        pose: &ArrayPose,
    ) -> Result<PingerEstimate, Rejected> {
        let record = PingRecord {
            time_s: fix.time_s,
            pose: *pose,
            delays: *delays,
            range_m: fix.range_m,
        };
        if let Some(e) = self.estimate.filter(|e| e.pings >= GATE_AFTER_PINGS) {
            let h = pose.hydrophones_ned(&self.config.hydrophones_m);
            let (tau, j) = model(&e.position_ned_m, &h, self.config.sound_speed_mps);
            let s =
                self.effective_cov(&record, &e.position_ned_m) + j * e.covariance * j.transpose();
            let nu = delays.delay_s - tau;
            let m2 = s
                .try_inverse()
                .map_or(f64::INFINITY, |inv| nu.dot(&(inv * nu)));
            if m2 > chi2_999(3) {
                self.rejected += 1;
                self.rejected_in_row += 1;
                if self.rejected_in_row < RESET_AFTER_REJECTIONS {
                    return Err(Rejected::Gate { mahalanobis2: m2 });
                }
                // The estimate is what is wrong: keep only the latest pings.
                self.resets += 1;
                let keep = RESET_AFTER_REJECTIONS as usize - 1;
                let drop = self.pings.len().saturating_sub(keep);
                self.pings.drain(..drop);
                self.estimate = None;
            }
        }
        self.rejected_in_row = 0;
        self.accepted += 1;
        self.pings.push_back(record);
        while self.pings.len() > self.config.max_pings {
            self.pings.pop_front();
        }
        // From the estimate so far and from this ping's own ray: the delays of a few pings
        // have local minima (a pinger close under the array fits the wavefront's curvature
        // of one ping), so the lower cost wins.
        let fresh = self.solve(self.initial_guess(fix));
        let estimate = match self.estimate {
            Some(e) => {
                let kept = self.solve(e.position_ned_m);
                if self.cost_at(&kept.position_ned_m) <= self.cost_at(&fresh.position_ned_m) {
                    kept
                } else {
                    fresh
                }
            }
            None => fresh,
        };
        self.estimate = Some(estimate);
        Ok(estimate)
    }

    /// Where to start from one ping: its eq. 49 position, or along its ray to the prior depth.
    fn initial_guess(&self, fix: &PingFix) -> Vector3<f64> {
        if let Some((p, _)) = fix.position {
            return Vector3::new(p.x, p.y, p.z.max(MIN_DEPTH_M));
        }
        let u = fix.direction_ned;
        let depth = self.config.depth_prior_m[0];
        let r = if u.z > 0.05 {
            ((depth - fix.origin_ned_m.z) / u.z).clamp(3.0, 150.0)
        } else {
            30.0
        };
        let s = fix.origin_ned_m + r * u;
        Vector3::new(s.x, s.y, s.z.max(MIN_DEPTH_M))
    }

    /// A ping's delay covariance with its pose's uncertainty added at pinger position `s`.
    fn effective_cov(&self, p: &PingRecord, s: &Vector3<f64>) -> Matrix3<f64> {
        let c = self.config.sound_speed_mps;
        let body = &self.config.hydrophones_m;
        let h = p.pose.hydrophones_ned(body);
        let (_, j) = model(s, &h, c);
        // Moving the vessel by δ moves every hydrophone by δ: the delays change by −J δ.
        let mut cov = p.delays.cov + j * p.pose.position_cov * j.transpose();
        let eps = 1e-3;
        for axis in 0..3 {
            let std = p.pose.rpy_std_rad[axis];
            if std <= 0.0 {
                continue;
            }
            let turned = |sign: f64| {
                let mut rpy = p.pose.rpy_rad;
                rpy[axis] += sign * eps;
                let r = rotation(rpy);
                let h: [Vector3<f64>; HYDROPHONES] =
                    body.map(|b| p.pose.position_ned_m + r * Vector3::from(b));
                model(s, &h, c).0
            };
            let d = (turned(1.0) - turned(-1.0)) / (2.0 * eps);
            cov += std * std * d * d.transpose();
        }
        cov
    }

    /// Each kept ping's weight (its effective covariance's inverse) with the pinger at `s`.
    fn weights(&self, s: &Vector3<f64>) -> Vec<Matrix3<f64>> {
        self.pings
            .iter()
            .map(|p| {
                self.effective_cov(p, s)
                    .try_inverse()
                    .unwrap_or_else(Matrix3::zeros)
            })
            .collect()
    }

    /// The Huber-weighted normal matrix, gradient and cost with the pinger at `s`.
    fn normal(
        &self,
        s: &Vector3<f64>,
        weights: &[Matrix3<f64>],
    ) -> (Matrix3<f64>, Vector3<f64>, f64) {
        let c = self.config.sound_speed_mps;
        let [depth_mean, depth_std] = self.config.depth_prior_m;
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        let mut cost = 0.0;
        for (p, w) in self.pings.iter().zip(weights) {
            let hyd = p.pose.hydrophones_ned(&self.config.hydrophones_m);
            let (tau, j) = model(s, &hyd, c);
            let r = p.delays.delay_s - tau;
            let m2 = r.dot(&(w * r));
            let m = m2.sqrt();
            let k = if m > HUBER_K { HUBER_K / m } else { 1.0 };
            cost += if m > HUBER_K {
                2.0 * HUBER_K * m - HUBER_K * HUBER_K
            } else {
                m2
            };
            h += k * j.transpose() * w * j;
            g += k * j.transpose() * w * r;
            if let Some((range, std)) = p.range_m {
                let d = s - hyd[0];
                let dist = d.norm().max(1e-6);
                let jr = d / dist;
                let rr = range - dist;
                let wr = 1.0 / (std * std);
                cost += wr * rr * rr;
                h += wr * jr * jr.transpose();
                g += wr * jr * rr;
            }
        }
        let wd = 1.0 / (depth_std * depth_std);
        let rd = depth_mean - s.z;
        cost += wd * rd * rd;
        h[(2, 2)] += wd;
        g.z += wd * rd;
        (h, g, cost)
    }

    /// The cost of the pinger at `s`, every ping weighted as it would be there: what tells
    /// two local minima apart.
    fn cost_at(&self, s: &Vector3<f64>) -> f64 {
        self.normal(s, &self.weights(s)).2
    }

    /// Levenberg-Marquardt from `start` over every kept ping (weights fixed at `start`).
    fn solve(&self, start: Vector3<f64>) -> PingerEstimate {
        let weights = self.weights(&start);
        let normal = |s: &Vector3<f64>| self.normal(s, &weights);
        let mut s = start;
        let (mut h, mut g, mut cost) = normal(&s);
        let mut lambda = 1e-3;
        for _ in 0..30 {
            let mut damped = h;
            for k in 0..3 {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(step) = damped.lu().solve(&g) else {
                break;
            };
            let mut next = s + step;
            next.z = next.z.max(MIN_DEPTH_M);
            let (nh, ng, ncost) = normal(&next);
            if ncost < cost {
                let moved = (next - s).norm();
                (s, h, g, cost) = (next, nh, ng, ncost);
                lambda = (lambda / 3.0).max(1e-9);
                if moved < 1e-4 {
                    break;
                }
            } else {
                lambda *= 10.0;
                if lambda > 1e8 {
                    break;
                }
            }
        }
        let covariance = h.try_inverse().unwrap_or_else(|| Matrix3::identity() * 1e6);
        PingerEstimate {
            position_ned_m: s,
            covariance: (covariance + covariance.transpose()) / 2.0,
            pings: self.pings.len(),
        }
    }
}

/// The delays τ_c(s) = (|s − h_c| − |s − h₀|) / c at hydrophones `h`, and their Jacobian in s.
pub fn model(
    s: &Vector3<f64>,
    h: &[Vector3<f64>; HYDROPHONES],
    c: f64,
) -> (Vector3<f64>, Matrix3<f64>) {
    let d0 = s - h[0];
    let r0 = d0.norm().max(1e-9);
    let u0 = d0 / r0;
    let mut tau = Vector3::zeros();
    let mut j = Matrix3::zeros();
    for k in 1..HYDROPHONES {
        let d = s - h[k];
        let r = d.norm().max(1e-9);
        tau[k - 1] = (r - r0) / c;
        j.set_row(k - 1, &((d / r - u0) / c).transpose());
    }
    (tau, j)
}
