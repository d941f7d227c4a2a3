//! Seeded camera scenes with ground truth, for scoring the vision pipeline: random buoys,
//! totems, placards, light buoys and vessels in front of one camera of the rig, at random
//! ranges, attitudes and light; the operator's colour hints on a calibration frame; and the
//! matching of detections to the truth.
//!
//! An object counts (must be found) when it is within range, at least 70% unoccluded, wholly
//! on the image, and (for the light buoy) lit. Objects that exist but do not count — too far,
//! hidden, cut by the image edge, a dark lamp — are "don't care": a detection of one is neither
//! right nor wrong. Everything else a detection lands on, or empty water, is a false positive.

use nalgebra::Vector3;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::messages::{Colour, ObjectClass, Symbol};

use super::render::{
    CameraPose, Lighting, ObjectPixels, RenderedFrame, Renderer, Scene, VesselShape,
};
use super::world::{ObjectKind, WorldObject};
use crate::vision::camera::{CameraConfig, PixelPoint};
use crate::vision::lut::{ColourLut, Hint};
use crate::vision::pipeline::VisionDetection;

/// A scene in front of one camera.
#[derive(Debug, Clone)]
pub struct CameraScene {
    /// Objects (NED about the vessel's start).
    pub objects: Vec<WorldObject>,
    /// Other vessels.
    pub vessels: Vec<VesselShape>,
    /// Vessel position, NED m.
    pub position_ned_m: Vector3<f64>,
    /// Vessel roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
    /// Time (the light buoy's phase, the waves), s.
    pub time_s: f64,
    /// The light.
    pub lighting: Lighting,
}

impl CameraScene {
    /// The scene as the renderer takes it.
    pub fn scene(&self) -> Scene<'_> {
        Scene {
            objects: &self.objects,
            vessels: &self.vessels,
            time_s: self.time_s,
            lighting: self.lighting,
        }
    }

    /// The camera's pose in this scene.
    pub fn camera_pose(&self, camera: &CameraConfig) -> CameraPose {
        CameraPose::of(&camera.mount(), self.position_ned_m, self.rpy_rad)
    }
}

/// Buoy colours and radii the scenes draw from (the RobotX obstacle and gate buoys).
const BUOY_COLOURS: [Colour; 6] = [
    Colour::Red,
    Colour::Green,
    Colour::Blue,
    Colour::Yellow,
    Colour::Black,
    Colour::Orange,
];
const BUOY_RADII: [f64; 4] = [0.25, 0.4, 0.5, 0.75];
const TOTEM_COLOURS: [Colour; 5] = [
    Colour::Red,
    Colour::Green,
    Colour::Blue,
    Colour::Yellow,
    Colour::Black,
];
const SIGNAL_COLOURS: [Colour; 3] = [Colour::Red, Colour::Green, Colour::Blue];

/// A placard: a white board facing `facing_deg` with a symbol of `colour`.
pub fn placard(
    colour: Colour,
    symbol: Symbol,
    north_m: f64,
    east_m: f64,
    facing_deg: f64,
) -> WorldObject {
    WorldObject {
        kind: ObjectKind::Placard,
        radius_m: 0.6,
        height_m: Some(2.0),
        symbol: Some(symbol),
        facing_deg: Some(facing_deg),
        ..WorldObject::buoy(colour, north_m, east_m, 0.6)
    }
}

/// A totem of `colour`.
pub fn totem(colour: Colour, north_m: f64, east_m: f64) -> WorldObject {
    WorldObject {
        kind: ObjectKind::Totem,
        height_m: Some(1.0),
        ..WorldObject::buoy(colour, north_m, east_m, 0.23)
    }
}

/// The light buoy showing `sequence`.
pub fn light_buoy(sequence: Vec<Colour>, north_m: f64, east_m: f64) -> WorldObject {
    WorldObject {
        kind: ObjectKind::LightBuoy,
        height_m: Some(2.0),
        sequence,
        ..WorldObject::buoy(Colour::Black, north_m, east_m, 0.2)
    }
}

