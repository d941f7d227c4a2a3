//! Two steerable electric outboards (paper §2.1, Figure 10): each a propeller whose thrust
//! follows eq. 17 at the axial inflow it sees, steered by a linear actuator with an angle range
//! and a slew rate, its speed regulated by the motor controller with a first-order lag, and
//! powered through the e-stop contactor: with the contactor open there is no thrust at all.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::thrust::{PropellerConfig, PropellerModel, ThrusterDemand, ThrusterReading};

/// One steerable thruster's mounting and actuators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrusterConfig {
    /// Lever arm l_x, body x of the propeller, m (negative is aft).
    pub position_x_m: f64,
    /// Lever arm l_y, body y of the propeller, m (negative is port).
    pub position_y_m: f64,
    /// Steering range ±, rad.
    pub max_angle_rad: f64,
    /// Steering actuator slew rate, rad/s.
    pub slew_rate_radps: f64,
    /// Time constant of the motor's speed controller, s.
    pub speed_time_constant_s: f64,
    /// Eq. 17 constants.
    pub propeller: PropellerConfig,
}

impl ThrusterConfig {
    /// VRX's WAM-V thruster positions (x = −2.374 m, y = ±1.027 m), here with the paper's
    /// steering: ±45° through a linear actuator at 0.6 rad/s (Figure 1-3).
    pub fn wamv(side: Side) -> Self {
        Self {
            position_x_m: -2.374,
            position_y_m: match side {
                Side::Left => -1.027,
                Side::Right => 1.027,
            },
            max_angle_rad: std::f64::consts::FRAC_PI_4,
            slew_rate_radps: 0.6,
            speed_time_constant_s: 0.2,
            propeller: PropellerConfig::default(),
        }
    }
}

/// Which thruster.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Port.
    Left,
    /// Starboard.
    Right,
}

/// A simulated steerable thruster.
#[derive(Debug, Clone)]
pub struct SimThruster {
    config: ThrusterConfig,
    propeller: PropellerModel,
    demand: ThrusterDemand,
    powered: bool,
    reading: ThrusterReading,
}

impl SimThruster {
    /// At rest, unpowered, pointing ahead.
    pub fn new(config: ThrusterConfig) -> Self {
        Self {
            config,
            propeller: PropellerModel::new(config.propeller),
            demand: ThrusterDemand::default(),
            powered: false,
            reading: ThrusterReading::default(),
        }
    }

    /// The mounting.
    pub fn config(&self) -> &ThrusterConfig {
        &self.config
    }

    /// Set references and the contactor. Opening the contactor stops the propeller at once.
    pub fn command(&mut self, demand: ThrusterDemand, powered: bool) {
        self.demand = demand;
        self.powered = powered;
        if !powered {
            self.reading.speed_radps = 0.0;
            self.reading.force_n = 0.0;
        }
    }

    /// Power off (the battery went flat) until the next command that powers it.
    pub fn cut(&mut self) {
        self.command(self.demand, false);
    }

    /// The last reading.
    pub fn reading(&self) -> ThrusterReading {
        self.reading
    }

    /// Shaft power, W: the thrust times the propeller's pitch speed ℓ n / 2π
    /// (`sim::battery`).
    pub fn shaft_power_w(&self) -> f64 {
        let pitch_speed =
            self.reading.speed_radps * self.config.propeller.lead_m_per_rev / std::f64::consts::TAU;
        (self.reading.force_n * pitch_speed).abs()
    }

    /// Advance the actuators by `dt_s` and evaluate thrust at the body's velocity relative to
    /// the water `nu_r` = [u_r, v_r, r]. Returns the generalised force [X, Y, N] on the hull.
    pub fn step(&mut self, nu_r: &Vector3<f64>, dt_s: f64) -> Vector3<f64> {
        let c = &self.config;
        let target = self
            .demand
            .angle_rad
            .clamp(-c.max_angle_rad, c.max_angle_rad);
        let max_move = c.slew_rate_radps * dt_s;
        self.reading.angle_rad += (target - self.reading.angle_rad).clamp(-max_move, max_move);

        let max_speed = c.propeller.max_speed_radps;
        let speed_ref = if self.powered {
            self.demand.speed_radps.clamp(-max_speed, max_speed)
        } else {
            0.0
        };
        let blend = 1.0 - (-dt_s / c.speed_time_constant_s.max(1e-6)).exp();
        self.reading.speed_radps += (speed_ref - self.reading.speed_radps) * blend;
        if !self.powered {
            self.reading.speed_radps = 0.0;
        }

        let (sa, ca) = self.reading.angle_rad.sin_cos();
        // Water velocity past the propeller: hull velocity plus r × lever arm.
        let flow_x = nu_r.x - nu_r.z * c.position_y_m;
        let flow_y = nu_r.y + nu_r.z * c.position_x_m;
        self.reading.axial_inflow_mps = flow_x * ca + flow_y * sa;
        self.reading.force_n = if self.powered {
            self.propeller
                .thrust_n(self.reading.speed_radps, self.reading.axial_inflow_mps)
        } else {
            0.0
        };
        let f = self.reading.force_n;
        // Columns of B(α), eq. 10-12.
        Vector3::new(
            ca * f,
            sa * f,
            (-c.position_y_m * ca + c.position_x_m * sa) * f,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn steering_slews_at_its_rate_and_stops_at_its_limit() {
        let mut t = SimThruster::new(ThrusterConfig::wamv(Side::Left));
        t.command(
            ThrusterDemand {
                speed_radps: 0.0,
                angle_rad: 2.0,
            },
            true,
        );
        t.step(&Vector3::zeros(), 0.5);
        assert_relative_eq!(t.reading().angle_rad, 0.3, epsilon = 1e-12);
        for _ in 0..10 {
            t.step(&Vector3::zeros(), 0.5);
        }
        assert_relative_eq!(
            t.reading().angle_rad,
            std::f64::consts::FRAC_PI_4,
            epsilon = 1e-12
        );
    }

    #[test]
    fn opening_the_contactor_cuts_thrust_at_once() {
        let mut t = SimThruster::new(ThrusterConfig::wamv(Side::Right));
        t.command(
            ThrusterDemand {
                speed_radps: 150.0,
                angle_rad: 0.0,
            },
            true,
        );
        for _ in 0..200 {
            t.step(&Vector3::zeros(), 0.01);
        }
        assert!(t.reading().force_n > 200.0);
        t.command(
            ThrusterDemand {
                speed_radps: 150.0,
                angle_rad: 0.0,
            },
            false,
        );
        assert_relative_eq!(t.reading().force_n, 0.0);
        let tau = t.step(&Vector3::zeros(), 0.01);
        assert_relative_eq!(tau.norm(), 0.0);
    }

    #[test]
    fn steering_to_starboard_at_the_stern_yaws_the_bow_to_port() {
        let mut t = SimThruster::new(ThrusterConfig::wamv(Side::Right));
        let mut tau = Vector3::zeros();
        t.command(
            ThrusterDemand {
                speed_radps: 150.0,
                angle_rad: 0.3,
            },
            true,
        );
        for _ in 0..300 {
            tau = t.step(&Vector3::zeros(), 0.01);
        }
        assert!(tau.y > 0.0, "thrust towards starboard");
        assert!(tau.z < 0.0, "moment to port: {tau}");
    }
}
