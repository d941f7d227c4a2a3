//! The occupancy grid of paper §2.7.1, eq. 43-46: log-odds cells on the water in the NED frame,
//! updated from each camera's obstacle detections.
//!
//! A camera i reports each obstacle k as a unit ray r_{Q/C}^c to its centre and the half-angle
//! θ_ik it subtends. With the obstacle's radius r_k its centre is (eq. 43)
//!
//!   r_{P/N}^n = R_c^n (r_k / sin θ_ik) r_{Q/C}^c + r_{C/N}^n,
//!
//! and P'_k = diag(1, 1, 0) P_k is its foot on the water (eq. 45). For a cell centred at G on
//! the water, one camera's update is one of three cases (Figure 14):
//!
//! - occupied (log-odds + `hit`) when ‖P'_k − G‖ < r_k for an obstacle k the camera sees
//!   (eq. 44);
//! - free (log-odds + `miss`, negative) when the camera sees the water at G: G is in the
//!   camera's image, within `max_range_m` of it, and the line of sight from the optical centre
//!   C to G passes no obstacle's sphere;
//! - unchanged otherwise: G is outside the view or hidden behind an obstacle.
//!
//! Eq. 46 as printed, r_Q · r_{G/C} / ‖r_{G/C}‖ > cos θ_ik, makes G free when its direction is
//! inside obstacle k's cone, which is the obstacle itself and its shadow; Figure 14 and the text
//! ("no change ... since G is occluded") say the opposite. Negating it (G outside every cone) is
//! still wrong twice over: the water in front of an obstacle is inside its cone but nearer than
//! it (a range term is missing), and the camera is 1.2 m up and sees the water far behind a
//! small buoy over its top (the paper: "the cameras can see over the top of small obstacles").
//! Both are the one 3-D condition used here: the segment C→G does not come within r_k of P_k.
//! For G inside obstacle k's cone that is: G nearer than where the sight line first meets the
//! sphere, or far enough behind it that the line clears the top.
//!
//! Log-odds are clamped to [`GridConfig::min_log_odds`, `GridConfig::max_log_odds`], so a cell
//! seen a thousand times can still change within a few updates when an obstacle moves.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::vision::camera::{CameraPose, SphericalCamera};
use crate::vision::pipeline::VisionDetection;

/// Grid settings (the `[mapping]` table of the vessel config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridConfig {
    /// Cell side, m.
    pub resolution_m: f64,
    /// The grid's south and north edges, m north of the origin.
    pub north_m: [f64; 2],
    /// The grid's west and east edges, m east of the origin.
    pub east_m: [f64; 2],
    /// Log-odds added to an occupied cell per camera observation.
    pub hit_log_odds: f32,
    /// Log-odds added to a cell seen as open water (negative).
    pub miss_log_odds: f32,
    /// The lower clamp.
    pub min_log_odds: f32,
    /// The upper clamp.
    pub max_log_odds: f32,
    /// Cells farther than this from a camera are not updated from it, m (vision's range).
    pub max_range_m: f64,
    /// Each camera's frames update the map at most this often, Hz (a frame costs a few ms;
    /// at 1.5 m/s the vessel moves 0.75 m between updates at 2 Hz).
    pub update_hz: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.25,
            north_m: [-100.0, 100.0],
            east_m: [-100.0, 100.0],
            // p = 0.7 per hit, 0.4 per miss.
            hit_log_odds: 0.85,
            miss_log_odds: -0.4,
            min_log_odds: -4.0,
            max_log_odds: 4.0,
            max_range_m: 40.0,
            update_hz: 2.0,
        }
    }
}

/// The most cells a grid may have (64 MiB of log-odds).
const MAX_CELLS: f64 = 16.0 * 1024.0 * 1024.0;

impl GridConfig {
    /// Why these settings cannot be used, if they cannot.
    pub fn check(&self) -> Result<(), String> {
        let r = self.resolution_m;
        if !(r.is_finite() && r > 0.01) {
            return Err(format!("mapping.resolution_m must exceed 0.01 m, got {r}"));
        }
        for (name, [lo, hi]) in [("north_m", self.north_m), ("east_m", self.east_m)] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!(
                    "mapping.{name} must be [low, high], got [{lo}, {hi}]"
                ));
            }
        }
        let cells = ((self.north_m[1] - self.north_m[0]) / r).ceil()
            * ((self.east_m[1] - self.east_m[0]) / r).ceil();
        if cells > MAX_CELLS {
            return Err(format!(
                "mapping: {cells:.0} cells exceed {MAX_CELLS:.0}; coarsen the grid or shrink it"
            ));
        }
        if !(self.hit_log_odds > 0.0 && self.miss_log_odds < 0.0) {
            return Err("mapping: hit_log_odds must be positive and miss_log_odds negative".into());
        }
        if !(self.min_log_odds < 0.0 && self.max_log_odds > 0.0) {
            return Err("mapping: min_log_odds must be negative and max_log_odds positive".into());
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > 0.0) {
            return Err("mapping.max_range_m must be positive".into());
        }
        if !(self.update_hz.is_finite() && self.update_hz > 0.0) {
            return Err("mapping.update_hz must be positive".into());
        }
        Ok(())
    }
}

/// An obstacle one camera sees: a sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Its centre P_k in NED, m.
    pub centre_ned_m: Vector3<f64>,
    /// Its radius r_k, m.
    pub radius_m: f64,
}

