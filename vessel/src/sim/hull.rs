//! WAM-V 16 hull dynamics in the horizontal plane (surge, sway, yaw), after Fossen (2011,
//! ch. 6-8 and §10.3):
//!
//! M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r = τ_thrust + τ_wind,    η̇ = R(ψ) ν_r + v_c^n
//!
//! with ν_r = ν − ν_c the velocity relative to an irrotational, slowly varying current v_c^n.
//! Integrating the relative velocity is exact for a constant current because the rigid-body
//! Coriolis matrix is written in its linear-velocity-independent form (Fossen 2011, Property
//! 8.1), so M_RB ν̇ + C_RB(ν)ν = M_RB ν̇_r + C_RB(ν_r)ν_r.
//!
//! Parameters (all in [`HullConfig::default`]): mass, yaw inertia and the linear and quadratic
//! damping are VRX's published WAM-V values (osrf/vrx, `wamv_gazebo` dynamics plugin and base
//! URDF: m = 180 kg, I_z = 446 kg m², X_u = 51.3, X_|u|u = 72.4, Y_v = 40, N_r = 400, Y_|v|v =
//! N_|r|r = 0). VRX sets added mass to zero; this model keeps a modest added mass (see
//! [`HullConfig::default`]) so that accelerations, the Munk moment and the sway/yaw coupling
//! through C_A are present, while keeping the hull directionally stable as a real WAM-V is.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Mass, inertia, added mass and damping of the hull.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HullConfig {
    /// Rigid-body mass m, kg.
    pub mass_kg: f64,
    /// Rigid-body yaw inertia I_z about the body origin, kg m².
    pub yaw_inertia_kg_m2: f64,
    /// Surge added mass −X_u̇, kg.
    pub added_mass_surge_kg: f64,
    /// Sway added mass −Y_v̇, kg.
    pub added_mass_sway_kg: f64,
    /// Yaw added inertia −N_ṙ, kg m².
    pub added_inertia_yaw_kg_m2: f64,
    /// Linear surge damping X_u, N/(m/s).
    pub surge_damping_linear: f64,
    /// Quadratic surge damping X_|u|u, N/(m/s)².
    pub surge_damping_quadratic: f64,
    /// Linear sway damping Y_v, N/(m/s).
    pub sway_damping_linear: f64,
    /// Quadratic sway damping Y_|v|v, N/(m/s)².
    pub sway_damping_quadratic: f64,
    /// Linear yaw damping N_r, N m/(rad/s).
    pub yaw_damping_linear: f64,
    /// Quadratic yaw damping N_|r|r, N m/(rad/s)².
    pub yaw_damping_quadratic: f64,
    /// Length overall, m.
    pub length_m: f64,
    /// Beam overall, m.
    pub beam_m: f64,
    /// Frontal projected area above water for wind load, m².
    pub frontal_windage_m2: f64,
    /// Lateral projected area above water for wind load, m².
    pub lateral_windage_m2: f64,
}

impl Default for HullConfig {
    fn default() -> Self {
        Self {
            mass_kg: 180.0,
            yaw_inertia_kg_m2: 446.0,
            // Surge: ~5% of displacement for a slender body (Fossen 2011, §6.4 rule of thumb).
            added_mass_surge_kg: 9.0,
            // Sway and yaw: 10% of the rigid-body values. Strip theory would give a sway added
            // mass near the displacement (~180 kg), but without the hull-lift cross terms Y_r,
            // N_v (which VRX does not publish) the Munk moment (a_v − a_u) u v then makes
            // straight running unstable: the linear criterion Y_v N_r > (a_v − a_u)(m + a_u) U²
            // fails above a_v ≈ 26 kg at the 2.2 m/s top speed. 18 kg keeps it stable; the
            // test `straight_running_is_directionally_stable` checks it.
            added_mass_sway_kg: 18.0,
            added_inertia_yaw_kg_m2: 45.0,
            surge_damping_linear: 51.3,
            surge_damping_quadratic: 72.4,
            sway_damping_linear: 40.0,
            sway_damping_quadratic: 0.0,
            yaw_damping_linear: 400.0,
            yaw_damping_quadratic: 0.0,
            length_m: 4.9,
            beam_m: 2.4,
            frontal_windage_m2: 1.5,
            lateral_windage_m2: 3.0,
        }
    }
}

