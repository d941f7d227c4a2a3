//! The ground-plane sample pattern of paper §2.5.2.
//!
//! Rays are laid out once, at start-up, in the camera's level frame {L}: z along the camera's
//! heading in the horizontal plane, x to its right, y straight down, so a ray at azimuth a
//! (right of the heading) and declination δ (below the horizon) is
//! (cos δ sin a, sin δ, cos δ cos a). A ray below the horizon meets the water at the
//! horizontal distance d(δ) = h / tan δ for a camera h above the water. An object standing on
//! the water whose base is there, at least w wide and H tall, spans the azimuths
//! a ± atan(w / 2d) and the declinations from δ up to atan((h − H) / d): an angular height of
//! η(δ) = δ − atan((h − H) / d(δ)). Any object whose base is nearer is bigger, which is why the
//! paper calls assuming the ray meets the object's base conservative.
//!
//! The rows run from the maximum range R in. The first is at R itself, δ_0 = atan(h / R);
//! each next one is as near as it can be while a target based on it still reaches the row
//! before: atan((h − H) / d_{k+1}) = δ_k, so d_{k+1} = d_k (h − H) / h, a geometric series.
//! They end at the first row at or below the lowest declination the camera can see (the
//! bottom of the image, plus the attitude margin). An object based between rows k and k + 1,
//! d_{k+1} ≤ d_b < d_k, spans row k: its base is below the row (δ_b > δ_k) and its top, at
//! atan((h − H) / d_b), is at most atan((h − H) / d_{k+1}) = δ_k. Along row k the azimuth step
//! is atan(w / 2 d_k), half the width of a target at that row's distance; the object is
//! nearer and so at least that wide, and the row meets it at least twice. One based between
//! R and row 1 spans row 0 the same way. That is the paper's guarantee (checked as a property,
//! and at its worst case, a target based just beyond a row, which only its top reaches the
//! row before): every target of the chosen size within range and in view is sampled at least
//! twice. No row could be further in: a target a little shorter than H based just beyond a
//! row reaches neither (tested too). A target at least as tall as the camera is high reaches
//! the horizon wherever it is, so the row at R alone crosses every one.
//!
//! Until 2026-12-25 the rows went the other way, from the bottom of the image up, each
//! stepped by the angular height of a target based at the *next*, farther row, δ_{k+1} = δ_k −
//! η(δ_{k+1}): a smaller step than the guarantee needs (η shrinks with distance), so d grew by
//! 1.25-1.29 a row rather than 1.33, and the last step, cut short at R, left two rows 1.4 m
//! apart at the horizon (43.6 and 45 m, 479 and 493 rays). Laid from R in, the same camera
//! has 11 rows in view, not 15, and 26 % fewer samples. (Until 2026-12-24 the rows stepped by
//! half that height, for four hits: the paper's spacing lost rendered docking runs while the
//! allocator let the hull slide in the bay, docs/vision.md.)
//!
//! A dock placard is not standing on the water: its board floats from `bottom` to `top` above
//! it, and a camera mounted between the two sees every board straddle the horizon. The ground
//! rows, all below the horizon, miss boards beyond a few metres (the board's bottom edge is
//! then above the farthest ground row). [`SamplePattern::with_board_band`] adds rows for them:
//! N rows at the elevations that cross heights bottom + (j + ½)(top − bottom)/N at the
//! maximum range. At a nearer range R a row crosses the board at cam + (h_j − cam)·R/R_max,
//! nearer the camera's height and so still inside the band: every row crosses every board in
//! range. Along these rows the azimuth step is half the board's angular width at the maximum
//! range, so each row meets each board at least twice.
//!
//! Each frame the fixed rays are rotated by the attitude (roll and pitch; the level frame
//! already carries the camera's mount yaw) into camera axes and projected through the inverse
//! of eq. 20 (in single precision, [`SphericalCamera::pixel_fast`]); those that land on the
//! image are the pixels sampled.

use nalgebra::{Matrix3, Vector3};

use super::camera::{CameraMount, SphericalCamera, project_fast};

/// The smallest object the pattern must not miss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetSize {
    /// Width, m.
    pub width_m: f64,
    /// Height above the water, m.
    pub height_m: f64,
}

/// What a row is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Objects standing on the water.
    Ground,
    /// Boards held above the water (placards), about the horizon.
    Board,
}