/// A random scene in front of `camera`: 3-7 objects at 3-50 m spread across its field of view,
/// sometimes a vessel, the boat at a random heading, roll and pitch within ±5°.
pub fn random_scene(seed: u64, camera: &CameraConfig, lighting: Lighting) -> CameraScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let look = yaw + camera.yaw_deg.to_radians();
    let half = camera.horizontal_fov_deg.to_radians() / 2.0 * 0.9;
    let n = rng.random_range(3..=7);
    let mut objects: Vec<WorldObject> = Vec::new();
    let mut taken: Vec<(f64, f64)> = Vec::new();
    let cam_ne = {
        let p = camera.position_m;
        (
            p[0] * yaw.cos() - p[1] * yaw.sin(),
            p[0] * yaw.sin() + p[1] * yaw.cos(),
        )
    };
    let mut tries = 0;
    while objects.len() < n && tries < 200 {
        tries += 1;
        let range: f64 = rng.random_range(3.0f64..50.0);
        let bearing = look + rng.random_range(-half..half);
        // Keep objects a couple of metres apart in bearing at their range, so most are seen.
        if taken
            .iter()
            .any(|&(r, b)| (b - bearing).abs() * r.min(range) < 2.5 && (r - range).abs() < 15.0)
        {
            continue;
        }
        taken.push((range, bearing));
        let north = cam_ne.0 + range * bearing.cos();
        let east = cam_ne.1 + range * bearing.sin();
        let kind: f64 = rng.random();
        let o = if kind < 0.45 {
            let colour = *BUOY_COLOURS.choose(&mut rng).unwrap_or(&Colour::Red);
            let radius = *BUOY_RADII.choose(&mut rng).unwrap_or(&0.5);
            WorldObject::buoy(colour, north, east, radius)
        } else if kind < 0.7 {
            totem(
                *TOTEM_COLOURS.choose(&mut rng).unwrap_or(&Colour::Red),
                north,
                east,
            )
        } else if kind < 0.88 {
            let colour = *SIGNAL_COLOURS.choose(&mut rng).unwrap_or(&Colour::Red);
            let symbol = *[Symbol::Circle, Symbol::Triangle, Symbol::Cross]
                .choose(&mut rng)
                .unwrap_or(&Symbol::Circle);
            // Facing the camera, give or take 25°.
            let facing =
                (bearing + std::f64::consts::PI).to_degrees() + rng.random_range(-25.0..25.0);
            placard(colour, symbol, north, east, facing)
        } else {
            let mut seq: Vec<Colour> = SIGNAL_COLOURS.to_vec();
            seq.rotate_left(rng.random_range(0..3));
            light_buoy(seq, north, east)
        };
        objects.push(o);
    }
    let mut vessels = Vec::new();
    if rng.random_bool(0.3) {
        let range = rng.random_range(8.0..40.0);
        let bearing = look + rng.random_range(-half..half);
        vessels.push(VesselShape {
            north_m: cam_ne.0 + range * bearing.cos(),
            east_m: cam_ne.1 + range * bearing.sin(),
            yaw_rad: rng.random_range(-3.0..3.0),
        });
    }
    CameraScene {
        objects,
        vessels,
        position_ned_m: Vector3::new(0.0, 0.0, rng.random_range(-0.08..0.08)),
        rpy_rad: [
            rng.random_range(-5f64..5.0).to_radians(),
            rng.random_range(-5f64..5.0).to_radians(),
            yaw,
        ],
        time_s: rng.random_range(0.0..100.0),
        lighting,
    }
}

/// What a detection should have said about an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthObject {
    /// Its class.
    pub class: ObjectClass,
    /// Its colour as vision names it (a placard's symbol, a lamp's current colour).
    pub colour: Option<Colour>,
    /// A placard's symbol.
    pub symbol: Option<Symbol>,
    /// Horizontal distance from the camera to its axis, m.
    pub range_m: f64,
    /// Bearing from the camera in the horizontal plane, from the bow towards starboard, rad.
    pub bearing_rad: f64,
    /// Whether it must be found.
    pub counts: bool,
    /// What it looks like in the frame.
    pub pixels: ObjectPixels,
}

