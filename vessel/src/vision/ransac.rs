//! RANSAC shape fitting (paper §2.5.4, Algorithm 1) and its constrained variant.
//!
//! Algorithm 1 draws a minimal sample, builds a model, scores it over the candidate points and
//! keeps the best over 100 draws; it returns the model and the points it did not explain. We
//! stop drawing sooner when the best model so far says enough draws have been made (adaptive
//! RANSAC, Hartley and Zisserman §4.7.1): most blobs are clean, and their fits were the
//! largest share of a frame's time. As
//! printed, the score sums the distances of the inliers only and keeps the smallest, which a
//! model explaining nothing (score 0) always wins. We keep the algorithm and score as MSAC does
//! (Torr and Zisserman, 2000): every point costs min(distance, d), so an outlier costs the full
//! threshold and the best model explains the most points most closely. That is the printed
//! algorithm's intent and reduces to it when all points are inliers.
//!
//! The constrained variant (§2.5.4) draws its minimal samples from matched edge pairs, the two
//! ends of one colour segment, instead of from single edge points: two horizontal chords fix a
//! circle (its centre column is a chord's midpoint; the two half-widths fix the centre row and
//! the radius), and a horizontal with a vertical segment fix an upright rectangle. A buoy's
//! k candidate points give ~k/2 segments, and a rectangle needs 2 segments instead of 4
//! points: k⁴ candidate models become k².

use nalgebra::Vector2;
use rand::Rng;
use rand::seq::index::sample;

/// An image point, pixels (u right, v down).
pub type Point = Vector2<f64>;

/// A colour segment's two ends: the edge points either side of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// The start edge (left for a row, top for a column).
    pub a: Point,
    /// The end edge.
    pub b: Point,
}

impl Segment {
    /// Whether the segment runs along a row (else down a column).
    pub fn is_row(&self) -> bool {
        (self.b.x - self.a.x).abs() >= (self.b.y - self.a.y).abs()
    }
}

/// A geometric model RANSAC can fit.
pub trait Shape: Sized + Copy {
    /// Distance from `p` to the shape's outline, pixels.
    fn distance(&self, p: &Point) -> f64;
}

/// A circle in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre.
    pub centre: Point,
    /// Radius, pixels.
    pub radius: f64,
}

impl Shape for Circle {
    fn distance(&self, p: &Point) -> f64 {
        ((p - self.centre).norm() - self.radius).abs()
    }
}

impl Circle {
    /// The circle through three points, `None` when they are (nearly) collinear.
    pub fn through(p: &Point, q: &Point, r: &Point) -> Option<Self> {
        let (a, b) = (q - p, r - p);
        let d = 2.0 * (a.x * b.y - a.y * b.x);
        if d.abs() < 1e-9 {
            return None;
        }
        let (aa, bb) = (a.norm_squared(), b.norm_squared());
        let centre = p + Vector2::new(b.y * aa - a.y * bb, a.x * bb - b.x * aa) / d;
        Some(Self {
            centre,
            radius: (centre - p).norm(),
        })
    }

    /// The circle with two horizontal chords `s` and `t` (constrained sampling); `None` when
    /// they are on one row or inconsistent (their midpoints more than `tolerance` apart).
    pub fn from_chords(s: &Segment, t: &Segment, tolerance: f64) -> Option<Self> {
        let (ys, yt) = ((s.a.y + s.b.y) / 2.0, (t.a.y + t.b.y) / 2.0);
        if (ys - yt).abs() < 1.0 {
            return None;
        }
        let (ms, mt) = ((s.a.x + s.b.x) / 2.0, (t.a.x + t.b.x) / 2.0);
        if (ms - mt).abs() > tolerance {
            return None;
        }
        let (hs, ht) = ((s.b.x - s.a.x).abs() / 2.0, (t.b.x - t.a.x).abs() / 2.0);
        // hs² + (ys − cy)² = ht² + (yt − cy)²
        let cy = (ys * ys - yt * yt + hs * hs - ht * ht) / (2.0 * (ys - yt));
        let radius = (hs * hs + (ys - cy).powi(2)).sqrt();
        radius.is_finite().then(|| Self {
            centre: Point::new((ms + mt) / 2.0, cy),
            radius,
        })
    }
}