/// One row of the pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRow {
    /// What it is for.
    pub kind: RowKind,
    /// Declination below the horizon, rad (negative above it).
    pub declination_rad: f64,
    /// Where its rays meet the water, m.
    pub ground_m: f64,
    /// Azimuth step, rad.
    pub azimuth_step_rad: f64,
}

/// A sampled pixel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SamplePixel {
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// Which pattern row it came from.
    pub row: u16,
}

/// The pattern for one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplePattern {
    /// The rows, nearest first.
    pub rows: Vec<SampleRow>,
    /// Every ray in the level frame, with its row index.
    rays: Vec<(Vector3<f64>, u16)>,
    /// The same rays in single precision, one array per axis, for the per-frame projection,
    /// and each one's row (read apart from `rays`, whose 32-byte entries cost a frame twice
    /// the memory traffic of the projection).
    fast: [Vec<f32>; 3],
    fast_rows: Vec<u16>,
    camera_height_m: f64,
    target: TargetSize,
    half_azimuth_rad: f64,
}

impl SamplePattern {
    /// The pattern for `camera` mounted `camera_height_m` above the water, guaranteeing
    /// `target` up to `max_range_m`, for attitudes within `attitude_margin_rad` of level.
    pub fn new(
        camera: &SphericalCamera,
        camera_height_m: f64,
        target: TargetSize,
        max_range_m: f64,
        attitude_margin_rad: f64,
    ) -> Self {
        let h = camera_height_m.max(0.1);
        let [hfov, vfov] = camera.fov_rad();
        // The lowest declination in view at any attitude within the margin, and where it
        // meets the water: the rows go from the maximum range in to there (the module docs).
        let lowest = (vfov / 2.0 + attitude_margin_rad).min(80f64.to_radians());
        let nearest_m = h / lowest.tan();
        // A target based at d has its top at the declination of the water (h − H) / h · d
        // away: where the next row in goes.
        let shrink = (h - target.height_m) / h;
        let mut rows = Vec::new();
        let mut d = max_range_m;
        loop {
            rows.push(SampleRow {
                kind: RowKind::Ground,
                declination_rad: (h / d).atan(),
                ground_m: d,
                azimuth_step_rad: (target.width_m / (2.0 * d)).atan(),
            });
            // A target as tall as the camera is high crosses the horizon wherever it is:
            // the row at the maximum range crosses it.
            if d <= nearest_m || shrink <= 0.0 {
                break;
            }
            d *= shrink;
        }
        rows.reverse();
        let mut pattern = Self {
            rows: Vec::new(),
            rays: Vec::new(),
            fast: [Vec::new(), Vec::new(), Vec::new()],
            fast_rows: Vec::new(),
            camera_height_m: h,
            target,
            half_azimuth_rad: (hfov / 2.0 + attitude_margin_rad).min(std::f64::consts::PI),
        };
        for row in rows {
            pattern.push_row(row);
        }
        pattern
    }

    /// Add `n` board rows (see the module docs) for boards `width_m` wide from `bottom_m` to
    /// `top_m` above the water, up to `max_range_m`. Nothing is added unless the camera is
    /// between the board's bottom and top.
    pub fn with_board_band(
        mut self,
        bottom_m: f64,
        top_m: f64,
        width_m: f64,
        max_range_m: f64,
        n: usize,
    ) -> Self {
        let h = self.camera_height_m;
        if !(bottom_m < h && h < top_m && width_m > 0.0 && max_range_m > 0.0) {
            return self;
        }
        let step = (width_m / (2.0 * max_range_m)).atan();
        for j in 0..n {
            let height = bottom_m + (j as f64 + 0.5) * (top_m - bottom_m) / n as f64;
            let declination = ((h - height) / max_range_m).atan();
            self.push_row(SampleRow {
                kind: RowKind::Board,
                declination_rad: declination,
                ground_m: f64::INFINITY,
                azimuth_step_rad: step,
            });
        }
        self
    }

    fn push_row(&mut self, row: SampleRow) {
        let k = self.rows.len() as u16;
        let n = (self.half_azimuth_rad / row.azimuth_step_rad).ceil() as i64;
        let (sd, cd) = row.declination_rad.sin_cos();
        for i in -n..=n {
            let a = i as f64 * row.azimuth_step_rad;
            let (sa, ca) = a.sin_cos();
            let ray = Vector3::new(cd * sa, sd, cd * ca);
            for (axis, v) in self.fast.iter_mut().zip(ray.iter()) {
                axis.push(*v as f32);
            }
            self.rays.push((ray, k));
            self.fast_rows.push(k);
        }
        self.rows.push(row);
    }

