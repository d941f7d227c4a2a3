//! Hydroacoustic pinger localisation (§2.9, eq. 48-49): four hydrophones in offset pairs
//! (Figure 18) hear a pinger; each ping gives time differences of arrival, a bearing and
//! elevation, amplitude ranges (DISA) and, from successive pings as the vessel moves, a
//! position of the pinger with its covariance.
//!
//! - [`signal`]: ping detection and time differences of arrival from the raw samples
//!   (complex demodulation at the pinger frequency, a boxcar band-pass, an energy detector,
//!   the envelope's edges for the coarse delay and the carrier's phase for the fine one).
//! - [`geometry`]: direction from the delays (plane wave), eq. 49's amplitude ranges, the
//!   cosine rule, one ping's fix with its covariance.
//! - [`locator`]: the pinger's position from every ping so far (a batch least-squares filter
//!   over the exact spherical-wave delays, with the vessel's pose at each ping).
//!
//! Pure cores: samples, poses and times are passed in.

pub mod geometry;
pub mod locator;
pub mod signal;

use serde::{Deserialize, Serialize};

/// Hydrophones in the array.
pub const HYDROPHONES: usize = 4;

/// A fix's ray may rise at most this far above the horizontal (the array's roll and pitch
/// errors); a ray that rises more gives no fix, rad.
pub const MAX_RISE_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// The array and its processing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AcousticsConfig {
    /// Listen for the pinger at all.
    pub enabled: bool,
    /// The pinger's frequency (announced for the task; RobotX uses 25-40 kHz), Hz.
    pub frequency_hz: f64,
    /// The ADC's sample rate per channel, Hz.
    pub sample_rate_hz: f64,
    /// The speed of sound the processing assumes, m/s.
    pub sound_speed_mps: f64,
    /// Hydrophone positions in the body frame (x forward, y starboard, z down from the
    /// waterline), m: a horizontal pair across the hull and a fore-aft pair offset in depth.
    pub hydrophones_m: [[f64; 3]; HYDROPHONES],
    /// The fine band-pass: a boxcar this many carrier cycles long (bandwidth ≈ f / cycles).
    pub band_cycles: f64,
    /// The coarse band (the envelope's edges, for the delay's whole cycles), cycles.
    pub edge_cycles: f64,
    /// Keep one baseband sample in this many.
    pub decimation: usize,
    /// The detector fires when the summed in-band power exceeds the noise floor by this, dB.
    pub detection_snr_db: f64,
    /// Below this in-band SNR the envelope's edges cannot pick the carrier's cycle: no fix, dB.
    pub min_fix_snr_db: f64,
    /// A ping must stay above the threshold at least this long (shorter bursts are clicks), s.
    pub min_pulse_s: f64,
    /// Geometric spreading exponent n of eq. 48 on intensity: 2 spherical, 1 cylindrical.
    pub spreading_exponent: f64,
    /// Timing error no ping is better than (multipath, the array's survey), s.
    pub timing_floor_s: f64,
    /// Relative amplitude error no ping is better than: hydrophone gains, and the surface
    /// reflection's interference, which differs from hydrophone to hydrophone.
    pub amplitude_floor: f64,
    /// The locator's prior on the pinger's depth: mean and sigma, m.
    pub depth_prior_m: [f64; 2],
    /// The locator keeps this many pings.
    pub max_pings: usize,
}

impl Default for AcousticsConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            frequency_hz: 37_500.0,
            sample_rate_hz: 500_000.0,
            sound_speed_mps: 1500.0,
            hydrophones_m: [
                [0.0, -0.45, 0.6],
                [0.0, 0.45, 0.6],
                [0.45, 0.0, 0.6],
                [-0.45, 0.0, 1.1],
            ],
            band_cycles: 8.0,
            edge_cycles: 2.0,
            decimation: 4,
            detection_snr_db: 12.0,
            min_fix_snr_db: 22.0,
            min_pulse_s: 1.0e-3,
            spreading_exponent: 2.0,
            timing_floor_s: 0.2e-6,
            amplitude_floor: 0.1,
            depth_prior_m: [4.0, 4.0],
            max_pings: 40,
        }
    }
}

impl AcousticsConfig {
    /// Everything the processing divides by or indexes with is sane.
    pub fn validate(&self) -> Result<(), String> {
        crate::config::check_positive(
            "acoustics",
            &[
                ("frequency_hz", self.frequency_hz),
                ("sample_rate_hz", self.sample_rate_hz),
                ("sound_speed_mps", self.sound_speed_mps),
                ("band_cycles", self.band_cycles),
                ("edge_cycles", self.edge_cycles),
                ("min_pulse_s", self.min_pulse_s),
                ("spreading_exponent", self.spreading_exponent),
                ("timing_floor_s", self.timing_floor_s),
                ("amplitude_floor", self.amplitude_floor),
            ],
        )?;
        if self.frequency_hz * 4.0 > self.sample_rate_hz {
            return Err(format!(
                "acoustics: {} Hz is too close to the {} Hz sample rate's Nyquist limit",
                self.frequency_hz, self.sample_rate_hz
            ));
        }
        if self.decimation == 0 || self.max_pings < 2 {
            return Err("acoustics.decimation must be ≥ 1 and max_pings ≥ 2".into());
        }
        if !self.detection_snr_db.is_finite()
            || !self.min_fix_snr_db.is_finite()
            || !self.depth_prior_m.iter().all(|v| v.is_finite())
            || self.depth_prior_m[1] <= 0.0
        {
            return Err("acoustics: detection_snr_db and depth_prior_m must be finite".into());
        }
        if self.hydrophones_m.iter().flatten().any(|v| !v.is_finite()) {
            return Err("acoustics.hydrophones_m must be finite".into());
        }
        let b = geometry::baselines(&self.hydrophones_m);
        if b.determinant().abs() < 1e-4 {
            return Err(
                "acoustics.hydrophones_m: the four hydrophones are (nearly) coplanar, so no \
                 direction in 3-D can be found"
                    .into(),
            );
        }
        Ok(())
    }
}

