//! Replay of a recording into the station's registry, so the dashboard shows a recorded session
//! as it showed the live one: [`PlayClock`] maps wall time to recording time (play, pause,
//! seek, 0.1× to 20×), and [`Timeline`] feeds the recorded messages into a
//! [`FleetRegistry`] in log-time order, as if they arrived at their log times. Both are pure;
//! the station's replay task calls [`Timeline::advance`] with the clock's time.
//!
//! Seeking backwards restores the registry from the nearest [`Keyframe`] at or before t (a
//! copy of it taken every [`KEYFRAME_MESSAGES`] messages while feeding forward, or from the
//! start) and feeds it again from there, so the state at t (link statistics and map included)
//! is exactly what the live station had built by t, and a seek costs at most one keyframe
//! interval of refeeding, however long the recording. The keyframes' copies are held under
//! [`KEYFRAME_BUDGET_BYTES`]: past it every other one is dropped and the interval doubles.

use std::collections::BTreeSet;

use serde::Serialize;
use shared::codec::decode;
use shared::keys::{self, ParsedKey, Topic, VesselId};
use shared::messages::Heartbeat;

use crate::recording::reader::read_all;
use crate::registry::FleetRegistry;

/// The slowest replay speed.
pub const MIN_SPEED: f64 = 0.1;
/// The fastest replay speed.
pub const MAX_SPEED: f64 = 20.0;

/// Why a replay request was refused (nothing changed).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// A speed outside [`MIN_SPEED`]..=[`MAX_SPEED`] (or not a number).
    #[error("speed {0} is outside {MIN_SPEED}..={MAX_SPEED}")]
    Speed(f64),
    /// A time outside the recording.
    #[error("time {t_ns} ns is outside the recording ({start_ns}..={end_ns})")]
    Seek {
        /// Asked for.
        t_ns: i64,
        /// The first message's log time.
        start_ns: i64,
        /// The last one's.
        end_ns: i64,
    },
}

/// Recording time as a function of wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayClock {
    start_ns: i64,
    end_ns: i64,
    /// Recording time at `anchor_wall_ns`.
    anchor_ns: i64,
    anchor_wall_ns: i64,
    speed: f64,
    playing: bool,
}

/// Where a replay is, as the API reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayStatus {
    /// The recording's file name.
    pub file: String,
    /// Its first message's log time, ns.
    pub start_ns: i64,
    /// Its last message's log time, ns.
    pub end_ns: i64,
    /// The replayed time now, ns.
    pub t_ns: i64,
    /// Recording seconds per wall second.
    pub speed: f64,
    /// Whether time runs.
    pub playing: bool,
}

impl PlayClock {
    /// A paused clock at the start of `start_ns..=end_ns`, at 1×.
    pub fn new(start_ns: i64, end_ns: i64) -> Self {
        Self {
            start_ns,
            end_ns: end_ns.max(start_ns),
            anchor_ns: start_ns,
            anchor_wall_ns: 0,
            speed: 1.0,
            playing: false,
        }
    }

    /// Recording time at `wall_ns`, within the recording; at its end the clock stops.
    pub fn at(&self, wall_ns: i64) -> i64 {
        if !self.playing {
            return self.anchor_ns;
        }
        let dt = (wall_ns - self.anchor_wall_ns) as f64 * self.speed;
        (self.anchor_ns as f64 + dt).clamp(self.start_ns as f64, self.end_ns as f64) as i64
    }

    fn reanchor(&mut self, wall_ns: i64) {
        self.anchor_ns = self.at(wall_ns);
        self.anchor_wall_ns = wall_ns;
    }

    /// Run from where it is (from the start again if it had reached the end).
    pub fn play(&mut self, wall_ns: i64) {
        self.reanchor(wall_ns);
        if self.anchor_ns >= self.end_ns {
            self.anchor_ns = self.start_ns;
        }
        self.playing = true;
    }

    /// Stop where it is.
    pub fn pause(&mut self, wall_ns: i64) {
        self.reanchor(wall_ns);
        self.playing = false;
    }

    /// Jump to `t_ns`, playing or not as before.
    pub fn seek(&mut self, t_ns: i64, wall_ns: i64) -> Result<(), ReplayError> {
        if !(self.start_ns..=self.end_ns).contains(&t_ns) {
            return Err(ReplayError::Seek {
                t_ns,
                start_ns: self.start_ns,
                end_ns: self.end_ns,
            });
        }
        self.anchor_ns = t_ns;
        self.anchor_wall_ns = wall_ns;
        Ok(())
    }

