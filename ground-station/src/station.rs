//! The ground station's Zenoh side: it subscribes to `fleet/**` into the registry, follows
//! vessels' liveliness tokens, sends every known vessel its e-stop heartbeat at 10 Hz, and
//! sends commands as queries that the vessel answers with an ack or a refusal.

use std::collections::HashMap;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use anyhow::anyhow;
use shared::bus::{Qos, encoding};
use shared::codec::{Envelope, Sequencer, decode, encode, wall_clock_ns};
use shared::geodesy::Geodetic;
use shared::keys::{self, ParsedKey, VesselId};
use shared::messages::{Command, CommandReply, Heartbeat};
use tokio::sync::watch;
use zenoh::qos::Reliability;
use zenoh::sample::SampleKind;

use crate::recording::{Observation, Recorder, SessionMeta};
use crate::registry::{FleetRegistry, Ingest};
use crate::replay::{PlayClock, ReplayError, ReplayStatus, Timeline};

/// Heartbeat period: 10 Hz (ARCHITECTURE.md).
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// How soon a command that found no route to its vessel is sent again (within the timeout).
const UNROUTED_COMMAND_RETRY: Duration = Duration::from_millis(100);

/// Every heartbeat goes twice: best effort, which Zenoh puts on the session's UDP link where
/// there is one (never held behind a TCP retransmission), and reliable, on its TCP link (never
/// lost). The vessel counts whichever copy arrives first (`vessel::safety::HeartbeatCopies`).
/// On a session with TCP alone both copies share it.
pub const HEARTBEAT_COPIES: [Reliability; 2] = [Reliability::BestEffort, Reliability::Reliable];

/// Half a period after each round, the latest heartbeat each vessel was sent goes again, best
/// effort: a loss burst that takes a heartbeat's two copies, and the TCP retransmission
/// behind them, has to last through the repeat too (docs/reliability.md: at the
/// `802.11g-edge` profile 4 false kills in 600 minutes without it, none with it). The
/// vessel ignores it when a copy already arrived, as it does the second copy.
pub const HEARTBEAT_REPEAT_AFTER: Duration = Duration::from_millis(50);

/// Ground station settings.
#[derive(Debug, Clone)]
pub struct StationConfig {
    /// Name written into heartbeats.
    pub name: String,
    /// Map origin; the first vessel datum when `None`.
    pub origin: Option<Geodetic>,
    /// How long a command waits for the vessel's answer.
    pub command_timeout: Duration,
    /// Where recordings go.
    pub recordings_dir: std::path::PathBuf,
    /// The world the fleet runs, when the station knows it (written into recordings).
    pub world: Option<String>,
}

impl Default for StationConfig {
    fn default() -> Self {
        Self {
            name: "shore".into(),
            origin: None,
            command_timeout: Duration::from_millis(1500),
            recordings_dir: "recordings".into(),
            world: None,
        }
    }
}

/// What became of a command.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandOutcome {
    /// The vessel acked.
    Acked,
    /// The vessel refused, and said why.
    Refused(String),
    /// No answer within the timeout.
    TimedOut,
}

/// The running station.
#[derive(Debug)]
pub struct Station {
    config: StationConfig,
    session: Option<zenoh::Session>,
    registry: Mutex<FleetRegistry>,
    heartbeat_seq: Mutex<Sequencer>,
    /// The latest heartbeat sent to each vessel, for its repeat.
    last_heartbeats: Mutex<HashMap<VesselId, Vec<u8>>>,
    command_seq: Mutex<Sequencer>,
    changes: watch::Sender<u64>,
    recorder: Recorder,
    replay: Option<Replay>,
}

/// A station replaying a recording instead of listening to a fleet.
#[derive(Debug)]
struct Replay {
    file: String,
    clock: Mutex<PlayClock>,
    timeline: Mutex<Timeline>,
    now_ns: AtomicI64,
}

/// How often a replaying station brings its registry up to the replay clock.
pub const REPLAY_STEP: Duration = Duration::from_millis(20);

