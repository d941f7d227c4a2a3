//! The simulator: WAM-V hydrodynamics ([`hull`]), steerable thrusters ([`thruster`]), wind and
//! current ([`environment`]) and worlds ([`world`]). Pure and deterministic: time is passed in
//! and randomness comes from the world's seeded generator.

pub mod environment;
pub mod hull;
pub mod thruster;
pub mod world;
