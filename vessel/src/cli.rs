//! The `vessel` command line: `vessel sim` runs a simulated fleet, `vessel bench` prints the
//! benchmark table. `main.rs` only parses and calls [`run`].

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Parser, Subcommand};
use shared::bus::ZenohArgs;

use crate::config::{VesselConfig, VesselSettings};
use crate::services::{FleetOptions, Warp, run_fleet};
use crate::sim::cameras::VisionMode;
use crate::sim::world::WorldSpec;

/// The onboard stack of a RobotX WAM-V, and its simulator.
#[derive(Debug, Parser)]
#[command(name = "vessel", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: VesselCommand,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum VesselCommand {
    /// Run N simulated vessels in one world, each with its own Zenoh session.
    Sim(SimArgs),
    /// Measure the headline figures against baselines measured in the same run.
    Bench(crate::bench::BenchArgs),
    /// Run a task headless in the simulator and score it as VRX does.
    Score(ScoreArgs),
    /// Print the world a task of a seed is scored in, as a world file (TOML), to run it in
    /// `vessel sim --world` or the ground station's demo.
    Course(CourseArgs),
}

/// `vessel course` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct CourseArgs {
    /// Which task's course.
    #[arg(long, value_enum)]
    pub task: crate::score::Task,
    /// Seed that draws it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `vessel score` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct ScoreArgs {
    /// Which task.
    #[arg(long, value_enum)]
    pub task: crate::score::Task,
    /// Seed that draws the task's goals and weather.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// World file (TOML); the built-in Marina Bay world when omitted.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Vessel configuration (TOML); the WAM-V defaults when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// What the controller steers by (overrides the config): `estimate` or `truth`.
    #[arg(long)]
    pub navigation: Option<String>,
    /// Force a GPS outage, `FROM:SECONDS` (e.g. `30:120`).
    #[arg(long = "gps-outage", value_name = "FROM:SECONDS")]
    pub gps_outage: Option<crate::score::GpsOutage>,
    /// How the cameras see in the tasks that use them: `detections` (drawn from the world with
    /// the noise measured on rendered frames) or `render` (every frame drawn and run through
    /// the pixel pipeline; about 1.5x real time).
    #[arg(long, default_value = "detections")]
    pub vision: VisionMode,
}

/// The flags that describe a simulated fleet, shared by `vessel sim` and `ground-station demo`.
#[derive(Debug, Clone, clap::Args)]
pub struct FleetArgs {
    /// Number of vessels (ids wamv-1, wamv-2, ...).
    #[arg(long)]
    pub vessels: Option<usize>,
    /// World file (TOML); the built-in Marina Bay world when omitted.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Seed of all randomness in the world.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Simulated seconds per wall second, or `max`.
    #[arg(long, default_value = "1")]
    pub warp: Warp,
    /// Vessel configuration (TOML); the WAM-V defaults when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// How the simulated vessels see: `detections` (drawn from the world with the noise
    /// measured on rendered frames), `render` (draw every camera frame and run the pixel
    /// pipeline; tens of ms per frame) or `off`.
    #[arg(long, default_value = "detections")]
    pub vision: VisionMode,
    /// Report to a RobotX Technical Director server at `HOST:PORT` over TCP ($RXHRB at 1 Hz
    /// and the task reports); overrides `robotx.server` in the config.
    #[arg(long = "td-server", value_name = "HOST:PORT")]
    pub td_server: Option<String>,
}

impl FleetArgs {
    /// Load and validate the world and config the flags name; `default_vessels` when
    /// `--vessels` is not given.
    pub fn fleet_options(
        &self,
        default_vessels: usize,
        zenoh: ZenohArgs,
    ) -> anyhow::Result<FleetOptions> {
        let world = match &self.world {
            Some(p) => WorldSpec::load(p)?,
            None => WorldSpec::default_world(),
        };
        let mut settings = match &self.config {
            Some(p) => VesselConfig::load(p)?,
            None => VesselSettings::default(),
        };
        if let Some(server) = &self.td_server {
            let mut c = settings.get().clone();
            c.robotx.server = Some(server.clone());
            settings = c.validate().context("--td-server")?;
        }
        if let Some(d) = self.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration must be a positive number of seconds"
            );
        }
        Ok(FleetOptions {
            vessels: self.vessels.unwrap_or(default_vessels),
            world,
            seed: self.seed,
            warp: self.warp,
            settings,
            zenoh,
            duration_s: self.duration,
            vision: self.vision,
        })
    }
}

