//! A link emulator for tests and rehearsals: a TCP relay between a vessel's and the shore's
//! Zenoh endpoints that gives the traffic the bandwidth, latency, jitter, loss bursts and
//! outages of a radio link to shore (profiles in `config/links/`).
//!
//! TCP never loses bytes, so a lost segment shows up as what TCP makes of it: that segment
//! arrives one retransmission timeout late, and everything behind it waits (head-of-line
//! blocking); losses within one timeout are recovered together, as SACK does. Outages stop
//! the link both ways; what was sent meanwhile waits (up to the queue) and arrives when the
//! link returns, or the sender's Zenoh lease expires first.
//!
//! [`LinkModel`] is the pure part: segment sizes and times in, delivery times out.
//! [`LinkEmulator`] is the relay.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use serde::Deserialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, watch};

/// The segment size the relay reads and schedules in (a TCP MSS on Ethernet-sized frames).
pub const SEGMENT_BYTES: usize = 1460;

/// A link's character, each direction alike.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkProfile {
    /// Its name.
    pub name: String,
    /// Throughput each way, kbit/s.
    pub bandwidth_kbit_s: f64,
    /// One-way latency, ms.
    pub latency_ms: f64,
    /// Mean extra latency, ms (exponential, so delivery order is kept by TCP's ordering).
    pub jitter_ms: f64,
    /// Gilbert-Elliott: the chance a segment in the good state starts a loss burst.
    pub burst_start: f64,
    /// The chance a segment in a burst ends it.
    pub burst_end: f64,
    /// The share of segments lost within a burst.
    pub loss_in_burst: f64,
    /// What a lost segment costs before its retransmission arrives, ms.
    pub retransmit_ms: f64,
    /// Mean time between random outages, s (0: none).
    pub outage_every_s: f64,
    /// Length of each random outage, s.
    pub outage_s: f64,
    /// Bytes the link buffers each way before the sender is held back, kB.
    pub queue_kbytes: f64,
}

/// Why a profile is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// Not TOML of a profile.
    #[error("not a link profile: {0}")]
    Parse(String),
    /// A value out of range.
    #[error("link profile {name}: {what}")]
    Invalid {
        /// The profile.
        name: String,
        /// What is wrong.
        what: String,
    },
    /// No built-in profile of that name and no such file.
    #[error("no link profile {0:?}: use 802.11g-good, 802.11g-edge or a TOML file")]
    Unknown(String),
}

/// The built-in profiles (`config/links/`).
pub const BUILT_IN: [(&str, &str); 2] = [
    (
        "802.11g-good",
        include_str!("../../config/links/802.11g-good.toml"),
    ),
    (
        "802.11g-edge",
        include_str!("../../config/links/802.11g-edge.toml"),
    ),
];

impl LinkProfile {
    /// Parse and check a profile.
    pub fn from_toml(text: &str) -> Result<Self, ProfileError> {
        let p: Self = toml::from_str(text).map_err(|e| ProfileError::Parse(e.to_string()))?;
        p.check()?;
        Ok(p)
    }

    /// A built-in profile by name, or a TOML file by path.
    pub fn named(name_or_path: &str) -> Result<Self, ProfileError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::from_toml(text);
        }
        match std::fs::read_to_string(name_or_path) {
            Ok(text) => Self::from_toml(&text),
            Err(_) => Err(ProfileError::Unknown(name_or_path.to_owned())),
        }
    }

    fn check(&self) -> Result<(), ProfileError> {
        let bad = |what: &str| ProfileError::Invalid {
            name: self.name.clone(),
            what: what.to_owned(),
        };
        let finite_non_negative = [
            self.latency_ms,
            self.jitter_ms,
            self.retransmit_ms,
            self.outage_every_s,
            self.outage_s,
        ]
        .iter()
        .all(|x| x.is_finite() && *x >= 0.0);
        if !finite_non_negative {
            return Err(bad("times must be finite and not negative"));
        }
        if !(self.bandwidth_kbit_s.is_finite() && self.bandwidth_kbit_s >= 1.0) {
            return Err(bad("bandwidth_kbit_s must be at least 1"));
        }
        let probabilities = [self.burst_start, self.burst_end, self.loss_in_burst];
        if !probabilities.iter().all(|p| (0.0..=1.0).contains(p)) {
            return Err(bad(
                "burst_start, burst_end and loss_in_burst are probabilities",
            ));
        }
        if self.burst_start > 0.0 && self.burst_end == 0.0 {
            return Err(bad("a burst that never ends (burst_end = 0) is an outage"));
        }
        if !(self.queue_kbytes.is_finite() && self.queue_kbytes >= 2.0) {
            return Err(bad("queue_kbytes must hold at least one segment"));
        }
        Ok(())
    }
}