/// The planar state: position and heading in NED, velocity relative to the water in body.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarState {
    /// North, m.
    pub north_m: f64,
    /// East, m.
    pub east_m: f64,
    /// Yaw ψ, rad (not wrapped while integrating).
    pub yaw_rad: f64,
    /// Surge relative to the water, m/s.
    pub surge_rel_mps: f64,
    /// Sway relative to the water, m/s.
    pub sway_rel_mps: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

/// The hull model with its constant matrices formed once.
#[derive(Debug, Clone)]
pub struct HullModel {
    config: HullConfig,
    mass: Matrix3<f64>,
    mass_inv: Matrix3<f64>,
}

impl HullModel {
    /// Form M = M_RB + M_A.
    pub fn new(config: HullConfig) -> Self {
        let mass = Matrix3::from_diagonal(&Vector3::new(
            config.mass_kg + config.added_mass_surge_kg,
            config.mass_kg + config.added_mass_sway_kg,
            config.yaw_inertia_kg_m2 + config.added_inertia_yaw_kg_m2,
        ));
        let mass_inv = Matrix3::from_diagonal(&mass.diagonal().map(|m| 1.0 / m));
        Self {
            config,
            mass,
            mass_inv,
        }
    }

    /// The parameters.
    pub fn config(&self) -> &HullConfig {
        &self.config
    }

    /// M.
    pub fn mass_matrix(&self) -> &Matrix3<f64> {
        &self.mass
    }

    /// C(ν_r) = C_RB(ν_r) + C_A(ν_r), skew-symmetric.
    pub fn coriolis(&self, nu_r: &Vector3<f64>) -> Matrix3<f64> {
        let c = &self.config;
        let (u, v) = (nu_r.x, nu_r.y);
        let (mu, mv) = (
            c.mass_kg + c.added_mass_surge_kg,
            c.mass_kg + c.added_mass_sway_kg,
        );
        Matrix3::new(0.0, 0.0, -mv * v, 0.0, 0.0, mu * u, mv * v, -mu * u, 0.0)
    }

    /// D(ν_r) ν_r, the damping force (positive opposes motion).
    pub fn damping_force(&self, nu_r: &Vector3<f64>) -> Vector3<f64> {
        let c = &self.config;
        Vector3::new(
            (c.surge_damping_linear + c.surge_damping_quadratic * nu_r.x.abs()) * nu_r.x,
            (c.sway_damping_linear + c.sway_damping_quadratic * nu_r.y.abs()) * nu_r.y,
            (c.yaw_damping_linear + c.yaw_damping_quadratic * nu_r.z.abs()) * nu_r.z,
        )
    }

    /// ν̇_r for generalised force τ = [X, Y, N].
    pub fn acceleration(&self, nu_r: &Vector3<f64>, tau: &Vector3<f64>) -> Vector3<f64> {
        self.mass_inv * (tau - self.coriolis(nu_r) * nu_r - self.damping_force(nu_r))
    }

    /// Kinetic energy ½ ν_rᵀ M ν_r, J.
    pub fn kinetic_energy_j(&self, nu_r: &Vector3<f64>) -> f64 {
        0.5 * nu_r.dot(&(self.mass * nu_r))
    }