impl Obstacle {
    /// Eq. 43: the obstacle of radius `radius_m` seen along `ray_camera` (camera axes, unit or
    /// not) subtending the half-angle `half_angle_rad`, from a camera at `pose`. `None` for a
    /// half-angle outside (0, π/2), a zero ray, or a non-positive radius.
    pub fn from_sighting(
        pose: &CameraPose,
        ray_camera: &Vector3<f64>,
        half_angle_rad: f64,
        radius_m: f64,
    ) -> Option<Self> {
        let n = ray_camera.norm();
        let valid = half_angle_rad > 0.0
            && half_angle_rad < std::f64::consts::FRAC_PI_2
            && n > 0.0
            && n.is_finite()
            && radius_m > 0.0
            && radius_m.is_finite();
        if !valid {
            return None;
        }
        let r_pc = ray_camera / n * (radius_m / half_angle_rad.sin());
        Some(Self {
            centre_ned_m: pose.rotation_nc * r_pc + pose.position_ned_m,
            radius_m,
        })
    }

    /// The obstacle a vision detection reports, from a camera at `pose`. Eq. 43 needs the
    /// radius, which the field's buoys do not share (three sizes), so it is measured: the
    /// fused range R_h is horizontal, so the centre is D = R_h / cos δ along the ray (δ its
    /// declination) and r = D sin θ with θ half the angular width. `None` for an unranged
    /// detection or one whose numbers make no obstacle.
    pub fn from_detection(pose: &CameraPose, detection: &VisionDetection) -> Option<Self> {
        let range = detection.range.as_ref()?.range_m;
        let ray = pose.rotation_nc * detection.ray_camera;
        let n = ray.norm();
        let cos_declination = ray.xy().norm() / n;
        let half = detection.angular_width_rad / 2.0;
        if !(range.is_finite() && range > 0.0 && cos_declination > 0.1) {
            return None;
        }
        let radius = (range / cos_declination * half.sin()).clamp(0.05, 5.0);
        Self::from_sighting(pose, &detection.ray_camera, half, radius)
    }

    /// Eq. 45: P'_k, the centre's foot on the water (north, east).
    pub fn on_water(&self) -> Vector2<f64> {
        self.centre_ned_m.xy()
    }

    /// Whether the segment from `a` to `b` may come within the radius of the centre, judged
    /// on the water plane: seen from above, the segment's line passes the centre at less than
    /// the radius (with a relative margin of 10⁻⁶ against rounding). Projecting onto the plane
    /// shortens every distance, so when this is false [`Self::blocks`] is too. `horizontal`
    /// is b − a on the plane and `length2` its squared length, which must not be 0.
    fn may_block(&self, a: &Vector3<f64>, horizontal: &Vector2<f64>, length2: f64) -> bool {
        let p = self.centre_ned_m.xy() - a.xy();
        let cross = p.x * horizontal.y - p.y * horizontal.x;
        cross * cross <= self.radius_m * self.radius_m * length2 * (1.0 + 1e-6)
    }

    /// Whether the segment from `a` to `b` comes within the radius of the centre.
    fn blocks(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let d = b - a;
        let len2 = d.norm_squared();
        let t = if len2 > 0.0 {
            ((self.centre_ned_m - a).dot(&d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a + d * t - self.centre_ned_m).norm_squared() < self.radius_m * self.radius_m
    }
}

/// One camera's view for an update: its model, its pose, what it detected.
#[derive(Debug, Clone, Copy)]
pub struct CameraView<'a> {
    /// The intrinsic model.
    pub camera: &'a SphericalCamera,
    /// Where it was.
    pub pose: CameraPose,
    /// The obstacles it reported.
    pub obstacles: &'a [Obstacle],
}

/// What one camera says about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellCase {
    /// Inside a detected obstacle's footprint (eq. 44).
    Occupied,
    /// Open water in view, nearer than any obstacle along the line of sight.
    Free,
    /// Out of view, out of range, or hidden behind an obstacle.
    Unchanged,
}

/// The cone that holds every ray a camera images, its optical axis in NED and the cosine of
/// its widest field angle (at the image corners): outside it a ray is out of view without
/// projecting. With `inner`, two cheap tests that a ray is in view.
#[derive(Debug, Clone, Copy)]
struct ViewCone {
    axis_ned: Vector3<f64>,
    cos_widest: f64,
    inner: Option<InnerView>,
}

/// Rays surely on the image (eq. 20: a ray at field angle θ, direction φ about the axis,
/// lands at θ cos φ / d_u, θ sin φ / d_v from the image centre, so it is on the image when
/// θ |cos φ| < h/2 and θ |sin φ| < v/2), each bound less [`INNER_MARGIN_RAD`]:
/// - the cone of field angles below the smaller half field of view;
/// - in camera axes, |x| / z < h/2 and |y| / z < v/2: since θ ≤ tan θ = s / z (s the ray's
///   distance from the axis), θ |cos φ| ≤ |x| / z, and likewise for y.
#[derive(Debug, Clone, Copy)]
struct InnerView {
    cos_cone: f64,
    half_fov: [f64; 2],
}

/// How far inside the image's edges the in-view shortcuts stay, rad: hundreds of times the
/// single-precision projection's error, so a ray they call in view projects into the image.
const INNER_MARGIN_RAD: f64 = 1e-3;