/// The truth for one rendered frame: each object, whether it counts.
pub fn truth(
    scene: &CameraScene,
    camera: &CameraConfig,
    frame: &RenderedFrame,
    max_range_m: f64,
) -> Vec<TruthObject> {
    let pose = scene.camera_pose(camera);
    scene
        .objects
        .iter()
        .zip(&frame.objects)
        .map(|(o, px)| {
            let class = o.kind.class();
            let colour = match o.kind {
                ObjectKind::LightBuoy => o.lamp_colour(scene.time_s),
                _ => Some(o.colour),
            };
            let (dn, de) = (
                o.north_m - pose.position_ned_m.x,
                o.east_m - pose.position_ned_m.y,
            );
            let range_m = dn.hypot(de);
            let bearing_rad = crate::kinematics::wrap_angle(de.atan2(dn) - scene.rpy_rad[2]);
            let on_image = px.bbox.is_some_and(|(u0, v0, u1, v1)| {
                u0 > 1 && v0 > 1 && u1 + 2 < camera.width && v1 + 2 < camera.height
            });
            let unoccluded =
                px.silhouette > 0 && f64::from(px.visible) >= 0.7 * f64::from(px.silhouette);
            TruthObject {
                class,
                colour,
                symbol: o.symbol,
                range_m,
                bearing_rad,
                counts: range_m <= max_range_m && on_image && unoccluded && colour.is_some(),
                pixels: *px,
            }
        })
        .collect()
}

/// What a detection was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// It found a counted object, with the right class, colour and symbol.
    Right,
    /// Wrong, a duplicate, or of nothing.
    Wrong,
    /// Of a don't-care object.
    DontCare,
}

/// What became of one counted object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Its class.
    pub class: ObjectClass,
    /// Its true range, m.
    pub range_m: f64,
    /// The right detection of it, if there was one.
    pub found: Option<Found>,
}

/// How far a right detection was from the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    /// Detected minus true bearing, rad.
    pub bearing_error_rad: f64,
    /// The detected range, when ranged, m.
    pub range_m: Option<f64>,
}

/// How one frame scored.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameScore {
    /// Per counted object, in the truth's order.
    pub objects: Vec<Outcome>,
    /// Per detection, in order: its class and verdict.
    pub claimed: Vec<(ObjectClass, Verdict)>,
}

impl FrameScore {
    /// How many counted objects were found.
    pub fn found(&self) -> usize {
        self.objects.iter().filter(|o| o.found.is_some()).count()
    }
}

/// Match detections to the truth: a detection is of an object when its centre falls in the
/// object's visible box (grown by 3 px); it is right when class, colour and symbol agree.
pub fn score(
    camera: &CameraConfig,
    truth: &[TruthObject],
    detections: &[VisionDetection],
) -> FrameScore {
    let model = camera.model();
    let mut used: Vec<Option<Found>> = vec![None; truth.len()];
    let mut s = FrameScore::default();
    for d in detections {
        let p = model
            .pixel(&d.ray_camera)
            .unwrap_or(PixelPoint { u: -1.0, v: -1.0 });
        let on = |t: &TruthObject| {
            t.pixels.bbox.is_some_and(|(u0, v0, u1, v1)| {
                p.u >= f64::from(u0) - 3.0
                    && p.u <= f64::from(u1) + 4.0
                    && p.v >= f64::from(v0) - 3.0
                    && p.v <= f64::from(v1) + 4.0
            })
        };
        let right = |t: &TruthObject| {
            t.class == d.class
                && t.colour == Some(d.colour)
                && (t.class != ObjectClass::Placard || t.symbol == d.symbol)
        };
        let hit = truth
            .iter()
            .enumerate()
            .find(|(k, t)| t.counts && used[*k].is_none() && on(t) && right(t));
        match hit {
            Some((k, t)) => {
                used[k] = Some(Found {
                    bearing_error_rad: crate::kinematics::wrap_angle(d.bearing_rad - t.bearing_rad),
                    range_m: d.range.as_ref().map(|r| r.range_m),
                });
                s.claimed.push((d.class, Verdict::Right));
            }
            None => {
                let dont_care = truth.iter().any(|t| !t.counts && on(t));
                let verdict = if dont_care {
                    Verdict::DontCare
                } else {
                    Verdict::Wrong
                };
                s.claimed.push((d.class, verdict));
            }
        }
    }
    for (k, t) in truth.iter().enumerate() {
        if t.counts {
            s.objects.push(Outcome {
                class: t.class,
                range_m: t.range_m,
                found: used[k],
            });
        }
    }
    s
}

