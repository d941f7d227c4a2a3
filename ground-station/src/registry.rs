//! The fleet registry: what the shore knows of each vessel. A pure core, time passed in as
//! wall-clock nanoseconds: the last message per topic (kept as the raw JSON the vessel sent,
//! for the dashboard), the decoded last state and health, liveness from the vessel's Zenoh
//! liveliness token, and link statistics: message rate and bytes per second over a sliding
//! window, latency from each message's send stamp, and loss from gaps in sequence numbers.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use serde::Serialize;
use shared::codec::{DecodeError, Envelope, decode};
use shared::geodesy::{Geodetic, LocalNed};
use shared::keys::{Topic, VesselId};
use shared::messages::{Health, KillReason, ThrusterStatus, VesselState};
use shared::mission::{MissionKind, MissionStatus};

/// Window of the rate, throughput and loss statistics.
pub const LINK_WINDOW_NS: i64 = 5_000_000_000;
/// Latency samples kept for the percentiles.
const LATENCY_SAMPLES: usize = 200;

/// One received message, as it arrived.
#[derive(Debug, Clone)]
pub struct TopicEntry {
    /// Bumped on every arrival, across the whole registry, so a reader can tell what is new.
    pub version: u64,
    /// The vessel's JSON envelope.
    pub raw: Arc<str>,
    /// When it arrived, wall ns.
    pub received_ns: i64,
}

#[derive(Debug, Default, Clone)]
struct SeqTracker {
    last: Option<u64>,
}

impl SeqTracker {
    /// Messages missed before this one (0 for in-order; restarts and reordering count none).
    fn gap(&mut self, seq: u64) -> u64 {
        let missed = match self.last {
            Some(last) if seq > last => seq - last - 1,
            _ => 0,
        };
        self.last = Some(seq);
        missed
    }
}

/// Link statistics of one vessel.
#[derive(Debug, Default, Clone)]
pub struct LinkStats {
    /// (arrival ns, bytes, messages missed before it, latency ms).
    arrivals: VecDeque<(i64, usize, u64, f64)>,
    latencies_ms: VecDeque<f64>,
    /// The least latency of each of the last [`BASE_BUCKETS`] spans of [`BASE_BUCKET_NS`]:
    /// the link's latency with empty queues (and any offset between the clocks).
    base_latency: VecDeque<(i64, f64)>,
    seqs: BTreeMap<String, SeqTracker>,
    received_total: u64,
    lost_total: u64,
}

/// Span of each base-latency bucket, ns.
const BASE_BUCKET_NS: i64 = 10_000_000_000;
/// Base-latency buckets kept: a minute.
const BASE_BUCKETS: usize = 6;

/// What the last second of a vessel's link says about congestion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecentLink {
    /// Messages received.
    pub received: u64,
    /// Messages lost (sequence gaps).
    pub lost: u64,
    /// Median latency above the link's base latency of the last minute, ms: time spent in
    /// queues (a constant offset between the clocks cancels).
    pub queueing_ms: f64,
}

/// A summary of [`LinkStats`] for the API.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkSummary {
    /// Messages per second over the window.
    pub rate_hz: f64,
    /// Payload bytes per second over the window.
    pub bytes_per_s: f64,
    /// Median latency from the vessel's send stamp, ms.
    pub latency_p50_ms: Option<f64>,
    /// 99th percentile latency, ms.
    pub latency_p99_ms: Option<f64>,
    /// Lost fraction over the window, from sequence gaps.
    pub loss: f64,
    /// Messages received since start.
    pub received_total: u64,
    /// Messages lost since start.
    pub lost_total: u64,
}

impl LinkStats {
    fn record(&mut self, now_ns: i64, key: &str, seq: u64, sent_ns: i64, bytes: usize) {
        let lost = self.seqs.entry(key.to_owned()).or_default().gap(seq);
        self.received_total += 1;
        self.lost_total += lost;
        let latency_ms = (now_ns - sent_ns) as f64 / 1e6;
        self.arrivals.push_back((now_ns, bytes, lost, latency_ms));
        self.latencies_ms.push_back(latency_ms);
        let bucket = now_ns.div_euclid(BASE_BUCKET_NS);
        match self.base_latency.back_mut() {
            Some((b, least)) if *b == bucket => *least = least.min(latency_ms),
            _ => {
                self.base_latency.push_back((bucket, latency_ms));
                if self.base_latency.len() > BASE_BUCKETS {
                    self.base_latency.pop_front();
                }
            }
        }
        if self.latencies_ms.len() > LATENCY_SAMPLES {
            self.latencies_ms.pop_front();
        }
        self.expire(now_ns);
    }

