//! The navigation filter on the simulator's honest sensors (IMU with bias and lever arm,
//! magnetometer, GPS with dropouts, bearings to the world's buoys; waves rolling and heaving
//! the hull): accuracy against
//! truth, graceful growth through a GPS outage, and consistency (NEES inside its χ² bounds
//! over 20 seeded runs).

use shared::messages::Command;
use shared::mission::{LocalWaypoint, MissionSpec, Waypoint};
use vessel::estimation::models::{NAV_STATES, NavState, STATE_ANGLES};
use vessel::kinematics::wrap_angle;
use vessel::sim::headless::HeadlessVessel;
use vessel::sim::world::WorldSpec;

/// A vessel on a 25 m square. It steers by truth, so that the filter's errors here are its
/// own; steering by the estimate is what `missions.rs` and `vessel score` exercise.
fn underway(seed: u64) -> HeadlessVessel {
    let c = vessel::config::VesselConfig {
        navigation: vessel::config::NavigationSource::Truth,
        ..Default::default()
    };
    let mut v = HeadlessVessel::new(
        WorldSpec::default_world(),
        vessel::estimation::sequence::breeze(),
        c.validate().expect("valid"),
        seed,
    )
    .expect("stack");
    v.command(&Command::Arm).expect("arms");
    let q = v.navigation().q;
    let square = [(25.0, 0.0), (25.0, 25.0), (0.0, 25.0), (0.0, 0.0)];
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: square
                .iter()
                .map(|&(n, e)| {
                    Waypoint::Local(LocalWaypoint {
                        north_m: q.x + n,
                        east_m: q.y + e,
                        yaw_rad: None,
                    })
                })
                .collect(),
        },
    })
    .expect("mission");
    v
}

fn error(v: &HeadlessVessel) -> (NavState, f64, f64) {
    let (x, _) = v.stack().navigator().estimate().expect("started");
    let truth = v.true_state();
    let mut e = x - truth;
    for i in STATE_ANGLES {
        e[i] = wrap_angle(e[i]);
    }
    (e, e[0].hypot(e[1]), e[5].abs())
}

fn nees(v: &HeadlessVessel) -> f64 {
    let (e, _, _) = error(v);
    let (_, p) = v.stack().navigator().estimate().expect("started");
    let chol = p.cholesky().expect("P is positive definite");
    e.dot(&chol.solve(&e))
}

/// 110 s of a 25 m square in a breeze after 10 s to converge.
#[test]
fn estimate_tracks_truth_with_gps() {
    for seed in 1..=3 {
        let mut v = underway(seed);
        v.run_for(10.0, |_| {});
        let (mut sum_p, mut sum_h, mut n) = (0.0, 0.0, 0u32);
        v.run_for(110.0, |v| {
            let (_, p, h) = error(v);
            sum_p += p * p;
            sum_h += h * h;
            n += 1;
        });
        let (rms_p, rms_h) = ((sum_p / n as f64).sqrt(), (sum_h / n as f64).sqrt());
        let stats = *v.stack().navigator().stats();
        eprintln!(
            "seed {seed}: position {rms_p:.3} m RMS, heading {:.3}° RMS, {stats:?}",
            rms_h.to_degrees()
        );
        assert!(rms_p < 0.5, "position {rms_p} m RMS");
        assert!(
            rms_h < 2f64.to_radians(),
            "heading {}° RMS",
            rms_h.to_degrees()
        );
        assert_eq!((stats.failures, stats.gps_resets), (0, 0));
        // Consistency of each sensor: mean NIS near its dimension (IMU 6, the rest 3); the
        // IMU's is lower because its R carries the lever arm's share of the angular
        // acceleration at its full σ, which the boat rarely reaches.
        assert!((2.0..5.0).contains(&stats.gps.nis_mean), "{:?}", stats.gps);
        assert!(
            (2.0..5.0).contains(&stats.magnetometer.nis_mean),
            "{:?}",
            stats.magnetometer
        );
        assert!(stats.imu.nis_mean < 9.0, "{:?}", stats.imu);
        // The gate buoys 30 m north are in the forward camera's view for much of the square.
        assert!(stats.landmark.updates > 100, "{:?}", stats.landmark);
        assert!(
            (2.0..5.0).contains(&stats.landmark.nis_mean),
            "{:?}",
            stats.landmark
        );
    }
}

