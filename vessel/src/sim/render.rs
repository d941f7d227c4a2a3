//! Camera images of the simulated world, drawn through the spherical camera model of §2.5.1
//! (eq. 20) at the camera's true pose, roll and pitch included, so the vision pipeline of
//! [`crate::vision`] runs on pixels it has never seen the truth of.
//!
//! Each pixel's ray (precomputed once per camera, rotated per frame) is traced against the
//! scene: the sky (a gradient from horizon to zenith with the sun's disc and glare), the water
//! (a plane at the surface whose normal is tilted by three travelling waves; Schlick's Fresnel
//! mix of the water body and the reflected sky; sun glints; sparse specular speckle), spherical
//! buoys floating half a radius up, cylindrical totems, placards (a white board facing one way
//! with a coloured circle, triangle or cross), the light buoy (a black post under a lamp that
//! shows its colour sequence), and other WAM-Vs (two grey pontoons under a deck). Surfaces are
//! Lambertian under a sun and a sky ambient whose strength and colour follow the time of day and
//! the cloud cover, so a look-up table trained at noon sees different colours at dusk. The
//! sensor adds exposure, gamma, noise and 8-bit quantisation.
//!
//! Beside the image the renderer returns, per object, how many pixels it covers and how many
//! of those are unoccluded: the ground truth the vision tests score against.

use image::RgbImage;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use shared::messages::{Colour, Symbol};

use super::world::{ObjectKind, WorldObject};
use crate::vision::camera::{PixelPoint, SphericalCamera};

type V3 = Vector3<f32>;

/// Light on the scene: the time of day (hours, local solar time) and the cloud cover (0 clear,
/// 1 overcast). A world file's `[lighting]` gives it at the start of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Local solar time, h (sunrise about 6:30, sunset about 18:30).
    pub time_of_day_h: f64,
    /// Cloud cover in [0, 1].
    pub cloud: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Self::noon()
    }
}

impl Lighting {
    /// Noon, clear sky.
    pub fn noon() -> Self {
        Self {
            time_of_day_h: 12.0,
            cloud: 0.0,
        }
    }

    /// The light `elapsed_s` later (the clock moves on; the cloud stays).
    pub fn after(&self, elapsed_s: f64) -> Self {
        Self {
            time_of_day_h: (self.time_of_day_h + elapsed_s / 3600.0).rem_euclid(24.0),
            cloud: self.cloud,
        }
    }

    /// Why this light cannot be drawn, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        if !(self.time_of_day_h.is_finite() && (0.0..24.0).contains(&self.time_of_day_h)) {
            return Err(format!(
                "time_of_day_h {} must be in [0, 24)",
                self.time_of_day_h
            ));
        }
        if !(self.cloud.is_finite() && (0.0..=1.0).contains(&self.cloud)) {
            return Err(format!("cloud {} must be in [0, 1]", self.cloud));
        }
        Ok(())
    }

    /// The sun's elevation, rad (negative after sunset).
    pub fn sun_elevation_rad(&self) -> f64 {
        // Near the equator the sun climbs to ~70° and moves east to west.
        let hour_angle = (self.time_of_day_h - 12.5) / 12.0 * std::f64::consts::PI;
        (70f64.to_radians().sin() * hour_angle.cos()).asin()
    }

    fn sun_direction(&self) -> V3 {
        let elevation = self.sun_elevation_rad();
        // Azimuth from east (morning) through north to west (evening).
        let azimuth = std::f64::consts::FRAC_PI_2
            - (self.time_of_day_h - 6.5) / 6.0 * std::f64::consts::FRAC_PI_2;
        let (se, ce) = elevation.sin_cos();
        V3::new(
            (ce * azimuth.cos()) as f32,
            (ce * azimuth.sin()) as f32,
            -se as f32,
        )
    }

    /// (sun colour × strength, sky ambient colour × strength), linear RGB.
    fn light(&self) -> (V3, V3) {
        let e = self.sun_elevation_rad().max(0.0) as f32;
        let cloud = self.cloud.clamp(0.0, 1.0) as f32;
        // Low sun: longer path through the air, redder and weaker.
        let low = (1.0 - (e / 0.5).min(1.0)).powi(2);
        let warm = V3::new(1.0, 1.0 - 0.45 * low, 1.0 - 0.75 * low);
        let strength = (e.sin() / 0.94).powf(0.6) * (1.0 - 0.8 * cloud);
        let sun = warm * (1.3 * strength);
        let sky_strength = 0.08 + 0.5 * (e.sin() / 0.94).powf(0.5);
        let sky_tint = V3::new(0.8, 0.9, 1.1).lerp(&V3::new(1.0, 0.85, 0.7), low);
        let ambient = sky_tint.lerp(&V3::new(0.95, 0.95, 0.95), cloud) * sky_strength;
        (sun, ambient)
    }
}

