//! The pinger and the hydrophones: what four channels sampled at 500 kHz hear.
//!
//! The pinger emits a tone of [`PingerSpec::pulse_s`] every [`PingerSpec::period_s`], its
//! envelope ringing up and down with time constant Q / (π f) (a transducer of quality Q =
//! [`PingerSpec::ring_cycles`]). Each hydrophone hears two paths: the direct one, and the
//! surface reflection from the image source at the mirrored depth, inverted (a pressure-release
//! surface) and weakened by the surface's roughness with Rayleigh's coherent reflection
//! coefficient μ = exp(−2 (k σ sin θ)²) (σ the waves' RMS height, θ the grazing angle). Each
//! path's pressure falls with range as R^{−n/2} (intensity as R⁻ⁿ, eq. 48) and with
//! absorption. The delay of every sample is computed from where the hydrophone is at that
//! sample (the vessel moves and turns during a ping, so Doppler and the array's rotation are
//! in the samples). Then white ambient noise and a 16-bit ADC that clips.
//!
//! The front end hands the processor one window of [`WINDOW_S`] per ping, the ping landing a
//! random 3-8 ms after its start (a recorder that keeps a ring buffer and cuts a block each
//! period); windows of noise alone are what the detector's tests feed it.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::acoustics::geometry::rotation;
use crate::acoustics::signal::PingWindow;
use crate::acoustics::{AcousticsConfig, HYDROPHONES};

/// One recorded window, s.
pub const WINDOW_S: f64 = 0.02;

/// A pinger and the water it is in (the world file's `[pinger]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PingerSpec {
    /// Where it is, m north of the datum.
    pub north_m: f64,
    /// m east.
    pub east_m: f64,
    /// m below the surface.
    pub depth_m: f64,
    /// Its tone, Hz.
    pub frequency_hz: f64,
    /// Each ping's length, s.
    pub pulse_s: f64,
    /// Time between pings, s.
    pub period_s: f64,
    /// When the first ping leaves, s.
    pub first_ping_s: f64,
    /// The pressure amplitude 1 m from it, in ADC codes (the hydrophones' gain folded in).
    pub amplitude_at_1m: f64,
    /// The transducer's quality factor (its ring-up), cycles.
    pub ring_cycles: f64,
    /// The water's speed of sound, m/s.
    pub sound_speed_mps: f64,
    /// Absorption, dB/m (seawater at 37 kHz: about 0.01).
    pub absorption_db_per_m: f64,
    /// Eq. 48's n on intensity: 2 spherical spreading, 1 cylindrical (shallow water).
    pub spreading_exponent: f64,
    /// RMS of the ambient noise at each hydrophone, ADC codes.
    pub noise_rms: f64,
    /// RMS height of the surface's roughness (waves), m.
    pub surface_rms_m: f64,
}

impl Default for PingerSpec {
    fn default() -> Self {
        Self {
            north_m: 0.0,
            east_m: 0.0,
            depth_m: 3.0,
            frequency_hz: 37_500.0,
            pulse_s: 0.004,
            period_s: 2.0,
            first_ping_s: 0.5,
            amplitude_at_1m: 8000.0,
            ring_cycles: 3.0,
            sound_speed_mps: 1500.0,
            absorption_db_per_m: 0.01,
            spreading_exponent: 2.0,
            noise_rms: 30.0,
            surface_rms_m: 0.05,
        }
    }
}

impl PingerSpec {
    /// Its position in NED, m.
    pub fn position_ned(&self) -> Vector3<f64> {
        Vector3::new(self.north_m, self.east_m, self.depth_m)
    }

    /// When ping `k` leaves, s.
    pub fn emission_s(&self, k: u64) -> f64 {
        self.first_ping_s + k as f64 * self.period_s
    }

