//! The tracking controller's discretisation, Riccati solution and gains against scipy
//! (`data/make_lqr_reference.py`: expm and solve_discrete_are, independent implementations).

use nalgebra::DMatrix;
use vessel::control::{TrackingConfig, TrackingController, discretise, lqr_gain, solve_dare};

fn matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("matrix");
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// The weights the reference script uses (Bryson's rule with 0.5 m, 5°, 0.3 m/s, 5°/s,
/// 150 N, 300 N m): a fixed case for the solver, independent of the shipped defaults.
fn reference_weights() -> TrackingConfig {
    TrackingConfig {
        position_weight: 1.0 / 0.25,
        heading_weight: 1.0 / 5f64.to_radians().powi(2),
        velocity_weight: 1.0 / 0.09,
        yaw_rate_weight: 1.0 / 5f64.to_radians().powi(2),
        force_weight: 1.0 / (150.0 * 150.0),
        moment_weight: 1.0 / (300.0 * 300.0),
    }
}

#[test]
fn wamv_lqr_matches_scipy() {
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("data/lqr_reference.json")).expect("json");
    let (phi_ref, gamma_ref, x_ref, k_ref) = (
        matrix(&reference["phi"]),
        matrix(&reference["gamma"]),
        matrix(&reference["x"]),
        matrix(&reference["k"]),
    );
    let hull = vessel::sim::hull::HullConfig::default();
    let c = TrackingController::new(&hull, &reference_weights(), 0.05).expect("designs");
    // Rebuild the same discretisation to compare each stage.
    let mut f = DMatrix::<f64>::zeros(6, 6);
    let mut g = DMatrix::<f64>::zeros(6, 3);
    for i in 0..3 {
        f[(i, i + 3)] = 1.0;
        f[(i + 3, i + 3)] = c.A[(i, i)];
        g[(i + 3, i)] = c.B[(i, i)];
    }
    let (phi, gamma) = discretise(&f, &g, 0.05);
    assert!((&phi - &phi_ref).norm() < 1e-12 * phi_ref.norm());
    assert!((&gamma - &gamma_ref).norm() < 1e-12 * gamma_ref.norm());
    let (q, r) = reference_weights().weight_matrices();
    let x = solve_dare(&phi, &gamma, &q, &r).expect("solves");
    assert!(
        (&x - &x_ref).norm() < 1e-8 * x_ref.norm(),
        "X differs from scipy by {}",
        (&x - &x_ref).norm() / x_ref.norm()
    );
    let k = lqr_gain(&phi, &gamma, &r, &x).expect("gain");
    assert!((&k - &k_ref).norm() < 1e-8 * k_ref.norm());
    for i in 0..3 {
        for j in 0..3 {
            assert!((c.K1[(i, j)] - k_ref[(i, j)]).abs() < 1e-8 * k_ref.norm());
            assert!((c.K2[(i, j)] - k_ref[(i, j + 3)]).abs() < 1e-8 * k_ref.norm());
        }
    }
}