/// One direction of the link: when each segment handed to it comes out of the far end.
#[derive(Debug, Clone)]
pub struct LinkModel {
    profile: LinkProfile,
    rng: rand_chacha::ChaCha8Rng,
    wire_free_s: f64,
    last_delivery_s: f64,
    in_burst: bool,
    recovering_until_s: f64,
    outage: Option<(f64, f64)>,
    next_outage_s: f64,
}

impl LinkModel {
    /// A direction of `profile`, its randomness from `seed`.
    pub fn new(profile: LinkProfile, seed: u64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let next_outage_s = next_outage(&profile, &mut rng, 0.0);
        Self {
            profile,
            rng,
            wire_free_s: 0.0,
            last_delivery_s: 0.0,
            in_burst: false,
            recovering_until_s: f64::NEG_INFINITY,
            outage: None,
            next_outage_s,
        }
    }

    /// The profile.
    pub fn profile(&self) -> &LinkProfile {
        &self.profile
    }

    /// Cut the link from `from_s` for `for_s` seconds (`f64::INFINITY`: until [`restore`]).
    ///
    /// [`restore`]: Self::restore
    pub fn cut(&mut self, from_s: f64, for_s: f64) {
        self.outage = Some((from_s, from_s + for_s));
    }

    /// End a cut at `now_s`. What was handed over during an open-ended cut (delivered "never"
    /// by [`deliver_at`](Self::deliver_at)) goes now.
    pub fn restore(&mut self, now_s: f64) {
        if let Some((from, until)) = self.outage
            && until > now_s
        {
            self.outage = Some((from, now_s.max(from)));
        }
        for t in [
            &mut self.wire_free_s,
            &mut self.last_delivery_s,
            &mut self.recovering_until_s,
        ] {
            if *t == f64::INFINITY {
                *t = now_s;
            }
        }
    }

    /// Whether the link is cut at `t_s`.
    pub fn is_cut(&self, t_s: f64) -> bool {
        self.outage.is_some_and(|(a, b)| (a..b).contains(&t_s))
    }

    /// When the link, cut at `t_s`, returns (`t_s` itself if not cut).
    fn up_at(&mut self, t_s: f64) -> f64 {
        // Random outages start on their schedule.
        while self.profile.outage_every_s > 0.0 && t_s >= self.next_outage_s {
            let start = self.next_outage_s;
            let end = start + self.profile.outage_s;
            if self.outage.is_none_or(|(_, until)| until < start) {
                self.outage = Some((start, end));
            }
            self.next_outage_s = next_outage(&self.profile, &mut self.rng, end);
        }
        match self.outage {
            Some((a, b)) if (a..b).contains(&t_s) => b,
            _ => t_s,
        }
    }