/// `vessel sim` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// The fleet.
    #[command(flatten)]
    pub fleet: FleetArgs,
    /// Zenoh connection.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Set `stop` on Ctrl-C.
pub fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            flag.store(true, Ordering::Relaxed);
        }
    });
    stop
}

/// Run a parsed command line.
pub async fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        VesselCommand::Sim(args) => {
            let options = args.fleet.fleet_options(1, args.zenoh.clone())?;
            let vessels = options.vessels;
            tracing::info!(
                "simulating {} vessel(s) in world {:?}, seed {}, warp {:?}",
                options.vessels,
                options.world.file().name,
                options.seed,
                options.warp
            );
            let report = run_fleet(options, stop_on_ctrl_c())
                .await
                .context("fleet simulation")?;
            tracing::info!(
                "simulated {:.1} s in {:.1} s wall ({:.1}x), {} messages, {:.1} kbit/s per vessel",
                report.sim_time_s,
                report.wall_time_s,
                report.sim_time_s / report.wall_time_s.max(1e-9),
                report.messages,
                report.bytes as f64 * 8e-3 / report.sim_time_s.max(1e-9) / vessels as f64
            );
            Ok(())
        }
        VesselCommand::Bench(args) => crate::bench::run(args).await,
        VesselCommand::Course(args) => {
            let (world, bay) = crate::score::course(args.task, args.seed)?;
            println!(
                "# The {} course of seed {}: `vessel course --task {} --seed {}`.",
                args.task.name(),
                args.seed,
                args.task.name(),
                args.seed
            );
            println!(
                "# `vessel score` draws its own weather from the seed; this file keeps the default world's."
            );
            if let Some((colour, symbol)) = bay {
                println!(
                    "# Its task docks at the {} {} ({{\"type\": \"dock\", \"colour\": \"{}\", \"symbol\": \"{}\"}}).",
                    colour.name(),
                    symbol.name(),
                    colour.name(),
                    symbol.name()
                );
            }
            print!("{}", world.to_toml().context("writing the world as TOML")?);
            Ok(())
        }
        VesselCommand::Score(args) => {
            let world = match &args.world {
                Some(p) => WorldSpec::load(p)?,
                None => WorldSpec::default_world(),
            };
            let mut settings = match &args.config {
                Some(p) => VesselConfig::load(p)?,
                None => VesselSettings::default(),
            };
            if let Some(n) = &args.navigation {
                let mut c = settings.get().clone();
                c.navigation = match n.as_str() {
                    "estimate" => crate::config::NavigationSource::Estimate,
                    "truth" => crate::config::NavigationSource::Truth,
                    other => {
                        anyhow::bail!("--navigation must be `estimate` or `truth`, not {other:?}")
                    }
                };
                settings = c.validate()?;
            }
            let report = tokio::task::spawn_blocking(move || {
                crate::score::run_with(
                    args.task,
                    args.seed,
                    world,
                    settings,
                    crate::score::RunOptions {
                        gps_outage_s: args.gps_outage.map(|g| g.0),
                        vision: args.vision,
                    },
                )
            })
            .await
            .context("score task")??;
            if args.json {
                println!("{}", serde_json::to_string(&report)?);
            } else if let serde_json::Value::Object(fields) = serde_json::to_value(&report)? {
                for (name, value) in fields {
                    println!("{name:>32}  {value}");
                }
            }
            Ok(())
        }
    }
}

/// Initialise logging to stderr from `RUST_LOG` (default `info`, and only errors from Zenoh's
/// internals), so stdout stays clean for output such as `bench --json`.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_target(false)
        .with_writer(std::io::stderr)
        .try_init();
}

/// The whole program: parse, log, run on a multi-thread runtime (Zenoh needs one).
pub fn main_with_args<I: IntoIterator<Item = std::ffi::OsString>>(
    args: I,
) -> std::process::ExitCode {
    run_main(args, run)
}

/// Shared `main` of the project's binaries: parse `C` (printing clap's message and exiting 2
/// on bad flags), initialise logging, and drive `run` on a multi-thread tokio runtime.
pub fn run_main<C, I, F, Fut>(args: I, run: F) -> std::process::ExitCode
where
    C: Parser,
    I: IntoIterator<Item = std::ffi::OsString>,
    F: FnOnce(C) -> Fut,
    Fut: Future<Output = anyhow::Result<()>>,
{
    let cli = match C::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                std::process::ExitCode::from(2)
            } else {
                std::process::ExitCode::SUCCESS
            };
        }
    };
    init_tracing();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: starting the runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(cli)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
