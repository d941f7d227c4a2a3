//! The SQP allocator of paper eq. 13-16 against an independent solution of eq. 13: scipy's
//! SLSQP on the full nonlinear problem (`data/make_allocation_reference.py`, 60 cases, a third
//! of them attainable without slack). Both are local methods started from the previous
//! solution; we require our result to be at least as good (cost within 0.1 % or lower) and,
//! where the reference is a clear optimum, the same point.

use vessel::allocation::{
    AllocationConfig, ThrustAllocator, ThrusterGeometry, configuration_matrix,
};

/// The default WAM-V at a 20 Hz control step, which must be the geometry the script used.
fn wamv() -> [ThrusterGeometry; 2] {
    let g = vessel::config::VesselConfig::default()
        .thrusters
        .map(|t| ThrusterGeometry::from_config(&t, 0.05));
    for (t, y) in g.iter().zip([-1.027, 1.027]) {
        let script = [
            -2.374,
            y,
            -100.0,
            250.0,
            std::f64::consts::FRAC_PI_4,
            0.6 * 0.05,
        ];
        let ours = [
            t.position_x_m,
            t.position_y_m,
            t.min_force_n,
            t.max_force_n,
            t.max_angle_rad,
            t.max_angle_step_rad,
        ];
        for (a, b) in ours.iter().zip(script) {
            assert!(
                (a - b).abs() < 1e-9,
                "defaults drifted from make_allocation_reference.py: {ours:?}"
            );
        }
    }
    g
}

fn cost(c: &AllocationConfig, f: [f64; 2], a: [f64; 2], a0: [f64; 2], s: [f64; 3]) -> f64 {
    c.thrust_weight * (f[0] * f[0] + f[1] * f[1])
        + c.steering_weight * ((a[0] - a0[0]).powi(2) + (a[1] - a0[1]).powi(2))
        + c.slack_weight * s.iter().map(|v| v * v).sum::<f64>()
}

#[test]
fn sqp_matches_an_independent_nlp_solution_of_eq_13() {
    let text = include_str!("data/allocation_reference.csv");
    // Eq. 13 from one step's start, as the script poses it: no search of the steering box.
    let config = AllocationConfig {
        max_iterations: 50,
        step_tolerance: 1e-10,
        steering_search: false,
        ..AllocationConfig::default()
    };
    let mut same_point = 0;
    let mut rows = 0;
    for line in text.lines().skip(1) {
        rows += 1;
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        let (tau, f0, a0) = ([v[0], v[1], v[2]], [v[3], v[4]], [v[5], v[6]]);
        let (f_ref, a_ref, s_ref, cost_ref) =
            ([v[7], v[8]], [v[9], v[10]], [v[11], v[12], v[13]], v[14]);

        let mut alloc = ThrustAllocator::new(wamv(), config).expect("builds");
        alloc.reset(f0, a0);
        let out = alloc.allocate(tau);
        assert!(out.solved, "{line}");
        let ours = cost(&config, out.forces_n, out.angles_rad, a0, out.slack);
        // The reference's own cost, recomputed, must agree with what the script wrote.
        let theirs = cost(&config, f_ref, a_ref, a0, s_ref);
        assert!(
            (theirs - cost_ref).abs() <= 1e-6 * cost_ref.max(1.0),
            "reference row inconsistent: {line}"
        );
        assert!(
            ours <= theirs * 1.001 + 1e-6,
            "worse than the reference: ours {ours}, theirs {theirs}\n{line}\n{out:?}"
        );
        // Our slack is the true residual of the nonlinear equality.
        let b = configuration_matrix(&wamv(), out.angles_rad);
        let produced = b * nalgebra::Vector2::from(out.forces_n);
        for r in 0..3 {
            assert!((tau[r] - produced[r] - out.slack[r]).abs() < 1e-9);
        }
        let df = (out.forces_n[0] - f_ref[0])
            .abs()
            .max((out.forces_n[1] - f_ref[1]).abs());
        let da = (out.angles_rad[0] - a_ref[0])
            .abs()
            .max((out.angles_rad[1] - a_ref[1]).abs());
        if df < 0.05 && da < 1e-4 {
            same_point += 1;
        }
    }
    assert_eq!(rows, 60);
    assert!(
        same_point >= 55,
        "only {same_point} of {rows} cases reached the reference's point"
    );
}
