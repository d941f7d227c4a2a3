//! Missions through the whole onboard stack (e-stop, mission, guidance, LQR tracking, SQP
//! allocation, inverse eq. 17) on the simulated WAM-V, headless: heartbeats generated at
//! 10 Hz of simulated time, commands straight to the stack.

use shared::messages::{Command, ThrusterSetpoint};
use shared::mission::{LocalWaypoint, MissionKind, MissionSpec, Waypoint};
use vessel::config::VesselSettings;
use vessel::kinematics::wrap_angle;
use vessel::score::{Task, pose_error};
use vessel::sim::environment::EnvironmentConfig;
use vessel::sim::headless::HeadlessVessel;
use vessel::sim::world::WorldSpec;

fn rough_weather() -> EnvironmentConfig {
    EnvironmentConfig {
        current_north_mps: -0.35,
        current_east_mps: 0.35,
        wind_speed_mps: 5.0,
        wind_from_deg: 225.0,
        gust_std_mps: 1.0,
        gust_direction_std_deg: 10.0,
        gust_time_constant_s: 8.0,
    }
}

fn vessel(env: EnvironmentConfig) -> HeadlessVessel {
    let mut v = HeadlessVessel::new(
        WorldSpec::default_world(),
        env,
        VesselSettings::default(),
        3,
    )
    .expect("default stack");
    v.command(&Command::Arm).expect("arms");
    v
}

fn local(north_m: f64, east_m: f64, yaw_deg: Option<f64>) -> Waypoint {
    Waypoint::Local(LocalWaypoint {
        north_m,
        east_m,
        yaw_rad: yaw_deg.map(f64::to_radians),
    })
}

#[test]
fn station_keeping_mission_holds_in_current_and_wind() {
    let mut v = vessel(rough_weather());
    let (n, e) = (v.navigation().q.x + 6.0, v.navigation().q.y - 4.0);
    v.command(&Command::Mission {
        mission: MissionSpec::StationKeep {
            position: Some(local(n, e, Some(30.0))),
        },
    })
    .expect("inside the fence");
    v.run_for(60.0, |_| {});
    let (mut worst_m, mut worst_rad) = (0.0f64, 0.0f64);
    v.run_for(90.0, |v| {
        let q = v.navigation().q;
        worst_m = worst_m.max((q.x - n).hypot(q.y - e));
        worst_rad = worst_rad.max(wrap_angle(q.z - 30f64.to_radians()).abs());
    });
    eprintln!(
        "0.5 m/s current, 5 m/s wind: worst {worst_m:.2} m, {:.2}°",
        worst_rad.to_degrees()
    );
    assert!(worst_m < 1.0, "{worst_m} m");
    assert!(
        worst_rad < 10f64.to_radians(),
        "{}°",
        worst_rad.to_degrees()
    );
    assert_eq!(v.stack().mission_status().kind, MissionKind::StationKeep);
}

#[test]
fn waypoint_mission_visits_every_waypoint_in_current_and_wind() {
    let mut v = vessel(rough_weather());
    let q0 = v.navigation().q;
    let targets = [(25.0, 0.0), (25.0, 20.0), (0.0, 20.0)].map(|(n, e)| (q0.x + n, q0.y + e));
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: targets.iter().map(|&(n, e)| local(n, e, None)).collect(),
        },
    })
    .expect("valid");
    let mut closest = [f64::INFINITY; 3];
    let mut arrived_at = None;
    v.run_for(240.0, |v| {
        let q = v.navigation().q;
        for (c, t) in closest.iter_mut().zip(&targets) {
            *c = c.min((q.x - t.0).hypot(q.y - t.1));
        }
        if arrived_at.is_none() && v.stack().mission_status().arrived {
            arrived_at = Some(v.time_s());
        }
    });
    eprintln!("closest approach {closest:?} m, arrived at {arrived_at:?} s");
    assert!(closest.iter().all(|&c| c < 1.0), "{closest:?}");
    assert!(arrived_at.is_some(), "never arrived");
    let s = v.stack().mission_status();
    assert_eq!(s.active_waypoint, Some(2));
}