/// What a replay request asks (each part optional; applied seek, speed, then play/pause).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayRequest {
    /// Run (`true`) or stop (`false`).
    pub play: Option<bool>,
    /// Jump to this recording time, ns since the Unix epoch.
    pub seek_ns: Option<i64>,
    /// Recording seconds per wall second, 0.1 to 20.
    pub speed: Option<f64>,
}

impl Station {
    /// Start on an open session: declare the subscribers and spawn the heartbeat loop.
    pub async fn start(
        session: zenoh::Session,
        config: StationConfig,
    ) -> anyhow::Result<Arc<Self>> {
        let recorder = Recorder::new(
            config.recordings_dir.clone(),
            SessionMeta {
                station: config.name.clone(),
                world: config.world.clone(),
            },
        );
        let station = Arc::new(Self {
            recorder,
            registry: Mutex::new(FleetRegistry::new(config.origin)),
            config,
            session: Some(session.clone()),
            heartbeat_seq: Mutex::new(Sequencer::default()),
            last_heartbeats: Mutex::new(HashMap::new()),
            command_seq: Mutex::new(Sequencer::default()),
            changes: watch::channel(0).0,
            replay: None,
        });

        let s = station.clone();
        session
            .declare_subscriber(keys::ALL)
            .callback(move |sample| {
                let Some(ParsedKey::Telemetry(id, topic)) = keys::parse(sample.key_expr().as_str())
                else {
                    return;
                };
                let payload = sample.payload().to_bytes();
                let now = wall_clock_ns();
                let (ingest, version) = {
                    let mut reg = s.registry();
                    let ingest = reg.on_message(now, &id, topic, &payload);
                    (ingest, reg.version())
                };
                s.changes.send_replace(version);
                // What the registry refused is counted there and not recorded: every recorded
                // message is valid against its channel's schema.
                if matches!(ingest, Ingest::Stored | Ingest::StoredRaw) {
                    s.recorder.observe(now, || Observation::Telemetry {
                        id,
                        topic,
                        payload: payload.into_owned(),
                    });
                }
            })
            .background()
            .await
            .map_err(|e| anyhow!("subscribing to {}: {e}", keys::ALL))?;

        let s = station.clone();
        session
            .liveliness()
            .declare_subscriber(keys::ALL_ALIVE)
            .history(true)
            .callback(move |sample| {
                let Some(ParsedKey::Alive(id)) = keys::parse(sample.key_expr().as_str()) else {
                    return;
                };
                let alive = sample.kind() == SampleKind::Put;
                tracing::info!("{id} {}", if alive { "joined" } else { "left" });
                s.recorder
                    .observe(wall_clock_ns(), || Observation::Liveliness {
                        id: id.clone(),
                        alive,
                    });
                let version = {
                    let mut reg = s.registry();
                    reg.on_liveliness(id, alive);
                    reg.version()
                };
                s.changes.send_replace(version);
            })
            .background()
            .await
            .map_err(|e| anyhow!("subscribing to liveliness: {e}"))?;

        // The e-stop heartbeats keep their own thread: however busy the async runtime is
        // (twenty dashboards catching up on fifty vessels), they leave every 100 ms.
        let weak = Arc::downgrade(&station);
        std::thread::Builder::new()
            .name("heartbeats".into())
            .spawn(move || heartbeat_loop(weak))
            .map_err(|e| anyhow!("starting the heartbeat thread: {e}"))?;
        Ok(station)
    }