/// An upright rectangle (edges along the image axes after the roll is taken out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left edge, u.
    pub left: f64,
    /// Right edge, u.
    pub right: f64,
    /// Top edge, v.
    pub top: f64,
    /// Bottom edge, v.
    pub bottom: f64,
}

impl Shape for Rect {
    fn distance(&self, p: &Point) -> f64 {
        let inside = p.x >= self.left && p.x <= self.right && p.y >= self.top && p.y <= self.bottom;
        if inside {
            (p.x - self.left)
                .min(self.right - p.x)
                .min(p.y - self.top)
                .min(self.bottom - p.y)
        } else {
            let dx = (self.left - p.x).max(p.x - self.right).max(0.0);
            let dy = (self.top - p.y).max(p.y - self.bottom).max(0.0);
            (dx * dx + dy * dy).sqrt()
        }
    }
}

impl Rect {
    /// Width, pixels.
    pub fn width(&self) -> f64 {
        self.right - self.left
    }

    /// Height, pixels.
    pub fn height(&self) -> f64 {
        self.bottom - self.top
    }

    /// The bounding rectangle of four points (unconstrained sampling).
    pub fn bounding(points: &[&Point]) -> Option<Self> {
        let r = Self {
            left: points.iter().map(|p| p.x).fold(f64::INFINITY, f64::min),
            right: points.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max),
            top: points.iter().map(|p| p.y).fold(f64::INFINITY, f64::min),
            bottom: points.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max),
        };
        (r.width() >= 1.0 && r.height() >= 1.0).then_some(r)
    }

    /// The rectangle a row segment and a column segment span (constrained sampling); `None`
    /// unless the column crosses the row segment's span and the row the column's.
    pub fn from_segments(row: &Segment, column: &Segment) -> Option<Self> {
        if !row.is_row() || column.is_row() {
            return None;
        }
        let r = Self {
            left: row.a.x.min(row.b.x),
            right: row.a.x.max(row.b.x),
            top: column.a.y.min(column.b.y),
            bottom: column.a.y.max(column.b.y),
        };
        let cx = (column.a.x + column.b.x) / 2.0;
        let ry = (row.a.y + row.b.y) / 2.0;
        (r.width() >= 1.0
            && r.height() >= 1.0
            && cx >= r.left - 1.0
            && cx <= r.right + 1.0
            && ry >= r.top - 1.0
            && ry <= r.bottom + 1.0)
            .then_some(r)
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit<M> {
    /// The best model.
    pub model: M,
    /// Its MSAC cost: Σ min(distance, d) over all points.
    pub cost: f64,
    /// Which points it explains (distance ≤ d).
    pub inliers: Vec<bool>,
}

impl<M> Fit<M> {
    /// The share of points explained.
    pub fn inlier_fraction(&self) -> f64 {
        if self.inliers.is_empty() {
            0.0
        } else {
            self.inliers.iter().filter(|i| **i).count() as f64 / self.inliers.len() as f64
        }
    }

    /// The points the model does not explain (P′ of Algorithm 1).
    pub fn outliers<'a>(&'a self, points: &'a [Point]) -> impl Iterator<Item = &'a Point> + 'a {
        points
            .iter()
            .zip(&self.inliers)
            .filter(|(_, i)| !**i)
            .map(|(p, _)| p)
    }
}

/// The confidence at which [`ransac`] stops drawing: the chance that at least one of its
/// draws was all inliers.
pub const CONFIDENCE: f64 = 0.999;

/// How many draws make it `p` likely that one of them fixed its model from inliers only, when
/// a share `w` of the points are inliers and a draw fixes its model from `s` of them (Hartley
/// and Zisserman, Multiple View Geometry, §4.7.1: N = log(1 − p) / log(1 − wˢ)).
pub fn draws_needed(w: f64, s: i32, p: f64) -> f64 {
    let all_inliers = w.clamp(0.0, 1.0).powi(s);
    if all_inliers >= 1.0 {
        1.0
    } else if all_inliers <= 0.0 {
        f64::INFINITY
    } else {
        ((1.0 - p).ln() / (1.0 - all_inliers).ln()).ceil()
    }
}

