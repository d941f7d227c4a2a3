//! A link emulator for tests and rehearsals: a TCP and UDP relay between a vessel's and the
//! shore's Zenoh endpoints that gives the traffic the bandwidth, latency, jitter, loss bursts
//! and outages of a radio link to shore (profiles in `config/links/`).
//!
//! TCP never loses bytes, so a lost segment shows up as what TCP makes of it: that segment
//! arrives one retransmission timeout late, and everything behind it waits (head-of-line
//! blocking); losses within one timeout are recovered together, as SACK does, and a lost
//! retransmission doubles the timeout. A UDP datagram is simply lost, or arrives after its
//! latency, waiting for nothing. Outages stop the link both ways; TCP bytes sent meanwhile
//! wait (up to the queue) and arrive when the link returns, or the sender's Zenoh lease
//! expires first; datagrams are lost.
//!
//! [`LinkModel`] is the pure part: segment sizes and times in, delivery times out.
//! [`LinkEmulator`] is the relay.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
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
    last_datagram_s: f64,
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
            last_datagram_s: 0.0,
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

    /// Throttle (or free) the link to `kbit_s` from now on (at least 1).
    pub fn set_bandwidth(&mut self, kbit_s: f64) {
        self.profile.bandwidth_kbit_s = kbit_s.max(1.0);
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
        let jitter_s = self.jitter_s(&p);
        let mut arrive = sent + p.latency_ms / 1000.0 + jitter_s;
        // A loss costs a retransmission timeout, shared by every loss within the same timeout;
        // a lost retransmission doubles the timeout (RFC 6298 back-off), so a link that loses
        // often can stall for 0.2 + 0.4 + ... s.
        if self.segment_lost(&p) && sent >= self.recovering_until_s {
            let mut timeout_s = p.retransmit_ms / 1000.0;
            let mut until = sent + timeout_s;
            for _ in 0..MAX_BACKOFFS {
                if !self.segment_lost(&p) {
                    break;
                }
                timeout_s *= 2.0;
                until += timeout_s;
            }
            self.recovering_until_s = until;
        }
        if sent < self.recovering_until_s {
            arrive = arrive.max(self.recovering_until_s + p.latency_ms / 1000.0);
        }
        // A retransmission after an outage goes out when the link is back.
        arrive = self.up_at(arrive).max(arrive);
        let arrive = arrive.max(self.last_delivery_s);
        self.last_delivery_s = arrive;
        arrive
    }

    /// A datagram of `bytes` (UDP) handed to the link at `now_s`: when it arrives, or `None`
    /// if it is lost (to the loss process, or to a cut). It shares the wire and the losses
    /// with the stream but waits for no retransmission. Datagrams keep their order, as a
    /// radio link's one transmit queue keeps it: jitter (contention, MAC retries) delays what
    /// is behind a datagram too, it does not let a later one overtake it.
    pub fn datagram_at(&mut self, now_s: f64, bytes: usize) -> Option<f64> {
        let p = LinkNumbers::of(&self.profile);
        let serialise_s = bytes as f64 * 8.0 / (p.bandwidth_kbit_s * 1000.0);
        if self.up_at(now_s) > now_s {
            return None;
        }
        let start = now_s.max(self.wire_free_s);
        if self.wire_free_s.is_infinite() || self.up_at(start) > start {
            return None;
        }
        let sent = start + serialise_s;
        self.wire_free_s = sent;
        let jitter_s = self.jitter_s(&p);
        if self.segment_lost(&p) {
            return None;
        }
        let arrive = (sent + p.latency_ms / 1000.0 + jitter_s).max(self.last_datagram_s);
        self.last_datagram_s = arrive;
        Some(arrive)
    }

    fn jitter_s(&mut self, p: &LinkNumbers) -> f64 {
        if p.jitter_ms > 0.0 {
            let u: f64 = self.rng.random();
            -(1.0 - u).ln() * p.jitter_ms / 1000.0
        } else {
            0.0
        }
    }

    /// Gilbert-Elliott: the state moves per segment, and a segment in a burst is lost with
    /// the burst's share.
    fn segment_lost(&mut self, p: &LinkNumbers) -> bool {
        let switch = if self.in_burst {
            p.burst_end
        } else {
            p.burst_start
        };
        if switch > 0.0 && self.rng.random::<f64>() < switch {
            self.in_burst = !self.in_burst;
        }
        self.in_burst && self.rng.random::<f64>() < p.loss_in_burst
    }
}