    /// A segment of `bytes` handed to the link at `now_s`: when its last byte arrives
    /// (`f64::INFINITY` while the link is cut until further notice). Times never run
    /// backwards (TCP delivers in order).
    pub fn deliver_at(&mut self, now_s: f64, bytes: usize) -> f64 {
        // The profile's numbers, copied out so the state below can change while they are read.
        let p = LinkNumbers::of(&self.profile);
        let serialise_s = bytes as f64 * 8.0 / (p.bandwidth_kbit_s * 1000.0);
        let start = self.up_at(now_s.max(self.wire_free_s));
        let sent = start + serialise_s;
        self.wire_free_s = sent;
        let jitter_s = if p.jitter_ms > 0.0 {
            let u: f64 = self.rng.random();
            -(1.0 - u).ln() * p.jitter_ms / 1000.0
        } else {
            0.0
        };
        let mut arrive = sent + p.latency_ms / 1000.0 + jitter_s;
        // Gilbert-Elliott: the state moves per segment; a loss in it costs a retransmission
        // timeout, shared by every loss within the same timeout.
        let switch = if self.in_burst {
            p.burst_end
        } else {
            p.burst_start
        };
        if switch > 0.0 && self.rng.random::<f64>() < switch {
            self.in_burst = !self.in_burst;
        }
        let lost = self.in_burst && self.rng.random::<f64>() < p.loss_in_burst;
        if lost {
            if sent >= self.recovering_until_s {
                self.recovering_until_s = sent + p.retransmit_ms / 1000.0;
            }
            arrive = arrive.max(self.recovering_until_s + p.latency_ms / 1000.0);
        }
        // A retransmission after an outage goes out when the link is back.
        arrive = self.up_at(arrive).max(arrive);
        let arrive = arrive.max(self.last_delivery_s);
        self.last_delivery_s = arrive;
        arrive
    }
}

/// The figures of a profile [`LinkModel::deliver_at`] reads per segment (a copy, without the
/// name).
#[derive(Debug, Clone, Copy)]
struct LinkNumbers {
    bandwidth_kbit_s: f64,
    latency_ms: f64,
    jitter_ms: f64,
    burst_start: f64,
    burst_end: f64,
    loss_in_burst: f64,
    retransmit_ms: f64,
}

impl LinkNumbers {
    fn of(p: &LinkProfile) -> Self {
        Self {
            bandwidth_kbit_s: p.bandwidth_kbit_s,
            latency_ms: p.latency_ms,
            jitter_ms: p.jitter_ms,
            burst_start: p.burst_start,
            burst_end: p.burst_end,
            loss_in_burst: p.loss_in_burst,
            retransmit_ms: p.retransmit_ms,
        }
    }
}

fn next_outage(p: &LinkProfile, rng: &mut rand_chacha::ChaCha8Rng, after_s: f64) -> f64 {
    if p.outage_every_s <= 0.0 {
        return f64::INFINITY;
    }
    let u: f64 = rng.random();
    after_s - (1.0 - u).ln() * p.outage_every_s
}

/// Bytes carried each way, for tests and the operator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Client to server (towards `upstream`).
    pub up_bytes: u64,
    /// Server to client.
    pub down_bytes: u64,
    /// Connections accepted.
    pub connections: u64,
}

#[derive(Debug)]
struct Shared {
    up: Mutex<LinkModel>,
    down: Mutex<LinkModel>,
    counters: Mutex<LinkCounters>,
    epoch: tokio::time::Instant,
    cut: watch::Sender<bool>,
}

impl Shared {
    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }
}

/// A running relay: connections to its `local_addr` are relayed to the upstream address
/// through the link model, each direction with its own [`LinkModel`] shared by all
/// connections (they share the radio).
#[derive(Debug)]
pub struct LinkEmulator {
    local_addr: SocketAddr,
    shared: Arc<Shared>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for LinkEmulator {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl LinkEmulator {
    /// Listen on `listen` (a loopback address; port 0 for any) and relay to `upstream`.
    pub async fn start(
        listen: SocketAddr,
        upstream: SocketAddr,
        profile: LinkProfile,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let listener = tokio::net::TcpListener::bind(listen).await?;
        let local_addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            up: Mutex::new(LinkModel::new(profile.clone(), seed)),
            down: Mutex::new(LinkModel::new(profile, seed ^ 0x5eed)),
            counters: Mutex::new(LinkCounters::default()),
            epoch: tokio::time::Instant::now(),
            cut: watch::channel(false).0,
        });
        let s = shared.clone();
        let task = tokio::spawn(async move {
            loop {
                let Ok((client, _)) = listener.accept().await else {
                    continue;
                };
                let s = s.clone();
                tokio::spawn(async move {
                    if let Err(e) = relay(client, upstream, s).await {
                        tracing::debug!("link emulator connection: {e}");
                    }
                });
            }
        });
        Ok(Self {
            local_addr,
            shared,
            task,
        })
    }

