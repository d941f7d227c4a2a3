//! One vessel's configuration: hull, thrusters, safety, remote operation, rates, cameras and
//! vision. TOML with
//! unknown fields refused, every section defaulted to the WAM-V the simulator models; parsed
//! with [`VesselConfig::from_toml`] and validated into [`VesselSettings`], which is all the
//! services ever see.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::allocation::AllocationConfig;
use crate::control::TrackingConfig;
use crate::estimation::navigator::EstimatorConfig;
use crate::guidance::route::PlannerConfig;
use crate::guidance::trajectory::TrajectoryLimits;
use crate::mapping::beams::BeamConfig;
use crate::mapping::grid::GridConfig;
use crate::mission::MissionConfig;
use crate::safety::SafetyConfig;
use crate::sim::hull::HullConfig;
use crate::sim::sensors::SensorsConfig;
use crate::sim::thruster::{Side, ThrusterConfig};
use crate::vision::camera::{CameraConfig, default_rig};
use crate::vision::pipeline::VisionConfig;

/// `Err("{section}.{name} must be positive, got {v}")` for the first field that is not a
/// finite positive number.
pub fn check_positive(section: &str, fields: &[(&str, f64)]) -> Result<(), String> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((name, v)) => Err(format!("{section}.{name} must be positive, got {v}")),
        None => Ok(()),
    }
}

/// RobotX remote operation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteConfig {
    /// A remote set point lapses to zero thrust this long after it arrived (link time), s.
    pub timeout_s: f64,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self { timeout_s: 1.0 }
    }
}

/// Loop and telemetry rates, in the vessel's (possibly simulated) time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RatesConfig {
    /// Control and actuator update rate, Hz.
    pub control_hz: f64,
    /// `state` publication rate, Hz.
    pub state_hz: f64,
    /// `health` publication rate, Hz (also sent at once on every arm/kill change).
    pub health_hz: f64,
    /// Camera frames per camera through vision, and `detections` publications, Hz.
    pub detections_hz: f64,
    /// `camera/{n}` thumbnails, Hz over all cameras (they take turns).
    pub thumbnail_hz: f64,
    /// `map` updates, Hz.
    pub map_hz: f64,
    /// The most bytes one `map` update may carry (changed tiles first, then a refresh).
    pub map_budget_bytes: usize,
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            control_hz: 20.0,
            state_hz: 10.0,
            health_hz: 1.0,
            detections_hz: 5.0,
            thumbnail_hz: 1.0,
            map_hz: 1.0,
            map_budget_bytes: 4000,
        }
    }
}

/// A vessel configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VesselConfig {
    /// Hull parameters (simulation) and dimensions.
    pub hull: HullConfig,
    /// Left then right thruster.
    pub thrusters: [ThrusterConfig; 2],
    /// E-stop heartbeat monitor.
    pub safety: SafetyConfig,
    /// Remote operation.
    pub remote: RemoteConfig,
    /// Loop rates.
    pub rates: RatesConfig,
    /// LQR weights of the tracking law (eq. 7).
    pub tracking: TrackingConfig,
    /// Thrust allocation weights and SQP limits (eq. 13-16).
    pub allocation: AllocationConfig,
    /// Reference trajectory limits.
    pub guidance: TrajectoryLimits,
    /// Mission tuning.
    pub mission: MissionConfig,
    /// The sensors: what the simulator gives the vessel, and where the IMU sits.
    pub sensors: SensorsConfig,
    /// The navigation filter's tuning.
    pub estimator: EstimatorConfig,
    /// What the controller steers by.
    pub navigation: NavigationSource,
    /// The camera rig, in `camera/{n}` order.
    pub cameras: Vec<CameraConfig>,
    /// The vision pipeline's settings.
    pub vision: VisionConfig,
    /// The obstacle map's grid (§2.7).
    pub mapping: GridConfig,
    /// The path planner (§2.8).
    pub planner: PlannerConfig,
    /// Grid SLAM: the beams of eq. 47 correcting the pose against the map (§2.7.2).
    pub slam: BeamConfig,
    /// The hydrophone array and its processing (§2.9).
    pub acoustics: crate::acoustics::AcousticsConfig,
    /// The RobotX Technical Director link.
    pub robotx: crate::robotx::RobotxConfig,
    /// The simulated vessel's propulsion battery.
    pub battery: crate::sim::battery::BatteryConfig,
}

