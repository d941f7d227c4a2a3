//! Wave-driven roll, pitch and heave, laid over the planar hull motion kinematically: each is
//! a sum of three sinusoids about the dominant wave period with seeded phases, so the sensors
//! see a boat that rolls and heaves (and the 6-DOF kinematics of eq. 3-6 matter) while the
//! manoeuvring dynamics stay the 3-DOF model the controller was designed on. The hull's
//! response is not coupled back: a WAM-V's catamaran hulls ride the small chop of a sheltered
//! basin without much effect on surge, sway and yaw.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The sea state of a world (zero amplitudes: flat water).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct WaveConfig {
    /// Roll amplitude, degrees.
    pub roll_amplitude_deg: f64,
    /// Pitch amplitude, degrees.
    pub pitch_amplitude_deg: f64,
    /// Heave amplitude, m.
    pub heave_amplitude_m: f64,
    /// Dominant period, s.
    pub period_s: f64,
}

/// The relative periods and shares of amplitude of the three components.
const COMPONENTS: [(f64, f64); 3] = [(1.0, 0.6), (0.77, 0.25), (1.31, 0.15)];

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sinusoids {
    /// (amplitude, angular frequency rad/s, phase rad) per component.
    parts: [(f64, f64, f64); 3],
}

impl Sinusoids {
    fn new(amplitude: f64, period_s: f64, rng: &mut ChaCha8Rng) -> Self {
        let parts = COMPONENTS.map(|(rel_period, share)| {
            let omega = if period_s > 0.0 {
                2.0 * std::f64::consts::PI / (period_s * rel_period)
            } else {
                0.0
            };
            (
                amplitude * share,
                omega,
                rng.random_range(0.0..2.0 * std::f64::consts::PI),
            )
        });
        Self { parts }
    }

    /// (value, first derivative, second derivative) at `t`.
    fn at(&self, t: f64) -> (f64, f64, f64) {
        self.parts
            .iter()
            .fold((0.0, 0.0, 0.0), |(v, d, dd), &(a, w, p)| {
                let (s, c) = (w * t + p).sin_cos();
                (v + a * s, d + a * w * c, dd - a * w * w * s)
            })
    }
}

/// Roll, pitch and heave of one vessel over time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveMotion {
    roll: Sinusoids,
    pitch: Sinusoids,
    heave: Sinusoids,
}

/// The wave state at an instant: angles in rad, heave in m (positive down, as NED's D).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WaveState {
    /// (φ, φ̇, φ̈).
    pub roll: (f64, f64, f64),
    /// (θ, θ̇, θ̈).
    pub pitch: (f64, f64, f64),
    /// (z, ż, z̈), down positive.
    pub heave: (f64, f64, f64),
}

impl WaveMotion {
    /// The motion of one vessel, its phases drawn from `seed`.
    pub fn new(config: &WaveConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x3a7e_5eed);
        Self {
            roll: Sinusoids::new(
                config.roll_amplitude_deg.to_radians(),
                config.period_s,
                &mut rng,
            ),
            pitch: Sinusoids::new(
                config.pitch_amplitude_deg.to_radians(),
                config.period_s,
                &mut rng,
            ),
            heave: Sinusoids::new(config.heave_amplitude_m, config.period_s, &mut rng),
        }
    }

    /// The state at simulated time `t`.
    pub fn at(&self, t: f64) -> WaveState {
        WaveState {
            roll: self.roll.at(t),
            pitch: self.pitch.at(t),
            heave: self.heave.at(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_are_consistent_and_amplitude_is_bounded() {
        let m = WaveMotion::new(
            &WaveConfig {
                roll_amplitude_deg: 4.0,
                pitch_amplitude_deg: 2.0,
                heave_amplitude_m: 0.2,
                period_s: 4.0,
            },
            7,
        );
        let h = 1e-5;
        for i in 0..200 {
            let t = i as f64 * 0.37;
            let (a, b) = (m.at(t), m.at(t + h));
            assert!((b.roll.0 - a.roll.0 - h * a.roll.1).abs() < 1e-8);
            assert!((b.heave.1 - a.heave.1 - h * a.heave.2).abs() < 1e-8);
            assert!(a.roll.0.abs() <= 4f64.to_radians() + 1e-12);
            assert!(a.heave.0.abs() <= 0.2 + 1e-12);
        }
        let flat = WaveMotion::new(&WaveConfig::default(), 7).at(3.0);
        assert_eq!(flat, WaveState::default());
    }
}