    /// Where to connect.
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Cut the link both ways (`true`) until restored (`false`).
    pub fn set_cut(&self, cut: bool) {
        let now = self.shared.now_s();
        for m in [&self.shared.up, &self.shared.down] {
            let mut m = lock(m);
            if cut {
                m.cut(now, f64::INFINITY);
            } else {
                m.restore(now);
            }
        }
        self.shared.cut.send_replace(cut);
    }

    /// Bytes carried so far.
    pub fn counters(&self) -> LinkCounters {
        *lock(&self.shared.counters)
    }
}

async fn relay(
    client: tokio::net::TcpStream,
    upstream: SocketAddr,
    shared: Arc<Shared>,
) -> anyhow::Result<()> {
    client.set_nodelay(true)?;
    let server = tokio::net::TcpStream::connect(upstream).await?;
    server.set_nodelay(true)?;
    lock(&shared.counters).connections += 1;
    let (cr, cw) = client.into_split();
    let (sr, sw) = server.into_split();
    let up = tokio::spawn(pump(cr, sw, shared.clone(), true));
    let down = tokio::spawn(pump(sr, cw, shared, false));
    // Either side closing ends the connection, as a real link would.
    tokio::select! {
        r = up => r??,
        r = down => r??,
    }
    Ok(())
}