/// What the controller steers by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NavigationSource {
    /// The UKF's estimate (the only choice on a real boat).
    #[default]
    Estimate,
    /// The simulator's truth (simulation only: to compare against the estimate).
    Truth,
}

impl Default for VesselConfig {
    fn default() -> Self {
        Self {
            hull: HullConfig::default(),
            thrusters: [
                ThrusterConfig::wamv(Side::Left),
                ThrusterConfig::wamv(Side::Right),
            ],
            safety: SafetyConfig::default(),
            remote: RemoteConfig::default(),
            rates: RatesConfig::default(),
            tracking: TrackingConfig::default(),
            allocation: AllocationConfig::default(),
            guidance: TrajectoryLimits::default(),
            mission: MissionConfig::default(),
            sensors: SensorsConfig::default(),
            estimator: EstimatorConfig::default(),
            navigation: NavigationSource::default(),
            cameras: default_rig(),
            vision: VisionConfig::default(),
            mapping: GridConfig::default(),
            planner: PlannerConfig::default(),
            slam: BeamConfig::default(),
            acoustics: crate::acoustics::AcousticsConfig::default(),
            robotx: crate::robotx::RobotxConfig::default(),
            battery: crate::sim::battery::BatteryConfig::default(),
        }
    }
}

/// Why a vessel configuration is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not readable.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The failure.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML of this shape.
    #[error("parsing vessel config: {0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error("vessel config: {field} = {value} is invalid: {why}")]
    Invalid {
        /// Which field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        why: &'static str,
    },
    /// A section that breaks one of its rules.
    #[error("vessel config: {0}")]
    Section(String),
}

/// A validated [`VesselConfig`] (the defaults are valid, which a test checks).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VesselSettings(VesselConfig);

impl VesselSettings {
    /// The configuration.
    pub fn get(&self) -> &VesselConfig {
        &self.0
    }
}

impl VesselConfig {
    /// Parse TOML and validate.
    pub fn from_toml(text: &str) -> Result<VesselSettings, ConfigError> {
        let c: VesselConfig = toml::from_str(text)?;
        c.validate()
    }

