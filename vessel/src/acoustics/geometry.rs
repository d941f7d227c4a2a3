//! One ping's geometry: whole carrier cycles, the direction of the pinger, eq. 49's amplitude
//! ranges and the cosine rule that turns ranges and delays into a position.
//!
//! Frames: the array is in the body frame (x forward, y starboard, z down); directions and
//! positions are turned into NED with the attitude estimate. A delay τ_c is hydrophone c's
//! arrival behind hydrophone 0's; u is the unit vector from the array towards the pinger.
//!
//! - **Plane wave**: far from the pinger τ_c = −u·b_c / c with b_c = h_c − h₀, so
//!   u = −c B⁻¹ τ for the three baselines B (the array is not coplanar).
//! - **Whole cycles** ([`resolve`]): the phase delays are known modulo one period T; each
//!   candidate set of whole cycles is scored by its distance from the envelope-edge delays,
//!   how far −c B⁻¹ τ is from unit length, and (when the pinger is already located) its
//!   distance from the delays predicted from the estimate. The best must beat the next by
//!   [`RESOLVE_MARGIN`]; otherwise the ping is ambiguous and gives no fix.
//! - **DISA, eq. 49**: with intensity A ∝ R⁻ⁿ (eq. 48), two hydrophones at ranges R₁ < R₂ =
//!   R₁ + δ (δ = c τ from the delays) see ρ = (A₂/A₁)^{1/n} = R₁/R₂, so R₁ = δ ρ / (1 − ρ); the
//!   paper's form is n = 2 (spherical). Its sensitivity dR₁/dρ = δ / (1 − ρ)² grows as
//!   (R/δ)²: with the array's metre of baseline it ranges to a few metres within ten, and is
//!   no use at fifty (each estimate carries that variance, so the locator weighs it).
//! - **Cosine rule**: knowing R₀ and R_c = R₀ + c τ_c, the triangle (h₀, h_c, pinger) gives the
//!   angle at h₀ between b_c and the ray, cos α_c = (R₀² + d_c² − R_c²) / (2 R₀ d_c): three such
//!   angles fix u exactly, near field included, and the pinger is at h₀ + R₀ u.

use nalgebra::{Matrix3, Vector3};

use super::signal::PingObservation;
use super::{AcousticsConfig, HYDROPHONES};

/// The best set of whole cycles must score this much (a χ²-like sum) below the next best; a
/// baseline whose own cycle does not is left open (at most one may be).
pub const RESOLVE_MARGIN: f64 = 6.0;

/// How far from unit length a plane-wave direction may be, as a sigma: the wavefront's
/// curvature near the pinger, the sound speed, and above all the surface reflection, which
/// biases the deep hydrophone's delay (a tight constraint there made the resolver trade a
/// cycle on a good horizontal baseline for the deep one's bias, turning the bearing 2.5°).
pub const UNIT_NORM_STD: f64 = 0.2;

/// The envelope edges' error no ping is better than: the surface reflection arrives within
/// tens of µs at range and bends the edges, s.
pub const EDGE_FLOOR_S: f64 = 3e-6;

/// The same floor on a baseline between hydrophones at different depths, s. The reflection
/// arrives 2 h sin θ / c after the direct path at a hydrophone h deep (θ the pinger's
/// depression seen from the surface), so the two ends of the array's 0.5 m vertical offset
/// hear it 20-110 µs apart at the acoustic task's 30-60 m and 2-5 m, and their edges bend
/// differently; a level baseline's ends bend alike. At 3 µs the edges outvoted the phase and
/// the geometry on the deep hydrophone's cycle when they were wrong by one: seed 5 of
/// `vessel score --task acoustic` never settled (the elevations biased steep by 5-20°) and
/// seeds 3, 7 and 9 took 160-230 s. Over floors of 3-15 µs on seeds 1-10, 6.5-12 µs all
/// succeed; on the held-out seeds 11-20 8 µs succeeds where 3 µs does (9 of 10) and takes
/// 89 s on the mean against 124, before the find-pinger behaviour probed near fits
/// (docs/scores.md).
pub const EDGE_FLOOR_ACROSS_DEPTH_S: f64 = 8e-6;

/// The three baselines h_c − h₀ as rows.
pub fn baselines(h: &[[f64; 3]; HYDROPHONES]) -> Matrix3<f64> {
    let h0 = Vector3::from(h[0]);
    Matrix3::from_rows(&[
        (Vector3::from(h[1]) - h0).transpose(),
        (Vector3::from(h[2]) - h0).transpose(),
        (Vector3::from(h[3]) - h0).transpose(),
    ])
}

