//! One camera frame from pixels to detections (paper §2.5, Figures 11 and 12).
//!
//! 1. The sparse pass: the pattern of [`super::sampling`], rotated by the attitude, picks under
//!    1% of the pixels; each is classified through the LUT.
//! 2. The dense scan: from every sample that hit a colour of interest (and is not inside a blob
//!    already scanned), rows are scanned outward until background, classified, run-length
//!    encoded and cleaned by the run FSM; the run through the seed gives a segment (two edge
//!    points), and the blob grows row by row up and down. A few columns across the blob are
//!    scanned the same way. Patterns in the runs mark a placard (a symbol between white runs;
//!    the board's segment spans all three) and the light buoy (a lamp over a black post).
//! 3. Shape fitting: constrained RANSAC on the segments, in the level frame's azimuth and
//!    declination (where upright edges are upright and spheres round), a circle for a squat
//!    blob and an upright rectangle for a tall one; placards by their board rectangle and
//!    symbol profile.
//! 4. Range fusion of §2.5.5 from the base declination (level frame, through the attitude), the
//!    angular width and the angular height.
//! 5. LUT extension: the pixels inside a well-fitted shape, away from its edge, extend the
//!    shape's colour.
//!
//! The dense baseline ([`CameraVision::process_dense`]) classifies every pixel, labels connected
//! components, and hands each component to the same scan and fit: the same detections, at the
//! cost of touching every pixel.

use image::RgbImage;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use shared::messages::{Colour, ObjectClass, Symbol};

use super::camera::{CameraConfig, CameraMount, PixelPoint, SphericalCamera};
use super::lut::{ColourLut, Label, Learned, colour_of, label_of, yuv};
use super::range::{self, Geometry, Observation, RangeEstimate};
use super::ransac::{self, Point, Segment};
use super::runs::{PatternKind, Run, RunFilter};
use super::sampling::{RowKind, SamplePattern, SamplePixel, TargetSize, level_to_camera};

/// Rows of the sample pattern about the horizon for placards' boards.
const BOARD_ROWS: usize = 4;

/// Vision settings (the `[vision]` table of the vessel config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// The smallest object the sample pattern guarantees: width, m.
    pub target_width_m: f64,
    /// The smallest object the sample pattern guarantees: height above the water, m.
    pub target_height_m: f64,
    /// The range the guarantee holds to, m.
    pub max_range_m: f64,
    /// Attitudes the pattern covers, degrees of roll or pitch.
    pub attitude_margin_deg: f64,
    /// Runs this long or shorter are noise, pixels.
    pub noise_run_px: u32,
    /// The most RANSAC draws per shape (Algorithm 1 always makes 100; ours stop sooner on a
    /// clean blob, see [`ransac::ransac`]).
    pub ransac_iterations: usize,
    /// RANSAC inlier distance d, pixels.
    pub inlier_px: f64,
    /// Blobs with fewer rows or columns are ignored, pixels.
    pub min_blob_px: u32,
    /// 1σ of an edge position, pixels.
    pub edge_sigma_px: f64,
    /// 1σ of the attitude estimate, degrees.
    pub attitude_sigma_deg: f64,
    /// Buoy radii in use, m (the ground plane picks among them).
    pub buoy_radii_m: Vec<f64>,
    /// Totem radius and height, m.
    pub totem_radius_m: f64,
    /// Totem height above the water, m.
    pub totem_height_m: f64,
    /// A white post's radius, m (the dock's finger posts: white totems, as tall as totems).
    pub post_radius_m: f64,
    /// Placard half-width, m.
    pub placard_half_width_m: f64,
    /// Placard top edge above the water, m.
    pub placard_top_m: f64,
    /// The light buoy's lamp radius, m.
    pub lamp_radius_m: f64,
    /// The light buoy's lamp top above the water, m.
    pub lamp_top_m: f64,
    /// Detections whose shape explains fewer of their edge points are dropped.
    pub min_confidence: f64,
    /// Whether shapes extend the LUT.
    pub extend_lut: bool,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            target_width_m: 0.35,
            target_height_m: 0.3,
            max_range_m: 45.0,
            attitude_margin_deg: 10.0,
            noise_run_px: 2,
            ransac_iterations: 100,
            inlier_px: 1.5,
            min_blob_px: 3,
            edge_sigma_px: 0.5,
            attitude_sigma_deg: 0.1,
            buoy_radii_m: vec![0.25, 0.4, 0.5, 0.75],
            totem_radius_m: 0.23,
            totem_height_m: 1.0,
            post_radius_m: 0.15,
            placard_half_width_m: 0.6,
            placard_top_m: 2.0,
            lamp_radius_m: 0.2,
            lamp_top_m: 2.0,
            min_confidence: 0.6,
            extend_lut: true,
        }
    }
}

impl VisionConfig {
    /// Why these settings cannot be used, if they cannot.
    pub fn check(&self) -> Result<(), String> {
        crate::config::check_positive(
            "vision",
            &[
                ("target_width_m", self.target_width_m),
                ("target_height_m", self.target_height_m),
                ("max_range_m", self.max_range_m),
                ("inlier_px", self.inlier_px),
                ("edge_sigma_px", self.edge_sigma_px),
                ("attitude_sigma_deg", self.attitude_sigma_deg),
                ("totem_radius_m", self.totem_radius_m),
                ("totem_height_m", self.totem_height_m),
                ("post_radius_m", self.post_radius_m),
                ("placard_half_width_m", self.placard_half_width_m),
                ("placard_top_m", self.placard_top_m),
                ("lamp_radius_m", self.lamp_radius_m),
                ("lamp_top_m", self.lamp_top_m),
            ],
        )?;
        if !(0.0..=30.0).contains(&self.attitude_margin_deg) {
            return Err("vision.attitude_margin_deg must be 0-30".into());
        }
        if self.buoy_radii_m.is_empty() || self.buoy_radii_m.iter().any(|r| !(*r > 0.0 && *r < 5.0))
        {
            return Err("vision.buoy_radii_m needs radii in (0, 5) m".into());
        }
        if self.ransac_iterations == 0 || self.ransac_iterations > 10_000 {
            return Err("vision.ransac_iterations must be 1-10000".into());
        }
        if 2.0 * self.placard_half_width_m >= self.placard_top_m {
            return Err("vision.placard_top_m must exceed the placard's height".into());
        }
        Ok(())
    }

    fn geometries(&self, class: ObjectClass, colour: Colour) -> Vec<Geometry> {
        match class {
            ObjectClass::Totem if colour == Colour::White => vec![Geometry::Cylinder {
                radius_m: self.post_radius_m,
                height_m: self.totem_height_m,
            }],
            ObjectClass::Buoy => self
                .buoy_radii_m
                .iter()
                .map(|&r| Geometry::Sphere { radius_m: r })
                .collect(),
            ObjectClass::Totem => vec![Geometry::Cylinder {
                radius_m: self.totem_radius_m,
                height_m: self.totem_height_m,
            }],
            ObjectClass::Placard => vec![Geometry::Board {
                half_width_m: self.placard_half_width_m,
                bottom_m: self.placard_top_m - 2.0 * self.placard_half_width_m,
                top_m: self.placard_top_m,
            }],
            ObjectClass::LightBuoy => vec![Geometry::Cylinder {
                radius_m: self.lamp_radius_m,
                height_m: self.lamp_top_m,
            }],
            ObjectClass::Vessel | ObjectClass::Obstacle => Vec::new(),
        }
    }
}

/// A detection whose fitted shape comes this near the image's edge, or past it, is cut
/// short by it and goes unranged, pixels.
pub const TRUNCATED_MARGIN_PX: f64 = 1.5;

/// One object found in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionDetection {
    /// What it is.
    pub class: ObjectClass,
    /// Its colour (a placard's symbol colour, the light buoy's lamp).
    pub colour: Colour,
    /// A placard's symbol.
    pub symbol: Option<Symbol>,
    /// Unit ray to the object's centre, camera axes.
    pub ray_camera: Vector3<f64>,
    /// Bearing in the horizontal plane from the bow, towards starboard, rad.
    pub bearing_rad: f64,
    /// Declination of the ray to the object's base, rad.
    pub base_declination_rad: f64,
    /// Angular width, rad.
    pub angular_width_rad: f64,
    /// Angular height, rad.
    pub angular_height_rad: f64,
    /// The fused range, when ranged.
    pub range: Option<RangeEstimate>,
    /// Where in the image, pixels (u0, v0, u1, v1).
    pub bbox: (f64, f64, f64, f64),
    /// Share of edge points the fitted shape explains.
    pub confidence: f64,
}

impl VisionDetection {
    /// The wire form, for `fleet/{id}/detections`: seen by camera `camera`; placed in the
    /// vessel's NED frame when the camera's position and the vessel's heading are given
    /// (the bearing is from the bow, so the NED bearing is heading + bearing).
    pub fn to_message(
        &self,
        camera: u8,
        placed_from: Option<(shared::messages::NorthEast, f64)>,
    ) -> shared::messages::Detection {
        let range = self.range.as_ref();
        let position = match (range, placed_from) {
            (Some(r), Some((at, heading_rad))) => {
                let b = heading_rad + self.bearing_rad;
                Some(shared::messages::NorthEast {
                    north_m: at.north_m + r.range_m * b.cos(),
                    east_m: at.east_m + r.range_m * b.sin(),
                })
            }
            _ => None,
        };
        // Rounded for the link: 10 µrad is a fiftieth of a long-focus pixel, and ranges to a
        // millimetre.
        use shared::codec::{decimals, significant};
        let rad = |x| decimals(x, 5);
        shared::messages::Detection {
            class: self.class,
            colour: self.colour,
            symbol: self.symbol,
            camera,
            ray_camera: [self.ray_camera.x, self.ray_camera.y, self.ray_camera.z].map(rad),
            bearing_rad: rad(self.bearing_rad),
            base_declination_rad: rad(self.base_declination_rad),
            angular_width_rad: rad(self.angular_width_rad),
            angular_height_rad: rad(self.angular_height_rad),
            range_m: range.map(|r| decimals(r.range_m, 3)),
            range_variance_m2: range.map(|r| significant(r.variance_m2, 3)),
            position: position.map(|p| shared::messages::NorthEast {
                north_m: decimals(p.north_m, 3),
                east_m: decimals(p.east_m, 3),
            }),
            confidence: decimals(self.confidence, 3),
        }
    }
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameResult {
    /// The detections.
    pub detections: Vec<VisionDetection>,
    /// Pixels the sparse pass sampled.
    pub sampled_px: usize,
    /// Pixels classified in all (samples and dense scans, or every pixel for the baseline).
    pub classified_px: usize,
    /// Cells the LUT gained.
    pub lut_cells_added: usize,
    /// Cells the LUT gave back to the background.
    pub lut_cells_removed: usize,
}

/// A blob found by the dense scan.
#[derive(Debug, Clone, Default)]
struct Blob {
    label: Label,
    rows: Vec<Segment>,
    columns: Vec<Segment>,
    /// Symbol runs inside white rows: (label, segment).
    symbols: Vec<(Label, Segment)>,
    /// Where a lamp's post ends below it, per column that showed the pattern (v).
    post_bottoms: Vec<f64>,
    /// What else the scan covered (a lamp's post), so its samples do not seed again.
    covers: Option<(f64, f64, f64, f64)>,
}

impl Blob {
    fn bbox(&self) -> (f64, f64, f64, f64) {
        Self::extent(self.rows.iter().chain(&self.columns))
    }

    /// The box around some segments. The comparisons are written out: each is one
    /// instruction, where `f64::min`'s care for a NaN (which no edge point is) takes several,
    /// and they pass a NaN over as it does.
    fn extent<'a>(segments: impl Iterator<Item = &'a Segment>) -> (f64, f64, f64, f64) {
        let lower = |a: f64, x: f64| if x < a { x } else { a };
        let upper = |a: f64, x: f64| if x > a { x } else { a };
        segments.fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(u0, v0, u1, v1), s| {
                (
                    lower(lower(u0, s.a.x), s.b.x),
                    lower(lower(v0, s.a.y), s.b.y),
                    upper(upper(u1, s.a.x), s.b.x),
                    upper(upper(v1, s.a.y), s.b.y),
                )
            },
        )
    }
}

/// The frame shapes are fitted in: the level frame's azimuth and declination, in units of the
/// camera's angular pixel pitch (so inlier distances stay in pixels). There an upright edge is
/// a line of constant azimuth and a sphere a circle wherever they are in the image; in the
/// image itself the equidistant lens curves upright edges and stretches spheres off the axis
/// (by up to 14% at the wide cameras' edges), and the camera's roll tilts both.
///
/// A blob's edge points go into this frame through a polynomial in the image coordinates,
/// least-squares fitted to the exact map at Chebyshev-Lobatto nodes over the blob's box: the
/// exact map (eq. 20, a rotation, atan2 and asin per point) doubled the cost of a frame. The
/// degree is the lowest of [`LEVEL_FRAME_FITS`] that holds for a box of that size: a
/// quadratic on 3 × 3 nodes up to 64 px, a cubic on 4 × 4 up to 160 px, a quartic on 5 × 5
/// beyond. Until 2026-12-25 every box had the quartic: its 25 exact projections, and its 15
/// terms for each edge point, were two fifths of the fits' time, for blobs that are mostly
/// small. The test `the_level_frame_polynomial_is_within_a_tenth_of_a_pixel` bounds the
/// error of any box (a cubic on equally spaced nodes was 0.19 px out in a wide camera's
/// corner).
#[derive(Debug, Clone, Copy)]
struct LevelFrame {
    camera: SphericalCamera,
    /// R_c^L.
    r_cl: Matrix3<f64>,
    pitch_rad: f64,
    /// The box's centre and half-sizes (u, v) the polynomial is written in.
    centre: Point,
    scale: (f64, f64),
    /// How many of the monomials (1, x, y, x², xy, y², …, y⁴) the polynomial has.
    terms: usize,
    /// Per output coordinate, the coefficients of those monomials (zero beyond `terms`).
    poly: [[f64; 15]; 2],
}