/// Ten seconds without GPS: the error grows, stays inside the filter's own 3σ, and collapses
/// again when fixes return.
#[test]
fn a_ten_second_gps_outage_degrades_gracefully() {
    let mut v = underway(4);
    v.run_for(40.0, |_| {});
    let t0 = v.time_s();
    v.sensors_mut().gps_outage(t0, 10.0);
    let (mut worst, mut worst_sigma_ratio, mut sd_end) = (0.0f64, 0.0f64, 0.0);
    v.run_for(10.0, |v| {
        let (_, p, _) = error(v);
        let (_, cov) = v.stack().navigator().estimate().expect("running");
        let sd = (cov[(0, 0)] + cov[(1, 1)]).sqrt();
        worst = worst.max(p);
        worst_sigma_ratio = worst_sigma_ratio.max(p / sd);
        sd_end = sd;
    });
    let (_, p_out, _) = error(&v);
    v.run_for(5.0, |_| {});
    let (_, p_back, _) = error(&v);
    eprintln!(
        "outage: worst {worst:.2} m, end {p_out:.2} m (σ {sd_end:.2} m), worst error/σ {worst_sigma_ratio:.2}; 5 s after: {p_back:.3} m"
    );
    assert!(worst < 5.0, "{worst} m");
    assert!(
        worst_sigma_ratio < 3.0,
        "error beyond 3σ: {worst_sigma_ratio}"
    );
    assert!(sd_end > 0.3, "the covariance grew: σ = {sd_end}");
    assert!(p_back < 0.5, "{p_back} m after GPS returned");
}

/// Average NEES over 20 seeded runs, at each second from 20 s to 60 s: the run-average
/// times 20 is χ²(20·n) when the filter is consistent (n = 18 states). The
/// per-state normalised errors are printed to show which states are over- or under-confident.
#[test]
fn nees_over_twenty_runs() {
    let runs = 20;
    let times = 40;
    let mut sums = vec![0.0; times];
    let mut per_state = [0.0; NAV_STATES];
    for seed in 0..runs {
        let mut v = underway(100 + seed);
        v.run_for(20.0, |_| {});
        for s in sums.iter_mut() {
            v.run_for(1.0, |_| {});
            *s += nees(&v);
            let (e, _, _) = error(&v);
            let (_, p) = v.stack().navigator().estimate().expect("started");
            for (i, ps) in per_state.iter_mut().enumerate() {
                *ps += e[i] * e[i] / p[(i, i)] / (runs as usize * times) as f64;
            }
        }
    }
    eprintln!("per-state normalised error² (1 when consistent): {per_state:.2?}");
    let averages: Vec<f64> = sums.iter().map(|s| s / runs as f64).collect();
    // χ²(k) quantiles by Wilson and Hilferty's approximation (good to 0.1 % at k in the
    // hundreds): k (1 − 2/(9k) ± 1.96 √(2/(9k)))³.
    let k = (runs as usize * NAV_STATES) as f64;
    let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
    let (lo, hi) = (q(-1.96) / runs as f64, q(1.96) / runs as f64);
    let inside = averages.iter().filter(|a| (lo..=hi).contains(*a)).count();
    let mean = averages.iter().sum::<f64>() / times as f64;
    eprintln!(
        "average NEES {mean:.2} (n = {NAV_STATES}); {inside}/{times} inside [{lo:.1}, {hi:.1}]: {averages:.1?}"
    );
    // The time average of the run averages inside the per-time bounds; no instant wildly
    // overconfident (the worst, ~25, is the first corner of the square, where every run
    // turns at once and the white-noise-acceleration model lags the turn).
    assert!(mean > lo && mean < hi, "mean NEES {mean}");
    let worst = averages.iter().copied().fold(0.0, f64::max);
    assert!(worst < 2.0 * hi, "NEES peaked at {worst}");
}
