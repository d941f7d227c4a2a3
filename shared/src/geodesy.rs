//! WGS-84 geodesy (paper §2.6.3, eq. 33-39): ECEF to geodetic in the paper's closed form
//! (Bowring's method, as given by Hofmann-Wellenhof et al. 2007), its exact inverse, and a
//! local NED frame {n} about an origin N, so that `r_B/O^e = R_n^e r_B/N^n + r_N/O^e` as in
//! eq. 40.
//!
//! Frames and units: ECEF {e} in metres; geodetic {g} as latitude φ and longitude λ in radians
//! (degrees only in [`GeodeticPosition`]) and height h above the ellipsoid in metres; NED in
//! metres.

use crate::messages::GeodeticPosition;

/// WGS-84 semi-major axis a, metres (paper §2.6.3).
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 semi-minor axis b, metres (paper §2.6.3).
pub const WGS84_B_M: f64 = 6_356_752.314_2;
/// First eccentricity squared, e² = (a² − b²)/a². The paper prints e = 0.08181919, which is
/// this value rounded; computing it from a and b keeps the ellipsoid self-consistent.
pub const WGS84_E2: f64 = (WGS84_A_M * WGS84_A_M - WGS84_B_M * WGS84_B_M) / (WGS84_A_M * WGS84_A_M);
/// Second eccentricity squared, (e')² = (a² − b²)/b² (eq. 36).
pub const WGS84_EP2: f64 =
    (WGS84_A_M * WGS84_A_M - WGS84_B_M * WGS84_B_M) / (WGS84_B_M * WGS84_B_M);

/// An Earth-centred, Earth-fixed position, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ecef {
    /// x^e, through the equator at the prime meridian.
    pub x_m: f64,
    /// y^e, through the equator at 90° east.
    pub y_m: f64,
    /// z^e, through the north pole.
    pub z_m: f64,
}

/// A geodetic position in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude φ.
    pub lat_rad: f64,
    /// Longitude λ in (-π, π].
    pub lon_rad: f64,
    /// Height h above the ellipsoid.
    pub height_m: f64,
}

/// A position in a local north-east-down frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ned {
    /// North.
    pub north_m: f64,
    /// East.
    pub east_m: f64,
    /// Down.
    pub down_m: f64,
}

impl Geodetic {
    /// From degrees.
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            height_m,
        }
    }
}

impl From<GeodeticPosition> for Geodetic {
    fn from(p: GeodeticPosition) -> Self {
        Self::from_degrees(p.lat_deg, p.lon_deg, p.height_m)
    }
}

impl From<Geodetic> for GeodeticPosition {
    fn from(g: Geodetic) -> Self {
        Self {
            lat_deg: g.lat_rad.to_degrees(),
            lon_deg: g.lon_rad.to_degrees(),
            height_m: g.height_m,
        }
    }
}

/// Prime-vertical radius of curvature N(φ), eq. 39.
pub fn prime_vertical_radius_m(lat_rad: f64) -> f64 {
    let (s, c) = lat_rad.sin_cos();
    WGS84_A_M * WGS84_A_M / (WGS84_A_M * WGS84_A_M * c * c + WGS84_B_M * WGS84_B_M * s * s).sqrt()
}

/// The map Φ_e^g of eq. 33-39: ECEF to geodetic, closed form.
///
/// Two guards go beyond the printed equations, where they divide by zero or cancel: eq. 34
/// for x^e < 0 takes the half angle from its equivalent form (p − x) / y (and π at y^e = 0),
/// and eq. 35 near the poles (cos φ → 0) uses the equivalent h = z / sin φ − N(1 − e²).
pub fn ecef_to_geodetic(r: Ecef) -> Geodetic {
    let (a, b) = (WGS84_A_M, WGS84_B_M);
    // eq. 38
    let p = r.x_m.hypot(r.y_m);
    // eq. 37, with atan2 so that p = 0 (the poles) is well defined.
    let theta = (r.z_m * a).atan2(p * b);
    let (sin_t, cos_t) = theta.sin_cos();
    // eq. 33
    let lat = (r.z_m + WGS84_EP2 * b * sin_t.powi(3)).atan2(p - WGS84_E2 * a * cos_t.powi(3));
    // eq. 34, λ = 2 atan(y / (x + p)). Towards λ = ±180° x + p cancels (at 4.6e-5 rad from
    // the antimeridian it loses 2e-12 rad), so for x < 0 the same half angle is taken from
    // its other form, tan(λ/2) = (p − x) / y, which does not cancel there.
    let lon = if r.x_m >= 0.0 {
        2.0 * (r.y_m / (r.x_m + p)).atan()
    } else if r.y_m != 0.0 {
        2.0 * ((p - r.x_m) / r.y_m).atan()
    } else {
        std::f64::consts::PI
    };
    // eq. 35 with N from eq. 39
    let n = prime_vertical_radius_m(lat);
    let (sin_lat, cos_lat) = lat.sin_cos();
    let height = if cos_lat.abs() > 1e-3 {
        p / cos_lat - n
    } else {
        r.z_m / sin_lat - n * (1.0 - WGS84_E2)
    };
    Geodetic {
        lat_rad: lat,
        lon_rad: lon,
        height_m: height,
    }
}

