//! From four channels of raw samples to one ping's time differences of arrival.
//!
//! 1. **Band-pass.** Each channel is mixed down by the pinger frequency f (x·e^{−j2πfn/fₛ})
//!    and averaged over a boxcar of [`AcousticsConfig::band_cycles`] carrier cycles: a
//!    band-pass about f of width ≈ f/cycles whose first null falls on the mixing product at
//!    2f. One prefix sum per channel, over blocks of [`AcousticsConfig::decimation`] samples
//!    (the boxcars are whole blocks long), gives both the fine band and the short edge band
//!    ([`AcousticsConfig::edge_cycles`]) in one pass. The
//!    baseband keeps one sample in [`AcousticsConfig::decimation`].
//! 2. **Detect.** The in-band power summed over the channels against its median (the noise
//!    floor: the ping fills a fifth of a window); the ping is the longest run above
//!    [`AcousticsConfig::detection_snr_db`], at least [`AcousticsConfig::min_pulse_s`] long and
//!    wholly inside the window. Nothing else is a ping: below the noise there is no fix.
//! 3. **Fine delay.** The pinger is a narrowband tone, so a delay τ shows as the phase ωτ of
//!    one channel's baseband against another's over the pulse's plateau: arg Σ z₀ z̄_c = ωτ
//!    (mod 2π). This is the matched filter for a tone in white noise; GCC-PHAT's whitening
//!    would only weight the out-of-band noise bins up. Its variance follows from the
//!    coherence γ (Carter): σ²_φ = (1 − γ²) / (2 N γ²) over N independent samples.
//! 4. **Whole cycles.** Hydrophones a metre apart are 25 wavelengths apart at 37.5 kHz, so the
//!    phase alone is ambiguous. The envelope's rising and falling edges in the short band
//!    (half-height crossings, interpolated) give each channel's arrival to a few µs, enough
//!    to pick the cycle; the choice itself is made jointly with the geometry
//!    ([`super::geometry::resolve`]).
//!
//! [`brute_force_delays`] is the textbook alternative, a time-domain cross-correlation of the
//! raw samples at every lag: the bench's baseline.

use nalgebra::Complex;

use super::{AcousticsConfig, HYDROPHONES};

/// The median of a sum of four unit-mean exponentials (Gamma(4, 1)): the summed power's
/// median over one channel's mean noise power.
const GAMMA4_MEDIAN: f64 = 3.672_060_748;

/// One recorded window of the four channels.
#[derive(Debug, Clone, PartialEq)]
pub struct PingWindow {
    /// When the first sample was taken (the vessel's clock), s.
    pub start_s: f64,
    /// ADC codes per hydrophone, all the same length.
    pub samples: [Vec<i16>; HYDROPHONES],
}

impl PingWindow {
    /// Samples per channel.
    pub fn len(&self) -> usize {
        self.samples[0].len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What one ping gave, before the geometry: delays are of hydrophone c = 1, 2, 3 behind
/// hydrophone 0 (t_c − t₀).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingObservation {
    /// When the ping's leading edge reached hydrophone 0, s.
    pub arrival_s: f64,
    /// In-band signal-to-noise ratio, averaged over the channels, dB.
    pub snr_db: f64,
    /// How long the ping stayed above the threshold, s.
    pub pulse_s: f64,
    /// The carrier-phase delays, wrapped into half a period either side of 0, s.
    pub phase_delay_s: [f64; 3],
    /// Their sigmas, s.
    pub phase_std_s: [f64; 3],
    /// The envelope-edge delays (whole cycles come from these), s.
    pub edge_delay_s: [f64; 3],
    /// Their sigma, s.
    pub edge_std_s: [f64; 3],
    /// The plateau's amplitude per hydrophone (baseband, ADC codes).
    pub amplitude: [f64; HYDROPHONES],
    /// Their sigmas.
    pub amplitude_std: [f64; HYDROPHONES],
    /// Coherence of each channel with hydrophone 0 over the plateau, 0-1.
    pub coherence: [f64; 3],
}

/// Why a window gave no ping; nothing is reported from it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoPing {
    /// The channels are not the same length, or too short to filter.
    #[error("window: {0}")]
    BadWindow(String),
    /// Nothing rose above the threshold for long enough.
    #[error(
        "no ping: the in-band power peaked {peak_db:.1} dB over the noise floor, for {longest_s:.4} s"
    )]
    BelowThreshold {
        /// The highest summed power over the floor, dB.
        peak_db: f64,
        /// The longest run above the threshold, s.
        longest_s: f64,
    },
    /// The ping ran into the window's start or end, so its edges are not both seen.
    #[error("the ping is cut by the window's edge")]
    Truncated,
    /// An edge could not be found on some channel.
    #[error("no clean envelope edge on hydrophone {0}")]
    NoEdge(usize),
}