/// Algorithm 1, adaptive: up to `iterations` models from `draw` (which may refuse a
/// degenerate draw; refusals count as draws), each scored over `points` with threshold `d`.
/// Where Algorithm 1 always makes its 100 draws, this stops once the best model's inlier
/// share says a draw of `s` inliers is [`CONFIDENCE`] likely to have been made
/// ([`draws_needed`]): a clean blob is fitted in a handful of draws, a cluttered one gets all
/// of them. A model's cost stops being summed once it exceeds the best one's, which changes
/// nothing but the time.
pub fn ransac<M: Shape, R: Rng>(
    mut draw: impl FnMut(&mut R) -> Option<M>,
    s: i32,
    points: &[Point],
    d: f64,
    iterations: usize,
    rng: &mut R,
) -> Option<Fit<M>> {
    let mut best: Option<(M, f64)> = None;
    let mut needed = iterations as f64;
    let mut drawn = 0;
    while drawn < iterations && (drawn as f64) < needed {
        drawn += 1;
        let Some(model) = draw(rng) else { continue };
        let bound = best.as_ref().map_or(f64::INFINITY, |(_, c)| *c);
        let (mut cost, mut inliers) = (0.0, 0usize);
        for p in points {
            // Without a branch on the point (whether a point of a poor draw is an inlier is
            // a coin toss the branch predictor loses): the same sum, term by term.
            let e = model.distance(p);
            let inlier = e <= d;
            cost += if inlier { e } else { d };
            inliers += usize::from(inlier);
            if cost > bound {
                break;
            }
        }
        if cost <= bound {
            best = Some((model, cost));
            needed = needed.min(draws_needed(
                inliers as f64 / points.len().max(1) as f64,
                s,
                CONFIDENCE,
            ));
        }
    }
    let (model, cost) = best?;
    Some(Fit {
        inliers: points.iter().map(|p| model.distance(p) <= d).collect(),
        model,
        cost,
    })
}

/// Circle from three random edge points (plain Algorithm 1).
pub fn fit_circle_points(
    points: &[Point],
    d: f64,
    iterations: usize,
    rng: &mut impl Rng,
) -> Option<Fit<Circle>> {
    if points.len() < 3 {
        return None;
    }
    ransac(
        |rng| {
            let i = sample(rng, points.len(), 3);
            Circle::through(
                &points[i.index(0)],
                &points[i.index(1)],
                &points[i.index(2)],
            )
        },
        3,
        points,
        d,
        iterations,
        rng,
    )
}

/// Circle from pairs of row segments (constrained), scored over all their end points.
pub fn fit_circle_segments(
    segments: &[Segment],
    d: f64,
    iterations: usize,
    rng: &mut impl Rng,
) -> Option<Fit<Circle>> {
    let rows = select(segments, Segment::is_row);
    if rows.len() < 2 {
        return None;
    }
    let points = edge_points(segments);
    ransac(
        |rng| {
            let i = sample(rng, rows.len(), 2);
            Circle::from_chords(rows[i.index(0)], rows[i.index(1)], 3.0 * d)
        },
        4,
        &points,
        d,
        iterations,
        rng,
    )
}

/// Both ends of every segment, in order: sized once (a collected `flat_map` does not know its
/// length and grows as it goes).
fn edge_points(segments: &[Segment]) -> Vec<Point> {
    let mut points = Vec::with_capacity(2 * segments.len());
    points.extend(segments.iter().flat_map(|s| [s.a, s.b]));
    points
}

/// The segments that `keep` keeps, in order, in room for all of them.
fn select(segments: &[Segment], keep: impl Fn(&Segment) -> bool) -> Vec<&Segment> {
    let mut kept = Vec::with_capacity(segments.len());
    kept.extend(segments.iter().filter(|s| keep(s)));
    kept
}