/// The inverse of [`ecef_to_geodetic`]: geodetic to ECEF (exact).
pub fn geodetic_to_ecef(g: Geodetic) -> Ecef {
    let n = prime_vertical_radius_m(g.lat_rad);
    let (sin_lat, cos_lat) = g.lat_rad.sin_cos();
    let (sin_lon, cos_lon) = g.lon_rad.sin_cos();
    Ecef {
        x_m: (n + g.height_m) * cos_lat * cos_lon,
        y_m: (n + g.height_m) * cos_lat * sin_lon,
        z_m: (n * (1.0 - WGS84_E2) + g.height_m) * sin_lat,
    }
}

/// A local NED frame {n} tangent to the ellipsoid at an origin N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalNed {
    origin: Geodetic,
    origin_ecef: Ecef,
    /// R_n^e: columns are the north, east and down unit vectors in ECEF.
    ecef_from_ned: [[f64; 3]; 3],
}

impl LocalNed {
    /// The frame about `origin`.
    pub fn new(origin: Geodetic) -> Self {
        let (sl, cl) = origin.lat_rad.sin_cos();
        let (so, co) = origin.lon_rad.sin_cos();
        let ecef_from_ned = [
            [-sl * co, -so, -cl * co],
            [-sl * so, co, -cl * so],
            [cl, 0.0, -sl],
        ];
        Self {
            origin,
            origin_ecef: geodetic_to_ecef(origin),
            ecef_from_ned,
        }
    }

    /// The origin N.
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// R_n^e as a row-major matrix.
    pub fn ecef_from_ned(&self) -> [[f64; 3]; 3] {
        self.ecef_from_ned
    }