/// A least-squares fit of a polynomial of total degree `degree` at the n × n
/// Chebyshev-Lobatto nodes on [−1, 1]² (denser towards the ends: the fit's error is largest at
/// the box's corners, where equally spaced nodes leave it twice as large).
struct LevelFrameFit {
    /// The largest side, px, of a box this fit is used for.
    max_side_px: f64,
    nodes: Vec<f64>,
    terms: usize,
    /// (AᵀA)⁻¹Aᵀ, `terms` rows by n² columns: in coordinates normalised to the box's
    /// half-sizes the nodes are the same for every box, so this is worked out once (inverting
    /// AᵀA per blob was a tenth of a frame's time).
    solve: nalgebra::DMatrix<f64>,
}

impl LevelFrameFit {
    fn new(degree: usize, max_side_px: f64) -> Self {
        let n = degree + 1;
        let nodes: Vec<f64> = (0..n)
            .map(|k| -(std::f64::consts::PI * k as f64 / (n - 1) as f64).cos())
            .collect();
        let terms = (degree + 1) * (degree + 2) / 2;
        let mut a = nalgebra::DMatrix::<f64>::zeros(n * n, terms);
        for (i, x) in nodes.iter().enumerate() {
            for (j, y) in nodes.iter().enumerate() {
                for (t, m) in monomials(*x, *y).iter().take(terms).enumerate() {
                    a[(n * i + j, t)] = *m;
                }
            }
        }
        let solve = (a.transpose() * &a)
            .try_inverse()
            .expect("a polynomial of degree n - 1 is determined by an n × n grid of nodes")
            * a.transpose();
        Self {
            max_side_px,
            nodes,
            terms,
            solve,
        }
    }
}

/// The fits a blob's level frame may use, lowest degree first; the last is used for any box.
/// Each is used up to the side where its largest error, over boxes in the corners of a 110°
/// camera rolled and pitched up to 10°, was under 0.04 px: a quadratic was 0.03 px out at
/// 64 px and 0.08 at 96, a cubic 0.04 px at 160 and 0.11 at 224, the quartic 0.06 px at
/// 320 (an affine map was 0.06 px out at 16 px already). The test
/// `each_level_frame_fit_holds_to_its_largest_box_in_a_wide_cameras_corners` keeps them.
static LEVEL_FRAME_FITS: std::sync::LazyLock<[LevelFrameFit; 3]> = std::sync::LazyLock::new(|| {
    [
        LevelFrameFit::new(2, 64.0),
        LevelFrameFit::new(3, 160.0),
        LevelFrameFit::new(4, f64::INFINITY),
    ]
});

/// The monomials of degree 0 to 4 at (x, y): 1, x, y, x², xy, y², …, y⁴.
fn monomials(x: f64, y: f64) -> [f64; 15] {
    let (x2, y2) = (x * x, y * y);
    [
        1.0,
        x,
        y,
        x2,
        x * y,
        y2,
        x2 * x,
        x2 * y,
        x * y2,
        y2 * y,
        x2 * x2,
        x2 * x * y,
        x2 * y2,
        x * y2 * y,
        y2 * y2,
    ]
}

impl LevelFrame {
    /// The frame for a blob in the box (u0, v0, u1, v1).
    fn new(
        camera: SphericalCamera,
        r_cl: Matrix3<f64>,
        (u0, v0, u1, v1): (f64, f64, f64, f64),
    ) -> Self {
        let side = (u1 - u0).max(v1 - v0);
        let fits = &*LEVEL_FRAME_FITS;
        let fit = fits
            .iter()
            .find(|f| side <= f.max_side_px)
            .unwrap_or(&fits[fits.len() - 1]);
        Self::with_fit(camera, r_cl, (u0, v0, u1, v1), fit)
    }

    /// The frame for a blob in the box (u0, v0, u1, v1), by `fit`.
    fn with_fit(
        camera: SphericalCamera,
        r_cl: Matrix3<f64>,
        (u0, v0, u1, v1): (f64, f64, f64, f64),
        fit: &LevelFrameFit,
    ) -> Self {
        let mut frame = Self {
            camera,
            r_cl,
            pitch_rad: camera.pitch_rad[0],
            centre: Point::new((u0 + u1) / 2.0, (v0 + v1) / 2.0),
            scale: (((u1 - u0) / 2.0).max(0.5), ((v1 - v0) / 2.0).max(0.5)),
            terms: fit.terms,
            poly: [[0.0; 15]; 2],
        };
        let n = fit.nodes.len();
        let mut exact = [[0.0; 25]; 2];
        for (i, x) in fit.nodes.iter().enumerate() {
            for (j, y) in fit.nodes.iter().enumerate() {
                let p = Point::new(
                    frame.centre.x + frame.scale.0 * x,
                    frame.centre.y + frame.scale.1 * y,
                );
                let e = frame.exact(&p);
                exact[0][n * i + j] = e.x;
                exact[1][n * i + j] = e.y;
            }
        }
        for (poly, values) in frame.poly.iter_mut().zip(&exact) {
            for (t, c) in poly.iter_mut().take(fit.terms).enumerate() {
                *c = (0..n * n).map(|k| fit.solve[(t, k)] * values[k]).sum();
            }
        }
        frame
    }

    /// Image point to level-frame (azimuth, declination) / pitch, exactly.
    fn exact(&self, p: &Point) -> Point {
        let l = self.r_cl.transpose() * self.camera.ray(PixelPoint { u: p.x, v: p.y });
        Point::new(
            l.x.atan2(l.z) / self.pitch_rad,
            l.y.clamp(-1.0, 1.0).asin() / self.pitch_rad,
        )
    }

    /// Image point to level-frame (azimuth, declination) / pitch, by the polynomial.
    fn upright(&self, p: &Point) -> Point {
        let m = monomials(
            (p.x - self.centre.x) / self.scale.0,
            (p.y - self.centre.y) / self.scale.1,
        );
        // Both coordinates in one pass over the monomials, side by side.
        let (x, y) = m[..self.terms]
            .iter()
            .zip(&self.poly[0])
            .zip(&self.poly[1])
            .fold((0.0, 0.0), |(x, y), ((m, c0), c1)| (x + c0 * m, y + c1 * m));
        Point::new(x, y)
    }

    /// The azimuth and declination, rad, of a level-frame point.
    fn angles(&self, p: &Point) -> (f64, f64) {
        (p.x * self.pitch_rad, p.y * self.pitch_rad)
    }

    /// The unit ray, in camera axes, through a level-frame point, exactly.
    fn ray(&self, p: &Point) -> Vector3<f64> {
        let (a, d) = self.angles(p);
        let (sin_d, cos_d) = d.sin_cos();
        let (sin_a, cos_a) = a.sin_cos();
        self.r_cl * Vector3::new(cos_d * sin_a, sin_d, cos_d * cos_a)
    }

    /// Level-frame point back to the image, exactly.
    fn image(&self, p: &Point) -> Point {
        self.camera
            .pixel(&self.ray(p))
            .map_or(*p, |q| Point::new(q.u, q.v))
    }
}

/// The blobs a frame's scan has found so far, and their boxes: every labelled sample is
/// looked up in them, and a box measured afresh for each (its blob's every row and column)
/// was a twentieth of a frame's time.
#[derive(Default)]
struct Found {
    blobs: Vec<Blob>,
    boxes: Vec<(f64, f64, f64, f64)>,
}

impl Found {
    fn push(&mut self, b: Blob) {
        self.boxes.push(b.bbox());
        self.blobs.push(b);
    }

    /// A post, which may join one found before ([`add_post`]).
    fn push_post(&mut self, posts: &mut Vec<usize>, b: Blob) {
        add_post(&mut self.blobs, posts, b);
        self.boxes = self.blobs.iter().map(Blob::bbox).collect();
    }

    /// Whether a blob of `label` already covers (u, v), or (for black) a lamp's post does: a
    /// sample of another colour there (a buoy in front of a board, a buoy on speckled water,
    /// a board behind a red disc that a black buoy below it made a lamp candidate) is still
    /// scanned.
    fn inside_any(&self, u: i32, v: i32, label: Label) -> bool {
        let (u, v) = (f64::from(u), f64::from(v));
        let within = |(u0, v0, u1, v1): (f64, f64, f64, f64)| {
            u >= u0 - 2.0 && u <= u1 + 2.0 && v >= v0 - 2.0 && v <= v1 + 2.0
        };
        let black = label_of(Colour::Black);
        self.blobs.iter().zip(&self.boxes).any(|(b, bbox)| {
            b.label == label && within(*bbox) || label == black && b.covers.is_some_and(within)
        })
    }
}

/// The runs from `seed` (of label `seed_label`) each way, as [`Classifier::line_runs`]
/// describes, into `runs` (emptied first): `left` gives the labels of the pixels before the
/// seed, nearest first, `right` those after it; each is read only while the line goes on.
/// How many pixels the runs cover. Generic, so each kind of classifier gets its own loop with
/// the look-up inlined, over a slice of pixels with no bounds check a pixel.
#[inline(always)]
fn walk_line(
    runs: &mut Vec<Run>,
    seed_label: Label,
    seed: i32,
    left: impl Iterator<Item = Label>,
    right: impl Iterator<Item = Label>,
    goes_on: &[bool; 256],
    gap: i32,
) -> i32 {
    runs.clear();
    let gap = gap.max(0) as u32;
    let seed_run = Run {
        label: seed_label,
        start: seed as u32,
        len: 1,
    };
    // Leftwards (upwards) first: the runs come out last first, and are turned round.
    let farthest = walk_side(runs, seed_run, left, true, goes_on, gap);
    runs.push(farthest);
    runs.reverse();
    // Then rightwards (downwards), growing the seed's run, now the last.
    let seed_run = runs.pop().expect("the seed's run");
    let last = walk_side(runs, seed_run, right, false, goes_on, gap);
    runs.push(last);
    (last.end() - runs[0].start) as i32
}

/// One side of [`walk_line`]: grow `run` over `pixels` (the labels beyond its start if
/// `backwards`, else beyond its end, nearest first) and go on with the runs after it, each
/// pushed onto `runs` when the next begins, until `gap` pixels in a row that do not go on have
/// been read (the seed, where the line starts, is not one of them) or the pixels end. The run
/// that was growing then is returned, not pushed.
///
/// A run grows in a loop of its own that compares each pixel's label with the run's and does
/// nothing else: through a blob (most of a line) no pixel needs more. How many pixels of a run
/// that does not go on may still be read is worked out once, when it begins.
#[inline(always)]
fn walk_side(
    runs: &mut Vec<Run>,
    mut run: Run,
    mut pixels: impl Iterator<Item = Label>,
    backwards: bool,
    goes_on: &[bool; 256],
    gap: u32,
) -> Run {
    // Pixels in a row that do not go on, read before the run began; the run's pixels read.
    let (mut quiet, mut read) = (0u32, 0u32);
    loop {
        let on = goes_on[usize::from(run.label)];
        let room = if on {
            u32::MAX
        } else {
            gap.saturating_sub(quiet + read)
        };
        let (mut grown, mut next) = (0u32, None);
        while grown < room {
            match pixels.next() {
                Some(l) if l == run.label => grown += 1,
                other => {
                    next = other;
                    break;
                }
            }
        }
        run.len += grown;
        if backwards {
            run.start -= grown;
        }
        let Some(label) = next else { return run };
        quiet = if on { 0 } else { quiet + read + grown };
        let start = if backwards { run.start - 1 } else { run.end() };
        runs.push(run);
        run = Run {
            label,
            start,
            len: 1,
        };
        read = 1;
    }
}

/// Where a scan line's pixels are in a row-major buffer (the image's pixels or the dense
/// pass's labels): the seed's, and the ranges before and after it, of which every `stride`-th
/// is on the line.
struct LineSpan {
    seed: i32,
    at_seed: usize,
    before: std::ops::Range<usize>,
    after: std::ops::Range<usize>,
    stride: usize,
}

impl LineSpan {
    /// [`walk_line`] over `values`, each labelled by `label`. Along a row (stride 1) the
    /// pixels are adjacent and the walk is a plain slice's, without the step.
    #[inline(always)]
    fn walk<T>(
        &self,
        runs: &mut Vec<Run>,
        values: &[T],
        label: impl Fn(&T) -> Label + Copy,
        goes_on: &[bool; 256],
        gap: i32,
    ) -> i32 {
        let (before, after) = (&values[self.before.clone()], &values[self.after.clone()]);
        let seed_label = label(&values[self.at_seed]);
        if self.stride == 1 {
            let (left, right) = (before.iter().rev().map(label), after.iter().map(label));
            walk_line(runs, seed_label, self.seed, left, right, goes_on, gap)
        } else {
            let left = before.iter().rev().step_by(self.stride).map(label);
            let right = after.iter().step_by(self.stride).map(label);
            walk_line(runs, seed_label, self.seed, left, right, goes_on, gap)
        }
    }
}

/// Counts pixel classifications.
struct Classifier<'a> {
    image: &'a RgbImage,
    lut: &'a ColourLut,
    dense: Option<&'a [Label]>,
    count: std::cell::Cell<usize>,
    /// While a board is probed for around a symbol (or a lamp above its post): inside the
    /// probe's window, the pixels the table leaves unlabelled or gives the probe's label have
    /// that label if they are close to the probe's colour and are unlabelled if not (the sky
    /// beside a board can be white to the table); the window's outside is unlabelled.
    probe: Option<ColourProbe>,
    /// The buffer a scanned line's runs go into, lent to one line at a time.
    runs: std::cell::Cell<Vec<Run>>,
}

/// A colour the table does not hold, seen around or above something it does (a board round
/// its symbol, a lamp on its post), the label it stands for, and the window the object must
/// lie in.
#[derive(Debug, Clone, Copy)]
struct ColourProbe {
    yuv: [i32; 3],
    tolerance: [i32; 3],
    label: Label,
    window: (i32, i32, i32, i32),
}

impl ColourProbe {
    fn matches(&self, yuv: [u8; 3]) -> bool {
        yuv.iter()
            .zip(self.yuv)
            .zip(self.tolerance)
            .all(|((x, r), t)| (i32::from(*x) - r).abs() <= t)
    }

    /// Whether the object it found ends inside its window.
    fn holds(&self, (u0, v0, u1, v1): (f64, f64, f64, f64)) -> bool {
        let (wu0, wv0, wu1, wv1) = self.window;
        u0 > f64::from(wu0) + 1.0
            && v0 > f64::from(wv0) + 1.0
            && u1 < f64::from(wu1)
            && v1 < f64::from(wv1)
    }
}

