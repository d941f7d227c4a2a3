//! The navigation-and-control task closed loop: the vessel knows only that there are two
//! gates; it finds them with its cameras (detections drawn from the world with the measured
//! noise), tracks the buoys on its own estimate, pairs red to port with green to starboard,
//! passes through both in order and reports `$RXGAT`. `vessel score --task navigation` runs
//! the same; docs/scores.md holds seeds 1-10.

use vessel::config::VesselSettings;
use vessel::score::{Task, run};
use vessel::sim::courses::navigation_course;
use vessel::sim::referee::{crossed_gate, gates_of};
use vessel::sim::world::WorldSpec;

#[test]
fn the_vessel_finds_both_gates_by_camera_passes_them_in_order_and_reports() {
    // Seed 10 shows the far gate first: the vessel must switch to the nearer one.
    let r = run(
        Task::Navigation,
        10,
        WorldSpec::default_world(),
        VesselSettings::default(),
    )
    .expect("runs");
    assert_eq!(r.task, "navigation");
    assert_eq!(r.navigation, "estimate");
    assert!(r.success, "{r:?}");
    assert_eq!(r.gates_passed, Some(2));
    assert_eq!(r.collisions, Some(0));
    let reports = r.td_reports.expect("reports");
    assert_eq!(reports.len(), 1, "{reports:?}");
    let line = format!("{}\r\n", reports[0]);
    let parsed = vessel::robotx::parse(&line).expect("a well-formed sentence");
    assert_eq!(parsed.id, "RXGAT");
    assert_eq!(parsed.fields[2..], ["UON", "1", "2"]);
    assert!(
        r.completion_time_s
            .is_some_and(|t| t < vessel::score::NAVIGATION_LIMIT_S)
    );
}

#[test]
fn a_gate_counts_only_between_its_buoys_and_red_to_port() {
    let (spec, gates) = navigation_course(1).expect("course");
    // The referee finds the course's gates from its buoys alone, in order.
    let found = gates_of(&spec);
    assert_eq!(found.len(), 2);
    for (f, g) in found.iter().zip(&gates) {
        assert_eq!((f.red, f.green), (g.red, g.green));
    }
    let g = found[0];
    let mid = shared::messages::NorthEast {
        north_m: 0.5 * (g.red.north_m + g.green.north_m),
        east_m: 0.5 * (g.red.east_m + g.green.east_m),
    };
    // The direction of passage: red→green turned 90° anticlockwise.
    let (vn, ve) = (
        g.green.north_m - g.red.north_m,
        g.green.east_m - g.red.east_m,
    );
    let w = vn.hypot(ve);
    let (dn, de) = (ve / w, -vn / w);
    let at = |s: f64, lateral: f64| shared::messages::NorthEast {
        north_m: mid.north_m + s * dn - lateral * de,
        east_m: mid.east_m + s * de + lateral * dn,
    };
    assert!(crossed_gate(&g, at(-0.5, 0.0), at(0.5, 0.0)));
    assert!(crossed_gate(&g, at(-0.5, 0.4 * w), at(0.5, 0.4 * w)));
    // Backwards, or outside the buoys, does not count.
    assert!(!crossed_gate(&g, at(0.5, 0.0), at(-0.5, 0.0)));
    assert!(!crossed_gate(&g, at(-0.5, 0.6 * w), at(0.5, 0.6 * w)));
    assert!(!crossed_gate(&g, at(-0.5, -0.6 * w), at(0.5, -0.6 * w)));
}

