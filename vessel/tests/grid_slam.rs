//! Grid SLAM (paper §2.7.2, eq. 47): with GPS lost for two minutes in the obstacle field and
//! no surveyed landmarks, the beams against the map hold the pose estimate that dead
//! reckoning on the IMU and magnetometer lets drift by tens of metres. docs/mapping.md holds
//! seeds 1-10 of the same trial, run with `vessel score --gps-outage`.

use std::path::Path;

use vessel::config::VesselConfig;
use vessel::score::{RunOptions, ScoreReport, Task, run_with};
use vessel::sim::world::WorldSpec;

fn trial(config: &str, seed: u64) -> ScoreReport {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config/vessel")
        .join(config);
    let settings = VesselConfig::load(&path).expect("the trial's config");
    run_with(
        Task::ObstacleField,
        seed,
        WorldSpec::default_world(),
        settings,
        RunOptions {
            gps_outage_s: Some([40.0, 120.0]),
        },
    )
    .expect("runs")
}

#[test]
fn beams_against_the_map_hold_the_pose_through_a_gps_outage() {
    let with = trial("wamv-no-landmarks.toml", 1);
    let without = trial("wamv-no-landmarks-no-slam.toml", 1);
    let show = |r: &ScoreReport| {
        format!(
            "outage RMS {:.2} m, max {:.2} m, NEES {:.0}, beam updates {}, success {}",
            r.outage_rms_error_m.unwrap_or(f64::NAN),
            r.outage_max_error_m.unwrap_or(f64::NAN),
            r.outage_position_nees.unwrap_or(f64::NAN),
            r.beam_updates,
            r.success
        )
    };
    eprintln!(
        "with beams:    {}\nwithout beams: {}",
        show(&with),
        show(&without)
    );
    assert_eq!(without.beam_updates, 0);
    assert!(with.beam_updates > 500, "{}", show(&with));
    let (w, wo) = (
        with.outage_rms_error_m.expect("measured in the outage"),
        without.outage_rms_error_m.expect("measured in the outage"),
    );
    assert!(w < 2.0, "{}", show(&with));
    assert!(
        with.outage_max_error_m.expect("measured") < 4.0,
        "{}",
        show(&with)
    );
    assert!(wo > 5.0 * w, "no gain: {w} vs {wo}");
    // Held to the map, the vessel still crosses the field untouched.
    assert!(with.success && with.collisions == Some(0), "{with:?}");
}