impl<'a> Classifier<'a> {
    /// A classifier of `image` through `lut` (or, in the dense pass, its labels).
    fn new(image: &'a RgbImage, lut: &'a ColourLut, dense: Option<&'a [Label]>) -> Self {
        Self {
            image,
            lut,
            dense,
            count: std::cell::Cell::new(0),
            probe: None,
            runs: Default::default(),
        }
    }

    /// The label of (u, v). Inlined into every scan: a call per pixel cost as much as the
    /// table look-up; the probe's path is out of line.
    #[inline(always)]
    fn at(&self, u: i32, v: i32) -> Label {
        let label = self.label_at(u, v);
        match &self.probe {
            None => label,
            Some(probe) => self.probed(probe, u, v, label),
        }
    }

    /// The label of (u, v), which the table gives as `label`, under `probe`.
    #[inline(never)]
    fn probed(&self, probe: &ColourProbe, u: i32, v: i32, label: Label) -> Label {
        let (u0, v0, u1, v1) = probe.window;
        if u < u0 || u > u1 || v < v0 || v > v1 {
            0
        } else if (label == 0 || label == probe.label)
            && probe.matches(yuv(self.image.get_pixel(u as u32, v as u32).0))
        {
            probe.label
        } else if label == probe.label {
            0
        } else {
            label
        }
    }

    /// The image's pixels, row-major, as RGB arrays (one bounds check where an index is
    /// taken, none a channel).
    fn pixels(&self) -> &'a [[u8; 3]] {
        self.image.as_raw().as_chunks::<3>().0
    }

    /// The pixels `pattern` samples at attitude (roll, pitch) that the table labels, with
    /// their labels, and how many it sampled (each counted as classified).
    fn labelled_samples(
        &self,
        pattern: &SamplePattern,
        camera: &SphericalCamera,
        mount: &CameraMount,
        (roll_rad, pitch_rad): (f64, f64),
    ) -> (Vec<(SamplePixel, Label)>, usize) {
        let pixels = self.pixels();
        let (w, lut) = (self.image.width() as usize, self.lut);
        let (mut labelled, mut sampled) = (Vec::new(), 0);
        let at = |s: &SamplePixel| s.v as usize * w + s.u as usize;
        // Each sample's pixel is read a chunk of rays before it is classified (its first byte,
        // into a sum nothing waits on), so its cache line is on its way: on a frame not in the
        // cache, a fifth off the samples' time (bench, 2026-12-25). Reading a chunk's pixels
        // just before classifying that same chunk saved nothing.
        let mut touched = 0u8;
        pattern.for_each_pixel(
            camera,
            mount,
            roll_rad,
            pitch_rad,
            |s| touched ^= pixels[at(s)][0],
            |s| {
                sampled += 1;
                let label = lut.classify(pixels[at(&s)]);
                if label != 0 {
                    labelled.push((s, label));
                }
            },
        );
        std::hint::black_box(touched);
        self.count.set(self.count.get() + sampled);
        (labelled, sampled)
    }

    /// Read one byte of every `step`-th pixel of the line at `fixed` (a row's v, or a
    /// column's u) from `from` to `to` (inclusive) that is on the image, so their cache lines
    /// are on their way before the line is classified. Loads with nothing waiting on them are
    /// in flight dozens at a time; the classification that follows, each load feeding a table
    /// look-up and a branch, keeps only a few. On a frame not in the cache (a camera's frame
    /// is not) this hides most of the wait. The line is clipped to the image once, and walked
    /// by a plain index (a range's `step_by` cost five times the loads).
    fn touch_line(&self, fixed: i32, from: i32, to: i32, along_row: bool, step: usize) {
        // The dense pass reads its labels, not the image.
        if self.dense.is_some() {
            return;
        }
        let (w, h) = (self.image.width() as i32, self.image.height() as i32);
        let (across, along) = if along_row { (h, w) } else { (w, h) };
        let (from, to) = (from.max(0), to.min(along - 1));
        if fixed < 0 || fixed >= across || to < from {
            return;
        }
        let (fixed, from, w) = (fixed as usize, from as usize, w as usize);
        let (mut at, stride) = if along_row {
            (fixed * w + from, step)
        } else {
            (from * w + fixed, step * w)
        };
        let raw = self.image.as_raw();
        let mut sum = 0u32;
        for _ in 0..=(to as usize - from) / step {
            sum = sum.wrapping_add(u32::from(raw.get(3 * at).copied().unwrap_or(0)));
            at += stride;
        }
        std::hint::black_box(sum);
    }

    /// A classifier of the same image and table that applies `probe`; what it classifies is
    /// added to this one's count by the caller.
    fn probing(&self, probe: ColourProbe) -> Self {
        Self {
            probe: Some(probe),
            ..Self::new(self.image, self.lut, self.dense)
        }
    }

    #[inline(always)]
    fn label_at(&self, u: i32, v: i32) -> Label {
        let w = self.image.width() as i32;
        if let Some(d) = self.dense {
            return d[(v * w + u) as usize];
        }
        self.count.set(self.count.get() + 1);
        debug_assert!(u >= 0 && v >= 0 && u < w && v < self.image.height() as i32);
        // One bounds check on the raw buffer, where `get_pixel` checks each coordinate and
        // then the slice (as the dense pass indexes its labels).
        self.lut.classify(self.pixels()[(v * w + u) as usize])
    }

    /// The runs of the line through `seed` at `fixed` (along u for a row, v for a column), in
    /// order, into `runs`: from the seed each way until `gap` pixels in a row whose label `goes_on` does
    /// not hold, the image's edge, or [`MAX_SCAN_PX`] from the seed. The pixels go straight
    /// into runs, in one loop per way for each kind of classifier (the table's, the dense
    /// labels, a probe's), so the loop a pixel takes has no branch but the line's own.
    fn line_runs(
        &self,
        runs: &mut Vec<Run>,
        fixed: i32,
        seed: i32,
        along_row: bool,
        goes_on: &[bool; 256],
        gap: i32,
    ) {
        let (w, h) = (self.image.width() as usize, self.image.height() as usize);
        let limit = if along_row { w } else { h } as i32;
        // The pixels the line may cover: from `first` to `last`, the seed between.
        let (first, last) = (
            (seed - MAX_SCAN_PX).max(0),
            (seed + MAX_SCAN_PX).min(limit - 1),
        );
        let (fixed, seed_u, first_u, last_u) =
            (fixed as usize, seed as usize, first as usize, last as usize);
        // Index of the line's pixel k in a row-major image, and the step from one to the next.
        let (base, stride) = if along_row {
            (fixed * w, 1)
        } else {
            (fixed, w)
        };
        let at = move |k: usize| base + k * stride;
        // The line's pixels before the seed, `at(first)..=at(seed - 1)`, and after it,
        // `at(seed + 1)..=at(last)`, are every `stride`-th of these.
        let before = if seed_u > first_u {
            at(first_u)..at(seed_u - 1) + 1
        } else {
            0..0
        };
        let after = if last_u > seed_u {
            at(seed_u + 1)..at(last_u) + 1
        } else {
            0..0
        };
        let line = LineSpan {
            seed,
            at_seed: at(seed_u),
            before,
            after,
            stride,
        };
        match (self.dense, &self.probe) {
            (Some(d), None) => {
                line.walk(runs, d, |l| *l, goes_on, gap);
            }
            (None, None) => {
                let lut = self.lut;
                let walked = line.walk(runs, self.pixels(), |p| lut.classify(*p), goes_on, gap);
                self.count.set(self.count.get() + walked as usize);
            }
            // The probe's labels, pixel by pixel (each counted by `at`).
            (_, Some(_)) => {
                let label = |k: i32| {
                    if along_row {
                        self.at(k, fixed as i32)
                    } else {
                        self.at(fixed as i32, k)
                    }
                };
                walk_line(
                    runs,
                    label(seed),
                    seed,
                    (first..seed).rev().map(label),
                    (seed + 1..=last).map(label),
                    goes_on,
                    gap,
                );
            }
        }
    }

    /// How far white goes from (u, v) in steps of (du, dv), up to `limit` pixels, bridging
    /// gaps of up to [`POST_GAP_PX`]: the last white pixel's distance (0 if none), and how
    /// many of the pixels up to it are white. It stops early where under [`POST_SOLID`] of
    /// them are (speckle, not a post).
    fn white_reach(&self, u: i32, v: i32, (du, dv): (i32, i32), limit: i32) -> (i32, i32) {
        let (w, h) = (self.image.width() as i32, self.image.height() as i32);
        let white = label_of(Colour::White);
        let (mut k, mut last, mut quiet, mut solid) = (0, 0, 0, 0);
        while quiet <= POST_GAP_PX && k < limit {
            k += 1;
            let (x, y) = (u + du * k, v + dv * k);
            if x < 0 || y < 0 || x >= w || y >= h {
                break;
            }
            if self.at(x, y) == white {
                (last, quiet, solid) = (k, 0, solid + 1);
                continue;
            }
            quiet += 1;
            if k >= 2 * POST_MIN_PX && f64::from(solid) < POST_SOLID * f64::from(k) {
                break;
            }
        }
        (last, solid)
    }

    /// The white run along row `v` through (u, v), if (u, v) is white and the run solid
    /// ([`POST_SOLID`]) and at most [`POST_MAX_PX`] wide: its first and last pixel.
    fn white_run(&self, u: i32, v: i32) -> Option<(i32, i32)> {
        self.white_extent(u, v)
            .and_then(|(lo, hi, post)| post.then_some((lo, hi)))
    }

    /// How far the white along row `v` runs from (u, v), if (u, v) is white: its first and
    /// last pixel, and whether it is solid ([`POST_SOLID`]) and under [`POST_MAX_PX`] wide.
    fn white_extent(&self, u: i32, v: i32) -> Option<(i32, i32, bool)> {
        let w = self.image.width() as i32;
        if !(0..w).contains(&u) || self.at(u, v) != label_of(Colour::White) {
            return None;
        }
        let (left, a) = self.white_reach(u, v, (-1, 0), POST_MAX_PX);
        let (right, b) = self.white_reach(u, v, (1, 0), POST_MAX_PX - left);
        let wide = left + right + 1;
        let post = wide < POST_MAX_PX && f64::from(a + b + 1) >= POST_SOLID * f64::from(wide);
        Some((u - left, u + right, post))
    }

    /// How far solid white goes up and down from (u, v), up to `limit` pixels in all.
    fn white_height(&self, u: i32, v: i32, limit: i32) -> (i32, i32) {
        let (up, _) = self.white_reach(u, v, (0, -1), limit);
        let (down, _) = self.white_reach(u, v, (0, 1), limit - up);
        (up, down)
    }

    /// A white post through (u, v), met by a ground row: white at least [`POST_MIN_PX`] and
    /// under [`POST_MAX_PX`] wide, no symbol colour beside it (that is a board's margin), and
    /// as tall as [`POST_MIN_ASPECT`] times its width. Its rows go up and down from the seed
    /// while each overlaps the last and stays within [`POST_SPREAD`] of the seed's width:
    /// a wider one has run out into speckled water (the board's scan, which bridges wider
    /// gaps, grew a post's rows 300 px across it), and is skipped, as is a row with no white
    /// there, up to [`POST_GAP_PX`] of them in a row (a scan that stopped at the first such
    /// row found the lower half of a post, and another seed its whole, ranged 15% apart).
    /// Columns at eighths of the seed row.
    ///
    /// Not a post: `Err` with the box of white it measured, if it got that far (later seeds
    /// in it need not be tried: a WAM-V's grey hull holds dozens).
    fn scan_post(&self, u: i32, v: i32) -> Result<Blob, Option<(i32, i32, i32, i32)>> {
        let (w, h) = (self.image.width() as i32, self.image.height() as i32);
        // Cheapest first: the white at the seed is as tall as the shortest post is.
        let (up, down) = self.white_height(u, v, POST_MIN_TALL_PX);
        if up + down + 1 < POST_MIN_TALL_PX {
            return Err(None);
        }
        let (lo, hi, post) = self.white_extent(u, v).ok_or(None)?;
        let measured = Some((lo, v - up, hi, v + down));
        let wide = hi - lo + 1;
        if !post || wide < POST_MIN_PX {
            return Err(measured);
        }
        let signal = signal_labels();
        let beside = |x: i32| (0..w).contains(&x) && signal.contains(&self.at(x, v));
        if (1..=POST_GAP_PX + 1).any(|k| beside(lo - k) || beside(hi + k)) {
            return Err(measured);
        }
        let tall = (POST_MIN_ASPECT * wide).max(POST_MIN_TALL_PX);
        let (up, down) = self.white_height(u, v, tall);
        if up + down + 1 < tall {
            return Err(Some((lo, v - up, hi, v + down)));
        }
        let row = |(a, b): (i32, i32), y: i32| Segment {
            a: Point::new(f64::from(a), f64::from(y) + 0.5),
            b: Point::new(f64::from(b + 1), f64::from(y) + 0.5),
        };
        let mut blob = Blob {
            label: label_of(Colour::White),
            rows: vec![row((lo, hi), v)],
            ..Blob::default()
        };
        let widest = f64::from(wide) * POST_SPREAD;
        for dir in [-1, 1] {
            let (mut a, mut b) = (lo, hi);
            let (mut y, mut missed) = (v + dir, 0);
            // Up to POST_GAP_PX rows in a row may be missing or too wide (run out into
            // speckle): those are skipped, not the end of the post.
            while (0..h).contains(&y) && missed <= POST_GAP_PX {
                let quarter = (b - a) / 4;
                let run = [(a + b) / 2, a + quarter, b - quarter]
                    .into_iter()
                    .find_map(|x| self.white_run(x, y))
                    .filter(|&(ra, rb)| f64::from(rb - ra + 1) <= widest && rb >= a && ra <= b);
                y += dir;
                let Some((ra, rb)) = run else {
                    missed += 1;
                    continue;
                };
                blob.rows.push(row((ra, rb), y - dir));
                (a, b, missed) = (ra, rb, 0);
            }
        }
        // Columns no longer than the rows reach, and a few pixels.
        let (_, top, _, bottom) = blob.bbox();
        let (above, below) = (v - top as i32 + 3, bottom as i32 - v + 3);
        for k in 1..8 {
            let x = lo + wide * k / 8;
            if self.at(x, v) == blob.label {
                let (up, _) = self.white_reach(x, v, (0, -1), above);
                let (down, _) = self.white_reach(x, v, (0, 1), below);
                blob.columns.push(Segment {
                    a: Point::new(f64::from(x) + 0.5, f64::from(v - up)),
                    b: Point::new(f64::from(x) + 0.5, f64::from(v + down + 1)),
                });
            }
        }
        if post_shaped(&blob) {
            return Ok(blob);
        }
        let (a, t, b, bt) = blob.bbox();
        Err(Some((a as i32, t as i32, b as i32, bt as i32)))
    }
}

