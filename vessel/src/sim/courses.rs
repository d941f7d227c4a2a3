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
//! **Navigation and control** (the 2014 task): two gates, each a red buoy to port and a
//! green to starboard 8-12 m apart. The first is 15-25 m ahead of the spawn, within 10° of
//! the bow and turned up to 15° from it; the second 25-40 m beyond, its direction turned up to
//! 35° from the first's and its own line up to 15° more. The vessel starts at the Marina Bay
//! spawn with a random heading, knowing nothing of where the gates are.
//!
//! **Scan the code** (the light buoy): a light buoy 15-35 m from the spawn at any bearing,
//! showing three colours of red, green, blue and yellow, no two in a row the same, one second
//! each and then two seconds dark, from a random phase.
//!
//! **Identify symbols and dock**: a dock 25-35 m from the spawn at any bearing, facing it to
//! within 25°, with three bays 5 m wide between four fingers 6 m long ([`DockSpec::new`]);
//! on the wall at the head of each bay a placard (a circle, a triangle and a cross in a random
//! order, each red, green or blue), and a white post at each finger's tip. The task asks for
//! one bay's colour and symbol.
//!
//! **Hydroacoustics** (the 2014 pinger task): the Marina Bay world without its objects and a
//! pinger (37.5 kHz, 4 ms every 2 s) 30-60 m from the spawn at any bearing, 2-5 m deep.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::messages::{Colour, NorthEast};

use super::world::{DockSpec, Spawn, WorldError, WorldFile, WorldObject, WorldSpec};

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

/// A gate of a navigation course: where its buoys are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CourseGate {
    /// The red (port) buoy.
    pub red: NorthEast,
    /// The green (starboard) buoy.
    pub green: NorthEast,
}

/// The navigation course of `seed`: its world and its two gates in order.
pub fn navigation_course(seed: u64) -> Result<(WorldSpec, [CourseGate; 2]), WorldError> {
    let base = WorldSpec::default_world().file().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9a7e_5eed);
    let spawn = WorldSpec::default_world().spawn(0);
    let yaw = rng.random_range(-180.0f64..180.0).to_radians();
    let deg = |rng: &mut ChaCha8Rng, limit: f64| rng.random_range(-limit..limit).to_radians();
    let gate = |centre: (f64, f64), heading: f64, width: f64| {
        // Starboard of a heading φ is (−sin φ, cos φ).
        let (sn, se) = (-heading.sin(), heading.cos());
        CourseGate {
            red: NorthEast {
                north_m: centre.0 - 0.5 * width * sn,
                east_m: centre.1 - 0.5 * width * se,
            },
            green: NorthEast {
                north_m: centre.0 + 0.5 * width * sn,
                east_m: centre.1 + 0.5 * width * se,
            },
        }
    };
    let bearing1 = yaw + deg(&mut rng, 10.0);
    let d1 = rng.random_range(15.0..25.0);
    let c1 = (
        spawn.north_m + d1 * bearing1.cos(),
        spawn.east_m + d1 * bearing1.sin(),
    );
    let heading1 = bearing1 + deg(&mut rng, 15.0);
    let first = gate(c1, heading1, rng.random_range(8.0..12.0));
    let bearing2 = heading1 + deg(&mut rng, 35.0);
    let d2 = rng.random_range(25.0..40.0);
    let c2 = (c1.0 + d2 * bearing2.cos(), c1.1 + d2 * bearing2.sin());
    let heading2 = bearing2 + deg(&mut rng, 15.0);
    let second = gate(c2, heading2, rng.random_range(8.0..12.0));
    let objects = [first, second]
        .iter()
        .flat_map(|g| {
            [
                WorldObject::buoy(Colour::Red, g.red.north_m, g.red.east_m, 0.4),
                WorldObject::buoy(Colour::Green, g.green.north_m, g.green.east_m, 0.4),
            ]
        })
        .collect();
    let spec = WorldSpec::from_file(WorldFile {
        name: format!("navigation-{seed}"),
        objects,
        spawns: vec![Spawn {
            yaw_deg: yaw.to_degrees(),
            ..spawn
        }],
        pinger: None,
        ..base
    })?;
    Ok((spec, [first, second]))
}

