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
            ..RunOptions::default()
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

/// One update on a hand-built scene: three buoys mapped where they are, the filter 0.3 m
/// east of the truth with 0.2 m σ; the starboard-bow camera's beams, measured from the truth,
/// pull the estimate towards it and shrink the covariance, and a scan with nothing detected
/// changes nothing. One scan moves it only a little (0.07 m trusting the map exactly, 0.02 m
/// with the default map error): sigma points 2σ out put some beams off a buoy's edge, and the
/// spread of their predictions weakens the gain. The closed loop takes eight scans a second.
#[test]
fn one_scan_of_mapped_buoys_pulls_an_offset_estimate_towards_the_truth() {
    use nalgebra::{SVector, Vector2, Vector3};
    use shared::geodesy::Geodetic;
    use shared::messages::{Colour, ObjectClass};
    use vessel::estimation::models::{CameraMount, ImuMount, NavCovariance, NavState};
    use vessel::estimation::navigator::{EstimatorConfig, Navigator};
    use vessel::mapping::beams::{BeamConfig, measure};
    use vessel::mapping::grid::{GridConfig, OccupancyGrid};
    use vessel::vision::camera::{CameraPose, default_rig};
    use vessel::vision::pipeline::VisionDetection;
    use vessel::vision::range::RangeEstimate;

    let rig = default_rig();
    let camera = &rig[2];
    let config = BeamConfig::default();
    let (north, east, yaw) = (0.0, 0.0, 0.2);
    let buoys = [(6.0, 10.0, 0.6), (-4.0, 12.0, 0.4), (3.0, 16.0, 0.5)];
    let mut grid = OccupancyGrid::new(GridConfig {
        north_m: [-30.0, 30.0],
        east_m: [-30.0, 30.0],
        ..GridConfig::default()
    })
    .expect("valid");
    for &(n, e, r) in &buoys {
        grid.set_disc(Vector2::new(n, e), r, 4.0);
    }
    let pose = CameraPose::of(
        &camera.mount(),
        Vector3::new(north, east, 0.0),
        [0.0, 0.0, yaw],
    );
    let c = pose.position_ned_m;
    let detections: Vec<VisionDetection> = buoys
        .iter()
        .map(|&(n, e, radius)| {
            let centre = Vector3::new(n, e, 0.0);
            let to = centre - c;
            let range = to.xy().norm();
            VisionDetection {
                class: ObjectClass::Buoy,
                colour: Colour::Black,
                symbol: None,
                ray_camera: pose.rotation_nc.transpose() * to.normalize(),
                bearing_rad: to.y.atan2(to.x) - yaw,
                base_declination_rad: 0.0,
                angular_width_rad: 2.0 * (radius / to.norm()).asin(),
                angular_height_rad: 2.0 * (radius / to.norm()).asin(),
                range: Some(RangeEstimate {
                    range_m: range,
                    variance_m2: (0.03 * range).powi(2),
                    geometry: 0,
                    cues: vec![],
                }),
                bbox: (0.0, 0.0, 1.0, 1.0),
                confidence: 1.0,
            }
        })
        .collect();
    // Once trusting the map exactly (σ_m = 0), once with the default map error.
    let mut moved = Vec::new();
    for map_std_m in [0.0, config.map_std_m] {
        let config = BeamConfig {
            map_std_m,
            ..config
        };
        let scan = measure(camera, &config, [0.0, 0.0], &detections);
        assert!(scan.hits().count() >= 5, "{:?}", scan.inverse_depth);
        let mut nav = Navigator::new(
            EstimatorConfig::default(),
            ImuMount {
                rotation_mb: nalgebra::Matrix3::identity(),
                lever_arm_m: Vector3::zeros(),
            },
            CameraMount::looking(0.0, Vector3::zeros()),
            Vector3::new(40.0, 0.0, 10.0),
            Geodetic::from_degrees(1.2855, 103.8565, 0.0),
        );
        let mut x = NavState::zeros();
        x[1] = east + 0.3;
        x[5] = yaw;
        let mut sd = [0.01; 18];
        sd[0] = 0.2;
        sd[1] = 0.2;
        sd[5] = 0.5f64.to_radians();
        let p = NavCovariance::from_diagonal(&SVector::from(sd.map(|s| s * s)));
        nav.start_at(10.0, x, p);
        let nothing = measure(camera, &config, [0.0, 0.0], &[]);
        assert_eq!(nav.on_beams(10.0, &nothing, &grid, &config), 0);
        assert_eq!(
            nav.estimate().map(|(x, _)| *x),
            Some(x),
            "no beams, no change"
        );
        let used = nav.on_beams(10.0, &scan, &grid, &config);
        let (x1, p1) = nav.estimate().map(|(x, p)| (*x, *p)).expect("started");
        let after = (x1[0] - north).hypot(x1[1] - east);
        eprintln!("σ_m {map_std_m}: {used} beams, error 0.30 m -> {after:.2} m");
        assert!(used >= 3, "{used}");
        assert!(p1[(1, 1)] < p[(1, 1)], "the east variance shrank");
        assert_eq!(nav.stats().beams.updates, 1);
        moved.push(0.3 - after);
    }
    // Towards the truth both times; less far when the map itself may be off.
    assert!(moved[0] > 0.05, "{moved:?}");
    assert!(moved[1] > 0.01 && moved[1] < moved[0], "{moved:?}");
}