/// A camera's vision: its model, mount, sample pattern and run filter.
#[derive(Debug, Clone)]
pub struct CameraVision {
    /// The camera.
    pub camera: SphericalCamera,
    /// Its mount.
    pub mount: CameraMount,
    /// The sample pattern.
    pub pattern: SamplePattern,
    filter: RunFilter,
    config: VisionConfig,
    mount_yaw_rad: f64,
    /// Per target label, the labels a scan line for it goes on through: the target and what a
    /// pattern could pair it with (a symbol on a board, a lamp on its post).
    goes_on: Vec<[bool; 256]>,
}

/// What a scanned line says about its target: the run through the seed (for white, the whole
/// board where a symbol is on it), and what the patterns found beside it.
struct Line {
    target: Run,
    /// Along a board's white: the symbol run on it.
    symbol: Option<Run>,
    /// Down a lamp's column: where the black post below it ends.
    post_bottom: Option<u32>,
}

impl CameraVision {
    /// Vision for a configured camera.
    pub fn new(camera: &CameraConfig, config: &VisionConfig) -> Self {
        let model = camera.model();
        let mount = camera.mount();
        let pattern = SamplePattern::new(
            &model,
            -camera.position_m[2],
            TargetSize {
                width_m: config.target_width_m,
                height_m: config.target_height_m,
            },
            config.max_range_m,
            config.attitude_margin_deg.to_radians(),
        )
        .with_board_band(
            config.placard_top_m - 2.0 * config.placard_half_width_m,
            config.placard_top_m,
            2.0 * config.placard_half_width_m,
            config.max_range_m,
            BOARD_ROWS,
        );
        Self {
            camera: model,
            mount,
            pattern,
            filter: RunFilter::new(config.noise_run_px),
            config: config.clone(),
            mount_yaw_rad: camera.yaw_deg.to_radians(),
            goes_on: (0..=Colour::ALL.len() as Label)
                .map(|target| {
                    let mut goes_on = [false; 256];
                    for l in std::iter::once(target).chain(partners(target)) {
                        goes_on[usize::from(l)] = true;
                    }
                    goes_on
                })
                .collect(),
        }
    }

    /// The sparse pipeline on one frame taken at attitude (roll, pitch), extending `lut` from
    /// what it finds (when configured to).
    pub fn process(
        &self,
        image: &RgbImage,
        lut: &mut ColourLut,
        roll_rad: f64,
        pitch_rad: f64,
    ) -> FrameResult {
        let (blobs, classified, sampled) = {
            let c = Classifier::new(image, lut, None);
            // Every sample is classified as the pattern is projected, and only the labelled
            // are kept: in that loop the loads of one sample do not wait on the last's, so on
            // a frame not in the cache dozens are in flight at once.
            let (labelled, sampled) = c.labelled_samples(
                &self.pattern,
                &self.camera,
                &self.mount,
                (roll_rad, pitch_rad),
            );
            let mut found = Found::default();
            // Which of them are posts, and the white a post's scan found was none.
            let mut posts: Vec<usize> = Vec::new();
            let mut not_posts: Vec<(i32, i32, i32, i32)> = Vec::new();
            let white = label_of(Colour::White);
            let symbol_colours = signal_labels();
            // The symbols a board was probed for.
            let mut probed: Vec<(f64, f64, f64, f64)> = Vec::new();
            for &(s, label) in &labelled {
                let (u, v) = (s.u as i32, s.v as i32);
                if found.inside_any(u, v, label) {
                    continue;
                }
                // Board rows look for boards' white; what else they cross (a lamp, the top
                // of a buoy, a symbol) the ground rows or the board's scan find. Ground rows
                // do not look for white: every board in range straddles the board rows
                // (property-tested), and the white a ground row meets is the sun's glare on
                // the water.
                // The exception is white that stands up like a post, which has a scan of
                // its own.
                let row = &self.pattern.rows[usize::from(s.row)];
                let board_row = row.kind == RowKind::Board;
                if !board_row && label == white {
                    if row.ground_m > POST_ROWS_M {
                        continue;
                    }
                    if not_posts
                        .iter()
                        .any(|&(a, t, b, bt)| a <= u && u <= b && t <= v && v <= bt)
                    {
                        continue;
                    }
                    match c.scan_post(u, v) {
                        Ok(b) => found.push_post(&mut posts, b),
                        Err(Some(measured)) => not_posts.push(measured),
                        Err(None) => {}
                    }
                    continue;
                }
                // A symbol's colour on a board row, with no board found around it, may be on
                // a board whose white the table does not (yet) hold.
                if board_row && symbol_colours.contains(&label) {
                    if !probed.iter().any(|b| near(*b, u, v))
                        && !on_a_board(&found.blobs, u, v)
                        && let Some(symbol) = self.scan_blob(&c, u, v, label)
                    {
                        probed.push(symbol.bbox());
                        if let Some(board) = self.board_around(&c, &symbol) {
                            found.push(board);
                        }
                    }
                    continue;
                }
                if board_row != (label == white) {
                    continue;
                }
                if let Some(b) = self.scan_blob(&c, u, v, label) {
                    found.push(b);
                }
            }
            (found.blobs, c.count.get(), sampled)
        };
        self.finish(image, lut, blobs, roll_rad, pitch_rad, sampled, classified)
    }

    /// The dense baseline: every pixel classified, connected components, the same scan and fit.
    /// It does not look for white posts (the bench's frames hold none, and looking would only
    /// add to the baseline's time).
    pub fn process_dense(
        &self,
        image: &RgbImage,
        lut: &mut ColourLut,
        roll_rad: f64,
        pitch_rad: f64,
    ) -> FrameResult {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let labels: Vec<Label> = image.pixels().map(|p| lut.classify(p.0)).collect();
        let seeds = components(&labels, w, h, self.config.min_blob_px as usize);
        let blobs = {
            let c = Classifier::new(image, lut, Some(&labels));
            let mut found = Found::default();
            let symbol_colours = signal_labels();
            for (u, v, label) in seeds {
                if found.inside_any(u, v, label) {
                    continue;
                }
                if let Some(b) = self.scan_blob(&c, u, v, label) {
                    // As the sparse pass: a symbol with no board around it is probed for one.
                    if symbol_colours.contains(&label)
                        && !on_a_board(&found.blobs, u, v)
                        && let Some(board) = self.board_around(&c, &b)
                    {
                        found.push(board);
                    }
                    found.push(b);
                }
            }
            found.blobs
        };
        self.finish(image, lut, blobs, roll_rad, pitch_rad, 0, w * h)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        image: &RgbImage,
        lut: &mut ColourLut,
        blobs: Vec<Blob>,
        roll_rad: f64,
        pitch_rad: f64,
        sampled_px: usize,
        classified_px: usize,
    ) -> FrameResult {
        let r_cl = level_to_camera(&self.mount, roll_rad, pitch_rad);
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
        let (mut found, probed_px) = {
            // The probe for a board in pieces classifies through the table in either pass.
            let c = Classifier::new(image, lut, None);
            let found = self.detect_blobs(&c, blobs, &r_cl, &mut rng);
            (found, c.count.get())
        };
        found.retain(|(d, _)| d.confidence >= self.config.min_confidence);
        drop_repeated_boards(&mut found);
        // A lit light buoy's post is its own black blob: it belongs to the lamp above it.
        let lamps: Vec<(f64, f64, f64)> = found
            .iter()
            .filter(|(d, _)| d.class == ObjectClass::LightBuoy)
            .map(|(d, _)| (d.bbox.0, d.bbox.2, d.bbox.3))
            .collect();
        found.retain(|(d, _)| {
            !(d.colour == Colour::Black
                && lamps.iter().any(|&(l, r, bottom)| {
                    d.bbox.0 < r + 2.0 && d.bbox.2 > l - 2.0 && (d.bbox.1 - bottom).abs() < 4.0
                }))
        });
        let mut learned = Learned::default();
        if self.config.extend_lut {
            let boxes: Vec<_> = found.iter().map(|(d, _)| d.bbox).collect();
            for (d, b) in &found {
                // White is learnt from boards only. Learning from posts is untried: a post's
                // shaded side is a grey that, learnt as white, could spread to grey hulls.
                let post = d.class == ObjectClass::Totem && d.colour == Colour::White;
                if d.confidence >= 0.8 && !post {
                    let step = self.learn(image, lut, d, b, &boxes);
                    learned.added += step.added;
                    learned.removed += step.removed;
                }
            }
        }
        FrameResult {
            detections: found.into_iter().map(|(d, _)| d).collect(),
            sampled_px,
            classified_px: classified_px + probed_px,
            lut_cells_added: learned.added,
            lut_cells_removed: learned.removed,
        }
    }