pub use crate::vision::camera::CameraPose;

/// Another WAM-V in view: two pontoons under a deck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VesselShape {
    /// Its centre, m north.
    pub north_m: f64,
    /// Its centre, m east.
    pub east_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
}

/// What one object looks like in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ObjectPixels {
    /// Pixels whose ray meets the object in front of the water, occluded or not.
    pub silhouette: u32,
    /// Of those, the pixels where it is the nearest thing.
    pub visible: u32,
    /// Bounding box of the visible pixels (u0, v0, u1, v1), inclusive.
    pub bbox: Option<(u32, u32, u32, u32)>,
}

/// A rendered frame and its ground truth.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// The image.
    pub image: RgbImage,
    /// Per scene object, in the order of [`Scene::objects`].
    pub objects: Vec<ObjectPixels>,
    /// Per other vessel, in the order of [`Scene::vessels`].
    pub vessels: Vec<ObjectPixels>,
}

/// What is in the world at the instant of a frame.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Buoys, totems, placards, the light buoy.
    pub objects: &'a [WorldObject],
    /// Other vessels.
    pub vessels: &'a [VesselShape],
    /// Simulation time, s (waves move; the light buoy cycles).
    pub time_s: f64,
    /// The light.
    pub lighting: Lighting,
}

/// Linear-RGB albedo of each paint.
pub fn albedo(colour: Colour) -> V3 {
    match colour {
        Colour::Red => V3::new(0.62, 0.05, 0.04),
        Colour::Green => V3::new(0.05, 0.42, 0.10),
        Colour::Blue => V3::new(0.04, 0.10, 0.55),
        Colour::Yellow => V3::new(0.70, 0.58, 0.04),
        Colour::White => V3::new(0.80, 0.80, 0.78),
        Colour::Black => V3::new(0.035, 0.035, 0.035),
        Colour::Orange => V3::new(0.80, 0.22, 0.02),
    }
}

/// One traced surface: a closed-form ray test, a material, and the object it belongs to.
#[derive(Debug, Clone, Copy)]
enum Shape {
    Sphere {
        centre: V3,
        radius: f32,
    },
    /// A vertical cylinder from `top` (NED z, negative up) to `bottom`.
    Cylinder {
        north: f32,
        east: f32,
        radius: f32,
        top: f32,
        bottom: f32,
    },
    /// A vertical board facing `normal` (horizontal), with half-width and its z span.
    Board {
        centre: V3,
        normal: V3,
        half_width: f32,
        top: f32,
        bottom: f32,
        symbol: Symbol,
    },
    /// An oriented box: centre, axes (unit), half extents.
    Box {
        centre: V3,
        axes: [V3; 3],
        half: [f32; 3],
    },
}

#[derive(Debug, Clone, Copy)]
enum Material {
    Paint(V3),
    /// Emits its colour regardless of the light.
    Lamp(V3),
    /// A placard: white board, the symbol painted on it.
    Placard {
        symbol_albedo: V3,
    },
}

#[derive(Debug, Clone, Copy)]
struct Primitive {
    shape: Shape,
    material: Material,
    /// Index into the scene's objects, or objects.len() + vessel index.
    owner: usize,
    /// A bounding sphere for the pixel-box culling.
    bound_centre: Vector3<f64>,
    bound_radius: f64,
}

struct Hit {
    t: f32,
    normal: V3,
    /// Board coordinates (along, up from the bottom), for placards.
    board: Option<(f32, f32)>,
}

