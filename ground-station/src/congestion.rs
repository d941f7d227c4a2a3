//! Telling a vessel to hold back its bulk telemetry when its downlink is congested.
//!
//! The station measures every vessel's link. When the radio cannot carry what a vessel sends,
//! its messages first wait in queues (the radio's, TCP's, Zenoh's: the latency above the
//! link's base rises) and then Zenoh's congestion control drops its droppable telemetry at
//! the vessel (sequence gaps at the station). Either raises the vessel's back-off level, carried in the heartbeats (`Heartbeat::bulk_backoff`), and the vessel multiplies
//! the periods of its map updates and camera thumbnails by 2^level; heartbeats, commands,
//! `state` and `health` keep their rates and priorities. Multiplicative decrease, slow
//! recovery: a level up at most every [`RAISE_EVERY_NS`] while the last second lost more than
//! [`LOSS_TO_RAISE`] or queued more than [`QUEUEING_TO_RAISE_MS`], a level down after
//! [`CLEAN_TO_LOWER_NS`] without either.
//!
//! A pure core: loss figures and wall-clock nanoseconds in, a level out.

use shared::messages::MAX_BULK_BACKOFF;

use crate::registry::RecentLink;

/// Lost share of the last second's messages that raises the level.
pub const LOSS_TO_RAISE: f64 = 0.02;
/// Median queueing delay of the last second that raises the level, ms (the `802.11g-edge`
/// profile's jitter alone is 15 ms on average).
pub const QUEUEING_TO_RAISE_MS: f64 = 250.0;
/// Time between raises, ns: the vessel needs a moment to slow down, and the station to see it.
pub const RAISE_EVERY_NS: i64 = 2_000_000_000;
/// Time without a loss before the level comes down by one, ns.
pub const CLEAN_TO_LOWER_NS: i64 = 10_000_000_000;

/// One vessel's back-off state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BulkBackoff {
    level: u8,
    last_change_ns: Option<i64>,
    last_loss_ns: Option<i64>,
}

impl BulkBackoff {
    /// The level now.
    pub fn level(&self) -> u8 {
        self.level
    }

    /// The last second of the link, at `now_ns`: the level.
    pub fn update(&mut self, now_ns: i64, recent: &RecentLink) -> u8 {
        let total = recent.received + recent.lost;
        let lossy = total > 0 && recent.lost as f64 / total as f64 > LOSS_TO_RAISE;
        let congested = lossy || recent.queueing_ms > QUEUEING_TO_RAISE_MS;
        if recent.lost > 0 || recent.queueing_ms > QUEUEING_TO_RAISE_MS {
            self.last_loss_ns = Some(now_ns);
        }
        let since_change = self.last_change_ns.map_or(i64::MAX, |t| now_ns - t);
        if congested && self.level < MAX_BULK_BACKOFF && since_change >= RAISE_EVERY_NS {
            self.level += 1;
            self.last_change_ns = Some(now_ns);
        } else if self.level > 0
            && since_change >= CLEAN_TO_LOWER_NS
            && self
                .last_loss_ns
                .is_none_or(|t| now_ns - t >= CLEAN_TO_LOWER_NS)
        {
            self.level -= 1;
            self.last_change_ns = Some(now_ns);
        }
        self.level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    fn link(received: u64, lost: u64, queueing_ms: f64) -> RecentLink {
        RecentLink {
            received,
            lost,
            queueing_ms,
        }
    }

    #[test]
    fn loss_raises_a_level_every_two_seconds_and_ten_clean_seconds_lower_one() {
        let mut b = BulkBackoff::default();
        // A clean link stays at full rates.
        for k in 0..100 {
            assert_eq!(b.update(k * S / 10, &link(20, 0, 5.0)), 0);
        }
        // 10% loss: up at once, then once per 2 s, never past the maximum.
        let t0 = 10 * S;
        assert_eq!(b.update(t0, &link(18, 2, 5.0)), 1);
        assert_eq!(b.update(t0 + S, &link(18, 2, 5.0)), 1, "too soon");
        assert_eq!(b.update(t0 + 2 * S, &link(18, 2, 5.0)), 2);
        for k in 3..40 {
            b.update(t0 + k * S, &link(18, 2, 5.0));
        }
        assert_eq!(b.level(), MAX_BULK_BACKOFF);
        // A loss under the threshold neither raises nor lets the level fall.
        let t1 = t0 + 40 * S;
        for k in 0..30 {
            assert_eq!(b.update(t1 + k * S, &link(100, 1, 5.0)), MAX_BULK_BACKOFF);
        }
        // Clean: one level down 10 s after the last loss (at t2 - 1 s), the next 10 s later.
        let t2 = t1 + 30 * S;
        let mut lowered = Vec::new();
        for k in 0..=25 {
            let before = b.level();
            if b.update(t2 + k * S, &link(20, 0, 5.0)) < before {
                lowered.push(k);
            }
        }
        assert_eq!(lowered, vec![9, 19], "{b:?}");
        // Queueing without loss raises too: the queues fill before anything is dropped.
        let mut queued = BulkBackoff::default();
        assert_eq!(queued.update(0, &link(20, 0, 400.0)), 1);
        assert_eq!(
            queued.update(2 * S, &link(20, 0, 100.0)),
            1,
            "under the threshold"
        );
        // Silence (no messages) is not congestion.
        let mut quiet = BulkBackoff::default();
        assert_eq!(quiet.update(0, &link(0, 0, 0.0)), 0);
    }
}
