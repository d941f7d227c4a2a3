//! The spherical camera model of paper §2.5.1, eq. 18-20, and the rays a camera's pixels see.
//!
//! A pixel p (from the image centre, x right, y down, in pixels) scales by the angular pixel
//! pitch d into p' = (p_x d_x, p_y d_y) (eq. 18), an angle from the optical axis of ‖p'‖ in the
//! direction of p'. Its ray in camera axes {c} (z along the optical axis, x right, y down) is
//! eq. 20:
//!
//!   c = (p'_x sin‖p'‖ / ‖p'‖,  p'_y sin‖p'‖ / ‖p'‖,  cos‖p'‖).
//!
//! Eq. 19, printed as the inverse, is garbled (it mixes a ray component with a cosine of
//! another); the inverse of eq. 20 is, with θ = acos c_z the angle from the axis and
//! s = √(c_x² + c_y²) = sin θ,
//!
//!   p' = θ (c_x, c_y) / s,  and p' = 0 on the axis,
//!
//! which is what [`SphericalCamera::pixel`] computes (a round trip is property-tested). The
//! model is the equidistant fisheye: the angle from the axis grows linearly with the pixel
//! radius, so one model serves the wide and the long-focus lenses alike.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// A camera's intrinsic geometry: the image size and the angular pixel pitch d of eq. 18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphericalCamera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Angular pitch d = (d_x, d_y), rad per pixel.
    pub pitch_rad: [f64; 2],
}

/// A pixel position in an image: column and row of the pixel's centre are (i + 0.5, j + 0.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelPoint {
    /// Columns from the left edge.
    pub u: f64,
    /// Rows from the top edge.
    pub v: f64,
}

impl SphericalCamera {
    /// A camera whose horizontal field of view spans `horizontal_fov_rad` over `width`
    /// pixels, with square angular pixels.
    pub fn with_fov(width: u32, height: u32, horizontal_fov_rad: f64) -> Self {
        let d = horizontal_fov_rad / f64::from(width);
        Self {
            width,
            height,
            pitch_rad: [d, d],
        }
    }

    /// Horizontal and vertical field of view, rad.
    pub fn fov_rad(&self) -> [f64; 2] {
        [
            self.pitch_rad[0] * f64::from(self.width),
            self.pitch_rad[1] * f64::from(self.height),
        ]
    }

    /// Eq. 18 and 20: the unit ray in camera axes through image point `p`.
    pub fn ray(&self, p: PixelPoint) -> Vector3<f64> {
        let px = (p.u - f64::from(self.width) / 2.0) * self.pitch_rad[0];
        let py = (p.v - f64::from(self.height) / 2.0) * self.pitch_rad[1];
        let theta = px.hypot(py);
        if theta < 1e-12 {
            return Vector3::z();
        }
        let s = theta.sin() / theta;
        Vector3::new(px * s, py * s, theta.cos())
    }

    /// The inverse of eq. 20: where the ray `c` (camera axes, any length) lands on the image
    /// plane, or `None` for the zero vector. Points outside the image are returned too; see
    /// [`Self::contains`].
    pub fn pixel(&self, c: &Vector3<f64>) -> Option<PixelPoint> {
        let n = c.norm();
        if n <= 0.0 || !n.is_finite() {
            return None;
        }
        let c = c / n;
        let s = c.x.hypot(c.y);
        let theta = s.atan2(c.z);
        let (px, py) = if s < 1e-15 {
            (0.0, 0.0)
        } else {
            (theta * c.x / s, theta * c.y / s)
        };
        Some(PixelPoint {
            u: px / self.pitch_rad[0] + f64::from(self.width) / 2.0,
            v: py / self.pitch_rad[1] + f64::from(self.height) / 2.0,
        })
    }

    /// [`Self::pixel`] for a ray in front of the camera (c_z > 0), in single precision with
    /// θ from [`atan_over_t`]: within 0.01 px of the exact projection for any
    /// camera of at least 0.2 mrad per pixel (checked as a property). The sample pattern
    /// projects thousands of rays a frame, and `atan2` and `hypot` were a third of its cost.
    /// `None` behind the camera's plane.
    #[inline]
    pub fn pixel_fast(&self, c: [f32; 3]) -> Option<(f32, f32)> {
        (c[2] > 0.0).then(|| project_fast(c, self.fast_scales()))
    }

