//! The task worlds committed in `config/worlds/` are the courses `vessel score` runs (seed 1),
//! written by `vessel course --task T --seed 1 > config/worlds/T.toml`: they load, and they
//! equal what the generators draw, so they cannot drift from the scored tasks.

use vessel::score::{Task, course};
use vessel::sim::world::WorldSpec;

#[test]
fn the_committed_task_worlds_are_the_scored_courses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/worlds");
    for (file, task) in [
        ("navigation.toml", Task::Navigation),
        ("obstacle-field.toml", Task::ObstacleField),
        ("scan-code.toml", Task::ScanCode),
        ("docking.toml", Task::Docking),
        ("acoustic.toml", Task::Acoustic),
        ("full.toml", Task::Full),
    ] {
        let loaded = WorldSpec::load(&dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let (drawn, _) = course(task, 1).expect("the course draws");
        assert_eq!(
            loaded.file(),
            drawn.file(),
            "{file} differs from `vessel course --task {} --seed 1`: regenerate it",
            task.name()
        );
        // And it round-trips through TOML exactly.
        let again = WorldSpec::from_toml(&drawn.to_toml().expect("serialises")).expect("parses");
        assert_eq!(again.file(), drawn.file());
    }
}