/// The operator's hints: noon calibration frames from `camera` with one object of each
/// colour about ten metres out (then the light buoy showing each of its colours), and one pixel
/// hint per object (the middle of each; for white, the board above a placard's symbol).
pub fn calibrated_lut(camera: &CameraConfig) -> ColourLut {
    calibrated_lut_in(camera, Lighting::noon())
}

/// [`calibrated_lut`] with the calibration frames taken in `lighting`.
pub fn calibrated_lut_in(camera: &CameraConfig, lighting: Lighting) -> ColourLut {
    let renderer = Renderer::new(camera.model());
    let mut lut = ColourLut::new();
    // Two hints per colour: one frame looking towards the noon sun (the near sides in shade)
    // and one looking away from it (lit).
    for look in [0.0, std::f64::consts::PI] {
        calibrate(&renderer, camera, look, lighting, &mut lut);
    }
    lut
}

/// Makes an object at (north, east) facing a bearing (degrees).
type Place = Box<dyn Fn(f64, f64, f64) -> WorldObject>;

fn calibrate(
    renderer: &Renderer,
    camera: &CameraConfig,
    look: f64,
    lighting: Lighting,
    lut: &mut ColourLut,
) {
    let yaw = look - camera.yaw_deg.to_radians();
    let fov = camera.horizontal_fov_deg.to_radians() * 0.8;
    let layout = |kinds: &[Place]| {
        let n = kinds.len();
        let bearing = |k: usize| look - fov / 2.0 + fov * (k as f64 + 0.5) / n as f64;
        // Ten metres out, or nearer for a narrow lens so that neighbours do not overlap.
        let range = (6.0 / (fov / n as f64)).min(10.0);
        kinds
            .iter()
            .enumerate()
            .map(|(k, make)| {
                let b = bearing(k);
                make(
                    range * b.cos(),
                    range * b.sin(),
                    (b + std::f64::consts::PI).to_degrees(),
                )
            })
            .collect::<Vec<_>>()
    };
    // One buoy of every buoy colour, then a placard for white.
    let mut first: Vec<Place> = BUOY_COLOURS
        .into_iter()
        .map(|c| Box::new(move |n, e, _| WorldObject::buoy(c, n, e, 0.5)) as Place)
        .collect();
    first.push(Box::new(|n, e, facing| {
        placard(Colour::Blue, Symbol::Circle, n, e, facing)
    }));
    let lamps: Vec<Place> = SIGNAL_COLOURS
        .into_iter()
        .map(|c| Box::new(move |n, e, _| light_buoy(vec![c], n, e)) as Place)
        .collect();
    for objects in [layout(&first), layout(&lamps)] {
        let scene = CameraScene {
            objects,
            vessels: Vec::new(),
            position_ned_m: Vector3::zeros(),
            rpy_rad: [0.0, 0.0, yaw],
            time_s: 0.0,
            lighting,
        };
        let frame = renderer.render(&scene.scene(), &scene.camera_pose(camera), 7);
        for (o, px) in scene.objects.iter().zip(&frame.objects) {
            let Some((u0, v0, u1, v1)) = px.bbox else {
                continue;
            };
            let (w, h) = (u1 - u0, v1 - v0);
            let (hint, colour) = match o.kind {
                ObjectKind::Placard => (Hint::Pixel(u0 + w / 2, v0 + h / 12), Colour::White),
                // The lamp is the top of the light buoy, as wide as the box and as tall.
                ObjectKind::LightBuoy => (
                    Hint::Pixel(u0 + w / 2, v0 + w / 2),
                    o.lamp_colour(0.0).unwrap_or(Colour::Red),
                ),
                _ => (Hint::Pixel(u0 + w / 2, v0 + h / 2), o.colour),
            };
            lut.seed(&frame.image, hint, colour);
        }
    }
}

/// Counts over many frames, per class.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Evaluation {
    /// Per class: (found, counted objects).
    pub recall: std::collections::BTreeMap<String, (usize, usize)>,
    /// Per class: (right, detections that were not of don't-care objects).
    pub precision: std::collections::BTreeMap<String, (usize, usize)>,
    /// What became of every counted object.
    pub outcomes: Vec<Outcome>,
    /// Pixels classified, summed over frames.
    pub classified_px: usize,
    /// Pixels sampled by the sparse pass, summed over frames.
    pub sampled_px: usize,
    /// Frames run.
    pub frames: usize,
    /// Every counted object that was not found: (frame, the object).
    pub misses: Vec<(u64, TruthObject)>,
    /// Per frame, in order: (objects found, objects counted).
    pub per_frame: Vec<(usize, usize)>,
}