    /// The constants of [`project_fast`] for this camera: 1 / d and the image centre.
    #[inline]
    pub fn fast_scales(&self) -> [f32; 4] {
        [
            (1.0 / self.pitch_rad[0]) as f32,
            (1.0 / self.pitch_rad[1]) as f32,
            self.width as f32 / 2.0,
            self.height as f32 / 2.0,
        ]
    }

    /// Whether `p` falls on the image.
    pub fn contains(&self, p: PixelPoint) -> bool {
        p.u >= 0.0 && p.v >= 0.0 && p.u < f64::from(self.width) && p.v < f64::from(self.height)
    }

    /// Every pixel's ray (row-major, at pixel centres), computed once: the renderer and the
    /// dense baseline rotate these by the attitude instead of evaluating eq. 20 per frame.
    pub fn ray_table(&self) -> Vec<Vector3<f32>> {
        let mut rays = Vec::with_capacity(self.width as usize * self.height as usize);
        for j in 0..self.height {
            for i in 0..self.width {
                let r = self.ray(PixelPoint {
                    u: f64::from(i) + 0.5,
                    v: f64::from(j) + 0.5,
                });
                rays.push(r.cast::<f32>());
            }
        }
        rays
    }
}

/// The inverse of eq. 20 for a ray with c_z > 0, without branches (so a loop of them
/// vectorises): `k` from [`SphericalCamera::fast_scales`].
#[inline]
pub fn project_fast(c: [f32; 3], k: [f32; 4]) -> (f32, f32) {
    let [x, y, z] = c;
    let s = (x * x + y * y).sqrt();
    // θ = atan2(s, z) for z > 0, from atan t of t = min(s, z) / max(s, z): θ = atan t when
    // s ≤ z, π/2 − atan t otherwise. One division and one polynomial either way (a select of
    // two arctangents would vectorise as both).
    // (`min` and `max`: the compiler turns a select between (s, z) and (z, s) into both
    // divisions and both polynomials.)
    let (short, long) = (s.min(z), s.max(z));
    let t = short / long;
    let p = atan_over_t(t * t);
    // θ / s, the scale from the ray to the image plane: p / z when s ≤ z (t p / s with
    // t = s / z, which also holds on the axis, where s = 0), (π/2 − t p) / s otherwise; the
    // denominator is max(s, z) either way.
    let theta_times_long_over_s = if s <= z {
        p
    } else {
        std::f32::consts::FRAC_PI_2 - t * p
    };
    let scale = theta_times_long_over_s / long;
    (x * scale * k[0] + k[2], y * scale * k[1] + k[3])
}

/// (atan t) / t for t in [0, 1], from t²: t times it is atan t within 1.7e-6 rad, the odd
/// minimax polynomial of degree 11 (Abramowitz and Stegun 4.4.49 form), by Horner's rule.
#[inline]
fn atan_over_t(t2: f32) -> f32 {
    const C: [f32; 6] = [
        0.999_977_26,
        -0.332_623_47,
        0.193_543_46,
        -0.116_432_87,
        0.052_653_32,
        -0.011_721_2,
    ];
    let p = C[5];
    let p = p * t2 + C[4];
    let p = p * t2 + C[3];
    let p = p * t2 + C[2];
    let p = p * t2 + C[1];
    p * t2 + C[0]
}

/// Where a camera sits on the hull: its axes {c} (R_b^c) and its optical centre r_{C/B}^b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMount {
    /// R_b^c: body vectors into camera axes (z along the optical axis, x right, y down).
    pub rotation_cb: Matrix3<f64>,
    /// r_{C/B}^b, m.
    pub position_m: Vector3<f64>,
}

