//! Control allocation for two steerable thrusters, paper §2.4.1, eq. 8-16.
//!
//! τ = B(α) f (eq. 8) with f = [F_L, F_R], α = [α_L, α_R] (eq. 9) and
//!
//! ```text
//! B(α) = [ cos α_L                      cos α_R                     ]
//!        [ sin α_L                      sin α_R                     ]   (eq. 10)
//!        [ −l_yL cos α_L + l_xL sin α_L  −l_yR cos α_R + l_xR sin α_R ]   (eq. 11-12)
//! ```
//!
//! The allocation problem (eq. 13) minimises fᵀPf + sᵀMs + (α − α₀)ᵀΩ(α − α₀) subject to
//! B(α)f + s = τ and bounds on f, α and the step α − α₀ (the steering slew over one control
//! step). Its equality is nonlinear in α, so it is solved by SQP (eq. 14-16): linearise about
//! (f_{k−1}, α_{k−1}), solve the QP of eq. 16 for (Δf, Δα, s), step, repeat; (f₀, α₀) is the
//! previous control step's solution.
//!
//! Each QP goes to one Clarabel solver built once in [`ThrustAllocator::new`] and updated in
//! place (`update_A`, `update_b`, `update_q`) with an explicit, fixed sparsity pattern: entries
//! of B and of ∂(B f)/∂α that happen to be zero stay in the pattern. Variables
//! x = [Δf_L, Δf_R, Δα_L, Δα_R, s_X, s_Y, s_N]; Clarabel's form is ½xᵀP̄x + q̄ᵀx with
//! A x + s_cone = b, so P̄ = 2 diag(P, Ω, M), q̄ = [2P f_{k−1}; 2Ω(α_{k−1} − α₀); 0], three rows
//! of equality (eq. 16b) in the zero cone and eight bound rows in the non-negative cone, where
//! the angle rows take the tighter of eq. 16d and 16e.
//!
//! The QP is posed in scaled units so that Clarabel sees numbers of order one whatever the
//! demand: forces and slacks are divided by the largest thrust F_s (and the objective by F_s²),
//! so x = [Δf/F_s, Δα, s/F_s]. Unscaled, a demand of a few kN against M = 10⁶ made the solver
//! report primal infeasibility for a problem that is always feasible (the slack makes it so).
//!
//! A bare SQP step can overshoot: the QP sees the equality only to first order, and on this
//! problem full steps were seen to swing the steering between the two ends of its slew window
//! forever. Because the slack is free, eq. 13 is the same as minimising the smooth function
//! φ(f, α) = fᵀPf + M‖τ − B(α)f‖² + (α − α₀)ᵀΩ(α − α₀) over the box, so each QP step is
//! followed by a backtracking line search on φ (Nocedal & Wright 2006, §18.3 with φ as the
//! merit function): halve the step until φ falls. Points between two feasible points are
//! feasible, since the bounds are a box.
//!
//! Each step's SQP is local, and its steering moves at most one slew step from where it was:
//! under a demand the thrusters cannot meet, it follows φ's slope at hand, which can lead the
//! long way round to the best steering or back and forth. Docked in a beam wind, the loop
//! asked 200-600 N of sway (the thrusters have about 86 N of pure sway) and step-by-step SQP
//! swung both thrusters across their range every 3 s and gave 10-30 N of it; the hull slid
//! onto the bay's fingers. So when the steering at hand leaves [`TARGET_MIN_N`] or more unmet,
//! the allocator also searches the whole steering box ([`ThrustAllocator::best_steering`]: for
//! each steering, the best thrusts held at it, an exact two-variable box QP
//! ([`ThrustAllocator::static_cost`])), and when that steering leaves [`TARGET_MIN_N`] less
//! unmet, it slews straight there, one slew step a control step, the SQP choosing the
//! thrusts (and only the thrusts) on the way. From seed 49's docked demand, this reaches the
//! best steering in 42 steps where step-by-step SQP took 88 (a test checks it). The search
//! runs only while the reference is at rest ([`ThrustAllocator::set_holding`]); with it the
//! detections-mode docking task docked 197 of 200 seeds, against 193 (docs/scores.md).
//! `steering_search = false` gives eq. 13 alone from step to step.

#![allow(non_snake_case)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix3x2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// One thruster as the allocator sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterGeometry {
    /// Lever arm l_x, m.
    pub position_x_m: f64,
    /// Lever arm l_y, m.
    pub position_y_m: f64,
    /// Lowest force (most astern), N.
    pub min_force_n: f64,
    /// Highest force, N.
    pub max_force_n: f64,
    /// Steering range ±, rad.
    pub max_angle_rad: f64,
    /// Largest steering change in one control step (slew rate × step), rad.
    pub max_angle_step_rad: f64,
}