/// The band-pass and detector, with their oscillator tables for one window length.
#[derive(Debug, Clone)]
pub struct PingDetector {
    config: AcousticsConfig,
    band_len: usize,
    edge_len: usize,
    /// The longest delay the array allows between two hydrophones, s.
    max_delay_s: f64,
    /// cos, −sin of the carrier at each sample of a window.
    oscillator: Vec<(f32, f32)>,
    /// Scratch: one channel's prefix sums.
    prefix: Vec<(f64, f64)>,
}

/// One channel's baseband: the fine band and the edge band on the same time base.
struct Baseband {
    fine: Vec<Complex<f64>>,
    edge: Vec<f64>,
}

impl PingDetector {
    /// A detector for `config` (already validated).
    pub fn new(config: &AcousticsConfig) -> Self {
        // Both boxcars are whole numbers of decimation blocks, centred on the same sample: the
        // band-pass then runs on block sums (a quarter of the prefix sums).
        let d = config.decimation;
        let per_cycle = config.sample_rate_hz / config.frequency_hz;
        let band_blocks = ((config.band_cycles * per_cycle / d as f64).round() as usize).max(2);
        let mut edge_blocks =
            ((config.edge_cycles * per_cycle / d as f64).round() as usize).clamp(1, band_blocks);
        if (band_blocks - edge_blocks) % 2 == 1 {
            edge_blocks = if edge_blocks > 1 {
                edge_blocks - 1
            } else {
                2.min(band_blocks)
            };
        }
        let (band_len, edge_len) = (band_blocks * d, edge_blocks * d);
        let max_baseline = super::geometry::baselines(&config.hydrophones_m)
            .row_iter()
            .map(|r| r.norm())
            .fold(0.0, f64::max);
        Self {
            config: config.clone(),
            band_len,
            edge_len,
            max_delay_s: max_baseline / config.sound_speed_mps,
            oscillator: Vec::new(),
            prefix: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AcousticsConfig {
        &self.config
    }

    /// The longest delay the array allows between hydrophone 0 and another, s.
    pub fn max_delay_s(&self) -> f64 {
        self.max_delay_s
    }

    /// The fine band-pass's length, samples.
    pub fn band_len(&self) -> usize {
        self.band_len
    }

    /// The in-band SNR (dB) of a tone of amplitude `amplitude` in white noise of `noise_rms`
    /// per sample, through this detector's fine band: (A/2)² / (σ²/L).
    pub fn in_band_snr_db(&self, amplitude: f64, noise_rms: f64) -> f64 {
        10.0 * ((amplitude * amplitude / 4.0) / (noise_rms * noise_rms / self.band_len as f64))
            .log10()
    }

    fn oscillator(&mut self, n: usize) -> &[(f32, f32)] {
        if self.oscillator.len() < n {
            let w =
                2.0 * std::f64::consts::PI * self.config.frequency_hz / self.config.sample_rate_hz;
            self.oscillator = (0..n)
                .map(|k| {
                    let (s, c) = (w * k as f64).sin_cos();
                    (c as f32, -s as f32)
                })
                .collect();
        }
        &self.oscillator[..n]
    }

    /// Mixes `x` down and filters it into both bands, one sample in `decimation`.
    fn baseband(&mut self, x: &[i16]) -> Baseband {
        let n = x.len();
        let d = self.config.decimation;
        let (band, edge) = (self.band_len / d, self.edge_len / d);
        self.oscillator(n);
        // Prefix sums of the mixed signal over whole blocks of `d` samples (f32 within a block,
        // where the codes are exact; f64 across), in a buffer kept from window to window.
        let blocks = n / d;
        let mut prefix = std::mem::take(&mut self.prefix);
        prefix.clear();
        prefix.reserve(blocks + 1);
        prefix.push((0.0, 0.0));
        let (mut re, mut im) = (0.0f64, 0.0f64);
        for (xs, os) in x
            .chunks_exact(d)
            .zip(self.oscillator[..blocks * d].chunks_exact(d))
        {
            let (mut bre, mut bim) = (0.0f32, 0.0f32);
            for (&v, &(c, s)) in xs.iter().zip(os) {
                let v = f32::from(v);
                bre += v * c;
                bim += v * s;
            }
            re += f64::from(bre);
            im += f64::from(bim);
            prefix.push((re, im));
        }
        let count = blocks + 1 - band;
        let offset = (band - edge) / 2;
        let (per_band, per_edge) = (1.0 / self.band_len as f64, 1.0 / self.edge_len as f64);
        let mut fine = Vec::with_capacity(count);
        let mut edges = Vec::with_capacity(count);
        for k in 0..count {
            let (r0, i0) = prefix[k];
            let (r1, i1) = prefix[k + band];
            fine.push(Complex::new((r1 - r0) * per_band, (i1 - i0) * per_band));
            let (r0, i0) = prefix[k + offset];
            let (r1, i1) = prefix[k + offset + edge];
            let (re, im) = (r1 - r0, i1 - i0);
            edges.push((re * re + im * im).sqrt() * per_edge);
        }
        self.prefix = prefix;
        Baseband { fine, edge: edges }
    }

    /// The time of baseband sample `k` (the centre of its boxcar) after the window's start, s.
    fn time_of(&self, k: f64) -> f64 {
        (k * self.config.decimation as f64 + (self.band_len as f64 - 1.0) / 2.0)
            / self.config.sample_rate_hz
    }

    /// Finds the ping in `window` and measures it.
    pub fn observe(&mut self, window: &PingWindow) -> Result<PingObservation, NoPing> {
        let n = window.len();
        if window.samples.iter().any(|s| s.len() != n) {
            return Err(NoPing::BadWindow("channels differ in length".into()));
        }
        if n < 8 * self.band_len {
            return Err(NoPing::BadWindow(format!(
                "{n} samples is too short for a {}-sample band-pass",
                self.band_len
            )));
        }
        let bands: Vec<Baseband> = window.samples.iter().map(|x| self.baseband(x)).collect();
        let count = bands[0].fine.len();
        let d = self.config.decimation as f64;
        let fs = self.config.sample_rate_hz;
        let power: Vec<f64> = (0..count)
            .map(|k| bands.iter().map(|b| b.fine[k].norm_sqr()).sum())
            .collect();
        // Neighbouring samples share most of their boxcar: every fourth is as good for a
        // median and a quarter of the work.
        let sparse: Vec<f64> = power.iter().step_by(4).copied().collect();
        // One channel's mean noise power; the threshold is over it.
        let noise = (median(&sparse) / GAMMA4_MEDIAN).max(f64::MIN_POSITIVE);
        let threshold = noise * 10f64.powf(self.config.detection_snr_db / 10.0);
        // The longest run above the threshold, bridging dips shorter than the filter.
        let bridge = (self.band_len as f64 / d).ceil() as usize;
        let mut best: Option<(usize, usize)> = None;
        let mut current: Option<(usize, usize)> = None;
        for (k, &p) in power.iter().enumerate() {
            if p > threshold {
                current = match current {
                    Some((s, e)) if k - e <= bridge => Some((s, k)),
                    _ => Some((k, k)),
                };
                if best.is_none_or(|(s, e)| e - s < current.map_or(0, |(s, e)| e - s)) {
                    best = current;
                }
            }
        }
        let longest = best.map_or(0.0, |(s, e)| (e - s) as f64 * d / fs);
        let Some((k0, k1)) = best.filter(|_| longest >= self.config.min_pulse_s) else {
            let peak = power.iter().copied().fold(0.0, f64::max);
            return Err(NoPing::BelowThreshold {
                peak_db: 10.0 * (peak / noise).log10(),
                longest_s: longest,
            });
        };
        let guard = 2 * bridge;
        if k0 < guard + 1 || k1 + guard + 1 >= count {
            return Err(NoPing::Truncated);
        }
        // The plateau: the fine boxcar wholly inside the pulse at every hydrophone (the
        // run starts with the first to hear it, and ends with the last).
        let max_lag = (self.max_delay_s * fs / d).ceil() as isize + 2;
        let lag = max_lag as usize;
        let (p0, p1) = (k0 + bridge + 1 + lag, k1.saturating_sub(bridge + 1 + lag));
        if p1 <= p0 + 2 {
            return Err(NoPing::BelowThreshold {
                peak_db: 10.0 * (threshold / noise).log10(),
                longest_s: longest,
            });
        }
        let plateau = p0..p1;
        let independent = ((p1 - p0) as f64 * d / self.band_len as f64).max(1.0);
        // Per-channel noise (outside the pulse and its filter skirts) and plateau amplitude.
        let mut amplitude = [0.0; HYDROPHONES];
        let mut amplitude_std = [0.0; HYDROPHONES];
        let mut snr_sum = 0.0;
        let mut edge_noise = [0.0; HYDROPHONES];
        let outside: Vec<usize> = (0..count)
            .step_by(4)
            .filter(|&k| k + guard < k0 || k > k1 + guard)
            .collect();
        for (c, b) in bands.iter().enumerate() {
            let fine_outside: Vec<f64> = outside.iter().map(|&k| b.fine[k].norm_sqr()).collect();
            let noise_c = median(&fine_outside) / std::f64::consts::LN_2;
            let edge_outside: Vec<f64> = outside.iter().map(|&k| b.edge[k] * b.edge[k]).collect();
            edge_noise[c] = median(&edge_outside) / std::f64::consts::LN_2;
            let mean_power =
                plateau.clone().map(|k| b.fine[k].norm_sqr()).sum::<f64>() / (p1 - p0) as f64;
            let signal = (mean_power - noise_c).max(noise_c * 1e-3);
            amplitude[c] = signal.sqrt();
            amplitude_std[c] =
                (noise_c / (2.0 * independent)).sqrt() + self.config.amplitude_floor * amplitude[c];
            snr_sum += 10.0 * (signal / noise_c.max(f64::MIN_POSITIVE)).log10();
        }
        // Edges: hydrophone 0's half-height crossings of the short band, found from inside
        // the pulse out, place a window on each edge; every other channel's edges are matched
        // to hydrophone 0's by least squares over the window (levels normalised), which uses
        // the whole ramp rather than one crossing.
        let level: Vec<f64> = bands
            .iter()
            .map(|b| median(&b.edge[plateau.clone()]).max(f64::MIN_POSITIVE))
            .collect();
        let e0 = &bands[0].edge;
        let rise0 = crossing(e0, p0, level[0] / 2.0, -1, guard + bridge + 2 * lag)
            .ok_or(NoPing::NoEdge(0))?;
        let fall0 = crossing(e0, p1, level[0] / 2.0, 1, guard + bridge + 2 * lag)
            .ok_or(NoPing::NoEdge(0))?;
        let half_width = 2 * self.edge_len.div_ceil(self.config.decimation) + 6;
        let mut edge_delay_samples = [[0.0; 2]; HYDROPHONES];
        let mut edge_var_samples = [[0.0; 2]; HYDROPHONES];
        for (side, at) in [rise0, fall0].into_iter().enumerate() {
            let centre = at.round() as isize;
            let lo = centre - half_width as isize;
            let hi = centre + half_width as isize;
            if lo - max_lag < 0 || (hi + max_lag) as usize >= count {
                return Err(NoPing::Truncated);
            }
            let window = lo as usize..=hi as usize;
            // Slope energy of hydrophone 0's normalised edge: the fit's information.
            let slope2: f64 = window
                .clone()
                .map(|k| ((e0[k + 1] - e0[k - 1]) / 2.0 / level[0]).powi(2))
                .sum();
            let reference: Vec<f64> = window.clone().map(|k| e0[k] / level[0]).collect();
            for c in 1..HYDROPHONES {
                let span = (lo - max_lag) as usize..=(hi + max_lag) as usize;
                let scaled: Vec<f64> = bands[c].edge[span].iter().map(|v| v / level[c]).collect();
                let cost = |shift: usize| -> f64 {
                    reference
                        .iter()
                        .zip(&scaled[shift..])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum()
                };
                let costs: Vec<f64> = (0..=2 * max_lag as usize).map(cost).collect();
                let (best, _) = costs
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap_or((0, &0.0));
                let frac = if best > 0 && best + 1 < costs.len() {
                    let (a, b, c) = (costs[best - 1], costs[best], costs[best + 1]);
                    let den = a - 2.0 * b + c;
                    if den > 0.0 {
                        (0.5 * (a - c) / den).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    }
                } else {
                    0.0
                };
                edge_delay_samples[c][side] = best as f64 - max_lag as f64 + frac;
                // Both channels' envelope noise, relative to their levels, over the slope.
                let noise = edge_noise[0] / 2.0 / (level[0] * level[0])
                    + edge_noise[c] / 2.0 / (level[c] * level[c]);
                // Neighbouring samples share most of their boxcar: the noise has only one
                // independent value per boxcar length.
                let correlated = self.edge_len as f64 / d;
                // Calibrated on simulated pings (the normalised errors' RMS is 1 at 20-30 dB
                // with the factor 2: the ring-up and the fit's own bias).
                edge_var_samples[c][side] =
                    2.0 * noise * correlated / slope2.max(f64::MIN_POSITIVE);
            }
        }
        let mut phase_delay_s = [0.0; 3];
        let mut phase_std_s = [0.0; 3];
        let mut edge_delay_s = [0.0; 3];
        let mut edge_std_s = [0.0; 3];
        let mut coherence = [0.0; 3];
        let omega = 2.0 * std::f64::consts::PI * self.config.frequency_hz;
        let e0: f64 = plateau.clone().map(|k| bands[0].fine[k].norm_sqr()).sum();
        for c in 1..HYDROPHONES {
            let mut r = Complex::new(0.0, 0.0);
            let mut ec = 0.0;
            for k in plateau.clone() {
                r += bands[0].fine[k] * bands[c].fine[k].conj();
                ec += bands[c].fine[k].norm_sqr();
            }
            let g = (r.norm() / (e0 * ec).sqrt()).clamp(1e-6, 1.0 - 1e-9);
            coherence[c - 1] = g;
            // Carter's variance with N counted in complex samples (I and Q both carry the
            // phase): calibrated on simulated pings, the normalised errors' RMS is then ≈ 1.
            let phase_var = (1.0 - g * g) / (8.0 * independent * g * g);
            phase_delay_s[c - 1] = r.arg() / omega;
            phase_std_s[c - 1] = (phase_var.sqrt() / omega).hypot(self.config.timing_floor_s);
            // Rise and fall, weighted by their information.
            let [vr, vf] = edge_var_samples[c];
            let [dr, df] = edge_delay_samples[c];
            let dk = (dr / vr + df / vf) / (1.0 / vr + 1.0 / vf);
            edge_delay_s[c - 1] = dk * d / fs;
            edge_std_s[c - 1] = (1.0 / (1.0 / vr + 1.0 / vf)).sqrt() * d / fs;
        }
        Ok(PingObservation {
            // A boxcar over a step is at half height when centred on it.
            arrival_s: window.start_s + self.time_of(rise0),
            snr_db: snr_sum / HYDROPHONES as f64,
            pulse_s: (fall0 - rise0) * d / fs,
            phase_delay_s,
            phase_std_s,
            edge_delay_s,
            edge_std_s,
            amplitude,
            amplitude_std,
            coherence,
        })
    }
}

/// Where `x` crosses `level`, walking from `from` in direction `step` (−1 back, +1 on) while
/// `x` stays at or above it, at most `limit` samples, interpolated between samples.
fn crossing(x: &[f64], from: usize, level: f64, step: isize, limit: usize) -> Option<f64> {
    let mut k = from as isize;
    for _ in 0..limit {
        let next = k + step;
        if next < 0 || next as usize >= x.len() {
            return None;
        }
        let (a, b) = (x[k as usize], x[next as usize]);
        if b < level && a >= level {
            let frac = (a - level) / (a - b);
            return Some(k as f64 + step as f64 * frac);
        }
        k = next;
    }
    None
}

/// The median (by selection; `values` is copied).
fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

/// The baseline: each channel's delay behind hydrophone 0 by a time-domain cross-correlation
/// of the raw samples over the whole window at every lag up to `max_lag` samples, the peak
/// refined by a parabola. No band-pass, no cycle resolution: it is what a first attempt
/// computes, and what the bench measures the detector against.
pub fn brute_force_delays(window: &PingWindow, max_lag: usize, sample_rate_hz: f64) -> [f64; 3] {
    let x0 = &window.samples[0];
    let n = x0.len();
    let mut out = [0.0; 3];
    for c in 1..HYDROPHONES {
        let xc = &window.samples[c];
        let lags = 2 * max_lag + 1;
        let mut r = vec![0.0f64; lags];
        for (i, slot) in r.iter_mut().enumerate() {
            let lag = i as isize - max_lag as isize;
            let mut s = 0i64;
            for (k, &a) in x0.iter().enumerate() {
                let j = k as isize + lag;
                if j >= 0 && (j as usize) < n {
                    s += i64::from(a) * i64::from(xc[j as usize]);
                }
            }
            *slot = s as f64;
        }
        let (mut best, mut at) = (f64::MIN, 0);
        for (i, &v) in r.iter().enumerate() {
            if v > best {
                best = v;
                at = i;
            }
        }
        let frac = if at > 0 && at + 1 < lags {
            let (a, b, c) = (r[at - 1], r[at], r[at + 1]);
            let den = a - 2.0 * b + c;
            if den.abs() > 0.0 {
                0.5 * (a - c) / den
            } else {
                0.0
            }
        } else {
            0.0
        };
        out[c - 1] = (at as f64 + frac - max_lag as f64) / sample_rate_hz;
    }
    out
}