/// Upright rectangle from a row and a column segment (constrained).
pub fn fit_rect_segments(
    segments: &[Segment],
    d: f64,
    iterations: usize,
    rng: &mut impl Rng,
) -> Option<Fit<Rect>> {
    let points = edge_points(segments);
    let rows = select(segments, Segment::is_row);
    let columns = select(segments, |s| !s.is_row());
    if rows.is_empty() || columns.is_empty() {
        return None;
    }
    ransac(
        |rng| {
            Rect::from_segments(
                rows[rng.random_range(0..rows.len())],
                columns[rng.random_range(0..columns.len())],
            )
        },
        4,
        &points,
        d,
        iterations,
        rng,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Edge segments of a circle (row chords every 2 px) with noise, and `outlier_share` of
    /// the segments replaced by random ones.
    fn circle_segments(c: &Circle, outlier_share: f64, rng: &mut ChaCha8Rng) -> Vec<Segment> {
        let noise = Normal::new(0.0, 0.4).expect("valid");
        let mut segs = Vec::new();
        let mut y = c.centre.y - c.radius + 1.0;
        while y < c.centre.y + c.radius - 1.0 {
            let h = (c.radius.powi(2) - (y - c.centre.y).powi(2)).sqrt();
            segs.push(Segment {
                a: Point::new(c.centre.x - h + noise.sample(rng), y),
                b: Point::new(c.centre.x + h + noise.sample(rng), y),
            });
            y += 2.0;
        }
        let n_out = (segs.len() as f64 * outlier_share / (1.0 - outlier_share)).round() as usize;
        for _ in 0..n_out {
            let y = c.centre.y + rng.random_range(-2.0..2.0) * c.radius;
            let x0 = c.centre.x + rng.random_range(-3.0..3.0) * c.radius;
            segs.push(Segment {
                a: Point::new(x0, y),
                b: Point::new(x0 + rng.random_range(1.0..2.0 * c.radius), y),
            });
        }
        segs
    }

    #[test]
    fn a_circle_is_recovered_at_30_percent_outliers_by_both_variants() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for trial in 0..50 {
            let truth = Circle {
                centre: Point::new(rng.random_range(50.0..600.0), rng.random_range(50.0..300.0)),
                radius: rng.random_range(6.0..40.0),
            };
            let segs = circle_segments(&truth, 0.3, &mut rng);
            let points: Vec<Point> = segs.iter().flat_map(|s| [s.a, s.b]).collect();
            let c = fit_circle_segments(&segs, 1.5, 100, &mut rng)
                .expect("fit")
                .model;
            let p = fit_circle_points(&points, 1.5, 100, &mut rng)
                .expect("fit")
                .model;
            for (name, m) in [("constrained", c), ("points", p)] {
                let e_c = (m.centre - truth.centre).norm();
                let e_r = (m.radius - truth.radius).abs();
                // Stated tolerance: centre within 10% of the radius + 1 px, radius within 8% + 1 px.
                assert!(
                    e_c < 0.1 * truth.radius + 1.0 && e_r < 0.08 * truth.radius + 1.0,
                    "trial {trial} {name}: {m:?} vs {truth:?}"
                );
            }
        }
    }

    #[test]
    fn a_rectangle_is_recovered_at_30_percent_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let noise = Normal::new(0.0, 0.4).expect("valid");
        for trial in 0..50 {
            let (l, t) = (rng.random_range(10.0..500.0), rng.random_range(10.0..300.0));
            let truth = Rect {
                left: l,
                right: l + rng.random_range(6.0..40.0),
                top: t,
                bottom: t + rng.random_range(15.0..120.0),
            };
            let mut segs = Vec::new();
            let mut y = truth.top + 1.0;
            while y < truth.bottom {
                segs.push(Segment {
                    a: Point::new(truth.left + noise.sample(&mut rng), y),
                    b: Point::new(truth.right + noise.sample(&mut rng), y),
                });
                y += 3.0;
            }
            let mut x = truth.left + 1.0;
            while x < truth.right {
                segs.push(Segment {
                    a: Point::new(x, truth.top + noise.sample(&mut rng)),
                    b: Point::new(x, truth.bottom + noise.sample(&mut rng)),
                });
                x += 3.0;
            }
            let n_out = (segs.len() as f64 * 0.3 / 0.7).round() as usize;
            for _ in 0..n_out {
                let x = rng.random_range(0.0..640.0);
                let y = rng.random_range(0.0..480.0);
                segs.push(if rng.random_bool(0.5) {
                    Segment {
                        a: Point::new(x, y),
                        b: Point::new(x + 20.0, y),
                    }
                } else {
                    Segment {
                        a: Point::new(x, y),
                        b: Point::new(x, y + 20.0),
                    }
                });
            }
            let fit = fit_rect_segments(&segs, 1.5, 100, &mut rng).expect("fit");
            let m = fit.model;
            let err = [
                m.left - truth.left,
                m.right - truth.right,
                m.top - truth.top,
                m.bottom - truth.bottom,
            ];
            // Stated tolerance: every edge within 2 px.
            assert!(
                err.iter().all(|e| e.abs() < 2.0),
                "trial {trial}: {m:?} vs {truth:?}"
            );
            assert!(fit.inlier_fraction() > 0.6);
        }
    }

    #[test]
    fn the_draws_needed_are_hartley_and_zissermans_table() {
        // Multiple View Geometry, table 4.3 (p = 0.99): sample size s against the proportion
        // of outliers 5, 10, 20, 25, 30, 40 and 50 %.
        let outliers = [0.05, 0.10, 0.20, 0.25, 0.30, 0.40, 0.50];
        for (s, table) in [
            (2, [2.0, 3.0, 5.0, 6.0, 7.0, 11.0, 17.0]),
            (3, [3.0, 4.0, 7.0, 9.0, 11.0, 19.0, 35.0]),
            (4, [3.0, 5.0, 9.0, 13.0, 17.0, 34.0, 72.0]),
        ] {
            for (e, n) in outliers.iter().zip(table) {
                assert_eq!(draws_needed(1.0 - e, s, 0.99), n, "s {s}, outliers {e}");
            }
        }
        assert_eq!(draws_needed(1.0, 4, 0.99), 1.0);
        assert!(draws_needed(0.0, 4, 0.99).is_infinite());
    }

    #[test]
    fn a_clean_fit_stops_early_and_a_cluttered_one_draws_on() {
        let truth = Circle {
            centre: Point::new(300.0, 200.0),
            radius: 20.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let draws = |segs: &[Segment], rng: &mut ChaCha8Rng| {
            let rows: Vec<&Segment> = segs.iter().filter(|s| s.is_row()).collect();
            let points: Vec<Point> = segs.iter().flat_map(|s| [s.a, s.b]).collect();
            let n = std::cell::Cell::new(0);
            let fit = ransac(
                |rng: &mut ChaCha8Rng| {
                    n.set(n.get() + 1);
                    let i = sample(rng, rows.len(), 2);
                    Circle::from_chords(rows[i.index(0)], rows[i.index(1)], 4.5)
                },
                4,
                &points,
                1.5,
                100,
                rng,
            )
            .expect("fit");
            (n.get(), fit)
        };
        let (clean, fit) = draws(&circle_segments(&truth, 0.0, &mut rng), &mut rng);
        assert!(clean <= 10, "{clean} draws for a clean circle");
        assert!((fit.model.centre - truth.centre).norm() < 1.5, "{fit:?}");
        let (cluttered, fit) = draws(&circle_segments(&truth, 0.45, &mut rng), &mut rng);
        assert!(cluttered > 30, "{cluttered} draws at 45% outliers");
        assert!((fit.model.radius - truth.radius).abs() < 2.0, "{fit:?}");
    }

    #[test]
    fn the_best_model_explains_most_points_not_fewest() {
        // Algorithm 1 as printed would keep a model with no inliers (cost 0); MSAC does not.
        let truth = Circle {
            centre: Point::new(0.0, 0.0),
            radius: 10.0,
        };
        let pts: Vec<Point> = (0..36)
            .map(|k| {
                let a = f64::from(k) * 10f64.to_radians();
                Point::new(10.0 * a.cos(), 10.0 * a.sin())
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let fit = fit_circle_points(&pts, 0.5, 100, &mut rng).expect("fit");
        assert!((fit.model.radius - truth.radius).abs() < 1e-6);
        assert_eq!(fit.outliers(&pts).count(), 0);
    }
}