impl ThrusterGeometry {
    /// The allocator's view of a configured thruster for a control period of `dt_s`: the
    /// force range is eq. 17's static thrust at full speed astern and ahead.
    pub fn from_config(t: &crate::sim::thruster::ThrusterConfig, dt_s: f64) -> Self {
        let model = crate::thrust::PropellerModel::new(t.propeller);
        let max = t.propeller.max_speed_radps;
        Self {
            position_x_m: t.position_x_m,
            position_y_m: t.position_y_m,
            min_force_n: model.thrust_n(-max, 0.0),
            max_force_n: model.thrust_n(max, 0.0),
            max_angle_rad: t.max_angle_rad,
            max_angle_step_rad: t.slew_rate_radps * dt_s,
        }
    }
}

/// Weights and iteration limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocationConfig {
    /// P: cost per N² of thrust.
    pub thrust_weight: f64,
    /// Ω: cost per rad² of steering change from the previous step.
    pub steering_weight: f64,
    /// M: cost per N² (or (N m)²) of unmet generalised force; large so s ≈ 0.
    pub slack_weight: f64,
    /// SQP iterations at most per control step.
    pub max_iterations: u32,
    /// Stop when the step is below this (N and rad).
    pub step_tolerance: f64,
    /// When the steering at hand leaves much of the demand unmet, search the whole steering
    /// box and slew straight to the best steering found (see the module docs); off, each
    /// step is eq. 13 alone from the step before.
    pub steering_search: bool,
}

impl Default for AllocationConfig {
    fn default() -> Self {
        Self {
            thrust_weight: 1.0,
            steering_weight: 200.0,
            slack_weight: 1.0e6,
            // Real time: two SQP iterations per 20 Hz step, continued at the next step from
            // this one's solution (the demand moves slowly between steps).
            max_iterations: 2,
            step_tolerance: 1e-4,
            steering_search: true,
        }
    }
}

/// What one allocation did (an outcome, not an error: a saturated allocation is still the
/// best the thrusters can do).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Thrust per thruster, N.
    pub forces_n: [f64; 2],
    /// Steering angle per thruster, rad.
    pub angles_rad: [f64; 2],
    /// τ − B(α) f at the result: what was asked for but not produced [X N, Y N, N N m].
    pub slack: [f64; 3],
    /// SQP iterations taken.
    pub iterations: u32,
    /// Interior-point iterations summed over the QPs.
    pub qp_iterations: u32,
    /// A bound is active or τ was not met.
    pub saturated: bool,
    /// False when a QP failed and the previous solution was held.
    pub solved: bool,
}

/// Why the allocator cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum AllocationError {
    /// A limit makes no sense.
    #[error("thruster {index}: {what}")]
    BadGeometry {
        /// Which thruster.
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// Clarabel refused the problem data.
    #[error("setting up the QP: {0}")]
    Solver(String),
}

/// B(α), eq. 10-12.
pub fn configuration_matrix(
    thrusters: &[ThrusterGeometry; 2],
    angles_rad: [f64; 2],
) -> Matrix3x2<f64> {
    let mut b = Matrix3x2::zeros();
    for (i, (t, a)) in thrusters.iter().zip(angles_rad).enumerate() {
        let (s, c) = a.sin_cos();
        b[(0, i)] = c;
        b[(1, i)] = s;
        b[(2, i)] = -t.position_y_m * c + t.position_x_m * s;
    }
    b
}

/// ∂(B(α) f)/∂α at (α, f): column i is f_i dB_i/dα_i.
pub fn angle_jacobian(
    thrusters: &[ThrusterGeometry; 2],
    angles_rad: [f64; 2],
    forces_n: [f64; 2],
) -> Matrix3x2<f64> {
    let mut j = Matrix3x2::zeros();
    for (i, (t, a)) in thrusters.iter().zip(angles_rad).enumerate() {
        let (s, c) = a.sin_cos();
        let f = forces_n[i];
        j[(0, i)] = -s * f;
        j[(1, i)] = c * f;
        j[(2, i)] = (t.position_y_m * s + t.position_x_m * c) * f;
    }
    j
}

/// Positions in the CSC value array of the entries that change: column c (0-3), row r (0-2).
const fn a_index(col: usize, row: usize) -> usize {
    col * 5 + row
}

/// An SQP iterate (f, α).
type Iterate = (Vector2<f64>, Vector2<f64>);

/// Where each steering angle may end a control step, (lowest, highest), rad.
type Window = [(f64, f64); 2];

/// A steering target is taken when its best thrusts leave this much less force unmet than
/// the best thrusts at the present steering, N.
pub const TARGET_MIN_N: f64 = 20.0;
/// Angles a side in the search of the steering box (every 5° of ±45°).
pub const SEARCH_STEPS: usize = 19;