    /// Everything physical is physical.
    pub fn validate(&self) -> Result<(), String> {
        crate::config::check_positive(
            "pinger",
            &[
                ("depth_m", self.depth_m),
                ("frequency_hz", self.frequency_hz),
                ("pulse_s", self.pulse_s),
                ("period_s", self.period_s),
                ("amplitude_at_1m", self.amplitude_at_1m),
                ("ring_cycles", self.ring_cycles),
                ("sound_speed_mps", self.sound_speed_mps),
                ("spreading_exponent", self.spreading_exponent),
            ],
        )?;
        let non_negative = [
            ("north_m", self.north_m.abs()),
            ("east_m", self.east_m.abs()),
            ("first_ping_s", self.first_ping_s),
            ("absorption_db_per_m", self.absorption_db_per_m),
            ("noise_rms", self.noise_rms),
            ("surface_rms_m", self.surface_rms_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "pinger.{name} must be finite and not negative, got {v}"
                ));
            }
        }
        if self.pulse_s + 0.01 > self.period_s || self.pulse_s > 0.01 {
            return Err("pinger.pulse_s must be at most 10 ms and well inside the period".into());
        }
        Ok(())
    }
}

/// The vessel's true pose at a time: body origin in NED, roll, pitch, yaw.
pub type TruePose = (Vector3<f64>, [f64; 3]);

/// Four hydrophones on the hull and their ADC.
#[derive(Debug, Clone)]
pub struct HydrophoneArray {
    body: [[f64; 3]; HYDROPHONES],
    sample_rate_hz: f64,
    rng: ChaCha8Rng,
}

impl HydrophoneArray {
    /// The array of `config` (its mounts and sample rate), noise from `seed`.
    pub fn new(config: &AcousticsConfig, seed: u64) -> Self {
        Self {
            body: config.hydrophones_m,
            sample_rate_hz: config.sample_rate_hz,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xac0_5715),
        }
    }

    /// The window recorded round the ping `pinger` emits at `emission_s`, the vessel's true
    /// pose at a time given by `pose_at` (read when the window opens and closes, and moved
    /// linearly between); noise alone when `silent` (for the detector's tests).
    pub fn record(
        &mut self,
        pinger: &PingerSpec,
        emission_s: f64,
        pose_at: impl Fn(f64) -> TruePose,
        silent: bool,
    ) -> PingWindow {
        let fs = self.sample_rate_hz;
        let n = (WINDOW_S * fs).round() as usize;
        let s = pinger.position_ned();
        let image = Vector3::new(s.x, s.y, -s.z);
        let c = pinger.sound_speed_mps;
        let (p_mid, rpy_mid) = pose_at(emission_s);
        let centre = p_mid + rotation(rpy_mid) * Vector3::from(self.body[0]);
        let pre = self.rng.random_range(0.003..0.008);
        let start_s = emission_s + (centre - s).norm() / c - pre;
        let end_s = start_s + n as f64 / fs;
        let at = |t: f64| {
            let (p, rpy) = pose_at(t);
            let r = rotation(rpy);
            self.body.map(|h| p + r * Vector3::from(h))
        };
        let (h_start, h_end) = (at(start_s), at(end_s));
        let omega = 2.0 * std::f64::consts::PI * pinger.frequency_hz;
        let k_wave = omega / c;
        let ring = pinger.ring_cycles / (std::f64::consts::PI * pinger.frequency_hz);
        let envelope = |tau: f64| {
            if tau <= 0.0 {
                0.0
            } else if tau < pinger.pulse_s {
                1.0 - (-tau / ring).exp()
            } else {
                (1.0 - (-pinger.pulse_s / ring).exp()) * (-(tau - pinger.pulse_s) / ring).exp()
            }
        };
        let spread = |d: f64| {
            pinger.amplitude_at_1m
                * d.max(0.1).powf(-pinger.spreading_exponent / 2.0)
                * 10f64.powf(-pinger.absorption_db_per_m * d / 20.0)
        };
        // The envelope has died away (below 1e-9 of its level) this long after a path's pulse.
        let tail = pinger.pulse_s + 21.0 * ring;
        let mut samples: [Vec<i16>; HYDROPHONES] = std::array::from_fn(|_| Vec::with_capacity(n));
        for (ch, out) in samples.iter_mut().enumerate() {
            // A path's amplitude and reflection coefficient change by parts in 10⁴ over a
            // window: taken once, at its middle. Its delay is taken at every sample.
            let mid = (h_start[ch] + h_end[ch]) / 2.0;
            let d_image = (mid - image).norm();
            let grazing = ((s.z + mid.z.max(0.0)) / d_image).clamp(0.0, 1.0);
            let mu = (-2.0 * (k_wave * pinger.surface_rms_m * grazing).powi(2)).exp();
            let paths = [
                (spread((mid - s).norm()), s),
                (-mu * spread(d_image), image),
            ];
            for i in 0..n {
                let frac = i as f64 / n as f64;
                let h = h_start[ch] + (h_end[ch] - h_start[ch]) * frac;
                let t = start_s + i as f64 / fs;
                let mut p = 0.0;
                if !silent {
                    for (amplitude, source) in paths {
                        let tau = t - emission_s - (h - source).norm() / c;
                        if tau > 0.0 && tau < tail {
                            p += amplitude * envelope(tau) * (omega * tau).sin();
                        }
                    }
                }
                let noise: f64 = self.rng.sample(StandardNormal);
                p += pinger.noise_rms * noise;
                out.push(p.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16);
            }
        }
        PingWindow { start_s, samples }
    }
}