impl Evaluation {
    /// Add one frame's score.
    pub fn add(&mut self, s: &FrameScore) {
        for o in &s.objects {
            let e = self.recall.entry(format!("{:?}", o.class)).or_default();
            e.0 += usize::from(o.found.is_some());
            e.1 += 1;
        }
        for (class, verdict) in &s.claimed {
            if *verdict == Verdict::DontCare {
                continue;
            }
            let e = self.precision.entry(format!("{class:?}")).or_default();
            e.0 += usize::from(*verdict == Verdict::Right);
            e.1 += 1;
        }
        self.outcomes.extend_from_slice(&s.objects);
        self.per_frame.push((s.found(), s.objects.len()));
        self.frames += 1;
    }

    /// Recall over the frames in `frames`.
    pub fn recall_over(&self, frames: std::ops::Range<usize>) -> f64 {
        let (a, b) = self.per_frame
            [frames.start.min(self.per_frame.len())..frames.end.min(self.per_frame.len())]
            .iter()
            .fold((0, 0), |(a, b), (x, y)| (a + x, b + y));
        a as f64 / b.max(1) as f64
    }

    /// Recall over all classes.
    pub fn overall_recall(&self) -> f64 {
        let (a, b) = self
            .recall
            .values()
            .fold((0, 0), |(a, b), (x, y)| (a + x, b + y));
        a as f64 / b.max(1) as f64
    }

    /// Precision over all classes.
    pub fn overall_precision(&self) -> f64 {
        let (a, b) = self
            .precision
            .values()
            .fold((0, 0), |(a, b), (x, y)| (a + x, b + y));
        if b == 0 { 1.0 } else { a as f64 / b as f64 }
    }

    /// RMS relative range error of the right detections whose truth range is in `window`.
    pub fn range_rms(&self, window: std::ops::Range<f64>) -> Option<f64> {
        let e: Vec<f64> = self
            .outcomes
            .iter()
            .filter(|o| window.contains(&o.range_m))
            .filter_map(|o| o.found?.range_m.map(|d| (d - o.range_m) / o.range_m))
            .collect();
        (!e.is_empty()).then(|| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt())
    }
}

/// Run the sparse pipeline of every camera of `rig` over `frames` seeded random scenes (frame
/// k from camera k mod 4, lit by `light(k)`), each camera keeping its own LUT from its
/// calibration hints (taken in `calibration`) across the frames, as it would on the water.
pub fn evaluate(
    rig: &[CameraConfig],
    config: &crate::vision::pipeline::VisionConfig,
    frames: u64,
    light: impl Fn(u64) -> Lighting,
    calibration: Lighting,
    max_range_m: f64,
) -> Evaluation {
    use crate::vision::pipeline::CameraVision;
    let mut luts: Vec<ColourLut> = rig
        .iter()
        .map(|c| calibrated_lut_in(c, calibration))
        .collect();
    let visions: Vec<CameraVision> = rig.iter().map(|c| CameraVision::new(c, config)).collect();
    let renderers: Vec<Renderer> = rig.iter().map(|c| Renderer::new(c.model())).collect();
    let mut eval = Evaluation::default();
    for f in 0..frames {
        let k = (f % rig.len() as u64) as usize;
        let camera = &rig[k];
        let scene = random_scene(f, camera, light(f));
        let frame = renderers[k].render(&scene.scene(), &scene.camera_pose(camera), f);
        let t = truth(&scene, camera, &frame, max_range_m);
        let r = visions[k].process(
            &frame.image,
            &mut luts[k],
            scene.rpy_rad[0],
            scene.rpy_rad[1],
        );
        eval.classified_px += r.classified_px;
        eval.sampled_px += r.sampled_px;
        let s = score(camera, &t, &r.detections);
        let counted = t.iter().filter(|o| o.counts);
        eval.misses.extend(
            counted
                .zip(&s.objects)
                .filter(|(_, o)| o.found.is_none())
                .map(|(o, _)| (f, *o)),
        );
        eval.add(&s);
    }
    eval
}