    /// Read, parse and validate a file.
    pub fn load(path: &Path) -> Result<VesselSettings, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// Check every value, and return the settings the services may use.
    pub fn validate(self) -> Result<VesselSettings, ConfigError> {
        let positive = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Invalid {
                    field,
                    value,
                    why: "must be a positive number",
                })
            }
        };
        let non_negative = |field: &'static str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Invalid {
                    field,
                    value,
                    why: "must be zero or more",
                })
            }
        };
        let h = &self.hull;
        positive("hull.mass_kg", h.mass_kg)?;
        positive("hull.yaw_inertia_kg_m2", h.yaw_inertia_kg_m2)?;
        non_negative("hull.added_mass_surge_kg", h.added_mass_surge_kg)?;
        non_negative("hull.added_mass_sway_kg", h.added_mass_sway_kg)?;
        non_negative("hull.added_inertia_yaw_kg_m2", h.added_inertia_yaw_kg_m2)?;
        non_negative("hull.surge_damping_linear", h.surge_damping_linear)?;
        non_negative("hull.surge_damping_quadratic", h.surge_damping_quadratic)?;
        non_negative("hull.sway_damping_linear", h.sway_damping_linear)?;
        non_negative("hull.sway_damping_quadratic", h.sway_damping_quadratic)?;
        non_negative("hull.yaw_damping_linear", h.yaw_damping_linear)?;
        non_negative("hull.yaw_damping_quadratic", h.yaw_damping_quadratic)?;
        positive("hull.length_m", h.length_m)?;
        positive("hull.beam_m", h.beam_m)?;
        non_negative("hull.frontal_windage_m2", h.frontal_windage_m2)?;
        non_negative("hull.lateral_windage_m2", h.lateral_windage_m2)?;
        for t in &self.thrusters {
            if !(t.position_x_m.is_finite() && t.position_y_m.is_finite()) {
                return Err(ConfigError::Invalid {
                    field: "thrusters.position",
                    value: f64::NAN,
                    why: "must be finite",
                });
            }
            positive("thrusters.max_angle_rad", t.max_angle_rad)?;
            if t.max_angle_rad > std::f64::consts::PI {
                return Err(ConfigError::Invalid {
                    field: "thrusters.max_angle_rad",
                    value: t.max_angle_rad,
                    why: "must be at most π",
                });
            }
            positive("thrusters.slew_rate_radps", t.slew_rate_radps)?;
            positive("thrusters.speed_time_constant_s", t.speed_time_constant_s)?;
            positive(
                "thrusters.propeller.k_ahead_kg_per_m",
                t.propeller.k_ahead_kg_per_m,
            )?;
            positive(
                "thrusters.propeller.k_astern_kg_per_m",
                t.propeller.k_astern_kg_per_m,
            )?;
            positive(
                "thrusters.propeller.lead_m_per_rev",
                t.propeller.lead_m_per_rev,
            )?;
            positive(
                "thrusters.propeller.max_speed_radps",
                t.propeller.max_speed_radps,
            )?;
        }
        positive(
            "safety.heartbeat_timeout_s",
            self.safety.heartbeat_timeout_s,
        )?;
        positive("remote.timeout_s", self.remote.timeout_s)?;
        positive("rates.control_hz", self.rates.control_hz)?;
        positive("rates.state_hz", self.rates.state_hz)?;
        positive("rates.health_hz", self.rates.health_hz)?;
        positive("rates.detections_hz", self.rates.detections_hz)?;
        positive("rates.map_hz", self.rates.map_hz)?;
        if self.rates.map_budget_bytes < 2048 {
            return Err(ConfigError::Invalid {
                field: "rates.map_budget_bytes",
                value: self.rates.map_budget_bytes as f64,
                why: "must be at least 2048 (one tile of mixed cells)",
            });
        }
        non_negative("rates.thumbnail_hz", self.rates.thumbnail_hz)?;
        if self.rates.thumbnail_hz > 1.0 {
            return Err(ConfigError::Invalid {
                field: "rates.thumbnail_hz",
                value: self.rates.thumbnail_hz,
                why: "thumbnails go at most once a second (the link budget)",
            });
        }
        if self.cameras.len() > usize::from(u8::MAX) {
            return Err(ConfigError::Section(format!(
                "{} cameras: at most 255",
                self.cameras.len()
            )));
        }
        for c in &self.cameras {
            c.check().map_err(ConfigError::Section)?;
        }
        self.vision.check().map_err(ConfigError::Section)?;
        self.mapping.check().map_err(ConfigError::Section)?;
        self.planner.check().map_err(ConfigError::Section)?;
        self.slam.check().map_err(ConfigError::Section)?;
        self.acoustics.validate().map_err(ConfigError::Section)?;
        self.robotx.check().map_err(ConfigError::Section)?;
        self.battery.check().map_err(ConfigError::Section)?;
        let w = &self.tracking;
        positive("tracking.position_weight", w.position_weight)?;
        positive("tracking.heading_weight", w.heading_weight)?;
        positive("tracking.velocity_weight", w.velocity_weight)?;
        positive("tracking.yaw_rate_weight", w.yaw_rate_weight)?;
        positive("tracking.force_weight", w.force_weight)?;
        positive("tracking.moment_weight", w.moment_weight)?;
        let a = &self.allocation;
        positive("allocation.thrust_weight", a.thrust_weight)?;
        non_negative("allocation.steering_weight", a.steering_weight)?;
        positive("allocation.slack_weight", a.slack_weight)?;
        positive("allocation.max_iterations", f64::from(a.max_iterations))?;
        positive("allocation.step_tolerance", a.step_tolerance)?;
        let g = &self.guidance;
        positive("guidance.max_speed_mps", g.max_speed_mps)?;
        positive("guidance.max_accel_mps2", g.max_accel_mps2)?;
        positive("guidance.max_yaw_rate_radps", g.max_yaw_rate_radps)?;
        positive("guidance.max_yaw_accel_radps2", g.max_yaw_accel_radps2)?;
        positive("guidance.max_astern_speed_mps", g.max_astern_speed_mps)?;
        let m = &self.mission;
        non_negative("mission.governor_full_rate_m", m.governor_full_rate_m)?;
        if !(m.governor_stop_m.is_finite() && m.governor_stop_m > m.governor_full_rate_m) {
            return Err(ConfigError::Invalid {
                field: "mission.governor_stop_m",
                value: m.governor_stop_m,
                why: "must be more than mission.governor_full_rate_m",
            });
        }
        non_negative("mission.heading_error_m_per_rad", m.heading_error_m_per_rad)?;
        positive("mission.stall_abort_s", m.stall_abort_s)?;
        let sn = &self.sensors;
        positive("sensors.imu.rate_hz", sn.imu.rate_hz)?;
        positive("sensors.magnetometer.rate_hz", sn.magnetometer.rate_hz)?;
        positive("sensors.gps.rate_hz", sn.gps.rate_hz)?;
        for (field, v) in [
            (
                "sensors.imu.accel_noise_std_mps2",
                sn.imu.accel_noise_std_mps2,
            ),
            (
                "sensors.imu.gyro_noise_std_radps",
                sn.imu.gyro_noise_std_radps,
            ),
            (
                "sensors.imu.gyro_bias_std_radps",
                sn.imu.gyro_bias_std_radps,
            ),
            ("sensors.imu.latency_s", sn.imu.latency_s),
            (
                "sensors.magnetometer.noise_std_ut",
                sn.magnetometer.noise_std_ut,
            ),
            ("sensors.magnetometer.latency_s", sn.magnetometer.latency_s),
            ("sensors.gps.horizontal_std_m", sn.gps.horizontal_std_m),
            ("sensors.gps.vertical_std_m", sn.gps.vertical_std_m),
            ("sensors.gps.dropouts_per_s", sn.gps.dropouts_per_s),
            ("sensors.gps.dropout_mean_s", sn.gps.dropout_mean_s),
            ("sensors.gps.latency_s", sn.gps.latency_s),
            ("sensors.landmarks.rate_hz", sn.landmarks.rate_hz),
            ("sensors.landmarks.range_m", sn.landmarks.range_m),
            ("sensors.landmarks.bearing_std", sn.landmarks.bearing_std),
        ] {
            non_negative(field, v)?;
        }
        if sn.imu.lever_arm_m.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::Invalid {
                field: "sensors.imu.lever_arm_m",
                value: f64::NAN,
                why: "must be finite",
            });
        }
        let es = &self.estimator;
        for (field, v) in [
            ("estimator.accel_std_mps2", es.accel_std_mps2),
            ("estimator.gyro_std_radps", es.gyro_std_radps),
            ("estimator.mag_std_ut", es.mag_std_ut),
            ("estimator.gps_horizontal_std_m", es.gps_horizontal_std_m),
            ("estimator.gps_vertical_std_m", es.gps_vertical_std_m),
            (
                "estimator.initial_gyro_bias_std_radps",
                es.initial_gyro_bias_std_radps,
            ),
        ] {
            positive(field, v)?;
        }
        for v in es
            .process
            .linear_jerk_std_mps3
            .iter()
            .chain(&es.process.angular_accel_std_radps2)
        {
            positive("estimator.process", *v)?;
        }
        non_negative(
            "estimator.process.gyro_bias_walk_radps_per_sqrt_s",
            es.process.gyro_bias_walk_radps_per_sqrt_s,
        )?;
        Ok(VesselSettings(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert!(VesselConfig::default().validate().is_ok());
    }

    #[test]
    fn bad_values_and_unknown_fields_are_refused() {
        for text in [
            "[safety]\nheartbeat_timeout_s = 0.0",
            "[safety]\nheartbeat_timeout_s = nan",
            "[remote]\ntimeout_s = -1.0",
            "[guidance]\nmax_speed_mps = 0.0\nmax_accel_mps2 = 0.2\nmax_yaw_rate_radps = 0.3\nmax_yaw_accel_radps2 = 0.1",
            "[guidance]\nmax_speed_mps = 1.5\nmax_accel_mps2 = 0.2\nmax_yaw_rate_radps = 0.3\nmax_yaw_accel_radps2 = 0.1\nmax_astern_speed_mps = -0.3",
            "[mission]\ngovernor_full_rate_m = 3.0\ngovernor_stop_m = 2.0\nheading_error_m_per_rad = 4.0\nstall_abort_s = 60.0",
            "[rates]\ncontrol_hz = 20.0\nstate_hz = 10.0\nhealth_hz = 1.0\nturbo = true",
            "warp = 2",
        ] {
            assert!(VesselConfig::from_toml(text).is_err(), "accepted {text:?}");
        }
    }
}