    /// The detection of each blob, and the blob it was fitted to. A white blob with a symbol
    /// whose board fits too poorly is probed for again around its symbol
    /// ([`Self::board_by_probe`]), and the probed board taken if it fits.
    fn detect_blobs(
        &self,
        c: &Classifier,
        blobs: Vec<Blob>,
        r_cl: &Matrix3<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(VisionDetection, Blob)> {
        let min = self.config.min_confidence;
        blobs
            .into_iter()
            .filter_map(|b| {
                let d = self.detect(&b, r_cl, rng);
                if d.as_ref().is_some_and(|d| d.confidence >= min) {
                    return d.map(|d| (d, b));
                }
                self.board_by_probe(c, &b)
                    .and_then(|board| {
                        self.detect(&board, r_cl, rng)
                            .filter(|d| d.confidence >= min)
                            .map(|d| (d, board))
                    })
                    .or_else(|| d.map(|d| (d, b)))
            })
            .collect()
    }

    /// Scan a line through `seed` (along u for a row, v for a column) until `gap` background
    /// pixels in a row on both sides; clean its runs; find the target-label run through the
    /// seed (or, for white, the placard pattern through it).
    fn scan_line(
        &self,
        c: &Classifier,
        fixed: i32,
        seed: i32,
        along_row: bool,
        target: Label,
    ) -> Option<Line> {
        // The line goes on through the target and through what a pattern could pair it with
        // (a symbol on a board, a lamp on its post), and stops after `gap` pixels of anything
        // else, or at MAX_SCAN_PX from the seed.
        let gap = self.config.noise_run_px as i32 + 2;
        let goes_on = &self.goes_on[usize::from(target)];
        // The runs go into the classifier's buffer, which is handed back when the line has
        // been read, cleaned in place: no allocation a line.
        let mut buffer = c.runs.take();
        c.line_runs(&mut buffer, fixed, seed, along_row, goes_on, gap);
        let runs = self.filter.clean(buffer);
        let line = self.read_line(&runs, seed as u32, along_row, target);
        c.runs.set(runs);
        line
    }

    /// The target's run through `seed` among a line's cleaned `runs`, and what is beside it.
    fn read_line(&self, runs: &[Run], seed: u32, along_row: bool, target: Label) -> Option<Line> {
        let idx = runs
            .iter()
            .position(|r| r.start <= seed && seed < r.end())?;
        let white = label_of(Colour::White);
        if target == white {
            // A symbol between white runs makes one board run.
            if let Some(m) = self
                .filter
                .row_patterns(runs)
                .find(|m| m.kind == PatternKind::PlacardSymbol && (m.first..m.end).contains(&idx))
            {
                let start = runs[m.first].start;
                return Some(Line {
                    target: Run {
                        label: white,
                        start,
                        len: runs[m.end - 1].end() - start,
                    },
                    symbol: Some(runs[m.key]),
                    post_bottom: None,
                });
            }
        }
        if runs[idx].label != target {
            return None;
        }
        // A lamp's column: the post is the black run right below it.
        let black = label_of(Colour::Black);
        let post_bottom = (!along_row)
            .then(|| {
                self.filter.column_patterns(runs).find(|m| {
                    m.kind == PatternKind::LampOnPost
                        && m.key == idx
                        && runs.get(idx + 1).is_some_and(|r| r.label == black)
                })
            })
            .flatten()
            .map(|_| runs[idx + 1].end());
        Some(Line {
            target: runs[idx],
            symbol: None,
            post_bottom,
        })
    }

    /// Grow a blob of `label` from (u, v): rows up and down, then columns across.
    fn scan_blob(&self, c: &Classifier, u: i32, v: i32, label: Label) -> Option<Blob> {
        let (w, h) = (c.image.width() as i32, c.image.height() as i32);
        let white = label_of(Colour::White);
        let mut blob = Blob {
            label,
            // A row per pixel of height: room without growing for a 0.5 m buoy from about 5 m
            // out (0.0015 rad a pixel on a wide camera).
            rows: Vec::with_capacity(64),
            columns: Vec::with_capacity(7),
            ..Blob::default()
        };
        let push_row = |blob: &mut Blob, line: &Line, v: i32| -> (i32, i32) {
            let r = line.target;
            let y = f64::from(v) + 0.5;
            blob.rows.push(Segment {
                a: Point::new(f64::from(r.start), y),
                b: Point::new(f64::from(r.end()), y),
            });
            if label == white
                && let Some(sym) = line.symbol
                && sym.start > r.start
                && sym.end() < r.end()
            {
                blob.symbols.push((
                    sym.label,
                    Segment {
                        a: Point::new(f64::from(sym.start), y),
                        b: Point::new(f64::from(sym.end()), y),
                    },
                ));
            }
            (r.start as i32, r.end() as i32)
        };
        let first = self.scan_line(c, v, u, true, label)?;
        let (u0, u1) = push_row(&mut blob, &first, v);
        // The run through row y that overlaps [a, b), seeded at the middle or (where a symbol
        // or a glint is there) nearer the edges.
        let row_at = |y: i32, a: i32, b: i32| -> Option<Line> {
            let eighth = (b - a) / 8;
            let tries = [(a + b) / 2, a + eighth, b - 1 - eighth, a + 2, b - 3];
            let line = tries
                .iter()
                .filter(|x| **x >= 0 && **x < w)
                .find_map(|&x| {
                    (c.at(x, y) == label)
                        .then(|| self.scan_line(c, y, x, true, label))
                        .flatten()
                })?;
            let r = line.target;
            ((r.end() as i32) > a && (r.start as i32) < b).then_some(line)
        };
        // Every row of a blob of colour; a white blob's rows (a board's) a step apart that
        // grows with its width ([`BOARD_STEP_WIDTH_PX`]), and single rows again from where a
        // step overshot, so the top and bottom rows stay exact. Stepping over the rows of
        // every wide blob saved 15% of the classified pixels, but lost 4-7 of 333 buoys over
        // 200 frames.
        for dir in [-1i32, 1] {
            let (mut a, mut b) = (u0, u1);
            // The row scanned last, and whether the rows go one by one from here.
            let (mut last, mut single) = (v, label != white);
            while blob.rows.len() < 2000 {
                let step = if single {
                    1
                } else {
                    ((b - a) / BOARD_STEP_WIDTH_PX).max(1)
                };
                let y = last + step * dir;
                if y < 0 || y >= h {
                    if step == 1 {
                        break;
                    }
                    single = true;
                    continue;
                }
                let ahead = y + TOUCH_AHEAD_ROWS * step * dir;
                c.touch_line(
                    ahead,
                    a - TOUCH_STEP_PX,
                    b + 2 * TOUCH_STEP_PX - 1,
                    true,
                    TOUCH_STEP_PX as usize,
                );
                match row_at(y, a, b) {
                    Some(line) => {
                        (a, b) = push_row(&mut blob, &line, y);
                        last = y;
                    }
                    None if step > 1 => single = true,
                    None => break,
                }
            }
        }
        let (bu0, bv0, bu1, bv1) = blob.bbox();
        if bu1 - bu0 < f64::from(self.config.min_blob_px)
            || bv1 - bv0 < f64::from(self.config.min_blob_px)
        {
            return None;
        }
        // A black post with a lamp on top: the lamp is above the horizon, where the pattern
        // does not sample, so the post leads to it. Look just above the post's top row.
        if label == label_of(Colour::Black)
            && let Some(lamp) = self.lamp_above(c, &blob)
        {
            return Some(lamp);
        }
        // Columns across the blob, each seeded at the middle of its row extent.
        let xs: [i32; 7] =
            std::array::from_fn(|k| (bu0 + (bu1 - bu0) * (k + 1) as f64 / 8.0).floor() as i32);
        let gap = self.config.noise_run_px as i32 + 2;
        for &x in &xs {
            c.touch_line(x, bv0 as i32 - gap, bv1 as i32 + gap - 1, false, 1);
        }
        // The rows that cross each column: the first scanned (the seed's row) and their
        // extent, all seven from one pass over the rows.
        let mut spans: [Option<(f64, f64, f64)>; 7] = [None; 7];
        for s in &blob.rows {
            let y = s.a.y;
            for (&x, span) in xs.iter().zip(&mut spans) {
                let x = f64::from(x);
                if s.a.x <= x && s.b.x > x {
                    *span = Some(match *span {
                        None => (y, y, y),
                        Some((first, t, b)) => {
                            (first, if y < t { y } else { t }, if y > b { y } else { b })
                        }
                    });
                }
            }
        }
        for (x, span) in xs.into_iter().zip(spans) {
            let Some((first_y, top, bottom)) = span else {
                continue;
            };
            let mid = ((top + bottom) / 2.0).floor() as i32;
            let eighth = ((bottom - top) / 8.0).floor() as i32;
            let (t, b) = (top.floor() as i32, bottom.floor() as i32);
            let Some(line) = [mid, first_y.floor() as i32, t + eighth, b - eighth]
                .into_iter()
                .filter(|&y| y >= 0 && y < h && c.at(x, y) == label)
                .find_map(|y| self.scan_line(c, x, y, false, label))
            else {
                continue;
            };
            let r = line.target;
            let xm = f64::from(x) + 0.5;
            blob.columns.push(Segment {
                a: Point::new(xm, f64::from(r.start)),
                b: Point::new(xm, f64::from(r.end())),
            });
            if let Some(bottom) = line.post_bottom {
                blob.post_bottoms.push(f64::from(bottom));
            }
        }
        Some(blob)
    }

    /// A white blob with a symbol on it whose board did not fit (the table's white holds the
    /// board only in pieces: its paint at the edge of the white cells, dotted with holes the
    /// run filter cannot bridge): the board [`Self::board_around`] finds around its symbol.
    fn board_by_probe(&self, c: &Classifier, b: &Blob) -> Option<Blob> {
        if b.label != label_of(Colour::White) || b.symbols.len() < 3 {
            return None;
        }
        let label = majority(b.symbols.iter().map(|s| s.0))?;
        let mut rows: Vec<&Segment> = b
            .symbols
            .iter()
            .filter(|s| s.0 == label)
            .map(|s| &s.1)
            .collect();
        rows.sort_by(|p, q| p.a.y.total_cmp(&q.a.y));
        // Seeded on the symbol's middle row, or the rows a quarter from its ends.
        let n = rows.len();
        let symbol = [n / 2, n / 4, 3 * n / 4].into_iter().find_map(|k| {
            let s = rows[k];
            let (x, y) = (((s.a.x + s.b.x) / 2.0).floor() as i32, s.a.y.floor() as i32);
            (c.at(x, y) == label)
                .then(|| self.scan_blob(c, x, y, label))
                .flatten()
        })?;
        self.board_around(c, &symbol)
    }

    /// The board around a symbol blob whose white the table does not hold (the board turned
    /// from the light, or at the edge of the white cells, where noise speckles it and the run
    /// filter takes it for texture): the colour of the symbol's surround, where it agrees
    /// all round, is taken for the board's, and the board is scanned as white with it. It
    /// counts only if it holds the symbol, shows it on three rows and ends inside a window
    /// [`BOARD_PROBE_WINDOW`] symbol sizes out on each side (water or sky, the surround of
    /// anything else, runs on to the window's edge). A board found this way is a placard
    /// like any other, and the table learns its white from it.
    fn board_around(&self, c: &Classifier, symbol: &Blob) -> Option<Blob> {
        let (u0, v0, u1, v1) = symbol.bbox();
        let size = (u1 - u0).max(v1 - v0);
        if size < f64::from(BOARD_PROBE_MIN_PX) {
            return None;
        }
        let (w, h) = (c.image.width() as i32, c.image.height() as i32);
        let m = (0.15 * size).max(2.0);
        let (du, dv) = ((u1 - u0) / 4.0, (v1 - v0) / 4.0);
        let (cu, cv) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
        let ring = [
            (u0 - m, cv),
            (u1 + m, cv),
            (u0 - m, v0 + dv),
            (u0 - m, v1 - dv),
            (u1 + m, v0 + dv),
            (u1 + m, v1 - dv),
            (cu, v0 - m),
            (cu, v1 + m),
            (u0 + du, v0 - m),
            (u1 - du, v0 - m),
            (u0 + du, v1 + m),
            (u1 - du, v1 + m),
        ]
        .map(|(x, y)| (x.floor() as i32, y.floor() as i32));
        if ring
            .iter()
            .any(|&(x, y)| x < 0 || y < 0 || x >= w || y >= h)
        {
            return None;
        }
        let colours = ring.map(|(x, y)| yuv(c.image.get_pixel(x as u32, y as u32).0));
        let reach = (BOARD_PROBE_WINDOW * size).ceil() as i32;
        let probe = ColourProbe {
            yuv: median_yuv(&colours),
            tolerance: BOARD_PROBE_TOLERANCE,
            label: label_of(Colour::White),
            window: (
                (u0.floor() as i32 - reach).max(0),
                (v0.floor() as i32 - reach).max(0),
                (u1.ceil() as i32 + reach).min(w - 1),
                (v1.ceil() as i32 + reach).min(h - 1),
            ),
        };
        if colours.iter().filter(|p| probe.matches(**p)).count() < BOARD_PROBE_AGREE {
            return None;
        }
        let probing = c.probing(probe);
        let white = label_of(Colour::White);
        let seed = ring[..2]
            .iter()
            .copied()
            .find(|&(x, y)| probing.at(x, y) == white);
        let board = seed.and_then(|(x, y)| self.scan_blob(&probing, x, y, white));
        c.count.set(c.count.get() + probing.count.get());
        let board = board?;
        let (b0, c0, b1, c1) = board.bbox();
        let inside = probe.holds(board.bbox());
        let holds = b0 <= u0 + 1.0 && c0 <= v0 + 1.0 && b1 >= u1 - 1.0 && c1 >= v1 - 1.0;
        let shows = board.symbols.iter().filter(|s| s.0 == symbol.label).count() >= 3;
        (inside && holds && shows).then_some(board)
    }

    /// The lamp on top of a black post blob, scanned as its own blob, with the post's bottom
    /// as its base; `None` when nothing red, green, blue or yellow (the RobotX lamp's four
    /// colours) sits on the post.
    fn lamp_above(&self, c: &Classifier, post: &Blob) -> Option<Blob> {
        let top = post.rows.iter().min_by(|a, b| a.a.y.total_cmp(&b.a.y))?;
        let (_, _, _, bottom) = post.bbox();
        // The post's width: the median row (its top row can be clipped by the lamp's edge).
        let width = {
            let mut w: Vec<f64> = post.rows.iter().map(|r| r.b.x - r.a.x).collect();
            w.sort_by(f64::total_cmp);
            w[w.len() / 2]
        };
        let lamps = lamp_labels();
        let w = c.image.width() as i32;
        'rows: for dy in 1..=3 {
            let y = top.a.y.floor() as i32 - dy;
            if y < 0 {
                break;
            }
            let (x0, x1) = ((top.a.x - 2.0) as i32, (top.b.x + 2.0) as i32);
            for x in x0.max(0)..x1.min(w) {
                let l = c.at(x, y);
                if !lamps.contains(&l) {
                    continue;
                }
                // A few pixels of a lamp's colour that do not scan as a blob: a lamp the
                // table barely holds, for the probe below.
                let Some(mut lamp) = self.scan_blob(c, x, y, l) else {
                    break 'rows;
                };
                let (lu0, _, lu1, _) = lamp.bbox();
                // A lamp is wider than its post, but not by much.
                if lu1 - lu0 > 4.0 * width.max(2.0) {
                    return None;
                }
                lamp.post_bottoms.push(bottom);
                lamp.covers = Some(post.bbox());
                return Some(lamp);
            }
        }
        self.lamp_probed(c, post, top, width, bottom)
    }

    /// A lamp above a post whose colour the table does not hold (towards dusk a lamp drifts
    /// out of its cells, and its post went out as a black totem): the pixels just above the
    /// post's top row agree on a colour, saturated, within [`LAMP_PROBE_CELLS`] cells of a
    /// lamp colour the table holds; the lamp is scanned with it inside a window 1.5 post
    /// widths to either side and 3 above, and counts if it ends inside it and sits on the post.
    fn lamp_probed(
        &self,
        c: &Classifier,
        post: &Blob,
        top: &Segment,
        width: f64,
        bottom: f64,
    ) -> Option<Blob> {
        let (x0, x1) = (top.a.x.ceil() as i32, top.b.x.floor() as i32);
        let y_top = top.a.y.floor() as i32;
        let mut colours = Vec::new();
        for dy in 2..=4 {
            let y = y_top - dy;
            if y < 0 {
                break;
            }
            for x in x0.max(0)..x1.min(c.image.width() as i32) {
                colours.push(yuv(c.image.get_pixel(x as u32, y as u32).0));
            }
        }
        if colours.len() < 6 {
            return None;
        }
        let reference = median_yuv(&colours);
        if (reference[1] - 128).abs().max((reference[2] - 128).abs()) < LAMP_PROBE_CHROMA {
            return None;
        }
        let lamps = lamp_labels();
        let label = c.lut.nearest_of(
            reference.map(|x| x.clamp(0, 255) as u8),
            &lamps,
            LAMP_PROBE_CELLS,
        )?;
        let reach = (1.5 * width).ceil() as i32;
        let (w, h) = (c.image.width() as i32, c.image.height() as i32);
        let probe = ColourProbe {
            yuv: reference,
            tolerance: LAMP_PROBE_TOLERANCE,
            label,
            window: (
                (x0 - reach).max(0),
                (y_top - 2 * reach).max(0),
                (x1 + reach).min(w - 1),
                (y_top + 3).min(h - 1),
            ),
        };
        if colours.iter().filter(|p| probe.matches(**p)).count() * 5 < colours.len() * 4 {
            return None;
        }
        let probing = c.probing(probe);
        let (sx, sy) = ((x0 + x1) / 2, y_top - 3);
        let lamp = (probing.at(sx, sy) == label)
            .then(|| self.scan_blob(&probing, sx, sy, label))
            .flatten();
        c.count.set(c.count.get() + probing.count.get());
        let mut lamp = lamp?;
        let (lu0, _, lu1, lv1) = lamp.bbox();
        let sits = (lv1 - top.a.y).abs() <= 3.0 && lu1 - lu0 <= 4.0 * width.max(2.0);
        if !(probe.holds(lamp.bbox()) && sits) {
            return None;
        }
        lamp.post_bottoms.push(bottom);
        lamp.covers = Some(post.bbox());
        Some(lamp)
    }