    /// Run at `speed` recording seconds per wall second from now.
    pub fn set_speed(&mut self, speed: f64, wall_ns: i64) -> Result<(), ReplayError> {
        if !(MIN_SPEED..=MAX_SPEED).contains(&speed) {
            return Err(ReplayError::Speed(speed));
        }
        self.reanchor(wall_ns);
        self.speed = speed;
        Ok(())
    }

    /// The speed.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Whether time runs.
    pub fn playing(&self) -> bool {
        self.playing
    }

    /// The recording's span.
    pub fn span(&self) -> (i64, i64) {
        (self.start_ns, self.end_ns)
    }
}

/// One thing to feed the registry.
#[derive(Debug, Clone, PartialEq)]
enum Item {
    Telemetry {
        id: VesselId,
        topic: Topic,
        payload: Vec<u8>,
    },
    /// The station's heartbeat: whether it carried the kill flag.
    Heartbeat {
        id: VesselId,
        kill: bool,
    },
    Liveliness {
        id: VesselId,
        alive: bool,
    },
}

/// Messages between keyframes at first (about 12 ms of refeeding at 12 µs a message).
pub const KEYFRAME_MESSAGES: usize = 1_000;
/// What the keyframes' registry copies may hold together.
pub const KEYFRAME_BUDGET_BYTES: usize = 256 << 20;

/// The fed registry as it stood before item `index`: where a backwards seek restarts.
#[derive(Debug, Clone)]
struct Keyframe {
    index: usize,
    left: BTreeSet<VesselId>,
    registry: FleetRegistry,
    bytes: usize,
}

/// The recorded messages the registry needs, in log-time order, and how far they have been fed.
#[derive(Debug, Clone)]
pub struct Timeline {
    items: Vec<(i64, Item)>,
    next: usize,
    fed_to_ns: i64,
    start_ns: i64,
    end_ns: i64,
    left: BTreeSet<VesselId>,
    /// In index order; every one at a multiple of `keyframe_every`.
    keyframes: Vec<Keyframe>,
    keyframe_every: usize,
    keyframe_budget: usize,
}

impl Timeline {
    /// Read a complete recording (chunk CRCs checked). Native telemetry and heartbeats are
    /// replayed; vessels' joining and leaving come from the event log.
    pub fn load(bytes: &[u8]) -> anyhow::Result<Self> {
        let messages = read_all(bytes)?;
        anyhow::ensure!(!messages.is_empty(), "the recording holds no messages");
        let start_ns = messages.iter().map(|m| m.log_ns).min().unwrap_or(0);
        let end_ns = messages.iter().map(|m| m.log_ns).max().unwrap_or(0);
        let mut items = Vec::new();
        for m in messages {
            let item = match keys::parse(&m.topic) {
                Some(ParsedKey::Telemetry(id, topic)) => Item::Telemetry {
                    id,
                    topic,
                    payload: m.data,
                },
                Some(ParsedKey::Heartbeat(id)) => match decode::<Heartbeat>(&m.data) {
                    Ok(h) => Item::Heartbeat {
                        id,
                        kill: h.body.kill,
                    },
                    Err(_) => continue,
                },
                _ if m.schema_name == "foxglove.Log" => {
                    let Ok(line) =
                        serde_json::from_slice::<crate::recording::foxglove::Log>(&m.data)
                    else {
                        continue;
                    };
                    let alive = match line.message.as_str() {
                        "joined" => true,
                        "left" => false,
                        _ => continue,
                    };
                    let Ok(id) = VesselId::new(line.name) else {
                        continue;
                    };
                    Item::Liveliness { id, alive }
                }
                _ => continue,
            };
            items.push((m.log_ns, item));
        }
        // File order is chunk order; a stable sort keeps each channel's own order.
        items.sort_by_key(|(t, _)| *t);
        Ok(Self {
            items,
            next: 0,
            fed_to_ns: start_ns - 1,
            start_ns,
            end_ns,
            left: BTreeSet::new(),
            keyframes: Vec::new(),
            keyframe_every: KEYFRAME_MESSAGES,
            keyframe_budget: KEYFRAME_BUDGET_BYTES,
        })
    }

    /// The same timeline with keyframes every `every` messages under `budget_bytes`.
    pub fn with_keyframes(mut self, every: usize, budget_bytes: usize) -> Self {
        self.keyframe_every = every.max(1);
        self.keyframe_budget = budget_bytes;
        self.keyframes.clear();
        self
    }

    /// Keyframes held, messages between them now, and the bytes they hold together.
    pub fn keyframes(&self) -> (usize, usize, usize) {
        let bytes = self.keyframes.iter().map(|k| k.bytes).sum();
        (self.keyframes.len(), self.keyframe_every, bytes)
    }

