//! Courses drawn from a seed: the RobotX tasks' layouts as worlds, for `vessel score`.
//!
//! **Obstacle field** (the 2014 obstacle-avoidance task): an entry gate (red to port, green
//! to starboard, 10 m wide) and an exit gate 90 m further north, and between them 20-40 black
//! spherical buoys of three sizes (radius 0.25, 0.4 or 0.6 m) placed uniformly at random over
//! 60 m × 50 m, no two centres closer than [`MIN_SPACING_M`] (the task is to cross the field,
//! so it must have a way through: two buoys that close would leave less than the boat's
//! length between them, and the planner joins those into one obstacle anyway). The vessel
//! starts 10 m south of the entry gate, heading north, in the Marina Bay world's weather.
//!
//! **Hydroacoustics** (the 2014 pinger task): the Marina Bay world without its objects and a
//! pinger (37.5 kHz, 4 ms every 2 s) 30-60 m from the spawn at any bearing, 2-5 m deep.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::messages::{Colour, NorthEast};

use super::world::{Spawn, WorldError, WorldFile, WorldObject, WorldSpec};

/// The closest two field buoys' centres may be, m.
pub const MIN_SPACING_M: f64 = 7.0;
/// The entry gate's line, m north.
pub const ENTRY_NORTH_M: f64 = -45.0;
/// The exit gate's line, m north.
pub const EXIT_NORTH_M: f64 = 45.0;
/// Half a gate's width, m.
pub const GATE_HALF_WIDTH_M: f64 = 5.0;

/// The obstacle-field course of `seed`: its world and how many field buoys it holds.
pub fn obstacle_field(seed: u64) -> Result<(WorldSpec, usize), WorldError> {
    let base = WorldSpec::default_world().file().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0b57_ac1e);
    let wanted = rng.random_range(20..=40);
    let mut objects = vec![
        WorldObject::buoy(Colour::Red, ENTRY_NORTH_M, -GATE_HALF_WIDTH_M, 0.4),
        WorldObject::buoy(Colour::Green, ENTRY_NORTH_M, GATE_HALF_WIDTH_M, 0.4),
        WorldObject::buoy(Colour::Red, EXIT_NORTH_M, -GATE_HALF_WIDTH_M, 0.4),
        WorldObject::buoy(Colour::Green, EXIT_NORTH_M, GATE_HALF_WIDTH_M, 0.4),
    ];
    let mut field: Vec<(f64, f64)> = Vec::new();
    let mut attempts = 0;
    while field.len() < wanted && attempts < 20_000 {
        attempts += 1;
        let p = (rng.random_range(-30.0..30.0), rng.random_range(-25.0..25.0));
        if field
            .iter()
            .all(|q| (p.0 - q.0).hypot(p.1 - q.1) >= MIN_SPACING_M)
        {
            field.push(p);
        }
    }
    for &(n, e) in &field {
        let radius = [0.25, 0.4, 0.6][rng.random_range(0..3)];
        objects.push(WorldObject::buoy(Colour::Black, n, e, radius));
    }
    let corner = |n: f64, e: f64| NorthEast {
        north_m: n,
        east_m: e,
    };
    let spec = WorldSpec::from_file(WorldFile {
        name: format!("obstacle-field-{seed}"),
        geofence: vec![
            corner(-90.0, -60.0),
            corner(90.0, -60.0),
            corner(90.0, 60.0),
            corner(-90.0, 60.0),
        ],
        objects,
        spawns: vec![Spawn {
            north_m: ENTRY_NORTH_M - 10.0,
            east_m: 0.0,
            yaw_deg: 0.0,
        }],
        ..base
    })?;
    Ok((spec, field.len()))
}

/// The hydroacoustic course of `seed`: its world (with the pinger in it).
pub fn acoustic_course(seed: u64) -> Result<WorldSpec, WorldError> {
    let base = WorldSpec::default_world().file().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xac0_0571c);
    let spawn = WorldSpec::default_world().spawn(0);
    let range = rng.random_range(30.0..60.0);
    let bearing = rng.random_range(0.0..std::f64::consts::TAU);
    let pinger = super::acoustics::PingerSpec {
        north_m: spawn.north_m + range * bearing.cos(),
        east_m: spawn.east_m + range * bearing.sin(),
        depth_m: rng.random_range(2.0..5.0),
        first_ping_s: rng.random_range(0.0..2.0),
        ..super::acoustics::PingerSpec::default()
    };
    WorldSpec::from_file(WorldFile {
        name: format!("acoustic-{seed}"),
        objects: Vec::new(),
        pinger: Some(pinger),
        ..base
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_holds_20_to_40_buoys_spaced_apart_between_the_gates() {
        for seed in 1..=10 {
            let (spec, n) = obstacle_field(seed).expect("a valid world");
            assert!((20..=40).contains(&n), "seed {seed}: {n}");
            let buoys: Vec<_> = spec
                .file()
                .objects
                .iter()
                .filter(|o| o.colour == Colour::Black)
                .collect();
            assert_eq!(buoys.len(), n);
            for (i, a) in buoys.iter().enumerate() {
                assert!(a.north_m > ENTRY_NORTH_M && a.north_m < EXIT_NORTH_M);
                for b in &buoys[i + 1..] {
                    let d = (a.north_m - b.north_m).hypot(a.east_m - b.east_m);
                    assert!(d >= MIN_SPACING_M);
                }
            }
            assert_eq!(obstacle_field(seed).expect("again").0.file(), spec.file());
        }
    }
}
