//! What a backwards seek costs in a replay: the time to bring the registry from the end of
//! the recording back to a time t, restarting from the nearest keyframe, beside the same seeks
//! with keyframes off (a refeed from the start), in the same run:
//! `cargo run --release -p ground-station --example replay_refeed FILE.mcap`.

use std::time::Instant;

use ground_station::registry::FleetRegistry;
use ground_station::replay::Timeline;

/// Seeks per configuration, to evenly spread fractions of the recording.
const SEEKS: usize = 20;

/// Mean and worst seconds of a backwards seek from the end to each of the [`SEEKS`] times.
fn seek_back(timeline: &mut Timeline, registry: &mut FleetRegistry) -> (f64, f64) {
    let (start, end) = timeline.span();
    // Feed forward once: this is where the keyframes are taken.
    timeline.advance(end, registry);
    let (mut sum, mut worst) = (0.0f64, 0.0f64);
    for k in 0..SEEKS {
        let t_ns = start + ((end - start) as f64 * (k as f64 + 0.5) / SEEKS as f64) as i64;
        let t = Instant::now();
        timeline.advance(t_ns, registry);
        let s = t.elapsed().as_secs_f64();
        timeline.advance(end, registry);
        sum += s;
        worst = worst.max(s);
    }
    (sum / SEEKS as f64, worst)
}

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: replay_refeed FILE.mcap"))?;
    let bytes = std::fs::read(&path)?;
    let t = Instant::now();
    let timeline = Timeline::load(&bytes)?;
    let loaded = t.elapsed().as_secs_f64();
    let (start, end) = timeline.span();

    let mut from_start = timeline.clone().with_keyframes(usize::MAX, 0);
    let mut registry = FleetRegistry::new(None);
    let t = Instant::now();
    let fed = from_start.advance(end, &mut registry);
    let per_message = t.elapsed().as_secs_f64() / fed.max(1) as f64;
    let (base_mean, base_worst) = seek_back(&mut from_start, &mut FleetRegistry::new(None));

    let mut keyed = timeline.clone();
    let (key_mean, key_worst) = seek_back(&mut keyed, &mut FleetRegistry::new(None));
    let (held, every, bytes) = keyed.keyframes();

    println!(
        "{path}: {} messages over {:.1} s; loaded in {loaded:.3} s; fed at {:.2} µs a message",
        timeline.len(),
        (end - start) as f64 / 1e9,
        per_message * 1e6
    );
    println!(
        "seek back, {SEEKS} times: from the start mean {:.2} ms worst {:.2} ms; \
         from keyframes ({held} held, one every {every} messages, {:.1} MB) mean {:.3} ms worst {:.3} ms; \
         {:.0}x faster on the mean",
        base_mean * 1e3,
        base_worst * 1e3,
        bytes as f64 / 1e6,
        key_mean * 1e3,
        key_worst * 1e3,
        base_mean / key_mean
    );
    Ok(())
}