    /// Fit, classify and range a blob.
    fn detect(
        &self,
        b: &Blob,
        r_cl: &Matrix3<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Option<VisionDetection> {
        let colour = colour_of(b.label)?;
        // Fit in the level frame, where upright edges are upright and spheres round.
        let up = LevelFrame::new(self.camera, *r_cl, b.bbox());
        let turn = |s: &Segment| Segment {
            a: up.upright(&s.a),
            b: up.upright(&s.b),
        };
        let rows: Vec<Segment> = b.rows.iter().map(turn).collect();
        let columns: Vec<Segment> = b.columns.iter().map(turn).collect();
        let b = &Blob {
            label: b.label,
            rows,
            columns,
            symbols: b.symbols.iter().map(|(l, s)| (*l, turn(s))).collect(),
            post_bottoms: {
                let (u0, _, u1, _) = b.bbox();
                let middle = (u0 + u1) / 2.0;
                b.post_bottoms
                    .iter()
                    .map(|v| up.upright(&Point::new(middle, *v)).y)
                    .collect()
            },
            covers: b.covers,
        };
        let (u0, v0, u1, v1) = b.bbox();
        let d = self.config.inlier_px;
        let iters = self.config.ransac_iterations;
        let all_segments =
            || -> Vec<Segment> { b.rows.iter().chain(&b.columns).copied().collect() };
        if colour == Colour::White {
            // Bare white (under 3 symbol rows) is a post, if it stands up like one; a board
            // only counts with a symbol on it.
            let bare = b.symbols.len() < 3;
            if bare && !post_shaped(b) {
                return None;
            }
            // A board's symbol: its label (the majority) and its rows.
            let symbol = if bare {
                None
            } else {
                let label = majority(b.symbols.iter().map(|s| s.0))?;
                let rows: Vec<Segment> = b
                    .symbols
                    .iter()
                    .filter(|s| s.0 == label)
                    .map(|s| s.1)
                    .collect();
                Some((label, rows))
            };
            let segments = match &symbol {
                None => all_segments(),
                Some((_, rows)) => board_segments(b, rows),
            };
            let fit = ransac::fit_rect_segments(&segments, d, iters, rng)?;
            let m = fit.model;
            let (class, colour, symbol) = match symbol {
                None => (ObjectClass::Totem, Colour::White, None),
                Some((label, rows)) => (
                    ObjectClass::Placard,
                    colour_of(label)?,
                    Some(symbol_shape(&rows)),
                ),
            };
            return self.finish_detection(
                class,
                colour,
                symbol,
                fit.inlier_fraction(),
                (m.left, m.right, m.top, m.bottom),
                Point::new((m.left + m.right) / 2.0, (m.top + m.bottom) / 2.0),
                m.bottom,
                &up,
            );
        }
        let segments = all_segments();
        if !b.post_bottoms.is_empty()
            && matches!(
                colour,
                Colour::Red | Colour::Green | Colour::Blue | Colour::Yellow
            )
        {
            let fit = ransac::fit_rect_segments(&segments, d, iters, rng)?;
            let m = fit.model;
            let post = b
                .post_bottoms
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            return self.finish_detection(
                ObjectClass::LightBuoy,
                colour,
                None,
                fit.inlier_fraction(),
                (m.left, m.right, m.top, post),
                Point::new((m.left + m.right) / 2.0, (m.top + m.bottom) / 2.0),
                post,
                &up,
            );
        }
        // A buoy shows 2r wide by 1.5r tall; a totem about 1.0 m by 0.46 m.
        let aspect = (v1 - v0) / (u1 - u0).max(1.0);
        let circle = |rng: &mut ChaCha8Rng| ransac::fit_circle_segments(&b.rows, d, iters, rng);
        let rect = |rng: &mut ChaCha8Rng| ransac::fit_rect_segments(&segments, d, iters, rng);
        let buoy = |f: ransac::Fit<ransac::Circle>| {
            let m = f.model;
            (
                ObjectClass::Buoy,
                f.inlier_fraction(),
                (
                    m.centre.x - m.radius,
                    m.centre.x + m.radius,
                    m.centre.y - m.radius,
                    v1,
                ),
                m.centre,
            )
        };
        let totem = |f: ransac::Fit<ransac::Rect>| {
            let m = f.model;
            (
                ObjectClass::Totem,
                f.inlier_fraction(),
                (m.left, m.right, m.top, m.bottom),
                Point::new((m.left + m.right) / 2.0, (m.top + m.bottom) / 2.0),
            )
        };
        let per_point = |cost: f64, n: usize| cost / n.max(1) as f64;
        let (class, confidence, edges, centre) = if aspect < 1.2 {
            circle(rng).map(buoy)
        } else if aspect > 1.5 {
            rect(rng).map(totem)
        } else {
            match (circle(rng), rect(rng)) {
                (Some(c), Some(r))
                    if per_point(r.cost, r.inliers.len()) < per_point(c.cost, c.inliers.len()) =>
                {
                    Some(totem(r))
                }
                (Some(c), _) => Some(buoy(c)),
                (None, r) => r.map(totem),
            }
        }?;
        self.finish_detection(class, colour, None, confidence, edges, centre, edges.3, &up)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish_detection(
        &self,
        class: ObjectClass,
        colour: Colour,
        symbol: Option<Symbol>,
        confidence: f64,
        (left, right, top, bottom): (f64, f64, f64, f64),
        centre: Point,
        base_v: f64,
        up: &LevelFrame,
    ) -> Option<VisionDetection> {
        // Measurement points are in the level frame, where a point is its ray's azimuth and
        // declination (going through the image for the ray, as until 2026-12-25, was two
        // exact projections a ray for the same vector).
        let ray = |u: f64, v: f64| up.ray(&Point::new(u, v));
        let corners = [(left, top), (right, top), (left, bottom), (right, bottom)]
            .map(|(u, v)| up.image(&Point::new(u, v)));
        let image_box = corners.iter().fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), p| (a.min(p.x), b.min(p.y), c.max(p.x), d.max(p.y)),
        );
        let angle = |a: Vector3<f64>, b: Vector3<f64>| a.dot(&b).clamp(-1.0, 1.0).acos();
        let cy = centre.y;
        let width = angle(ray(left, cy), ray(right, cy));
        let height = angle(ray(centre.x, top), ray(centre.x, base_v));
        let (_, base_declination) = up.angles(&Point::new(centre.x, base_v));
        let ray_c = ray(centre.x, centre.y);
        let (azimuth, _) = up.angles(&centre);
        let bearing = crate::kinematics::wrap_angle(self.mount_yaw_rad + azimuth);
        let pitch = self.camera.pitch_rad[0].max(self.camera.pitch_rad[1]);
        let obs = Observation {
            base_declination_rad: base_declination,
            angular_width_rad: width,
            angular_height_rad: if class == ObjectClass::Buoy {
                0.0
            } else {
                height
            },
            edge_sigma_rad: self.config.edge_sigma_px * pitch,
            attitude_sigma_rad: self.config.attitude_sigma_deg.to_radians(),
        };
        let camera_height = -self.mount.position_m.z;
        // A shape that runs off the image is cut short: its angular size, and the base's
        // declination, are of the part in view, and ranged on them it lies too far (a dock's
        // placard filling the long-focus camera from 2-3 m was put 1.9 m behind the wall, and
        // the track, weighted by those detections' small variances, followed it). Such a
        // detection keeps its bearing and goes unranged.
        let (w, h) = (f64::from(self.camera.width), f64::from(self.camera.height));
        let m = TRUNCATED_MARGIN_PX;
        let truncated =
            image_box.0 < m || image_box.1 < m || image_box.2 > w - m || image_box.3 > h - m;
        let range = if truncated {
            None
        } else {
            range::fuse(&obs, &self.config.geometries(class, colour), camera_height)
        };
        Some(VisionDetection {
            class,
            colour,
            symbol,
            ray_camera: ray_c,
            bearing_rad: bearing,
            base_declination_rad: base_declination,
            angular_width_rad: width,
            angular_height_rad: height,
            range,
            bbox: image_box,
            confidence,
        })
    }

    /// LUT learning from one detection: the inside of its shape, away from the edge, is its
    /// colour (a placard's symbol core is the symbol's, the board around the symbol white); a
    /// band beyond its box on the sides and above (and below, for an object standing on the
    /// water) is background, except where another detection's box is.
    fn learn(
        &self,
        image: &RgbImage,
        lut: &mut ColourLut,
        d: &VisionDetection,
        b: &Blob,
        boxes: &[(f64, f64, f64, f64)],
    ) -> Learned {
        let (l, t, r, bt) = d.bbox;
        let (w, h) = (f64::from(image.width()), f64::from(image.height()));
        let inset = |a: f64, z: f64, k: f64| (a + (z - a) * k, z - (z - a) * k);
        let pixels_in = |(x0, y0, x1, y1): (f64, f64, f64, f64)| {
            let mut p = Vec::new();
            let mut y = y0.max(0.0);
            while y < y1.min(h - 1.0) {
                let mut x = x0.max(0.0);
                while x < x1.min(w - 1.0) {
                    p.push((x, y));
                    x += 2.0;
                }
                y += 2.0;
            }
            p
        };
        let rgb = |(x, y): (f64, f64)| image.get_pixel(x as u32, y as u32).0;
        let mut learned = Learned::default();
        let (inside, colour): (Vec<[u8; 3]>, Colour) = match d.class {
            ObjectClass::Placard => {
                // The symbol's core extends the symbol colour, and the board outside the
                // symbol's box extends white: boards are as bright as the sky and the glare
                // beside them, and the background band below is what keeps those out (without
                // it, extending white from the board's rim took them in).
                let symbol: Vec<[u8; 3]> = b
                    .symbols
                    .iter()
                    .flat_map(|(_, s)| {
                        let (a, z) = inset(s.a.x, s.b.x, 0.3);
                        pixels_in((a, s.a.y, z, s.a.y + 1.0))
                    })
                    .map(rgb)
                    .collect();
                learned = lut.learn(&symbol, d.colour, &[]);
                let (sx0, sy0, sx1, sy1) = b.symbols.iter().fold(
                    (
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ),
                    |(a, b, c, e), (_, s)| (a.min(s.a.x), b.min(s.a.y), c.max(s.b.x), e.max(s.a.y)),
                );
                let off_symbol = |(x, y): &(f64, f64)| {
                    *x < sx0 - 3.0 || *x > sx1 + 3.0 || *y < sy0 - 3.0 || *y > sy1 + 3.0
                };
                let (x0, x1) = inset(l, r, 0.15);
                let (y0, y1) = inset(t, bt, 0.15);
                let board = pixels_in((x0, y0, x1, y1))
                    .into_iter()
                    .filter(off_symbol)
                    .map(rgb)
                    .collect();
                (board, Colour::White)
            }
            ObjectClass::LightBuoy => {
                let (x0, x1) = inset(l, r, 0.25);
                let (y0, y1) = inset(t, t + (r - l), 0.25);
                let lamp = pixels_in((x0, y0, x1, y1)).into_iter().map(rgb).collect();
                (lamp, d.colour)
            }
            _ => {
                let (x0, x1) = inset(l, r, 0.25);
                let (y0, y1) = inset(t, bt, 0.25);
                let body = pixels_in((x0, y0, x1, y1)).into_iter().map(rgb).collect();
                (body, d.colour)
            }
        };
        // The band: from a quarter of the object's width (and 2 px) beyond its box, as deep
        // again. Below a placard or a lamp is its post.
        let near = 0.25 * (r - l) + 2.0;
        let far = near + (0.25 * (r - l)).max(3.0);
        let mut bands = vec![
            (l - far, t - far, l - near, bt),
            (r + near, t - far, r + far, bt),
            (l - near, t - far, r + near, t - near),
        ];
        if matches!(d.class, ObjectClass::Buoy | ObjectClass::Totem) {
            bands.push((l - far, bt + near, r + far, bt + far));
        }
        let clear = |(x, y): &(f64, f64)| {
            boxes.iter().all(|&(u0, v0, u1, v1)| {
                *x < u0 - near || *x > u1 + near || *y < v0 - near || *y > v1 + near
            })
        };
        let outside: Vec<[u8; 3]> = bands
            .into_iter()
            .flat_map(pixels_in)
            .filter(clear)
            .map(rgb)
            .collect();
        let step = lut.learn(&inside, colour, &outside);
        Learned {
            added: learned.added + step.added,
            removed: learned.removed + step.removed,
        }
    }
}

/// A white post is at least this many times as tall as it is wide (the dock's finger posts:
/// 0.3 m by 1 m), and this wide at least and narrow at most, pixels (from 5 m the long-focus
/// camera sees one 110 px wide, a bow camera 40 px).
const POST_MIN_ASPECT: i32 = 2;
const POST_MIN_PX: i32 = 6;
/// ... and at least this tall, pixels (a post 25 m off in a bow camera is 30 px tall; most
/// of what else passes for one, bits of a WAM-V's grey hull, is shorter).
const POST_MIN_TALL_PX: i32 = 24;
const POST_MAX_PX: i32 = 120;
/// Posts are looked for from ground rows that meet the water within this, m: a row meets a
/// post's lowest 0.3 m if it meets the water up to a third beyond it, so the pattern's two
/// rows on any object of the minimum size fall here for posts to 22 m (docking needs them
/// from 20 m in), and the rows nearer the horizon, which hold most of the samples and most
/// of the glare, are spared.
const POST_ROWS_M: f64 = 30.0;
/// A post's runs are at least this share white.
const POST_SOLID: f64 = 0.5;
/// A post's rows bridge gaps of this many pixels (its shaded side is speckled) ...
const POST_GAP_PX: i32 = 4;
/// ... and are at most this many times as wide as the row it was seeded on.
const POST_SPREAD: f64 = 1.5;

/// One board, one placard: of placards whose boxes hold each other's centres (a board found
/// in pieces, each piece probed for the same board), the most confident is kept.
fn drop_repeated_boards(found: &mut Vec<(VisionDetection, Blob)>) {
    let centre = |d: &VisionDetection| ((d.bbox.0 + d.bbox.2) / 2.0, (d.bbox.1 + d.bbox.3) / 2.0);
    let boards: Vec<_> = found
        .iter()
        .enumerate()
        .filter(|(_, (d, _))| d.class == ObjectClass::Placard)
        .map(|(i, (d, _))| (i, d.confidence, d.bbox))
        .collect();
    let repeated = |i: usize, d: &VisionDetection| {
        let (cu, cv) = centre(d);
        boards.iter().any(|&(j, conf, (u0, v0, u1, v1))| {
            j != i
                && (u0..=u1).contains(&cu)
                && (v0..=v1).contains(&cv)
                && (conf > d.confidence || (conf == d.confidence && j < i))
        })
    };
    let keep: Vec<bool> = found
        .iter()
        .enumerate()
        .map(|(i, (d, _))| d.class != ObjectClass::Placard || !repeated(i, d))
        .collect();
    let mut keep = keep.into_iter();
    found.retain(|_| keep.next().unwrap_or(true));
}

/// Whether (u, v) is within 2 pixels of the box (u0, v0, u1, v1).
fn near((u0, v0, u1, v1): (f64, f64, f64, f64), u: i32, v: i32) -> bool {
    let (x, y) = (f64::from(u), f64::from(v));
    x >= u0 - 2.0 && x <= u1 + 2.0 && y >= v0 - 2.0 && y <= v1 + 2.0
}

