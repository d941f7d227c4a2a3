//! Every configuration file the project ships parses and validates, and every Zenoh config
//! keeps traffic on loopback with multicast scouting off.

use std::path::{Path, PathBuf};

fn files(dir: &str, ext: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no .{ext} files in {}", dir.display());
    out
}

#[test]
fn every_world_file_is_valid() {
    for p in files("config/worlds", "toml") {
        vessel::sim::world::WorldSpec::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
}

#[test]
fn every_vessel_config_is_valid_and_the_example_is_the_default() {
    for p in files("config/vessel", "toml") {
        vessel::config::VesselConfig::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
    let example = vessel::config::VesselConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/vessel/wamv.toml"),
    )
    .expect("wamv.toml");
    assert_eq!(
        example.get(),
        &vessel::config::VesselConfig::default(),
        "wamv.toml drifted from the defaults"
    );
}

#[test]
fn every_zenoh_config_stays_on_loopback() {
    for p in files("config/zenoh", "json5") {
        let c = zenoh::Config::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let text = c.get_json("listen/endpoints").expect("key");
        assert!(
            !text.contains("0.0.0.0") && !text.contains("[::]"),
            "{} listens on every interface",
            p.display()
        );
        let multicast = c.get_json("scouting/multicast/enabled").expect("key");
        assert_eq!(
            multicast,
            "false",
            "{}: multicast scouting must be off",
            p.display()
        );
    }
}