/// A vessel's hydrophones listening to a world's pinger: hands over each ping's window once it
/// has been heard whole (its direct path has arrived and [`WINDOW_S`] more have passed), the
/// vessel's motion over the window taken from its present pose and velocity.
#[derive(Debug, Clone)]
pub struct PingSchedule {
    array: HydrophoneArray,
    pinger: PingerSpec,
    next: u64,
}

impl PingSchedule {
    /// `config`'s array listening to `pinger`, noise from `seed`.
    pub fn new(config: &AcousticsConfig, pinger: PingerSpec, seed: u64) -> Self {
        Self {
            array: HydrophoneArray::new(config, seed),
            pinger,
            next: 0,
        }
    }

    /// The pinger.
    pub fn pinger(&self) -> &PingerSpec {
        &self.pinger
    }

    /// The next ping's window if it is complete at `time_s`, the vessel moving as `truth`
    /// with the waves' roll and pitch from `waves`.
    pub fn due(
        &mut self,
        time_s: f64,
        truth: &super::sensors::TrueMotion,
        waves: &super::waves::WaveMotion,
    ) -> Option<PingWindow> {
        let emission = self.pinger.emission_s(self.next);
        let here = Vector3::new(truth.eta[0], truth.eta[1], truth.eta[2]);
        let travel = (here - self.pinger.position_ned()).norm() / self.pinger.sound_speed_mps;
        if time_s < emission + travel + WINDOW_S {
            return None;
        }
        self.next += 1;
        let yaw_rate = truth.omega_radps.z;
        let pose_at = |at: f64| {
            let w = waves.at(at);
            let p = here + truth.velocity_ned_mps * (at - time_s);
            (
                p,
                [w.roll.0, w.pitch.0, truth.eta[5] + yaw_rate * (at - time_s)],
            )
        };
        Some(self.array.record(&self.pinger, emission, pose_at, false))
    }
}

/// One SNR's row of the bearing-error curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveRow {
    /// The in-band SNR at the array, dB (set by the pinger's amplitude).
    pub snr_db: f64,
    /// Windows in which a ping was detected, of `trials`.
    pub detected: usize,
    /// Pings that gave a fix (cycles resolved).
    pub fixed: usize,
    /// RMS bearing error of the fixes, degrees.
    pub bearing_rms_deg: f64,
    /// RMS elevation error of the fixes, degrees.
    pub elevation_rms_deg: f64,
    /// Fixes more than 2° off in bearing (a wrong fix, where none is the right answer).
    pub wrong: usize,
    /// Trials.
    pub trials: usize,
}