    /// One RK4 step of `dt_s` with τ and the NED current held constant over the step.
    pub fn step(
        &self,
        s: &PlanarState,
        tau: &Vector3<f64>,
        current_ned: (f64, f64),
        dt_s: f64,
    ) -> PlanarState {
        let deriv = |s: &PlanarState| -> [f64; 6] {
            let nu = Vector3::new(s.surge_rel_mps, s.sway_rel_mps, s.yaw_rate_radps);
            let a = self.acceleration(&nu, tau);
            let (sy, cy) = s.yaw_rad.sin_cos();
            [
                cy * nu.x - sy * nu.y + current_ned.0,
                sy * nu.x + cy * nu.y + current_ned.1,
                nu.z,
                a.x,
                a.y,
                a.z,
            ]
        };
        let add = |s: &PlanarState, d: &[f64; 6], h: f64| PlanarState {
            north_m: s.north_m + h * d[0],
            east_m: s.east_m + h * d[1],
            yaw_rad: s.yaw_rad + h * d[2],
            surge_rel_mps: s.surge_rel_mps + h * d[3],
            sway_rel_mps: s.sway_rel_mps + h * d[4],
            yaw_rate_radps: s.yaw_rate_radps + h * d[5],
        };
        let k1 = deriv(s);
        let k2 = deriv(&add(s, &k1, dt_s / 2.0));
        let k3 = deriv(&add(s, &k2, dt_s / 2.0));
        let k4 = deriv(&add(s, &k3, dt_s));
        let mut d = [0.0; 6];
        for i in 0..6 {
            d[i] = (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0;
        }
        add(s, &d, dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn steady_surge_balances_linear_and_quadratic_damping() {
        let model = HullModel::new(HullConfig::default());
        let force = 300.0;
        let mut s = PlanarState::default();
        for _ in 0..60_000 {
            s = model.step(&s, &Vector3::new(force, 0.0, 0.0), (0.0, 0.0), 0.01);
        }
        // X_u u + X_|u|u u² = F, solved for u.
        let (a, b) = (72.4, 51.3);
        let expected = (-b + (b * b + 4.0 * a * force).sqrt()) / (2.0 * a);
        assert_relative_eq!(s.surge_rel_mps, expected, epsilon = 1e-6);
        assert_relative_eq!(s.north_m / 600.0, expected, epsilon = 0.01);
    }

    proptest! {
        #[test]
        fn coriolis_is_skew_symmetric_so_unforced_energy_only_falls(
            u in -3.0f64..3.0, v in -1.0f64..1.0, r in -1.0f64..1.0
        ) {
            let model = HullModel::new(HullConfig::default());
            let nu = Vector3::new(u, v, r);
            let c = model.coriolis(&nu);
            prop_assert!((c + c.transpose()).norm() < 1e-12);
            prop_assert!(nu.dot(&(c * nu)).abs() < 1e-9, "C does no work");
            let mut s = PlanarState { surge_rel_mps: u, sway_rel_mps: v, yaw_rate_radps: r, ..Default::default() };
            let mut energy = model.kinetic_energy_j(&nu);
            for _ in 0..200 {
                s = model.step(&s, &Vector3::zeros(), (0.0, 0.0), 0.01);
                let e = model.kinetic_energy_j(&Vector3::new(s.surge_rel_mps, s.sway_rel_mps, s.yaw_rate_radps));
                prop_assert!(e <= energy + 1e-9, "energy rose from {} to {}", energy, e);
                energy = e;
            }
        }
    }

    #[test]
    fn straight_running_is_directionally_stable() {
        let c = HullConfig::default();
        let model = HullModel::new(c);
        // The linear sway-yaw stability criterion at 2.5 m/s, faster than the WAM-V goes.
        let u = 2.5;
        let destabilising = (c.added_mass_sway_kg - c.added_mass_surge_kg)
            * (c.mass_kg + c.added_mass_surge_kg)
            * u
            * u;
        assert!(c.sway_damping_linear * c.yaw_damping_linear > destabilising);
        // A kicked straight run: constant thrust ahead, an initial yaw rate and sway; both die out.
        let mut s = PlanarState {
            surge_rel_mps: 2.0,
            sway_rel_mps: 0.3,
            yaw_rate_radps: 0.3,
            ..Default::default()
        };
        let tau = Vector3::new(51.3 * 2.0 + 72.4 * 4.0, 0.0, 0.0);
        for _ in 0..6000 {
            s = model.step(&s, &tau, (0.0, 0.0), 0.01);
        }
        assert!(
            s.yaw_rate_radps.abs() < 1e-3 && s.sway_rel_mps.abs() < 1e-3,
            "{s:?}"
        );
        assert_relative_eq!(s.surge_rel_mps, 2.0, epsilon = 1e-3);
    }

    #[test]
    fn a_drifting_hull_moves_with_the_current() {
        let model = HullModel::new(HullConfig::default());
        let mut s = PlanarState::default();
        for _ in 0..1000 {
            s = model.step(&s, &Vector3::zeros(), (0.3, -0.2), 0.01);
        }
        assert_relative_eq!(s.north_m, 3.0, epsilon = 1e-9);
        assert_relative_eq!(s.east_m, -2.0, epsilon = 1e-9);
    }

    #[test]
    fn a_yaw_moment_turns_to_starboard() {
        let model = HullModel::new(HullConfig::default());
        let mut s = PlanarState::default();
        for _ in 0..3000 {
            s = model.step(&s, &Vector3::new(0.0, 0.0, 100.0), (0.0, 0.0), 0.01);
        }
        assert_relative_eq!(s.yaw_rate_radps, 100.0 / 400.0, epsilon = 1e-3);
    }
}
