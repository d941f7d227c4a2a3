//! A simulated vessel's cameras at one of the two fidelities of ARCHITECTURE.md:
//!
//! - `render`: each camera's frames are drawn by [`super::render`] at the vessel's true pose
//!   and go through the full pixel pipeline of [`crate::vision`], the LUT seeded from the
//!   operator's calibration hints and extending itself as it runs. The cameras take turns, one
//!   frame per detection period, because drawing 1280×720 costs tens of milliseconds.
//! - `detections`: every camera reports each period what [`super::detector`] draws from the
//!   world with the noise measured on rendered frames; thumbnails are drawn at thumbnail size.
//!
//! Either way the output is [`VisionDetection`]s with the camera that saw them, and JPEG
//! thumbnails with the detections boxed in their colour.

use image::RgbImage;
use nalgebra::Vector3;
use shared::messages::{CameraFrame, Colour};

use super::camera_scenes::calibrated_lut;
use super::detector::{DetectionNoise, SimulatedDetector};
use super::render::{CameraPose, Lighting, Renderer, Scene, VesselShape, albedo};
use super::world::WorldObject;
use crate::vision::camera::CameraConfig;
use crate::vision::lut::ColourLut;
use crate::vision::pipeline::{CameraVision, VisionConfig, VisionDetection};

/// Thumbnail width, pixels (the height keeps the camera's aspect).
pub const THUMBNAIL_WIDTH: u32 = 256;
/// Thumbnail JPEG quality.
pub const THUMBNAIL_QUALITY: u8 = 60;

/// How a simulated vessel sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VisionMode {
    /// No cameras.
    Off,
    /// Detections drawn from the world with measured noise.
    #[default]
    Detections,
    /// Rendered frames through the pixel pipeline.
    Render,
}

impl VisionMode {
    /// The mode's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Detections => "detections",
            Self::Render => "render",
        }
    }
}

impl std::str::FromStr for VisionMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "off" => Ok(Self::Off),
            "detections" => Ok(Self::Detections),
            "render" => Ok(Self::Render),
            _ => Err(format!(
                "vision must be `off`, `detections` or `render`, not {s:?}"
            )),
        }
    }
}

/// What the cameras look at.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The world's objects.
    pub objects: &'a [WorldObject],
    /// The other vessels.
    pub others: &'a [VesselShape],
    /// The vessel's true position, NED m.
    pub position_ned_m: Vector3<f64>,
    /// Its true roll, pitch and yaw, rad.
    pub rpy_rad: [f64; 3],
    /// Simulated time, s.
    pub time_s: f64,
    /// The light.
    pub lighting: Lighting,
}

impl View<'_> {
    fn scene(&self) -> Scene<'_> {
        Scene {
            objects: self.objects,
            vessels: self.others,
            time_s: self.time_s,
            lighting: self.lighting,
        }
    }
}

struct RenderedCamera {
    renderer: Renderer,
    vision: CameraVision,
    lut: ColourLut,
    last: Option<(RgbImage, Vec<VisionDetection>)>,
}

enum Fidelity {
    Off,
    Detections {
        detector: Box<SimulatedDetector>,
        thumbnails: Vec<Renderer>,
    },
    Render(Vec<RenderedCamera>),
}

/// One vessel's simulated cameras.
pub struct SimulatedCameras {
    mode: VisionMode,
    cameras: Vec<CameraConfig>,
    fidelity: Fidelity,
    next_render: usize,
    /// The camera the last rendered period drew.
    last_render: Option<usize>,
    next_thumbnail: usize,
    frames: u64,
    seed: u64,
}

impl std::fmt::Debug for SimulatedCameras {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimulatedCameras")
            .field("cameras", &self.cameras.len())
            .field("frames", &self.frames)
            .finish()
    }
}

impl SimulatedCameras {
    /// How the cameras see.
    pub fn mode(&self) -> VisionMode {
        self.mode
    }

