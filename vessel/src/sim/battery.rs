//! The propulsion battery of a simulated vessel: the thrusters' shaft power and the
//! electronics' load drawn from a pack whose voltage falls with its charge and sags under
//! current. The vessel's panel on the dashboard shows what it reports.
//!
//! A propeller in the slip model of eq. 17 screws through the water at its pitch speed
//! V_p = ℓ n / 2π and pushes with thrust T, so its shaft power is |T V_p|: the useful T u_a
//! plus the slip loss T (V_p - u_a). At full speed ahead against the quay that is 250 N at
//! 10 m/s, 2.5 kW, the size of a WAM-V's electric outboards.

use serde::{Deserialize, Serialize};
use shared::messages::BatteryStatus;

/// The pack and its loads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatteryConfig {
    /// Energy when full, Wh.
    pub capacity_wh: f64,
    /// Open-circuit voltage when full, V.
    pub full_v: f64,
    /// Open-circuit voltage when empty, V (the monitor cuts the thrusters there).
    pub empty_v: f64,
    /// Internal resistance of the pack, Ω.
    pub internal_resistance_ohm: f64,
    /// Computers, sensors, radios and cameras, W.
    pub hotel_load_w: f64,
    /// Shaft power over electrical power of a thruster's motor and controller.
    pub motor_efficiency: f64,
    /// Charge at the start of a run, 0 to 1.
    pub initial_charge: f64,
}

impl Default for BatteryConfig {
    /// Two 25.9 V, 2.7 kWh lithium packs in parallel (the size a WAM-V's electric outboards
    /// carry), 7 cells of 3.0-4.2 V in series.
    fn default() -> Self {
        Self {
            capacity_wh: 5400.0,
            full_v: 29.4,
            empty_v: 21.0,
            internal_resistance_ohm: 0.03,
            hotel_load_w: 150.0,
            motor_efficiency: 0.8,
            initial_charge: 1.0,
        }
    }
}

impl BatteryConfig {
    /// `Err` naming the first field out of range.
    pub fn check(&self) -> Result<(), String> {
        crate::config::check_positive(
            "battery",
            &[
                ("capacity_wh", self.capacity_wh),
                ("full_v", self.full_v),
                ("empty_v", self.empty_v),
                ("internal_resistance_ohm", self.internal_resistance_ohm),
                ("motor_efficiency", self.motor_efficiency),
            ],
        )?;
        if self.empty_v >= self.full_v {
            return Err(format!(
                "battery.empty_v ({}) must be below battery.full_v ({})",
                self.empty_v, self.full_v
            ));
        }
        if !(self.hotel_load_w.is_finite() && self.hotel_load_w >= 0.0) {
            return Err(format!(
                "battery.hotel_load_w must be zero or more, got {}",
                self.hotel_load_w
            ));
        }
        if self.motor_efficiency > 1.0 {
            return Err(format!(
                "battery.motor_efficiency must be at most 1, got {}",
                self.motor_efficiency
            ));
        }
        if !(0.0..=1.0).contains(&self.initial_charge) {
            return Err(format!(
                "battery.initial_charge must be 0 to 1, got {}",
                self.initial_charge
            ));
        }
        Ok(())
    }
}

/// A pack being drawn on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBattery {
    config: BatteryConfig,
    energy_wh: f64,
    power_w: f64,
}

impl SimBattery {
    /// A pack at its initial charge.
    pub fn new(config: BatteryConfig) -> Self {
        Self {
            energy_wh: config.capacity_wh * config.initial_charge.clamp(0.0, 1.0),
            power_w: config.hotel_load_w,
            config,
        }
    }

    /// Draw for `dt_s` the electronics' load and the thrusters' `shaft_power_w`.
    pub fn draw(&mut self, shaft_power_w: f64, dt_s: f64) {
        let power =
            self.config.hotel_load_w + shaft_power_w.max(0.0) / self.config.motor_efficiency;
        self.power_w = power;
        self.energy_wh = (self.energy_wh - power * dt_s / 3600.0).max(0.0);
    }

    /// Charge left, 0 to 1.
    pub fn charge(&self) -> f64 {
        self.energy_wh / self.config.capacity_wh
    }

    /// Whether the pack is flat: its monitor has cut the thrusters.
    pub fn flat(&self) -> bool {
        self.energy_wh <= 0.0
    }

    /// What the battery monitor reports: the charge, the terminal voltage (the open-circuit
    /// voltage, linear in the charge, less the sag of the present current) and the power.
    pub fn status(&self) -> BatteryStatus {
        let c = &self.config;
        let open_v = c.empty_v + (c.full_v - c.empty_v) * self.charge();
        let current_a = self.power_w / open_v;
        BatteryStatus {
            charge_fraction: self.charge(),
            voltage_v: open_v - current_a * c.internal_resistance_ohm,
            power_w: self.power_w,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn an_hour_at_a_known_load_takes_its_energy_and_the_voltage_follows() {
        let config = BatteryConfig::default();
        let mut b = SimBattery::new(config);
        let s = b.status();
        assert_relative_eq!(s.charge_fraction, 1.0);
        // Idle: 150 W at 29.4 V is 5.1 A, 0.15 V of sag.
        assert_relative_eq!(s.voltage_v, 29.4 - 150.0 / 29.4 * 0.03, epsilon = 1e-9);
        // Both thrusters at 2 kW of shaft power for an hour, in 0.01 s steps: 5,150 W drawn.
        for _ in 0..360_000 {
            b.draw(2.0 * 2000.0, 0.01);
        }
        let s = b.status();
        assert_relative_eq!(s.power_w, 150.0 + 4000.0 / 0.8, epsilon = 1e-9);
        assert_relative_eq!(s.charge_fraction, 1.0 - 5150.0 / 5400.0, epsilon = 1e-6);
        let open = 21.0 + 8.4 * s.charge_fraction;
        assert_relative_eq!(s.voltage_v, open - 5150.0 / open * 0.03, epsilon = 1e-6);
        assert!(!b.flat());
        // Another 4 minutes at that rate empties it, and it stays at zero.
        for _ in 0..24_000 {
            b.draw(4000.0, 0.01);
        }
        assert!(b.flat());
        assert_eq!(b.status().charge_fraction, 0.0);
    }

    #[test]
    fn a_config_out_of_range_is_refused_by_name() {
        for (bad, name) in [
            (
                BatteryConfig {
                    capacity_wh: 0.0,
                    ..BatteryConfig::default()
                },
                "capacity_wh",
            ),
            (
                BatteryConfig {
                    empty_v: 30.0,
                    ..BatteryConfig::default()
                },
                "empty_v",
            ),
            (
                BatteryConfig {
                    initial_charge: 1.5,
                    ..BatteryConfig::default()
                },
                "initial_charge",
            ),
            (
                BatteryConfig {
                    hotel_load_w: f64::NAN,
                    ..BatteryConfig::default()
                },
                "hotel_load_w",
            ),
        ] {
            let e = bad.check().expect_err(name);
            assert!(e.contains(name), "{e}");
        }
        BatteryConfig::default()
            .check()
            .expect("the default is valid");
    }
}
