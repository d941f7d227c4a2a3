//! Monocular range to objects of known sizes (paper §2.5.5, Figure 13).
//!
//! The shape detector gives the declination of the ray through the object's base, its angular
//! width and its angular height. Each gives a horizontal distance from the camera to the
//! object's vertical axis:
//!
//! - ground plane: the base at height z_b above the water (0 for anything floating, the board's
//!   bottom edge for a placard) is seen at declination δ, so the base is
//!   (h − z_b) / tan δ away, plus the distance from the base's front to the axis (a sphere's
//!   waterline radius, a cylinder's radius);
//! - angular width α: a sphere of radius r subtends 2 asin(r / D) at slant distance D to its
//!   centre, a cylinder 2 asin(r / d) at distance d to its axis, a flat board of half-width r
//!   2 atan(r / d);
//! - angular height φ: the declination of the base minus that of the top, solved for d by
//!   bisection (both are monotonic in d). A sphere's angular height is its angular width, so it
//!   gives no independent cue (the paper's "for blue buoys there will be two").
//!
//! Each cue's variance comes from its angle's (edge localisation in pixels times the angular
//! pitch; for δ also the attitude estimate's) through the cue's derivative. Where a class comes
//! in several sizes, the ground-plane distance picks the size whose size cues agree with it best
//! (smallest χ²), as the paper describes; the cues are then fused by inverse variance.

/// What an object's shape is, for ranging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Geometry {
    /// A sphere of `radius_m`, its centre half a radius above the water.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// An upright cylinder standing in the water.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Top above the water, m.
        height_m: f64,
    },
    /// A flat board facing the camera, from `bottom_m` to `top_m` above the water.
    Board {
        /// Half its width, m.
        half_width_m: f64,
        /// Bottom edge above the water, m.
        bottom_m: f64,
        /// Top edge above the water, m.
        top_m: f64,
    },
}

/// What the shape detector measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Declination of the ray through the object's base (below the horizon positive), rad.
    pub base_declination_rad: f64,
    /// Angular width, rad.
    pub angular_width_rad: f64,
    /// Angular height (base to top), rad.
    pub angular_height_rad: f64,
    /// 1σ of an edge position, rad (edge localisation times the angular pixel pitch).
    pub edge_sigma_rad: f64,
    /// 1σ of the declination from the attitude estimate, rad.
    pub attitude_sigma_rad: f64,
}

/// Which cue a distance came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cue {
    /// Ground-plane intersection.
    Ground,
    /// Angular width.
    Width,
    /// Angular height.
    Height,
}

/// The fused range.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeEstimate {
    /// Horizontal distance from the camera to the object's axis, m.
    pub range_m: f64,
    /// Its variance, m².
    pub variance_m2: f64,
    /// Which of the candidate geometries was chosen.
    pub geometry: usize,
    /// The cues that went in: (cue, distance m, variance m²).
    pub cues: Vec<(Cue, f64, f64)>,
}

const MIN_RANGE_M: f64 = 0.5;
const MAX_RANGE_M: f64 = 500.0;

/// How closely the tests' bisection solves for a cue's distance, m.
#[cfg(test)]
const SOLVED_TO_M: f64 = 1e-6;