/// Cells nearer the camera than this are always examined: a steep ray to the water close
/// by can be in view at an azimuth beyond the wedge's when the camera is tilted, m.
pub const WEDGE_NEAR_M: f64 = 3.0;
/// The wedge's margin beyond the camera's widest field angle, for roll and pitch, rad.
pub const WEDGE_MARGIN_RAD: f64 = 0.1;

/// The horizontal wedge of azimuths a camera can see water in: about its optical axis's
/// azimuth, the widest field angle (at the image corners) plus [`WEDGE_MARGIN_RAD`] either
/// side. Two inward normals of its edges, as (north, east).
#[derive(Debug, Clone, Copy)]
struct Wedge {
    normals: [(f64, f64); 2],
}

impl Wedge {
    /// The east offsets (from the camera) of the points of the row `dn` metres north of the
    /// camera that lie in the wedge, widened by `slack` metres; `None` if none do.
    fn row(&self, dn: f64, slack: f64) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for (nn, ne) in self.normals {
            // nn·dn + ne·de ≥ -slack·|n| (the normals are unit vectors).
            let rhs = -slack - nn * dn;
            if ne.abs() < 1e-12 {
                if rhs > 0.0 {
                    return None;
                }
            } else if ne > 0.0 {
                lo = lo.max(rhs / ne);
            } else {
                hi = hi.min(rhs / ne);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Two sorted spans of indices as at most two disjoint ones.
fn merge_spans(
    a: Option<(usize, usize)>,
    b: Option<(usize, usize)>,
) -> [Option<(usize, usize)>; 2] {
    match (a, b) {
        (Some(x), Some(y)) => {
            let (x, y) = if x.0 <= y.0 { (x, y) } else { (y, x) };
            if y.0 <= x.1 + 1 {
                [Some((x.0, x.1.max(y.1))), None]
            } else {
                [Some(x), Some(y)]
            }
        }
        (x, None) | (None, x) => [x, None],
    }
}

impl CameraView<'_> {
    /// The wedge of azimuths this camera can see water in, or `None` when it is wider than
    /// about 160° (then every cell in range is examined).
    fn wedge(&self) -> Option<Wedge> {
        let axis = self.pose.rotation_nc * Vector3::z();
        if axis.xy().norm() < 0.5 {
            return None;
        }
        let cone = self.cone();
        let half = cone.cos_widest.clamp(-1.0, 1.0).acos() + WEDGE_MARGIN_RAD;
        if half > 80f64.to_radians() {
            return None;
        }
        let psi = axis.y.atan2(axis.x);
        // The left edge at ψ - half has its inward normal at ψ - half + 90°; the right edge
        // at ψ + half, at ψ + half - 90°.
        let n1 = psi - half + std::f64::consts::FRAC_PI_2;
        let n2 = psi + half - std::f64::consts::FRAC_PI_2;
        Some(Wedge {
            normals: [(n1.cos(), n1.sin()), (n2.cos(), n2.sin())],
        })
    }

    /// The outer cone only (no ray is taken as in view without projecting it).
    fn cone(&self) -> ViewCone {
        let [h, v] = self.camera.fov_rad();
        ViewCone {
            axis_ned: self.pose.rotation_nc * Vector3::z(),
            cos_widest: (h / 2.0).hypot(v / 2.0).min(std::f64::consts::PI).cos(),
            inner: None,
        }
    }

    /// [`Self::cone`] with the in-view shortcuts.
    fn cone_and_shortcuts(&self) -> ViewCone {
        let [h, v] = self.camera.fov_rad();
        let half = |f: f64| (f / 2.0 - INNER_MARGIN_RAD).max(0.0);
        ViewCone {
            inner: Some(InnerView {
                cos_cone: half(h.min(v)).min(std::f64::consts::FRAC_PI_2).cos(),
                half_fov: [half(h), half(v)],
            }),
            ..self.cone()
        }
    }

    /// The case for the water point `g` (north, east) within `max_range_m`, every ray in the
    /// outer cone projected: the plain test the update's shortcuts are checked against.
    pub fn case(&self, g: &Vector2<f64>, max_range_m: f64) -> CellCase {
        self.case_in(g, max_range_m, &self.cone(), self.obstacles)
    }

    /// [`Self::case`] with the cone precomputed and `near`, the obstacles whose footprints
    /// may hold `g` (any superset of those that do; the line of sight uses them all).
    fn case_in(
        &self,
        g: &Vector2<f64>,
        max_range_m: f64,
        cone: &ViewCone,
        near: &[Obstacle],
    ) -> CellCase {
        // Compared squared: no square root per cell and obstacle.
        if near
            .iter()
            .any(|o| (o.on_water() - g).norm_squared() < o.radius_m * o.radius_m)
        {
            return CellCase::Occupied;
        }
        let c = self.pose.position_ned_m;
        let horizontal = g - c.xy();
        let length2 = horizontal.norm_squared();
        if length2 > max_range_m * max_range_m {
            return CellCase::Unchanged;
        }
        let water = Vector3::new(g.x, g.y, 0.0);
        let to = water - c;
        let (along, distance) = (to.dot(&cone.axis_ned), to.norm());
        // Outside the cone of every imaged ray: out of view without projecting.
        if along < distance * cone.cos_widest {
            return CellCase::Unchanged;
        }
        // Where a shortcut says so, in view without projecting. Otherwise, in front of the
        // camera the single-precision projection (within 0.01 px of eq. 20's inverse)
        // decides; behind it (cameras wider than 180°) the exact one.
        let inner = cone.inner.as_ref();
        let in_view = inner.is_some_and(|s| along > distance * s.cos_cone) || {
            let in_camera = self.pose.rotation_nc.transpose() * to;
            let [x, y, z] = [in_camera.x, in_camera.y, in_camera.z];
            if inner.is_some_and(|s| x.abs() < z * s.half_fov[0] && y.abs() < z * s.half_fov[1]) {
                true
            } else if z > 0.0 {
                let c = [x as f32, y as f32, z as f32];
                self.camera.pixel_fast(c).is_some_and(|(u, v)| {
                    u >= 0.0
                        && v >= 0.0
                        && u < self.camera.width as f32
                        && v < self.camera.height as f32
                })
            } else {
                self.camera
                    .pixel(&in_camera)
                    .is_some_and(|p| self.camera.contains(p))
            }
        };
        // The line of sight, first from above (no division), then in 3-D.
        let shaded = |o: &Obstacle| {
            (length2 == 0.0 || o.may_block(&c, &horizontal, length2)) && o.blocks(&c, &water)
        };
        if !in_view || self.obstacles.iter().any(shaded) {
            return CellCase::Unchanged;
        }
        CellCase::Free
    }
}

/// Cells an update changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateCount {
    /// Cells made more occupied.
    pub occupied: usize,
    /// Cells made more free.
    pub free: usize,
}

/// Side of the blocks whose last write the grid stamps, cells.
pub const STAMP_BLOCK: usize = 32;

/// The log-odds occupancy grid.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    config: GridConfig,
    /// Cells along north and east.
    size: [usize; 2],
    /// Log-odds, row-major with north the slow index.
    cells: Vec<f32>,
    /// Writes so far (updates that changed a cell, and cells set).
    writes: u64,
    /// Per block of [`STAMP_BLOCK`]² cells (north-major), the write that last touched it.
    stamps: Vec<u64>,
}