impl Shape {
    fn intersect(&self, o: &V3, d: &V3) -> Option<Hit> {
        match *self {
            Shape::Sphere { centre, radius } => {
                let oc = o - centre;
                let b = oc.dot(d);
                let c = oc.dot(&oc) - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                (t > 0.0).then(|| Hit {
                    t,
                    normal: (o + d * t - centre) / radius,
                    board: None,
                })
            }
            Shape::Cylinder {
                north,
                east,
                radius,
                top,
                bottom,
            } => {
                let (ox, oy) = (o.x - north, o.y - east);
                let a = d.x * d.x + d.y * d.y;
                let b = ox * d.x + oy * d.y;
                let c = ox * ox + oy * oy - radius * radius;
                let mut best: Option<Hit> = None;
                if a > 1e-12 {
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = o.z + d.z * t;
                        if t > 0.0 && z >= top && z <= bottom {
                            let p = o + d * t;
                            best = Some(Hit {
                                t,
                                normal: V3::new(p.x - north, p.y - east, 0.0) / radius,
                                board: None,
                            });
                        }
                    }
                }
                // The top cap, seen from above.
                if d.z.abs() > 1e-9 {
                    let t = (top - o.z) / d.z;
                    let p = o + d * t;
                    let (px, py) = (p.x - north, p.y - east);
                    if t > 0.0
                        && px * px + py * py <= radius * radius
                        && best.as_ref().is_none_or(|h| t < h.t)
                    {
                        best = Some(Hit {
                            t,
                            normal: V3::new(0.0, 0.0, -1.0),
                            board: None,
                        });
                    }
                }
                best
            }
            Shape::Board {
                centre,
                normal,
                half_width,
                top,
                bottom,
                ..
            } => {
                let denom = d.dot(&normal);
                if denom >= -1e-6 {
                    return None; // seen from behind or edge on: the back is not drawn
                }
                let t = (centre - o).dot(&normal) / denom;
                if t <= 0.0 {
                    return None;
                }
                let p = o + d * t;
                let along_axis = V3::new(-normal.y, normal.x, 0.0);
                let along = (p - centre).dot(&along_axis);
                if along.abs() > half_width || p.z < top || p.z > bottom {
                    return None;
                }
                Some(Hit {
                    t,
                    normal,
                    board: Some((along / half_width, (bottom - p.z) / (bottom - top))),
                })
            }
            Shape::Box { centre, axes, half } => {
                let p = o - centre;
                let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
                let mut normal = V3::zeros();
                for k in 0..3 {
                    let e = axes[k].dot(&p);
                    let f = axes[k].dot(d);
                    if f.abs() < 1e-9 {
                        if e.abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let (mut ta, mut tb) = ((-half[k] - e) / f, (half[k] - e) / f);
                    let mut n = -axes[k];
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                        n = axes[k];
                    }
                    if ta > t0 {
                        t0 = ta;
                        normal = n;
                    }
                    t1 = t1.min(tb);
                    if t0 > t1 {
                        return None;
                    }
                }
                (t0 > 0.0).then_some(Hit {
                    t: t0,
                    normal,
                    board: None,
                })
            }
        }
    }
}

/// Whether board coordinates (along in [-1, 1], up in [0, 1]) fall on the symbol, which fills
/// the middle of the board.
fn on_symbol(symbol: Symbol, along: f32, up: f32) -> bool {
    // Symbol coordinates in [-1, 1] over the middle 60% of the board.
    let x = along / 0.6;
    let y = (up - 0.5) / 0.3;
    match symbol {
        Symbol::Circle => x * x + y * y <= 1.0,
        Symbol::Triangle => (-1.0..=1.0).contains(&y) && x.abs() <= (1.0 - y) / 2.0,
        Symbol::Cross => (x.abs() <= 1.0 && y.abs() <= 0.3) || (x.abs() <= 0.3 && y.abs() <= 1.0),
    }
}