    fn expire(&mut self, now_ns: i64) {
        while self
            .arrivals
            .front()
            .is_some_and(|(t, _, _, _)| now_ns - t > LINK_WINDOW_NS)
        {
            self.arrivals.pop_front();
        }
    }

    /// The messages that arrived after `since_ns`: how many, how many were lost before
    /// them, and how long they queued.
    pub fn recent(&self, since_ns: i64) -> RecentLink {
        let recent: Vec<_> = self
            .arrivals
            .iter()
            .rev()
            .take_while(|(t, _, _, _)| *t > since_ns)
            .collect();
        let mut latency: Vec<f64> = recent.iter().map(|(_, _, _, l)| *l).collect();
        latency.sort_by(f64::total_cmp);
        let base = self
            .base_latency
            .iter()
            .map(|(_, l)| *l)
            .fold(f64::INFINITY, f64::min);
        let queueing_ms = match latency.get(latency.len() / 2) {
            Some(median) if base.is_finite() => (median - base).max(0.0),
            _ => 0.0,
        };
        RecentLink {
            received: recent.len() as u64,
            lost: recent.iter().map(|(_, _, l, _)| l).sum(),
            queueing_ms,
        }
    }

    /// The summary at `now_ns`.
    pub fn summary(&self, now_ns: i64) -> LinkSummary {
        let live: Vec<_> = self
            .arrivals
            .iter()
            .filter(|(t, _, _, _)| now_ns - t <= LINK_WINDOW_NS)
            .collect();
        let window_s = LINK_WINDOW_NS as f64 / 1e9;
        let received = live.len() as f64;
        let lost: u64 = live.iter().map(|(_, _, l, _)| l).sum();
        let mut lat: Vec<f64> = self.latencies_ms.iter().copied().collect();
        lat.sort_by(f64::total_cmp);
        let pct = |p: f64| -> Option<f64> {
            (!lat.is_empty()).then(|| lat[((lat.len() - 1) as f64 * p).round() as usize])
        };
        LinkSummary {
            rate_hz: received / window_s,
            bytes_per_s: live.iter().map(|(_, b, _, _)| *b as f64).sum::<f64>() / window_s,
            latency_p50_ms: pct(0.5),
            latency_p99_ms: pct(0.99),
            loss: if received + lost as f64 > 0.0 {
                lost as f64 / (received + lost as f64)
            } else {
                0.0
            },
            received_total: self.received_total,
            lost_total: self.lost_total,
        }
    }
}

/// Everything known of one vessel.
#[derive(Debug, Clone, Default)]
pub struct VesselRecord {
    /// True while its liveliness token is present.
    pub alive: bool,
    /// Latest raw message per topic key suffix.
    pub topics: BTreeMap<String, TopicEntry>,
    /// The last state.
    pub state: Option<Envelope<VesselState>>,
    /// The last health.
    pub health: Option<Envelope<Health>>,
    /// The last mission status.
    pub mission: Option<Envelope<MissionStatus>>,
    /// When the last state arrived, wall ns.
    pub state_received_ns: Option<i64>,
    /// When the last health arrived, wall ns.
    pub health_received_ns: Option<i64>,
    /// The operator pressed e-stop: heartbeats carry the kill flag until re-armed.
    pub estop_requested: bool,
    /// Link statistics.
    pub link: LinkStats,
    /// Messages that did not decode.
    pub decode_errors: u64,
    /// The last decode error, for the operator.
    pub last_decode_error: Option<String>,
    /// The vessel's occupancy grid as rebuilt from its `map` updates.
    pub map: Option<shared::map::MapMirror>,
    /// How far it is told to hold back its bulk telemetry (see [`crate::congestion`]).
    pub backoff: crate::congestion::BulkBackoff,
}