/// The vessel's pose when a ping arrived, from the navigation filter, with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArrayPose {
    /// The body origin in NED, m.
    pub position_ned_m: Vector3<f64>,
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
    /// The position's covariance, m².
    pub position_cov: Matrix3<f64>,
    /// Sigmas of roll, pitch and yaw, rad.
    pub rpy_std_rad: [f64; 3],
}

impl ArrayPose {
    /// Body to NED.
    pub fn rotation(&self) -> Matrix3<f64> {
        rotation(self.rpy_rad)
    }

    /// The hydrophones in NED.
    pub fn hydrophones_ned(&self, body: &[[f64; 3]; HYDROPHONES]) -> [Vector3<f64>; HYDROPHONES] {
        let r = self.rotation();
        body.map(|h| self.position_ned_m + r * Vector3::from(h))
    }
}

/// Body to NED for roll, pitch, yaw (ZYX).
pub fn rotation([roll, pitch, yaw]: [f64; 3]) -> Matrix3<f64> {
    *nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).matrix()
}

/// Delays with their whole cycles found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolvedDelays {
    /// t_c − t₀ for c = 1, 2, 3, s.
    pub delay_s: Vector3<f64>,
    /// Their covariance (hydrophone 0's noise is common to all three), s².
    pub cov: Matrix3<f64>,
    /// The whole cycles added to the phase delays.
    pub cycles: [i64; 3],
    /// Baselines whose cycle was left open (their variance holds a whole period²).
    pub open: [bool; 3],
    /// How much better the chosen cycles scored than the next best that changes a resolved
    /// baseline.
    pub margin: f64,
}

/// Why a ping's cycles could not be told.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Unresolved {
    /// Two sets of whole cycles explain the ping about as well.
    #[error("ambiguous whole cycles (the best beat the next by only {margin:.1})")]
    Ambiguous {
        /// The best's lead.
        margin: f64,
    },
    /// Too weak for the envelope's edges to pick the cycle.
    #[error("ping at {snr_db:.1} dB is too weak to resolve")]
    Weak {
        /// Its SNR.
        snr_db: f64,
    },
    /// No set of cycles gives delays the array's size allows.
    #[error("no physically possible delays")]
    Unphysical,
}

