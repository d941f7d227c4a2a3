//! The e-stop figure of issue 11: heartbeat loss at random phases, many times over, against a
//! real `vessel sim` process. The test plays the shore's e-stop: its own Zenoh session sends
//! each vessel heartbeats at 10 Hz and its arm and drive commands, and listens to the vessels'
//! `health`. Per trial: heartbeats on, arm, drive, wait until the vessel reports thrust, stop
//! the heartbeats at a random moment (phase uniform over the heartbeat period and the vessel's
//! loop), and time the last heartbeat sent to the first `health` that reports the vessel killed
//! for heartbeat loss with every thruster at zero. Then the kill must latch: zero thrust while
//! the heartbeats stay away and after they come back, until the next trial's arm.
//!
//! Every time is taken on this process's clock, so each figure is an upper bound that includes
//! the Zenoh hop of the `health` message back. Goal: max ≤ 0.6 s, no misses, no false kills.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail, ensure};
use fleet_tests::{free_ports, observer_config};
use rand::{Rng, SeedableRng};
use shared::bus::encoding;
use shared::codec::{Envelope, decode, encode, wall_clock_ns};
use shared::keys::{self, ParsedKey, VesselId};
use shared::messages::{Command, CommandReply, Health, Heartbeat, KillReason, ThrusterSetpoint};
use tokio::sync::{mpsc, watch};

const VESSELS: usize = 5;
/// 5 × 40 = 200 trials.
const TRIALS_PER_VESSEL: usize = 40;
const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// A trial that has not seen the kill this long after the last heartbeat is a miss.
const MISS_AFTER: Duration = Duration::from_secs(2);