/// The scan-the-code course of `seed`: its world and the light buoy's sequence.
pub fn scan_code_course(seed: u64) -> Result<(WorldSpec, Vec<Colour>), WorldError> {
    let base = WorldSpec::default_world().file().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ca_2c0de);
    let spawn = WorldSpec::default_world().spawn(0);
    let range = rng.random_range(15.0..35.0);
    let bearing = rng.random_range(0.0..std::f64::consts::TAU);
    let palette = [Colour::Red, Colour::Green, Colour::Blue, Colour::Yellow];
    let mut sequence: Vec<Colour> = Vec::with_capacity(3);
    while sequence.len() < 3 {
        let c = palette[rng.random_range(0..palette.len())];
        if sequence.last() != Some(&c) {
            sequence.push(c);
        }
    }
    // The lamp's phase: the buoy's clock starts at a random point of its cycle.
    let mut buoy = WorldObject::buoy(
        Colour::Black,
        spawn.north_m + range * bearing.cos(),
        spawn.east_m + range * bearing.sin(),
        0.2,
    );
    buoy.kind = super::world::ObjectKind::LightBuoy;
    buoy.sequence = sequence.clone();
    buoy.phase_s = Some(rng.random_range(0.0..5.0));
    let spec = WorldSpec::from_file(WorldFile {
        name: format!("scan-code-{seed}"),
        objects: vec![buoy],
        pinger: None,
        ..base
    })?;
    Ok((spec, sequence))
}

/// A docking course's dock: its wall and bays, its placards in order along the wall, and the
/// bay asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct CourseDock {
    /// The wall and its bays.
    pub spec: DockSpec,
    /// Each bay's placard: where it is, its colour and symbol.
    pub placards: Vec<(NorthEast, Colour, shared::messages::Symbol)>,
    /// The bay asked for (an index into `placards`).
    pub wanted: usize,
}

/// The docking course of `seed`: its world and its dock.
pub fn docking_course(seed: u64) -> Result<(WorldSpec, CourseDock), WorldError> {
    use shared::messages::Symbol;
    let base = WorldSpec::default_world().file().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd0c_c1a6);
    let spawn = WorldSpec::default_world().spawn(0);
    let range = rng.random_range(25.0..35.0);
    let bearing = rng.random_range(0.0..std::f64::consts::TAU);
    let centre = NorthEast {
        north_m: spawn.north_m + range * bearing.cos(),
        east_m: spawn.east_m + range * bearing.sin(),
    };
    let normal_rad = bearing + std::f64::consts::PI + rng.random_range(-25f64..25.0).to_radians();
    let spec = DockSpec::new(
        centre.north_m,
        centre.east_m,
        normal_rad.to_degrees().rem_euclid(360.0),
    );
    let mut symbols = [Symbol::Circle, Symbol::Triangle, Symbol::Cross];
    for i in (1..symbols.len()).rev() {
        symbols.swap(i, rng.random_range(0..=i));
    }
    let palette = [Colour::Red, Colour::Green, Colour::Blue];
    let mut dock = CourseDock {
        spec,
        placards: Vec::new(),
        wanted: rng.random_range(0..3),
    };
    for (k, symbol) in symbols.iter().enumerate() {
        let p = spec.at(spec.bay_along(k), 0.0);
        dock.placards
            .push((p, palette[rng.random_range(0..palette.len())], *symbol));
    }
    let mut objects = Vec::new();
    for &(p, colour, symbol) in &dock.placards {
        let mut o = WorldObject::buoy(colour, p.north_m, p.east_m, 0.6);
        o.kind = super::world::ObjectKind::Placard;
        o.symbol = Some(symbol);
        o.facing_deg = Some(spec.facing_deg);
        objects.push(o);
    }
    for f in 0..=spec.bays {
        let tip = spec.at(spec.finger_along(f), spec.finger_m);
        let mut post = WorldObject::buoy(Colour::White, tip.north_m, tip.east_m, 0.15);
        post.kind = super::world::ObjectKind::Totem;
        objects.push(post);
    }
    let spec = WorldSpec::from_file(WorldFile {
        name: format!("docking-{seed}"),
        objects,
        docks: vec![spec],
        spawns: vec![Spawn {
            yaw_deg: rng.random_range(-180.0..180.0),
            ..spawn
        }],
        pinger: None,
        ..base
    })?;
    Ok((spec, dock))
}

