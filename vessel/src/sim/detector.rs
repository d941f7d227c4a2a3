//! `--vision detections`: what the vision stage of paper §2.5 would report, drawn straight from
//! the world without drawing a pixel, for large fast fleets.
//!
//! Each camera frame, every object the camera could see (in its image, within the measured
//! ranges, not hidden behind a nearer object or vessel, a light buoy's lamp lit) is found with
//! the recall the pixel pipeline reached on rendered frames at that class and range, with its
//! bearing and range perturbed by the errors measured there, and mislabelled (a wrong colour or
//! symbol) at the rate the pipeline made wrong detections of that class. The figures come from
//! [`DetectionNoise::measure`] over seeded rendered frames and are committed as
//! `config/vision-noise.json`, with the command that made them.
//!
//! Misses and errors are drawn independently per frame; on rendered frames they are correlated
//! from one frame to the next (the same glare hides a buoy for a while). The model does not
//! report other vessels: the pixel pipeline does not detect them either, though they hide what
//! is behind them.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use shared::messages::{Colour, ObjectClass, Symbol};

use super::camera_scenes::Evaluation;
use super::render::{CameraPose, VesselShape};
use super::world::{ObjectKind, WorldObject};
use crate::vision::camera::{CameraConfig, SphericalCamera};
use crate::vision::pipeline::VisionDetection;
use crate::vision::range::RangeEstimate;

/// The committed noise model (see the module docs).
pub const DEFAULT_NOISE_JSON: &str = include_str!("../../../config/vision-noise.json");

/// What the pixel pipeline achieved, per class and range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionNoise {
    /// How the figures were measured.
    pub measured_by: String,
    /// Upper edges of the range bins, m, increasing; nothing further than the last is seen.
    pub range_bins_m: Vec<f64>,
    /// Per class.
    pub classes: Vec<ClassNoise>,
}

/// One class's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassNoise {
    /// The class.
    pub class: ObjectClass,
    /// Counted objects behind each bin's figures.
    pub objects: Vec<usize>,
    /// Per bin: share of the objects found.
    pub recall: Vec<f64>,
    /// Per bin: RMS of the range error of right detections relative to the range.
    pub range_error_fraction: Vec<f64>,
    /// RMS bearing error of right detections, rad.
    pub bearing_error_rad: f64,
    /// Wrong detections claiming this class, per counted object of it.
    pub wrong_per_object: f64,
}

impl DetectionNoise {
    /// The committed model.
    pub fn committed() -> Result<Self, String> {
        Self::from_json(DEFAULT_NOISE_JSON)
    }

