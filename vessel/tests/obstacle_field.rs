//! The obstacle field closed loop (paper §2.7-2.8): the vessel sees the field with its
//! cameras (detections drawn from the world with the noise measured on rendered frames),
//! maps it on its own pose estimate, and crosses it from the entry gate to the exit gate by
//! D* Lite round the clustered, inflated obstacles. `vessel score --task obstacle-field` runs
//! the same; docs/scores.md holds seeds 1-10.

use vessel::config::VesselSettings;
use vessel::score::{Task, run};
use vessel::sim::world::WorldSpec;

#[test]
fn the_vessel_crosses_an_obstacle_field_between_the_gates_without_touching_a_buoy() {
    let r = run(
        Task::ObstacleField,
        1,
        WorldSpec::default_world(),
        VesselSettings::default(),
    )
    .expect("runs");
    assert_eq!(r.task, "obstacle-field");
    assert_eq!(r.navigation, "estimate");
    let buoys = r.buoys.expect("the field's size");
    assert!((20..=40).contains(&buoys), "{buoys}");
    assert_eq!(r.collisions, Some(0), "{r:?}");
    assert_eq!(r.gates_passed, Some(2), "{r:?}");
    assert!(r.success, "{r:?}");
    assert!(r.min_clearance_m.expect("clearance") > 0.3, "{r:?}");
    // It had to go round things: on this course the straight line from gate to gate runs
    // into buoys (the hull is 2.4 m wide).
    let (spec, _) = vessel::sim::courses::obstacle_field(1).expect("the course");
    let in_the_way = spec
        .file()
        .objects
        .iter()
        .filter(|o| o.colour == shared::messages::Colour::Black)
        .filter(|o| o.east_m.abs() < 1.2 + o.radius_m)
        .count();
    assert!(in_the_way >= 1, "seed 1 no longer blocks the straight line");
}