/// Whether a board scanned already has (u, v) among its symbol rows: one scanned through a
/// symbol has; one that only reached part of its board (speckled white) may not.
fn on_a_board(blobs: &[Blob], u: i32, v: i32) -> bool {
    let white = label_of(Colour::White);
    blobs.iter().any(|b| {
        b.label == white
            && b.symbols.len() >= 3
            && near(Blob::extent(b.symbols.iter().map(|s| &s.1)), u, v)
    })
}

/// Whether a white blob stands up like a post: no symbol in it, at least
/// [`POST_MIN_ASPECT`] times as tall as its median row is wide (a row or two that ran out
/// into speckled water beside it do not make it wide) and [`POST_MIN_TALL_PX`] tall, and
/// its rows stacked (its box at most twice the median row wide: rows that wander off
/// sideways follow a streak of glare).
fn post_shaped(b: &Blob) -> bool {
    let mut widths: Vec<f64> = b.rows.iter().map(|s| s.b.x - s.a.x).collect();
    if widths.is_empty() || !b.symbols.is_empty() {
        return false;
    }
    let (u0, v0, u1, v1) = b.bbox();
    let middle = widths.len() / 2;
    let median = *widths.select_nth_unstable_by(middle, f64::total_cmp).1;
    let tall = v1 - v0;
    tall >= f64::from(POST_MIN_ASPECT) * median
        && tall >= f64::from(POST_MIN_TALL_PX)
        && u1 - u0 <= 2.0 * median
}

/// Add the post `b` to `blobs`, or join it to a post beside it (one of `posts`, indices into
/// `blobs`): a post lit from one side can show a band of unlabelled pixels down its length
/// where the light turns, and its two sides scan as two posts, each ranged off its half.
fn add_post(blobs: &mut Vec<Blob>, posts: &mut Vec<usize>, b: Blob) {
    let (u0, v0, u1, v1) = b.bbox();
    let beside = posts.iter().copied().find(|&k| {
        let (a0, t0, a1, t1) = blobs[k].bbox();
        let overlap = v1.min(t1) - v0.max(t0);
        let gap = u0.max(a0) - u1.min(a1);
        overlap >= 0.5 * (v1 - v0).min(t1 - t0) && gap <= 0.5 * (u1 - u0).min(a1 - a0)
    });
    if let Some(k) = beside {
        let joined = join_rows(&blobs[k], &b);
        if post_shaped(&joined) {
            blobs[k] = joined;
            return;
        }
    }
    posts.push(blobs.len());
    blobs.push(b);
}

/// Two blobs of one label as one: rows on the same line joined end to end, the rest of
/// both kept.
fn join_rows(a: &Blob, b: &Blob) -> Blob {
    let mut rows: std::collections::BTreeMap<i64, Segment> = std::collections::BTreeMap::new();
    for r in a.rows.iter().chain(&b.rows) {
        rows.entry(r.a.y.floor() as i64)
            .and_modify(|s| {
                s.a.x = s.a.x.min(r.a.x);
                s.b.x = s.b.x.max(r.b.x);
            })
            .or_insert(*r);
    }
    Blob {
        label: a.label,
        rows: rows.into_values().collect(),
        columns: a.columns.iter().chain(&b.columns).copied().collect(),
        ..Blob::default()
    }
}

/// How far a scan line runs from its seed each way, pixels.
const MAX_SCAN_PX: i32 = 600;

/// A blob's rows are scanned one after another; the pixels this many rows ahead are touched
/// ([`Classifier::touch`]) while a row is scanned, every [`TOUCH_STEP_PX`] across its extent.
const TOUCH_AHEAD_ROWS: i32 = 4;
/// Under a cache line of RGB pixels (64 bytes).
const TOUCH_STEP_PX: i32 = 16;

/// How far a board reaches beyond its symbol, above and below, in symbol heights: the symbol
/// fills the middle 60 % of the board (a third of its height each way), so this leaves room
/// for a symbol read short by a third.
const BOARD_MARGIN_SYMBOLS: f64 = 1.0;

/// A board's rows and columns for its rectangle: those within [`BOARD_MARGIN_SYMBOLS`] of its
/// symbol's rows, `symbol` (those of the majority's label). Beyond that the white ran on into
/// something else white beside the board in the image: seen from in front of a bay, the post
/// at the tip of a finger stands right below the next bay's board, nearer the camera, and
/// with its rows (more of them than the board's) the rectangle was the post's, and the board
/// was ranged at a third of its range. A column that runs out of that window is dropped, not
/// cut: where it ends is not the board's edge.
fn board_segments(b: &Blob, symbol: &[Segment]) -> Vec<Segment> {
    let (top, bottom) = symbol
        .iter()
        .flat_map(|s| [s.a.y, s.b.y])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(t, b), y| {
            (t.min(y), b.max(y))
        });
    let reach = BOARD_MARGIN_SYMBOLS * (bottom - top + 1.0);
    let inside = |y: f64| (top - reach..=bottom + reach).contains(&y);
    b.rows
        .iter()
        .filter(|s| inside((s.a.y + s.b.y) / 2.0))
        .chain(b.columns.iter().filter(|s| inside(s.a.y) && inside(s.b.y)))
        .copied()
        .collect()
}

/// A board's rows are scanned every (width / this)-th row, its width the last row's: every
/// row under 80 px wide, every second under 120 px, and so on. Over 200 frames, the same
/// detections as every row at noon and in morning light, with 15 % and 26 % fewer pixels
/// classified; at 24, one placard of 115 was lost at noon. Before the boards' rectangles
/// kept to their symbols ([`board_segments`]) it lost three of 20 rendered docking runs to
/// phantom boards at a finger post's range, which it claimed more often than every row did.
const BOARD_STEP_WIDTH_PX: i32 = 40;

/// The smallest symbol a board is probed for around, pixels.
const BOARD_PROBE_MIN_PX: i32 = 5;

/// How far out from a symbol, in symbol sizes, a board probed for around it may reach (a
/// board's margin is a third of its symbol's size).
const BOARD_PROBE_WINDOW: f64 = 0.8;

/// How close (Y, U, V) a pixel must be to a symbol's surround to count as its board.
const BOARD_PROBE_TOLERANCE: [i32; 3] = [12, 4, 4];

/// How many of the 12 points around a symbol must agree on its surround's colour.
const BOARD_PROBE_AGREE: usize = 10;

/// How close (Y, U, V) a pixel must be to the colour above a post to count as its lamp.
const LAMP_PROBE_TOLERANCE: [i32; 3] = [24, 8, 8];

/// How saturated (the larger of |U − 128| and |V − 128|) the colour above a post must be to
/// be probed as a lamp.
const LAMP_PROBE_CHROMA: i32 = 16;

/// How many table cells (of 4 levels) away, at most, the colour above a post may be from a
/// lamp colour the table holds.
const LAMP_PROBE_CELLS: i32 = 3;

/// The colours of a placard's symbols (and of a lamp, less yellow).
fn signal_labels() -> [Label; 3] {
    [Colour::Red, Colour::Green, Colour::Blue].map(label_of)
}

/// The colours the light buoy's lamp shows.
fn lamp_labels() -> [Label; 4] {
    [Colour::Red, Colour::Green, Colour::Blue, Colour::Yellow].map(label_of)
}

/// The per-channel median of some YUV colours (none empty).
fn median_yuv(colours: &[[u8; 3]]) -> [i32; 3] {
    let median = |k: usize| {
        let mut v: Vec<i32> = colours.iter().map(|p| i32::from(p[k])).collect();
        v.sort_unstable();
        v[v.len() / 2]
    };
    [median(0), median(1), median(2)]
}

/// The labels a pattern pairs with `target`, which a line through `target` goes on through
/// (see [`CameraVision::scan_line`]): white with a symbol's colours and back, a lamp's
/// colours with the black post and back; padded with `target` itself.
fn partners(target: Label) -> [Label; 3] {
    let signal = signal_labels();
    let (white, black) = (label_of(Colour::White), label_of(Colour::Black));
    if target == white || target == black {
        signal
    } else if signal.contains(&target) {
        [white, black, target]
    } else {
        [target; 3]
    }
}

fn majority(labels: impl Iterator<Item = Label>) -> Option<Label> {
    let mut counts = [0usize; 256];
    for l in labels {
        counts[l as usize] += 1;
    }
    counts
        .iter()
        .enumerate()
        .filter(|(_, c)| **c > 0)
        .max_by_key(|(_, c)| **c)
        .map(|(l, _)| l as Label)
}