/// The full course of `seed`: the navigation course's two gates; beyond the second, along
/// its heading, the light buoy 15 m on and 12 m to port, a three-bay dock 40 m on and 10 m to
/// starboard facing back towards the gates, and the pinger 20 m on and 25 m to port, 2-5 m
/// deep; a geofence 200 m about the spawn. Returns the world, the gates, the light buoy's
/// sequence and the dock.
pub fn full_course(
    seed: u64,
) -> Result<(WorldSpec, [CourseGate; 2], Vec<Colour>, CourseDock), WorldError> {
    let (nav, gates) = navigation_course(seed)?;
    let (light_world, sequence) = scan_code_course(seed)?;
    let (dock_world, mut dock) = docking_course(seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xf011_c0de);
    let g = gates[1];
    let mid = NorthEast {
        north_m: 0.5 * (g.red.north_m + g.green.north_m),
        east_m: 0.5 * (g.red.east_m + g.green.east_m),
    };
    // The second gate's heading: red to green turned 90° anticlockwise.
    let heading = (-(g.green.north_m - g.red.north_m)).atan2(g.green.east_m - g.red.east_m);
    let (fwd, stbd) = (
        (heading.cos(), heading.sin()),
        (-heading.sin(), heading.cos()),
    );
    let at = |ahead: f64, right: f64| NorthEast {
        north_m: mid.north_m + ahead * fwd.0 + right * stbd.0,
        east_m: mid.east_m + ahead * fwd.1 + right * stbd.1,
    };
    let mut objects = nav.file().objects.clone();
    let mut light = light_world.file().objects[0].clone();
    let p = at(15.0, -12.0);
    (light.north_m, light.east_m) = (p.north_m, p.east_m);
    objects.push(light);
    // The dock, moved: its wall's middle 40 m on, facing back to within 20°.
    let old = dock.spec;
    let centre = at(40.0, 10.0);
    let normal = heading + std::f64::consts::PI + rng.random_range(-20f64..20.0).to_radians();
    dock.spec = DockSpec {
        north_m: centre.north_m,
        east_m: centre.east_m,
        facing_deg: normal.to_degrees().rem_euclid(360.0),
        ..old
    };
    for o in dock_world.file().objects.iter() {
        let (along, out) = old.frame_of(NorthEast {
            north_m: o.north_m,
            east_m: o.east_m,
        });
        let p = dock.spec.at(along, out);
        let mut o = o.clone();
        (o.north_m, o.east_m) = (p.north_m, p.east_m);
        if o.facing_deg.is_some() {
            o.facing_deg = Some(dock.spec.facing_deg);
        }
        objects.push(o);
    }
    let moved: Vec<NorthEast> = dock
        .placards
        .iter()
        .map(|p| {
            let (along, out) = old.frame_of(p.0);
            dock.spec.at(along, out)
        })
        .collect();
    for (placard, p) in dock.placards.iter_mut().zip(moved) {
        placard.0 = p;
    }
    let p = at(20.0, -25.0);
    let pinger = super::acoustics::PingerSpec {
        north_m: p.north_m,
        east_m: p.east_m,
        depth_m: rng.random_range(2.0..5.0),
        first_ping_s: rng.random_range(0.0..2.0),
        ..super::acoustics::PingerSpec::default()
    };
    let spawn = nav.spawn(0);
    let corner = |n: f64, e: f64| NorthEast {
        north_m: spawn.north_m + n,
        east_m: spawn.east_m + e,
    };
    let spec = WorldSpec::from_file(WorldFile {
        name: format!("full-course-{seed}"),
        geofence: vec![
            corner(-200.0, -200.0),
            corner(200.0, -200.0),
            corner(200.0, 200.0),
            corner(-200.0, 200.0),
        ],
        objects,
        docks: vec![dock.spec],
        pinger: Some(pinger),
        ..nav.file().clone()
    })?;
    Ok((spec, gates, sequence, dock))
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
    fn navigation_gates_are_red_to_port_and_inside_the_fence() {
        for seed in 1..=20 {
            let (spec, gates) = navigation_course(seed).expect("a valid world");
            let spawn = spec.spawn(0);
            let heading = spawn.yaw_deg.to_radians();
            for (k, g) in gates.iter().enumerate() {
                let width = (g.green.north_m - g.red.north_m).hypot(g.green.east_m - g.red.east_m);
                assert!(
                    (8.0..12.0).contains(&width),
                    "seed {seed} gate {k}: {width}"
                );
                for b in [g.red, g.green] {
                    assert!(spec.in_geofence(b.north_m, b.east_m), "seed {seed}");
                }
            }
            // The first gate, seen from the spawn along its heading: red left, green right.
            let g = gates[0];
            let side = |p: NorthEast| {
                let (n, e) = (p.north_m - spawn.north_m, p.east_m - spawn.east_m);
                -n * heading.sin() + e * heading.cos()
            };
            assert!(side(g.red) < side(g.green), "seed {seed}");
            assert_eq!(spec.file().objects.len(), 4);
            assert_eq!(
                navigation_course(seed).expect("again").0.file(),
                spec.file()
            );
        }
    }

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