/// Retransmissions of one segment lost in a row before the model stops doubling (Linux gives
/// up on a connection after 15; by then Zenoh's lease has long closed the session).
const MAX_BACKOFFS: usize = 8;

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

/// Traffic carried each way, for tests and the operator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// TCP bytes client to server (towards `upstream`).
    pub up_bytes: u64,
    /// TCP bytes server to client.
    pub down_bytes: u64,
    /// TCP connections accepted.
    pub connections: u64,
    /// UDP datagrams delivered client to server.
    pub up_datagrams: u64,
    /// UDP datagrams delivered server to client.
    pub down_datagrams: u64,
    /// UDP datagrams lost (either way).
    pub lost_datagrams: u64,
    /// Bytes of the UDP datagrams delivered client to server.
    pub up_datagram_bytes: u64,
    /// Bytes of the UDP datagrams delivered server to client.
    pub down_datagram_bytes: u64,
}

#[derive(Debug)]
struct Shared {
    up: Mutex<LinkModel>,
    down: Mutex<LinkModel>,
    counters: Mutex<LinkCounters>,
    epoch: tokio::time::Instant,
    /// The link is cut both ways.
    cut: watch::Sender<bool>,
    /// TCP is held (as a lost retransmission holds it) while datagrams pass.
    stall: watch::Sender<bool>,
}

impl Shared {
    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn model(&self, upward: bool) -> std::sync::MutexGuard<'_, LinkModel> {
        lock(if upward { &self.up } else { &self.down })
    }
}

/// A running relay: TCP connections and UDP datagrams to its `local_addr` are relayed to the
/// upstream address (TCP to TCP, UDP to UDP on the same port) through the link model, each
/// direction with its own [`LinkModel`] shared by all traffic (it shares the radio).
#[derive(Debug)]
pub struct LinkEmulator {
    local_addr: SocketAddr,
    shared: Arc<Shared>,
    tasks: [tokio::task::JoinHandle<()>; 2],
}