/// A placard symbol's shape from its row segments (top to bottom): the width profile of a
/// circle is √(1 − y²), of a point-up triangle grows linearly, of a cross is a narrow bar with
/// a wide middle. The least-squares best template wins.
fn symbol_shape(rows: &[Segment]) -> Symbol {
    let mut rows: Vec<(f64, f64)> = rows
        .iter()
        .map(|s| (s.a.y, (s.b.x - s.a.x).abs()))
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        return Symbol::Circle;
    };
    let (y0, y1) = (first.0 - 0.5, last.0 + 0.5);
    let wmax = rows.iter().map(|r| r.1).fold(0.0, f64::max).max(1.0);
    let span = (y1 - y0).max(1.0);
    type Profile = fn(f64) -> f64;
    let templates: [(Symbol, Profile); 3] = [
        (Symbol::Circle, |t| {
            (1.0 - (2.0 * t - 1.0).powi(2)).max(0.0).sqrt()
        }),
        (Symbol::Triangle, |t| t),
        (Symbol::Cross, |t| {
            if (t - 0.5).abs() <= 0.15 { 1.0 } else { 0.3 }
        }),
    ];
    templates
        .iter()
        .map(|(s, f)| {
            let err: f64 = rows
                .iter()
                .map(|(y, w)| (w / wmax - f((y - y0) / span)).powi(2))
                .sum();
            (*s, err)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(Symbol::Circle, |(s, _)| s)
}

/// Connected components (4-connected, same non-zero label) of a label image, each reported
/// once by one of its pixels, if it is at least `min_size` pixels across in both directions.
fn components(labels: &[Label], w: usize, h: usize, min_size: usize) -> Vec<(i32, i32, Label)> {
    let mut parent: Vec<u32> = (0..(w * h) as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let l = labels[i];
            if l == 0 {
                continue;
            }
            if x > 0 && labels[i - 1] == l {
                let (a, b) = (
                    find(&mut parent, i as u32),
                    find(&mut parent, (i - 1) as u32),
                );
                parent[a as usize] = b;
            }
            if y > 0 && labels[i - w] == l {
                let (a, b) = (
                    find(&mut parent, i as u32),
                    find(&mut parent, (i - w) as u32),
                );
                parent[a as usize] = b;
            }
        }
    }
    // Per root: bbox and a seed pixel near the middle row.
    let mut boxes: std::collections::HashMap<u32, (usize, usize, usize, usize, usize)> =
        std::collections::HashMap::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if labels[i] == 0 {
                continue;
            }
            let r = find(&mut parent, i as u32);
            let e = boxes.entry(r).or_insert((x, y, x, y, i));
            e.0 = e.0.min(x);
            e.1 = e.1.min(y);
            e.2 = e.2.max(x);
            e.3 = e.3.max(y);
        }
    }
    let mut out: Vec<(i32, i32, Label)> = boxes
        .values()
        .filter(|b| b.2 + 1 - b.0 >= min_size && b.3 + 1 - b.1 >= min_size)
        .map(|b| {
            let i = b.4;
            ((i % w) as i32, (i / w) as i32, labels[i])
        })
        .collect();
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Of two placards on one board the more confident stays; boards apart, and anything not a
    /// placard, stay.
    #[test]
    fn one_board_makes_one_placard() {
        let det = |class, confidence, bbox| VisionDetection {
            class,
            colour: Colour::Red,
            symbol: None,
            ray_camera: Vector3::z(),
            bearing_rad: 0.0,
            base_declination_rad: 0.0,
            angular_width_rad: 0.0,
            angular_height_rad: 0.0,
            range: None,
            bbox,
            confidence,
        };
        let mut found: Vec<(VisionDetection, Blob)> = [
            det(ObjectClass::Placard, 0.7, (100.0, 100.0, 200.0, 200.0)),
            det(ObjectClass::Buoy, 0.9, (140.0, 140.0, 160.0, 160.0)),
            det(ObjectClass::Placard, 0.95, (105.0, 98.0, 203.0, 201.0)),
            det(ObjectClass::Placard, 0.8, (300.0, 100.0, 400.0, 200.0)),
            det(ObjectClass::Placard, 0.8, (302.0, 101.0, 401.0, 199.0)),
        ]
        .into_iter()
        .map(|d| (d, Blob::default()))
        .collect();
        drop_repeated_boards(&mut found);
        let kept: Vec<(ObjectClass, f64, f64)> = found
            .iter()
            .map(|(d, _)| (d.class, d.confidence, d.bbox.0))
            .collect();
        assert_eq!(
            kept,
            vec![
                (ObjectClass::Buoy, 0.9, 140.0),
                (ObjectClass::Placard, 0.95, 105.0),
                (ObjectClass::Placard, 0.8, 300.0),
            ]
        );
    }

    /// The probe for a board held in pieces: from a white blob whose only sure part is its
    /// symbol rows (here a scan that reached a few rows of the board), the board around the
    /// symbol, its box the board's to a pixel or two, fitted as a placard with that symbol.
    #[test]
    fn a_board_in_pieces_is_probed_for_around_its_symbol() {
        use crate::sim::camera_scenes::{CameraScene, calibrated_lut, placard};
        use crate::sim::render::{Lighting, Renderer};
        use shared::messages::Symbol;
        let camera = &crate::vision::camera::default_rig()[0];
        let scene = CameraScene {
            objects: vec![placard(
                Colour::Red,
                Symbol::Triangle,
                camera.position_m[0] + 12.0,
                0.0,
                190.0,
            )],
            vessels: Vec::new(),
            position_ned_m: Vector3::zeros(),
            rpy_rad: [0.0; 3],
            time_s: 0.0,
            lighting: Lighting::noon(),
        };
        let frame =
            Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), 3);
        let (u0, v0, u1, v1) = frame.objects[0].bbox.expect("in view");
        let lut = calibrated_lut(camera);
        let vision = CameraVision::new(camera, &VisionConfig::default());
        let c = Classifier::new(&frame.image, &lut, None);
        // The symbol's middle rows, as a scan through them would have left them, in a blob
        // holding nothing else of the board.
        let red = label_of(Colour::Red);
        let symbol_rows: Vec<(Label, Segment)> = (v0..=v1)
            .map(|v| v as i32)
            .filter_map(|v| {
                let reds: Vec<i32> = (u0 as i32..=u1 as i32)
                    .filter(|&u| c.at(u, v) == red)
                    .collect();
                let (a, b) = (*reds.first()?, *reds.last()?);
                let y = f64::from(v) + 0.5;
                Some((
                    red,
                    Segment {
                        a: Point::new(f64::from(a), y),
                        b: Point::new(f64::from(b + 1), y),
                    },
                ))
            })
            .collect();
        assert!(symbol_rows.len() > 10, "{} symbol rows", symbol_rows.len());
        let pieces = Blob {
            label: label_of(Colour::White),
            rows: symbol_rows.iter().map(|s| s.1).take(3).collect(),
            symbols: symbol_rows,
            ..Blob::default()
        };
        let board = vision.board_by_probe(&c, &pieces).expect("a board");
        let (b0, c0, b1, c1) = board.bbox();
        for (got, want) in [(b0, u0), (c0, v0), (b1, u1 + 1), (c1, v1 + 1)] {
            assert!(
                (got - f64::from(want)).abs() <= 2.0,
                "board {:?} against {:?}",
                board.bbox(),
                (u0, v0, u1, v1)
            );
        }
        let r_cl = level_to_camera(&vision.mount, 0.0, 0.0);
        let d = vision
            .detect(&board, &r_cl, &mut ChaCha8Rng::seed_from_u64(1))
            .expect("a detection");
        assert_eq!(
            (d.class, d.colour, d.symbol),
            (ObjectClass::Placard, Colour::Red, Some(Symbol::Triangle))
        );
        assert!(d.confidence >= 0.9, "{}", d.confidence);
        // Nothing white with no symbol on it is probed.
        let bare = Blob {
            symbols: Vec::new(),
            ..pieces.clone()
        };
        assert!(vision.board_by_probe(&c, &bare).is_none());
    }

    /// A wide board is scanned a row in every few, its top and bottom rows still exact (the
    /// single rows from where a step overshot) and its symbol's shape still read from the
    /// rows; a narrow one every row. Boards painted on water, the table taught from boxes.
    #[test]
    fn a_wide_board_is_scanned_a_row_in_every_few_to_its_exact_top_and_bottom() {
        use crate::vision::lut::Hint;
        use shared::messages::Symbol;
        let (water, white_rgb, green_rgb) = ([40, 90, 120], [240, 240, 235], [30, 160, 60]);
        let mut lut = ColourLut::new();
        let teach = RgbImage::from_fn(20, 10, |u, _| {
            image::Rgb(if u < 10 { white_rgb } else { green_rgb })
        });
        lut.seed(&teach, Hint::Box(0, 0, 9, 9), Colour::White);
        lut.seed(&teach, Hint::Box(10, 0, 19, 9), Colour::Green);
        let camera = &crate::vision::camera::default_rig()[0];
        let vision = CameraVision::new(camera, &VisionConfig::default());
        let white = label_of(Colour::White);
        // (left, top, side) of square boards, each with a green disc of a third its side.
        let boards = [(200, 100, 241), (700, 150, 30)];
        let image = RgbImage::from_fn(camera.width, camera.height, |u, v| {
            let (u, v) = (u as i32, v as i32);
            for (left, top, side) in boards {
                if (left..left + side).contains(&u) && (top..top + side).contains(&v) {
                    let (du, dv) = (2 * (u - left) + 1 - side, 2 * (v - top) + 1 - side);
                    let inside = du * du + dv * dv <= (side / 3).pow(2);
                    return image::Rgb(if inside { green_rgb } else { white_rgb });
                }
            }
            image::Rgb(water)
        });
        let c = Classifier::new(&image, &lut, None);
        for (left, top, side) in boards {
            // Seeded in the margin above the symbol, a sixth of the way down.
            let blob = vision
                .scan_blob(&c, left + side / 2, top + side / 6, white)
                .expect("a blob");
            let [l, t, r, b] = [left, top, left + side, top + side].map(f64::from);
            assert_eq!(blob.bbox(), (l, t, r, b), "{side} px");
            // The rows' own extent, their first and last through their pixels' middles (the
            // columns alone would give the box).
            let rows = Blob::extent(blob.rows.iter());
            assert_eq!(rows, (l, t + 0.5, r, b - 0.5), "{side} px: rows");
            let step = ((side - 1) / BOARD_STEP_WIDTH_PX).max(1) as usize;
            assert!(
                blob.rows.len() <= side as usize / step + 2 * step + 2,
                "{side} px: {} rows a step of {step}",
                blob.rows.len()
            );
            if side < BOARD_STEP_WIDTH_PX {
                assert_eq!(blob.rows.len(), side as usize, "{side} px");
            } else {
                assert!(
                    step >= 5 && blob.rows.len() < side as usize / 4,
                    "{side} px"
                );
            }
            let symbol: Vec<Segment> = blob.symbols.iter().map(|s| s.1).collect();
            assert!(symbol.len() >= 8, "{side} px: {} symbol rows", symbol.len());
            assert_eq!(symbol_shape(&symbol), Symbol::Circle, "{side} px");
        }
    }

    #[test]
    fn the_level_frame_polynomial_holds_in_the_image_corner_at_full_roll_and_pitch() {
        // Found by the property below in CI: a cubic on equally spaced nodes was 0.19 px out.
        let camera = SphericalCamera::with_fov(1280, 720, 110f64.to_radians());
        let mount = CameraMount::looking(0.0, Vector3::new(0.0, 0.0, -1.2));
        let r_cl = level_to_camera(
            &mount,
            9.488666813143237f64.to_radians(),
            7.677261756260806f64.to_radians(),
        );
        let frame = LevelFrame::new(
            camera,
            r_cl,
            (0.0, 0.0, 285.2177265035757, 312.0820848949034),
        );
        let p = Point::new(0.0, 0.0);
        let err = (frame.upright(&p) - frame.exact(&p)).norm();
        assert!(err < 0.1, "{err} px");
    }

    /// A line as [`Classifier::line_runs`] reads it, pixel by pixel through
    /// [`Classifier::at`], then run-length encoded: the definition the walk must match.
    fn line_runs_by_pixel(
        c: &Classifier,
        fixed: i32,
        seed: i32,
        along_row: bool,
        goes_on: &[bool; 256],
        gap: i32,
    ) -> Vec<Run> {
        let limit = if along_row {
            c.image.width()
        } else {
            c.image.height()
        } as i32;
        let at = |k: i32| {
            if along_row {
                c.at(k, fixed)
            } else {
                c.at(fixed, k)
            }
        };
        let (mut lo, mut quiet, mut left) = (seed, 0, Vec::new());
        while lo > 0 && quiet < gap && seed - lo < MAX_SCAN_PX {
            lo -= 1;
            let l = at(lo);
            left.push(l);
            quiet = if goes_on[usize::from(l)] {
                0
            } else {
                quiet + 1
            };
        }
        let mut labels: Vec<Label> = left.into_iter().rev().collect();
        labels.push(at(seed));
        let (mut hi, mut quiet) = (seed, 0);
        while hi < limit - 1 && quiet < gap && hi - seed < MAX_SCAN_PX {
            hi += 1;
            let l = at(hi);
            labels.push(l);
            quiet = if goes_on[usize::from(l)] {
                0
            } else {
                quiet + 1
            };
        }
        crate::vision::runs::encode(&labels, lo as u32)
    }

    /// Each level-frame fit, at the largest box it is used for (320 px for the last), in every
    /// corner of a 110° camera yawed, rolled and pitched: within 0.05 px (the last within a
    /// tenth), where a degree lower would not be (so each fit's range is what it has to be).
    #[test]
    fn each_level_frame_fit_holds_to_its_largest_box_in_a_wide_cameras_corners() {
        let camera = SphericalCamera::with_fov(1280, 720, 110f64.to_radians());
        let worst = |fit: &LevelFrameFit, side: f64| {
            let mut worst = 0.0f64;
            for (yaw, roll, pitch) in [(0.0, 0.0, 0.0), (70.0, 10.0, -10.0), (180.0, -10.0, 10.0)] {
                let mount =
                    CameraMount::looking(f64::to_radians(yaw), Vector3::new(0.0, 0.0, -1.2));
                let r_cl = level_to_camera(&mount, f64::to_radians(roll), f64::to_radians(pitch));
                for (u0, v0) in [
                    (0.0, 0.0),
                    (1280.0 - side, 0.0),
                    (0.0, 720.0 - side),
                    (1280.0 - side, 720.0 - side),
                ] {
                    let (u1, v1) = (u0 + side, v0 + side);
                    let frame = LevelFrame::with_fit(camera, r_cl, (u0, v0, u1, v1), fit);
                    for i in 0..=8 {
                        for j in 0..=8 {
                            let p = Point::new(
                                u0 + side * f64::from(i) / 8.0,
                                v0 + side * f64::from(j) / 8.0,
                            );
                            worst = worst.max((frame.upright(&p) - frame.exact(&p)).norm());
                        }
                    }
                }
            }
            worst
        };
        let fits = &*LEVEL_FRAME_FITS;
        for (k, fit) in fits.iter().enumerate() {
            let side = fit.max_side_px.min(320.0);
            let err = worst(fit, side);
            let bound = if fit.max_side_px.is_finite() {
                0.05
            } else {
                0.1
            };
            assert!(err < bound, "{} terms at {side} px: {err} px", fit.terms);
            if let Some(lower) = k.checked_sub(1).map(|k| &fits[k]) {
                let err = worst(lower, side);
                assert!(
                    err > 0.05,
                    "{} terms would do at {side} px: {err} px",
                    lower.terms
                );
            }
        }
    }

    proptest! {
        /// The line walk gives the runs of the pixel-by-pixel definition, and counts the pixels
        /// it classified, for rows and columns anywhere on an image of speckled colours, with
        /// the table and with dense labels.
        #[test]
        fn the_line_walk_matches_classifying_pixel_by_pixel(
            palette_index in prop::collection::vec(0usize..5, 160 * 90),
            fixed in 0i32..160, seed in 0i32..160, along_row: bool,
            goes in prop::collection::vec(any::<bool>(), 7), gap in 1i32..6,
        ) {
            let palette = [[200, 30, 30], [240, 240, 235], [30, 160, 60], [20, 20, 25], [40, 90, 120]];
            let (w, h) = (160u32, 90u32);
            let image = RgbImage::from_fn(w, h, |u, v| {
                image::Rgb(palette[palette_index[(v * w + u) as usize]])
            });
            // The first four colours are taught from boxes of them; the fifth (water) is not.
            let mut lut = ColourLut::new();
            let teach = RgbImage::from_fn(40, 10, |u, _| image::Rgb(palette[(u / 10) as usize]));
            for (i, colour) in [Colour::Red, Colour::White, Colour::Green, Colour::Black].into_iter().enumerate() {
                let u0 = 10 * i as u32;
                lut.seed(&teach, crate::vision::lut::Hint::Box(u0, 0, u0 + 9, 9), colour);
            }
            let (fixed, seed) = if along_row { (fixed % h as i32, seed) } else { (fixed, seed % h as i32) };
            let mut goes_on = [false; 256];
            for (l, g) in goes.iter().enumerate() {
                goes_on[l] = *g;
            }
            let labels: Vec<Label> = image.pixels().map(|p| lut.classify(p.0)).collect();
            let taught: Vec<Label> = palette.iter().map(|p| lut.classify(*p)).collect();
            prop_assert_eq!(&taught[..], &[1, 2, 3, 4, 0].map(|i: usize| if i == 0 { 0 } else { label_of([Colour::Red, Colour::White, Colour::Green, Colour::Black][i - 1]) })[..]);
            for dense in [None, Some(labels.as_slice())] {
                let c = Classifier::new(&image, &lut, dense);
                // A buffer that held a longer line before.
                let mut walked = vec![Run { label: 9, start: 0, len: 1 }; 40];
                c.line_runs(&mut walked, fixed, seed, along_row, &goes_on, gap);
                let walked_count = c.count.replace(0);
                let by_pixel = line_runs_by_pixel(&c, fixed, seed, along_row, &goes_on, gap);
                prop_assert_eq!(&walked, &by_pixel);
                prop_assert_eq!(walked_count, c.count.get());
                let covered: u32 = walked.iter().map(|r| r.len).sum();
                prop_assert!(covered > 0 && walked.windows(2).all(|p| p[0].end() == p[1].start && p[0].label != p[1].label));
            }
        }

        /// Over any blob box up to 320 px, anywhere on a wide or the long-focus camera, at any
        /// attitude within 10°, the polynomial is within a tenth of a pixel of the exact map.
        #[test]
        fn the_level_frame_polynomial_is_within_a_tenth_of_a_pixel(
            fov in prop::sample::select(vec![40.0f64, 110.0]),
            yaw_deg in prop::sample::select(vec![0.0f64, 70.0, 180.0]),
            roll_deg in -10.0f64..10.0,
            pitch_deg in -10.0f64..10.0,
            u0 in 0.0f64..1270.0, v0 in 0.0f64..710.0,
            w in 4.0f64..320.0, h in 4.0f64..320.0,
            x in 0.0f64..1.0, y in 0.0f64..1.0,
        ) {
            let camera = SphericalCamera::with_fov(1280, 720, fov.to_radians());
            let mount = CameraMount::looking(yaw_deg.to_radians(), Vector3::new(0.0, 0.0, -1.2));
            let r_cl = level_to_camera(&mount, roll_deg.to_radians(), pitch_deg.to_radians());
            let (u1, v1) = ((u0 + w).min(1280.0), (v0 + h).min(720.0));
            let frame = LevelFrame::new(camera, r_cl, (u0, v0, u1, v1));
            let p = Point::new(u0 + (u1 - u0) * x, v0 + (v1 - v0) * y);
            let err = (frame.upright(&p) - frame.exact(&p)).norm();
            prop_assert!(err < 0.1, "{err} px");
            // And back to the image through the exact inverse.
            let back = frame.image(&frame.exact(&p));
            prop_assert!((back - p).norm() < 1e-6, "{back:?} against {p:?}");
        }
    }
}