    /// Keep a copy of `registry` as it stands before item `self.next`.
    fn take_keyframe(&mut self, registry: &FleetRegistry) {
        let bytes = registry.snapshot_bytes();
        self.keyframes.push(Keyframe {
            index: self.next,
            left: self.left.clone(),
            registry: registry.clone(),
            bytes,
        });
        while self.keyframes.iter().map(|k| k.bytes).sum::<usize>() > self.keyframe_budget
            && !self.keyframes.is_empty()
        {
            self.keyframe_every *= 2;
            let every = self.keyframe_every;
            self.keyframes.retain(|k| k.index.is_multiple_of(every));
        }
    }

    /// Go back to the last state at or before `t_ns`: the latest keyframe all of whose fed
    /// items are logged by then, or the start.
    fn rewind(&mut self, t_ns: i64, registry: &mut FleetRegistry) {
        let items = &self.items;
        let usable = |k: &&Keyframe| items[k.index - 1].0 <= t_ns;
        match self.keyframes.iter().rev().find(usable) {
            Some(k) => {
                registry.restore(&k.registry);
                self.next = k.index;
                self.left = k.left.clone();
            }
            None => {
                registry.reset();
                self.next = 0;
                self.left.clear();
            }
        }
    }

    /// The first and last log times.
    pub fn span(&self) -> (i64, i64) {
        (self.start_ns, self.end_ns)
    }

    /// Messages to replay.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there is nothing to replay.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Bring `registry` to recording time `t_ns`: feed every message logged up to it, after
    /// taking the registry back first (to a keyframe or the start) if `t_ns` is behind what it
    /// already holds. Messages fed.
    pub fn advance(&mut self, t_ns: i64, registry: &mut FleetRegistry) -> usize {
        if t_ns < self.fed_to_ns {
            self.rewind(t_ns, registry);
        }
        let first = self.next;
        while let Some((log_ns, _)) = self.items.get(self.next) {
            if *log_ns > t_ns {
                break;
            }
            let due = self.next > 0
                && self.next.is_multiple_of(self.keyframe_every)
                && self.keyframes.last().is_none_or(|k| k.index < self.next);
            if due {
                self.take_keyframe(registry);
            }
            let (log_ns, item) = &self.items[self.next];
            match item {
                Item::Telemetry { id, topic, payload } => {
                    // A vessel that was there when the recording started never "joined" in
                    // it: alive from its first message, unless it left.
                    let alive = registry.get(id).is_some_and(|r| r.alive);
                    if !alive && !self.left.contains(id) {
                        registry.on_liveliness(id.clone(), true);
                    }
                    registry.on_message(*log_ns, id, *topic, payload);
                }
                Item::Heartbeat { id, kill } => {
                    registry.set_estop(id, *kill);
                }
                Item::Liveliness { id, alive } => {
                    if *alive {
                        self.left.remove(id);
                    } else {
                        self.left.insert(id.clone());
                    }
                    registry.on_liveliness(id.clone(), *alive);
                }
            }
            self.next += 1;
        }
        self.fed_to_ns = t_ns;
        self.next - first
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn the_clock_plays_pauses_seeks_and_stops_at_the_end() {
        let mut c = PlayClock::new(100 * S, 160 * S);
        assert_eq!(c.at(5 * S), 100 * S, "starts paused at the start");
        c.play(10 * S);
        assert_eq!(c.at(15 * S), 105 * S);
        c.set_speed(4.0, 15 * S).expect("in range");
        assert_eq!(c.at(17 * S), 113 * S);
        c.pause(17 * S);
        assert_eq!(c.at(99 * S), 113 * S, "paused time stands");
        c.seek(150 * S, 100 * S).expect("inside");
        assert_eq!(c.at(200 * S), 150 * S, "still paused after a seek");
        c.play(200 * S);
        assert_eq!(c.at(201 * S), 154 * S);
        assert_eq!(c.at(300 * S), 160 * S, "stops at the end");
        c.play(300 * S);
        assert_eq!(c.at(300 * S), 100 * S, "play at the end starts over");
        // Refusals change nothing.
        let before = c.clone();
        assert_eq!(c.set_speed(25.0, 301 * S), Err(ReplayError::Speed(25.0)));
        assert!(c.set_speed(0.05, 301 * S).is_err());
        assert!(c.set_speed(f64::NAN, 301 * S).is_err());
        assert!(c.seek(99 * S, 301 * S).is_err());
        assert!(c.seek(161 * S, 301 * S).is_err());
        assert_eq!(c, before);
        c.set_speed(0.1, 300 * S).expect("the slowest");
        assert_eq!(c.at(310 * S), 101 * S);
    }
}
