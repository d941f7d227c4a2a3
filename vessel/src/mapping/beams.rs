//! The obstacle measurement model of paper §2.7.2, eq. 47: virtual beams across each
//! camera's horizontal field of view, their inverse depths measured from the circles the
//! camera detected (Figure 15) and predicted by casting the same beams through the occupancy
//! grid (Figure 16). The navigation filter uses them as a measurement of its position and
//! heading against the map (grid SLAM), see
//! [`crate::estimation::navigator::Navigator::on_beams`].
//!
//! A beam j of camera i leaves the optical centre C_i projected on the water, at azimuth α_j
//! from the bow; its inverse depth is ρ_j = 1/‖r_{H_j/C_i}‖ for the point H_j where it first
//! meets an obstacle, and 0 when it meets none within [`BeamConfig::max_range_m`].
//!
//! The measurement is built in the levelled body frame (x forward, y starboard, horizontal;
//! the filter's own roll and pitch level it), so it depends on nothing the filter is
//! correcting: position and heading enter only the prediction. Each detection gives a circle
//! (eq. 43 and 45, radius measured as [`Obstacle::from_detection`] does): centre at its fused
//! horizontal range R along its ray, radius proportional to R. Both scale with R, so every
//! beam the circle stops has depth proportional to R: ∂ρ/∂R = −ρ/R, and the beams of one
//! circle share one error, σ_ρi σ_ρj = ρ_i ρ_j σ_R²/R². R_C is that rank-one block per circle
//! plus an independent (ρ² σ_b)² per beam for where a beam ends on the grid (cells are
//! 0.25 m; a mapped disc's edge is rasterised) and the detection's bearing error, plus the
//! map's own error: the whole map shifted by δ (σ_m per axis) moves beam j's end by about
//! dir_j·δ, a term ρ_i² ρ_j² σ_m² cos(α_i − α_j) shared by every beam of the scan.
//!
//! Grid SLAM with the map held fixed ignores that the map was built from the same estimate,
//! and the same map error is seen scan after scan as if it were new: the filter believes it
//! knows its position better than it does (the trial in `tests/grid_slam.rs` reports a mean
//! normalised position error in the hundreds where 2 is honest; when GPS returns, the first
//! fixes fail the gate and the filter reopens its position, see
//! [`crate::estimation::navigator::GPS_REJECTIONS_BEFORE_RESET`]). Two honest variants were
//! tried and are worse: beams skipped while the position σ is below σ_m, and the position
//! covariance floored at σ_m after each update. Both lose the map within seconds of the
//! outage, because a beam's capture range is a buoy's radius: sigma points spread over ±2σ
//! of an honest σ fall off the 0.25-0.6 m buoys, the beams stop agreeing, and the estimate
//! drifts as if there were no beams. Carrying the obstacles as states (EKF-SLAM) would make
//! the covariance honest at the cost of the grid.

use nalgebra::{DMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::grid::{Obstacle, OccupancyGrid};
use crate::vision::camera::{CameraConfig, CameraPose};
use crate::vision::pipeline::VisionDetection;

/// Grid SLAM settings (the `[slam]` table of the vessel config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeamConfig {
    /// Whether the filter corrects its pose with the beams.
    pub enabled: bool,
    /// Beams across each camera's horizontal field of view.
    pub beams_per_camera: usize,
    /// Beams end at the first obstacle within this range, m; farther, ρ = 0 and the beam is
    /// not used.
    pub max_range_m: f64,
    /// A grid cell stops a predicted beam when its occupancy probability exceeds this (the
    /// planner's obstacle threshold: a stricter one leaves the buoys whose sightings scatter
    /// with range noise, most of them beyond 15 m, out of the map the beams see).
    pub occupied_probability: f64,
    /// σ of where a beam ends, independent per beam, m.
    pub beam_std_m: f64,
    /// σ of the map's own error against the world (each axis), m: one error shared by every
    /// beam of a scan, and the floor below which beams do not narrow the position estimate.
    pub map_std_m: f64,
}