    /// A station serving the recording `bytes` (named `file`) instead of a fleet: the
    /// registry follows a replay clock, paused at the recording's start; nothing can be
    /// commanded or recorded.
    pub fn replay(bytes: &[u8], file: String, config: StationConfig) -> anyhow::Result<Arc<Self>> {
        let timeline = Timeline::load(bytes)?;
        let (start, end) = timeline.span();
        let recorder = Recorder::new(config.recordings_dir.clone(), SessionMeta::default());
        let station = Arc::new(Self {
            recorder,
            registry: Mutex::new(FleetRegistry::new(config.origin)),
            config,
            session: None,
            heartbeat_seq: Mutex::new(Sequencer::default()),
            last_heartbeats: Mutex::new(HashMap::new()),
            command_seq: Mutex::new(Sequencer::default()),
            changes: watch::channel(0).0,
            replay: Some(Replay {
                file,
                clock: Mutex::new(PlayClock::new(start, end)),
                timeline: Mutex::new(timeline),
                now_ns: AtomicI64::new(start),
            }),
        });
        station.replay_step();
        let weak = Arc::downgrade(&station);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(REPLAY_STEP);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            loop {
                tick.tick().await;
                let Some(s) = weak.upgrade() else { break };
                s.replay_step();
            }
        });
        Ok(station)
    }

    /// Bring the registry to the replay clock's time.
    fn replay_step(&self) {
        let Some(r) = &self.replay else { return };
        // The clock stays locked through the step: a step that read the time before a seek
        // must not feed after it (it would take the registry back to the old time).
        let clock = lock(&r.clock);
        let t = clock.at(wall_clock_ns());
        let fed = {
            let mut reg = self.registry();
            let fed = lock(&r.timeline).advance(t, &mut reg);
            (fed, reg.version())
        };
        r.now_ns.store(t, Ordering::Relaxed);
        drop(clock);
        if fed.0 > 0 {
            self.changes.send_replace(fed.1);
        }
    }

    /// Whether this station replays a recording.
    pub fn is_replay(&self) -> bool {
        self.replay.is_some()
    }

    /// The replay's state, when replaying.
    pub fn replay_status(&self) -> Option<ReplayStatus> {
        let r = self.replay.as_ref()?;
        let clock = lock(&r.clock);
        let (start_ns, end_ns) = clock.span();
        Some(ReplayStatus {
            file: r.file.clone(),
            start_ns,
            end_ns,
            t_ns: clock.at(wall_clock_ns()),
            speed: clock.speed(),
            playing: clock.playing(),
        })
    }

    /// Apply a replay request: all of it, or (on a refusal) none of it. `None` when live.
    pub fn control_replay(
        &self,
        request: &ReplayRequest,
    ) -> Option<Result<ReplayStatus, ReplayError>> {
        let r = self.replay.as_ref()?;
        let now = wall_clock_ns();
        {
            let mut clock = lock(&r.clock);
            let mut next = clock.clone();
            let applied = (|| {
                if let Some(t) = request.seek_ns {
                    next.seek(t, now)?;
                }
                if let Some(speed) = request.speed {
                    next.set_speed(speed, now)?;
                }
                match request.play {
                    Some(true) => next.play(now),
                    Some(false) => next.pause(now),
                    None => {}
                }
                Ok(())
            })();
            if let Err(e) = applied {
                return Some(Err(e));
            }
            *clock = next;
        }
        self.replay_step();
        self.replay_status().map(Ok)
    }

    /// The station's time: the wall clock, or the replay clock when replaying.
    pub fn now_ns(&self) -> i64 {
        match &self.replay {
            Some(r) => r.now_ns.load(Ordering::Relaxed),
            None => wall_clock_ns(),
        }
    }

    fn session(&self) -> anyhow::Result<&zenoh::Session> {
        self.session.as_ref().ok_or_else(|| {
            anyhow!("this station replays a recording: there is no vessel to command")
        })
    }

    /// The registry, locked. Never held across an await.
    pub fn registry(&self) -> MutexGuard<'_, FleetRegistry> {
        self.registry.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A receiver that changes whenever the registry does.
    pub fn subscribe_changes(&self) -> watch::Receiver<u64> {
        self.changes.subscribe()
    }

    /// The station's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// The session recorder.
    pub fn recorder(&self) -> &Recorder {
        &self.recorder
    }

    /// Send `id` one heartbeat now, from a thread outside the async runtime.
    fn send_heartbeat_blocking(&self, id: &VesselId, kill: bool) -> anyhow::Result<()> {
        use zenoh::Wait;
        let payload = self.heartbeat_payload(id, kill)?;
        for copy in HEARTBEAT_COPIES {
            self.heartbeat_put(id, payload.clone(), copy)?
                .wait()
                .map_err(|e| anyhow!("{e}"))?;
        }
        Ok(())
    }

    /// Send `id` again, best effort, the latest heartbeat it was sent (if any), from a thread
    /// outside the async runtime ([`HEARTBEAT_REPEAT_AFTER`]).
    fn repeat_heartbeat_blocking(&self, id: &VesselId) -> anyhow::Result<()> {
        use zenoh::Wait;
        let Some(payload) = lock(&self.last_heartbeats).get(id).cloned() else {
            return Ok(());
        };
        self.heartbeat_put(id, payload, Reliability::BestEffort)?
            .wait()
            .map_err(|e| anyhow!("{e}"))
    }

    /// Send `id` one heartbeat now.
    pub async fn send_heartbeat(&self, id: &VesselId, kill: bool) -> anyhow::Result<()> {
        let payload = self.heartbeat_payload(id, kill)?;
        for copy in HEARTBEAT_COPIES {
            self.heartbeat_put(id, payload.clone(), copy)?
                .await
                .map_err(|e| anyhow!("{e}"))?;
        }
        Ok(())
    }

    /// The next heartbeat for `id`, encoded and recorded (once, whatever its copies).
    fn heartbeat_payload(&self, id: &VesselId, kill: bool) -> anyhow::Result<Vec<u8>> {
        let seq = self
            .heartbeat_seq
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .next_seq();
        let now = wall_clock_ns();
        let bulk_backoff = self.registry().get(id).map_or(0, |r| r.backoff.level());
        let bytes = encode(&Envelope::new(
            seq,
            now,
            now,
            Heartbeat {
                station: self.config.name.clone(),
                kill,
                bulk_backoff,
            },
        ))?;
        self.recorder.observe(now, || Observation::Heartbeat {
            id: id.clone(),
            payload: bytes.clone(),
        });
        lock(&self.last_heartbeats).insert(id.clone(), bytes.clone());
        Ok(bytes)
    }

    /// One copy of a heartbeat, ready to put with the heartbeat's QoS and `reliability`.
    fn heartbeat_put(
        &self,
        id: &VesselId,
        payload: Vec<u8>,
        reliability: Reliability,
    ) -> anyhow::Result<zenoh::session::SessionPutBuilder<'_, 'static>> {
        let q = Qos::HEARTBEAT;
        Ok(self
            .session()?
            .put(keys::heartbeat(id), payload)
            .encoding(encoding::<Heartbeat>())
            .priority(q.priority)
            .congestion_control(q.congestion)
            .express(q.express)
            .reliability(reliability))
    }

    /// Send `command` to `id` and wait for its answer.
    pub async fn command(&self, id: &VesselId, command: Command) -> anyhow::Result<CommandOutcome> {
        let seq = self
            .command_seq
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .next_seq();
        let key = keys::command(id, command.name());
        let now = wall_clock_ns();
        let name = command.name();
        let bytes = encode(&Envelope::new(seq, now, now, command))?;
        self.recorder.observe(now, || Observation::Command {
            id: id.clone(),
            name,
            payload: bytes.clone(),
        });
        let q = Qos::COMMAND;
        let deadline = std::time::Instant::now() + self.config.command_timeout;
        // A query that no queryable matches ends at once with no reply: the vessel's command
        // queryable is not known here yet (its declaration is still on the way, over a link
        // that lost or delayed it). Such a query reached nothing, so it is safe to send again
        // until the timeout; one that reached the vessel waits for its answer.
        loop {
            let remaining = deadline.saturating_duration_since(std::time::Instant::now());
            if remaining.is_zero() {
                break;
            }
            let replies = self
                .session()?
                .get(key.clone())
                .payload(bytes.clone())
                .encoding(encoding::<Command>())
                .priority(q.priority)
                .congestion_control(q.congestion)
                .express(q.express)
                .timeout(remaining)
                .await
                .map_err(|e| anyhow!("query {key}: {e}"))?;
            let mut answered = false;
            while let Ok(reply) = replies.recv_async().await {
                answered = true;
                let Ok(sample) = reply.result() else { continue };
                let payload = sample.payload().to_bytes();
                match decode::<CommandReply>(&payload) {
                    Ok(env) => {
                        self.recorder
                            .observe(wall_clock_ns(), || Observation::Reply {
                                id: id.clone(),
                                name,
                                payload: payload.to_vec(),
                            });
                        return Ok(match env.body {
                            CommandReply::Ack { .. } => CommandOutcome::Acked,
                            CommandReply::Refused { reason, .. } => CommandOutcome::Refused(reason),
                        });
                    }
                    Err(e) => tracing::warn!("{key}: undecodable reply: {e}"),
                }
            }
            if answered {
                break;
            }
            tokio::time::sleep(UNROUTED_COMMAND_RETRY.min(remaining)).await;
        }
        self.recorder
            .observe(wall_clock_ns(), || Observation::Unanswered {
                id: id.clone(),
                name,
            });
        Ok(CommandOutcome::TimedOut)
    }

    /// Latch the e-stop for `id`: heartbeats carry the kill flag from now on, one goes out at
    /// once, and the vessel is told by command too. `false` if the vessel is unknown.
    pub async fn estop(&self, id: &VesselId) -> anyhow::Result<Option<CommandOutcome>> {
        self.session()?;
        if !self.registry().set_estop(id, true) {
            return Ok(None);
        }
        self.changes.send_replace(self.registry().version());
        self.send_heartbeat(id, true).await?;
        Ok(Some(self.command(id, Command::Estop).await?))
    }

    /// Release the station's e-stop for `id` and ask it to arm. A kill-free heartbeat goes out
    /// first, at a higher priority than the command, so the vessel sees the flag cleared.
    pub async fn arm(&self, id: &VesselId) -> anyhow::Result<Option<CommandOutcome>> {
        self.session()?;
        if !self.registry().set_estop(id, false) {
            return Ok(None);
        }
        self.changes.send_replace(self.registry().version());
        self.send_heartbeat(id, false).await?;
        Ok(Some(self.command(id, Command::Arm).await?))
    }

    /// Close the session.
    pub async fn close(&self) {
        let Some(session) = &self.session else { return };
        if let Err(e) = session.close().await {
            tracing::debug!("closing the station session: {e}");
        }
    }
}