impl CameraMount {
    /// A camera looking along the body's x axis (forward), rotated `yaw_rad` towards
    /// starboard, at `position_m`.
    pub fn looking(yaw_rad: f64, position_m: Vector3<f64>) -> Self {
        // Camera axes in body terms for a forward camera: z = x_b, x = y_b, y = z_b.
        let forward = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad).into_inner();
        Self {
            rotation_cb: forward * turn.transpose(),
            position_m,
        }
    }
}

/// Where a camera is at the instant of a frame: its optical centre in NED and R_n^c, camera
/// axes into NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Optical centre in NED, m.
    pub position_ned_m: Vector3<f64>,
    /// R_c^n: camera axes into NED.
    pub rotation_nc: Matrix3<f64>,
}

impl CameraPose {
    /// The pose of a camera on `mount` when the body is at `position_ned_m` with Euler angles
    /// (roll, pitch, yaw).
    pub fn of(mount: &CameraMount, position_ned_m: Vector3<f64>, rpy_rad: [f64; 3]) -> Self {
        let r_nb = crate::kinematics::ned_from_body(rpy_rad[0], rpy_rad[1], rpy_rad[2]);
        Self {
            position_ned_m: position_ned_m + r_nb * mount.position_m,
            rotation_nc: r_nb * mount.rotation_cb.transpose(),
        }
    }
}

/// One camera of the rig as configured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// A name for people and for the `camera/{n}` key's index order.
    pub name: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub horizontal_fov_deg: f64,
    /// Where the optical axis points, degrees clockwise from the bow.
    pub yaw_deg: f64,
    /// The optical centre r_{C/B}^b (forward, starboard, down), m.
    pub position_m: [f64; 3],
}

impl CameraConfig {
    /// The intrinsic model.
    pub fn model(&self) -> SphericalCamera {
        SphericalCamera::with_fov(
            self.width,
            self.height,
            self.horizontal_fov_deg.to_radians(),
        )
    }

    /// The mount.
    pub fn mount(&self) -> CameraMount {
        CameraMount::looking(self.yaw_deg.to_radians(), Vector3::from(self.position_m))
    }

    /// Why this camera cannot be used, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        if self.width < 16 || self.height < 16 || self.width > 8192 || self.height > 8192 {
            return Err(format!(
                "camera {}: image {}x{} outside 16..8192",
                self.name, self.width, self.height
            ));
        }
        if !(self.horizontal_fov_deg > 1.0 && self.horizontal_fov_deg < 180.0) {
            return Err(format!(
                "camera {}: horizontal_fov_deg {} outside (1, 180)",
                self.name, self.horizontal_fov_deg
            ));
        }
        if !self.yaw_deg.is_finite() || self.position_m.iter().any(|v| !v.is_finite()) {
            return Err(format!("camera {}: mount must be finite", self.name));
        }
        Ok(())
    }
}