impl Default for BeamConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            beams_per_camera: 48,
            max_range_m: 30.0,
            occupied_probability: 0.7,
            beam_std_m: 0.25,
            map_std_m: 0.5,
        }
    }
}

impl BeamConfig {
    /// Why these settings cannot be used, if they cannot.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=256).contains(&self.beams_per_camera) {
            return Err(format!(
                "slam.beams_per_camera must be 1..=256, got {}",
                self.beams_per_camera
            ));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > 1.0) {
            return Err("slam.max_range_m must exceed 1 m".into());
        }
        if !(self.occupied_probability > 0.5 && self.occupied_probability < 1.0) {
            return Err("slam.occupied_probability must be in (0.5, 1)".into());
        }
        if !(self.beam_std_m.is_finite() && self.beam_std_m > 0.0) {
            return Err("slam.beam_std_m must be positive".into());
        }
        if !(self.map_std_m.is_finite() && self.map_std_m >= 0.0) {
            return Err("slam.map_std_m must be zero or positive".into());
        }
        Ok(())
    }

    /// The log-odds above which a cell stops a predicted beam.
    pub fn occupied_log_odds(&self) -> f32 {
        let p = self.occupied_probability;
        (p / (1.0 - p)).ln() as f32
    }
}

/// Nearer than this a beam's depth is not trusted (the camera inside a mapped obstacle), m.
pub const MIN_DEPTH_M: f64 = 0.5;

/// One camera frame's beam measurement, eq. 47, in the levelled body frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BeamScan {
    /// The beams' origin: the optical centre, levelled, relative to the body origin
    /// (forward, starboard), m.
    pub origin_m: Vector2<f64>,
    /// Each beam's azimuth from the bow, towards starboard, rad.
    pub azimuth_rad: Vec<f64>,
    /// Each beam's measured inverse depth ρ, 1/m (0: no obstacle within range).
    pub inverse_depth: Vec<f64>,
    /// R_C over every beam (zero rows and columns for beams with ρ = 0), 1/m².
    pub covariance: DMatrix<f64>,
}

impl BeamScan {
    /// The beams that met an obstacle.
    pub fn hits(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.inverse_depth.len()).filter(|&j| self.inverse_depth[j] > 0.0)
    }
}

/// Where a ray from the origin along the unit `dir` first enters the circle at `centre` of
/// `radius`, if ahead of the origin (not for an origin inside the circle).
fn ray_circle(dir: &Vector2<f64>, centre: &Vector2<f64>, radius: f64) -> Option<f64> {
    let along = dir.dot(centre);
    let miss2 = centre.norm_squared() - along * along;
    let half_chord2 = radius * radius - miss2;
    if half_chord2 < 0.0 {
        return None;
    }
    let t = along - half_chord2.sqrt();
    (t > 0.0).then_some(t)
}