#[test]
fn a_mission_crossing_the_geofence_is_refused_and_nothing_changes() {
    let mut v = vessel(EnvironmentConfig::default());
    v.command(&Command::Mission {
        mission: MissionSpec::StationKeep { position: None },
    })
    .expect("hold here");
    v.run_for(1.0, |_| {});
    let before = v.stack().mission_status();
    let revision = v.stack().mission().revision();
    // The Marina Bay fence reaches 200 m north at most.
    for bad in [
        vec![local(20.0, 0.0, None), local(400.0, 0.0, None)],
        vec![],
        vec![local(f64::NAN, 0.0, None)],
    ] {
        let r = v.command(&Command::Mission {
            mission: MissionSpec::Waypoints { waypoints: bad },
        });
        assert!(r.is_err(), "accepted");
    }
    assert_eq!(v.stack().mission().revision(), revision);
    assert_eq!(v.stack().mission_status().waypoints, before.waypoints);
}

#[test]
fn heartbeat_loss_kills_mid_mission_and_a_re_armed_vessel_idles() {
    let mut v = vessel(EnvironmentConfig::default());
    let q0 = v.navigation().q;
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: vec![local(q0.x + 60.0, q0.y, None)],
        },
    })
    .expect("valid");
    v.run_for(30.0, |_| {});
    assert!(v.stack().output().powered);
    v.heartbeats = false;
    v.run_for(0.6, |_| {});
    let out = v.stack().output();
    assert!(!out.powered && out.status.iter().all(|t| t.force_n == 0.0));
    let s = v.stack().mission_status();
    assert_eq!(s.kind, MissionKind::Idle);
    assert!(s.aborted.is_some_and(|a| a.contains("heartbeat")), "reason");
    // Heartbeats return and the operator re-arms: the vessel does not drive off on its own.
    v.heartbeats = true;
    v.run_for(0.2, |_| {});
    v.command(&Command::Arm).expect("re-arms");
    v.run_for(5.0, |_| {});
    assert!(v.stack().output().status.iter().all(|t| t.force_n == 0.0));
    assert_eq!(v.stack().mission_status().kind, MissionKind::Idle);
}

#[test]
fn remote_set_points_take_over_from_a_mission() {
    let mut v = vessel(EnvironmentConfig::default());
    v.command(&Command::Mission {
        mission: MissionSpec::StationKeep { position: None },
    })
    .expect("hold");
    v.run_for(1.0, |_| {});
    assert_eq!(v.stack().mode(), shared::messages::DriveMode::Autonomous);
    v.command(&Command::Remote {
        thrusters: vec![
            ThrusterSetpoint {
                force_n: 50.0,
                angle_rad: 0.0
            };
            2
        ],
    })
    .expect("remote");
    assert_eq!(v.stack().mode(), shared::messages::DriveMode::Remote);
    let s = v.stack().mission_status();
    assert_eq!(s.kind, MissionKind::Idle);
    assert!(s.aborted.is_some_and(|a| a.contains("remote")));
}

#[test]
fn missions_need_arming_and_return_home_goes_to_the_arming_point() {
    let mut v = HeadlessVessel::new(
        WorldSpec::default_world(),
        EnvironmentConfig::default(),
        VesselSettings::default(),
        1,
    )
    .expect("stack");
    assert!(
        v.command(&Command::Mission {
            mission: MissionSpec::StationKeep { position: None }
        })
        .is_err(),
        "disarmed"
    );
    v.command(&Command::Arm).expect("arms");
    v.run_for(0.1, |_| {});
    let home = v.navigation().q;
    v.command(&Command::Mission {
        mission: MissionSpec::Waypoints {
            waypoints: vec![local(home.x + 15.0, home.y + 10.0, None)],
        },
    })
    .expect("go");
    v.run_for(40.0, |_| {});
    v.command(&Command::Mission {
        mission: MissionSpec::ReturnHome,
    })
    .expect("home is known");
    v.run_for(60.0, |_| {});
    let q = v.navigation().q;
    let d = (q.x - home.x).hypot(q.y - home.y);
    assert!(d < 0.5, "{d} m from home");
}