    /// Every ray in the level frame and its row.
    pub fn level_rays(&self) -> &[(Vector3<f64>, u16)] {
        &self.rays
    }

    /// The camera height the pattern was laid out for, m.
    pub fn camera_height_m(&self) -> f64 {
        self.camera_height_m
    }

    /// The target it guarantees.
    pub fn target(&self) -> TargetSize {
        self.target
    }

    /// The pixels sampled in a frame taken at attitude (roll, pitch).
    pub fn pixels(
        &self,
        camera: &SphericalCamera,
        mount: &CameraMount,
        roll_rad: f64,
        pitch_rad: f64,
    ) -> Vec<SamplePixel> {
        let mut samples = Vec::with_capacity(self.fast[0].len());
        self.for_each_pixel(
            camera,
            mount,
            roll_rad,
            pitch_rad,
            |_| {},
            |s| samples.push(s),
        );
        samples
    }

    /// Each pixel sampled in a frame taken at attitude (roll, pitch), in the pattern's order,
    /// handed to `sample` as it is found (the sparse pass classifies it there, rather than
    /// writing every sample out and reading it back). Each is handed to `ahead` first, a chunk
    /// of [`PROJECTION_CHUNK`] rays before `sample` sees it: the sparse pass reads its pixel
    /// there, so that the pixel's cache line is on its way while the chunk before is classified.
    #[inline]
    pub fn for_each_pixel(
        &self,
        camera: &SphericalCamera,
        mount: &CameraMount,
        roll_rad: f64,
        pitch_rad: f64,
        mut ahead: impl FnMut(&SamplePixel),
        mut sample: impl FnMut(SamplePixel),
    ) {
        let r = level_to_camera(mount, roll_rad, pitch_rad).cast::<f32>();
        let (w, h) = (camera.width as f32, camera.height as f32);
        let k = camera.fast_scales();
        let [xs, ys, zs] = &self.fast;
        let [m11, m12, m13, m21, m22, m23, m31, m32, m33] = [
            r.m11, r.m12, r.m13, r.m21, r.m22, r.m23, r.m31, r.m32, r.m33,
        ];
        // Rays go in chunks: each chunk is projected, tested against the image's edges and
        // rounded to pixels in one branch-free pass over plain arrays (it vectorises), a ray
        // that misses the image (or is behind the camera) given column -1; then the rays of
        // the chunk that landed are handed to `ahead`, and those of the chunk before to
        // `sample`.
        const CHUNK: usize = PROJECTION_CHUNK;
        let mut landed = [SamplePixel::default(); CHUNK];
        let mut waiting = [SamplePixel::default(); CHUNK];
        let mut n_waiting = 0;
        for (((xs, ys), zs), rows) in xs
            .chunks(CHUNK)
            .zip(ys.chunks(CHUNK))
            .zip(zs.chunks(CHUNK))
            .zip(self.fast_rows.chunks(CHUNK))
        {
            let (mut us, mut vs) = ([0i32; CHUNK], [0i32; CHUNK]);
            for ((u, v), ((&x, &y), &z)) in us
                .iter_mut()
                .zip(vs.iter_mut())
                .zip(xs.iter().zip(ys).zip(zs))
            {
                let c = [
                    m11 * x + m12 * y + m13 * z,
                    m21 * x + m22 * y + m23 * z,
                    m31 * x + m32 * y + m33 * z,
                ];
                let (pu, pv) = project_fast(c, k);
                let lands = (c[2] > 0.0) & (pu >= 0.0) & (pv >= 0.0) & (pu < w) & (pv < h);
                *u = if lands { floor_on_image(pu) } else { -1 };
                *v = floor_on_image(pv);
            }
            let mut n_landed = 0;
            for ((&u, &v), &row) in us.iter().zip(&vs).zip(rows) {
                if u >= 0 {
                    let s = SamplePixel {
                        u: u as u32,
                        v: v as u32,
                        row,
                    };
                    ahead(&s);
                    landed[n_landed] = s;
                    n_landed += 1;
                }
            }
            waiting[..n_waiting].iter().for_each(|s| sample(*s));
            std::mem::swap(&mut landed, &mut waiting);
            n_waiting = n_landed;
        }
        waiting[..n_waiting].iter().for_each(|s| sample(*s));
    }
}

