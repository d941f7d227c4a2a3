//! End-to-end scenarios, one binary (see the modules).
//!
//! The scenarios run one at a time: each starts a fleet, a station and perhaps a browser, and
//! the e-stop timing check should not share two cores with another scenario's start-up.

use std::time::Duration;

mod dashboard;
mod estop;
mod estop_trials;
mod faults;
mod link;
mod load;
mod recording;
mod referee;
mod replay;
mod robotx;

/// Held for the whole of each scenario.
pub static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A simulated fleet, `vessel sim` listening from `vessel_zenoh` (vessel i on `vessel_zenoh +
/// i`) with `sim_args` after `sim`, connected to a ground station listening on `gs_zenoh`
/// with its HTTP API on `http`, the operator `token` and `station_args`: the two processes and
/// the API.
pub fn fleet_and_station(
    sim_args: &[&str],
    station_args: &[&str],
    vessel_zenoh: u16,
    gs_zenoh: u16,
    http: u16,
    token: &str,
) -> anyhow::Result<(fleet_tests::Child, fleet_tests::Child, fleet_tests::Api)> {
    let fleet = spawn_fleet(sim_args, vessel_zenoh, &format!("tcp/127.0.0.1:{gs_zenoh}"))?;
    let station = spawn_station(gs_zenoh, http, token, station_args)?;
    let api = fleet_tests::Api::new(format!("http://127.0.0.1:{http}"), token.into());
    Ok((fleet, station, api))
}

/// `ground-station` listening on `gs_zenoh`, HTTP on `http`, operator `token`, with
/// `station_args`.
pub fn spawn_station(
    gs_zenoh: u16,
    http: u16,
    token: &str,
    station_args: &[&str],
) -> anyhow::Result<fleet_tests::Child> {
    let mut args = vec![
        "--listen".into(),
        format!("tcp/127.0.0.1:{gs_zenoh}"),
        "--listen".into(),
        format!("udp/127.0.0.1:{gs_zenoh}"),
        "--http".into(),
        format!("127.0.0.1:{http}"),
    ];
    args.extend(station_args.iter().map(|a| a.to_string()));
    fleet_tests::Child::spawn(
        "ground-station",
        env!("CARGO_BIN_EXE_fleet-ground-station"),
        &args,
        &[("GS_OPERATOR_TOKEN", token)],
    )
}

/// `vessel sim` with `sim_args`, listening from `vessel_zenoh` (vessel i on `vessel_zenoh + i`)
/// and connecting to `connect` (a `tcp/` endpoint) and to its `udp/` twin on the same port,
/// for the shore's best-effort heartbeats.
pub fn spawn_fleet(
    sim_args: &[&str],
    vessel_zenoh: u16,
    connect: &str,
) -> anyhow::Result<fleet_tests::Child> {
    let mut args: Vec<String> = vec!["sim".into()];
    args.extend(sim_args.iter().map(|a| a.to_string()));
    args.extend([
        "--listen".into(),
        format!("tcp/127.0.0.1:{vessel_zenoh}"),
        "--connect".into(),
        connect.into(),
    ]);
    if let Some(address) = connect.strip_prefix("tcp/") {
        args.extend(["--connect".into(), format!("udp/{address}")]);
    }
    fleet_tests::Child::spawn("vessel sim", env!("CARGO_BIN_EXE_fleet-vessel"), &args, &[])
}

/// A station (HTTP on `http`, `token`, recordings into `recordings`), one vessel
/// (`sim_seed`, and `sim_args` after the others) connected to it through a link emulator with
/// `profile` (`link_seed`), and an
/// observer of the vessel's `health` on its own endpoint (not over the link), once the
/// station hears the vessel.
#[derive(Debug)]
pub struct OverLink {
    /// The station process.
    pub station: fleet_tests::Child,
    /// The emulated link.
    pub emulator: ground_station::link::LinkEmulator,
    /// The fleet process.
    pub fleet: fleet_tests::Child,
    /// The observer's session.
    pub observer: zenoh::Session,
    /// `fleet/wamv-1/health`, heard from the vessel directly.
    pub health:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    /// The station's API.
    pub api: fleet_tests::Api,
}

impl OverLink {
    pub async fn start(
        profile: &str,
        link_seed: u64,
        sim_seed: u64,
        token: &str,
        recordings: &std::path::Path,
        sim_args: &[&str],
    ) -> anyhow::Result<Self> {
        use fleet_tests::{free_ports, observer_config, wait_for};
        let gs_zenoh = free_ports(1)?;
        let vessel_zenoh = free_ports(1)?;
        let http = free_ports(1)?;
        let recordings = recordings.to_string_lossy();
        let station = spawn_station(gs_zenoh, http, token, &["--recordings", &recordings])?;
        let emulator = ground_station::link::LinkEmulator::start(
            "127.0.0.1:0".parse()?,
            format!("127.0.0.1:{gs_zenoh}").parse()?,
            ground_station::link::LinkProfile::named(profile)?,
            link_seed,
        )
        .await?;
        let seed = sim_seed.to_string();
        let mut args = vec!["--vessels", "1", "--seed", &seed];
        args.extend_from_slice(sim_args);
        let fleet = spawn_fleet(
            &args,
            vessel_zenoh,
            &format!("tcp/{}", emulator.local_addr()),
        )?;
        let observer = zenoh::open(observer_config(&[format!("tcp/127.0.0.1:{vessel_zenoh}")])?)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let health = observer
            .declare_subscriber("fleet/wamv-1/health")
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let api = fleet_tests::Api::new(format!("http://127.0.0.1:{http}"), token.into());
        wait_for(Duration::from_secs(30), "wamv-1 over the link", || async {
            let v = api.vessel("wamv-1").await?;
            v["health_age_s"].is_number().then_some(())
        })
        .await?;
        Ok(Self {
            station,
            emulator,
            fleet,
            observer,
            health,
            api,
        })
    }
}