/// Solve f(d) = target for d in [MIN, MAX] where f decreases with d, to [`SOLVED_TO_M`]: the
/// definition the closed forms ([`Geometry::ground_distance`], [`Geometry::width_distance`],
/// [`Geometry::height_distance`]) are tested against. The height cue was solved this way
/// until 2026-12-25, 29 halvings of two arctangents each: a third of a frame's ranging
/// (10.1 µs of it in the bench's frames, 6.7 µs after).
#[cfg(test)]
fn solve_decreasing(f: impl Fn(f64) -> f64, target: f64) -> Option<f64> {
    let (mut lo, mut hi) = (MIN_RANGE_M, MAX_RANGE_M);
    if !(target.is_finite()) || f(lo) < target || f(hi) > target {
        return None;
    }
    while hi - lo > SOLVED_TO_M {
        let mid = 0.5 * (lo + hi);
        if f(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// A cue's distance `d`, solved for in closed form, and its variance σ² / (∂f/∂d)² (f the
/// angle as a function of distance, decreasing): `None` outside [MIN, MAX], where the tests'
/// bisection finds none either.
fn cue_at(f: impl Fn(f64) -> f64, d: f64, sigma: f64) -> Option<(f64, f64)> {
    if !(MIN_RANGE_M..=MAX_RANGE_M).contains(&d) {
        return None;
    }
    let step = (d * 1e-4).max(1e-4);
    let slope = (f(d + step) - f(d - step)) / (2.0 * step);
    (slope < 0.0).then(|| (d, (sigma / slope).powi(2)))
}

impl Geometry {
    fn base_height(&self) -> f64 {
        match *self {
            Geometry::Board { bottom_m, .. } => bottom_m,
            _ => 0.0,
        }
    }

    /// From the base's front to the axis, m.
    fn base_offset(&self) -> f64 {
        match *self {
            Geometry::Sphere { radius_m } => radius_m * 0.75f64.sqrt(),
            Geometry::Cylinder { radius_m, .. } => radius_m,
            Geometry::Board { .. } => 0.0,
        }
    }

    /// Whether the angular width says how far it is. A board seen at an angle θ off its
    /// normal looks narrower by cos θ, and nothing in one frame says what θ is: ranged on its
    /// width, a board 25° off reads 10 % too far (the docks' placards, seen on the way in, put
    /// the dock half a metre too far back). Its height does not change with θ, so a board is
    /// ranged on its height and the ground, and its width only bounds that from above (it
    /// can look narrower than it is, never wider). On rendered frames this took the placards'
    /// mean range error from +1.3-2.2 % to within ±0.4 %, and their RMS from 2.0-3.3 % to
    /// 1.7-2.7 % (`examples/vision_stats`, 400 frames).
    fn width_is_a_cue(&self) -> bool {
        !matches!(self, Geometry::Board { .. })
    }

    /// The horizontal distance at which the base's front is seen `declination` below the
    /// horizon, for a camera `h` up: the inverse of the ground cue's angle
    /// atan((h − z_b) / max(d − offset, 1 mm)), `None` on its plateau (nearer than 1 mm).
    fn ground_distance(&self, declination: f64, h: f64) -> Option<f64> {
        let front = (h - self.base_height()) / declination.tan();
        (declination > 0.0 && front.is_finite() && front >= 1e-3)
            .then(|| self.base_offset() + front)
    }

    /// The horizontal distance at which it looks `angle` wide, for a camera `h` up: the
    /// inverse of [`Self::width_at`], `None` where that is flat (nearer than its clamp) or
    /// the angle is none it takes.
    fn width_distance(&self, angle: f64, h: f64) -> Option<f64> {
        let half = angle / 2.0;
        if !(half > 0.0 && half < std::f64::consts::FRAC_PI_2) {
            return None;
        }
        match *self {
            Geometry::Sphere { radius_m } => {
                let slant = radius_m / half.sin();
                let z = h - 0.5 * radius_m;
                let d2 = slant * slant - z * z;
                (slant > radius_m * 1.0001 && d2 > 0.0).then(|| d2.sqrt())
            }
            Geometry::Cylinder { radius_m, .. } => {
                let d = radius_m / half.sin();
                (d > radius_m * 1.0001).then_some(d)
            }
            Geometry::Board { half_width_m, .. } => Some(half_width_m / half.tan()),
        }
    }

    /// The angular width at horizontal distance `d` to the axis, for a camera `h` up.
    fn width_at(&self, d: f64, h: f64) -> f64 {
        match *self {
            Geometry::Sphere { radius_m } => {
                let slant = d.hypot(h - 0.5 * radius_m);
                2.0 * (radius_m / slant.max(radius_m * 1.0001)).asin()
            }
            Geometry::Cylinder { radius_m, .. } => {
                2.0 * (radius_m / d.max(radius_m * 1.0001)).asin()
            }
            Geometry::Board { half_width_m, .. } => 2.0 * (half_width_m / d).atan(),
        }
    }

    /// The horizontal distance at which it looks `angle` tall (base to top), for a camera `h`
    /// up: the inverse of [`Self::height_at`] on its falling side, where bisection over
    /// [MIN, MAX] finds it (`None` for a sphere, an angle it never reaches, or one it reaches
    /// only nearer than MIN). For a front distance f, with P = (h − bottom)(h − top) and
    /// Δ = top − bottom, tan(angle) = Δ f / (f² + P), so f is the larger root of
    /// sin(angle) f² − Δ cos(angle) f + sin(angle) P = 0 (in sines and cosines, the root holds
    /// past 90° too, when the camera is between bottom and top and near).
    fn height_distance(&self, angle: f64, h: f64) -> Option<f64> {
        let (offset, bottom, top) = self.upright_span()?;
        if !(angle > 0.0 && angle < std::f64::consts::PI) {
            return None;
        }
        let (sin, cos) = angle.sin_cos();
        let (delta, p) = (top - bottom, (h - bottom) * (h - top));
        let discriminant = (delta * cos).powi(2) - 4.0 * sin * sin * p;
        let front = (delta * cos + discriminant.max(0.0).sqrt()) / (2.0 * sin);
        // A cylinder's front is clamped at 1 cm, where the angle stops changing.
        (discriminant >= 0.0 && front > 0.01 && self.height_at(MIN_RANGE_M, h)? >= angle)
            .then_some(offset + front)
    }

    /// What the height cue measures of an upright shape: from its front to its axis, and
    /// the heights of its bottom and top above the water, m (`None` for a sphere).
    fn upright_span(&self) -> Option<(f64, f64, f64)> {
        match *self {
            Geometry::Sphere { .. } => None,
            Geometry::Cylinder { radius_m, height_m } => Some((radius_m, 0.0, height_m)),
            Geometry::Board {
                bottom_m, top_m, ..
            } => Some((0.0, bottom_m, top_m)),
        }
    }

    /// The angular height (base to top) at horizontal distance `d`, `None` for a sphere.
    fn height_at(&self, d: f64, h: f64) -> Option<f64> {
        let (offset, bottom, top) = self.upright_span()?;
        // A cylinder's front is clamped at 1 cm (a board's, with no offset, is d itself at
        // any distance ranged).
        let front = (d - offset).max(0.01);
        Some(((h - bottom) / front).atan() - ((h - top) / front).atan())
    }
}

/// Fuse the cues for an object of one of `candidates`, seen from a camera `camera_height_m`
/// above the water. `None` when no cue is usable (the base above the horizon, say).
pub fn fuse(
    obs: &Observation,
    candidates: &[Geometry],
    camera_height_m: f64,
) -> Option<RangeEstimate> {
    let h = camera_height_m;
    let sigma_delta = obs.edge_sigma_rad.hypot(obs.attitude_sigma_rad);
    let sigma_width = obs.edge_sigma_rad * std::f64::consts::SQRT_2;
    let mut best: Option<(f64, RangeEstimate)> = None;
    for (k, g) in candidates.iter().enumerate() {
        let mut cues = Vec::new();
        let zb = g.base_height();
        if obs.base_declination_rad > 0.0 && h > zb {
            let offset = g.base_offset();
            if let Some((d, var)) = g
                .ground_distance(obs.base_declination_rad, h)
                .and_then(|d| {
                    cue_at(
                        |d: f64| ((h - zb) / (d - offset).max(1e-3)).atan(),
                        d,
                        sigma_delta,
                    )
                })
            {
                cues.push((Cue::Ground, d, var));
            }
        }
        if obs.angular_width_rad > 0.0
            && g.width_is_a_cue()
            && let Some((d, var)) = g
                .width_distance(obs.angular_width_rad, h)
                .and_then(|d| cue_at(|d| g.width_at(d, h), d, sigma_width))
        {
            cues.push((Cue::Width, d, var));
        }
        if obs.angular_height_rad > 0.0
            && let Some((d, var)) = g
                .height_distance(obs.angular_height_rad, h)
                .and_then(|d| cue_at(|d| g.height_at(d, h).unwrap_or(0.0), d, sigma_width))
        {
            cues.push((Cue::Height, d, var));
        }
        if cues.is_empty() {
            continue;
        }
        let weight: f64 = cues.iter().map(|c| 1.0 / c.2).sum();
        let mut range = cues.iter().map(|c| c.1 / c.2).sum::<f64>() / weight;
        if !g.width_is_a_cue()
            && obs.angular_width_rad > 0.0
            && let Some((d, _)) = g
                .width_distance(obs.angular_width_rad, h)
                .and_then(|d| cue_at(|d| g.width_at(d, h), d, sigma_width))
        {
            range = range.min(d);
        }
        // Agreement of the cues with the fused value: χ² with (cues − 1) degrees of freedom.
        let chi2: f64 = cues.iter().map(|c| (c.1 - range).powi(2) / c.2).sum();
        let estimate = RangeEstimate {
            range_m: range,
            variance_m2: 1.0 / weight,
            geometry: k,
            cues,
        };
        // Prefer more cues (a size that explains the ground cue too), then agreement.
        let score = chi2 - 10.0 * estimate.cues.len() as f64;
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, estimate));
        }
    }
    best.map(|(_, e)| e)
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1.2;

    /// The exact observation of `g` at horizontal distance `d` (to its axis).
    fn observe(g: &Geometry, d: f64) -> Observation {
        let base = ((H - g.base_height()) / (d - g.base_offset())).atan();
        Observation {
            base_declination_rad: base,
            angular_width_rad: g.width_at(d, H),
            angular_height_rad: g.height_at(d, H).unwrap_or(0.0),
            edge_sigma_rad: 0.0015,
            attitude_sigma_rad: 0.0017,
        }
    }

    #[test]
    fn the_closed_form_ground_and_width_distances_are_what_bisection_finds() {
        let shapes = [
            Geometry::Sphere { radius_m: 0.2 },
            Geometry::Sphere { radius_m: 0.5 },
            Geometry::Cylinder {
                radius_m: 0.15,
                height_m: 1.0,
            },
            Geometry::Board {
                half_width_m: 0.6,
                bottom_m: 0.8,
                top_m: 2.0,
            },
        ];
        for g in &shapes {
            let (zb, offset) = (g.base_height(), g.base_offset());
            for k in 1..=400 {
                let angle = f64::from(k) * 0.004;
                let ground = |d: f64| ((H - zb) / (d - offset).max(1e-3)).atan();
                for (closed, bisected) in [
                    (g.ground_distance(angle, H), solve_decreasing(ground, angle)),
                    (
                        g.width_distance(angle, H),
                        solve_decreasing(|d| g.width_at(d, H), angle),
                    ),
                    (
                        g.height_distance(angle, H),
                        g.height_at(10.0, H).and_then(|_| {
                            solve_decreasing(|d| g.height_at(d, H).unwrap_or(0.0), angle)
                        }),
                    ),
                ] {
                    let closed = closed.filter(|d| (MIN_RANGE_M..=MAX_RANGE_M).contains(d));
                    match (closed, bisected) {
                        (Some(a), Some(b)) => {
                            assert!((a - b).abs() < 1e-5, "{g:?} at {angle}: {a} against {b}")
                        }
                        (None, None) => {}
                        (a, b) => panic!("{g:?} at {angle}: {a:?} against {b:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn each_geometry_is_ranged_exactly_from_exact_angles() {
        let shapes = [
            Geometry::Sphere { radius_m: 0.5 },
            Geometry::Cylinder {
                radius_m: 0.23,
                height_m: 1.0,
            },
            Geometry::Board {
                half_width_m: 0.6,
                bottom_m: 0.8,
                top_m: 2.0,
            },
        ];
        for g in shapes {
            for d in [3.0, 10.0, 20.0, 40.0] {
                let r = fuse(&observe(&g, d), &[g], H).expect("ranged");
                assert!((r.range_m - d).abs() < 1e-6 * d, "{g:?} at {d}: {r:?}");
                // A sphere has no height cue, a board no width cue.
                let expected_cues = if matches!(g, Geometry::Cylinder { .. }) {
                    3
                } else {
                    2
                };
                assert_eq!(r.cues.len(), expected_cues);
                // Fusing never does worse than the best single cue.
                let best_single = r.cues.iter().map(|c| c.2).fold(f64::INFINITY, f64::min);
                assert!(r.variance_m2 <= best_single);
            }
        }
    }

    #[test]
    fn a_board_seen_at_an_angle_is_ranged_on_its_height_not_its_narrower_width() {
        let g = Geometry::Board {
            half_width_m: 0.6,
            bottom_m: 0.8,
            top_m: 2.0,
        };
        for d in [5.0, 10.0, 20.0] {
            for off_deg in [0.0_f64, 25.0, 45.0] {
                // Turned off the line of sight, the board's edges close in by cos θ.
                let mut o = observe(&g, d);
                let half = 0.6 * off_deg.to_radians().cos();
                o.angular_width_rad = 2.0 * (half / d).atan();
                let r = fuse(&o, &[g], H).expect("ranged");
                assert!(
                    (r.range_m - d).abs() < 1e-6 * d,
                    "{off_deg}° off at {d} m: {r:?}"
                );
                assert!(r.cues.iter().all(|c| c.0 != Cue::Width), "{r:?}");
            }
            // A height read 10 % short puts the board farther than its width allows: the
            // width caps it.
            let mut o = observe(&g, d);
            o.angular_height_rad *= 0.9;
            let r = fuse(&o, &[g], H).expect("ranged");
            assert!((r.range_m - d).abs() < 1e-6 * d, "at {d} m: {r:?}");
        }
    }

    #[test]
    fn the_ground_plane_picks_the_buoy_size() {
        let sizes = [0.25, 0.4, 0.75].map(|r| Geometry::Sphere { radius_m: r });
        for (k, g) in sizes.iter().enumerate() {
            for d in [5.0, 15.0, 30.0] {
                let r = fuse(&observe(g, d), &sizes, H).expect("ranged");
                assert_eq!(r.geometry, k, "at {d} m");
                assert!((r.range_m - d).abs() < 1e-6 * d);
            }
        }
    }

    #[test]
    fn the_ground_cue_variance_grows_as_range_squared() {
        let g = Geometry::Sphere { radius_m: 0.5 };
        let var_at = |d| {
            let r = fuse(&observe(&g, d), &[g], H).expect("ranged");
            r.cues
                .iter()
                .find(|c| c.0 == Cue::Ground)
                .expect("ground")
                .2
        };
        // σ_d ≈ d² σ_δ / h: quadrupling... doubling the range quadruples σ, ×16 the variance.
        let ratio = var_at(40.0) / var_at(20.0);
        assert!((ratio - 16.0).abs() < 1.0, "{ratio}");
    }

    #[test]
    fn nothing_usable_gives_no_range() {
        let g = Geometry::Sphere { radius_m: 0.5 };
        let obs = Observation {
            base_declination_rad: -0.1,
            angular_width_rad: 0.0,
            angular_height_rad: 0.0,
            edge_sigma_rad: 0.001,
            attitude_sigma_rad: 0.001,
        };
        assert!(fuse(&obs, &[g], H).is_none());
    }
}