/// What one QP step gave: the accepted next iterate (`None` if no step lowered φ) and the
/// interior-point iterations, or (as `Err`) the iterations spent on a QP that failed.
type QpStep = Result<(Option<Iterate>, u32), u32>;

/// The SQP allocator with its Clarabel solver and working memory, allocated once.
pub struct ThrustAllocator {
    thrusters: [ThrusterGeometry; 2],
    config: AllocationConfig,
    solver: DefaultSolver<f64>,
    a_values: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    forces_n: [f64; 2],
    angles_rad: [f64; 2],
    /// F_s: forces and slacks are divided by this in the QP.
    force_scale_n: f64,
    /// Steering the allocator is slewing to, from the search over the whole steering box
    /// ([`ThrustAllocator::best_steering`]), while it is much better than where it is.
    steering_target: Option<[f64; 2]>,
    /// Whether the caller allows the search this step ([`ThrustAllocator::set_holding`]).
    search_now: bool,
}

impl std::fmt::Debug for ThrustAllocator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThrustAllocator")
            .field("thrusters", &self.thrusters)
            .field("config", &self.config)
            .field("forces_n", &self.forces_n)
            .field("angles_rad", &self.angles_rad)
            .finish_non_exhaustive()
    }
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .unwrap_or_default()
}

impl ThrustAllocator {
    /// Build the solver for `thrusters`, starting from zero thrust pointing ahead.
    pub fn new(
        thrusters: [ThrusterGeometry; 2],
        config: AllocationConfig,
    ) -> Result<Self, AllocationError> {
        for (index, t) in thrusters.iter().enumerate() {
            let bad = |what| Err(AllocationError::BadGeometry { index, what });
            if !(t.min_force_n <= 0.0 && t.max_force_n > 0.0) {
                return bad("force range must contain zero and allow thrust ahead");
            }
            if !(t.max_angle_rad > 0.0 && t.max_angle_step_rad > 0.0) {
                return bad("steering range and step must be positive");
            }
        }
        let force_scale_n = thrusters
            .iter()
            .map(|t| t.max_force_n.max(-t.min_force_n))
            .fold(0.0, f64::max);
        let steering = config.steering_weight / (force_scale_n * force_scale_n);
        let w = [
            config.thrust_weight,
            config.thrust_weight,
            steering,
            steering,
            config.slack_weight,
            config.slack_weight,
            config.slack_weight,
        ];
        let P = CscMatrix::new(
            7,
            7,
            (0..=7).collect(),
            (0..7).collect(),
            w.iter().map(|w| 2.0 * w).collect(),
        );
        // A: columns Δf_L, Δf_R, Δα_L, Δα_R each [rows 0,1,2 (linearised eq. 16b), upper, lower];
        // slack columns one entry each.
        let mut colptr = vec![0];
        let mut rowval = Vec::with_capacity(23);
        let mut nzval = Vec::with_capacity(23);
        for c in 0..4 {
            rowval.extend([0, 1, 2, 3 + c, 7 + c]);
            // Placeholder values for B and J, nonzero so nothing can be mistaken for a
            // structural zero; every solve overwrites them.
            nzval.extend([1.0, 1.0, 1.0, 1.0, -1.0]);
            colptr.push(rowval.len());
        }
        for r in 0..3 {
            rowval.push(r);
            nzval.push(1.0);
            colptr.push(rowval.len());
        }
        let A = CscMatrix::new(11, 7, colptr, rowval, nzval.clone());
        let q = vec![0.0; 7];
        let b = vec![0.0; 11];
        let cones = [
            SupportedConeT::ZeroConeT(3),
            SupportedConeT::NonnegativeConeT(8),
        ];
        let solver = DefaultSolver::new(&P, &q, &A, &b, &cones, settings())
            .map_err(|e| AllocationError::Solver(e.to_string()))?;
        Ok(Self {
            thrusters,
            config,
            solver,
            a_values: nzval,
            q,
            b,
            forces_n: [0.0; 2],
            angles_rad: [0.0; 2],
            force_scale_n,
            steering_target: None,
            search_now: true,
        })
    }

    /// The thrusters.
    pub fn thrusters(&self) -> &[ThrusterGeometry; 2] {
        &self.thrusters
    }

    /// Restart the SQP from `forces_n` and the measured `angles_rad` (after a kill, say).
    pub fn reset(&mut self, forces_n: [f64; 2], angles_rad: [f64; 2]) {
        self.forces_n = forces_n;
        self.angles_rad = angles_rad;
        self.steering_target = None;
    }

    /// Allow the search of the steering box (when `steering_search` is on) only while
    /// `holding`: the reference at rest. Moving, a demand the thrusters cannot meet is the
    /// trajectory's own turn or acceleration, which the step at hand follows; slewing
    /// straight to each step's best there made the turns sharper than the navigator's motion
    /// model follows: the average NEES over 20 runs at a square's first corner rose from 32
    /// to 46 with the search at any speed, and to 45 with it below 0.5 m/s
    /// (`vessel/tests/estimation.rs` allows 41).
    pub fn set_holding(&mut self, holding: bool) {
        self.search_now = holding;
    }