/// Bearing error against SNR: a pinger 50 m off at 3 m depth, the vessel still with a level
/// array at a random heading (the truth pose given to the processing: this is the acoustics
/// alone), surface reflection on; the SNR is set by the pinger's amplitude against the fixed
/// noise, measured in the fine band as [`crate::acoustics::signal::PingDetector::in_band_snr_db`].
pub fn bearing_error_curve(
    config: &AcousticsConfig,
    snrs_db: &[f64],
    trials: usize,
    seed: u64,
) -> Vec<CurveRow> {
    use crate::acoustics::geometry::{self, ArrayPose};
    use crate::acoustics::signal::PingDetector;
    let mut detector = PingDetector::new(config);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = PingerSpec::default();
    let range = 50.0;
    snrs_db
        .iter()
        .map(|&snr| {
            // The direct path's amplitude at 50 m that gives this SNR.
            let noise = base.noise_rms;
            let at_range =
                2.0 * noise * (10f64.powf(snr / 10.0) / detector.band_len() as f64).sqrt();
            let amplitude_at_1m =
                at_range * range * 10f64.powf(base.absorption_db_per_m * range / 20.0);
            let (mut detected, mut fixed, mut wrong) = (0, 0, 0);
            let (mut b2, mut e2) = (0.0, 0.0);
            for t in 0..trials {
                let bearing: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let yaw: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let pinger = PingerSpec {
                    north_m: range * bearing.cos(),
                    east_m: range * bearing.sin(),
                    amplitude_at_1m,
                    first_ping_s: 0.0,
                    ..base.clone()
                };
                let pose_at = |_t: f64| (Vector3::zeros(), [0.0, 0.0, yaw]);
                let mut array = HydrophoneArray::new(config, seed ^ (t as u64) << 8);
                let window = array.record(&pinger, 0.0, pose_at, false);
                let Ok(obs) = detector.observe(&window) else {
                    continue;
                };
                detected += 1;
                let Ok(resolved) = geometry::resolve(&obs, config, None) else {
                    continue;
                };
                fixed += 1;
                let pose = ArrayPose {
                    position_ned_m: Vector3::zeros(),
                    rpy_rad: [0.0, 0.0, yaw],
                    position_cov: nalgebra::Matrix3::zeros(),
                    rpy_std_rad: [0.0; 3],
                };
                let fix = geometry::fix(&obs, &resolved, &pose, config);
                let h0 = fix.origin_ned_m;
                let s = pinger.position_ned();
                let true_bearing = (s.y - h0.y).atan2(s.x - h0.x);
                let true_elevation = ((s.z - h0.z) / (s - h0).norm()).asin();
                let eb = crate::kinematics::wrap_angle(fix.bearing_rad - true_bearing);
                let ee = fix.elevation_rad - true_elevation;
                if eb.abs() > 2f64.to_radians() {
                    wrong += 1;
                }
                b2 += eb * eb;
                e2 += ee * ee;
            }
            let n = fixed.max(1) as f64;
            CurveRow {
                snr_db: snr,
                detected,
                fixed,
                bearing_rms_deg: (b2 / n).sqrt().to_degrees(),
                elevation_rms_deg: (e2 / n).sqrt().to_degrees(),
                wrong,
                trials,
            }
        })
        .collect()
}

/// The curve as the Markdown table committed in `docs/acoustics.md`.
pub fn curve_table(rows: &[CurveRow]) -> String {
    let mut out = String::from(
        "| in-band SNR (dB) | detected | fixed | bearing RMS (°) | elevation RMS (°) | wrong fixes |\n\
         |---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let rms = |v: f64| {
            if r.fixed > 0 {
                format!("{v:.3}")
            } else {
                "—".into()
            }
        };
        out.push_str(&format!(
            "| {:.0} | {}/{} | {}/{} | {} | {} | {} |\n",
            r.snr_db,
            r.detected,
            r.trials,
            r.fixed,
            r.trials,
            rms(r.bearing_rms_deg),
            rms(r.elevation_rms_deg),
            r.wrong
        ));
    }
    out
}