    /// Parse and check a model.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let m: Self = serde_json::from_str(text).map_err(|e| format!("vision noise model: {e}"))?;
        m.check()?;
        Ok(m)
    }

    /// Why the model cannot be used, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        let bins = &self.range_bins_m;
        if bins.is_empty()
            || bins.iter().any(|b| !(b.is_finite() && *b > 0.0))
            || bins.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(format!(
                "vision noise model: range bins {bins:?} must be positive and increasing"
            ));
        }
        for c in &self.classes {
            let per_bin = [
                c.objects.len(),
                c.recall.len(),
                c.range_error_fraction.len(),
            ];
            if per_bin.iter().any(|n| *n != bins.len()) {
                return Err(format!(
                    "vision noise model: {:?} needs one figure per range bin",
                    c.class
                ));
            }
            let share = |x: &f64| x.is_finite() && (0.0..=1.0).contains(x);
            let usable = c.recall.iter().all(share)
                && c.range_error_fraction.iter().all(share)
                && (0.0..0.5).contains(&c.bearing_error_rad)
                && share(&c.wrong_per_object);
            if !usable {
                return Err(format!(
                    "vision noise model: {:?} has a figure out of range",
                    c.class
                ));
            }
        }
        Ok(())
    }

    /// The model of what `e` measured: its objects binned by range. A bin with no objects
    /// takes the figures of the nearest bin below it that has some (zero recall if none).
    pub fn measure(e: &Evaluation, range_bins_m: &[f64], measured_by: &str) -> Self {
        let bin_of = |r: f64| range_bins_m.iter().position(|b| r <= *b);
        let mut classes = Vec::new();
        for class in [
            ObjectClass::Buoy,
            ObjectClass::Totem,
            ObjectClass::Placard,
            ObjectClass::LightBuoy,
        ] {
            let of_class: Vec<_> = e.outcomes.iter().filter(|o| o.class == class).collect();
            if of_class.is_empty() {
                continue;
            }
            let n = range_bins_m.len();
            let (mut objects, mut found) = (vec![0usize; n], vec![0usize; n]);
            let mut range_sq = vec![(0.0f64, 0usize); n];
            let mut bearing_sq = (0.0f64, 0usize);
            for o in &of_class {
                let Some(b) = bin_of(o.range_m) else { continue };
                objects[b] += 1;
                if let Some(f) = o.found {
                    found[b] += 1;
                    bearing_sq.0 += f.bearing_error_rad.powi(2);
                    bearing_sq.1 += 1;
                    if let Some(r) = f.range_m {
                        range_sq[b].0 += ((r - o.range_m) / o.range_m).powi(2);
                        range_sq[b].1 += 1;
                    }
                }
            }
            let mut recall = vec![0.0; n];
            let mut range_error_fraction = vec![0.0; n];
            for b in 0..n {
                recall[b] = match objects[b] {
                    0 if b > 0 => recall[b - 1],
                    0 => 0.0,
                    k => found[b] as f64 / k as f64,
                };
                range_error_fraction[b] = match range_sq[b] {
                    (_, 0) if b > 0 => range_error_fraction[b - 1],
                    (_, 0) => 0.0,
                    (s, k) => (s / k as f64).sqrt().min(1.0),
                };
            }
            let name = format!("{class:?}");
            let (right, claimed) = e.precision.get(&name).copied().unwrap_or((0, 0));
            classes.push(ClassNoise {
                class,
                recall,
                range_error_fraction,
                bearing_error_rad: (bearing_sq.0 / bearing_sq.1.max(1) as f64).sqrt(),
                wrong_per_object: ((claimed - right) as f64 / of_class.len() as f64).min(1.0),
                objects,
            });
        }
        Self {
            measured_by: measured_by.to_owned(),
            range_bins_m: range_bins_m.to_vec(),
            classes,
        }
    }

    /// The recall the model gives `class` at `range_m` (`None` beyond its bins or for a class
    /// it does not know).
    pub fn recall_at(&self, class: ObjectClass, range_m: f64) -> Option<f64> {
        Some(self.class(class)?.recall[self.bin(range_m)?])
    }

    fn class(&self, class: ObjectClass) -> Option<&ClassNoise> {
        self.classes.iter().find(|c| c.class == class)
    }

    fn bin(&self, range_m: f64) -> Option<usize> {
        self.range_bins_m.iter().position(|b| range_m <= *b)
    }
}

/// Where an object shows, in NED about its position: half its width, and its top and bottom
/// (down, m; the waterline is 0).
fn extent(o: &WorldObject) -> (f64, f64, f64) {
    let h = o.height();
    match o.kind {
        ObjectKind::Buoy => (o.radius_m, -1.5 * o.radius_m, 0.0),
        ObjectKind::Totem | ObjectKind::LightBuoy => (o.radius_m, -h, 0.0),
        ObjectKind::Placard => (o.radius_m, -h, -(h - 2.0 * o.radius_m)),
    }
}

/// One object as a camera sees it, before noise.
struct Sighting<'a> {
    object: &'a WorldObject,
    colour: Colour,
    range_m: f64,
    /// Horizontal bearing in NED, rad.
    azimuth_rad: f64,
    /// Horizontal half-width as an angle, rad.
    half_angle_rad: f64,
    bbox: (f64, f64, f64, f64),
}

/// The simulated detector of one vessel.
#[derive(Debug, Clone)]
pub struct SimulatedDetector {
    noise: DetectionNoise,
    cameras: Vec<(CameraConfig, SphericalCamera)>,
    rng: ChaCha8Rng,
}

