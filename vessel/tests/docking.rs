//! Identify symbols and dock, closed loop: the vessel is told the wanted bay's colour and
//! symbol; it finds the dock's placards with its cameras (detections drawn from the world
//! with the measured noise, mislabels included), picks the bay, drives in bow first, stays
//! docked, backs out and reports `$RXDOK`. `vessel score --task docking` runs the same;
//! docs/scores.md holds seeds 1-10.

use vessel::config::VesselSettings;
use vessel::score::{DOCKED_FOR_S, Task, run};
use vessel::sim::courses::docking_course;
use vessel::sim::world::WorldSpec;

#[test]
fn the_vessel_docks_in_the_bay_of_the_wanted_placard_and_backs_out() {
    docks_and_backs_out(3);
}

/// Seed 6 has the strongest wind of the ten (5.9 m/s, on the beam in the bay): backing out at
/// 0.75 m/s the hull slid sideways onto a finger, the astern thrust spent on speed.
#[test]
fn the_vessel_backs_out_of_its_bay_in_a_beam_wind_without_touching_a_finger() {
    docks_and_backs_out(6);
}

fn docks_and_backs_out(seed: u64) {
    let r = run(
        Task::Docking,
        seed,
        WorldSpec::default_world(),
        VesselSettings::default(),
    )
    .expect("runs");
    assert_eq!(r.task, "docking");
    assert_eq!(r.navigation, "estimate");
    assert!(r.success, "{r:?}");
    assert_eq!(r.wrong_bay, Some(false));
    assert_eq!(r.collisions, Some(0));
    assert!(r.docked_s.is_some_and(|t| t >= DOCKED_FOR_S), "{r:?}");
    let (_, dock) = docking_course(seed).expect("course");
    let (_, colour, symbol) = dock.placards[dock.wanted];
    let reports = r.td_reports.expect("reports");
    assert_eq!(reports.len(), 1, "{reports:?}");
    let parsed = vessel::robotx::parse(&format!("{}\r\n", reports[0])).expect("well formed");
    assert_eq!(parsed.id, "RXDOK");
    assert_eq!(
        parsed.fields[3],
        vessel::robotx::colour_letter(colour)
            .expect("a placard colour")
            .to_string()
    );
    assert_eq!(parsed.fields[4], vessel::robotx::symbol_word(symbol));
}