impl OccupancyGrid {
    /// An unknown (log-odds 0) grid.
    pub fn new(config: GridConfig) -> Result<Self, String> {
        config.check()?;
        let n = |[lo, hi]: [f64; 2]| ((hi - lo) / config.resolution_m).ceil() as usize;
        let size = [n(config.north_m), n(config.east_m)];
        let blocks = size[0].div_ceil(STAMP_BLOCK) * size[1].div_ceil(STAMP_BLOCK);
        Ok(Self {
            cells: vec![0.0; size[0] * size[1]],
            size,
            config,
            writes: 0,
            stamps: vec![0; blocks],
        })
    }

    /// Writes so far: each update that changed a cell, and each cell set, counts one.
    pub fn writes(&self) -> u64 {
        self.writes
    }

    /// Per block of [`STAMP_BLOCK`]² cells (north-major, blocks along east the fast index),
    /// the [`Self::writes`] count of the last write that may have changed it.
    pub fn block_stamps(&self) -> &[u64] {
        &self.stamps
    }

    fn stamp(&mut self, rows: (usize, usize), cols: (usize, usize)) {
        self.writes += 1;
        let per_row = self.size[1].div_ceil(STAMP_BLOCK);
        for bi in rows.0 / STAMP_BLOCK..=rows.1 / STAMP_BLOCK {
            for bj in cols.0 / STAMP_BLOCK..=cols.1 / STAMP_BLOCK {
                self.stamps[bi * per_row + bj] = self.writes;
            }
        }
    }

    /// The settings.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// Cells along north and east.
    pub fn size(&self) -> [usize; 2] {
        self.size
    }

