//! `vessel sim`: N simulated vessels in one world, in one process, each with its own Zenoh
//! session. One loop owns the world and every vessel's stack and steps them in simulated time;
//! `--warp` paces simulated time against the wall clock (or not at all with `max`).
//!
//! Per physics step (10 ms of simulated time): drain each vessel's inbox (heartbeats are
//! applied, commands decided and answered), tick the e-stop monitor on the link clock (so a
//! loss of signal opens the contactor within a step), run the control step when due, step the
//! world, and publish telemetry when due. `health` also goes out at once whenever a vessel's
//! armed, killed or drive-mode state changes, `mission` whenever the plan or progress to the
//! next waypoint changes, and `path` whenever the plan changes (and every 5 s for late joiners).
//! Each detection period the vessel's simulated cameras (`--vision`) look at the world from
//! its true pose and `detections` goes out, placed by the vessel's own estimate; each
//! thumbnail period one camera's JPEG thumbnail goes out on `camera/{n}` (no more often than
//! that on the wall clock either, so a fleet run faster than real time keeps to the budget).
//! In a world with a pinger each vessel's hydrophones hear every ping, and each ping that
//! gives a fix goes out on `acoustic`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use shared::bus::ZenohArgs;
use shared::codec::wall_clock_ns;
use shared::geodesy::{Geodetic, LocalNed, Ned};
use shared::keys::VesselId;
use shared::messages::{
    Command, CommandReply, Detections, DriveMode, GeodeticPosition, NorthEast, PlannedPath,
    StateSource, TruePose, VesselState,
};
use shared::mission::MissionSpec;

use super::node::{Inbound, VesselNode, endpoint_for_vessel};
use crate::autonomy::{Site, VesselStack};
use crate::config::VesselSettings;
use crate::estimation::models::{NavCovariance, NavState, rotation_nb};
use crate::kinematics::wrap_angle;
use crate::robotx::CivilTime;
use crate::safety::SafetyState;
use crate::services::td_link::{LineKind, TdLink};
use crate::sim::cameras::{SimulatedCameras, View, VisionMode};
use crate::sim::referee::Referee;
use crate::sim::render::{CameraPose, VesselShape};
use crate::sim::sensors::{SensorSuite, TrueMotion};
use crate::sim::waves::WaveMotion;
use crate::sim::world::{SimVessel, World, WorldSpec};
use crate::vision::pipeline::VisionDetection;

/// Simulated seconds per wall second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warp {
    /// This many simulated seconds per wall second.
    Factor(f64),
    /// As fast as the CPU allows.
    Max,
}

impl std::str::FromStr for Warp {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "max" {
            return Ok(Warp::Max);
        }
        match s.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Ok(Warp::Factor(f)),
            _ => Err(format!(
                "warp must be a positive number or `max`, not {s:?}"
            )),
        }
    }
}

/// Physics step, simulated seconds.
pub const PHYSICS_DT_S: f64 = 0.01;

/// What to run.
#[derive(Debug, Clone)]
pub struct FleetOptions {
    /// How many vessels.
    pub vessels: usize,
    /// The world.
    pub world: WorldSpec,
    /// Seed of all randomness.
    pub seed: u64,
    /// Time warp.
    pub warp: Warp,
    /// Every vessel's configuration.
    pub settings: VesselSettings,
    /// Zenoh flags; listen ports move up by one per vessel.
    pub zenoh: ZenohArgs,
    /// Stop after this much simulated time.
    pub duration_s: Option<f64>,
    /// How the vessels see.
    pub vision: VisionMode,
}