/// What one window came to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PingOutcome {
    /// No ping in it, or too weak / ambiguous for a fix.
    NoFix,
    /// A fix, fused into the estimate.
    Fused(geometry::PingFix, locator::PingerEstimate),
    /// A fix the locator's gate turned away (it disagreed with the estimate).
    Rejected(geometry::PingFix),
}

/// Counts of what the windows came to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AcousticStats {
    /// Windows processed.
    pub windows: u64,
    /// Windows with a ping detected.
    pub pings: u64,
    /// Pings with their cycles resolved (a fix).
    pub fixes: u64,
    /// Fixes fused into the estimate.
    pub fused: u64,
}

/// The whole chain for one vessel: detector, cycle resolution, fix, locator.
#[derive(Debug, Clone)]
pub struct PingerTracker {
    config: AcousticsConfig,
    detector: signal::PingDetector,
    locator: locator::PingerLocator,
    stats: AcousticStats,
    last_fix: Option<geometry::PingFix>,
}

impl PingerTracker {
    /// Nothing heard yet.
    pub fn new(config: &AcousticsConfig) -> Self {
        Self {
            config: config.clone(),
            detector: signal::PingDetector::new(config),
            locator: locator::PingerLocator::new(config),
            stats: AcousticStats::default(),
            last_fix: None,
        }
    }

    /// One window, heard with the vessel at `pose`.
    pub fn on_window(
        &mut self,
        window: &signal::PingWindow,
        pose: &geometry::ArrayPose,
    ) -> PingOutcome {
        self.stats.windows += 1;
        let Ok(obs) = self.detector.observe(window) else {
            return PingOutcome::NoFix;
        };
        self.stats.pings += 1;
        let prediction = self.locator.predict(pose);
        let Ok(delays) =
            geometry::resolve(&obs, &self.config, prediction.as_ref().map(|(p, s)| (p, s)))
        else {
            return PingOutcome::NoFix;
        };
        let fix = geometry::fix(&obs, &delays, pose, &self.config);
        // The pinger is under the water, below the array: a ray above the horizontal is the
        // surface reflection's image (or a slipped cycle on the vertical baseline).
        if fix.elevation_rad < -MAX_RISE_RAD {
            return PingOutcome::NoFix;
        }
        self.stats.fixes += 1;
        self.last_fix = Some(fix);
        match self.locator.add(&fix, &delays, pose) {
            Ok(estimate) => {
                self.stats.fused += 1;
                PingOutcome::Fused(fix, estimate)
            }
            Err(_) => PingOutcome::Rejected(fix),
        }
    }

    /// The pinger's estimate.
    pub fn estimate(&self) -> Option<&locator::PingerEstimate> {
        self.locator.estimate()
    }

    /// The latest fix.
    pub fn last_fix(&self) -> Option<&geometry::PingFix> {
        self.last_fix.as_ref()
    }

    /// Counts.
    pub fn stats(&self) -> AcousticStats {
        self.stats
    }

    /// The `acoustic` message for a window's outcome: `None` when it gave no fix.
    pub fn message(&self, outcome: &PingOutcome) -> Option<shared::messages::AcousticFix> {
        use shared::messages::NorthEast;
        let (fix, fused) = match outcome {
            PingOutcome::NoFix => return None,
            PingOutcome::Fused(fix, _) => (fix, true),
            PingOutcome::Rejected(fix) => (fix, false),
        };
        let estimate = self.estimate();
        Some(shared::messages::AcousticFix {
            origin: NorthEast {
                north_m: fix.origin_ned_m.x,
                east_m: fix.origin_ned_m.y,
            },
            bearing_rad: fix.bearing_rad,
            bearing_std_rad: fix.bearing_std_rad,
            elevation_rad: fix.elevation_rad,
            elevation_std_rad: fix.elevation_std_rad,
            snr_db: fix.snr_db,
            range_m: fix.range_m.map(|(r, _)| r),
            fused,
            pinger: estimate.map(|e| NorthEast {
                north_m: e.position_ned_m.x,
                east_m: e.position_ned_m.y,
            }),
            pinger_depth_m: estimate.map(|e| e.position_ned_m.z),
            covariance_m2: estimate.map(|e| {
                let c = e.covariance;
                [c[(0, 0)], c[(0, 1)], c[(1, 1)]]
            }),
            pings: estimate.map_or(0, |e| e.pings as u32),
        })
    }
}
