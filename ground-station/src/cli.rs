//! The `ground-station` command line. With no subcommand it serves the station; `demo` also
//! runs a simulated fleet in the same process, connected to it over loopback Zenoh.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, anyhow};
use clap::{Parser, Subcommand};
use shared::bus::ZenohArgs;
use shared::geodesy::Geodetic;
use vessel::cli::FleetArgs;
use vessel::services::{FleetOptions, run_fleet};

use crate::station::{Station, StationConfig};
use crate::web::{AppState, app};

/// The default Zenoh listeners of the station, which vessels connect to: TCP for everything
/// reliable, UDP on the same port for the best-effort heartbeats.
pub const DEFAULT_LISTEN: [&str; 2] = ["tcp/127.0.0.1:7447", "udp/127.0.0.1:7447"];

fn default_listen() -> Vec<String> {
    DEFAULT_LISTEN.iter().map(|e| e.to_string()).collect()
}

/// The shore station of a RobotX fleet: Zenoh bus, e-stop heartbeats, dashboard and API.
#[derive(Debug, Parser)]
#[command(name = "ground-station", version)]
pub struct Cli {
    /// HTTP address of the dashboard and API.
    #[arg(long, global = true, default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// Operator token for commands; generated and printed when neither this nor
    /// GS_OPERATOR_TOKEN is set.
    #[arg(long, global = true, env = "GS_OPERATOR_TOKEN", hide_env_values = true)]
    pub operator_token: Option<String>,
    /// Map origin as LAT,LON in degrees; the first vessel's datum when omitted.
    #[arg(long, global = true, value_parser = parse_origin)]
    pub origin: Option<Geodetic>,
    /// Station name written into heartbeats.
    #[arg(long, global = true, default_value = "shore")]
    pub name: String,
    /// Where recordings started from the dashboard or the API go.
    #[arg(long, global = true, default_value = "recordings")]
    pub recordings: PathBuf,
    /// Start recording at launch, into DIR (which then also takes the dashboard's recordings).
    #[arg(long, global = true, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Zenoh connection (the default listens on tcp/127.0.0.1:7447).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// What to run.
    #[command(subcommand)]
    pub command: Option<GsCommand>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum GsCommand {
    /// Serve the station (the default).
    Serve,
    /// Serve the station and a simulated fleet (3 vessels unless told) connected to it.
    Demo(FleetArgs),
    /// Serve the dashboard from a recording instead of a fleet: play, pause, seek and speed
    /// from the dashboard's replay bar or `POST /api/replay`; no Zenoh, nothing to command.
    Replay {
        /// The recording (a complete one; `recover` a damaged one first).
        file: PathBuf,
        /// Start playing at once (otherwise paused at the start).
        #[arg(long)]
        play: bool,
        /// Replay speed, 0.1 to 20.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Relay TCP and UDP between a vessel's and the shore's Zenoh endpoints through an
    /// emulated radio link (bandwidth, latency, jitter, loss bursts, outages): point a
    /// vessel's `--connect tcp/LISTEN` and `--connect udp/LISTEN` at it, relayed to the
    /// station's listeners of the same port.
    LinkEmulator {
        /// Where vessels connect (loopback unless you mean otherwise).
        #[arg(long, default_value = "127.0.0.1:7500")]
        listen: SocketAddr,
        /// The station's Zenoh TCP and UDP listeners.
        #[arg(long, default_value = "127.0.0.1:7447")]
        to: SocketAddr,
        /// `802.11g-good`, `802.11g-edge` or a profile TOML file (see config/links/).
        #[arg(long, default_value = "802.11g-good")]
        profile: String,
        /// Seed of the link's randomness.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Run only a Zenoh router on shore (on tcp and udp 127.0.0.1:7447 unless told): the
    /// relay that vessels and stations connect to as clients, so that a station can restart
    /// without the vessels losing each other's bus. No dashboard, no heartbeats.
    Router,
    /// Measure the recorder against plain file writes (see BENCHMARKS.md).
    Bench(crate::bench::BenchArgs),
    /// Rewrite the readable part of a recording whose writer died (killed, power lost) into a
    /// complete MCAP file with summary and indexes.
    Recover {
        /// The damaged recording.
        file: PathBuf,
        /// Where to write (default: FILE with `.recovered.mcap` in place of `.mcap`).
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
}

fn parse_origin(s: &str) -> Result<Geodetic, String> {
    let (lat, lon) = s.split_once(',').ok_or("expected LAT,LON")?;
    let lat: f64 = lat.trim().parse().map_err(|_| "latitude is not a number")?;
    let lon: f64 = lon
        .trim()
        .parse()
        .map_err(|_| "longitude is not a number")?;
    if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err("latitude must be within ±90 and longitude within ±180".into());
    }
    Ok(Geodetic::from_degrees(lat, lon, 0.0))
}

/// A station serving HTTP.
#[derive(Debug)]
pub struct RunningStation {
    /// The station.
    pub station: Arc<Station>,
    /// Where HTTP is served.
    pub http: SocketAddr,
    /// The operator token.
    pub operator_token: Arc<str>,
    /// The HTTP server.
    pub server: tokio::task::JoinHandle<()>,
}

/// A fresh random operator token.
pub fn generate_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

/// Open the session, start the station and serve HTTP on `http`.
pub async fn start(
    zenoh: &ZenohArgs,
    http: SocketAddr,
    operator_token: String,
    config: StationConfig,
) -> anyhow::Result<RunningStation> {
    anyhow::ensure!(
        !operator_token.trim().is_empty(),
        "the operator token must not be empty"
    );
    // A client listens on nothing: it reaches everyone through its router.
    let default_listen = if zenoh.mode.as_deref() == Some("client") {
        Vec::new()
    } else {
        default_listen()
    };
    let session = shared::bus::open(zenoh.config(&default_listen)?).await?;
    let station = Station::start(session, config).await?;
    serve(station, http, operator_token).await
}

/// Serve the dashboard and API of `station` on `http`.
pub async fn serve(
    station: Arc<Station>,
    http: SocketAddr,
    operator_token: String,
) -> anyhow::Result<RunningStation> {
    anyhow::ensure!(
        !operator_token.trim().is_empty(),
        "the operator token must not be empty"
    );
    let listener = tokio::net::TcpListener::bind(http)
        .await
        .with_context(|| format!("binding HTTP on {http}"))?;
    let http = listener.local_addr()?;
    let operator_token: Arc<str> = operator_token.into();
    let router = app(AppState {
        station: station.clone(),
        operator_token: operator_token.clone(),
    });
    let server = tokio::spawn(crate::web::serve_http(listener, router));
    Ok(RunningStation {
        station,
        http,
        operator_token,
        server,
    })
}

/// `recover`: rewrite `file` into `output` (or the default name) and report.
pub fn recover(file: &std::path::Path, output: Option<PathBuf>) -> anyhow::Result<()> {
    let output = output.unwrap_or_else(|| {
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = name.strip_suffix(".mcap").unwrap_or(&name);
        file.with_file_name(format!("{stem}.recovered.mcap"))
    });
    let found = crate::recording::recover(file, &output)?;
    println!(
        "{}: {} messages and {} metadata records recovered into {}",
        file.display(),
        found.messages,
        found.metadata,
        output.display()
    );
    match found.stopped {
        Some(why) => println!("reading stopped at the first unreadable record: {why}"),
        None => println!("the input was complete"),
    }
    Ok(())
}

/// `replay`: serve `file` until Ctrl-C.
async fn replay(cli: &Cli, file: &std::path::Path, play: bool, speed: f64) -> anyhow::Result<()> {
    let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let config = StationConfig {
        name: cli.name.clone(),
        origin: cli.origin,
        ..StationConfig::default()
    };
    let station = Station::replay(&bytes, name, config)
        .with_context(|| format!("replaying {}", file.display()))?;
    let request = crate::station::ReplayRequest {
        play: Some(play),
        speed: Some(speed),
        seek_ns: None,
    };
    if let Some(Err(e)) = station.control_replay(&request) {
        anyhow::bail!("{e}");
    }
    let token = cli.operator_token.clone().unwrap_or_else(generate_token);
    let running = serve(station, cli.http, token).await?;
    println!("replaying {} on http://{}/", file.display(), running.http);
    tokio::signal::ctrl_c()
        .await
        .context("waiting for Ctrl-C")?;
    Ok(())
}

/// The config of `ground-station router`: the flags' or the file's, in router mode.
pub fn router_config(zenoh: &ZenohArgs) -> anyhow::Result<zenoh::Config> {
    if let Some(mode) = zenoh.mode.as_deref() {
        anyhow::ensure!(
            mode == "router",
            "`ground-station router` runs a router, not a {mode}: drop --zenoh-mode"
        );
    }
    let mut config = zenoh.config(&default_listen())?;
    config
        .insert_json5("mode", "\"router\"")
        .map_err(|e| anyhow!("zenoh config: mode: {e}"))?;
    Ok(config)
}

/// `router`: a bare Zenoh router until Ctrl-C or SIGTERM.
async fn router(zenoh: &ZenohArgs) -> anyhow::Result<()> {
    let config = router_config(zenoh)?;
    let endpoints = config
        .get_json("listen/endpoints")
        .unwrap_or_else(|_| "[]".into());
    let session = shared::bus::open(config).await?;
    println!("zenoh router {} listening on {endpoints}", session.zid());
    shutdown_signal().await?;
    session
        .close()
        .await
        .map_err(|e| anyhow!("closing the router: {e}"))?;
    Ok(())
}

/// Ctrl-C or SIGTERM, whichever comes first.
async fn shutdown_signal() -> anyhow::Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("installing the SIGTERM handler")?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r.context("waiting for Ctrl-C"),
        _ = term.recv() => Ok(()),
    }
}

/// Run a parsed command line until Ctrl-C.
pub async fn run(cli: Cli) -> anyhow::Result<()> {
    match &cli.command {
        Some(GsCommand::Recover { file, output }) => return recover(file, output.clone()),
        Some(GsCommand::Replay { file, play, speed }) => {
            return replay(&cli, file, *play, *speed).await;
        }
        Some(GsCommand::LinkEmulator {
            listen,
            to,
            profile,
            seed,
        }) => {
            let profile = crate::link::LinkProfile::named(profile)?;
            let emulator =
                crate::link::LinkEmulator::start(*listen, *to, profile.clone(), *seed).await?;
            println!(
                "link emulator ({}): {} -> {}",
                profile.name,
                emulator.local_addr(),
                to
            );
            tokio::signal::ctrl_c()
                .await
                .context("waiting for Ctrl-C")?;
            let c = emulator.counters();
            println!(
                "{} connections, {} bytes up, {} bytes down; datagrams {} up, {} down, {} lost",
                c.connections,
                c.up_bytes,
                c.down_bytes,
                c.up_datagrams,
                c.down_datagrams,
                c.lost_datagrams
            );
            return Ok(());
        }
        Some(GsCommand::Router) => return router(&cli.zenoh).await,
        Some(GsCommand::Bench(args)) => {
            let args = args.clone();
            return tokio::task::spawn_blocking(move || crate::bench::run(&args)).await?;
        }
        _ => {}
    }
    let generated = cli.operator_token.is_none();
    let token = cli.operator_token.clone().unwrap_or_else(generate_token);
    let world = match &cli.command {
        Some(GsCommand::Demo(demo)) => Some(match &demo.world {
            Some(path) => path.display().to_string(),
            None => "built-in Marina Bay world".to_owned(),
        }),
        _ => None,
    };
    let config = StationConfig {
        name: cli.name.clone(),
        origin: cli.origin,
        recordings_dir: cli.record.clone().unwrap_or_else(|| cli.recordings.clone()),
        world,
        ..StationConfig::default()
    };
    let running = start(&cli.zenoh, cli.http, token, config).await?;
    println!("dashboard: http://{}/", running.http);
    if generated {
        println!("operator token: {}", running.operator_token);
    }
    if cli.record.is_some() {
        let file = running.station.recorder().start()?;
        println!(
            "recording to {}",
            running.station.recorder().dir().join(file).display()
        );
    }

    let stop = Arc::new(AtomicBool::new(false));
    let fleet = match &cli.command {
        Some(GsCommand::Demo(demo)) => {
            let options = demo_fleet(demo, &cli.zenoh)?;
            let stop = stop.clone();
            Some(tokio::spawn(async move { run_fleet(options, stop).await }))
        }
        _ => None,
    };
    tokio::signal::ctrl_c()
        .await
        .context("waiting for Ctrl-C")?;
    stop.store(true, Ordering::Relaxed);
    if let Some(fleet) = fleet {
        fleet.await.map_err(|e| anyhow!("fleet task: {e}"))??;
    }
    if running.station.recorder().status().recording {
        let (file, stats) = running.station.recorder().stop()?;
        println!("recorded {} messages to {file}", stats.messages);
    }
    running.station.close().await;
    Ok(())
}

/// The simulated fleet of `demo`: vessels listen on free loopback ports and connect to the
/// station's listeners.
pub fn demo_fleet(demo: &FleetArgs, station_zenoh: &ZenohArgs) -> anyhow::Result<FleetOptions> {
    let connect = if station_zenoh.listen.is_empty() {
        default_listen()
    } else {
        station_zenoh.listen.clone()
    };
    demo.fleet_options(
        3,
        ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], connect),
    )
}

/// The whole program.
pub fn main_with_args<I: IntoIterator<Item = std::ffi::OsString>>(
    args: I,
) -> std::process::ExitCode {
    vessel::cli::run_main(args, run)
}