/// The paper's four cameras (Figure 7): three wide-angle (port bow, starboard bow, stern) and
/// one long-focus looking ahead, on the mast 1.2 m above the waterline.
pub fn default_rig() -> Vec<CameraConfig> {
    let wide = |name: &str, yaw_deg: f64, position_m: [f64; 3]| CameraConfig {
        name: name.to_owned(),
        width: 1280,
        height: 720,
        horizontal_fov_deg: 110.0,
        yaw_deg,
        position_m,
    };
    vec![
        CameraConfig {
            name: "forward-long".to_owned(),
            width: 1280,
            height: 720,
            horizontal_fov_deg: 40.0,
            yaw_deg: 0.0,
            position_m: [1.5, 0.0, -1.2],
        },
        wide("port-bow", -70.0, [1.3, -0.2, -1.2]),
        wide("starboard-bow", 70.0, [1.3, 0.2, -1.2]),
        wide("stern", 180.0, [-1.5, 0.0, -1.2]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wide() -> SphericalCamera {
        SphericalCamera::with_fov(1280, 720, 100f64.to_radians())
    }

    #[test]
    fn the_centre_pixel_looks_down_the_axis_and_the_edge_at_half_the_fov() {
        let c = wide();
        let r = c.ray(PixelPoint { u: 640.0, v: 360.0 });
        assert!((r - Vector3::z()).norm() < 1e-12);
        // Eq. 20 at the right edge: 50° from the axis in the x-z plane.
        let r = c.ray(PixelPoint {
            u: 1280.0,
            v: 360.0,
        });
        let expected = Vector3::new(50f64.to_radians().sin(), 0.0, 50f64.to_radians().cos());
        assert!((r - expected).norm() < 1e-12, "{r}");
        // A corner: the angle from the axis is the norm of p' (eq. 18), split along p'.
        let p = PixelPoint { u: 0.0, v: 0.0 };
        let r = c.ray(p);
        let d = c.pitch_rad[0];
        let theta = (640.0 * d).hypot(360.0 * d);
        assert!((r.z - theta.cos()).abs() < 1e-12);
        assert!((r.y / r.x - 360.0 / 640.0).abs() < 1e-12);
        assert!((r.norm() - 1.0).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn pixel_to_ray_to_pixel_round_trips(
            u in 0.0f64..1280.0, v in 0.0f64..720.0, fov in 10.0f64..170.0,
        ) {
            let c = SphericalCamera::with_fov(1280, 720, fov.to_radians());
            let p = PixelPoint { u, v };
            let r = c.ray(p);
            prop_assert!((r.norm() - 1.0).abs() < 1e-12);
            let back = c.pixel(&(r * 3.7)).expect("non-zero");
            prop_assert!((back.u - u).abs() < 1e-7 && (back.v - v).abs() < 1e-7, "{back:?}");
        }

        #[test]
        fn the_fast_projection_agrees_with_the_exact_one(
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in 0.02f64..1.0, fov in 15.0f64..170.0,
        ) {
            // The narrowest camera here: 15° over 1280 px, 0.2 mrad per pixel.
            let c = SphericalCamera::with_fov(1280, 720, fov.to_radians());
            let r = Vector3::new(x, y, z);
            let exact = c.pixel(&r).expect("non-zero");
            let (u, v) = c.pixel_fast([x as f32, y as f32, z as f32]).expect("in front");
            prop_assert!(
                (f64::from(u) - exact.u).abs() < 0.01 && (f64::from(v) - exact.v).abs() < 0.01,
                "{u} {v} against {exact:?}"
            );
        }

        #[test]
        fn ray_to_pixel_to_ray_round_trips(
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in 0.05f64..1.0,
        ) {
            let c = wide();
            let r = Vector3::new(x, y, z).normalize();
            let back = c.ray(c.pixel(&r).expect("non-zero"));
            prop_assert!((back - r).norm() < 1e-9);
        }
    }

    /// atan t for t in [0, 1], as the fast projection evaluates it.
    fn atan_unit(t: f32) -> f32 {
        t * atan_over_t(t * t)
    }

    #[test]
    fn the_fast_arctangent_is_within_its_bound_and_the_fast_projection_refuses_rays_behind() {
        let worst = (0..=100_000)
            .map(|i| {
                let t = i as f32 / 100_000.0;
                (f64::from(atan_unit(t)) - f64::from(t).atan()).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 2e-6, "{worst}");
        let c = wide();
        assert_eq!(c.pixel_fast([0.1, 0.0, 0.0]), None);
        assert_eq!(c.pixel_fast([0.1, 0.0, -1.0]), None);
        assert_eq!(c.pixel_fast([0.0, 0.0, 1.0]), Some((640.0, 360.0)));
    }

    #[test]
    fn the_default_rig_is_valid_and_covers_the_horizon() {
        let rig = default_rig();
        assert_eq!(rig.len(), 4);
        for c in &rig {
            c.check().expect("valid");
        }
        // Every bearing around the boat is in some camera's horizontal field of view.
        for deg in 0..360 {
            let b = f64::from(deg);
            let seen = rig.iter().any(|c| {
                let off = (b - c.yaw_deg + 540.0).rem_euclid(360.0) - 180.0;
                off.abs() <= c.horizontal_fov_deg / 2.0
            });
            assert!(seen, "bearing {b}° is in no camera's view");
        }
    }
}