fn primitives(scene: &Scene) -> Vec<Primitive> {
    let mut out = Vec::new();
    for (owner, o) in scene.objects.iter().enumerate() {
        let (n, e, r) = (o.north_m as f32, o.east_m as f32, o.radius_m as f32);
        let h = o.height() as f32;
        let mut push = |shape: Shape, material: Material, centre: [f64; 3], radius: f64| {
            out.push(Primitive {
                shape,
                material,
                owner,
                bound_centre: Vector3::from(centre),
                bound_radius: radius,
            })
        };
        match o.kind {
            ObjectKind::Buoy => push(
                Shape::Sphere {
                    centre: V3::new(n, e, -0.5 * r),
                    radius: r,
                },
                Material::Paint(albedo(o.colour)),
                [o.north_m, o.east_m, -0.5 * o.radius_m],
                o.radius_m,
            ),
            ObjectKind::Totem => push(
                Shape::Cylinder {
                    north: n,
                    east: e,
                    radius: r,
                    top: -h,
                    bottom: 0.3,
                },
                Material::Paint(albedo(o.colour)),
                [o.north_m, o.east_m, -o.height() / 2.0],
                o.radius_m.hypot(o.height() / 2.0 + 0.3),
            ),
            ObjectKind::Placard => {
                let facing = o.facing_deg.unwrap_or(0.0).to_radians();
                let normal = V3::new(facing.cos() as f32, facing.sin() as f32, 0.0);
                let bottom = -(h - 2.0 * r);
                push(
                    Shape::Board {
                        centre: V3::new(n, e, (bottom - h) / 2.0),
                        normal,
                        half_width: r,
                        top: -h,
                        bottom,
                        symbol: o.symbol.unwrap_or(Symbol::Circle),
                    },
                    Material::Placard {
                        symbol_albedo: albedo(o.colour),
                    },
                    [o.north_m, o.east_m, f64::from((bottom - h) / 2.0)],
                    o.radius_m * 1.5,
                );
            }
            ObjectKind::LightBuoy => {
                let lamp_bottom = -h + 2.0 * r;
                let lamp = match o.lamp_colour(scene.time_s) {
                    Some(c) => Material::Lamp(albedo(c) / albedo(c).max() * 1.3),
                    None => Material::Paint(V3::new(0.06, 0.06, 0.06)),
                };
                push(
                    Shape::Cylinder {
                        north: n,
                        east: e,
                        radius: r,
                        top: -h,
                        bottom: lamp_bottom,
                    },
                    lamp,
                    [o.north_m, o.east_m, f64::from(-h + r)],
                    o.radius_m * 1.5,
                );
                push(
                    Shape::Cylinder {
                        north: n,
                        east: e,
                        radius: 0.6 * r,
                        top: lamp_bottom,
                        bottom: 0.3,
                    },
                    Material::Paint(albedo(Colour::Black)),
                    [o.north_m, o.east_m, f64::from(lamp_bottom / 2.0)],
                    f64::from(-lamp_bottom / 2.0 + 0.3) + o.radius_m,
                );
            }
        }
    }
    for (k, v) in scene.vessels.iter().enumerate() {
        let owner = scene.objects.len() + k;
        let (s, c) = (v.yaw_rad as f32).sin_cos();
        let fwd = V3::new(c, s, 0.0);
        let stbd = V3::new(-s, c, 0.0);
        let down = V3::new(0.0, 0.0, 1.0);
        let centre = V3::new(v.north_m as f32, v.east_m as f32, 0.0);
        let grey = V3::new(0.30, 0.31, 0.33);
        for side in [-1.0f32, 1.0] {
            out.push(Primitive {
                shape: Shape::Box {
                    centre: centre + stbd * (1.2 * side) + down * 0.05,
                    axes: [fwd, stbd, down],
                    half: [2.45, 0.3, 0.3],
                },
                material: Material::Paint(grey),
                owner,
                bound_centre: Vector3::new(v.north_m, v.east_m, -0.5),
                bound_radius: 3.2,
            });
        }
        out.push(Primitive {
            shape: Shape::Box {
                centre: centre + down * (-0.75),
                axes: [fwd, stbd, down],
                half: [1.2, 1.0, 0.35],
            },
            material: Material::Paint(V3::new(0.55, 0.56, 0.58)),
            owner,
            bound_centre: Vector3::new(v.north_m, v.east_m, -0.5),
            bound_radius: 3.2,
        });
    }
    out
}

/// The water's travelling waves: (amplitude m, wavenumber north, east rad/m, angular frequency
/// rad/s), short chop whose slopes tilt the reflected sky.
const WATER_WAVES: [(f32, f32, f32, f32); 3] = [
    (0.030, 1.9, 0.7, 4.1),
    (0.020, -0.8, 2.6, 4.6),
    (0.012, 3.1, -2.2, 6.0),
];

/// Draws one camera's images.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: SphericalCamera,
    rays: Vec<V3>,
    /// Sensor noise, 8-bit levels (1σ).
    pub noise_levels: f64,
    /// Probability of a specular speckle per water pixel.
    pub speckle: f64,
}

impl Renderer {
    /// A renderer for `camera`, its rays precomputed.
    pub fn new(camera: SphericalCamera) -> Self {
        Self {
            rays: camera.ray_table(),
            camera,
            noise_levels: 2.0,
            speckle: 4e-4,
        }
    }

    /// The camera drawn for.
    pub fn camera(&self) -> &SphericalCamera {
        &self.camera
    }