/// One row of `GET /api/fleet`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VesselSummary {
    /// The vessel.
    pub id: VesselId,
    /// Liveliness token present.
    pub alive: bool,
    /// Latitude, degrees.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees.
    pub lon_deg: Option<f64>,
    /// North of the station's map origin, m.
    pub north_m: Option<f64>,
    /// East of the station's map origin, m.
    pub east_m: Option<f64>,
    /// Heading, rad.
    pub yaw_rad: Option<f64>,
    /// Speed over ground, m/s.
    pub speed_mps: Option<f64>,
    /// Course over ground, rad.
    pub course_rad: Option<f64>,
    /// `simulated_truth` or `estimate`.
    pub state_source: Option<shared::messages::StateSource>,
    /// Armed, per the vessel's last health.
    pub armed: bool,
    /// Killed, per the vessel's last health.
    pub killed: bool,
    /// Why killed.
    pub kill_reason: Option<KillReason>,
    /// The vessel's own heartbeat age in its last health, s.
    pub heartbeat_age_s: Option<f64>,
    /// Remote or autonomous.
    pub mode: Option<shared::messages::DriveMode>,
    /// An operator's remote set point is in force.
    pub remote_active: bool,
    /// Commanded thrusters, left then right.
    pub thrusters: Vec<ThrusterStatus>,
    /// The station is sending the kill flag to this vessel.
    pub estop_requested: bool,
    /// Seconds since the last state arrived.
    pub state_age_s: Option<f64>,
    /// Seconds since the last health arrived.
    pub health_age_s: Option<f64>,
    /// Link statistics.
    pub link: LinkSummary,
    /// Messages that failed to decode.
    pub decode_errors: u64,
    /// The mission, per the vessel's last mission status.
    pub mission: Option<MissionKind>,
    /// The mission has reached its last waypoint.
    pub mission_arrived: bool,
    /// The waypoint being approached.
    pub active_waypoint: Option<u32>,
    /// The estimate's horizontal position standard deviation, √(σ²_N + σ²_E), m.
    pub position_std_m: Option<f64>,
    /// What the vessel's controller steers by.
    pub steering_by: Option<shared::messages::StateSource>,
    /// How many waypoints the mission has.
    pub mission_waypoints: Option<usize>,
    /// Why the last mission was aborted.
    pub mission_aborted: Option<String>,
    /// The bulk-telemetry back-off the station advises (0: full rates).
    pub bulk_backoff: u8,
    /// The back-off the vessel reports applying.
    pub bulk_backoff_applied: u8,
    /// The vessel's battery, where it reports one.
    pub battery: Option<shared::messages::BatteryStatus>,
}

/// The whole fleet.
#[derive(Debug, Default, Clone)]
pub struct FleetRegistry {
    vessels: BTreeMap<VesselId, VesselRecord>,
    origin: Option<LocalNed>,
    configured_origin: Option<LocalNed>,
    version: u64,
    epoch: u64,
    strays: StrayCounts,
}

/// The most vessels one station tracks; samples from further ids are counted and dropped, so
/// a flood of invented ids cannot grow the station without bound.
pub const MAX_VESSELS: usize = 256;

/// Samples that did not reach any vessel's record.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StrayCounts {
    /// Undecodable samples under an id the station did not know: dropped without creating a
    /// vessel (a vessel joins with a valid message or its liveliness token).
    pub malformed_from_unknown: u64,
    /// Samples from new ids once [`MAX_VESSELS`] are known.
    pub over_capacity: u64,
}

/// What [`FleetRegistry::on_message`] made of a sample.
#[derive(Debug)]
pub enum Ingest {
    /// Stored.
    Stored,
    /// Did not decode; counted against the vessel and otherwise ignored.
    Rejected(DecodeError),
    /// A topic this station does not decode (stored raw for the dashboard).
    StoredRaw,
    /// From a new id while the station already tracks [`MAX_VESSELS`]; counted and dropped.
    Dropped,
}

impl FleetRegistry {
    /// An empty registry whose map origin is `origin`, or the first vessel datum seen.
    pub fn new(origin: Option<Geodetic>) -> Self {
        Self {
            origin: origin.map(LocalNed::new),
            configured_origin: origin.map(LocalNed::new),
            ..Self::default()
        }
    }

