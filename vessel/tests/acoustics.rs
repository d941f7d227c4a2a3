//! Hydroacoustic localisation (§2.9): delays from synthetic pings, eq. 49 against geometry,
//! the fused estimate from simulated pings, and no fix (rather than a wrong one) in noise.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use vessel::acoustics::geometry::{
    self, ArrayPose, baselines, cosine_rule_cos, disa_range, resolve,
};
use vessel::acoustics::locator::PingerLocator;
use vessel::acoustics::signal::{NoPing, PingDetector, PingWindow};
use vessel::acoustics::{AcousticsConfig, HYDROPHONES};
use vessel::sim::acoustics::{HydrophoneArray, PingerSpec, TruePose};

/// A tone pulse of `amplitude` reaching each hydrophone at `arrival_s[c]` after the window's
/// start, in white noise of `noise_rms`, through a 16-bit ADC; no multipath.
fn synthetic(
    config: &AcousticsConfig,
    arrival_s: [f64; 4],
    amplitude: f64,
    noise_rms: f64,
    rng: &mut ChaCha8Rng,
) -> PingWindow {
    let fs = config.sample_rate_hz;
    let n = (0.02 * fs) as usize;
    let omega = 2.0 * std::f64::consts::PI * config.frequency_hz;
    let ring = 3.0 / (std::f64::consts::PI * config.frequency_hz);
    let pulse = 0.004;
    let samples = std::array::from_fn(|c| {
        (0..n)
            .map(|i| {
                let tau = i as f64 / fs - arrival_s[c];
                let env = if tau <= 0.0 {
                    0.0
                } else if tau < pulse {
                    1.0 - (-tau / ring).exp()
                } else {
                    (1.0 - (-pulse / ring).exp()) * (-(tau - pulse) / ring).exp()
                };
                let noise: f64 = rng.sample(StandardNormal);
                let v = amplitude * env * (omega * tau).sin() + noise_rms * noise;
                v.round().clamp(-32768.0, 32767.0) as i16
            })
            .collect()
    });
    PingWindow {
        start_s: 0.0,
        samples,
    }
}

/// Far-field arrivals for direction `u` (body frame): t_c = t₀ − u·(h_c − h₀)/c.
fn arrivals_for(config: &AcousticsConfig, u: &Vector3<f64>, t0: f64) -> [f64; 4] {
    let h0 = Vector3::from(config.hydrophones_m[0]);
    std::array::from_fn(|c| {
        t0 - u.dot(&(Vector3::from(config.hydrophones_m[c]) - h0)) / config.sound_speed_mps
    })
}

fn random_direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    // Below the horizon, as a pinger is from a hull-mounted array.
    let bearing = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let elevation = rng.random_range(2f64.to_radians()..60f64.to_radians());
    Vector3::new(
        elevation.cos() * bearing.cos(),
        elevation.cos() * bearing.sin(),
        elevation.sin(),
    )
}

