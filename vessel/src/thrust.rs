//! The propeller thrust model, paper §2.4.2, eq. 17:
//!
//! F = k |ℓω/2π − u_a| (ℓω/2π − u_a)
//!
//! with k [kg/m] the mass of water displaced per unit axial distance, ℓ [m/rev] the lead (the
//! axial advance per revolution), ω [rad/s] the propeller speed and u_a [m/s] the axial inflow.
//! The paper fits k and ℓ over "the full range of positive and negative propeller angular
//! velocities"; a propeller is less efficient astern, so k is taken separately for the two
//! signs of the slip speed ℓω/2π − u_a (which is the sign of F).
//!
//! The inverse, ω for a wanted F, is closed form: the slip speed is sgn(F) √(|F|/k).

use serde::{Deserialize, Serialize};

/// What a thruster's motor controller and steering actuator are told.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrusterDemand {
    /// Propeller speed reference ω, rad/s.
    pub speed_radps: f64,
    /// Steering angle reference α, rad (positive turns the thrust towards starboard).
    pub angle_rad: f64,
}

/// What a thruster is doing, as its encoders and inflow sensor report it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrusterReading {
    /// Actual steering angle, rad.
    pub angle_rad: f64,
    /// Actual propeller speed, rad/s.
    pub speed_radps: f64,
    /// Axial inflow u_a at the propeller, m/s.
    pub axial_inflow_mps: f64,
    /// Thrust produced, N.
    pub force_n: f64,
}

/// Constants of eq. 17 for one propeller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropellerConfig {
    /// k for positive slip (thrust ahead), kg/m.
    pub k_ahead_kg_per_m: f64,
    /// k for negative slip (thrust astern), kg/m.
    pub k_astern_kg_per_m: f64,
    /// Lead ℓ, metres per revolution.
    pub lead_m_per_rev: f64,
    /// Largest propeller speed either way, rad/s.
    pub max_speed_radps: f64,
}

impl Default for PropellerConfig {
    /// Chosen so the static thrust at full speed is 250 N ahead and 100 N astern, VRX's published
    /// WAM-V thruster limits (VRX `wamv_gazebo` thruster plugin, maxForceFwd/maxForceRev), with
    /// a 0.4 m/rev lead and 1500 rpm top speed typical of an electric outboard.
    fn default() -> Self {
        // At 1500 rpm a 0.4 m/rev lead advances 10 m/s, so k = F / (10 m/s)².
        Self {
            k_ahead_kg_per_m: 2.5,
            k_astern_kg_per_m: 1.0,
            lead_m_per_rev: 0.4,
            max_speed_radps: 1500.0 / 60.0 * std::f64::consts::TAU,
        }
    }
}

/// What the inverse model gives for a wanted thrust.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropellerSetpoint {
    /// Propeller speed to command, within ±`max_speed_radps`.
    pub speed_radps: f64,
    /// The thrust that speed gives at the same inflow (equal to the request unless saturated).
    pub force_n: f64,
    /// True when the request needed more than the top speed.
    pub saturated: bool,
}

/// Eq. 17 and its inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropellerModel {
    config: PropellerConfig,
}

impl PropellerModel {
    /// A model with `config`.
    pub fn new(config: PropellerConfig) -> Self {
        Self { config }
    }

    /// The constants.
    pub fn config(&self) -> &PropellerConfig {
        &self.config
    }

    /// F(ω, u_a), eq. 17.
    pub fn thrust_n(&self, speed_radps: f64, axial_inflow_mps: f64) -> f64 {
        let slip =
            self.config.lead_m_per_rev * speed_radps / std::f64::consts::TAU - axial_inflow_mps;
        let k = if slip >= 0.0 {
            self.config.k_ahead_kg_per_m
        } else {
            self.config.k_astern_kg_per_m
        };
        k * slip.abs() * slip
    }

    /// ω for a wanted F at inflow u_a: the inverse of eq. 17, clamped to the top speed.
    pub fn speed_for_thrust(&self, force_n: f64, axial_inflow_mps: f64) -> PropellerSetpoint {
        let k = if force_n >= 0.0 {
            self.config.k_ahead_kg_per_m
        } else {
            self.config.k_astern_kg_per_m
        };
        let slip = force_n.signum() * (force_n.abs() / k).sqrt();
        let wanted = std::f64::consts::TAU * (slip + axial_inflow_mps) / self.config.lead_m_per_rev;
        let max = self.config.max_speed_radps;
        let speed_radps = wanted.clamp(-max, max);
        PropellerSetpoint {
            speed_radps,
            force_n: self.thrust_n(speed_radps, axial_inflow_mps),
            saturated: (speed_radps - wanted).abs() > 1e-9,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn static_thrust_at_top_speed_matches_the_published_limits() {
        let m = PropellerModel::new(PropellerConfig::default());
        let max = m.config().max_speed_radps;
        assert_relative_eq!(m.thrust_n(max, 0.0), 250.0, epsilon = 1e-9);
        assert_relative_eq!(m.thrust_n(-max, 0.0), -100.0, epsilon = 1e-9);
        assert_relative_eq!(m.thrust_n(0.0, 0.0), 0.0);
    }

    #[test]
    fn eq17_by_hand() {
        let m = PropellerModel::new(PropellerConfig {
            k_ahead_kg_per_m: 3.0,
            k_astern_kg_per_m: 1.5,
            lead_m_per_rev: 0.5,
            max_speed_radps: 200.0,
        });
        // ω = 4π rad/s is 2 rev/s, so ℓω/2π = 1 m/s; with 0.25 m/s inflow the slip is 0.75 m/s.
        let omega = 4.0 * std::f64::consts::PI;
        assert_relative_eq!(m.thrust_n(omega, 0.25), 3.0 * 0.75 * 0.75, epsilon = 1e-12);
        // Faster inflow than the propeller advances: negative slip, astern constant.
        assert_relative_eq!(m.thrust_n(omega, 1.5), -1.5 * 0.25, epsilon = 1e-12);
    }

    #[test]
    fn inverse_saturates_at_top_speed() {
        let m = PropellerModel::new(PropellerConfig::default());
        let s = m.speed_for_thrust(1000.0, 0.0);
        assert!(s.saturated);
        assert_relative_eq!(s.speed_radps, m.config().max_speed_radps);
        assert_relative_eq!(s.force_n, 250.0, epsilon = 1e-9);
    }

    proptest! {
        #[test]
        fn inverse_inverts(force in -100.0f64..250.0, inflow in -1.0f64..3.0) {
            let m = PropellerModel::new(PropellerConfig::default());
            let s = m.speed_for_thrust(force, inflow);
            if !s.saturated {
                prop_assert!((m.thrust_n(s.speed_radps, inflow) - force).abs() < 1e-9);
            }
        }

        #[test]
        fn thrust_is_monotonic_in_speed(a in -150.0f64..150.0, b in -150.0f64..150.0, inflow in -1.0f64..3.0) {
            let m = PropellerModel::new(PropellerConfig::default());
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            prop_assert!(m.thrust_n(lo, inflow) <= m.thrust_n(hi, inflow));
        }
    }
}