    /// The cell holding (north, east), if on the grid.
    pub fn cell_of(&self, north_m: f64, east_m: f64) -> Option<[usize; 2]> {
        let r = self.config.resolution_m;
        let i = ((north_m - self.config.north_m[0]) / r).floor();
        let j = ((east_m - self.config.east_m[0]) / r).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.size[0] && (j as usize) < self.size[1])
            .then_some([i as usize, j as usize])
    }

    /// The centre G of cell [i, j] (north, east).
    pub fn centre(&self, [i, j]: [usize; 2]) -> Vector2<f64> {
        let r = self.config.resolution_m;
        Vector2::new(
            self.config.north_m[0] + (i as f64 + 0.5) * r,
            self.config.east_m[0] + (j as f64 + 0.5) * r,
        )
    }

    /// The log-odds of cell [i, j].
    pub fn log_odds(&self, [i, j]: [usize; 2]) -> f32 {
        self.cells[i * self.size[1] + j]
    }

    /// Sets cell [i, j]'s log-odds, clamped (a map received or loaded, a hand-built scene).
    pub fn set_log_odds(&mut self, [i, j]: [usize; 2], log_odds: f32) {
        let c = &self.config;
        self.cells[i * self.size[1] + j] = log_odds.clamp(c.min_log_odds, c.max_log_odds);
        self.stamp((i, i), (j, j));
    }

    /// Sets every cell whose centre lies within `radius_m` of `centre` (north, east) to
    /// `log_odds` (a hand-built scene: a buoy mapped where it is).
    pub fn set_disc(&mut self, centre: Vector2<f64>, radius_m: f64, log_odds: f32) {
        let c = &self.config;
        let r = c.resolution_m;
        let span = |mid: f64, lo: f64, n: usize| {
            let a = ((mid - radius_m - lo) / r).floor().max(0.0) as usize;
            a.min(n)..(((mid + radius_m - lo) / r).ceil().max(0.0) as usize + 1).min(n)
        };
        let rows = span(centre.x, c.north_m[0], self.size[0]);
        let cols = span(centre.y, c.east_m[0], self.size[1]);
        for i in rows {
            for j in cols.clone() {
                if (self.centre([i, j]) - centre).norm() < radius_m {
                    self.set_log_odds([i, j], log_odds);
                }
            }
        }
    }

    /// The occupancy probability of cell [i, j].
    pub fn probability(&self, cell: [usize; 2]) -> f64 {
        1.0 / (1.0 + (-f64::from(self.log_odds(cell))).exp())
    }

    /// Every cell's log-odds, north-major.
    pub fn cells(&self) -> &[f32] {
        &self.cells
    }

    /// One camera's update of every cell within its range (Figure 14's three cases).
    pub fn update(&mut self, view: &CameraView) -> UpdateCount {
        let cfg = &self.config;
        let c = view.pose.position_ned_m.xy();
        // Every cell that can change: open water within range, and every reported
        // obstacle's footprint however far.
        let reach = view
            .obstacles
            .iter()
            .map(|o| (o.on_water() - c).norm() + o.radius_m)
            .fold(cfg.max_range_m, f64::max);
        // The cells of the square about the camera that holds its range, on the grid.
        let span = |centre: f64, lo: f64, n: usize| {
            let index =
                |v: f64| (((v - lo) / cfg.resolution_m).floor().max(0.0) as usize).min(n - 1);
            (index(centre - reach), index(centre + reach))
        };
        let (i0, i1) = span(c.x, cfg.north_m[0], self.size[0]);
        let (j0, j1) = span(c.y, cfg.east_m[0], self.size[1]);
        let (hit, miss, min, max) = (
            cfg.hit_log_odds,
            cfg.miss_log_odds,
            cfg.min_log_odds,
            cfg.max_log_odds,
        );
        let max_range = cfg.max_range_m;
        let cone = view.cone_and_shortcuts();
        let mut count = UpdateCount::default();
        let east_index = |v: f64| {
            (((v - cfg.east_m[0]) / cfg.resolution_m).floor().max(0.0) as usize)
                .min(self.size[1] - 1)
        };
        // Open water can change only inside the camera's wedge of azimuths (and near the
        // camera, where steep rays reach round it); elsewhere only obstacle footprints can.
        let wedge = view.wedge();
        let res = cfg.resolution_m;
        // The rows and columns of the cells whose log-odds changed (a cell at its clamp
        // does not change): the blocks the map link must look at again.
        let mut changed: Option<[usize; 4]> = None;
        let apply = |cells: &mut [f32],
                     i: usize,
                     j: usize,
                     near: &[Obstacle],
                     count: &mut UpdateCount,
                     changed: &mut Option<[usize; 4]>| {
            let g = Vector2::new(
                cfg.north_m[0] + (i as f64 + 0.5) * res,
                cfg.east_m[0] + (j as f64 + 0.5) * res,
            );
            let delta = match view.case_in(&g, max_range, &cone, near) {
                CellCase::Occupied => {
                    count.occupied += 1;
                    hit
                }
                CellCase::Free => {
                    count.free += 1;
                    miss
                }
                CellCase::Unchanged => return,
            };
            let cell = &mut cells[i * self.size[1] + j];
            let new = (*cell + delta).clamp(min, max);
            if new != *cell {
                *cell = new;
                *changed = Some(changed.map_or([i, i, j, j], |[a, b, c, d]| {
                    [a.min(i), b.max(i), c.min(j), d.max(j)]
                }));
            }
        };
        let mut rows: Vec<[Option<(usize, usize)>; 2]> = Vec::with_capacity(i1 + 1 - i0);
        // The obstacles whose footprints reach the row's cell centres (north within a
        // radius): exactly those that can make one of its cells occupied.
        let mut near: Vec<Obstacle> = Vec::with_capacity(view.obstacles.len());
        let near_row = |north: f64, near: &mut Vec<Obstacle>| {
            near.clear();
            near.extend(
                view.obstacles
                    .iter()
                    .filter(|o| (o.centre_ned_m.x - north).abs() < o.radius_m),
            );
        };
        for i in i0..=i1 {
            // The row's cells within reach (a cell's centre up to half a diagonal off).
            let north = cfg.north_m[0] + (i as f64 + 0.5) * res;
            near_row(north, &mut near);
            let dn = (north - c.x).abs() - res;
            let half = (reach * reach - dn.max(0.0).powi(2)).max(0.0).sqrt() + res;
            let (ja, jb) = (
                east_index(c.y - half).max(j0),
                east_index(c.y + half).min(j1),
            );
            let spans = match &wedge {
                None => [Some((ja, jb)), None],
                Some(w) => {
                    let clip = |(lo, hi): (f64, f64)| {
                        let (a, b) = (east_index(lo - res).max(ja), east_index(hi + res).min(jb));
                        (lo <= hi && a <= b).then_some((a, b))
                    };
                    let near = (WEDGE_NEAR_M * WEDGE_NEAR_M - dn.max(0.0).powi(2))
                        .max(0.0)
                        .sqrt()
                        + res;
                    let near = (dn < WEDGE_NEAR_M)
                        .then(|| clip((c.y - near, c.y + near)))
                        .flatten();
                    let inside = w
                        .row(north - c.x, res)
                        .and_then(|(lo, hi)| clip((c.y + lo, c.y + hi)));
                    merge_spans(near, inside)
                }
            };
            for (a, b) in spans.iter().flatten() {
                for j in *a..=*b {
                    apply(&mut self.cells, i, j, &near, &mut count, &mut changed);
                }
            }
            rows.push(spans);
        }
        if wedge.is_some() {
            // Footprint cells outside the rows' spans: only "occupied" can apply there.
            for o in view.obstacles {
                let p = o.on_water();
                let r = o.radius_m + res;
                let north = |v: f64| {
                    (((v - cfg.north_m[0]) / res).floor().max(0.0) as usize).min(self.size[0] - 1)
                };
                let (ia, ib) = (north(p.x - r).max(i0), north(p.x + r).min(i1));
                let (ja, jb) = (east_index(p.y - r).max(j0), east_index(p.y + r).min(j1));
                for i in ia..=ib {
                    let spans = rows[i - i0];
                    near_row(cfg.north_m[0] + (i as f64 + 0.5) * res, &mut near);
                    for j in ja..=jb {
                        let done = spans.iter().flatten().any(|(a, b)| (*a..=*b).contains(&j));
                        if !done {
                            apply(&mut self.cells, i, j, &near, &mut count, &mut changed);
                        }
                    }
                }
            }
        }
        if let Some([a, b, c, d]) = changed {
            self.stamp((a, b), (c, d));
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::camera::CameraMount;

    fn camera() -> SphericalCamera {
        SphericalCamera::with_fov(1280, 720, 110f64.to_radians())
    }

    /// A camera 1.2 m up at the origin looking north, level.
    fn pose() -> CameraPose {
        CameraPose::of(
            &CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2)),
            Vector3::zeros(),
            [0.0, 0.0, 0.0],
        )
    }

    /// What the camera would report for a sphere: its ray and half-angle.
    fn sighting(pose: &CameraPose, centre: Vector3<f64>, radius: f64) -> Obstacle {
        let to = centre - pose.position_ned_m;
        let ray = pose.rotation_nc.transpose() * to.normalize();
        let half = (radius / to.norm()).asin();
        Obstacle::from_sighting(pose, &ray, half, radius).expect("valid")
    }

    fn small() -> GridConfig {
        GridConfig {
            north_m: [-10.0, 50.0],
            east_m: [-30.0, 30.0],
            ..GridConfig::default()
        }
    }

    #[test]
    fn eq_43_puts_the_centre_where_it_is() {
        let p = pose();
        let centre = Vector3::new(12.0, -3.0, -0.1);
        let o = sighting(&p, centre, 0.5);
        assert!(
            (o.centre_ned_m - centre).norm() < 1e-9,
            "{}",
            o.centre_ned_m
        );
        assert!((o.on_water() - Vector2::new(12.0, -3.0)).norm() < 1e-9);
        assert!(Obstacle::from_sighting(&p, &Vector3::z(), 0.0, 0.5).is_none());
        assert!(Obstacle::from_sighting(&p, &Vector3::zeros(), 0.1, 0.5).is_none());
        assert!(Obstacle::from_sighting(&p, &Vector3::z(), 0.1, f64::NAN).is_none());
    }

    /// The three cases for a cell, derived independently of [`CameraView::case`]: the view by
    /// the camera model, the occlusion by marching the line of sight in 1 cm steps.
    fn reference(view: &CameraView, g: &Vector2<f64>, max_range: f64) -> CellCase {
        if view
            .obstacles
            .iter()
            .any(|o| (o.centre_ned_m.xy() - g).norm() < o.radius_m)
        {
            return CellCase::Occupied;
        }
        let c = view.pose.position_ned_m;
        let water = Vector3::new(g.x, g.y, 0.0);
        if (water.xy() - c.xy()).norm() > max_range {
            return CellCase::Unchanged;
        }
        let q = view.pose.rotation_nc.transpose() * (water - c);
        if !view
            .camera
            .pixel(&q)
            .is_some_and(|p| view.camera.contains(p))
        {
            return CellCase::Unchanged;
        }
        let steps = ((water - c).norm() / 0.01).ceil() as usize;
        for s in 0..=steps {
            let x = c + (water - c) * (s as f64 / steps as f64);
            if view
                .obstacles
                .iter()
                .any(|o| (x - o.centre_ned_m).norm() < o.radius_m - 1e-3)
            {
                return CellCase::Unchanged;
            }
        }
        CellCase::Free
    }

    fn check_every_cell(grid: &OccupancyGrid, view: &CameraView, before: &[f32]) {
        let cfg = grid.config().clone();
        let mut mismatched = Vec::new();
        for i in 0..grid.size()[0] {
            for j in 0..grid.size()[1] {
                let g = grid.centre([i, j]);
                let expected = match reference(view, &g, cfg.max_range_m) {
                    CellCase::Occupied => cfg.hit_log_odds,
                    CellCase::Free => cfg.miss_log_odds,
                    CellCase::Unchanged => 0.0,
                };
                let got = grid.log_odds([i, j]) - before[i * grid.size()[1] + j];
                // The marching reference can differ from the exact test only where the line
                // of sight grazes a sphere within a millimetre.
                if (got - expected).abs() > 1e-6 {
                    mismatched.push((i, j, got, expected));
                }
            }
        }
        assert!(
            mismatched.len() <= grid.size()[0] * grid.size()[1] / 10_000,
            "{} cells differ from the reference, e.g. {:?}",
            mismatched.len(),
            &mismatched[..mismatched.len().min(5)]
        );
    }

    /// The update over the camera's wedge changes exactly the cells a test of every cell in
    /// the grid changes, for every camera of the rig at any heading, rolled and pitched, with
    /// buoys in view and a footprint poking out of the wedge.
    #[test]
    fn the_wedge_update_equals_examining_every_cell() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let rig = crate::vision::camera::default_rig();
        let cfg = GridConfig {
            north_m: [-40.0, 40.0],
            east_m: [-40.0, 40.0],
            ..GridConfig::default()
        };
        for trial in 0..24 {
            let camera = &rig[trial % rig.len()];
            let model = camera.model();
            let rpy = [
                rng.random_range(-0.08..0.08),
                rng.random_range(-0.05..0.05),
                rng.random_range(-3.2..3.2),
            ];
            let at = Vector3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                0.0,
            );
            let pose = CameraPose::of(&camera.mount(), at, rpy);
            // Buoys at random in front of the camera, one large and near the wedge's edge.
            let axis = pose.rotation_nc * Vector3::z();
            let psi = axis.y.atan2(axis.x);
            let mut obstacles = Vec::new();
            for k in 0..4 {
                let b = psi + rng.random_range(-0.6..0.6) * camera.horizontal_fov_deg.to_radians();
                let r = rng.random_range(4.0..25.0);
                let radius = if k == 0 { 1.5 } else { 0.4 };
                let centre = Vector3::new(at.x + r * b.cos(), at.y + r * b.sin(), -0.2);
                let to = centre - pose.position_ned_m;
                let ray = pose.rotation_nc.transpose() * to.normalize();
                if let Some(o) =
                    Obstacle::from_sighting(&pose, &ray, (radius / to.norm()).asin(), radius)
                {
                    obstacles.push(o);
                }
            }
            let view = CameraView {
                camera: &model,
                pose,
                obstacles: &obstacles,
            };
            let mut grid = OccupancyGrid::new(cfg.clone()).expect("grid");
            grid.update(&view);
            let mut mismatched = 0;
            for i in 0..grid.size()[0] {
                for j in 0..grid.size()[1] {
                    let want = match view.case(&grid.centre([i, j]), cfg.max_range_m) {
                        CellCase::Occupied => cfg.hit_log_odds,
                        CellCase::Free => cfg.miss_log_odds,
                        CellCase::Unchanged => 0.0,
                    };
                    if (grid.log_odds([i, j]) - want).abs() > 1e-6 {
                        mismatched += 1;
                    }
                }
            }
            assert_eq!(mismatched, 0, "trial {trial}: {} at {rpy:?}", camera.name);
        }
    }

    #[test]
    fn one_buoy_marks_its_footprint_the_water_before_it_and_over_it_and_not_its_shadow() {
        let cam = camera();
        let p = pose();
        let buoy = sighting(&p, Vector3::new(10.0, 0.0, 0.0), 0.5);
        let view = CameraView {
            camera: &cam,
            pose: p,
            obstacles: &[buoy],
        };
        let mut grid = OccupancyGrid::new(small()).expect("grid");
        let before = grid.cells().to_vec();
        let n = grid.update(&view);
        assert!(n.occupied > 0 && n.free > 0, "{n:?}");
        let at = |north: f64, east: f64| grid.log_odds(grid.cell_of(north, east).expect("on grid"));
        let cfg = grid.config().clone();
        assert_eq!(at(10.1, 0.1), cfg.hit_log_odds, "the buoy");
        assert_eq!(at(5.1, 0.1), cfg.miss_log_odds, "water before it");
        // 4 m behind, the line of sight passes 0.34 m over the waterline: inside the buoy.
        assert_eq!(at(14.1, 0.1), 0.0, "its shadow");
        // 20 m behind, the line passes 0.8 m up, over the top: open water.
        assert_eq!(at(30.1, 0.1), cfg.miss_log_odds, "water seen over it");
        assert_eq!(at(0.1, 10.1), 0.0, "abeam, out of the forward view");
        assert_eq!(at(45.1, 0.1), 0.0, "beyond the range");
        assert_eq!(at(-5.1, 0.1), 0.0, "behind the camera");
        check_every_cell(&grid, &view, &before);
    }

    #[test]
    fn two_buoys_with_a_third_hidden_leave_the_third_unknown() {
        let cam = camera();
        let p = pose();
        // A large buoy, a small one beside it, and a small one hidden straight behind the
        // large one (vision does not report it).
        let bearing = (-1.0f64).atan2(10.0);
        let big = sighting(&p, Vector3::new(10.0, -1.0, 0.0), 0.75);
        let beside = sighting(&p, Vector3::new(10.0, 1.5, 0.0), 0.25);
        let hidden = Vector2::new(16.0 * bearing.cos(), 16.0 * bearing.sin());
        let obstacles = [big, beside];
        let view = CameraView {
            camera: &cam,
            pose: p,
            obstacles: &obstacles,
        };
        let mut grid = OccupancyGrid::new(small()).expect("grid");
        let before = grid.cells().to_vec();
        grid.update(&view);
        check_every_cell(&grid, &view, &before);
        let cfg = grid.config().clone();
        // Every cell of the hidden buoy's footprint is left as it was.
        let r = 0.25;
        let mut footprint = 0;
        for i in 0..grid.size()[0] {
            for j in 0..grid.size()[1] {
                if (grid.centre([i, j]) - hidden).norm() < r {
                    footprint += 1;
                    assert_eq!(grid.log_odds([i, j]), 0.0, "hidden buoy cell {i},{j}");
                }
            }
        }
        assert!(footprint >= 3, "{footprint}");
        // Both reported buoys are occupied, and the water between them is free.
        for o in &obstacles {
            let c = o.on_water();
            assert_eq!(
                grid.log_odds(grid.cell_of(c.x, c.y).expect("on grid")),
                cfg.hit_log_odds
            );
        }
        let between = grid.cell_of(10.0, 0.6).expect("on grid");
        assert_eq!(grid.log_odds(between), cfg.miss_log_odds);
    }

    /// The test from above never clears a line of sight that the 3-D test blocks: on random
    /// segments from a camera height to the water, past buoys placed on and near them.
    #[test]
    fn the_test_from_above_never_clears_a_blocked_line_of_sight() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut blocked, mut cleared_early) = (0, 0);
        for _ in 0..200_000 {
            let a = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                -rng.random_range(0.5..3.0),
            );
            let b = Vector3::new(
                rng.random_range(-30.0..30.0),
                rng.random_range(-30.0..30.0),
                0.0,
            );
            // A buoy somewhere along the segment, pushed off it by up to about its radius.
            let radius = rng.random_range(0.1..1.5);
            let t = rng.random_range(-0.1..1.1);
            let off = Vector3::new(
                rng.random_range(-1.5..1.5),
                rng.random_range(-1.5..1.5),
                rng.random_range(-1.0..1.0),
            ) * radius;
            let o = Obstacle {
                centre_ned_m: a + (b - a) * t + off,
                radius_m: radius,
            };
            let horizontal = (b - a).xy();
            let may = o.may_block(&a, &horizontal, horizontal.norm_squared());
            let blocks = o.blocks(&a, &b);
            assert!(may || !blocks, "{o:?} blocks {a:?} → {b:?} but was cleared");
            blocked += usize::from(blocks);
            cleared_early += usize::from(!may);
        }
        // Both outcomes occur often, so the property is exercised.
        assert!(
            blocked > 20_000 && cleared_early > 20_000,
            "{blocked} {cleared_early}"
        );
    }

    #[test]
    fn log_odds_stay_within_their_clamps() {
        let cam = camera();
        let p = pose();
        let buoy = sighting(&p, Vector3::new(10.0, 0.0, 0.0), 0.5);
        let mut grid = OccupancyGrid::new(small()).expect("grid");
        for _ in 0..1000 {
            grid.update(&CameraView {
                camera: &cam,
                pose: p,
                obstacles: &[buoy],
            });
        }
        let cfg = grid.config().clone();
        let (lo, hi) = grid
            .cells()
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
        assert_eq!(lo, cfg.min_log_odds);
        assert_eq!(hi, cfg.max_log_odds);
        // At the clamps the same view changes no cell, so it is no write and stamps nothing
        // (the map link looks again only at blocks that may have changed).
        let (writes, stamps) = (grid.writes(), grid.block_stamps().to_vec());
        grid.update(&CameraView {
            camera: &cam,
            pose: p,
            obstacles: &[buoy],
        });
        assert_eq!(grid.writes(), writes);
        assert_eq!(grid.block_stamps(), &stamps[..]);
        // The buoy moves away: its old cells turn free within a bounded number of updates.
        let cell = grid.cell_of(10.1, 0.1).expect("on grid");
        let moved = sighting(&p, Vector3::new(10.0, 5.0, 0.0), 0.5);
        let mut updates = 0;
        while grid.probability(cell) > 0.5 {
            grid.update(&CameraView {
                camera: &cam,
                pose: p,
                obstacles: &[moved],
            });
            updates += 1;
            assert!(updates <= 11, "still occupied after {updates} updates");
        }
        // Those updates changed cells, and the block holding the buoy's old cell says so.
        assert!(grid.writes() > writes);
        let per_row = grid.size()[1].div_ceil(STAMP_BLOCK);
        let block = cell[0] / STAMP_BLOCK * per_row + cell[1] / STAMP_BLOCK;
        assert!(grid.block_stamps()[block] > writes);
    }

    #[test]
    fn bad_settings_are_refused_with_a_reason() {
        let bad = [
            GridConfig {
                resolution_m: 0.0,
                ..GridConfig::default()
            },
            GridConfig {
                north_m: [5.0, -5.0],
                ..GridConfig::default()
            },
            GridConfig {
                resolution_m: 0.02,
                north_m: [-1000.0, 1000.0],
                east_m: [-1000.0, 1000.0],
                ..GridConfig::default()
            },
            GridConfig {
                miss_log_odds: 0.4,
                ..GridConfig::default()
            },
            GridConfig {
                max_range_m: f64::NAN,
                ..GridConfig::default()
            },
        ];
        for c in bad {
            let e = OccupancyGrid::new(c.clone()).expect_err("refused");
            assert!(e.starts_with("mapping"), "{e}");
        }
        let g = OccupancyGrid::new(GridConfig::default()).expect("default");
        assert_eq!(g.size(), [800, 800]);
        assert_eq!(g.cell_of(-100.0, -100.0), Some([0, 0]));
        assert_eq!(g.cell_of(99.99, 99.99), Some([799, 799]));
        assert_eq!(g.cell_of(100.0, 0.0), None);
        assert!((g.centre([0, 0]) - Vector2::new(-99.875, -99.875)).norm() < 1e-12);
    }
}