#[test]
fn delays_from_synthetic_pings_are_within_a_tenth_of_a_sample_at_30_db() {
    let config = AcousticsConfig::default();
    let mut detector = PingDetector::new(&config);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let sample = 1.0 / config.sample_rate_hz;
    let noise_rms = 30.0;
    // 30 dB in the fine band. (At 25 dB the envelope edges' sigma, 6-7 µs, is half a
    // half-cycle: about one baseline in a hundred then takes a wrong cycle with a margin no
    // test can see, which the SNR table in docs/acoustics.md shows.)
    let amplitude = 2.0 * noise_rms * (10f64.powf(3.0) / detector.band_len() as f64).sqrt();
    assert!((detector.in_band_snr_db(amplitude, noise_rms) - 30.0).abs() < 1e-9);
    let (mut worst, mut sum_sq, mut resolved_count) = (0.0f64, 0.0, 0);
    let trials = 100;
    for _ in 0..trials {
        let u = random_direction(&mut rng);
        let t0 = rng.random_range(0.004..0.008);
        let arrivals = arrivals_for(&config, &u, t0);
        let window = synthetic(&config, arrivals, amplitude, noise_rms, &mut rng);
        let obs = detector.observe(&window).expect("a 30 dB ping is found");
        assert!(
            (obs.snr_db - 30.0).abs() < 1.5,
            "measured SNR {}",
            obs.snr_db
        );
        // The ring-up (Q = 3) delays the half-height point by about 17 µs.
        assert!((obs.arrival_s - arrivals[0]).abs() < 40e-6);
        // A ping whose cycles are ambiguous gives no delays; none may give wrong ones.
        let Ok(resolved) = resolve(&obs, &config, None) else {
            continue;
        };
        resolved_count += 1;
        for c in 1..HYDROPHONES {
            let err = (resolved.delay_s[c - 1] - (arrivals[c] - arrivals[0])).abs();
            if resolved.open[c - 1] {
                // Its cycle left open: it claims only a period's sigma.
                assert!(resolved.cov[(c - 1, c - 1)].sqrt() >= 1.0 / config.frequency_hz);
                assert!(err < 1.5 / config.frequency_hz);
                continue;
            }
            worst = worst.max(err);
            sum_sq += err * err;
            // The reported sigma is honest (errors within 4 sigma).
            assert!(
                err < 4.0 * resolved.cov[(c - 1, c - 1)].sqrt(),
                "baseline {c}: error {err:e} s, sigma {:e} s, {resolved:?}",
                resolved.cov[(c - 1, c - 1)].sqrt()
            );
        }
    }
    let rms = (sum_sq / (3 * resolved_count) as f64).sqrt();
    assert!(
        resolved_count >= 70,
        "only {resolved_count} of {trials} resolved"
    );
    assert!(
        worst < 0.1 * sample,
        "worst delay error {:.3} samples",
        worst / sample
    );
    assert!(
        rms < 0.05 * sample,
        "RMS delay error {:.4} samples",
        rms / sample
    );
}

#[test]
fn noise_alone_and_a_ping_below_the_noise_give_no_fix() {
    let config = AcousticsConfig::default();
    let mut detector = PingDetector::new(&config);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..50 {
        let window = synthetic(&config, [0.005; 4], 0.0, 30.0, &mut rng);
        assert!(matches!(
            detector.observe(&window),
            Err(NoPing::BelowThreshold { .. })
        ));
    }
    // 0 dB in band: far below the 12 dB threshold.
    let amplitude = 2.0 * 30.0 / (detector.band_len() as f64).sqrt();
    for _ in 0..50 {
        let u = random_direction(&mut rng);
        let window = synthetic(
            &config,
            arrivals_for(&config, &u, 0.006),
            amplitude,
            30.0,
            &mut rng,
        );
        assert!(detector.observe(&window).is_err());
    }
    // A window cut through the ping is refused, not measured.
    let loud = 2000.0;
    let window = synthetic(&config, [0.018; 4], loud, 30.0, &mut rng);
    assert_eq!(detector.observe(&window), Err(NoPing::Truncated));
    // Channels of different lengths are a bad window.
    let mut window = synthetic(&config, [0.006; 4], loud, 30.0, &mut rng);
    window.samples[2].pop();
    assert!(matches!(
        detector.observe(&window),
        Err(NoPing::BadWindow(_))
    ));
}

#[test]
fn eq_49_recovers_the_range_from_exact_amplitudes() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let r1: f64 = rng.random_range(0.5..100.0);
        let delta: f64 = rng.random_range(0.05..1.5);
        let r2 = r1 + delta;
        for n in [1.0, 2.0] {
            // Intensity falls as R^-n (eq. 48).
            let ratio = (r1 / r2).powf(n);
            let r = disa_range(ratio, delta, n).expect("a range from falling amplitudes");
            assert!((r - r1).abs() < 1e-9 * r1.max(1.0), "n {n}: {r} vs {r1}");
        }
    }
    // Amplitudes that do not fall with range give no range.
    assert_eq!(disa_range(1.0, 0.5, 2.0), None);
    assert_eq!(disa_range(1.2, 0.5, 2.0), None);
    assert_eq!(disa_range(0.9, 0.0, 2.0), None);
    // The cosine rule: a 3-4-5 triangle.
    assert!((cosine_rule_cos(4.0, 5.0, 3.0) - 0.0).abs() < 1e-12);
    assert!((cosine_rule_cos(5.0, 4.0, 3.0) - 0.6).abs() < 1e-12);
}

