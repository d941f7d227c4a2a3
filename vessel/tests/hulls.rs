//! The planner's convex hulls against scipy's (Qhull): vessel/tests/data/hull_reference.json,
//! made by vessel/tests/data/make_hull_reference.py.

use nalgebra::Vector2;
use serde::Deserialize;
use vessel::guidance::clusters::convex_hull;

#[derive(Deserialize)]
struct Case {
    kind: String,
    points: Vec<[f64; 2]>,
    hull: Vec<[f64; 2]>,
}

/// The hull's vertices in order, starting from the lowest (x, then y).
fn from_lowest(hull: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let first = (0..hull.len())
        .min_by(|&a, &b| {
            hull[a]
                .x
                .total_cmp(&hull[b].x)
                .then(hull[a].y.total_cmp(&hull[b].y))
        })
        .expect("a non-empty hull");
    hull[first..]
        .iter()
        .chain(&hull[..first])
        .copied()
        .collect()
}

#[test]
fn convex_hulls_equal_scipys_on_random_point_sets() {
    let cases: Vec<Case> =
        serde_json::from_str(include_str!("data/hull_reference.json")).expect("reference data");
    assert!(cases.len() >= 70);
    let mut kinds = std::collections::BTreeMap::new();
    for (k, case) in cases.iter().enumerate() {
        let points: Vec<_> = case
            .points
            .iter()
            .map(|&[x, y]| Vector2::new(x, y))
            .collect();
        let want: Vec<_> = case.hull.iter().map(|&[x, y]| Vector2::new(x, y)).collect();
        let got = convex_hull(&points);
        assert_eq!(
            from_lowest(&got),
            from_lowest(&want),
            "case {k} ({}, {} points)",
            case.kind,
            points.len()
        );
        *kinds.entry(case.kind.as_str()).or_insert(0) += 1;
    }
    // Every kind of point set is there, the collinear-heavy lattice among them.
    assert_eq!(
        kinds.keys().copied().collect::<Vec<_>>(),
        ["circle", "gaussian", "lattice", "uniform"]
    );
}