#[test]
fn the_mission_message_tells_the_operator_how_the_task_goes() {
    use shared::messages::Command;
    use shared::mission::MissionSpec;
    use vessel::sim::cameras::VisionMode;
    use vessel::sim::environment::EnvironmentConfig;
    use vessel::sim::headless::HeadlessVessel;
    let (spec, _) = navigation_course(2).expect("course");
    let mut v = HeadlessVessel::new(
        spec,
        EnvironmentConfig::default(),
        VesselSettings::default(),
        2,
    )
    .expect("vessel");
    v.enable_cameras(VisionMode::Detections, 2)
        .expect("cameras");
    v.command(&Command::Arm).expect("armed");
    v.command(&Command::Mission {
        mission: MissionSpec::Gates { gates: 2 },
    })
    .expect("accepted");
    v.run_for(1.0, |_| {});
    let early = v.stack().mission_status();
    assert!(
        early
            .task
            .as_deref()
            .is_some_and(|t| t.starts_with("gates: 0 of 2 passed")),
        "{:?}",
        early.task
    );
    assert!(early.task_reports.is_empty());
    let mut done = false;
    while v.time_s() < 200.0 && !done {
        v.step();
        done = v.stack().gate_run().is_some_and(|g| g.done());
    }
    let status = v.stack().mission_status();
    assert_eq!(
        status.task.as_deref(),
        Some("gates: 2 of 2 passed, holding beyond the last")
    );
    assert_eq!(status.task_reports, ["RXGAT 1,2"]);
}

#[test]
fn a_paused_gates_task_holds_still_and_resumed_finishes_the_course() {
    use shared::messages::Command;
    use shared::mission::MissionSpec;
    use vessel::sim::cameras::VisionMode;
    use vessel::sim::environment::EnvironmentConfig;
    use vessel::sim::headless::HeadlessVessel;
    use vessel::sim::referee::Referee;
    let (spec, _) = navigation_course(3).expect("course");
    let mut referee = Referee::new(&spec, 4.9, 2.4);
    let mut v = HeadlessVessel::new(
        spec,
        EnvironmentConfig::default(),
        VesselSettings::default(),
        3,
    )
    .expect("vessel");
    v.enable_cameras(VisionMode::Detections, 3)
        .expect("cameras");
    v.command(&Command::Arm).expect("armed");
    v.command(&Command::Mission {
        mission: MissionSpec::Gates { gates: 2 },
    })
    .expect("accepted");
    let position = |v: &HeadlessVessel| {
        let p = v.world().vessels()[0].pose();
        nalgebra::Vector2::new(p.north_m, p.east_m)
    };
    // Under way towards the first gate, then paused for 30 s: the vessel stops where it is
    // (within its stopping distance) and stays; the task waits.
    let start = position(&v);
    v.run_for(20.0, |v| {
        referee.observe(v.time_s(), &v.world().vessels()[0].pose())
    });
    assert!((position(&v) - start).norm() > 3.0, "under way when paused");
    v.command(&Command::Mission {
        mission: MissionSpec::Pause,
    })
    .expect("paused");
    let status = v.stack().mission_status();
    assert!(status.paused && status.kind == shared::mission::MissionKind::Gates);
    let paused_at = position(&v);
    v.run_for(10.0, |_| {});
    let settled = position(&v);
    assert!(
        (settled - paused_at).norm() < 6.0,
        "stopped near where paused"
    );
    v.run_for(20.0, |_| {});
    assert!(
        (position(&v) - settled).norm() < 1.0,
        "held still: {} m",
        (position(&v) - settled).norm()
    );
    assert!(v.stack_mut().take_robotx_reports().is_empty());
    // Resumed: both gates, in order, and the report.
    v.command(&Command::Mission {
        mission: MissionSpec::Resume,
    })
    .expect("resumed");
    let mut reported = false;
    while v.time_s() < 300.0 && !reported {
        v.step();
        referee.observe(v.time_s(), &v.world().vessels()[0].pose());
        for r in v.stack_mut().take_robotx_reports() {
            referee.on_report(&r);
            reported = true;
        }
    }
    // The vessel reports once it is past the last gate as it estimates it, and holds beyond
    // it; the referee counts the true gate when the hull's centre crosses it, which can be a
    // second or two later (with the noise model of 2026-12-22, 1.5 s on this seed). The
    // course is judged, as a run is, after the vessel has settled beyond it.
    let settled_by = v.time_s() + 10.0;
    while v.time_s() < settled_by {
        v.step();
        referee.observe(v.time_s(), &v.world().vessels()[0].pose());
    }
    assert_eq!(referee.gate_order(), [0, 1]);
    assert_eq!(referee.gates_reported, Some((1, 2)));
    assert_eq!(referee.contacts.count, 0);
}