#[test]
fn scores_are_deterministic_and_meet_the_task() {
    let run = |task, seed| {
        vessel::score::run(
            task,
            seed,
            WorldSpec::default_world(),
            VesselSettings::default(),
        )
        .expect("runs")
    };
    let a = run(Task::StationKeeping, 2);
    assert_eq!(a, run(Task::StationKeeping, 2));
    assert!(a.success && a.kills == 0, "{a:?}");
    assert!(a.score.is_finite() && a.score > 0.0);
    let w = run(Task::Wayfinding, 2);
    assert!(w.success, "{w:?}");
    let errors = w.min_pose_errors.clone().expect("per goal");
    assert_eq!(errors.len(), 4);
    assert!((w.score - errors.iter().sum::<f64>() / 4.0).abs() < 1e-12);
    assert!(pose_error(0.0, 0.0) == 0.0);
}

/// A scored run of `task` on the default world, steering by `navigation`.
fn scored(
    task: Task,
    seed: u64,
    navigation: vessel::config::NavigationSource,
) -> vessel::score::ScoreReport {
    let c = vessel::config::VesselConfig {
        navigation,
        ..Default::default()
    };
    vessel::score::run(
        task,
        seed,
        WorldSpec::default_world(),
        c.validate().expect("valid"),
    )
    .expect("runs")
}

#[test]
fn steering_by_the_estimate_keeps_station_within_a_fifth_of_truth() {
    for seed in 1..=3 {
        let run = |navigation| scored(Task::StationKeeping, seed, navigation);
        let truth = run(vessel::config::NavigationSource::Truth);
        let estimate = run(vessel::config::NavigationSource::Estimate);
        let change = (estimate.score - truth.score) / truth.score;
        eprintln!(
            "seed {seed}: truth {:.3}, estimate {:.3} ({:+.0} %), estimate error {:.3} m RMS",
            truth.score,
            estimate.score,
            change * 100.0,
            estimate.estimate_rms_error_m
        );
        assert!(estimate.success, "{estimate:?}");
        assert!(change.abs() < 0.2, "seed {seed}: {change:+.3}");
        assert_eq!(estimate.navigation, "estimate");
    }
}

/// Wayfinding scores are means of per-goal minima of the pose error at the instant the vessel
/// reaches each goal, a few tenths at most, and a few centimetres of estimate error move a
/// single run by tens of per cent either way (docs/scores.md). The comparison that means
/// something is over seeds: the mean score of five seeded runs steering by the estimate stays
/// within a fifth of the same five runs steering by truth, and every run still succeeds.
#[test]
fn steering_by_the_estimate_finds_the_way_within_a_fifth_of_truth_over_seeds() {
    let run = |navigation, seed| scored(Task::Wayfinding, seed, navigation);
    let (mut truth_sum, mut estimate_sum) = (0.0, 0.0);
    for seed in 1..=5 {
        let truth = run(vessel::config::NavigationSource::Truth, seed);
        let estimate = run(vessel::config::NavigationSource::Estimate, seed);
        eprintln!(
            "seed {seed}: truth {:.3}, estimate {:.3}",
            truth.score, estimate.score
        );
        assert!(truth.success && estimate.success, "{estimate:?}");
        truth_sum += truth.score;
        estimate_sum += estimate.score;
    }
    let change = (estimate_sum - truth_sum) / truth_sum;
    eprintln!("mean over seeds: {:+.1} %", change * 100.0);
    assert!(change.abs() < 0.2, "{change:+.3}");
}