/// Picks the whole carrier cycles of `obs`'s phase delays (see the module's notes), using the
/// delays predicted from an earlier estimate when there is one.
pub fn resolve(
    obs: &PingObservation,
    config: &AcousticsConfig,
    prediction: Option<(&Vector3<f64>, &Matrix3<f64>)>,
) -> Result<ResolvedDelays, Unresolved> {
    let period = 1.0 / config.frequency_hz;
    let b = baselines(&config.hydrophones_m);
    let b_inv = b.try_inverse().ok_or(Unresolved::Unphysical)?;
    let c = config.sound_speed_mps;
    let limit: [f64; 3] =
        std::array::from_fn(|k| b.row(k).norm() / c * 1.02 + 3.0 * obs.phase_std_s[k]);
    let centre: [i64; 3] = std::array::from_fn(|k| {
        ((obs.edge_delay_s[k] - obs.phase_delay_s[k]) / period).round() as i64
    });
    let spread: [i64; 3] =
        std::array::from_fn(|k| ((3.0 * obs.edge_std_s[k] / period).ceil() as i64).clamp(1, 3));
    // Baselines between hydrophones at different depths: the surface reflection bends their
    // two ends' edges differently.
    let across_depth: [bool; 3] = std::array::from_fn(|m| b[(m, 2)].abs() > 0.1 * b.row(m).norm());
    if obs.snr_db < config.min_fix_snr_db {
        return Err(Unresolved::Weak { snr_db: obs.snr_db });
    }
    let measured = delay_covariance(&obs.phase_std_s);
    let predicted = prediction.and_then(|(p, s)| (s + measured).try_inverse().map(|inv| (*p, inv)));
    let mut scored: Vec<(f64, [i64; 3])> = Vec::new();
    for i in -spread[0]..=spread[0] {
        for j in -spread[1]..=spread[1] {
            for k in -spread[2]..=spread[2] {
                let cycles = [centre[0] + i, centre[1] + j, centre[2] + k];
                let tau = Vector3::from_fn(|m, _| obs.phase_delay_s[m] + cycles[m] as f64 * period);
                if (0..3).any(|m| tau[m].abs() > limit[m]) {
                    continue;
                }
                let mut score = 0.0;
                for m in 0..3 {
                    let floor = if across_depth[m] {
                        EDGE_FLOOR_ACROSS_DEPTH_S
                    } else {
                        EDGE_FLOOR_S
                    };
                    let std = obs.edge_std_s[m].hypot(floor);
                    score += ((tau[m] - obs.edge_delay_s[m]) / std).powi(2);
                }
                let u = -c * (b_inv * tau);
                score += ((u.norm() - 1.0) / UNIT_NORM_STD).powi(2);
                if let Some((p, inv)) = &predicted {
                    let e = tau - p;
                    score += e.dot(&(inv * e));
                }
                scored.push((score, cycles));
            }
        }
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (best, cycles) = *scored.first().ok_or(Unresolved::Unphysical)?;
    // Per baseline: how much worse the best alternative that changes only its cycle is. A
    // baseline below the margin keeps its phase but not its cycle: its variance takes a whole
    // period², so the locator leans on it as little as it deserves. (The deep hydrophone's
    // cycle is the one the surface reflection most often leaves open at range: near the
    // horizontal, unit length cannot tell its cycles apart.)
    let alone: [f64; 3] = std::array::from_fn(|m| {
        scored
            .iter()
            .filter(|(_, c)| c[m] != cycles[m] && (0..3).all(|k| k == m || c[k] == cycles[k]))
            .map(|(score, _)| score - best)
            .fold(f64::INFINITY, f64::min)
    });
    // Only a baseline between hydrophones at different depths may stay open: the reflection
    // bends both ends' edges alike on a level one, so doubt there is a real ambiguity.
    let open: Vec<usize> = (0..3)
        .filter(|&m| alone[m] < RESOLVE_MARGIN && across_depth[m])
        .collect();
    // Every alternative that changes a baseline taken as resolved must lose by the margin.
    let margin = scored[1..]
        .iter()
        .filter(|(_, c)| (0..3).any(|m| c[m] != cycles[m] && !open.contains(&m)))
        .map(|(score, _)| score - best)
        .fold(f64::INFINITY, f64::min);
    if open.len() > 1 || margin < RESOLVE_MARGIN {
        return Err(Unresolved::Ambiguous {
            margin: margin.min(alone.iter().copied().fold(f64::INFINITY, f64::min)),
        });
    }
    let delay_s = Vector3::from_fn(|m, _| obs.phase_delay_s[m] + cycles[m] as f64 * period);
    let mut cov = measured;
    for &m in &open {
        cov[(m, m)] += period * period;
    }
    Ok(ResolvedDelays {
        delay_s,
        cov,
        cycles,
        open: std::array::from_fn(|m| open.contains(&m)),
        margin,
    })
}

/// The covariance of three delays against one reference channel from their sigmas: each
/// pair's variance splits evenly between its two channels, so the off-diagonal terms are the
/// reference's share, √(vᵢ vⱼ) / 2.
pub fn delay_covariance(std_s: &[f64; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| {
        if i == j {
            std_s[i] * std_s[i]
        } else {
            std_s[i] * std_s[j] / 2.0
        }
    })
}

/// Eq. 49 generalised to spreading exponent `n`: the range to the nearer hydrophone of a
/// pair whose intensities are in `strength_ratio` = A_far / A_near and whose ranges differ
/// by `delta_m` > 0. `None` when the amplitudes do not fall with range (ρ ∉ (0, 1)).
pub fn disa_range(strength_ratio: f64, delta_m: f64, n: f64) -> Option<f64> {
    let rho = strength_ratio.powf(1.0 / n);
    (rho > 0.0 && rho < 1.0 && delta_m > 0.0).then(|| delta_m * rho / (1.0 - rho))
}

/// The cosine rule: the angle's cosine at the vertex with sides `r_i` and `d` (the baseline)
/// opposite side `r_j`, clamped into [−1, 1].
pub fn cosine_rule_cos(r_i: f64, r_j: f64, d: f64) -> f64 {
    ((r_i * r_i + d * d - r_j * r_j) / (2.0 * r_i * d)).clamp(-1.0, 1.0)
}

/// One ping's fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingFix {
    /// When it reached hydrophone 0, s.
    pub time_s: f64,
    /// In-band SNR, dB.
    pub snr_db: f64,
    /// Hydrophone 0 in NED, m.
    pub origin_ned_m: Vector3<f64>,
    /// Unit vector towards the pinger, NED.
    pub direction_ned: Vector3<f64>,
    /// Bearing from north, clockwise, rad.
    pub bearing_rad: f64,
    /// Angle below the horizontal, rad.
    pub elevation_rad: f64,
    /// Sigmas of bearing and elevation (delays and attitude), rad.
    pub bearing_std_rad: f64,
    /// .
    pub elevation_std_rad: f64,
    /// Range from hydrophone 0 by eq. 49 and its sigma, when the amplitudes allow one, m.
    pub range_m: Option<(f64, f64)>,
    /// The pinger's position by the cosine rule and its covariance, when there is a range.
    pub position: Option<(Vector3<f64>, Matrix3<f64>)>,
}

