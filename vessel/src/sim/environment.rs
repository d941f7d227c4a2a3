//! Wind and current. The current is uniform and steady in NED. The wind has a mean speed and
//! direction with gusts: speed and direction each perturbed by a first-order Gauss-Markov
//! process (the form VRX's wind plugin uses), seeded. Wind load on the hull follows Fossen
//! (2011, eq. 8.22-8.26) with the simple coefficient shapes C_X = −c_x cos γ, C_Y = c_y sin γ,
//! C_N = c_n sin 2γ.

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::hull::HullConfig;

/// Air density at sea level, kg/m³.
pub const AIR_DENSITY_KG_M3: f64 = 1.225;
/// Wind force coefficients (Fossen 2011, Table 8.2 range for small craft).
const WIND_CX: f64 = 0.6;
const WIND_CY: f64 = 0.8;
const WIND_CN: f64 = 0.08;

/// The weather of a world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentConfig {
    /// Current towards north, m/s.
    pub current_north_mps: f64,
    /// Current towards east, m/s.
    pub current_east_mps: f64,
    /// Mean wind speed, m/s.
    pub wind_speed_mps: f64,
    /// Direction the wind blows from, degrees clockwise from north (as a forecast gives it).
    pub wind_from_deg: f64,
    /// Standard deviation of the gust speed, m/s.
    pub gust_std_mps: f64,
    /// Standard deviation of the gust direction, degrees.
    pub gust_direction_std_deg: f64,
    /// Correlation time of the gusts, s.
    pub gust_time_constant_s: f64,
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        Self {
            current_north_mps: 0.0,
            current_east_mps: 0.0,
            wind_speed_mps: 0.0,
            wind_from_deg: 0.0,
            gust_std_mps: 0.0,
            gust_direction_std_deg: 0.0,
            gust_time_constant_s: 10.0,
        }
    }
}

/// The evolving weather.
#[derive(Debug, Clone)]
pub struct Environment {
    config: EnvironmentConfig,
    gust_speed_mps: f64,
    gust_direction_rad: f64,
}

impl Environment {
    /// Calm gusts at the mean.
    pub fn new(config: EnvironmentConfig) -> Self {
        Self {
            config,
            gust_speed_mps: 0.0,
            gust_direction_rad: 0.0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &EnvironmentConfig {
        &self.config
    }

    /// Advance the gusts by `dt_s` (exact discretisation of the Gauss-Markov process).
    pub fn step<R: Rng>(&mut self, dt_s: f64, rng: &mut R) {
        let tau = self.config.gust_time_constant_s.max(1e-3);
        let phi = (-dt_s / tau).exp();
        let spread = (1.0 - phi * phi).sqrt();
        let n1: f64 = rng.sample(StandardNormal);
        let n2: f64 = rng.sample(StandardNormal);
        self.gust_speed_mps = phi * self.gust_speed_mps + spread * self.config.gust_std_mps * n1;
        self.gust_direction_rad = phi * self.gust_direction_rad
            + spread * self.config.gust_direction_std_deg.to_radians() * n2;
    }

    /// The current, (north, east) m/s.
    pub fn current_ned(&self) -> (f64, f64) {
        (self.config.current_north_mps, self.config.current_east_mps)
    }

    /// Wind speed now, m/s (never negative).
    pub fn wind_speed_mps(&self) -> f64 {
        (self.config.wind_speed_mps + self.gust_speed_mps).max(0.0)
    }

    /// Wind velocity (towards), NED (north, east), m/s.
    pub fn wind_velocity_ned(&self) -> (f64, f64) {
        let from = self.config.wind_from_deg.to_radians() + self.gust_direction_rad;
        let speed = self.wind_speed_mps();
        (-speed * from.cos(), -speed * from.sin())
    }

    /// Wind force [X, Y, N] on a hull at heading `yaw_rad` moving at body velocity (u, v) over
    /// ground.
    pub fn wind_force(
        &self,
        hull: &HullConfig,
        yaw_rad: f64,
        surge_mps: f64,
        sway_mps: f64,
    ) -> Vector3<f64> {
        let (wn, we) = self.wind_velocity_ned();
        let (s, c) = yaw_rad.sin_cos();
        let (wu, wv) = (c * wn + s * we, -s * wn + c * we);
        let (u_rw, v_rw) = (surge_mps - wu, sway_mps - wv);
        let v2 = u_rw * u_rw + v_rw * v_rw;
        if v2 < 1e-12 {
            return Vector3::zeros();
        }
        let gamma = -v_rw.atan2(u_rw);
        let q = 0.5 * AIR_DENSITY_KG_M3 * v2;
        Vector3::new(
            -q * WIND_CX * gamma.cos() * hull.frontal_windage_m2,
            q * WIND_CY * gamma.sin() * hull.lateral_windage_m2,
            q * WIND_CN * (2.0 * gamma).sin() * hull.lateral_windage_m2 * hull.length_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn wind_pushes_downwind() {
        let mut e = Environment::new(EnvironmentConfig {
            wind_speed_mps: 10.0,
            wind_from_deg: 0.0,
            ..Default::default()
        });
        let hull = HullConfig::default();
        // Heading north into a northerly: pushed astern.
        assert!(e.wind_force(&hull, 0.0, 0.0, 0.0).x < 0.0);
        // Heading east, wind from the port side: pushed to starboard.
        let f = e.wind_force(&hull, std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert!(f.y > 0.0 && f.x.abs() < 1e-9, "{f}");
        // Running downwind at wind speed: no load.
        e.config.wind_from_deg = 180.0;
        assert!(e.wind_force(&hull, 0.0, 10.0, 0.0).norm() < 1e-9);
    }

    #[test]
    fn gusts_have_the_configured_spread_and_are_seeded() {
        let config = EnvironmentConfig {
            wind_speed_mps: 5.0,
            gust_std_mps: 1.5,
            gust_time_constant_s: 2.0,
            ..Default::default()
        };
        let run = |seed| {
            let mut e = Environment::new(config);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            (0..200_000)
                .map(|_| {
                    e.step(0.1, &mut rng);
                    e.gust_speed_mps
                })
                .collect::<Vec<_>>()
        };
        let a = run(1);
        assert_eq!(a, run(1));
        assert_ne!(a, run(2));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let std = (a.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert!((std - 1.5).abs() < 0.1, "std {std}");
    }
}