/// Rays projected at a time by [`SamplePattern::for_each_pixel`]: its `ahead` runs this many
/// rays before `sample`. 128 was no faster.
pub const PROJECTION_CHUNK: usize = 64;

/// ⌊x⌋ for 0 ≤ x < 2²³ (a pixel coordinate on the image), in arithmetic that vectorises: x + 2²³
/// in single precision is x rounded to the nearest integer, which its mantissa holds, less one
/// where that rounded up. `x as i32` saturates, which a vector loop does lane by lane.
#[inline]
fn floor_on_image(x: f32) -> i32 {
    const TWO_23: f32 = 8_388_608.0;
    let nearest = ((x + TWO_23).to_bits() as i32).wrapping_sub(TWO_23.to_bits() as i32);
    nearest - i32::from(nearest as f32 > x)
}

/// R_c^L: the camera's level frame into camera axes at attitude (roll, pitch). The level frame
/// is the camera's axes at zero attitude, R_L^n = (R_b^c)ᵀ at zero yaw, so R_c^L =
/// R_b^c R_n^b(φ, θ, 0) (R_b^c)ᵀ.
pub fn level_to_camera(mount: &CameraMount, roll_rad: f64, pitch_rad: f64) -> Matrix3<f64> {
    let r_nb = crate::kinematics::ned_from_body(roll_rad, pitch_rad, 0.0);
    mount.rotation_cb * r_nb.transpose() * mount.rotation_cb.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wide() -> SphericalCamera {
        SphericalCamera::with_fov(1280, 720, 110f64.to_radians())
    }

    const TARGET: TargetSize = TargetSize {
        width_m: 0.35,
        height_m: 0.3,
    };

    fn pattern() -> SamplePattern {
        SamplePattern::new(&wide(), 1.2, TARGET, 40.0, 10f64.to_radians())
    }

    /// Whether the level-frame ray at azimuth `a` and declination `d` lands on the image of
    /// `cam` through R_c^L `r`.
    fn on_image(cam: &SphericalCamera, r: &Matrix3<f64>, a: f64, d: f64) -> bool {
        let ray = Vector3::new(d.cos() * a.sin(), d.sin(), d.cos() * a.cos());
        cam.pixel(&(r * ray)).is_some_and(|q| cam.contains(q))
    }

    /// Whether a box az ± half_az wide from declination `bottom` up to `top` is wholly on the
    /// image (its corners are).
    fn corners_on_image(
        cam: &SphericalCamera,
        r: &Matrix3<f64>,
        az: f64,
        half_az: f64,
        bottom: f64,
        top: f64,
    ) -> bool {
        [
            (az - half_az, bottom),
            (az + half_az, bottom),
            (az - half_az, top),
            (az + half_az, top),
        ]
        .iter()
        .all(|&(a, d)| on_image(cam, r, a, d))
    }

    #[test]
    fn every_sample_is_handed_ahead_first_and_at_most_two_chunks_early() {
        let cam = wide();
        let mount = CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2));
        let p = pattern();
        // At a roll, so some rays miss the image and chunks land part full.
        let events = std::cell::RefCell::new(Vec::new());
        p.for_each_pixel(
            &cam,
            &mount,
            0.3,
            -0.1,
            |s| events.borrow_mut().push((true, *s)),
            |s| events.borrow_mut().push((false, s)),
        );
        let events = events.into_inner();
        let ahead: Vec<SamplePixel> = events.iter().filter(|e| e.0).map(|e| e.1).collect();
        let sampled: Vec<SamplePixel> = events.iter().filter(|e| !e.0).map(|e| e.1).collect();
        assert_eq!(sampled, p.pixels(&cam, &mount, 0.3, -0.1));
        assert_eq!(ahead, sampled);
        assert!(sampled.len() > 2 * PROJECTION_CHUNK);
        // The k-th sample comes after the k-th ahead, and before the ahead of anything more
        // than two chunks of rays on.
        let (mut seen_ahead, mut seen_sampled) = (0usize, 0usize);
        for (is_ahead, _) in &events {
            if *is_ahead {
                seen_ahead += 1;
                assert!(seen_ahead <= seen_sampled + 2 * PROJECTION_CHUNK);
            } else {
                seen_sampled += 1;
                assert!(seen_sampled <= seen_ahead);
            }
        }
    }

    #[test]
    fn the_pattern_samples_under_one_percent_of_the_pixels() {
        let cam = wide();
        let mount = CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2));
        let px = pattern().pixels(&cam, &mount, 0.0, 0.0);
        let fraction = px.len() as f64 / f64::from(cam.width * cam.height);
        assert!(fraction < 0.01, "{fraction}");
        assert!(px.len() > 500, "{}", px.len());
    }

    /// The level-frame rays of `p` on a box `width` by `height` standing on the water
    /// `range` ahead of a camera 1.2 m up (every ray, on the image or not).
    fn hits_dead_ahead(p: &SamplePattern, range: f64, width: f64, height: f64) -> usize {
        let half_az = (width / 2.0 / range).atan();
        let (bottom, top) = ((1.2 / range).atan(), ((1.2 - height) / range).atan());
        p.level_rays()
            .iter()
            .filter(|(ray, _)| {
                let (a, d) = (ray.x.atan2(ray.z), ray.y.asin());
                a.abs() <= half_az && d <= bottom + 1e-12 && d >= top - 1e-12
            })
            .count()
    }

    /// The farthest ground row is at the maximum range, not beyond it, and a target based
    /// just inside it is still hit twice (the property below draws its ranges at random, so
    /// it rarely comes this close to a row).
    #[test]
    fn the_ground_rows_start_at_the_maximum_range_and_still_hit_a_target_there() {
        let p = pattern();
        let grounds: Vec<&SampleRow> = p
            .rows
            .iter()
            .filter(|r| r.kind == RowKind::Ground)
            .collect();
        let farthest = grounds[grounds.len() - 1];
        assert!((farthest.ground_m - 40.0).abs() < 1e-9, "{farthest:?}");
        assert!(grounds.windows(2).all(|w| w[0].ground_m < w[1].ground_m));
        let range = 40.0 * (1.0 - 1e-9);
        let hits = hits_dead_ahead(&p, range, TARGET.width_m, TARGET.height_m);
        assert!(hits >= 2, "{hits} hits at {range} m");
    }

    /// The worst case of the guarantee: a target based just beyond a row is reached only by
    /// its top, at the row before, and is hit twice there. A target a little shorter reaches
    /// no row at all there, so no row could be further in; and the nearest row is at or below
    /// the lowest declination in view.
    #[test]
    fn each_row_is_as_far_in_as_the_guarantee_allows() {
        let p = pattern();
        let grounds: Vec<f64> = p
            .rows
            .iter()
            .filter(|r| r.kind == RowKind::Ground)
            .map(|r| r.ground_m)
            .collect();
        assert!(grounds.len() > 8, "{grounds:?}");
        for &d in &grounds[..grounds.len() - 1] {
            let range = d * (1.0 + 1e-6);
            let hits = hits_dead_ahead(&p, range, TARGET.width_m, TARGET.height_m);
            assert!(hits >= 2, "{hits} hits just beyond the row at {d} m");
            let shorter = hits_dead_ahead(&p, range, TARGET.width_m, 0.99 * TARGET.height_m);
            assert_eq!(shorter, 0, "a shorter target just beyond the row at {d} m");
        }
        let lowest = wide().fov_rad()[1] / 2.0 + 10f64.to_radians();
        let nearest = (1.2 / grounds[0]).atan();
        assert!(nearest >= lowest, "{nearest} rad, {lowest} rad in view");
        assert!((1.2 / grounds[1]).atan() < lowest);
    }

    /// A target as tall as the camera is high crosses the horizon wherever it is: one row, at
    /// the maximum range, hits it twice at any range.
    #[test]
    fn a_target_taller_than_the_camera_is_high_needs_one_row() {
        let tall = TargetSize {
            width_m: 0.35,
            height_m: 1.5,
        };
        let p = SamplePattern::new(&wide(), 1.2, tall, 40.0, 10f64.to_radians());
        assert_eq!(p.rows.len(), 1, "{:?}", p.rows);
        for range in [2.0, 7.5, 23.0, 39.9] {
            let hits = hits_dead_ahead(&p, range, tall.width_m, tall.height_m);
            assert!(hits >= 2, "{hits} hits at {range} m");
        }
    }

    proptest! {
        /// A target-sized box standing on the water anywhere in range and in view, at any
        /// attitude within the margin, is hit by at least two sampled pixels.
        #[test]
        fn every_target_in_view_is_sampled_at_least_twice(
            range in 2.5f64..40.0,
            azimuth_share in -1.0f64..1.0,
            roll_deg in -10.0f64..10.0,
            pitch_deg in -10.0f64..10.0,
        ) {
            let cam = wide();
            let mount = CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2));
            let p = pattern();
            let h = 1.2;
            // The box's extent in the level frame: azimuths and declinations.
            let half_az = (TARGET.width_m / 2.0 / range).atan();
            let az = azimuth_share * (55f64.to_radians() - half_az);
            let (bottom, top) = ((h / range).atan(), ((h - TARGET.height_m) / range).atan());
            // Only boxes wholly on the image count as in view.
            let r = level_to_camera(&mount, roll_deg.to_radians(), pitch_deg.to_radians());
            let on_image = |a: f64, d: f64| on_image(&cam, &r, a, d);
            prop_assume!(corners_on_image(&cam, &r, az, half_az, bottom, top));
            let hits = p
                .level_rays()
                .iter()
                .filter(|(ray, _)| {
                    let d = ray.y.asin();
                    let a = ray.x.atan2(ray.z);
                    (a - az).abs() <= half_az && d <= bottom && d >= top && on_image(a, d)
                })
                .count();
            prop_assert!(hits >= 2, "{hits} hits at {range} m");
        }

        /// A placard's board (1.2 m wide, 0.8-2.0 m above the water) anywhere in range and in
        /// view is crossed by every board row at least twice: eight hits from four rows.
        #[test]
        fn every_board_in_view_is_crossed_by_every_board_row(
            range in 2.5f64..40.0,
            azimuth_share in -1.0f64..1.0,
            roll_deg in -10.0f64..10.0,
            pitch_deg in -10.0f64..10.0,
        ) {
            let cam = wide();
            let mount = CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2));
            let p = pattern().with_board_band(0.8, 2.0, 1.2, 40.0, 4);
            let h = 1.2;
            let half_az = (0.6 / range).atan();
            let az = azimuth_share * (55f64.to_radians() - half_az);
            let (bottom, top) = (((h - 0.8) / range).atan(), ((h - 2.0) / range).atan());
            let r = level_to_camera(&mount, roll_deg.to_radians(), pitch_deg.to_radians());
            prop_assume!(corners_on_image(&cam, &r, az, half_az, bottom, top));
            let board_rows: Vec<usize> = (0..p.rows.len()).filter(|&k| p.rows[k].kind == RowKind::Board).collect();
            prop_assert_eq!(board_rows.len(), 4);
            for k in board_rows {
                let hits = p
                    .level_rays()
                    .iter()
                    .filter(|(ray, row)| {
                        let d = ray.y.asin();
                        let a = ray.x.atan2(ray.z);
                        usize::from(*row) == k && (a - az).abs() <= half_az && d <= bottom && d >= top
                    })
                    .count();
                prop_assert!(hits >= 2, "board row {k}: {hits} hits at {range} m");
            }
        }
    }

    proptest! {
        /// The vectorising floor is the floor, pixel centres, edges and whole numbers included.
        #[test]
        fn the_floor_of_an_image_coordinate_is_exact(x in 0.0f32..8192.0, whole in 0u32..8192) {
            prop_assert_eq!(floor_on_image(x), x.floor() as i32);
            let w = whole as f32;
            prop_assert_eq!(floor_on_image(w), whole as i32);
            prop_assert_eq!(floor_on_image(w + 0.5), whole as i32);
            let below = f32::from_bits(w.to_bits().saturating_sub(1)).max(0.0);
            prop_assert_eq!(floor_on_image(below), below.floor() as i32);
        }
    }

    #[test]
    fn no_board_rows_when_the_camera_is_not_between_a_boards_edges() {
        let rows = |bottom, top| {
            pattern()
                .with_board_band(bottom, top, 1.2, 40.0, 4)
                .rows
                .iter()
                .filter(|r| r.kind == RowKind::Board)
                .count()
        };
        assert_eq!(rows(0.8, 2.0), 4);
        assert_eq!(rows(1.5, 2.5), 0);
        assert_eq!(rows(0.2, 1.0), 0);
    }
}
