//! The simulator: WAM-V hydrodynamics ([`hull`]), steerable thrusters ([`thruster`]), wind and
//! current ([`environment`]) and worlds ([`world`]); [`headless`] runs one vessel's whole stack
//! in a world without a bus. Pure and deterministic: time is passed in
//! and randomness comes from the world's seeded generator.

pub mod acoustics;
pub mod battery;
pub mod camera_scenes;
pub mod cameras;
pub mod courses;
pub mod detector;
pub mod environment;
pub mod headless;
pub mod hull;
pub mod referee;
pub mod render;
pub mod sensors;
pub mod thruster;
pub mod waves;
pub mod world;
