//! End-to-end scenarios, one binary (see the modules).
//!
//! The scenarios run one at a time: each starts a fleet, a station and perhaps a browser, and
//! the e-stop timing check should not share two cores with another scenario's start-up.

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
    let mut args: Vec<String> = vec!["sim".into()];
    args.extend(sim_args.iter().map(|a| a.to_string()));
    args.extend([
        "--listen".into(),
        format!("tcp/127.0.0.1:{vessel_zenoh}"),
        "--connect".into(),
        format!("tcp/127.0.0.1:{gs_zenoh}"),
    ]);
    let fleet =
        fleet_tests::Child::spawn("vessel sim", env!("CARGO_BIN_EXE_fleet-vessel"), &args, &[])?;
    let mut gs_args = vec![
        "--listen".into(),
        format!("tcp/127.0.0.1:{gs_zenoh}"),
        "--http".into(),
        format!("127.0.0.1:{http}"),
    ];
    gs_args.extend(station_args.iter().map(|a| a.to_string()));
    let station = fleet_tests::Child::spawn(
        "ground-station",
        env!("CARGO_BIN_EXE_fleet-ground-station"),
        &gs_args,
        &[("GS_OPERATOR_TOKEN", token)],
    )?;
    let api = fleet_tests::Api::new(format!("http://127.0.0.1:{http}"), token.into());
    Ok((fleet, station, api))
}