    /// The rig `cameras` at fidelity `mode`, seeded. Render mode calibrates every camera's LUT
    /// from the operator's hints first (a few frames each).
    pub fn new(
        mode: VisionMode,
        cameras: &[CameraConfig],
        vision: &VisionConfig,
        seed: u64,
    ) -> Result<Self, String> {
        let fidelity = match mode {
            VisionMode::Off => Fidelity::Off,
            VisionMode::Detections => Fidelity::Detections {
                detector: Box::new(SimulatedDetector::new(
                    DetectionNoise::committed()?,
                    cameras,
                    seed,
                )),
                thumbnails: cameras
                    .iter()
                    .map(|c| Renderer::new(thumbnail_camera(c).model()))
                    .collect(),
            },
            VisionMode::Render => Fidelity::Render(
                cameras
                    .iter()
                    .map(|c| RenderedCamera {
                        renderer: Renderer::new(c.model()),
                        vision: CameraVision::new(c, vision),
                        lut: calibrated_lut(c),
                        last: None,
                    })
                    .collect(),
            ),
        };
        Ok(Self {
            mode,
            cameras: cameras.to_vec(),
            fidelity,
            next_render: 0,
            last_render: None,
            next_thumbnail: 0,
            frames: 0,
            seed,
        })
    }

    /// Whether there are cameras to run.
    pub fn enabled(&self) -> bool {
        !matches!(self.fidelity, Fidelity::Off) && !self.cameras.is_empty()
    }

    /// The cameras that took a frame at the last [`Self::frames`]: every camera when
    /// detections are drawn from the world, the one rendered when frames are rendered (they
    /// take turns). A frame with no detections still shows open water.
    pub fn last_frame_cameras(&self) -> std::ops::Range<usize> {
        match &self.fidelity {
            Fidelity::Off => 0..0,
            Fidelity::Detections { .. } => 0..self.cameras.len(),
            Fidelity::Render(_) => self.last_render.map_or(0..0, |k| k..k + 1),
        }
    }

    /// One detection period: what the cameras saw, each with its camera index. Rendering
    /// draws one camera per period, in turn; `attention` (the camera a task is watching
    /// through, see [`crate::autonomy::VesselStack::camera_attention`]) takes every other
    /// turn, as a vessel's vision scheduler would give its pixel budget to the camera that
    /// matters. Detections mode sees through every camera each period and ignores it.
    pub fn frames(&mut self, view: &View, attention: Option<usize>) -> Vec<(u8, VisionDetection)> {
        self.frames += 1;
        let frame_seed = self.seed.wrapping_mul(1_000_003).wrapping_add(self.frames);
        match &mut self.fidelity {
            Fidelity::Off => Vec::new(),
            Fidelity::Detections { detector, .. } => (0..self.cameras.len())
                .flat_map(|k| {
                    detector
                        .frame(
                            k,
                            view.objects,
                            view.others,
                            view.position_ned_m,
                            view.rpy_rad,
                            view.time_s,
                        )
                        .into_iter()
                        .map(move |d| (k as u8, d))
                })
                .collect(),
            Fidelity::Render(cams) => {
                if cams.is_empty() {
                    return Vec::new();
                }
                let k = match attention {
                    Some(a) if a < cams.len() && self.last_render != Some(a) => a,
                    _ => {
                        let k = self.next_render % cams.len();
                        self.next_render += 1;
                        k
                    }
                };
                self.last_render = Some(k);
                let c = &mut cams[k];
                let pose =
                    CameraPose::of(&self.cameras[k].mount(), view.position_ned_m, view.rpy_rad);
                let frame = c.renderer.render(&view.scene(), &pose, frame_seed);
                let r =
                    c.vision
                        .process(&frame.image, &mut c.lut, view.rpy_rad[0], view.rpy_rad[1]);
                let out = r.detections.iter().map(|d| (k as u8, d.clone())).collect();
                c.last = Some((frame.image, r.detections));
                out
            }
        }
    }

