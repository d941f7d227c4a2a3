//! How long a replay takes to rebuild its registry from the start (what a backwards seek
//! costs): `cargo run --release -p ground-station --example replay_refeed FILE.mcap`.

use std::time::Instant;

use ground_station::registry::FleetRegistry;
use ground_station::replay::Timeline;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: replay_refeed FILE.mcap"))?;
    let bytes = std::fs::read(&path)?;
    let t = Instant::now();
    let mut timeline = Timeline::load(&bytes)?;
    let loaded = t.elapsed().as_secs_f64();
    let (start, end) = timeline.span();
    let mut registry = FleetRegistry::new(None);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        timeline.advance(start - 1, &mut registry);
        let t = Instant::now();
        let fed = timeline.advance(end, &mut registry);
        let s = t.elapsed().as_secs_f64();
        best = best.min(s / fed as f64);
    }
    println!(
        "{path}: {} messages over {:.1} s; loaded in {loaded:.3} s; a refeed takes {:.2} µs a message (best of 5)",
        timeline.len(),
        (end - start) as f64 / 1e9,
        best * 1e6
    );
    Ok(())
}