impl SimulatedDetector {
    /// A detector for `cameras` drawing from `noise`, seeded.
    pub fn new(noise: DetectionNoise, cameras: &[CameraConfig], seed: u64) -> Self {
        Self {
            noise,
            cameras: cameras.iter().map(|c| (c.clone(), c.model())).collect(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// What camera `camera` reports of `objects` at `time_s` from a vessel at
    /// `position_ned_m` with attitude `rpy_rad`, with `others` on the water.
    pub fn frame(
        &mut self,
        camera: usize,
        objects: &[WorldObject],
        others: &[VesselShape],
        position_ned_m: Vector3<f64>,
        rpy_rad: [f64; 3],
        time_s: f64,
    ) -> Vec<VisionDetection> {
        let Some((config, model)) = self.cameras.get(camera) else {
            return Vec::new();
        };
        let pose = CameraPose::of(&config.mount(), position_ned_m, rpy_rad);
        let far = self.noise.range_bins_m.last().copied().unwrap_or(0.0);
        let mut seen: Vec<Sighting> = objects
            .iter()
            .filter_map(|o| sighting(o, model, &pose, time_s, far))
            .collect();
        // A sighting hides when something nearer covers more than 30% of its width.
        let blockers: Vec<(f64, f64, f64)> = seen
            .iter()
            .map(|s| (s.range_m, s.azimuth_rad, s.half_angle_rad))
            .chain(others.iter().filter_map(|v| {
                let (dn, de) = (
                    v.north_m - pose.position_ned_m.x,
                    v.east_m - pose.position_ned_m.y,
                );
                let r = dn.hypot(de);
                (r > 1.0).then(|| (r, de.atan2(dn), (1.8 / r).atan()))
            }))
            .collect();
        seen.retain(|s| {
            blockers.iter().all(|(r, az, half)| {
                if *r >= s.range_m - 1e-6 {
                    return true;
                }
                let d = crate::kinematics::wrap_angle(az - s.azimuth_rad).abs();
                let overlap = (half + s.half_angle_rad - d).clamp(0.0, 2.0 * s.half_angle_rad);
                overlap <= 0.3 * 2.0 * s.half_angle_rad
            })
        });

        let rng = &mut self.rng;
        let mut out = Vec::new();
        for s in &seen {
            let class = s.object.kind.class();
            let (Some(noise), Some(bin)) = (self.noise.class(class), self.noise.bin(s.range_m))
            else {
                continue;
            };
            let found = rng.random::<f64>() < noise.recall[bin];
            let wrong = rng.random::<f64>() < noise.wrong_per_object;
            let mut emit = |colour: Colour, symbol: Option<Symbol>, rng: &mut ChaCha8Rng| {
                let d = detection(
                    s, class, colour, symbol, noise, bin, model, &pose, rpy_rad[2], rng,
                );
                out.extend(d);
            };
            if found {
                emit(s.colour, s.object.symbol, rng);
            }
            if wrong {
                let others: Vec<Colour> =
                    Colour::ALL.into_iter().filter(|c| *c != s.colour).collect();
                let colour = others[rng.random_range(0..others.len())];
                emit(colour, s.object.symbol, rng);
            }
        }
        out
    }
}

fn sighting<'a>(
    o: &'a WorldObject,
    model: &SphericalCamera,
    pose: &CameraPose,
    time_s: f64,
    far_m: f64,
) -> Option<Sighting<'a>> {
    let colour = match o.kind {
        ObjectKind::LightBuoy => o.lamp_colour(time_s)?,
        _ => o.colour,
    };
    let c = pose.position_ned_m;
    let (dn, de) = (o.north_m - c.x, o.east_m - c.y);
    let range_m = dn.hypot(de);
    if !(0.5..=far_m).contains(&range_m) {
        return None;
    }
    let (half_w, top, bottom) = extent(o);
    // Across the line of sight, horizontally.
    let across = Vector3::new(-de, dn, 0.0) / range_m;
    let centre = Vector3::new(o.north_m, o.east_m, 0.5 * (top + bottom));
    let points = [
        Vector3::new(o.north_m, o.east_m, top),
        Vector3::new(o.north_m, o.east_m, bottom),
        centre + across * half_w,
        centre - across * half_w,
    ];
    let r_cn = pose.rotation_nc.transpose();
    let mut bbox = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for p in points {
        let ray = r_cn * (p - c);
        if ray.z <= 0.0 {
            return None;
        }
        let px = model.pixel(&ray.normalize())?;
        bbox = (
            bbox.0.min(px.u),
            bbox.1.min(px.v),
            bbox.2.max(px.u),
            bbox.3.max(px.v),
        );
    }
    let inside = bbox.0 > 1.0
        && bbox.1 > 1.0
        && bbox.2 + 2.0 < f64::from(model.width)
        && bbox.3 + 2.0 < f64::from(model.height);
    inside.then(|| Sighting {
        object: o,
        colour,
        range_m,
        azimuth_rad: de.atan2(dn),
        half_angle_rad: (half_w / range_m).atan(),
        bbox,
    })
}

#[allow(clippy::too_many_arguments)]
fn detection(
    s: &Sighting,
    class: ObjectClass,
    colour: Colour,
    symbol: Option<Symbol>,
    noise: &ClassNoise,
    bin: usize,
    model: &SphericalCamera,
    pose: &CameraPose,
    yaw_rad: f64,
    rng: &mut ChaCha8Rng,
) -> Option<VisionDetection> {
    let gauss = |rng: &mut ChaCha8Rng, sigma: f64| {
        Normal::new(0.0, sigma.max(1e-12)).map_or(0.0, |n| n.sample(rng))
    };
    let bearing_error = gauss(rng, noise.bearing_error_rad);
    let range_m = (s.range_m * (1.0 + gauss(rng, noise.range_error_fraction[bin]))).max(0.5);
    let (_, top, bottom) = extent(s.object);
    let c = pose.position_ned_m;
    let (dn, de) = (s.object.north_m - c.x, s.object.east_m - c.y);
    // The ray to the centre, turned about the vertical by the bearing error.
    let (sb, cb) = bearing_error.sin_cos();
    let turn = |v: Vector3<f64>| Vector3::new(cb * v.x - sb * v.y, sb * v.x + cb * v.y, v.z);
    let r_cn = pose.rotation_nc.transpose();
    let centre = turn(Vector3::new(dn, de, 0.5 * (top + bottom) - c.z));
    let ray_camera = (r_cn * centre).normalize();
    model.pixel(&ray_camera)?;
    // Bearing from the bow: the NED azimuth less the heading.
    let bearing_rad = crate::kinematics::wrap_angle(centre.y.atan2(centre.x) - yaw_rad);
    let camera_height_m = -c.z;
    let (u0, v0, u1, v1) = s.bbox;
    let width = (u1 - u0) * model.pitch_rad[0];
    let height = (v1 - v0) * model.pitch_rad[1];
    Some(VisionDetection {
        class,
        colour,
        symbol,
        ray_camera,
        bearing_rad,
        base_declination_rad: (camera_height_m + bottom).atan2(range_m),
        angular_width_rad: width,
        angular_height_rad: height,
        range: Some(RangeEstimate {
            range_m,
            variance_m2: (noise.range_error_fraction[bin] * s.range_m)
                .powi(2)
                .max(1e-4),
            geometry: 0,
            cues: Vec::new(),
        }),
        bbox: (u0, v0, u1, v1),
        confidence: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::camera_scenes::light_buoy;
    use crate::vision::camera::default_rig;

    fn model(recall: f64) -> DetectionNoise {
        let bins = vec![10.0, 20.0, 30.0, 40.0];
        let class = |class| ClassNoise {
            class,
            objects: vec![100; 4],
            recall: vec![recall; 4],
            range_error_fraction: vec![0.01, 0.02, 0.04, 0.05],
            bearing_error_rad: 0.002,
            wrong_per_object: 0.0,
        };
        DetectionNoise {
            measured_by: "test".into(),
            range_bins_m: bins,
            classes: vec![
                class(ObjectClass::Buoy),
                class(ObjectClass::Totem),
                class(ObjectClass::LightBuoy),
            ],
        }
    }

    fn level() -> (Vector3<f64>, [f64; 3]) {
        (Vector3::zeros(), [0.0, 0.0, 0.0])
    }

    #[test]
    fn the_committed_model_is_valid_and_covers_every_class() {
        let m = DetectionNoise::committed().expect("valid");
        assert!(m.measured_by.contains("vision_stats"), "{}", m.measured_by);
        for class in [
            ObjectClass::Buoy,
            ObjectClass::Totem,
            ObjectClass::Placard,
            ObjectClass::LightBuoy,
        ] {
            let c = m
                .class(class)
                .unwrap_or_else(|| panic!("{class:?} missing"));
            assert!(
                c.objects.iter().sum::<usize>() >= 100,
                "{class:?}: few objects"
            );
        }
    }

    #[test]
    fn bad_models_are_refused() {
        let mut m = model(0.9);
        m.range_bins_m = vec![10.0, 5.0, 30.0, 40.0];
        assert!(m.check().is_err());
        let mut m = model(0.9);
        m.classes[0].recall[1] = 1.5;
        assert!(m.check().is_err());
        let mut m = model(0.9);
        m.classes[0].recall.pop();
        assert!(m.check().is_err());
        assert!(DetectionNoise::from_json("{}").is_err());
    }

    #[test]
    fn detections_follow_the_model_recall_and_errors() {
        let rig = default_rig();
        let mut d = SimulatedDetector::new(model(0.7), &rig, 3);
        // Buoys 15 m and 35 m ahead, apart so neither hides the other.
        let objects = [
            WorldObject::buoy(Colour::Red, 15.0, -2.0, 0.5),
            WorldObject::buoy(Colour::Green, 35.0, 4.0, 0.5),
        ];
        let (p, rpy) = level();
        let (mut found, mut bearing_sq, mut range_sq) = ([0usize; 2], 0.0, [0.0f64; 2]);
        let frames = 2000;
        for f in 0..frames {
            for det in d.frame(0, &objects, &[], p, rpy, f as f64 * 0.2) {
                let k = usize::from(det.colour == Colour::Green);
                let o = &objects[k];
                let truth_bearing = (o.east_m - 1.5 * 0.0).atan2(o.north_m - 1.5);
                let truth_range = (o.north_m - 1.5).hypot(o.east_m);
                found[k] += 1;
                bearing_sq += (det.bearing_rad - truth_bearing).powi(2);
                let r = det.range.as_ref().expect("ranged");
                range_sq[k] += ((r.range_m - truth_range) / truth_range).powi(2);
                assert!(det.ray_camera.z > 0.9, "ahead: {:?}", det.ray_camera);
                assert_eq!(det.class, ObjectClass::Buoy);
            }
        }
        for n in found {
            let recall = n as f64 / frames as f64;
            // 2000 draws at p = 0.7: σ ≈ 0.01.
            assert!((recall - 0.7).abs() < 0.04, "recall {recall}");
        }
        let n = (found[0] + found[1]) as f64;
        let bearing_rms = (bearing_sq / n).sqrt();
        assert!(
            (bearing_rms - 0.002).abs() < 0.0003,
            "bearing RMS {bearing_rms}"
        );
        let near = (range_sq[0] / found[0] as f64).sqrt();
        let far = (range_sq[1] / found[1] as f64).sqrt();
        assert!((near - 0.02).abs() < 0.003, "15 m range error {near}");
        assert!((far - 0.05).abs() < 0.006, "35 m range error {far}");
    }

    #[test]
    fn what_a_camera_cannot_see_is_never_reported() {
        let rig = default_rig();
        let mut d = SimulatedDetector::new(model(1.0), &rig, 5);
        let (p, rpy) = level();
        let behind = WorldObject::buoy(Colour::Red, -20.0, 0.0, 0.5);
        let too_far = WorldObject::buoy(Colour::Red, 60.0, 0.0, 0.5);
        let off_axis = WorldObject::buoy(Colour::Red, 5.0, 20.0, 0.5);
        // A small buoy straight behind a big one.
        let front = WorldObject::buoy(Colour::Green, 10.0, 0.0, 0.75);
        let hidden = WorldObject::buoy(Colour::Yellow, 25.0, 0.0, 0.25);
        let objects = [behind, too_far, off_axis, front, hidden];
        for f in 0..50 {
            let seen = d.frame(0, &objects, &[], p, rpy, f as f64);
            assert_eq!(seen.len(), 1, "{seen:?}");
            assert_eq!(seen[0].colour, Colour::Green);
        }
        // The stern camera sees the buoy behind; the forward one's view is blocked by a vessel.
        let seen = d.frame(3, &objects, &[], p, rpy, 0.0);
        assert!(seen.iter().any(|s| s.colour == Colour::Red), "{seen:?}");
        let boat = VesselShape {
            north_m: 6.0,
            east_m: 0.0,
            yaw_rad: 1.0,
        };
        assert!(d.frame(0, &objects, &[boat], p, rpy, 0.0).is_empty());
    }

    #[test]
    fn a_dark_lamp_is_not_seen_and_a_lit_one_shows_its_colour() {
        let rig = default_rig();
        let mut d = SimulatedDetector::new(model(1.0), &rig, 9);
        let (p, rpy) = level();
        let objects = [light_buoy(vec![Colour::Blue, Colour::Red], 20.0, 0.0)];
        // One second per colour, then two dark.
        let at = |d: &mut SimulatedDetector, t: f64| d.frame(0, &objects, &[], p, rpy, t);
        assert_eq!(at(&mut d, 0.5)[0].colour, Colour::Blue);
        assert_eq!(at(&mut d, 1.5)[0].colour, Colour::Red);
        assert!(at(&mut d, 2.5).is_empty());
        assert!(at(&mut d, 3.5).is_empty());
    }

    #[test]
    fn mislabels_come_at_the_measured_rate_and_never_with_the_true_colour() {
        let rig = default_rig();
        let mut m = model(1.0);
        m.classes[0].wrong_per_object = 0.2;
        let mut d = SimulatedDetector::new(m, &rig, 11);
        let (p, rpy) = level();
        let objects = [WorldObject::buoy(Colour::Red, 15.0, 0.0, 0.5)];
        let mut wrong = 0;
        for f in 0..2000 {
            let seen = d.frame(0, &objects, &[], p, rpy, f as f64);
            assert!(seen.iter().filter(|s| s.colour == Colour::Red).count() == 1);
            wrong += seen.iter().filter(|s| s.colour != Colour::Red).count();
        }
        let rate = wrong as f64 / 2000.0;
        assert!((rate - 0.2).abs() < 0.03, "wrong rate {rate}");
    }
}