impl Drop for LinkEmulator {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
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
        let datagrams = tokio::net::UdpSocket::bind(local_addr)
            .await
            .with_context(|| format!("binding UDP on {local_addr} beside TCP"))?;
        let shared = Arc::new(Shared {
            up: Mutex::new(LinkModel::new(profile.clone(), seed)),
            down: Mutex::new(LinkModel::new(profile, seed ^ 0x5eed)),
            counters: Mutex::new(LinkCounters::default()),
            epoch: tokio::time::Instant::now(),
            cut: watch::channel(false).0,
            stall: watch::channel(false).0,
        });
        let udp = tokio::spawn(relay_datagrams(
            Arc::new(datagrams),
            upstream,
            shared.clone(),
        ));
        let s = shared.clone();
        let tcp = tokio::spawn(async move {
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
            tasks: [tcp, udp],
        })
    }

    /// Where to connect, over TCP and UDP.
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

    /// Throttle the link both ways to `kbit_s` (at least 1) from now on, as a radio at the
    /// edge of its range does; the profile's other figures stay.
    pub fn set_bandwidth(&self, kbit_s: f64) {
        for m in [&self.shared.up, &self.shared.down] {
            lock(m).set_bandwidth(kbit_s);
        }
    }

    /// Hold every TCP byte (`true`) until released (`false`) while datagrams still pass:
    /// what a lost retransmission does to a TCP stream, on demand.
    pub fn set_stream_stall(&self, stall: bool) {
        self.shared.stall.send_replace(stall);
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
        let m = shared.model(upward);
        ((m.profile().queue_kbytes * 1000.0) as usize / SEGMENT_BYTES).max(1)
    };
    // The bounded queue is the link's buffer: when it is full the reader stops reading and
    // TCP holds the sender back.
    let (tx, mut rx) = mpsc::channel::<(f64, Vec<u8>)>(queue_segments);
    let writer_shared = shared.clone();
    let writer = tokio::spawn(async move {
        let mut cut = writer_shared.cut.subscribe();
        let mut stall = writer_shared.stall.subscribe();
        while let Some((at_s, bytes)) = rx.recv().await {
            // An infinite time is a segment sent during a cut: it goes when the link returns.
            let wait = at_s - writer_shared.now_s();
            if wait > 0.0 && wait.is_finite() {
                tokio::time::sleep(Duration::from_secs_f64(wait)).await;
            }
            // A cut or a stall holds what is in flight until it ends.
            loop {
                let held = *cut.borrow_and_update() || *stall.borrow_and_update();
                if !held {
                    break;
                }
                let ended = tokio::select! {
                    r = cut.changed() => r,
                    r = stall.changed() => r,
                };
                if ended.is_err() {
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
            shared.model(upward).deliver_at(now, n)
        };
        if tx.send((at, buf[..n].to_vec())).await.is_err() {
            break;
        }
    }
    drop(tx);
    writer.await??;
    Ok(())
}

/// The UDP side. Each client address gets a socket of its own towards `upstream` (so the
/// server sees one peer per client, as it would without the emulator); replies go back from
/// the listening socket. Every datagram goes through the model: lost, or delivered at its
/// time, in order, by the client's delivery task for that direction.
async fn relay_datagrams(
    socket: Arc<tokio::net::UdpSocket>,
    upstream: SocketAddr,
    shared: Arc<Shared>,
) {
    let mut clients: std::collections::HashMap<SocketAddr, Delivery> =
        std::collections::HashMap::new();
    // The per-client return paths end with the relay.
    let mut returns = tokio::task::JoinSet::new();
    let mut buf = vec![0u8; 65_536];
    loop {
        let Ok((n, from)) = socket.recv_from(&mut buf).await else {
            continue;
        };
        let upward = match clients.get(&from) {
            Some(d) => d.clone(),
            None => {
                let Ok(s) = bind_towards(socket.local_addr(), upstream).await else {
                    tracing::debug!("link emulator: no UDP socket towards {upstream}");
                    continue;
                };
                let s = Arc::new(s);
                returns.spawn(return_datagrams(
                    s.clone(),
                    socket.clone(),
                    from,
                    shared.clone(),
                ));
                let d = spawn_delivery(shared.clone(), true, move |bytes| {
                    let s = s.clone();
                    async move { s.send(&bytes).await }
                });
                clients.insert(from, d.clone());
                d
            }
        };
        send_datagram(&shared, true, buf[..n].to_vec(), &upward);
    }
}

async fn bind_towards(
    local: std::io::Result<SocketAddr>,
    upstream: SocketAddr,
) -> std::io::Result<tokio::net::UdpSocket> {
    let mut addr = local?;
    addr.set_port(0);
    let s = tokio::net::UdpSocket::bind(addr).await?;
    s.connect(upstream).await?;
    Ok(s)
}

/// Server to client: what `towards` hears from upstream, back to `client` from `socket`.
async fn return_datagrams(
    towards: Arc<tokio::net::UdpSocket>,
    socket: Arc<tokio::net::UdpSocket>,
    client: SocketAddr,
    shared: Arc<Shared>,
) {
    let downward = spawn_delivery(shared.clone(), false, move |bytes| {
        let socket = socket.clone();
        async move { socket.send_to(&bytes, client).await }
    });
    let mut buf = vec![0u8; 65_536];
    while let Ok(n) = towards.recv(&mut buf).await {
        send_datagram(&shared, false, buf[..n].to_vec(), &downward);
    }
}

/// Datagrams of one client one way, with the time each is due: the delivery task sends them
/// in the order handed over (their due times never decrease) and ends when this is dropped.
type Delivery = mpsc::UnboundedSender<(f64, Vec<u8>)>;

/// Start the delivery task of one client's datagrams `upward` (or down) through `send`.
fn spawn_delivery<F, Fut>(shared: Arc<Shared>, upward: bool, send: F) -> Delivery
where
    F: Fn(Vec<u8>) -> Fut + Send + 'static,
    Fut: Future<Output = std::io::Result<usize>> + Send,
{
    let (tx, mut rx) = mpsc::unbounded_channel::<(f64, Vec<u8>)>();
    tokio::spawn(async move {
        while let Some((at, bytes)) = rx.recv().await {
            let wait = at - shared.now_s();
            if wait > 0.0 {
                tokio::time::sleep(Duration::from_secs_f64(wait)).await;
            }
            let n = bytes.len() as u64;
            let delivered = !*shared.cut.borrow() && send(bytes).await.is_ok();
            let mut c = lock(&shared.counters);
            match (delivered, upward) {
                (false, _) => c.lost_datagrams += 1,
                (true, true) => {
                    c.up_datagrams += 1;
                    c.up_datagram_bytes += n;
                }
                (true, false) => {
                    c.down_datagrams += 1;
                    c.down_datagram_bytes += n;
                }
            }
        }
    });
    tx
}

/// Put `bytes` through the model one way and, unless lost, hand it to `delivery` with its
/// time (the delivery loses it too if the link is cut when it is due).
fn send_datagram(shared: &Arc<Shared>, upward: bool, bytes: Vec<u8>, delivery: &Delivery) {
    let now = shared.now_s();
    let at = shared.model(upward).datagram_at(now, bytes.len());
    let Some(at) = at else {
        lock(&shared.counters).lost_datagrams += 1;
        return;
    };
    if delivery.send((at, bytes)).is_err() {
        lock(&shared.counters).lost_datagrams += 1;
    }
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
    fn deliveries_keep_their_order_and_a_lost_retransmission_doubles_the_stall() {
        let p = profile("802.11g-edge");
        let rto = p.retransmit_ms / 1000.0;
        let mut m = LinkModel::new(p.clone(), 7);
        let mut prev = 0.0;
        let mut delays = Vec::new();
        // 20 kB/s offered (a vessel's telemetry), one 200-byte message every 10 ms, 10 min.
        for k in 0..60_000 {
            let now = k as f64 * 0.01;
            let t = m.deliver_at(now, 200);
            assert!(t >= prev, "out of order at {k}");
            assert!(t >= now + p.latency_ms / 1000.0, "early at {k}");
            delays.push(t - now);
            prev = t;
        }
        // Losses stall by one timeout; a lost retransmission by one more of twice the length,
        // and so on: at the edge profile's bursts (half the segments lost) both happen.
        let worst = delays.iter().copied().fold(0.0, f64::max);
        let one = delays.iter().filter(|d| **d > rto).count();
        let two = delays.iter().filter(|d| **d > 3.0 * rto).count();
        assert!(
            one > 0 && two > 0,
            "{one} stalls, {two} after a lost retransmission"
        );
        assert!(two < one, "{two} of {one}");
        let bound: f64 = (0..=MAX_BACKOFFS).map(|i| rto * 2f64.powi(i as i32)).sum();
        assert!(worst < bound + 0.5, "worst delay {worst} s");
    }

    #[test]
    fn datagrams_are_lost_alone_and_wait_for_nothing() {
        let mut p = profile("802.11g-edge");
        // 5% of segments lost independently.
        p.burst_start = 1.0;
        p.burst_end = 0.0;
        p.loss_in_burst = 0.05;
        let mut m = LinkModel::new(p.clone(), 11);
        let n = 100_000;
        let mut lost = 0;
        let mut worst: f64 = 0.0;
        let mut last = 0.0;
        for k in 0..n {
            let now = k as f64 * 0.01;
            match m.datagram_at(now, 180) {
                None => lost += 1,
                Some(t) => {
                    assert!(t >= now + p.latency_ms / 1000.0, "early at {k}");
                    // Jitter of 15 ms on datagrams 10 ms apart: none overtakes another.
                    assert!(t >= last, "datagram {k} overtook the one before");
                    last = t;
                    worst = worst.max(t - now);
                }
            }
        }
        let share = lost as f64 / n as f64;
        assert!((share - 0.05).abs() < 0.005, "lost {share}");
        // Latency and jitter only: no timeout, no queue behind a loss.
        assert!(worst < 0.025 + 15.0 * 0.015, "worst delay {worst}");
        // The same link as a stream stalls on the same losses.
        let mut m = LinkModel::new(p.clone(), 11);
        let stream_worst = (0..n)
            .map(|k| {
                let now = k as f64 * 0.01;
                m.deliver_at(now, 180) - now
            })
            .fold(0.0, f64::max);
        assert!(stream_worst > p.retransmit_ms / 1000.0, "{stream_worst}");
        // A cut loses datagrams.
        m.cut(2000.0, 1.0);
        assert_eq!(m.datagram_at(2000.5, 180), None);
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