    /// The change counter: bumped on every update, and never reset.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Bumped by each [`reset`](Self::reset): a reader holding state of an older epoch must
    /// drop it.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Forget every vessel (a replay seeking backwards rebuilds the registry from the
    /// start); the map origin goes back to the configured one, the version counts on.
    pub fn reset(&mut self) {
        *self = Self {
            origin: self.configured_origin,
            configured_origin: self.configured_origin,
            version: self.version + 1,
            epoch: self.epoch + 1,
            vessels: BTreeMap::new(),
            strays: StrayCounts::default(),
        };
    }

    /// Take back the fleet as `snapshot` held it (a replay seeking backwards restarts from its
    /// nearest earlier snapshot). Like [`reset`](Self::reset) it starts a new epoch; every
    /// entry is stamped with a new version, in its old order, so versions never go back.
    pub fn restore(&mut self, snapshot: &FleetRegistry) {
        let (version, epoch) = (self.version, self.epoch + 1);
        *self = snapshot.clone();
        self.epoch = epoch;
        self.version = version;
        let mut entries: Vec<&mut TopicEntry> = self
            .vessels
            .values_mut()
            .flat_map(|r| r.topics.values_mut())
            .collect();
        entries.sort_by_key(|e| e.version);
        for e in entries {
            self.version += 1;
            e.version = self.version;
        }
        self.version += 1;
    }

    /// Roughly how many bytes a copy of the registry holds of its own (raw messages are
    /// shared between copies and not counted): what a replay's snapshots cost.
    pub fn snapshot_bytes(&self) -> usize {
        let per_vessel = |r: &VesselRecord| {
            let map = r.map.as_ref().map_or(0, |m| {
                m.cells.len() + m.hulls.iter().map(|h| h.len() * 16).sum::<usize>()
            });
            let link =
                r.link.arrivals.len() * 40 + r.link.latencies_ms.len() * 8 + r.link.seqs.len() * 64;
            size_of::<VesselRecord>() + r.topics.len() * 96 + map + link
        };
        size_of::<Self>() + self.vessels.values().map(per_vessel).sum::<usize>()
    }

    /// The map origin.
    pub fn origin(&self) -> Option<Geodetic> {
        self.origin.map(|o| o.origin())
    }

    /// Known vessels.
    pub fn ids(&self) -> impl Iterator<Item = &VesselId> {
        self.vessels.keys()
    }