/// Every [`HEARTBEAT_PERIOD`], a heartbeat to every live vessel (with the kill flag where
/// the operator pressed e-stop), and [`HEARTBEAT_REPEAT_AFTER`] later its repeat, until the
/// station is dropped or its session closes.
fn heartbeat_loop(station: std::sync::Weak<Station>) {
    let mut next = std::time::Instant::now();
    loop {
        next += HEARTBEAT_PERIOD;
        let Some(s) = station.upgrade() else { return };
        if s.session.as_ref().is_none_or(|session| session.is_closed()) {
            return;
        }
        let round_start = std::time::Instant::now();
        let targets: Vec<(VesselId, bool)> = {
            let mut reg = s.registry();
            reg.update_backoffs(wall_clock_ns());
            reg.alive_ids()
                .into_iter()
                .map(|id| {
                    let kill = reg.get(&id).is_some_and(|r| r.estop_requested);
                    (id, kill)
                })
                .collect()
        };
        let round = std::time::Instant::now();
        let n = targets.len();
        for (id, kill) in targets {
            if let Err(e) = s.send_heartbeat_blocking(&id, kill) {
                tracing::warn!("heartbeat to {id}: {e}");
            }
        }
        let took = round.elapsed();
        if took > HEARTBEAT_PERIOD / 2 {
            tracing::warn!("heartbeats to {n} vessels took {took:?}");
        }
        drop(s);
        let repeat_at = round_start + HEARTBEAT_REPEAT_AFTER;
        let now = std::time::Instant::now();
        if repeat_at > now {
            std::thread::sleep(repeat_at - now);
        }
        let Some(s) = station.upgrade() else { return };
        if s.session.as_ref().is_none_or(|session| session.is_closed()) {
            return;
        }
        let alive = s.registry().alive_ids();
        for id in alive {
            if let Err(e) = s.repeat_heartbeat_blocking(&id) {
                tracing::warn!("heartbeat repeat to {id}: {e}");
            }
        }
        drop(s);
        // Late (the machine stalled): go on from now rather than sending a burst.
        let now = std::time::Instant::now();
        if next < now {
            next = now;
        }
        std::thread::sleep(next - now);
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