    /// r^e = R_n^e r^n + r_N/O^e (the argument of Φ in eq. 40).
    pub fn ned_to_ecef(&self, p: Ned) -> Ecef {
        let r = &self.ecef_from_ned;
        let v = [p.north_m, p.east_m, p.down_m];
        let row = |i: usize| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2];
        Ecef {
            x_m: self.origin_ecef.x_m + row(0),
            y_m: self.origin_ecef.y_m + row(1),
            z_m: self.origin_ecef.z_m + row(2),
        }
    }

    /// r^n = (R_n^e)ᵀ (r^e − r_N/O^e).
    pub fn ecef_to_ned(&self, p: Ecef) -> Ned {
        let d = [
            p.x_m - self.origin_ecef.x_m,
            p.y_m - self.origin_ecef.y_m,
            p.z_m - self.origin_ecef.z_m,
        ];
        let r = &self.ecef_from_ned;
        let col = |j: usize| r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2];
        Ned {
            north_m: col(0),
            east_m: col(1),
            down_m: col(2),
        }
    }

    /// A local position as geodetic coordinates: Φ_e^g(R_n^e r^n + r_N/O^e), eq. 40 without noise.
    pub fn ned_to_geodetic(&self, p: Ned) -> Geodetic {
        ecef_to_geodetic(self.ned_to_ecef(p))
    }

    /// A geodetic position in this local frame.
    pub fn geodetic_to_ned(&self, g: Geodetic) -> Ned {
        self.ecef_to_ned(geodetic_to_ecef(g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    #[test]
    fn published_reference_points() {
        // The ellipsoid's own definition: the equator at the prime meridian and the pole.
        let e = geodetic_to_ecef(Geodetic::from_degrees(0.0, 0.0, 0.0));
        assert_abs_diff_eq!(e.x_m, WGS84_A_M, epsilon = 1e-9);
        let pole = ecef_to_geodetic(Ecef {
            x_m: 0.0,
            y_m: 0.0,
            z_m: WGS84_B_M + 100.0,
        });
        assert_abs_diff_eq!(pole.lat_rad.to_degrees(), 90.0, epsilon = 1e-12);
        assert_abs_diff_eq!(pole.height_m, 100.0, epsilon = 1e-6);
        // Antimeridian, where eq. 34 as printed divides 0 by 0.
        let anti = ecef_to_geodetic(Ecef {
            x_m: -WGS84_A_M,
            y_m: 0.0,
            z_m: 0.0,
        });
        assert_abs_diff_eq!(anti.lon_rad, std::f64::consts::PI, epsilon = 1e-15);
        assert_abs_diff_eq!(anti.height_m, 0.0, epsilon = 1e-6);
        // Eccentricity as printed in the paper.
        assert_abs_diff_eq!(WGS84_E2.sqrt(), 0.081_819_19, epsilon = 1e-8);
    }

    #[test]
    fn ned_axes_point_north_east_down() {
        let frame = LocalNed::new(Geodetic::from_degrees(21.31, -157.89, 0.0));
        // 100 m north: latitude grows, longitude does not.
        let n = frame.ned_to_geodetic(Ned {
            north_m: 100.0,
            ..Ned::default()
        });
        assert!(n.lat_rad > frame.origin().lat_rad);
        assert_abs_diff_eq!(n.lon_rad, frame.origin().lon_rad, epsilon = 1e-12);
        // 100 m east: longitude grows.
        let e = frame.ned_to_geodetic(Ned {
            east_m: 100.0,
            ..Ned::default()
        });
        assert!(e.lon_rad > frame.origin().lon_rad);
        // 10 m down: height falls by 10 m.
        let d = frame.ned_to_geodetic(Ned {
            down_m: 10.0,
            ..Ned::default()
        });
        assert_abs_diff_eq!(d.height_m, -10.0, epsilon = 1e-6);
    }

    #[test]
    fn longitude_round_trips_beside_the_antimeridian() {
        // Found by the property below: eq. 34 as printed lost 1.9e-12 rad here.
        for lon in [
            3.14154646204026,
            -3.14154646204026,
            std::f64::consts::PI,
            -3.1,
            3.0,
            1e-9,
        ] {
            let g = Geodetic {
                lat_rad: 0.0,
                lon_rad: lon,
                height_m: 0.0,
            };
            let back = ecef_to_geodetic(geodetic_to_ecef(g));
            let pi = std::f64::consts::PI;
            let dlon = (back.lon_rad - lon + pi).rem_euclid(2.0 * pi) - pi;
            assert!(dlon.abs() < 1e-14, "{lon}: {dlon}");
        }
    }

    fn geodetic_strategy() -> impl Strategy<Value = Geodetic> {
        (-89.9f64..89.9, -180.0f64..180.0, -1_000.0f64..50_000.0)
            .prop_map(|(lat, lon, h)| Geodetic::from_degrees(lat, lon, h))
    }

    proptest! {
        #[test]
        fn geodetic_ecef_round_trip(g in geodetic_strategy()) {
            let back = ecef_to_geodetic(geodetic_to_ecef(g));
            // Bowring's single step is accurate to well under a millimetre near the surface.
            prop_assert!((back.lat_rad - g.lat_rad).abs() < 1e-10, "lat {:?} -> {:?}", g, back);
            let dlon = (back.lon_rad - g.lon_rad + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            prop_assert!(dlon.abs() < 1e-12);
            prop_assert!((back.height_m - g.height_m).abs() < 1e-3);
        }

        #[test]
        fn ned_round_trip(origin in geodetic_strategy(), n in -5e3f64..5e3, e in -5e3f64..5e3, d in -100.0f64..100.0) {
            let frame = LocalNed::new(origin);
            let p = Ned { north_m: n, east_m: e, down_m: d };
            let back = frame.ecef_to_ned(frame.ned_to_ecef(p));
            prop_assert!((back.north_m - n).abs() < 1e-6 && (back.east_m - e).abs() < 1e-6 && (back.down_m - d).abs() < 1e-6);
            let via_geo = frame.geodetic_to_ned(frame.ned_to_geodetic(p));
            prop_assert!((via_geo.north_m - n).abs() < 1e-3 && (via_geo.east_m - e).abs() < 1e-3 && (via_geo.down_m - d).abs() < 1e-3);
        }
    }
}