    /// Alive vessels.
    pub fn alive_ids(&self) -> Vec<VesselId> {
        self.vessels
            .iter()
            .filter(|(_, r)| r.alive)
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Update every live vessel's bulk-telemetry back-off from its last second of link at
    /// `now_ns` (once per heartbeat round).
    pub fn update_backoffs(&mut self, now_ns: i64) {
        let mut changed = false;
        for r in self.vessels.values_mut().filter(|r| r.alive) {
            let recent = r.link.recent(now_ns - 1_000_000_000);
            let before = r.backoff.level();
            changed |= r.backoff.update(now_ns, &recent) != before;
        }
        if changed {
            self.version += 1;
        }
    }

    /// One vessel's record.
    pub fn get(&self, id: &VesselId) -> Option<&VesselRecord> {
        self.vessels.get(id)
    }

    /// Samples that reached no vessel.
    pub fn strays(&self) -> StrayCounts {
        self.strays
    }

    /// Liveliness token appeared (`true`) or went (`false`).
    pub fn on_liveliness(&mut self, id: VesselId, alive: bool) {
        if !self.vessels.contains_key(&id) && self.vessels.len() >= MAX_VESSELS {
            self.strays.over_capacity += 1;
            return;
        }
        self.vessels.entry(id).or_default().alive = alive;
        self.version += 1;
    }

    /// The operator pressed e-stop (`true`) or re-armed (`false`).
    pub fn set_estop(&mut self, id: &VesselId, requested: bool) -> bool {
        match self.vessels.get_mut(id) {
            Some(r) => {
                r.estop_requested = requested;
                self.version += 1;
                true
            }
            None => false,
        }
    }

    /// E-stop every known vessel.
    pub fn estop_all(&mut self) -> Vec<VesselId> {
        for r in self.vessels.values_mut() {
            r.estop_requested = true;
        }
        self.version += 1;
        self.vessels.keys().cloned().collect()
    }

    /// A telemetry sample on `topic` from `id` arrived at `now_ns`.
    pub fn on_message(
        &mut self,
        now_ns: i64,
        id: &VesselId,
        topic: Topic,
        payload: &[u8],
    ) -> Ingest {
        let known = self.vessels.contains_key(id);
        if !known && self.vessels.len() >= MAX_VESSELS {
            self.strays.over_capacity += 1;
            return Ingest::Dropped;
        }
        let ingest = self.ingest(now_ns, id, topic, payload);
        if !known && matches!(ingest, Ingest::Rejected(_)) {
            self.vessels.remove(id);
            self.strays.malformed_from_unknown += 1;
        }
        ingest
    }

    fn ingest(&mut self, now_ns: i64, id: &VesselId, topic: Topic, payload: &[u8]) -> Ingest {
        let record = self.vessels.entry(id.clone()).or_default();
        let suffix = topic.suffix();
        // Decode what the station uses; every other topic must at least be a valid envelope.
        let header = match topic {
            Topic::State => decode::<VesselState>(payload).map(|env| {
                let h = (env.seq, env.sent_ns);
                record.state = Some(env);
                record.state_received_ns = Some(now_ns);
                h
            }),
            Topic::Health => decode::<Health>(payload).map(|env| {
                let h = (env.seq, env.sent_ns);
                if self.origin.is_none() {
                    self.origin = Some(LocalNed::new(Geodetic::from(env.body.datum)));
                }
                record.health = Some(env);
                record.health_received_ns = Some(now_ns);
                h
            }),
            Topic::Detections => {
                decode::<shared::messages::Detections>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::Map => decode::<shared::messages::MapUpdate>(payload).and_then(|e| {
                shared::map::MapMirror::apply(&mut record.map, &e.body)
                    .map_err(|err| DecodeError::InvalidContent {
                        kind: "map",
                        reason: err.to_string(),
                    })
                    .map(|()| (e.seq, e.sent_ns))
            }),
            Topic::Path => {
                decode::<shared::messages::PlannedPath>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::Camera(_) => {
                decode::<shared::messages::CameraFrame>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::Acoustic => {
                decode::<shared::messages::AcousticFix>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::Task => {
                decode::<shared::mission::TaskScore>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::World => {
                decode::<shared::messages::WorldView>(payload).map(|e| (e.seq, e.sent_ns))
            }
            Topic::Mission => decode::<MissionStatus>(payload).map(|env| {
                let h = (env.seq, env.sent_ns);
                record.mission = Some(env);
                h
            }),
        };
        let (seq, sent_ns) = match header {
            Ok(h) => h,
            Err(e) => {
                record.decode_errors += 1;
                record.last_decode_error = Some(format!("{suffix}: {e}"));
                self.version += 1;
                return Ingest::Rejected(e);
            }
        };
        record
            .link
            .record(now_ns, &suffix, seq, sent_ns, payload.len());
        self.version += 1;
        let raw: Arc<str> = String::from_utf8_lossy(payload).into();
        record.topics.insert(
            suffix,
            TopicEntry {
                version: self.version,
                raw,
                received_ns: now_ns,
            },
        );
        match topic {
            Topic::State | Topic::Health | Topic::Mission | Topic::Map => Ingest::Stored,
            _ => Ingest::StoredRaw,
        }
    }

    /// Every vessel's summary at `now_ns`.
    pub fn summaries(&self, now_ns: i64) -> Vec<VesselSummary> {
        self.vessels
            .iter()
            .map(|(id, r)| self.summary_of(id, r, now_ns))
            .collect()
    }

    /// One vessel's summary.
    pub fn summary(&self, id: &VesselId, now_ns: i64) -> Option<VesselSummary> {
        self.vessels.get(id).map(|r| self.summary_of(id, r, now_ns))
    }

    fn summary_of(&self, id: &VesselId, r: &VesselRecord, now_ns: i64) -> VesselSummary {
        let age = |t: Option<i64>| t.map(|t| (now_ns - t) as f64 / 1e9);
        let state = r.state.as_ref().map(|e| &e.body);
        let health = r.health.as_ref().map(|e| &e.body);
        let local = match (state, self.origin) {
            (Some(s), Some(frame)) => Some(frame.geodetic_to_ned(Geodetic::from(s.position))),
            _ => None,
        };
        VesselSummary {
            id: id.clone(),
            alive: r.alive,
            lat_deg: state.map(|s| s.position.lat_deg),
            lon_deg: state.map(|s| s.position.lon_deg),
            north_m: local.map(|n| n.north_m),
            east_m: local.map(|n| n.east_m),
            yaw_rad: state.map(|s| s.yaw_rad),
            speed_mps: state.map(|s| s.speed_mps),
            course_rad: state.map(|s| s.course_rad),
            state_source: state.map(|s| s.source),
            armed: health.is_some_and(|h| h.armed),
            killed: health.is_some_and(|h| h.killed),
            kill_reason: health.and_then(|h| h.kill_reason),
            heartbeat_age_s: health.and_then(|h| h.heartbeat_age_s),
            mode: health.map(|h| h.mode),
            remote_active: health.is_some_and(|h| h.remote_active),
            thrusters: health.map(|h| h.thrusters.clone()).unwrap_or_default(),
            estop_requested: r.estop_requested,
            state_age_s: age(r.state_received_ns),
            health_age_s: age(r.health_received_ns),
            link: r.link.summary(now_ns),
            decode_errors: r.decode_errors,
            mission: r.mission.as_ref().map(|m| m.body.kind),
            mission_arrived: r.mission.as_ref().is_some_and(|m| m.body.arrived),
            active_waypoint: r.mission.as_ref().and_then(|m| m.body.active_waypoint),
            mission_waypoints: r.mission.as_ref().map(|m| m.body.waypoints.len()),
            position_std_m: state
                .and_then(|s| s.horizontal_covariance_m2)
                .map(|c| (c[0] + c[2]).max(0.0).sqrt()),
            steering_by: health.and_then(|h| h.steering_by),
            mission_aborted: r.mission.as_ref().and_then(|m| m.body.aborted.clone()),
            bulk_backoff: r.backoff.level(),
            bulk_backoff_applied: health.and_then(|h| h.bulk_backoff).unwrap_or(0),
            battery: health.and_then(|h| h.battery),
        }
    }

    /// Raw entries newer than `since`, as (vessel, topic suffix, entry).
    pub fn changed_since(&self, since: u64) -> Vec<(VesselId, String, TopicEntry)> {
        let mut out = Vec::new();
        for (id, r) in &self.vessels {
            for (topic, e) in &r.topics {
                if e.version > since {
                    out.push((id.clone(), topic.clone(), e.clone()));
                }
            }
        }
        out.sort_by_key(|(_, _, e)| e.version);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_second_tells_queueing_from_a_clock_offset_and_counts_gaps() {
        const MS: i64 = 1_000_000;
        // The vessel's clock runs 3 s ahead: every latency reads 3 s too low, alike.
        let offset = -3_000 * MS;
        let mut link = LinkStats::default();
        // 20 s at 10 Hz through an idle link: 10 ms.
        for k in 0..200u64 {
            let now = 1_000_000 * MS + k as i64 * 100 * MS;
            link.record(now, "state", k, now - 10 * MS - offset, 100);
        }
        let now = 1_000_000 * MS + 200 * 100 * MS;
        let idle = link.recent(now - 1_050 * MS);
        assert_eq!((idle.received, idle.lost), (10, 0));
        assert!(idle.queueing_ms.abs() < 1e-9, "{idle:?}");
        // Then a second of 400 ms in queues, and two messages missing.
        for k in 0..10u64 {
            let t = now + k as i64 * 100 * MS;
            let seq = 200 + k + u64::from(k >= 5) * 2;
            link.record(t, "state", seq, t - 410 * MS - offset, 100);
        }
        let busy = link.recent(now + 950 * MS - 1_000 * MS);
        assert_eq!((busy.received, busy.lost), (10, 2));
        assert!((busy.queueing_ms - 400.0).abs() < 1e-6, "{busy:?}");
    }
    use shared::codec::{Envelope, encode};
    use shared::messages::{DriveMode, GeodeticPosition, StateSource};

    fn id() -> VesselId {
        VesselId::simulated(0)
    }

    fn state_payload(seq: u64, sent_ns: i64, north_m: f64) -> Vec<u8> {
        let frame = LocalNed::new(Geodetic::from_degrees(1.2855, 103.8565, 0.0));
        let geo = frame.ned_to_geodetic(shared::geodesy::Ned {
            north_m,
            east_m: 0.0,
            down_m: 0.0,
        });
        encode(&Envelope::new(
            seq,
            sent_ns,
            sent_ns,
            VesselState {
                source: StateSource::SimulatedTruth,
                position: geo.into(),
                north_m,
                east_m: 0.0,
                down_m: 0.0,
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: 0.5,
                surge_mps: 1.0,
                sway_mps: 0.0,
                heave_mps: 0.0,
                roll_rate_radps: 0.0,
                pitch_rate_radps: 0.0,
                yaw_rate_radps: 0.0,
                speed_mps: 1.0,
                course_rad: 0.5,
                covariance_diagonal: None,
                horizontal_covariance_m2: None,
                truth: None,
            },
        ))
        .expect("encodes")
    }

    fn health_payload(seq: u64, killed: bool) -> Vec<u8> {
        encode(&Envelope::new(
            seq,
            0,
            0,
            Health {
                mode: DriveMode::Remote,
                armed: !killed,
                killed,
                kill_reason: killed.then_some(KillReason::HeartbeatLost),
                heartbeat_age_s: Some(0.05),
                remote_active: false,
                thrusters: vec![],
                datum: GeodeticPosition {
                    lat_deg: 1.2855,
                    lon_deg: 103.8565,
                    height_m: 0.0,
                },
                simulated: true,
                steering_by: None,
                estimator: None,
                rejected: None,
                bulk_backoff: None,
                battery: None,
            },
        ))
        .expect("encodes")
    }

    fn map_payload(seq: u64, patch: shared::messages::MapPatch) -> Vec<u8> {
        encode(&Envelope::new(
            seq,
            0,
            0,
            shared::messages::MapUpdate {
                resolution_m: 0.25,
                origin: shared::messages::NorthEast {
                    north_m: -100.0,
                    east_m: -100.0,
                },
                rows: 800,
                cols: 800,
                full: false,
                patches: vec![patch],
                hulls: None,
                margin_m: 2.5,
            },
        ))
        .expect("encodes")
    }

    #[test]
    fn map_updates_build_the_vessel_map_and_a_bad_patch_changes_nothing() {
        use shared::messages::MapPatch;
        let mut r = FleetRegistry::new(None);
        let good = MapPatch::encode(10, 20, 2, 2, &[64, 64, -6, 0]).expect("valid");
        assert!(matches!(
            r.on_message(0, &id(), Topic::Map, &map_payload(0, good)),
            Ingest::Stored
        ));
        let map = r.get(&id()).and_then(|v| v.map.clone()).expect("a map");
        assert_eq!(map.cells[10 * 800 + 20..10 * 800 + 22], [64, 64]);
        let outside = MapPatch::encode(799, 799, 2, 2, &[1; 4]).expect("valid");
        let mut corrupt = MapPatch::encode(0, 0, 1, 1, &[5]).expect("valid");
        corrupt.cells = "eJwBAA==".into();
        for (seq, bad) in [(1u64, outside), (2, corrupt)] {
            assert!(matches!(
                r.on_message(seq as i64, &id(), Topic::Map, &map_payload(seq, bad)),
                Ingest::Rejected(DecodeError::InvalidContent { kind: "map", .. })
            ));
        }
        let v = r.get(&id()).expect("known");
        assert_eq!(v.map.as_ref(), Some(&map), "unchanged");
        assert_eq!(v.decode_errors, 2);
        assert!(
            v.last_decode_error
                .as_deref()
                .is_some_and(|e| e.contains("map"))
        );
    }

    #[test]
    fn positions_are_given_in_the_station_frame_from_the_first_datum() {
        let mut r = FleetRegistry::new(None);
        r.on_liveliness(id(), true);
        r.on_message(0, &id(), Topic::Health, &health_payload(0, false));
        r.on_message(1, &id(), Topic::State, &state_payload(0, 0, 42.0));
        let s = r.summary(&id(), 2).expect("known");
        assert!((s.north_m.expect("north") - 42.0).abs() < 1e-3);
        assert!(s.armed && !s.killed && s.alive);
    }

    #[test]
    fn loss_comes_from_sequence_gaps_and_latency_from_the_send_stamp() {
        let mut r = FleetRegistry::new(None);
        let ms = 1_000_000;
        for seq in [0u64, 1, 2, 5, 6, 10] {
            let sent = seq as i64 * 100 * ms;
            r.on_message(
                sent + 3 * ms,
                &id(),
                Topic::State,
                &state_payload(seq, sent, 0.0),
            );
        }
        let s = r.summary(&id(), 1_000 * ms).expect("known").link;
        // 6 received, 2 + 3 missing.
        assert_eq!(s.received_total, 6);
        assert_eq!(s.lost_total, 5);
        assert!((s.loss - 5.0 / 11.0).abs() < 1e-12);
        assert!((s.latency_p50_ms.expect("latency") - 3.0).abs() < 1e-9);
        assert!((s.rate_hz - 6.0 / 5.0).abs() < 1e-12);
        // Out of the window, the rate falls to zero but the totals stay.
        let later = r.summary(&id(), 100_000 * ms).expect("known").link;
        assert_eq!(later.rate_hz, 0.0);
        assert_eq!(later.lost_total, 5);
    }

    #[test]
    fn malformed_messages_are_counted_and_change_nothing_else() {
        let mut r = FleetRegistry::new(None);
        r.on_message(0, &id(), Topic::State, &state_payload(0, 0, 7.0));
        let before = r.get(&id()).expect("known").state.clone();
        for bad in [&b"{"[..], b"null", &health_payload(1, true)] {
            assert!(matches!(
                r.on_message(1, &id(), Topic::State, bad),
                Ingest::Rejected(_)
            ));
        }
        let rec = r.get(&id()).expect("known");
        assert_eq!(rec.state, before);
        assert_eq!(rec.decode_errors, 3);
        assert_eq!(rec.link.summary(1).received_total, 1);
    }

    #[test]
    fn garbage_under_an_unknown_id_creates_no_vessel() {
        let mut r = FleetRegistry::new(None);
        let ghost = VesselId::new("ghost-1").expect("id");
        let v = r.version();
        assert!(matches!(
            r.on_message(0, &ghost, Topic::State, b"{\"schema\":1"),
            Ingest::Rejected(_)
        ));
        assert!(r.get(&ghost).is_none());
        assert!(r.summaries(0).is_empty());
        assert_eq!(r.strays().malformed_from_unknown, 1);
        assert!(r.changed_since(v).is_empty());
        // A valid message does make it known, and later garbage counts against it.
        r.on_message(1, &ghost, Topic::State, &state_payload(0, 0, 1.0));
        r.on_message(2, &ghost, Topic::State, b"null");
        assert_eq!(r.get(&ghost).expect("known").decode_errors, 1);
        assert_eq!(r.strays().malformed_from_unknown, 1);
    }

    #[test]
    fn new_ids_beyond_the_capacity_are_counted_and_dropped() {
        let mut r = FleetRegistry::new(None);
        for i in 0..MAX_VESSELS {
            r.on_liveliness(VesselId::simulated(i), true);
        }
        let extra = VesselId::simulated(MAX_VESSELS);
        assert!(matches!(
            r.on_message(0, &extra, Topic::State, &state_payload(0, 0, 1.0)),
            Ingest::Dropped
        ));
        r.on_liveliness(extra.clone(), true);
        assert!(r.get(&extra).is_none());
        assert_eq!(r.strays().over_capacity, 2);
        // Known vessels still update.
        let first = VesselId::simulated(0);
        assert!(matches!(
            r.on_message(1, &first, Topic::State, &state_payload(0, 0, 1.0)),
            Ingest::Stored
        ));
    }

    #[test]
    fn readers_see_only_what_changed() {
        let mut r = FleetRegistry::new(None);
        r.on_message(0, &id(), Topic::State, &state_payload(0, 0, 1.0));
        let v = r.version();
        assert!(r.changed_since(v).is_empty());
        r.on_message(1, &id(), Topic::State, &state_payload(1, 0, 2.0));
        r.on_message(2, &id(), Topic::Health, &health_payload(0, false));
        let changed = r.changed_since(v);
        assert_eq!(changed.len(), 2);
        assert_eq!(changed[0].1, "state");
        assert_eq!(changed[1].1, "health");
    }
}
