//! Machine vision of paper §2.5: find buoys, totems, placards and the light buoy in camera
//! images cheaply. [`camera`] is the spherical model (eq. 18-20); [`sampling`] the ground-plane
//! sample pattern of §2.5.2; [`lut`] the colour look-up tables that extend themselves and
//! [`runs`] the finite-state-machine filter over classified runs (§2.5.3); [`ransac`] Algorithm 1
//! and its constrained variant (§2.5.4); [`range`] the monocular range fusion of §2.5.5;
//! [`pipeline`] one camera frame from pixels to detections.

pub mod camera;
pub mod lut;
pub mod pipeline;
pub mod range;
pub mod ransac;
pub mod runs;
pub mod sampling;