#[tokio::test(flavor = "multi_thread")]
async fn heartbeat_loss_at_random_phases_kills_within_600_ms_every_time() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let base = free_ports(VESSELS as u16)?;
    let dir = std::env::temp_dir().join(format!("estop-trials-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    // Health at 10 Hz so that "zero thrust while killed" is sampled often; the kill itself
    // is published at once whatever the rate.
    let config = dir.join("vessel.toml");
    std::fs::write(&config, "[rates]\nhealth_hz = 10.0\n")?;
    let endpoints: Vec<String> = (0..VESSELS)
        .map(|i| format!("tcp/127.0.0.1:{}", base + i as u16))
        .collect();
    let vessels = VESSELS.to_string();
    let config_arg = config.to_string_lossy().into_owned();
    let args: Vec<String> = [
        "sim",
        "--vessels",
        &vessels,
        "--seed",
        "11",
        "--vision",
        "off",
        "--config",
        &config_arg,
        "--listen",
        &endpoints[0],
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let _fleet =
        fleet_tests::Child::spawn("vessel sim", env!("CARGO_BIN_EXE_fleet-vessel"), &args, &[])?;

    let session = zenoh::open(observer_config(&endpoints)?)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // Health of every vessel, routed to its trial loop with the moment it arrived.
    let mut routes = Vec::new();
    let mut inboxes = Vec::new();
    for _ in 0..VESSELS {
        let (tx, rx) = mpsc::unbounded_channel::<(Instant, Health)>();
        routes.push(tx);
        inboxes.push(rx);
    }
    let _health = session
        .declare_subscriber("fleet/*/health")
        .callback(move |sample| {
            let at = Instant::now();
            let Some(ParsedKey::Telemetry(id, _)) = keys::parse(sample.key_expr().as_str()) else {
                return;
            };
            let Some(i) = (0..VESSELS).find(|i| id == VesselId::simulated(*i)) else {
                return;
            };
            if let Ok(env) = decode::<Health>(&sample.payload().to_bytes()) {
                let _ = routes[i].send((at, env.body));
            }
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;

    let mut trials = Vec::new();
    for (i, inbox) in inboxes.into_iter().enumerate() {
        let pocket = PocketEstop::start(session.clone(), VesselId::simulated(i));
        trials.push(tokio::spawn(run_trials(pocket, inbox, 1000 + i as u64)));
    }
    let mut delays = Vec::new();
    for t in trials {
        delays.extend(t.await??);
    }
    session.close().await.map_err(|e| anyhow!("{e}"))?;
    let _ = std::fs::remove_dir_all(&dir);

    delays.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let q = |p: f64| delays[((delays.len() - 1) as f64 * p).round() as usize];
    eprintln!(
        "e-stop trials: {} of {} killed, last heartbeat -> zero thrust: min {:.0} ms, median \
         {:.0} ms, p99 {:.0} ms, max {:.0} ms",
        delays.len(),
        VESSELS * TRIALS_PER_VESSEL,
        ms(delays[0]),
        ms(q(0.5)),
        ms(q(0.99)),
        ms(delays[delays.len() - 1]),
    );
    assert_eq!(delays.len(), VESSELS * TRIALS_PER_VESSEL);
    // Never before the 0.5 s timeout (no false kill), never after 0.6 s.
    assert!(delays[0] >= Duration::from_millis(500), "{:?}", delays[0]);
    let max = delays[delays.len() - 1];
    assert!(max <= Duration::from_millis(600), "max {max:?}");
    Ok(())
}

/// The test's e-stop transmitter for one vessel: heartbeats at 10 Hz while switched on, and
/// commands as Zenoh queries, the way the ground station sends them.
struct PocketEstop {
    session: zenoh::Session,
    id: VesselId,
    on: watch::Sender<bool>,
    last_sent: Arc<Mutex<Option<Instant>>>,
    seq: u64,
}

impl PocketEstop {
    fn start(session: zenoh::Session, id: VesselId) -> Self {
        let (on, mut on_rx) = watch::channel(false);
        let last_sent = Arc::new(Mutex::new(None));
        let (s, key, last) = (session.clone(), keys::heartbeat(&id), last_sent.clone());
        tokio::spawn(async move {
            let mut seq = 0u64;
            loop {
                if !*on_rx.borrow_and_update() {
                    if on_rx.changed().await.is_err() {
                        return;
                    }
                    continue;
                }
                seq += 1;
                let now = wall_clock_ns();
                let hb = Heartbeat {
                    station: "pocket-estop".into(),
                    kill: false,
                    bulk_backoff: 0,
                };
                let Ok(bytes) = encode(&Envelope::new(seq, now, now, hb)) else {
                    return;
                };
                *last.lock().unwrap_or_else(|p| p.into_inner()) = Some(Instant::now());
                if s.put(&key, bytes)
                    .encoding(encoding::<Heartbeat>())
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .express(true)
                    .await
                    .is_err()
                {
                    return;
                }
                // Wake early if switched off, so that no heartbeat leaves after `off`.
                let _ = tokio::time::timeout(HEARTBEAT_PERIOD, on_rx.changed()).await;
            }
        });
        Self {
            session,
            id,
            on,
            last_sent,
            seq: 0,
        }
    }

    fn heartbeats(&self, on: bool) {
        let _ = self.on.send(on);
    }

    fn last_sent(&self) -> Option<Instant> {
        *self.last_sent.lock().unwrap_or_else(|p| p.into_inner())
    }

    async fn command(&mut self, command: Command) -> anyhow::Result<CommandReply> {
        self.seq += 1;
        let key = keys::command(&self.id, command.name());
        let now = wall_clock_ns();
        let bytes = encode(&Envelope::new(self.seq, now, now, command))?;
        let replies = self
            .session
            .get(&key)
            .payload(bytes)
            .encoding(encoding::<Command>())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .timeout(Duration::from_secs(2))
            .await
            .map_err(|e| anyhow!("{key}: {e}"))?;
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                return Ok(decode::<CommandReply>(&sample.payload().to_bytes())?.body);
            }
        }
        bail!("{key}: no reply")
    }
}

fn stopped(h: &Health) -> bool {
    !h.armed
        && h.thrusters
            .iter()
            .all(|t| t.force_n == 0.0 && t.propeller_radps == 0.0)
}

/// Every trial for one vessel: the delays from its last heartbeat to the kill.
async fn run_trials(
    mut pocket: PocketEstop,
    mut health: mpsc::UnboundedReceiver<(Instant, Health)>,
    seed: u64,
) -> anyhow::Result<Vec<Duration>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let id = pocket.id.clone();
    let drive = Command::Remote {
        thrusters: vec![
            ThrusterSetpoint {
                force_n: 120.0,
                angle_rad: 0.0,
            };
            2
        ],
    };
    // The vessel is up once it answers a command (refusing to arm without heartbeats).
    let up = Instant::now();
    while pocket.command(Command::Arm).await.is_err() {
        ensure!(
            up.elapsed() < Duration::from_secs(30),
            "{id} never answered"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let mut delays = Vec::new();
    for trial in 0..TRIALS_PER_VESSEL {
        let what = format!("{id} trial {trial}");
        pocket.heartbeats(true);
        tokio::time::sleep(Duration::from_millis(250)).await;
        let mut armed = false;
        for _ in 0..5 {
            match pocket.command(Command::Arm).await? {
                CommandReply::Ack { .. } => {
                    armed = true;
                    break;
                }
                CommandReply::Refused { reason, .. } => {
                    eprintln!("{what}: arm refused ({reason}), retrying");
                    tokio::time::sleep(Duration::from_millis(150)).await;
                }
            }
        }
        ensure!(armed, "{what}: never armed");
        let reply = pocket.command(drive.clone()).await?;
        ensure!(
            matches!(reply, CommandReply::Ack { .. }),
            "{what}: drive {reply:?}"
        );
        // Wait for the vessel to report thrust, and see no kill while heartbeats flow (reports
        // from before the arm, still queued, end at the first armed one).
        let deadline = Instant::now() + Duration::from_secs(3);
        let mut seen_armed = false;
        loop {
            let (_, h) = tokio::time::timeout_at(deadline.into(), health.recv())
                .await
                .with_context(|| format!("{what}: thrust never reported"))?
                .context("health stream ended")?;
            seen_armed |= h.armed;
            if !seen_armed {
                continue;
            }
            ensure!(!h.killed, "{what}: killed while heartbeats flowed: {h:?}");
            if h.armed && h.thrusters.iter().any(|t| t.force_n > 0.0) {
                break;
            }
        }
        // Lose the link at a random moment of the heartbeat cycle.
        let phase = rng.random_range(0.0..HEARTBEAT_PERIOD.as_secs_f64() * 3.0);
        tokio::time::sleep(Duration::from_secs_f64(phase)).await;
        pocket.heartbeats(false);
        let off = Instant::now();
        let killed_at = loop {
            let left = MISS_AFTER.saturating_sub(off.elapsed());
            let Ok(next) = tokio::time::timeout(left, health.recv()).await else {
                bail!("{what}: MISS, still not killed {MISS_AFTER:?} after the heartbeats stopped");
            };
            let (at, h) = next.context("health stream ended")?;
            if h.killed {
                ensure!(
                    h.kill_reason == Some(KillReason::HeartbeatLost),
                    "{what}: killed for {:?}",
                    h.kill_reason
                );
                ensure!(stopped(&h), "{what}: killed but thrust reported: {h:?}");
                break at;
            }
        };
        let last = pocket.last_sent().context("no heartbeat was sent")?;
        let delay = killed_at.saturating_duration_since(last);
        delays.push(delay);

        // Latched: zero thrust with the link still down, and after it returns.
        let quiet_until = Instant::now() + Duration::from_millis(300);
        let back_until = quiet_until + Duration::from_millis(400);
        let mut heartbeats_back = false;
        let mut seen_after_return = 0;
        loop {
            let now = Instant::now();
            if !heartbeats_back && now >= quiet_until {
                pocket.heartbeats(true);
                heartbeats_back = true;
            }
            if now >= back_until {
                break;
            }
            let until = if heartbeats_back {
                back_until
            } else {
                quiet_until
            };
            if let Ok(Some((_, h))) = tokio::time::timeout_at(until.into(), health.recv()).await {
                ensure!(
                    h.killed && stopped(&h),
                    "{what}: the kill did not latch: {h:?}"
                );
                if heartbeats_back {
                    seen_after_return += 1;
                }
            }
        }
        ensure!(
            seen_after_return > 0,
            "{what}: no health while the kill latched"
        );
    }
    pocket.heartbeats(false);
    Ok(delays)
}
