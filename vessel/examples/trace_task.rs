//! Trace a task run headless, once a simulated second: what the task says, the tracked
//! objects and the lamp. `cargo run --release -p vessel --example trace_task -- TASK SEED
//! [detections|render]` (TASK as `vessel score --task`: navigation, scan-code, docking, full).

use clap::ValueEnum;
use shared::messages::Command;
use shared::mission::MissionSpec;
use vessel::config::VesselSettings;
use vessel::score::{Task, course};
use vessel::sim::cameras::VisionMode;
use vessel::sim::environment::EnvironmentConfig;
use vessel::sim::headless::HeadlessVessel;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let task = Task::from_str(args.get(1).map_or("scan-code", String::as_str), true)
        .map_err(anyhow::Error::msg)?;
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let vision: VisionMode = args
        .get(3)
        .map_or(Ok(VisionMode::Detections), |s| s.parse())
        .map_err(anyhow::Error::msg)?;
    let limit: f64 = args.get(4).map_or(Ok(120.0), |s| s.parse())?;
    let (world, bay) = course(task, seed)?;
    let mission = match (task, bay) {
        (Task::Navigation, _) => MissionSpec::Gates { gates: 2 },
        (Task::ScanCode, _) => MissionSpec::ScanCode,
        (Task::Docking, Some((colour, symbol))) => MissionSpec::Dock { colour, symbol },
        (Task::Full, Some((colour, symbol))) => MissionSpec::Course { colour, symbol },
        _ => anyhow::bail!("no camera task {task:?}"),
    };
    let mut v = HeadlessVessel::new(
        world,
        EnvironmentConfig::default(),
        VesselSettings::default(),
        seed,
    )?;
    v.enable_cameras(vision, seed).map_err(anyhow::Error::msg)?;
    v.command(&Command::Arm)?;
    v.command(&Command::Mission { mission })?;
    let mut next = 0.0;
    while v.time_s() < limit {
        v.step();
        for r in v.stack_mut().take_robotx_reports() {
            println!("{:7.2} REPORT {r:?}", v.time_s());
        }
        if v.time_s() >= next {
            next += 1.0;
            let status = v.stack().mission_status();
            let tracks: Vec<String> = v
                .stack()
                .objects()
                .confirmed()
                .map(|o| {
                    format!(
                        "{:?}/{:?}{}@({:.1},{:.1})x{}",
                        o.class,
                        o.colour,
                        o.symbol.map_or(String::new(), |s| format!("/{s:?}")),
                        o.position.north_m,
                        o.position.east_m,
                        o.hits
                    )
                })
                .collect();
            let p = v.world().vessels()[0].pose();
            println!(
                "{:7.2} at ({:.1},{:.1}) {:.0}° | {} | {}",
                v.time_s(),
                p.north_m,
                p.east_m,
                p.yaw_rad.to_degrees(),
                status.task.unwrap_or_default(),
                tracks.join(" ")
            );
        }
    }
    Ok(())
}