/// Measures eq. 47 for camera `camera` from one frame's detections, with the vessel at roll
/// and pitch `roll_pitch_rad` (its own estimate). Unranged detections stop no beam.
pub fn measure(
    camera: &CameraConfig,
    config: &BeamConfig,
    roll_pitch_rad: [f64; 2],
    detections: &[VisionDetection],
) -> BeamScan {
    let pose = CameraPose::of(
        &camera.mount(),
        Vector3::zeros(),
        [roll_pitch_rad[0], roll_pitch_rad[1], 0.0],
    );
    let origin = pose.position_ned_m.xy();
    // (centre relative to the origin, radius, relative range variance σ_R²/R²)
    let circles: Vec<(Vector2<f64>, f64, f64)> = detections
        .iter()
        .filter_map(|d| {
            let range = d.range.as_ref()?;
            let o = Obstacle::from_detection(&pose, d)?;
            let relative = range.variance_m2 / (range.range_m * range.range_m);
            relative
                .is_finite()
                .then_some((o.on_water() - origin, o.radius_m, relative))
        })
        .collect();
    let n = config.beams_per_camera;
    let fov = camera.horizontal_fov_deg.to_radians();
    let boresight = camera.yaw_deg.to_radians();
    let azimuth_rad: Vec<f64> = (0..n)
        .map(|j| boresight + fov * ((j as f64 + 0.5) / n as f64 - 0.5))
        .collect();
    let mut inverse_depth = vec![0.0; n];
    let mut stopped_by = vec![None; n];
    for (j, a) in azimuth_rad.iter().enumerate() {
        let dir = Vector2::new(a.cos(), a.sin());
        let nearest = circles
            .iter()
            .enumerate()
            .filter_map(|(k, (c, r, _))| ray_circle(&dir, c, *r).map(|t| (t, k)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((t, k)) = nearest
            && (MIN_DEPTH_M..=config.max_range_m).contains(&t)
        {
            inverse_depth[j] = 1.0 / t;
            stopped_by[j] = Some(k);
        }
    }
    // Per pair of beams that stopped: the shared range error of one circle; the map's error:
    // a shift δ of every mapped obstacle moves each beam's end by about dir_j · δ, so ρ_j by
    // −ρ_j² dir_j · δ; on the diagonal, each beam's own (ρ² σ_b)².
    let m2 = config.map_std_m.powi(2);
    let mut covariance = DMatrix::zeros(n, n);
    for i in 0..n {
        let Some(ki) = stopped_by[i] else { continue };
        for j in 0..n {
            let Some(kj) = stopped_by[j] else { continue };
            let (ri, rj) = (inverse_depth[i], inverse_depth[j]);
            let cos = (azimuth_rad[i] - azimuth_rad[j]).cos();
            let mut c = if ki == kj {
                ri * rj * circles[ki].2
            } else {
                0.0
            };
            if i == j {
                c += (ri * ri * config.beam_std_m).powi(2);
            }
            covariance[(i, j)] = c + (ri * rj).powi(2) * m2 * cos;
        }
    }
    BeamScan {
        origin_m: origin,
        azimuth_rad,
        inverse_depth,
        covariance,
    }
}

/// Figure 16: the inverse depth of a beam cast through `grid` from `origin` (north, east) at
/// NED azimuth `azimuth_rad`: 1/t for the distance t at which it enters the first cell whose
/// log-odds exceed `occupied_log_odds`, 0 when it leaves the grid or passes `max_range_m`
/// first. Cells are visited in the order the beam crosses them (Amanatides & Woo 1987).
pub fn cast(
    grid: &OccupancyGrid,
    origin: Vector2<f64>,
    azimuth_rad: f64,
    max_range_m: f64,
    occupied_log_odds: f32,
) -> f64 {
    let c = grid.config();
    let r = c.resolution_m;
    let [rows, cols] = grid.size();
    let cells = grid.cells();
    // In cell units from the grid's south-west corner.
    let (x, y) = ((origin.x - c.north_m[0]) / r, (origin.y - c.east_m[0]) / r);
    if !(x >= 0.0 && y >= 0.0 && x < rows as f64 && y < cols as f64) {
        return 0.0;
    }
    let (dx, dy) = (azimuth_rad.cos(), azimuth_rad.sin());
    let (mut i, mut j) = (x.floor() as isize, y.floor() as isize);
    let axis = |p: f64, cell: isize, d: f64| -> (isize, f64, f64) {
        if d > 0.0 {
            (1, (cell as f64 + 1.0 - p) / d, 1.0 / d)
        } else if d < 0.0 {
            (-1, (p - cell as f64) / -d, -1.0 / d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (step_i, mut next_i, delta_i) = axis(x, i, dx);
    let (step_j, mut next_j, delta_j) = axis(y, j, dy);
    let limit = max_range_m / r;
    let mut t = 0.0;
    loop {
        if cells[i as usize * cols + j as usize] > occupied_log_odds {
            return 1.0 / (t * r).max(MIN_DEPTH_M);
        }
        if next_i < next_j {
            t = next_i;
            next_i += delta_i;
            i += step_i;
        } else {
            t = next_j;
            next_j += delta_j;
            j += step_j;
        }
        if t > limit || i < 0 || j < 0 || i as usize >= rows || j as usize >= cols {
            return 0.0;
        }
    }
}

/// The beams of `scan` predicted from the map for a vessel at (north, east) with heading
/// `yaw_rad`, for the beams `which`.
pub fn predict(
    grid: &OccupancyGrid,
    config: &BeamConfig,
    scan: &BeamScan,
    which: &[usize],
    position_ne_m: Vector2<f64>,
    yaw_rad: f64,
) -> Vec<f64> {
    let (s, c) = yaw_rad.sin_cos();
    let o = scan.origin_m;
    let origin = position_ne_m + Vector2::new(c * o.x - s * o.y, s * o.x + c * o.y);
    let threshold = config.occupied_log_odds();
    which
        .iter()
        .map(|&j| {
            cast(
                grid,
                origin,
                yaw_rad + scan.azimuth_rad[j],
                config.max_range_m,
                threshold,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::grid::GridConfig;
    use crate::vision::camera::default_rig;
    use crate::vision::range::RangeEstimate;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use shared::messages::{Colour, ObjectClass};

    fn small_grid() -> OccupancyGrid {
        OccupancyGrid::new(GridConfig {
            north_m: [-20.0, 20.0],
            east_m: [-20.0, 20.0],
            ..GridConfig::default()
        })
        .expect("valid")
    }

    /// The reference: march the beam in steps of 1 mm.
    fn marched(grid: &OccupancyGrid, origin: Vector2<f64>, azimuth: f64, max: f64) -> f64 {
        let dir = Vector2::new(azimuth.cos(), azimuth.sin());
        let mut t = 0.0;
        while t <= max {
            let p = origin + dir * t;
            match grid.cell_of(p.x, p.y) {
                Some(cell) if grid.log_odds(cell) > 2.0 => return 1.0 / t.max(MIN_DEPTH_M),
                Some(_) => {}
                None => return 0.0,
            }
            t += 1e-3;
        }
        0.0
    }

    #[test]
    fn the_cast_enters_the_first_occupied_cell_where_a_fine_march_does() {
        let mut grid = small_grid();
        let mut rng = ChaCha8Rng::seed_from_u64(47);
        for _ in 0..12 {
            let (n, e) = (rng.random_range(-15.0..15.0), rng.random_range(-15.0..15.0));
            grid.set_disc(Vector2::new(n, e), rng.random_range(0.2..1.0), 4.0);
        }
        let mut hits = 0;
        for _ in 0..2000 {
            let origin = Vector2::new(rng.random_range(-19.0..19.0), rng.random_range(-19.0..19.0));
            let a = rng.random_range(-4.0..4.0);
            let fast = cast(&grid, origin, a, 25.0, 2.0);
            let slow = marched(&grid, origin, a, 25.0);
            if fast > 0.0 {
                hits += 1;
                // Depths within the march's step (and its last partial step).
                assert!(slow > 0.0, "{origin} {a}: cast hit at {}", 1.0 / fast);
                assert!((1.0 / fast - 1.0 / slow).abs() < 2e-3, "{fast} vs {slow}");
            } else {
                assert!(
                    slow == 0.0 || 1.0 / slow > 25.0 - 2e-3,
                    "{origin} {a}: {slow}"
                );
            }
        }
        assert!(hits > 200, "the scene is hit often: {hits}");
        // Axis-aligned beams (a zero direction component).
        let mut grid = small_grid();
        grid.set_disc(Vector2::new(10.0, 0.1), 0.6, 4.0);
        let at = Vector2::new(0.1, 0.1);
        let rho = cast(&grid, at, 0.0, 25.0, 2.0);
        assert!((1.0 / rho - marched(&grid, at, 0.0, 25.0).recip()).abs() < 2e-3);
        assert_eq!(cast(&grid, at, std::f64::consts::PI, 25.0, 2.0), 0.0);
        assert_eq!(
            cast(&grid, Vector2::new(30.0, 0.0), 0.0, 25.0, 2.0),
            0.0,
            "off the grid"
        );
    }

    fn detection_at(
        bearing: f64,
        range: f64,
        radius: f64,
        camera: &CameraConfig,
    ) -> VisionDetection {
        // The ray to the centre of a sphere of `radius` floating with its centre on the water,
        // seen from the camera's optical centre (level vessel).
        let pose = CameraPose::of(&camera.mount(), Vector3::zeros(), [0.0; 3]);
        let c = pose.position_ned_m;
        let centre = Vector3::new(
            c.x + range * bearing.cos(),
            c.y + range * bearing.sin(),
            0.0,
        );
        let ray_ned = (centre - c).normalize();
        let distance = (centre - c).norm();
        VisionDetection {
            class: ObjectClass::Buoy,
            colour: Colour::Black,
            symbol: None,
            ray_camera: pose.rotation_nc.transpose() * ray_ned,
            bearing_rad: bearing,
            base_declination_rad: 0.0,
            angular_width_rad: 2.0 * (radius / distance).asin(),
            angular_height_rad: 2.0 * (radius / distance).asin(),
            range: Some(RangeEstimate {
                range_m: range,
                variance_m2: (0.05 * range).powi(2),
                geometry: 0,
                cues: vec![],
            }),
            bbox: (0.0, 0.0, 1.0, 1.0),
            confidence: 1.0,
        }
    }

    #[test]
    fn measured_beams_stop_at_the_detected_circles_with_one_shared_range_error_per_circle() {
        let rig = default_rig();
        let forward = &rig[0];
        let config = BeamConfig::default();
        let dets = [
            detection_at(0.05, 12.0, 0.6, forward),
            detection_at(-0.2, 20.0, 0.4, forward),
        ];
        let scan = measure(forward, &config, [0.0, 0.0], &dets);
        assert_eq!(scan.inverse_depth.len(), config.beams_per_camera);
        assert!((scan.origin_m - Vector2::new(1.5, 0.0)).norm() < 1e-12);
        let hits: Vec<usize> = scan.hits().collect();
        assert!(hits.len() >= 4, "{hits:?}");
        for &j in &hits {
            let a = scan.azimuth_rad[j];
            // Which circle: the nearer one for beams near bearing 0.05.
            let (b, range, radius) = if (a - 0.05).abs() < (a + 0.2).abs() {
                (0.05, 12.0, 0.6)
            } else {
                (-0.2, 20.0, 0.4)
            };
            let centre = Vector2::new(range * f64::cos(b), range * f64::sin(b));
            let t = ray_circle(&Vector2::new(a.cos(), a.sin()), &centre, radius).expect("hit");
            assert!(
                (1.0 / scan.inverse_depth[j] - t).abs() < 0.02 * t,
                "beam {j}"
            );
        }
        // Beams of one circle: correlation 1 apart from the independent part; across
        // circles: 0.
        let near: Vec<usize> = hits
            .iter()
            .copied()
            .filter(|&j| (scan.azimuth_rad[j] - 0.05).abs() < 0.1)
            .collect();
        let far: Vec<usize> = hits
            .iter()
            .copied()
            .filter(|&j| (scan.azimuth_rad[j] + 0.2).abs() < 0.1)
            .collect();
        assert!(near.len() >= 2 && !far.is_empty(), "{near:?} {far:?}");
        let r = &scan.covariance;
        let (a, b) = (near[0], near[1]);
        let (ra, rb) = (scan.inverse_depth[a], scan.inverse_depth[b]);
        let map = |i: usize, j: usize| {
            let cos = (scan.azimuth_rad[i] - scan.azimuth_rad[j]).cos();
            (scan.inverse_depth[i] * scan.inverse_depth[j]).powi(2) * 0.25 * cos
        };
        assert!((r[(a, b)] - ra * rb * 0.05 * 0.05 - map(a, b)).abs() < 1e-12);
        assert!((r[(a, far[0])] - map(a, far[0])).abs() < 1e-12);
        assert!(r[(a, a)] > r[(a, b)]);
        // A miss has no variance and no covariance.
        let miss = (0..config.beams_per_camera)
            .find(|j| scan.inverse_depth[*j] == 0.0)
            .expect("most beams see open water");
        assert!(r.row(miss).iter().all(|v| *v == 0.0));
    }

    #[test]
    fn beams_predicted_on_a_map_of_the_circles_match_the_measured_ones_at_the_true_pose() {
        let rig = default_rig();
        let camera = &rig[2];
        let config = BeamConfig::default();
        let (north, east, yaw) = (-3.0, 2.0, 0.4);
        // Buoys in the starboard-bow camera's view, in the world.
        let world = [(4.0, 12.0, 0.6), (-6.0, 14.0, 0.4), (2.0, 6.0, 0.25)];
        let mut grid = small_grid();
        let pose = CameraPose::of(
            &camera.mount(),
            Vector3::new(north, east, 0.0),
            [0.0, 0.0, yaw],
        );
        let mut dets = Vec::new();
        for &(n, e, radius) in &world {
            grid.set_disc(Vector2::new(n, e), radius, 4.0);
            let rel = Vector2::new(n, e) - pose.position_ned_m.xy();
            let range = rel.norm();
            dets.push(detection_at(
                rel.y.atan2(rel.x) - yaw,
                range,
                radius,
                camera,
            ));
        }
        let scan = measure(camera, &config, [0.0, 0.0], &dets);
        let hits: Vec<usize> = scan.hits().collect();
        assert!(hits.len() >= 5, "{hits:?}");
        let predicted = predict(&grid, &config, &scan, &hits, Vector2::new(north, east), yaw);
        let mut agree = 0;
        for (k, &j) in hits.iter().enumerate() {
            let (m, p) = (1.0 / scan.inverse_depth[j], predicted[k]);
            // A beam grazing a disc's edge may miss the rasterised disc; the rest end within
            // a cell or so of the circle.
            if p > 0.0 {
                assert!((m - 1.0 / p).abs() < 0.4, "beam {j}: {m} vs {}", 1.0 / p);
                agree += 1;
            }
        }
        assert!(agree * 10 >= hits.len() * 8, "{agree} of {}", hits.len());
        // Moved 1 m along the camera's axis, the predictions shorten by about 1 m.
        let axis = yaw + camera.yaw_deg.to_radians();
        let shifted = predict(
            &grid,
            &config,
            &scan,
            &hits,
            Vector2::new(north + axis.cos(), east + axis.sin()),
            yaw,
        );
        let changes: Vec<f64> = (0..hits.len())
            .filter(|&k| predicted[k] > 0.0 && shifted[k] > 0.0)
            .map(|k| 1.0 / predicted[k] - 1.0 / shifted[k])
            .collect();
        assert!(changes.len() >= 3, "{changes:?}");
        let mean_change = changes.iter().sum::<f64>() / changes.len() as f64;
        assert!((0.6..1.1).contains(&mean_change), "{mean_change}");
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(
            BeamConfig::default().map_std_m == 0.5,
            "the test above assumes σ_m = 0.5"
        );
        assert!(BeamConfig::default().check().is_ok());
        for bad in [
            BeamConfig {
                beams_per_camera: 0,
                ..BeamConfig::default()
            },
            BeamConfig {
                occupied_probability: 1.0,
                ..BeamConfig::default()
            },
            BeamConfig {
                max_range_m: f64::NAN,
                ..BeamConfig::default()
            },
            BeamConfig {
                beam_std_m: 0.0,
                ..BeamConfig::default()
            },
            BeamConfig {
                map_std_m: -1.0,
                ..BeamConfig::default()
            },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
    }
}