/// Range from hydrophone 0 by eq. 49 over every pair whose path difference is long enough to
/// say something, fused by inverse variance; `None` unless it is known to within 30 %.
pub fn amplitude_range(
    obs: &PingObservation,
    delays: &ResolvedDelays,
    config: &AcousticsConfig,
) -> Option<(f64, f64)> {
    let c = config.sound_speed_mps;
    let tau = |k: usize| if k == 0 { 0.0 } else { delays.delay_s[k - 1] };
    let (mut info, mut weighted) = (0.0, 0.0);
    for i in 0..HYDROPHONES {
        for j in i + 1..HYDROPHONES {
            let (near, far) = if tau(i) <= tau(j) { (i, j) } else { (j, i) };
            let delta = c * (tau(far) - tau(near));
            if delta < 0.05 {
                continue;
            }
            let (an, af) = (obs.amplitude[near], obs.amplitude[far]);
            let Some(r_near) = disa_range((af / an).powi(2), delta, config.spreading_exponent)
            else {
                continue;
            };
            let rho = (af / an).powf(2.0 / config.spreading_exponent);
            let rel = (obs.amplitude_std[near] / an).hypot(obs.amplitude_std[far] / af);
            let rho_std = rho * 2.0 * rel / config.spreading_exponent;
            let std = delta / (1.0 - rho).powi(2) * rho_std;
            let r0 = r_near - c * tau(near);
            if r0 > 0.0 && std.is_finite() && std > 0.0 {
                info += 1.0 / (std * std);
                weighted += r0 / (std * std);
            }
        }
    }
    if info <= 0.0 {
        return None;
    }
    let (r, std) = (weighted / info, info.sqrt().recip());
    (r > 0.3 && std < 0.3 * r).then_some((r, std))
}

/// One ping's fix from its resolved delays at the vessel's `pose`.
pub fn fix(
    obs: &PingObservation,
    delays: &ResolvedDelays,
    pose: &ArrayPose,
    config: &AcousticsConfig,
) -> PingFix {
    let c = config.sound_speed_mps;
    let b = baselines(&config.hydrophones_m);
    let b_inv = b.try_inverse().unwrap_or_else(Matrix3::zeros);
    let rot = pose.rotation();
    let origin = pose.hydrophones_ned(&config.hydrophones_m)[0];
    // The direction in the body frame: the cosine rule when there is a range, else a plane
    // wave. The cosine rule's u has unit length only when the range agrees with the delays
    // (the wavefront's curvature): a range that does not is dropped.
    let cosine = |r0: f64| {
        let rhs = Vector3::from_fn(|k, _| {
            let d = b.row(k).norm();
            let rc = r0 + c * delays.delay_s[k];
            d * cosine_rule_cos(r0, rc, d)
        });
        b_inv * rhs
    };
    let range = amplitude_range(obs, delays, config)
        .filter(|&(r0, _)| (cosine(r0).norm() - 1.0).abs() < 0.1);
    let u_body = match range {
        Some((r0, _)) => cosine(r0),
        None => -c * (b_inv * delays.delay_s),
    };
    let u_body = u_body.try_normalize(1e-9).unwrap_or(Vector3::z());
    let u = rot * u_body;
    // Direction covariance: the delays through −c B⁻¹, then the attitude's error as a small
    // rotation δθ (δu = δθ × u), projected onto the plane normal to u.
    let j = rot * (-c * b_inv);
    let mut cov = j * delays.cov * j.transpose();
    let skew = u.cross_matrix();
    let att = Matrix3::from_diagonal(&Vector3::from(pose.rpy_std_rad.map(|s| s * s)));
    cov += skew * att * skew.transpose();
    let tangent = Matrix3::identity() - u * u.transpose();
    let cov = tangent * cov * tangent;
    let bearing = u.y.atan2(u.x);
    let elevation = u.z.clamp(-1.0, 1.0).asin();
    let e_b = Vector3::new(-bearing.sin(), bearing.cos(), 0.0);
    let e_e = Vector3::new(
        -elevation.sin() * bearing.cos(),
        -elevation.sin() * bearing.sin(),
        elevation.cos(),
    );
    let horizontal = u.xy().norm().max(1e-6);
    let position = range.map(|(r, std)| {
        (
            origin + r * u,
            r * r * cov + std * std * u * u.transpose() + pose.position_cov,
        )
    });
    PingFix {
        time_s: obs.arrival_s,
        snr_db: obs.snr_db,
        origin_ned_m: origin,
        direction_ned: u,
        bearing_rad: bearing,
        elevation_rad: elevation,
        bearing_std_rad: e_b.dot(&(cov * e_b)).max(0.0).sqrt() / horizontal,
        elevation_std_rad: e_e.dot(&(cov * e_e)).max(0.0).sqrt(),
        range_m: range,
        position,
    }
}