/// One direction: read segments, schedule them through the model, write each at its time.
async fn pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    shared: Arc<Shared>,
    upward: bool,
) -> anyhow::Result<()> {
    let queue_segments = {
        let m = lock(if upward { &shared.up } else { &shared.down });
        ((m.profile().queue_kbytes * 1000.0) as usize / SEGMENT_BYTES).max(1)
    };
    // The bounded queue is the link's buffer: when it is full the reader stops reading and
    // TCP holds the sender back.
    let (tx, mut rx) = mpsc::channel::<(f64, Vec<u8>)>(queue_segments);
    let writer_shared = shared.clone();
    let writer = tokio::spawn(async move {
        let mut cut = writer_shared.cut.subscribe();
        while let Some((at_s, bytes)) = rx.recv().await {
            // An infinite time is a segment sent during a cut: it goes when the link returns.
            let wait = at_s - writer_shared.now_s();
            if wait > 0.0 && wait.is_finite() {
                tokio::time::sleep(Duration::from_secs_f64(wait)).await;
            }
            // A cut holds what is in flight until the link returns.
            while *cut.borrow() {
                if cut.changed().await.is_err() {
                    return anyhow::Ok(());
                }
            }
            to.write_all(&bytes).await?;
            let mut c = lock(&writer_shared.counters);
            if upward {
                c.up_bytes += bytes.len() as u64;
            } else {
                c.down_bytes += bytes.len() as u64;
            }
        }
        anyhow::Ok(())
    });
    let mut buf = vec![0u8; SEGMENT_BYTES];
    loop {
        let n = from.read(&mut buf).await?;
        if n == 0 {
            break;
        }
        let at = {
            let now = shared.now_s();
            lock(if upward { &shared.up } else { &shared.down }).deliver_at(now, n)
        };
        if tx.send((at, buf[..n].to_vec())).await.is_err() {
            break;
        }
    }
    drop(tx);
    writer.await??;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(name: &str) -> LinkProfile {
        LinkProfile::named(name).expect("built in")
    }

    #[test]
    fn the_built_in_profiles_load_and_bad_ones_are_refused() {
        assert_eq!(profile("802.11g-good").bandwidth_kbit_s, 20_000.0);
        assert_eq!(profile("802.11g-edge").bandwidth_kbit_s, 1_000.0);
        assert!(matches!(
            LinkProfile::named("carrier-pigeon"),
            Err(ProfileError::Unknown(_))
        ));
        let good = BUILT_IN[0].1;
        for (from, to) in [
            ("bandwidth_kbit_s = 20000", "bandwidth_kbit_s = 0"),
            ("latency_ms = 3.0", "latency_ms = -1.0"),
            ("loss_in_burst = 0.3", "loss_in_burst = 1.5"),
            ("burst_end = 0.5", "burst_end = 0.0"),
            ("queue_kbytes = 256", "queue_kbytes = 1"),
            ("latency_ms = 3.0", "latency_ms = nan"),
            ("name = \"802.11g-good\"", "name = \"x\"\nspeed = 3"),
        ] {
            let text = good.replace(from, to);
            assert_ne!(text, good, "{from}");
            assert!(LinkProfile::from_toml(&text).is_err(), "{to} accepted");
        }
    }

    #[test]
    fn a_saturating_sender_gets_the_bandwidth_and_each_segment_the_latency() {
        let mut p = profile("802.11g-edge");
        p.jitter_ms = 0.0;
        p.burst_start = 0.0;
        let mut m = LinkModel::new(p, 1);
        // One segment on an idle link: serialisation plus latency.
        let t = m.deliver_at(10.0, SEGMENT_BYTES);
        let serialise = SEGMENT_BYTES as f64 * 8.0 / 1e6;
        assert!((t - (10.0 + serialise + 0.025)).abs() < 1e-12, "{t}");
        // 1000 segments handed over at once leave at 1 Mbit/s.
        let mut last = 0.0;
        for _ in 0..1000 {
            last = m.deliver_at(20.0, SEGMENT_BYTES);
        }
        let rate = 1000.0 * SEGMENT_BYTES as f64 * 8.0 / (last - 0.025 - 20.0);
        assert!((rate - 1e6).abs() < 1e3, "{rate} bit/s");
    }

    #[test]
    fn deliveries_keep_their_order_and_losses_stall_by_one_timeout() {
        let p = profile("802.11g-edge");
        let mut m = LinkModel::new(p.clone(), 7);
        let mut prev = 0.0;
        let mut worst_gap: f64 = 0.0;
        // 20 kB/s offered (a vessel's telemetry), one 200-byte message every 10 ms, 10 min.
        for k in 0..60_000 {
            let now = k as f64 * 0.01;
            let t = m.deliver_at(now, 200);
            assert!(t >= prev, "out of order at {k}");
            assert!(t >= now + p.latency_ms / 1000.0, "early at {k}");
            worst_gap = worst_gap.max(t - now);
            prev = t;
        }
        // The worst delay is one retransmission timeout plus latency and jitter, never an
        // accumulation of losses: below the vessels' 0.5 s heartbeat timeout.
        assert!(
            worst_gap > p.retransmit_ms / 1000.0,
            "losses happened: {worst_gap}"
        );
        assert!(worst_gap < 0.45, "worst delay {worst_gap} s");
    }

    #[test]
    fn a_cut_holds_everything_until_the_link_returns() {
        let mut p = profile("802.11g-good");
        p.burst_start = 0.0;
        p.jitter_ms = 0.0;
        let mut m = LinkModel::new(p, 3);
        m.cut(5.0, f64::INFINITY);
        assert!(m.is_cut(6.0));
        m.restore(8.0);
        assert!(!m.is_cut(8.0));
        let during = m.deliver_at(6.0, 100);
        assert!(during >= 8.0, "sent during the cut, arrived at {during}");
        let after = m.deliver_at(9.0, 100);
        assert!(
            (after - (9.0 + 100.0 * 8.0 / 2e7 + 0.003)).abs() < 1e-9,
            "{after}"
        );
        // Random outages on a schedule.
        let mut p = profile("802.11g-good");
        p.outage_every_s = 10.0;
        p.outage_s = 2.0;
        let mut m = LinkModel::new(p, 4);
        let late = (0..10_000)
            .map(|k| {
                let now = k as f64 * 0.01;
                m.deliver_at(now, 100) - now
            })
            .filter(|d| *d > 1.0)
            .count();
        assert!(late > 100, "{late} messages held by outages in 100 s");
    }
}