impl FleetOptions {
    /// `vessels` vessels in the default world, on loopback, at real time.
    pub fn new(vessels: usize) -> Self {
        Self {
            vessels,
            world: WorldSpec::default_world(),
            seed: 0,
            warp: Warp::Factor(1.0),
            settings: VesselSettings::default(),
            zenoh: ZenohArgs::default(),
            duration_s: None,
            vision: VisionMode::default(),
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetReport {
    /// Simulated seconds run.
    pub sim_time_s: f64,
    /// Wall seconds taken.
    pub wall_time_s: f64,
    /// Telemetry messages published.
    pub messages: u64,
    /// Telemetry payload bytes published.
    pub bytes: u64,
}

/// The default endpoints vessels connect to: the ground station's default listeners (TCP,
/// and UDP for the heartbeats).
pub const DEFAULT_CONNECT: [&str; 2] = ["tcp/127.0.0.1:7447", "udp/127.0.0.1:7447"];

/// The Zenoh config of the `index`-th vessel.
pub fn vessel_zenoh_config(args: &ZenohArgs, index: usize) -> anyhow::Result<zenoh::Config> {
    let mut args = args.clone();
    args.listen = args
        .listen
        .iter()
        .map(|e| endpoint_for_vessel(e, index))
        .collect::<anyhow::Result<_>>()?;
    if args.connect.is_empty() && args.config_file.is_none() {
        args.connect = DEFAULT_CONNECT.iter().map(|e| e.to_string()).collect();
    }
    let mut config = args.config(&["tcp/127.0.0.1:0".into()])?;
    if args.config_file.is_none() {
        // The vessels of one simulation do not open sessions to each other: they talk to the
        // shore, and fifty peers meshing (1,275 links) at start stalled the heartbeats for
        // seconds. Others may still connect to a vessel (an observer, a second station).
        config
            .insert_json5("scouting/gossip/autoconnect", r#"{"peer": ["router"]}"#)
            .map_err(|e| anyhow::anyhow!("zenoh config: gossip autoconnect: {e}"))?;
    }
    Ok(config)
}

struct Schedule {
    control_every: u64,
    state_every: u64,
    health_every: u64,
    path_every: u64,
    detections_every: u64,
    map_every: u64,
    thumbnail_every: Option<u64>,
    world_every: u64,
}

/// What, changed, makes the mission status go out at once rather than at the next period.
#[derive(Debug, Clone, PartialEq)]
struct MissionSummary {
    revision: u64,
    arrived: bool,
    active_waypoint: Option<u32>,
}

impl MissionSummary {
    fn of(m: &crate::mission::Mission) -> Self {
        let (arrived, active_waypoint) = m.progress_marks();
        Self {
            revision: m.revision(),
            arrived,
            active_waypoint,
        }
    }
}

/// The planned path is re-sent this often for stations that joined late, simulated s.
const PATH_REPEAT_S: f64 = 5.0;

/// The simulated world goes out this often (for stations that joined late), simulated s.
const WORLD_REPEAT_S: f64 = 5.0;

impl Schedule {
    fn new(settings: &VesselSettings) -> Self {
        let every = |hz: f64| ((1.0 / (hz * PHYSICS_DT_S)).round() as u64).max(1);
        let r = &settings.get().rates;
        Self {
            control_every: every(r.control_hz),
            state_every: every(r.state_hz),
            health_every: every(r.health_hz),
            path_every: every(1.0 / PATH_REPEAT_S),
            detections_every: every(r.detections_hz),
            map_every: every(r.map_hz),
            thumbnail_every: (r.thumbnail_hz > 0.0).then(|| every(r.thumbnail_hz)),
            world_every: every(1.0 / WORLD_REPEAT_S),
        }
    }
}

/// Run the fleet until `stop` is set or the duration has passed.
pub async fn run_fleet(
    options: FleetOptions,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<FleetReport> {
    if options.vessels == 0 {
        bail!("a fleet needs at least one vessel");
    }
    let spec = options.world.clone();
    let world_view = spec.view();
    let datum_msg = spec.file().datum;
    let frame = LocalNed::new(Geodetic::from(datum_msg));
    let config = options.settings.get().clone();

    let sims = (0..options.vessels)
        .map(|i| {
            SimVessel::new(config.hull, config.thrusters, spec.spawn(i))
                .with_battery(config.battery)
        })
        .collect();
    // Each vessel's sensors and sea motion, seeded per vessel.
    let field = nalgebra::Vector3::from(spec.file().magnetic_field_ned_ut);
    let vessel_seed = |i: usize| options.seed.wrapping_mul(1000).wrapping_add(i as u64);
    let mut sensors: Vec<SensorSuite> = (0..options.vessels)
        .map(|i| {
            SensorSuite::new(config.sensors, field, frame, vessel_seed(i))
                .with_landmarks(spec.landmarks())
        })
        .collect();
    let waves: Vec<WaveMotion> = (0..options.vessels)
        .map(|i| WaveMotion::new(&spec.file().waves, vessel_seed(i)))
        .collect();
    let mut cameras = (0..options.vessels)
        .map(|i| {
            SimulatedCameras::new(
                options.vision,
                &config.cameras,
                &config.vision,
                vessel_seed(i),
            )
            .map_err(anyhow::Error::msg)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut last_thumbnail: Vec<Option<f64>> = vec![None; options.vessels];
    // Each vessel's hydrophones, when the world has a pinger.
    let mut listeners: Vec<Option<crate::sim::acoustics::PingSchedule>> = (0..options.vessels)
        .map(|i| {
            spec.file().pinger.clone().map(|p| {
                crate::sim::acoustics::PingSchedule::new(&config.acoustics, p, vessel_seed(i))
            })
        })
        .collect();
    // Sessions open concurrently, each in its own task: each may wait out Zenoh's scouting
    // delay, and that wait blocks the task it runs in.
    let site = Site::simulated(&spec);
    let mut opening = Vec::with_capacity(options.vessels);
    for i in 0..options.vessels {
        let id = VesselId::simulated(i);
        let stack = VesselStack::new(id.clone(), options.settings.clone(), site.clone())
            .with_context(|| format!("building {id}'s onboard stack"))?;
        let zc = vessel_zenoh_config(&options.zenoh, i)?;
        opening.push(tokio::spawn(async move {
            VesselNode::open(stack, zc)
                .await
                .with_context(|| format!("starting {id}"))
        }));
    }
    let mut nodes = Vec::with_capacity(options.vessels);
    for task in opening {
        nodes.push(task.await.context("opening a vessel session")??);
    }
    // Each vessel's referee, judging on the truth what it does with its missions.
    let mut referees: Vec<Referee> = (0..options.vessels)
        .map(|_| Referee::new(&spec, config.hull.length_m, config.hull.beam_m))
        .collect();
    let mut world = World::new(spec, sims, options.seed);
    let schedule = Schedule::new(&options.settings);
    // Each vessel's link to the RobotX Technical Director, when configured.
    let robotx = config.robotx.clone();
    let td_links: Vec<Option<TdLink>> = nodes
        .iter()
        .map(|n| {
            robotx
                .server
                .clone()
                .map(|server| TdLink::spawn(server, n.stack.id().to_string()))
        })
        .collect();
    let mut last_td_heartbeat: Vec<Option<f64>> = vec![None; nodes.len()];

    let link_origin = Instant::now();
    let link_s = |t: Instant| t.saturating_duration_since(link_origin).as_secs_f64();
    let epoch_ns = wall_clock_ns();
    let max_steps = options
        .duration_s
        .map(|d| (d / PHYSICS_DT_S).round() as u64)
        .unwrap_or(u64::MAX);
    let mut last_flags: Vec<Option<(SafetyState, DriveMode)>> = vec![None; nodes.len()];
    let mut last_mission: Vec<Option<MissionSummary>> = vec![None; nodes.len()];
    let mut last_path_revision: Vec<Option<u64>> = vec![None; nodes.len()];
    let mut report = FleetReport {
        sim_time_s: 0.0,
        wall_time_s: 0.0,
        messages: 0,
        bytes: 0,
    };

    let mut step: u64 = 0;
    while step < max_steps && !stop.load(Ordering::Relaxed) {
        match options.warp {
            Warp::Factor(f) => {
                let due = link_origin + Duration::from_secs_f64(world.time_s() / f);
                if due > Instant::now() {
                    tokio::time::sleep_until(due.into()).await;
                }
            }
            Warp::Max => {
                if step.is_multiple_of(schedule.control_every) {
                    tokio::task::yield_now().await;
                }
            }
        }
        let now_link = link_s(Instant::now());
        let stamp_ns = epoch_ns + (world.time_s() * 1e9) as i64;

        for (i, node) in nodes.iter_mut().enumerate() {
            while let Ok(msg) = node.inbox.try_recv() {
                match msg {
                    Inbound::Heartbeat { at, heartbeat } => {
                        node.stack.on_heartbeat(link_s(at), &heartbeat)
                    }
                    Inbound::Command {
                        at,
                        seq,
                        command,
                        reply,
                    } => {
                        let decision = match node.stack.on_command(link_s(at), &command) {
                            Ok(()) => {
                                if let Command::Mission { mission } = &command
                                    && !matches!(mission, MissionSpec::Pause | MissionSpec::Resume)
                                {
                                    referees[i].begin(
                                        mission.name(),
                                        world.time_s(),
                                        mission.wanted_bay(),
                                    );
                                }
                                CommandReply::Ack { command_seq: seq }
                            }
                            Err(e) => CommandReply::Refused {
                                command_seq: seq,
                                reason: e.to_string(),
                            },
                        };
                        let _ = reply.send(decision);
                    }
                }
            }
            node.stack.tick_safety(now_link);
            if let Some(link) = &td_links[i] {
                // Paced on the link clock: the server sees 1 Hz whatever the warp; the
                // sentence carries the vessel's time.
                let due = last_td_heartbeat[i]
                    .is_none_or(|t| now_link - t >= 1.0 / robotx.heartbeat_hz - 1e-3);
                if due && let Some(report) = node.stack.robotx_heartbeat() {
                    let at = CivilTime::from_unix_ns(stamp_ns, robotx.utc_offset_min);
                    match crate::robotx::encode(&robotx.team, &at, &report) {
                        Ok(line) => {
                            link.send(line, LineKind::Heartbeat);
                        }
                        Err(e) => tracing::warn!("{}: no $RXHRB: {e}", node.stack.id()),
                    }
                    last_td_heartbeat[i] = Some(now_link);
                }
            }
        }

        // Sensing: each vessel's sensors sampled on the truth, its estimator fed, its
        // hydrophones' window processed; on every core at once, then published in order.
        let time_s = world.time_s();
        let current = world.environment().current_ned();
        let jobs: Vec<_> = nodes
            .iter_mut()
            .zip(sensors.iter_mut())
            .zip(listeners.iter_mut())
            .enumerate()
            .map(|(i, ((node, sensors), listener))| (i, &mut node.stack, sensors, listener))
            .collect();
        let heard = each_in_parallel(jobs, |(i, stack, sensors, listener)| {
            let truth = TrueMotion::of(&world.vessels()[i], &waves[i].at(time_s), current);
            let readings = sensors.sample(time_s, &truth);
            stack.on_readings(&readings);
            let window = listener
                .as_mut()
                .and_then(|l| l.due(time_s, &truth, &waves[i]))?;
            let outcome = stack.on_ping_window(&window);
            stack.acoustics().message(&outcome).map(|msg| (i, msg))
        });
        for (i, msg) in heard.into_iter().flatten() {
            report.bytes += nodes[i].acoustic.put(stamp_ns, msg).await? as u64;
            report.messages += 1;
        }

        for (i, node) in nodes.iter_mut().enumerate() {
            let sim = world.vessel_mut(i).context("vessel index")?;
            if step.is_multiple_of(schedule.control_every) {
                // The truth is used only when the vessel is configured to steer by it.
                let truth = Some(sim.planar_motion(current));
                node.stack.on_battery(sim.battery());
                let out =
                    node.stack
                        .control_step(now_link, time_s, truth, &sim.thruster_readings());
                sim.command(out.demands, out.powered);
                referees[i].observe(time_s, &sim.pose());
                for report in node.stack.take_robotx_reports() {
                    referees[i].on_report(&report);
                    let at = CivilTime::from_unix_ns(stamp_ns, robotx.utc_offset_min);
                    match crate::robotx::encode(&robotx.team, &at, &report) {
                        Ok(line) => {
                            tracing::info!("{}: task report {}", node.stack.id(), line.trim_end());
                            if let Some(link) = &td_links[i] {
                                link.send(line, LineKind::Report);
                            }
                        }
                        Err(e) => tracing::warn!("{}: task report not sent: {e}", node.stack.id()),
                    }
                }
            } else if !node.stack.output().powered {
                // Killed between control steps: the contactor opens now, not at the next step.
                let out = node.stack.output();
                sim.command(out.demands, false);
            }

            let flags = Some((node.stack.safety_state(), node.stack.mode()));
            let periodic = step.is_multiple_of(schedule.health_every);
            if flags != last_flags[i] || periodic {
                last_flags[i] = flags;
                let mut health = node.stack.health(now_link);
                health.rejected = Some(node.errors.rejects());
                report.bytes += node.health.put(stamp_ns, health).await? as u64;
                report.messages += 1;
            }
            if periodic {
                let pinger = node.stack.acoustics().estimate().map(|e| NorthEast {
                    north_m: e.position_ned_m.x,
                    east_m: e.position_ned_m.y,
                });
                let score = referees[i].score(pinger);
                report.bytes += node.task.put(stamp_ns, score).await? as u64;
                report.messages += 1;
            }
            if step.is_multiple_of(schedule.world_every) {
                report.bytes += node.world.put(stamp_ns, world_view.clone()).await? as u64;
                report.messages += 1;
            }
            let summary = MissionSummary::of(node.stack.mission());
            if last_mission[i].as_ref() != Some(&summary) || periodic {
                last_mission[i] = Some(summary);
                let mission = node.stack.mission_status();
                report.bytes += node.mission.put(stamp_ns, mission).await? as u64;
                report.messages += 1;
            }
            let revision = node.stack.mission().revision();
            if last_path_revision[i] != Some(revision) || step.is_multiple_of(schedule.path_every) {
                last_path_revision[i] = Some(revision);
                let path = PlannedPath {
                    // A detour round mapped obstacles is D* Lite's; otherwise straight legs.
                    planner: if node.stack.mission().detoured() {
                        "d*-lite".into()
                    } else {
                        "waypoints".into()
                    },
                    waypoints: node.stack.mission().planned_path(),
                };
                report.bytes += node.path.put(stamp_ns, path).await? as u64;
                report.messages += 1;
            }
        }

        world.step(PHYSICS_DT_S);
        step += 1;

        if step.is_multiple_of(schedule.detections_every) {
            let stamp_ns = epoch_ns + (world.time_s() * 1e9) as i64;
            let thumbnails_due = schedule
                .thumbnail_every
                .is_some_and(|e| step.is_multiple_of(e));
            let time_s = world.time_s();
            let lighting = world.spec().file().lighting.after(time_s);
            let shapes: Vec<VesselShape> = world
                .vessels()
                .iter()
                .map(|v| {
                    let p = v.pose();
                    VesselShape {
                        north_m: p.north_m,
                        east_m: p.east_m,
                        yaw_rad: p.yaw_rad,
                    }
                })
                .collect();
            // Each vessel's cameras and map are its own: the frames, their detections and the
            // thumbnails are computed on every core at once, then published in vessel order.
            let link_now = link_s(Instant::now());
            let jobs: Vec<_> = nodes
                .iter_mut()
                .zip(cameras.iter_mut())
                .zip(&last_thumbnail)
                .enumerate()
                .filter(|(_, ((_, cam), _))| cam.enabled())
                .map(|(i, ((node, cam), last))| {
                    // Thumbnails are paced on the link clock as well: faster than real time,
                    // the link still carries at most `thumbnail_hz` of them (and none are
                    // drawn that would not be sent). The shore's back-off stretches the
                    // period when the downlink is congested.
                    let period_s =
                        f64::from(1u32 << node.stack.bulk_backoff()) / config.rates.thumbnail_hz;
                    let want_thumbnail =
                        thumbnails_due && last.is_none_or(|t| link_now - t >= period_s - 1e-3);
                    (i, &mut node.stack, cam, want_thumbnail)
                })
                .collect();
            let done = each_in_parallel(jobs, |(i, stack, cam, want_thumbnail)| {
                let pose = world.vessels()[i].pose();
                let w = waves[i].at(time_s);
                let others: Vec<VesselShape> = shapes
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| *k != i)
                    .map(|(_, s)| *s)
                    .collect();
                let view = View {
                    objects: &world.spec().file().objects,
                    others: &others,
                    position_ned_m: nalgebra::Vector3::new(pose.north_m, pose.east_m, w.heave.0),
                    rpy_rad: [w.roll.0, w.pitch.0, pose.yaw_rad],
                    time_s,
                    lighting,
                };
                let seen = cam.frames(&view, stack.camera_attention());
                stack.on_camera_frames(
                    time_s,
                    cam.last_frame_cameras(),
                    &seen,
                    Some((view.position_ned_m, view.rpy_rad)),
                );
                let msg = detections_message(stack, &seen, &pose);
                let thumbnail = if want_thumbnail {
                    cam.thumbnail(&view, &seen)
                } else {
                    None
                };
                (i, msg, thumbnail)
            });
            for (i, msg, thumbnail) in done {
                let node = &mut nodes[i];
                report.bytes += node.detections.put(stamp_ns, msg).await? as u64;
                report.messages += 1;
                if let Some(frame) = thumbnail {
                    last_thumbnail[i] = Some(link_now);
                    let k = usize::from(frame.camera);
                    if let Some(publisher) = node.cameras.get_mut(k) {
                        report.bytes += publisher.put(stamp_ns, frame).await? as u64;
                        report.messages += 1;
                    }
                }
            }
        }

        if step.is_multiple_of(schedule.map_every) {
            let stamp_ns = epoch_ns + (world.time_s() * 1e9) as i64;
            let time_s = world.time_s();
            // Backed off: every 2^level-th map period; the changes wait in the grid.
            let jobs: Vec<_> = nodes
                .iter_mut()
                .enumerate()
                .filter(|(_, node)| {
                    step.is_multiple_of(schedule.map_every << node.stack.bulk_backoff())
                })
                .map(|(i, node)| (i, &mut node.stack))
                .collect();
            let updates = each_in_parallel(jobs, |(i, stack)| (i, stack.map_update(time_s)));
            for (i, msg) in updates {
                report.bytes += nodes[i].map.put(stamp_ns, msg).await? as u64;
                report.messages += 1;
            }
        }

        if step.is_multiple_of(schedule.state_every) {
            let stamp_ns = epoch_ns + (world.time_s() * 1e9) as i64;
            let current = world.environment().current_ned();
            for (node, sim) in nodes.iter_mut().zip(world.vessels()) {
                let msg = match node.stack.navigator().estimate() {
                    Some((x, p)) => {
                        let pose = sim.pose();
                        let truth = TruePose {
                            north_m: pose.north_m,
                            east_m: pose.east_m,
                            yaw_rad: pose.yaw_rad,
                        };
                        estimate_message(x, p, &frame, Some(truth))
                    }
                    None => state_message(sim, current, &frame),
                };
                report.bytes += node.state.put(stamp_ns, msg).await? as u64;
                report.messages += 1;
            }
        }
    }

    report.sim_time_s = world.time_s();
    report.wall_time_s = link_origin.elapsed().as_secs_f64();
    for link in td_links.into_iter().flatten() {
        link.close();
    }
    for node in nodes {
        node.close().await;
    }
    Ok(report)
}

/// `work` done on each of `items` on rayon's pool (every core), the results in the items'
/// order. For the vessels' own computations, which share nothing mutable: the same as a loop
/// over them, whatever the number of threads (`RAYON_NUM_THREADS=1` runs them on one).
fn each_in_parallel<T: Send, R: Send>(
    items: Vec<T>,
    work: impl Fn(T) -> R + Sync + Send,
) -> Vec<R> {
    use rayon::prelude::*;
    // One thread: in the loop itself, without handing each step to the pool and back.
    if items.len() < 2 || rayon::current_num_threads() < 2 {
        return items.into_iter().map(work).collect();
    }
    items.into_par_iter().map(work).collect()
}

/// The `detections` message for what a vessel's cameras saw: each object placed from its
/// camera's optical centre by the vessel's own estimate of its pose, as a real boat must (by
/// `truth` until it has an estimate).
fn detections_message(
    stack: &VesselStack,
    seen: &[(u8, VisionDetection)],
    truth: &crate::kinematics::Pose,
) -> Detections {
    let (north_m, east_m, heading) = match stack.navigator().estimate() {
        Some((x, _)) => (x[0], x[1], x[5]),
        None => (truth.north_m, truth.east_m, truth.yaw_rad),
    };
    let cameras = &stack.settings().get().cameras;
    let at = nalgebra::Vector3::new(north_m, east_m, 0.0);
    let objects = seen
        .iter()
        .map(|(k, d)| {
            let centre = cameras.get(usize::from(*k)).map_or(at, |c| {
                CameraPose::of(&c.mount(), at, [0.0, 0.0, heading]).position_ned_m
            });
            let placed = NorthEast {
                north_m: centre.x,
                east_m: centre.y,
            };
            d.to_message(*k, Some((placed, heading)))
        })
        .collect();
    Detections {
        camera: None,
        objects,
    }
}

/// The `state` message for a simulated vessel: its true pose and velocity (marked as truth).
pub fn state_message(sim: &SimVessel, current_ned: (f64, f64), frame: &LocalNed) -> VesselState {
    let pose = sim.pose();
    let nu = sim.velocity(current_ned);
    let geo = frame.ned_to_geodetic(Ned {
        north_m: pose.north_m,
        east_m: pose.east_m,
        down_m: pose.down_m,
    });
    let (s, c) = pose.yaw_rad.sin_cos();
    let (vn, ve) = (
        c * nu.surge_mps - s * nu.sway_mps,
        s * nu.surge_mps + c * nu.sway_mps,
    );
    rounded(VesselState {
        source: StateSource::SimulatedTruth,
        position: GeodeticPosition::from(geo),
        north_m: pose.north_m,
        east_m: pose.east_m,
        down_m: pose.down_m,
        roll_rad: pose.roll_rad,
        pitch_rad: pose.pitch_rad,
        yaw_rad: pose.yaw_rad,
        surge_mps: nu.surge_mps,
        sway_mps: nu.sway_mps,
        heave_mps: nu.heave_mps,
        roll_rate_radps: nu.roll_rate_radps,
        pitch_rate_radps: nu.pitch_rate_radps,
        yaw_rate_radps: nu.yaw_rate_radps,
        speed_mps: vn.hypot(ve),
        course_rad: course(vn, ve, pose.yaw_rad),
        covariance_diagonal: None,
        horizontal_covariance_m2: None,
        truth: None,
    })
}

fn course(vn: f64, ve: f64, yaw_rad: f64) -> f64 {
    if vn.hypot(ve) > 1e-6 {
        wrap_angle(ve.atan2(vn))
    } else {
        yaw_rad
    }
}

/// The `state` message from the navigation filter's estimate `x` with covariance `p`, with
/// the simulator's true pose `truth` beside it when there is one.
pub fn estimate_message(
    x: &NavState,
    p: &NavCovariance,
    frame: &LocalNed,
    truth: Option<TruePose>,
) -> VesselState {
    let geo = frame.ned_to_geodetic(Ned {
        north_m: x[0],
        east_m: x[1],
        down_m: x[2],
    });
    let v_ned = rotation_nb(x) * nalgebra::Vector3::new(x[6], x[7], x[8]);
    rounded(VesselState {
        source: StateSource::Estimate,
        position: GeodeticPosition::from(geo),
        north_m: x[0],
        east_m: x[1],
        down_m: x[2],
        roll_rad: x[3],
        pitch_rad: x[4],
        yaw_rad: x[5],
        surge_mps: x[6],
        sway_mps: x[7],
        heave_mps: x[8],
        roll_rate_radps: x[9],
        pitch_rate_radps: x[10],
        yaw_rate_radps: x[11],
        speed_mps: v_ned.x.hypot(v_ned.y),
        course_rad: course(v_ned.x, v_ned.y, x[5]),
        covariance_diagonal: Some(p.diagonal().iter().copied().collect()),
        horizontal_covariance_m2: Some([p[(0, 0)], p[(0, 1)], p[(1, 1)]]),
        truth,
    })
}

/// A state message rounded to what the shore can use (0.1 mm in latitude and longitude,
/// millimetres, microradians, 0.1 mm/s, four significant digits of covariance): about half the
/// bytes of seventeen-digit JSON, at 10 Hz the largest share of the link.
fn rounded(s: VesselState) -> VesselState {
    use shared::codec::{decimals, significant};
    let (m, rad, mps) = (|x| decimals(x, 3), |x| decimals(x, 6), |x| decimals(x, 4));
    VesselState {
        position: GeodeticPosition {
            lat_deg: decimals(s.position.lat_deg, 9),
            lon_deg: decimals(s.position.lon_deg, 9),
            height_m: m(s.position.height_m),
        },
        north_m: m(s.north_m),
        east_m: m(s.east_m),
        down_m: m(s.down_m),
        roll_rad: rad(s.roll_rad),
        pitch_rad: rad(s.pitch_rad),
        yaw_rad: rad(s.yaw_rad),
        surge_mps: mps(s.surge_mps),
        sway_mps: mps(s.sway_mps),
        heave_mps: mps(s.heave_mps),
        roll_rate_radps: rad(s.roll_rate_radps),
        pitch_rate_radps: rad(s.pitch_rate_radps),
        yaw_rate_radps: rad(s.yaw_rate_radps),
        speed_mps: mps(s.speed_mps),
        course_rad: rad(s.course_rad),
        covariance_diagonal: s
            .covariance_diagonal
            .map(|d| d.into_iter().map(|x| significant(x, 4)).collect()),
        horizontal_covariance_m2: s
            .horizontal_covariance_m2
            .map(|c| c.map(|x| significant(x, 4))),
        truth: s.truth.map(|t| TruePose {
            north_m: m(t.north_m),
            east_m: m(t.east_m),
            yaw_rad: rad(t.yaw_rad),
        }),
        ..s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warp_parses() {
        assert_eq!("max".parse::<Warp>(), Ok(Warp::Max));
        assert_eq!("2.5".parse::<Warp>(), Ok(Warp::Factor(2.5)));
        for bad in ["0", "-1", "nan", "fast", "inf"] {
            assert!(bad.parse::<Warp>().is_err(), "{bad}");
        }
    }

    #[test]
    fn parallel_work_keeps_the_items_order_and_touches_each_once() {
        let mut states: Vec<u64> = (0..37).collect();
        let jobs: Vec<(usize, &mut u64)> = states.iter_mut().enumerate().collect();
        let out = each_in_parallel(jobs, |(i, s)| {
            *s = *s * 10 + 1;
            (i, *s)
        });
        let expected: Vec<(usize, u64)> = (0..37).map(|i| (i, i as u64 * 10 + 1)).collect();
        assert_eq!(out, expected);
        assert_eq!(states, (0..37).map(|i| i * 10 + 1).collect::<Vec<u64>>());
        assert!(each_in_parallel(Vec::<u8>::new(), |x| x).is_empty());
    }
}