    /// The next camera's thumbnail (they take turns), with `detections` (this period's, any
    /// camera) boxed; `None` when off or when nothing was drawn yet.
    pub fn thumbnail(
        &mut self,
        view: &View,
        detections: &[(u8, VisionDetection)],
    ) -> Option<CameraFrame> {
        let n = self.cameras.len();
        if n == 0 {
            return None;
        }
        let k = self.next_thumbnail % n;
        self.next_thumbnail += 1;
        let full = &self.cameras[k];
        let small = thumbnail_camera(full);
        let (image, boxes): (RgbImage, Vec<VisionDetection>) = match &self.fidelity {
            Fidelity::Off => return None,
            Fidelity::Detections { thumbnails, .. } => {
                let pose = CameraPose::of(&full.mount(), view.position_ned_m, view.rpy_rad);
                let frame = thumbnails[k].render(&view.scene(), &pose, self.frames);
                let mine = detections
                    .iter()
                    .filter(|(c, _)| usize::from(*c) == k)
                    .map(|(_, d)| d.clone())
                    .collect();
                (frame.image, mine)
            }
            Fidelity::Render(cams) => {
                let (image, dets) = cams[k].last.as_ref()?;
                let image = image::imageops::thumbnail(image, small.width, small.height);
                (image, dets.clone())
            }
        };
        let mut image = image;
        let scale = f64::from(small.width) / f64::from(full.width);
        for d in &boxes {
            draw_box(&mut image, d.bbox, scale, d.colour);
        }
        let mut jpeg = Vec::new();
        let encoded =
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, THUMBNAIL_QUALITY)
                .encode_image(&image);
        if let Err(e) = encoded {
            tracing::warn!("encoding a thumbnail of camera {k}: {e}");
            return None;
        }
        Some(CameraFrame {
            camera: k as u8,
            width_px: image.width(),
            height_px: image.height(),
            jpeg,
        })
    }
}

/// The camera a thumbnail is drawn with: the same lens at thumbnail size.
pub fn thumbnail_camera(c: &CameraConfig) -> CameraConfig {
    let height = (u64::from(THUMBNAIL_WIDTH) * u64::from(c.height) / u64::from(c.width.max(1)))
        .max(16) as u32;
    CameraConfig {
        width: THUMBNAIL_WIDTH,
        height,
        ..c.clone()
    }
}

/// A one-pixel outline of `bbox` (full-size pixels, scaled by `scale`), in `colour` (white
/// objects in black, so they show).
fn draw_box(image: &mut RgbImage, bbox: (f64, f64, f64, f64), scale: f64, colour: Colour) {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let rgb = match colour {
        Colour::White => [0u8, 0, 0],
        c => {
            let a = albedo(c);
            let m = a.max().max(1e-3);
            [a.x, a.y, a.z].map(|x| (255.0 * x / m) as u8)
        }
    };
    let grow = 2.0;
    let u0 = ((bbox.0 * scale - grow).floor() as i64).clamp(0, w - 1);
    let v0 = ((bbox.1 * scale - grow).floor() as i64).clamp(0, h - 1);
    let u1 = ((bbox.2 * scale + grow).ceil() as i64).clamp(0, w - 1);
    let v1 = ((bbox.3 * scale + grow).ceil() as i64).clamp(0, h - 1);
    for u in u0..=u1 {
        for v in [v0, v1] {
            image.put_pixel(u as u32, v as u32, image::Rgb(rgb));
        }
    }
    for v in v0..=v1 {
        for u in [u0, u1] {
            image.put_pixel(u as u32, v as u32, image::Rgb(rgb));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::camera::CameraConfig;

    fn small_rig() -> Vec<CameraConfig> {
        [0.0, -70.0, 70.0, 180.0]
            .iter()
            .enumerate()
            .map(|(k, &yaw_deg)| CameraConfig {
                name: format!("c{k}"),
                width: 96,
                height: 64,
                horizontal_fov_deg: 110.0,
                yaw_deg,
                position_m: [0.0, 0.0, -1.0],
            })
            .collect()
    }

    #[test]
    fn rendering_takes_turns_and_the_watched_camera_gets_every_other_frame() {
        let objects = crate::sim::world::WorldSpec::default_world()
            .file()
            .objects
            .clone();
        let mut cams = SimulatedCameras::new(
            VisionMode::Render,
            &small_rig(),
            &VisionConfig::default(),
            1,
        )
        .expect("rig");
        let view = View {
            objects: &objects,
            others: &[],
            position_ned_m: Vector3::zeros(),
            rpy_rad: [0.0; 3],
            time_s: 0.0,
            lighting: Lighting::default(),
        };
        let mut drawn = Vec::new();
        for _ in 0..4 {
            cams.frames(&view, None);
            drawn.push(cams.last_frame_cameras().start);
        }
        assert_eq!(drawn, [0, 1, 2, 3], "in turn");
        drawn.clear();
        for _ in 0..8 {
            cams.frames(&view, Some(2));
            drawn.push(cams.last_frame_cameras().start);
        }
        // Never two periods in a row without the watched camera, and the others still go
        // round.
        assert!(drawn.windows(2).all(|w| w.contains(&2)), "{drawn:?}");
        for k in [0, 1, 3] {
            assert!(drawn.contains(&k), "{drawn:?}");
        }
    }
}