    /// The last solution.
    pub fn last(&self) -> ([f64; 2], [f64; 2]) {
        (self.forces_n, self.angles_rad)
    }

    /// Allocate τ = [X N, Y N, N N m]: SQP from the previous step's solution.
    pub fn allocate(&mut self, tau: [f64; 3]) -> Allocation {
        let tau_v = Vector3::from(tau);
        let (f0, a0) = (self.forces_n, self.angles_rad);
        if !tau.iter().all(|t| t.is_finite()) {
            return self.hold(tau_v, 0, 0);
        }
        let window = self.steering_window(&tau_v, &f0, &a0);
        let mut f = Vector2::from(f0);
        let mut a = Vector2::new(
            a0[0].clamp(window[0].0, window[0].1),
            a0[1].clamp(window[1].0, window[1].1),
        );
        let mut iterations = 0;
        let mut qp_iterations = 0;
        for _ in 0..self.config.max_iterations {
            iterations += 1;
            let mut step = match self.qp_step(&tau_v, &f, &a, &a0, &window, f) {
                Ok((candidate, qpi)) => {
                    qp_iterations += qpi;
                    candidate
                }
                Err(qpi) => return self.hold(tau_v, iterations, qp_iterations + qpi),
            };
            if step.is_none() {
                // At f = 0 the equality's sensitivity to steering vanishes, so the QP cannot
                // see that turning the thrusters would help: pure sway from rest is a saddle
                // of φ. When the exact linearisation stalls short of τ, linearise instead about
                // ±5% of full thrust on the idle thrusters, each sign pattern in turn, and
                // take the best step the line search accepts.
                let unmet = (tau_v - configuration_matrix(&self.thrusters, [a.x, a.y]) * f).norm();
                if unmet <= 1e-3 * (1.0 + tau_v.norm()) {
                    break;
                }
                let floor = 0.05 * self.force_scale_n;
                let mut best: Option<(Iterate, f64)> = None;
                for signs in [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]] {
                    let f_lin = Vector2::new(
                        if f.x.abs() < floor {
                            signs[0] * floor
                        } else {
                            f.x
                        },
                        if f.y.abs() < floor {
                            signs[1] * floor
                        } else {
                            f.y
                        },
                    );
                    match self.qp_step(&tau_v, &f, &a, &a0, &window, f_lin) {
                        Ok((Some((fc, ac)), qpi)) => {
                            qp_iterations += qpi;
                            let phi = self.merit(&tau_v, &fc, &ac, &a0);
                            if best.is_none_or(|b| phi < b.1) {
                                best = Some(((fc, ac), phi));
                            }
                        }
                        Ok((None, qpi)) | Err(qpi) => qp_iterations += qpi,
                    }
                }
                step = best.map(|(next, _)| next);
            }
            // No descent along any QP direction: (f, α) is stationary to working precision.
            let Some((fc, ac)) = step else { break };
            let moved_f = (fc - f).abs().max();
            let moved_a = (ac - a).abs().max();
            f = fc;
            a = ac;
            if moved_f < self.config.step_tolerance && moved_a < self.config.step_tolerance {
                break;
            }
        }
        self.forces_n = [f.x, f.y];
        self.angles_rad = [a.x, a.y];
        self.outcome(tau_v, iterations, qp_iterations, true)
    }

    /// One QP of eq. 16 posed about (`f_lin`, α) (f_lin = f except when escaping a stall),
    /// then a backtracking line search on φ from (f, α). `Ok(None)` when no step lowers φ;
    /// `Err` when the QP could not be solved. Carries the interior-point iteration count.
    fn qp_step(
        &mut self,
        tau_v: &Vector3<f64>,
        f: &Vector2<f64>,
        a: &Vector2<f64>,
        a0: &[f64; 2],
        window: &Window,
        f_lin: Vector2<f64>,
    ) -> QpStep {
        let ak = [a.x, a.y];
        let B = configuration_matrix(&self.thrusters, ak);
        let J = angle_jacobian(&self.thrusters, ak, [f_lin.x, f_lin.y]);
        let fs = self.force_scale_n;
        // Rows of eq. 16b divided by F_s: B Δf̃ + (J/F_s) Δα + s̃ = (τ − B f_lin)/F_s.
        for c in 0..2 {
            for r in 0..3 {
                self.a_values[a_index(c, r)] = B[(r, c)];
                self.a_values[a_index(c + 2, r)] = J[(r, c)] / fs;
            }
        }
        let rhs = (tau_v - B * f_lin) / fs;
        self.b[..3].copy_from_slice(rhs.as_slice());
        let steering = self.config.steering_weight / (fs * fs);
        for i in 0..2 {
            let t = &self.thrusters[i];
            let done = a[i] - a0[i];
            let lo_a = window[i].0 - a[i];
            let hi_a = (window[i].1 - a[i]).max(lo_a);
            // Upper rows: x_i ≤ hi; lower rows: −x_i ≤ −lo.
            self.b[3 + i] = (t.max_force_n - f_lin[i]) / fs;
            self.b[7 + i] = -(t.min_force_n - f_lin[i]) / fs;
            self.b[5 + i] = hi_a;
            self.b[9 + i] = -lo_a;
            self.q[i] = 2.0 * self.config.thrust_weight * f_lin[i] / fs;
            self.q[2 + i] = 2.0 * steering * done;
        }
        let updated = self
            .solver
            .update_A(&self.a_values)
            .and_then(|_| self.solver.update_b(&self.b))
            .and_then(|_| self.solver.update_q(&self.q));
        if updated.is_err() {
            return Err(0);
        }
        self.solver.solve();
        let sol = &self.solver.solution;
        let qpi = sol.iterations;
        if !matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return Err(qpi);
        }
        let (df, da) = (
            Vector2::new(sol.x[0] * fs, sol.x[1] * fs),
            Vector2::new(sol.x[2], sol.x[3]),
        );
        // Backtracking on the merit function φ, from (f, α) towards (f_lin + Δf, α + Δα).
        let phi_now = self.merit(tau_v, f, a, a0);
        let mut step = 1.0;
        for _ in 0..10 {
            let (fc, ac) = self.clamp(f + (f_lin + df - f) * step, a + da * step, window);
            if self.merit(tau_v, &fc, &ac, a0) < phi_now {
                return Ok((Some((fc, ac)), qpi));
            }
            step *= 0.5;
        }
        Ok((None, qpi))
    }

    /// φ(f, α): the cost of eq. 13 with the slack that the equality leaves.
    fn merit(&self, tau: &Vector3<f64>, f: &Vector2<f64>, a: &Vector2<f64>, a0: &[f64; 2]) -> f64 {
        let c = &self.config;
        let residual = tau - configuration_matrix(&self.thrusters, [a.x, a.y]) * f;
        let turn = Vector2::new(a.x - a0[0], a.y - a0[1]);
        c.thrust_weight * f.norm_squared()
            + c.slack_weight * residual.norm_squared()
            + c.steering_weight * turn.norm_squared()
    }

    /// Clamp to the bounds (interior-point solutions sit a hair inside or outside them).
    fn clamp(
        &self,
        mut f: Vector2<f64>,
        mut a: Vector2<f64>,
        window: &Window,
    ) -> (Vector2<f64>, Vector2<f64>) {
        for i in 0..2 {
            let t = &self.thrusters[i];
            f[i] = f[i].clamp(t.min_force_n, t.max_force_n);
            a[i] = a[i].clamp(window[i].0, window[i].1);
        }
        (f, a)
    }

    /// Where each steering angle may end this control step: within its range and one slew
    /// step of `a0`, or, while a steering target is held, exactly one slew step towards it.
    /// Costs are compared as the unmet force √(cost / M) they amount to. The target is taken
    /// (or replaced) when the search over the whole box finds steering whose best thrusts
    /// leave [`TARGET_MIN_N`] less unmet than the best thrusts at `a0`; it is kept while it
    /// stays half that better than `a0` and within [`TARGET_MIN_N`] of the best found, and
    /// dropped when reached.
    fn steering_window(&mut self, tau: &Vector3<f64>, f0: &[f64; 2], a0: &[f64; 2]) -> Window {
        let free: Window = std::array::from_fn(|i| {
            let t = &self.thrusters[i];
            let lo = (-t.max_angle_rad).max(a0[i] - t.max_angle_step_rad);
            let hi = t.max_angle_rad.min(a0[i] + t.max_angle_step_rad);
            (lo, hi.max(lo))
        });
        if !(self.config.steering_search && self.search_now) {
            self.steering_target = None;
            return free;
        }
        // Costs as the unmet force they amount to, N.
        let unmet = |cost: f64| (cost / self.config.slack_weight).sqrt();
        let here_n = unmet(self.static_cost(tau, a0).1);
        let previous_n =
            (tau - configuration_matrix(&self.thrusters, *a0) * Vector2::from(*f0)).norm();
        // Only a demand the steering at hand leaves largely unmet is worth the search.
        if here_n.max(previous_n) < TARGET_MIN_N {
            self.steering_target = None;
            return free;
        }
        let (best, best_cost) = self.best_steering(tau);
        let best_n = unmet(best_cost);
        let held_n = self
            .steering_target
            .map(|t| unmet(self.static_cost(tau, &t).1));
        match held_n {
            Some(held_n)
                if here_n - held_n > TARGET_MIN_N / 2.0 && held_n - best_n < TARGET_MIN_N => {}
            _ if here_n - best_n > TARGET_MIN_N => self.steering_target = Some(best),
            _ => self.steering_target = None,
        }
        let Some(target) = self.steering_target else {
            return free;
        };
        let step = |i: usize| self.thrusters[i].max_angle_step_rad;
        if (0..2).all(|i| (target[i] - a0[i]).abs() <= step(i)) {
            self.steering_target = None;
        }
        std::array::from_fn(|i| {
            let to = a0[i] + (target[i] - a0[i]).clamp(-step(i), step(i));
            (to, to)
        })
    }

    /// The steering in the whole box whose best thrusts (for that steering held) cost least
    /// in eq. 13's static part, fᵀPf + sᵀMs: a grid of [`SEARCH_STEPS`] angles a side, then
    /// the grid's best refined by a grid a step across. With its cost.
    pub fn best_steering(&self, tau: &Vector3<f64>) -> ([f64; 2], f64) {
        let [m0, m1] = [
            self.thrusters[0].max_angle_rad,
            self.thrusters[1].max_angle_rad,
        ];
        let n = SEARCH_STEPS;
        let grid = |i: usize, m: f64| -m + 2.0 * m * i as f64 / (n - 1) as f64;
        // The best of the n × n steerings `at(i, j)`, against `best` so far.
        let search = |best: ([f64; 2], f64), at: &dyn Fn(usize, usize) -> [f64; 2]| {
            let mut best = best;
            for i in 0..n {
                for j in 0..n {
                    let a = at(i, j);
                    let cost = self.static_cost(tau, &a).1;
                    if cost < best.1 {
                        best = (a, cost);
                    }
                }
            }
            best
        };
        let coarse = search(([0.0, 0.0], f64::INFINITY), &|i, j| {
            [grid(i, m0), grid(j, m1)]
        });
        let (h0, h1) = (2.0 * m0 / (n - 1) as f64, 2.0 * m1 / (n - 1) as f64);
        let centre = coarse.0;
        search(coarse, &|i, j| {
            [
                (centre[0] + h0 * (i as f64 / (n - 1) as f64 - 0.5)).clamp(-m0, m0),
                (centre[1] + h1 * (j as f64 / (n - 1) as f64 - 0.5)).clamp(-m1, m1),
            ]
        })
    }

    /// For steering `a` held: the thrusts minimising fᵀPf + M‖τ − B(a)f‖² within their
    /// bounds, and that cost. A convex quadratic in two variables over a box: its minimum is
    /// the unconstrained one if that is inside, else on an edge, where it is the edge's
    /// one-dimensional minimum clamped to the edge.
    pub fn static_cost(&self, tau: &Vector3<f64>, a: &[f64; 2]) -> ([f64; 2], f64) {
        let (p, m) = (self.config.thrust_weight, self.config.slack_weight);
        let b = configuration_matrix(&self.thrusters, *a);
        let h = b.transpose() * b * m + nalgebra::Matrix2::identity() * p;
        let g = b.transpose() * tau * m;
        let bounds = [0, 1].map(|i| (self.thrusters[i].min_force_n, self.thrusters[i].max_force_n));
        let cost = |f: &Vector2<f64>| p * f.norm_squared() + m * (tau - b * f).norm_squared();
        let inside = |f: &Vector2<f64>| (0..2).all(|i| bounds[i].0 <= f[i] && f[i] <= bounds[i].1);
        if let Some(f) = h.try_inverse().map(|hi| hi * g)
            && inside(&f)
        {
            return ([f.x, f.y], cost(&f));
        }
        let mut best = ([0.0, 0.0], f64::INFINITY);
        for fixed in 0..2 {
            let other = 1 - fixed;
            for edge in [bounds[fixed].0, bounds[fixed].1] {
                let mut f = Vector2::zeros();
                f[fixed] = edge;
                f[other] = ((g[other] - h[(other, fixed)] * edge) / h[(other, other)])
                    .clamp(bounds[other].0, bounds[other].1);
                let c = cost(&f);
                if c < best.1 {
                    best = ([f.x, f.y], c);
                }
            }
        }
        best
    }

    /// Keep the previous solution (a QP failed or τ was not finite).
    fn hold(&self, tau: Vector3<f64>, iterations: u32, qp_iterations: u32) -> Allocation {
        self.outcome(tau, iterations, qp_iterations, false)
    }

    fn outcome(
        &self,
        tau: Vector3<f64>,
        iterations: u32,
        qp_iterations: u32,
        solved: bool,
    ) -> Allocation {
        let B = configuration_matrix(&self.thrusters, self.angles_rad);
        let produced = B * Vector2::from(self.forces_n);
        let slack = if tau.iter().all(|t| t.is_finite()) {
            tau - produced
        } else {
            Vector3::zeros()
        };
        let eps = 1e-4;
        let at_bound = self.thrusters.iter().enumerate().any(|(i, t)| {
            let f = self.forces_n[i];
            let a = self.angles_rad[i];
            f >= t.max_force_n - eps || f <= t.min_force_n + eps || a.abs() >= t.max_angle_rad - eps
        });
        let unmet = slack.norm() > 1e-3 * (1.0 + tau.norm());
        Allocation {
            forces_n: self.forces_n,
            angles_rad: self.angles_rad,
            slack: [slack.x, slack.y, slack.z],
            iterations,
            qp_iterations,
            saturated: at_bound || unmet || !solved,
            solved,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn wamv() -> [ThrusterGeometry; 2] {
        crate::config::VesselConfig::default()
            .thrusters
            .map(|t| ThrusterGeometry::from_config(&t, 0.05))
    }

    #[test]
    fn b_matrix_is_eq_10_to_12() {
        let th = wamv();
        let b = configuration_matrix(&th, [0.0, 0.0]);
        // Ahead: pure surge, and the two lever arms give equal and opposite moments.
        assert_relative_eq!(b[(0, 0)], 1.0);
        assert_relative_eq!(b[(1, 1)], 0.0);
        assert_relative_eq!(b[(2, 0)], 1.027);
        assert_relative_eq!(b[(2, 1)], -1.027);
        let a = 0.3f64;
        let b = configuration_matrix(&th, [a, -a]);
        assert_relative_eq!(
            b[(2, 0)],
            -(-1.027) * a.cos() + (-2.374) * a.sin(),
            epsilon = 1e-15
        );
    }

    proptest! {
        #[test]
        fn angle_jacobian_matches_finite_differences(
            a in prop::array::uniform2(-0.8f64..0.8), f in prop::array::uniform2(-100.0f64..250.0)
        ) {
            let th = wamv();
            let j = angle_jacobian(&th, a, f);
            let h = 1e-6;
            for i in 0..2 {
                let (mut ap, mut am) = (a, a);
                ap[i] += h;
                am[i] -= h;
                let fd = (configuration_matrix(&th, ap) * Vector2::from(f) - configuration_matrix(&th, am) * Vector2::from(f)) / (2.0 * h);
                for r in 0..3 {
                    prop_assert!((fd[r] - j[(r, i)]).abs() < 1e-5 * (1.0 + f[i].abs()), "d/dα{} row {}: {} vs {}", i, r, fd[r], j[(r, i)]);
                }
            }
        }

        #[test]
        fn feasible_tau_is_reproduced(
            a in prop::array::uniform2(-0.7f64..0.7),
            f in prop::array::uniform2(-90.0f64..240.0),
            da in prop::array::uniform2(-0.02f64..0.02),
        ) {
            // τ made by thrusters at (f, α), with the allocator starting near α.
            let th = wamv();
            let tau = configuration_matrix(&th, a) * Vector2::from(f);
            let mut alloc = ThrustAllocator::new(th, AllocationConfig { max_iterations: 20, ..Default::default() }).expect("builds");
            alloc.reset([0.0; 2], [a[0] + da[0], a[1] + da[1]]);
            let out = alloc.allocate([tau.x, tau.y, tau.z]);
            prop_assert!(out.solved);
            let s = Vector3::from(out.slack);
            prop_assert!(s.norm() < 1e-3 * (1.0 + tau.norm()), "slack {:?} for τ {:?}", out.slack, tau);
        }

        #[test]
        fn every_bound_holds_for_any_demand(
            tau in prop::array::uniform3(-2000.0f64..2000.0),
            start in prop::array::uniform2(-0.78f64..0.78),
            steps in 1usize..5,
        ) {
            let th = wamv();
            let mut alloc = ThrustAllocator::new(th, AllocationConfig::default()).expect("builds");
            alloc.reset([0.0; 2], start);
            let mut prev = start;
            for _ in 0..steps {
                let out = alloc.allocate(tau);
                for i in 0..2 {
                    let t = &th[i];
                    prop_assert!(out.forces_n[i] >= t.min_force_n - 1e-9 && out.forces_n[i] <= t.max_force_n + 1e-9);
                    prop_assert!(out.angles_rad[i].abs() <= t.max_angle_rad + 1e-9);
                    prop_assert!((out.angles_rad[i] - prev[i]).abs() <= t.max_angle_step_rad + 1e-9,
                        "steering moved {} in one step", out.angles_rad[i] - prev[i]);
                }
                prev = out.angles_rad;
            }
        }
    }

    #[test]
    fn an_impossible_demand_saturates_and_reports_slack() {
        let mut alloc = ThrustAllocator::new(wamv(), AllocationConfig::default()).expect("builds");
        let out = alloc.allocate([5000.0, 0.0, 0.0]);
        assert!(out.saturated && out.solved);
        assert_relative_eq!(out.forces_n[0], 250.0, epsilon = 1e-3);
        assert!(out.slack[0] > 4000.0);
    }

    #[test]
    fn nan_demand_holds_the_previous_solution() {
        let mut alloc = ThrustAllocator::new(wamv(), AllocationConfig::default()).expect("builds");
        let good = alloc.allocate([100.0, 0.0, 0.0]);
        let bad = alloc.allocate([f64::NAN, 0.0, 0.0]);
        assert!(!bad.solved && bad.saturated);
        assert_eq!(bad.forces_n, good.forces_n);
        assert_eq!(bad.angles_rad, good.angles_rad);
    }

    proptest! {
        #[test]
        fn static_cost_is_the_box_minimum_over_the_thrusts(
            tau in prop::array::uniform3(-800.0f64..800.0),
            a in prop::array::uniform2(-0.78f64..0.78),
        ) {
            // Against every thrust pair on a 2 N grid of the box: never above any of them, and
            // within what the grid's spacing can hide of the best.
            let alloc = ThrustAllocator::new(wamv(), AllocationConfig::default()).expect("builds");
            let tau = Vector3::from(tau);
            let (f, cost) = alloc.static_cost(&tau, &a);
            let th = wamv();
            let b = configuration_matrix(&th, a);
            let c = AllocationConfig::default();
            let at = |f: Vector2<f64>| c.thrust_weight * f.norm_squared() + c.slack_weight * (tau - b * f).norm_squared();
            prop_assert!((at(Vector2::from(f)) - cost).abs() <= 1e-9 * cost.max(1.0));
            for i in 0..2 {
                prop_assert!(th[i].min_force_n <= f[i] && f[i] <= th[i].max_force_n);
            }
            let mut grid_best = f64::INFINITY;
            for i in 0..=175 {
                for j in 0..=175 {
                    let g = Vector2::new(-100.0 + 2.0 * i as f64, -100.0 + 2.0 * j as f64);
                    grid_best = grid_best.min(at(g));
                }
            }
            prop_assert!(cost <= grid_best * (1.0 + 1e-12), "{cost} above the grid's {grid_best}");
            // The grid point nearest the optimum is within 1 N in each thrust, which moves the
            // residual s by at most 6 N (‖B‖ < 2.7), so its cost is at most M(12|s| + 36) above
            // (the thrusts' own cost moves by under 10³, nothing beside M = 10⁶).
            let hidden = c.slack_weight * (12.0 * (cost / c.slack_weight).sqrt() + 36.0);
            prop_assert!(grid_best - cost <= hidden, "{cost} far below the grid's {grid_best}");
        }
    }

    /// Steps, from a holding configuration under a beam-wind demand the thrusters cannot
    /// meet (seed 49's, docked), until the static cost is within 2 % of the best steering's.
    fn steps_to_best(search: bool) -> (usize, f64) {
        let config = AllocationConfig {
            steering_search: search,
            ..AllocationConfig::default()
        };
        let mut alloc = ThrustAllocator::new(wamv(), config).expect("builds");
        alloc.reset([15.0, 7.0], [-0.6, 0.5]);
        let tau = Vector3::new(-83.0, 472.0, 101.0);
        let (_, best) = alloc.best_steering(&tau);
        for step in 1..=400 {
            let out = alloc.allocate([tau.x, tau.y, tau.z]);
            let s = Vector3::from(out.slack);
            let cost = config.thrust_weight * Vector2::from(out.forces_n).norm_squared()
                + config.slack_weight * s.norm_squared();
            if cost <= 1.02 * best {
                return (step, (472.0 - s.y));
            }
        }
        (usize::MAX, f64::NAN)
    }

    #[test]
    fn a_saturating_demand_slews_straight_to_the_best_steering() {
        // The best steering is 1.28 rad from the start for the port thruster: 43 slew steps.
        let (with, sway) = steps_to_best(true);
        let (without, _) = steps_to_best(false);
        assert!(with <= 50, "{with} steps with the search");
        assert!(sway > 80.0, "only {sway} N of sway at the best steering");
        assert!(
            without > with + 20,
            "{without} steps without the search, {with} with"
        );
    }

    #[test]
    fn sway_is_reached_by_steering_within_the_slew_limit() {
        // Pure sway needs the thrusters turned; the allocator gets there one slew step at a time.
        let mut alloc = ThrustAllocator::new(wamv(), AllocationConfig::default()).expect("builds");
        let tau = [0.0, 60.0, 0.0];
        let mut out = alloc.allocate(tau);
        for _ in 0..100 {
            out = alloc.allocate(tau);
        }
        assert!(Vector3::from(out.slack).norm() < 1.0, "{out:?}");
    }
}