    /// Draw `scene` from `pose`, noise drawn from `seed`.
    pub fn render(&self, scene: &Scene, pose: &CameraPose, seed: u64) -> RenderedFrame {
        let (w, h) = (self.camera.width, self.camera.height);
        let prims = primitives(scene);
        let n_owners = scene.objects.len() + scene.vessels.len();
        let r_nc = pose.rotation_nc.cast::<f32>();
        let origin = pose.position_ned_m.cast::<f32>();
        let (sun, ambient) = scene.lighting.light();
        let sun_dir = scene.lighting.sun_direction();
        let cloud = scene.lighting.cloud.clamp(0.0, 1.0) as f32;
        let time = scene.time_s as f32;
        // Auto-exposure (as a camera's would be): brighter scenes get less gain, but only
        // partly, so dusk is darker as well as warmer.
        let brightness = (sun.max() * 0.45 + ambient.max()).max(0.05);
        let gain = 1.0 / brightness.powf(0.6);

        // Per primitive: the pixel box that can contain it.
        let boxes: Vec<Option<(u32, u32, u32, u32)>> = prims
            .iter()
            .map(|p| self.pixel_box(pose, &p.bound_centre, p.bound_radius))
            .collect();

        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, self.noise_levels.max(1e-9)).ok();
        let mut truth = vec![ObjectPixels::default(); n_owners];
        let mut image = RgbImage::new(w, h);
        let mut active: Vec<usize> = Vec::with_capacity(prims.len());
        for j in 0..h {
            active.clear();
            active.extend(
                boxes
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| b.is_some_and(|(_, v0, _, v1)| j >= v0 && j <= v1))
                    .map(|(k, _)| k),
            );
            for i in 0..w {
                let d = r_nc * self.rays[(j * w + i) as usize];
                let mut nearest: Option<(f32, usize, Hit)> = None;
                let water_t = if d.z > 1e-6 {
                    -origin.z / d.z
                } else {
                    f32::INFINITY
                };
                for &k in &active {
                    let Some((u0, _, u1, _)) = boxes[k] else {
                        continue;
                    };
                    if i < u0 || i > u1 {
                        continue;
                    }
                    if let Some(hit) = prims[k].shape.intersect(&origin, &d)
                        && hit.t < water_t
                    {
                        let owner = prims[k].owner;
                        truth[owner].silhouette += 1;
                        if nearest.as_ref().is_none_or(|(t, _, _)| hit.t < *t) {
                            nearest = Some((hit.t, k, hit));
                        }
                    }
                }
                let colour = match nearest {
                    Some((_, k, hit)) => {
                        let owner = prims[k].owner;
                        let t = &mut truth[owner];
                        t.visible += 1;
                        t.bbox = Some(match t.bbox {
                            None => (i, j, i, j),
                            Some((a, b, c, e)) => (a.min(i), b.min(j), c.max(i), e.max(j)),
                        });
                        let lambert = |alb: V3| {
                            let diffuse = hit.normal.dot(&sun_dir).max(0.0);
                            alb.component_mul(&(ambient + sun * diffuse))
                        };
                        match prims[k].material {
                            Material::Paint(a) => lambert(a),
                            Material::Lamp(c) => c,
                            Material::Placard { symbol_albedo } => {
                                let (along, up) = hit.board.unwrap_or((0.0, 0.0));
                                let symbol = match prims[k].shape {
                                    Shape::Board { symbol, .. } => symbol,
                                    _ => Symbol::Circle,
                                };
                                if on_symbol(symbol, along, up) {
                                    lambert(symbol_albedo)
                                } else {
                                    lambert(albedo(Colour::White))
                                }
                            }
                        }
                    }
                    None if water_t.is_finite() => {
                        let p = origin + d * water_t;
                        let (mut sx, mut sy) = (0.0f32, 0.0f32);
                        for (a, kn, ke, w_) in WATER_WAVES {
                            let c = (kn * p.x + ke * p.y - w_ * time).cos() * a;
                            sx += c * kn;
                            sy += c * ke;
                        }
                        let normal = V3::new(sx, sy, -1.0).normalize();
                        let mut r = d - normal * (2.0 * d.dot(&normal));
                        if r.z > -0.01 {
                            r.z = -0.01;
                        }
                        let r = r.normalize();
                        let cos_i = (-d.dot(&normal)).clamp(0.0, 1.0);
                        let fresnel = 0.02 + 0.98 * (1.0 - cos_i).powi(5);
                        let body = V3::new(0.03, 0.09, 0.10).component_mul(&(ambient + sun * 0.3));
                        let mut c = body * (1.0 - fresnel)
                            + sky(&r, &sun_dir, sun, ambient, cloud) * fresnel;
                        let glint = r.dot(&sun_dir);
                        if glint > 0.9994 {
                            c += sun * (6.0 * (glint - 0.9994) / 0.0006) * (1.0 - cloud);
                        }
                        if rng.random::<f64>() < self.speckle {
                            c += sun * 0.5 + ambient * 0.8;
                        }
                        c
                    }
                    None => sky(&d, &sun_dir, sun, ambient, cloud),
                };
                let mut px = [0u8; 3];
                for (c, out) in px.iter_mut().enumerate() {
                    let linear = (colour[c] * gain).max(0.0);
                    let encoded = linear.powf(1.0 / 2.2).min(1.0) * 255.0;
                    let n = noise.map_or(0.0, |n| n.sample(&mut rng) as f32);
                    *out = (encoded + n).round().clamp(0.0, 255.0) as u8;
                }
                image.put_pixel(i, j, image::Rgb(px));
            }
        }
        let vessels = truth.split_off(scene.objects.len());
        RenderedFrame {
            image,
            objects: truth,
            vessels,
        }
    }

    /// The pixel rectangle that can hold a sphere (NED centre, radius), or `None` when it is
    /// out of view.
    fn pixel_box(
        &self,
        pose: &CameraPose,
        centre: &Vector3<f64>,
        radius: f64,
    ) -> Option<(u32, u32, u32, u32)> {
        let rel = pose.rotation_nc.transpose() * (centre - pose.position_ned_m);
        let dist = rel.norm();
        if dist <= radius * 1.01 {
            return Some((0, 0, self.camera.width - 1, self.camera.height - 1));
        }
        let alpha = (radius / dist).asin();
        let theta = (rel.z / dist).clamp(-1.0, 1.0).acos();
        if theta - alpha > std::f64::consts::PI * 0.999 {
            return None;
        }
        let p = self.camera.pixel(&rel)?;
        // The equidistant model stretches tangentially by θ / sin θ away from the axis.
        let outer = (theta + alpha).min(std::f64::consts::PI * 0.999);
        let stretch = if outer > 1e-6 {
            (outer / outer.sin()).max(1.0)
        } else {
            1.0
        };
        let pitch = self.camera.pitch_rad[0].min(self.camera.pitch_rad[1]);
        let r_px = alpha / pitch * stretch + 2.0;
        let (w, h) = (f64::from(self.camera.width), f64::from(self.camera.height));
        let u0 = (p.u - r_px).floor().max(0.0);
        let v0 = (p.v - r_px).floor().max(0.0);
        let u1 = (p.u + r_px).ceil().min(w - 1.0);
        let v1 = (p.v + r_px).ceil().min(h - 1.0);
        (u0 <= u1 && v0 <= v1).then_some((u0 as u32, v0 as u32, u1 as u32, v1 as u32))
    }

    /// Where a NED point appears in the image, if in front of the camera and on the image.
    pub fn project(&self, pose: &CameraPose, point_ned: &Vector3<f64>) -> Option<PixelPoint> {
        let rel = pose.rotation_nc.transpose() * (point_ned - pose.position_ned_m);
        if rel.z <= 0.0 {
            return None;
        }
        self.camera.pixel(&rel).filter(|p| self.camera.contains(*p))
    }
}

/// The sky along unit ray `d` (NED): a horizon-to-zenith gradient, greyed by cloud, with the
/// sun's disc and glare.
fn sky(d: &V3, sun_dir: &V3, sun: V3, ambient: V3, cloud: f32) -> V3 {
    let up = (-d.z).clamp(0.0, 1.0);
    let horizon = V3::new(0.80, 0.85, 0.92).component_mul(&(ambient * 1.6 + sun * 0.25));
    let zenith = V3::new(0.25, 0.45, 0.95).component_mul(&(ambient * 1.4 + sun * 0.15));
    let clear = horizon.lerp(&zenith, up.powf(0.6));
    let grey = V3::new(0.75, 0.75, 0.78) * (ambient.max() * 1.5 + sun.max() * 0.1);
    let mut c = clear.lerp(&grey, cloud);
    let cos_sun = d.dot(sun_dir);
    let angle = cos_sun.clamp(-1.0, 1.0).acos();
    c += sun * ((-angle / 0.12).exp() * 0.6 * (1.0 - 0.7 * cloud));
    if angle < 0.0047 {
        c += sun * 20.0 * (1.0 - cloud);
    }
    c
}