#[test]
fn the_cosine_rule_places_a_near_pinger_exactly_from_exact_ranges() {
    let config = AcousticsConfig::default();
    let c = config.sound_speed_mps;
    let h: Vec<Vector3<f64>> = config
        .hydrophones_m
        .iter()
        .map(|p| Vector3::from(*p))
        .collect();
    let b = baselines(&config.hydrophones_m);
    let b_inv = b.try_inverse().expect("the array is not coplanar");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..100 {
        let s = random_direction(&mut rng) * rng.random_range(1.5..20.0) + h[0];
        let r0 = (s - h[0]).norm();
        let rhs = Vector3::from_fn(|k, _| {
            let d = b.row(k).norm();
            let rc = (s - h[k + 1]).norm();
            let tau = (rc - r0) / c;
            d * cosine_rule_cos(r0, r0 + c * tau, d)
        });
        let u = (b_inv * rhs).normalize();
        let found = h[0] + r0 * u;
        assert!((found - s).norm() < 1e-9, "{found} vs {s}");
    }
}

/// The vessel sailing east at 1.5 m/s past a pinger 50 m north.
fn passing(t: f64) -> TruePose {
    (
        Vector3::new(0.0, -6.0 + 1.5 * t, 0.0),
        [
            0.02 * (1.3 * t).sin(),
            0.01 * (0.9 * t).cos(),
            90f64.to_radians(),
        ],
    )
}

#[test]
fn five_pings_at_50_m_locate_the_pinger_within_2_m_over_20_seeds() {
    let config = AcousticsConfig::default();
    let pinger = PingerSpec {
        north_m: 50.0,
        east_m: 0.0,
        // Not the locator's prior mean (4 m): the depth must come from the pings.
        depth_m: 2.5,
        period_s: 2.0,
        first_ping_s: 0.0,
        ..PingerSpec::default()
    };
    let mut errors = Vec::new();
    for seed in 0..20u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut array = HydrophoneArray::new(&config, seed);
        let mut detector = PingDetector::new(&config);
        let mut locator = PingerLocator::new(&config);
        // The navigation filter's errors, slow as a filter's are: a heading bias and a
        // position bias for the run, and a little noise from ping to ping.
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        let heading_bias = 0.3f64.to_radians() * normal();
        let position_bias = Vector3::new(0.3 * normal(), 0.3 * normal(), 0.0);
        for k in 0..5 {
            let emission = pinger.emission_s(k);
            let window = array.record(&pinger, emission, passing, false);
            let (p, rpy) = passing(emission);
            let pose = ArrayPose {
                position_ned_m: p
                    + position_bias
                    + Vector3::new(0.03 * normal(), 0.03 * normal(), 0.0),
                rpy_rad: [rpy[0], rpy[1], rpy[2] + heading_bias],
                position_cov: Matrix3::from_diagonal(&Vector3::new(0.09, 0.09, 0.01)),
                rpy_std_rad: [
                    0.2f64.to_radians(),
                    0.2f64.to_radians(),
                    0.3f64.to_radians(),
                ],
            };
            let obs = detector.observe(&window).expect("a ping at 50 m is heard");
            let prediction = locator.predict(&pose);
            let resolved =
                resolve(&obs, &config, prediction.as_ref().map(|(p, s)| (p, s))).expect("resolved");
            let fix = geometry::fix(&obs, &resolved, &pose, &config);
            let truth_bearing = (pinger.east_m - p.y).atan2(pinger.north_m - p.x);
            assert!(
                (fix.bearing_rad - truth_bearing).abs() < 2f64.to_radians(),
                "seed {seed} ping {k}: bearing {:.2}° vs {:.2}°",
                fix.bearing_rad.to_degrees(),
                truth_bearing.to_degrees()
            );
            locator.add(&fix, &resolved, &pose).ok();
        }
        let e = locator.estimate().expect("an estimate after five pings");
        let err = (e.position_ned_m.xy() - pinger.position_ned().xy()).norm();
        errors.push(err);
        eprintln!(
            "seed {seed}: error {err:.2} m, estimate {:.2} {:.2} {:.2}, sigma {:.2} m",
            e.position_ned_m.x,
            e.position_ned_m.y,
            e.position_ned_m.z,
            (e.covariance[(0, 0)] + e.covariance[(1, 1)]).sqrt()
        );
    }
    let worst = errors.iter().copied().fold(0.0, f64::max);
    assert!(worst < 2.0, "errors {errors:?}");
}

