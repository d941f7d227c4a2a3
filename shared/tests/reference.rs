//! Geodesy against pymap3d's output for the same points (`data/make_geodesy_reference.py`),
//! and the committed JSON Schemas against the ones generated from the Rust types.
//!
//! The paper gives b = 6356752.3142 m; pymap3d derives b from the WGS-84 flattening
//! 1/298.257223563 as 6356752.314245 m. The 45 µm difference shows up as up to ~50 µm in
//! positions, so positions are compared to 0.1 mm.

use shared::geodesy::{Ecef, Geodetic, LocalNed, ecef_to_geodetic, geodetic_to_ecef};

struct Row {
    geo: Geodetic,
    ecef: Ecef,
    ned: [f64; 3],
}

fn rows() -> Vec<Row> {
    let text = include_str!("data/geodesy_reference.csv");
    text.lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.parse().expect("number"))
                .collect();
            Row {
                geo: Geodetic::from_degrees(v[0], v[1], v[2]),
                ecef: Ecef {
                    x_m: v[3],
                    y_m: v[4],
                    z_m: v[5],
                },
                ned: [v[6], v[7], v[8]],
            }
        })
        .collect()
}

#[test]
fn geodetic_to_ecef_matches_pymap3d() {
    for r in rows() {
        let e = geodetic_to_ecef(r.geo);
        let err = ((e.x_m - r.ecef.x_m).powi(2)
            + (e.y_m - r.ecef.y_m).powi(2)
            + (e.z_m - r.ecef.z_m).powi(2))
        .sqrt();
        assert!(err < 1e-4, "{:?}: {err} m", r.geo);
    }
}

#[test]
fn ecef_to_geodetic_eq_33_to_39_matches_pymap3d() {
    for r in rows() {
        let g = ecef_to_geodetic(r.ecef);
        // 1e-10 rad is 0.6 mm on the ground.
        assert!(
            (g.lat_rad - r.geo.lat_rad).abs() < 1e-10,
            "lat at {:?}: {:?}",
            r.geo,
            g
        );
        let dlon = (g.lon_rad - r.geo.lon_rad).sin().abs();
        assert!(dlon < 1e-12, "lon at {:?}: {:?}", r.geo, g);
        assert!(
            (g.height_m - r.geo.height_m).abs() < 1e-3,
            "h at {:?}: {:?}",
            r.geo,
            g
        );
    }
}

#[test]
fn local_ned_matches_pymap3d() {
    let frame = LocalNed::new(Geodetic::from_degrees(21.3099, -157.8899, 0.0));
    for r in rows() {
        let n = frame.geodetic_to_ned(r.geo);
        let err = ((n.north_m - r.ned[0]).powi(2)
            + (n.east_m - r.ned[1]).powi(2)
            + (n.down_m - r.ned[2]).powi(2))
        .sqrt();
        assert!(err < 1e-4, "{:?}: {err} m", r.geo);
    }
}

#[test]
fn committed_json_schemas_are_current() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/schemas");
    let update = std::env::var_os("UPDATE_SCHEMAS").is_some();
    for (name, schema) in shared::schema::all() {
        let path = dir.join(format!("{name}.schema.json"));
        let text = serde_json::to_string_pretty(&schema).expect("schema serialises") + "\n";
        if update {
            std::fs::create_dir_all(&dir).expect("mkdir");
            std::fs::write(&path, &text).expect("write");
        } else {
            let committed = std::fs::read_to_string(&path).unwrap_or_else(|e| {
                panic!(
                    "{}: {e}; run UPDATE_SCHEMAS=1 cargo test -p shared",
                    path.display()
                )
            });
            assert_eq!(
                committed,
                text,
                "{} is stale: run UPDATE_SCHEMAS=1 cargo test -p shared",
                path.display()
            );
        }
    }
}