/// The committed table of bearing error against SNR (regenerate with UPDATE_CURVES=1).
const CURVE_FILE: &str = "tests/data/bearing_vs_snr.md";

#[test]
fn bearing_error_against_snr_matches_the_committed_table() {
    let config = AcousticsConfig::default();
    let snrs = [6.0, 10.0, 14.0, 18.0, 20.0, 22.0, 25.0, 30.0, 35.0, 40.0];
    let rows = vessel::sim::acoustics::bearing_error_curve(&config, &snrs, 40, 1);
    let table = vessel::sim::acoustics::curve_table(&rows);
    if std::env::var_os("UPDATE_CURVES").is_some() {
        std::fs::write(CURVE_FILE, &table).expect("writing the curve");
    }
    for r in &rows {
        // Below the SNR at which the envelope can pick the cycle: no fix at all.
        if r.snr_db < config.min_fix_snr_db {
            assert_eq!(r.fixed, 0, "{r:?}");
        }
        // The surface reflection bends the edges: a few fixes take a wrong cycle (2.5°), the
        // locator's Huber weights and gate bound what they do. Not more than one in ten.
        assert!(r.wrong * 10 <= r.fixed, "{r:?}");
        if r.snr_db >= 25.0 {
            assert!(r.fixed * 4 >= r.trials, "{r:?}");
        }
    }
    let committed = std::fs::read_to_string(CURVE_FILE).unwrap_or_default();
    assert_eq!(
        committed, table,
        "{CURVE_FILE} is stale: rerun with UPDATE_CURVES=1"
    );
}

#[test]
fn the_vessel_finds_the_pinger_and_stops_within_1_m_of_it() {
    // `vessel score --task acoustic --seed 6`: the whole stack on its own estimate, the
    // pinger heard through the simulated hydrophones.
    finds_the_pinger(6);
}

#[test]
fn a_shallow_pinger_under_a_strong_surface_reflection_is_found() {
    // Seed 5: 2.1 m deep at 45 m, the reflection nearly as strong as the direct path. With
    // the deep baseline's edges trusted to 3 µs the elevations came out steep and the vessel
    // stopped short of a near, shallow estimate.
    finds_the_pinger(5);
}

#[test]
fn a_near_fit_from_one_place_is_not_stopped_on() {
    // Seed 16: the pinger 52 m off astern to starboard, and every fix from the start wrong by
    // 5-27 degrees; the first pings' fit put it 1.5 m deep beside the array, and the vessel,
    // sent to where it already was, sat there for the whole run. It now first goes 10 m
    // along the ping's bearing to hear it from elsewhere.
    finds_the_pinger(16);
}

fn finds_the_pinger(seed: u64) {
    let report = vessel::score::run(
        vessel::score::Task::Acoustic,
        seed,
        vessel::sim::world::WorldSpec::default_world(),
        vessel::config::VesselSettings::default(),
    )
    .expect("the run");
    assert_eq!(report.navigation, "estimate");
    assert!(report.success, "{report:?}");
    let final_error = report.final_error_m.expect("a final error");
    assert!(final_error < 1.0, "{report:?}");
    assert!(
        report
            .time_to_1m_s
            .is_some_and(|t| t < vessel::score::ACOUSTIC_LIMIT_S)
    );
    let [pings, fixes, fused] = report.pings_fixes_fused.expect("counts");
    assert!(pings >= fixes && fixes >= fused && fused > 10, "{report:?}");
    assert!(
        report.pinger_estimate_error_m.is_some_and(|e| e < 0.5),
        "{report:?}"
    );
}
