//! One vessel's Zenoh presence: its session, liveliness token, telemetry publishers, the
//! heartbeat subscriber and the command queryable. Inbound traffic is decoded here and handed
//! to the simulation loop through a channel; the loop owns the [`VesselStack`] and answers.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::safety::HeartbeatCopies;
use anyhow::{Context, anyhow};
use shared::bus::{Qos, TypedPublisher, encoding};
use shared::codec::{Envelope, Sequencer, decode, encode, wall_clock_ns};
use shared::keys::{self, ParsedKey, Topic};
use shared::messages::{
    CameraFrame, Command, CommandReply, Detections, Health, Heartbeat, InboundRejects, MapUpdate,
    PlannedPath, VesselState,
};
use shared::mission::MissionStatus;
use tokio::sync::{mpsc, oneshot};

use crate::autonomy::VesselStack;

/// How long the queryable waits for the loop to decide on a command.
const COMMAND_DECISION_TIMEOUT: Duration = Duration::from_secs(2);

/// What arrives from shore.
#[derive(Debug)]
pub enum Inbound {
    /// A heartbeat and when it arrived.
    Heartbeat {
        /// Arrival time on the link clock.
        at: Instant,
        /// The message.
        heartbeat: Heartbeat,
    },
    /// A command waiting for the loop's decision.
    Command {
        /// Arrival time on the link clock.
        at: Instant,
        /// The command's envelope sequence number.
        seq: u64,
        /// The command.
        command: Command,
        /// Where the decision goes.
        reply: oneshot::Sender<CommandReply>,
    },
}

/// A gap between heartbeats this long is logged (the kill comes at 0.5 s).
const HEARTBEAT_GAP_WARNING: Duration = Duration::from_millis(300);

/// Counters of inbound traffic the node could not use.
#[derive(Debug, Default)]
pub struct InboundErrors {
    /// Heartbeats that failed to decode.
    pub bad_heartbeats: AtomicU64,
    /// Commands that failed to decode or did not match their key.
    pub bad_commands: AtomicU64,
}

impl InboundErrors {
    /// The counts, as `health` reports them.
    pub fn rejects(&self) -> InboundRejects {
        InboundRejects {
            heartbeats: self.bad_heartbeats.load(Ordering::Relaxed),
            commands: self.bad_commands.load(Ordering::Relaxed),
        }
    }
}

/// One vessel on the bus.
#[derive(Debug)]
pub struct VesselNode {
    /// The onboard stack.
    pub stack: VesselStack,
    /// Inbound heartbeats and commands.
    pub inbox: mpsc::UnboundedReceiver<Inbound>,
    /// `fleet/{id}/state`.
    pub state: TypedPublisher<VesselState>,
    /// `fleet/{id}/health`.
    pub health: TypedPublisher<Health>,
    /// `fleet/{id}/mission`.
    pub mission: TypedPublisher<MissionStatus>,
    /// `fleet/{id}/path`.
    pub path: TypedPublisher<PlannedPath>,
    /// `fleet/{id}/detections`.
    pub detections: TypedPublisher<Detections>,
    /// `fleet/{id}/map`.
    pub map: TypedPublisher<MapUpdate>,
    /// `fleet/{id}/camera/{n}`, per camera of the rig.
    pub cameras: Vec<TypedPublisher<CameraFrame>>,
    /// `fleet/{id}/acoustic`.
    pub acoustic: TypedPublisher<shared::messages::AcousticFix>,
    /// `fleet/{id}/task`: the simulator's referee (a simulated vessel only publishes it).
    pub task: TypedPublisher<shared::mission::TaskScore>,
    /// `fleet/{id}/world`: the simulated world (a simulated vessel only publishes it).
    pub world: TypedPublisher<shared::messages::WorldView>,
    /// What could not be decoded.
    pub errors: Arc<InboundErrors>,
    session: zenoh::Session,
    _alive: zenoh::liveliness::LivelinessToken,
    _heartbeats: zenoh::pubsub::Subscriber<()>,
    queryable: tokio::task::JoinHandle<()>,
}

impl VesselNode {
    /// Open the vessel's session with `config` and declare everything.
    pub async fn open(stack: VesselStack, config: zenoh::Config) -> anyhow::Result<Self> {
        let id = stack.id().clone();
        let session = shared::bus::open(config).await?;
        let (tx, inbox) = mpsc::unbounded_channel();
        let errors = Arc::new(InboundErrors::default());

        let hb_tx = tx.clone();
        let last_heartbeat = std::sync::Mutex::new((None, HeartbeatCopies::default()));
        let hb_errors = errors.clone();
        let heartbeats = session
            .declare_subscriber(keys::heartbeat(&id))
            .callback(move |sample| {
                let at = Instant::now();
                let env = match decode::<Heartbeat>(&sample.payload().to_bytes()) {
                    Ok(env) => env,
                    Err(e) => {
                        if hb_errors.bad_heartbeats.fetch_add(1, Ordering::Relaxed) == 0 {
                            tracing::warn!(
                                "{}: ignoring undecodable heartbeat: {e}",
                                sample.key_expr()
                            );
                        }
                        return;
                    }
                };
                let mut guard = last_heartbeat.lock().unwrap_or_else(|p| p.into_inner());
                let (last, copies) = &mut *guard;
                if !copies.first_copy(&env.body.station, env.seq, env.stamp_ns) {
                    return;
                }
                if let Some(gap) = last.map(|l: Instant| at.duration_since(l))
                    && gap > HEARTBEAT_GAP_WARNING
                {
                    tracing::warn!("{}: {gap:?} since the last heartbeat", sample.key_expr());
                }
                *last = Some(at);
                drop(guard);
                let _ = hb_tx.send(Inbound::Heartbeat {
                    at,
                    heartbeat: env.body,
                });
            })
            .await
            .map_err(|e| anyhow!("declaring heartbeat subscriber: {e}"))?;

        let queryable = session
            .declare_queryable(keys::all_commands(&id))
            .await
            .map_err(|e| anyhow!("declaring command queryable: {e}"))?;
        let q_errors = errors.clone();
        let queryable = tokio::spawn(serve_commands(queryable, tx, q_errors));

        let state =
            TypedPublisher::declare(&session, keys::telemetry(&id, Topic::State), Qos::TELEMETRY)
                .await?;
        let health =
            TypedPublisher::declare(&session, keys::telemetry(&id, Topic::Health), Qos::HEALTH)
                .await?;
        let mission = TypedPublisher::declare(
            &session,
            keys::telemetry(&id, Topic::Mission),
            Qos::TELEMETRY,
        )
        .await?;
        let path =
            TypedPublisher::declare(&session, keys::telemetry(&id, Topic::Path), Qos::TELEMETRY)
                .await?;
        let detections = TypedPublisher::declare(
            &session,
            keys::telemetry(&id, Topic::Detections),
            Qos::TELEMETRY,
        )
        .await?;
        let map =
            TypedPublisher::declare(&session, keys::telemetry(&id, Topic::Map), Qos::BULK).await?;
        let acoustic = TypedPublisher::declare(
            &session,
            keys::telemetry(&id, Topic::Acoustic),
            Qos::TELEMETRY,
        )
        .await?;
        let task =
            TypedPublisher::declare(&session, keys::telemetry(&id, Topic::Task), Qos::TELEMETRY)
                .await?;
        let world = TypedPublisher::declare(
            &session,
            keys::telemetry(&id, Topic::World),
            Qos::BACKGROUND,
        )
        .await?;
        let mut cameras = Vec::new();
        for n in 0..stack.settings().get().cameras.len() {
            let n = u8::try_from(n).context("camera index")?;
            cameras.push(
                TypedPublisher::declare(
                    &session,
                    keys::telemetry(&id, Topic::Camera(n)),
                    Qos::BACKGROUND,
                )
                .await?,
            );
        }
        let alive = session
            .liveliness()
            .declare_token(keys::alive(&id))
            .await
            .map_err(|e| anyhow!("declaring liveliness token: {e}"))
            .context(id.to_string())?;

        Ok(Self {
            stack,
            inbox,
            state,
            health,
            mission,
            path,
            detections,
            map,
            acoustic,
            task,
            world,
            cameras,
            errors,
            session,
            _alive: alive,
            _heartbeats: heartbeats,
            queryable,
        })
    }

    /// Close the session: the liveliness token goes, and the shore sees the vessel leave.
    pub async fn close(self) {
        self.queryable.abort();
        if let Err(e) = self.session.close().await {
            tracing::debug!("closing session of {}: {e}", self.stack.id());
        }
    }
}

async fn serve_commands(
    queryable: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    tx: mpsc::UnboundedSender<Inbound>,
    errors: Arc<InboundErrors>,
) {
    let mut seq = Sequencer::default();
    while let Ok(query) = queryable.recv_async().await {
        let at = Instant::now();
        let reply = match parse_command(&query) {
            Ok((command_seq, command)) => {
                let (reply_tx, reply_rx) = oneshot::channel();
                let sent = tx.send(Inbound::Command {
                    at,
                    seq: command_seq,
                    command,
                    reply: reply_tx,
                });
                if sent.is_err() {
                    break;
                }
                match tokio::time::timeout(COMMAND_DECISION_TIMEOUT, reply_rx).await {
                    Ok(Ok(reply)) => reply,
                    _ => CommandReply::Refused {
                        command_seq,
                        reason: "the vessel did not decide in time".into(),
                    },
                }
            }
            Err(reason) => {
                errors.bad_commands.fetch_add(1, Ordering::Relaxed);
                CommandReply::Refused {
                    command_seq: 0,
                    reason,
                }
            }
        };
        let envelope = Envelope::new(seq.next_seq(), wall_clock_ns(), wall_clock_ns(), reply);
        match encode(&envelope) {
            Ok(bytes) => {
                let sent = query
                    .reply(query.key_expr().clone(), bytes)
                    .encoding(encoding::<CommandReply>())
                    .await;
                if let Err(e) = sent {
                    tracing::debug!("replying to {}: {e}", query.key_expr());
                }
            }
            Err(e) => tracing::error!("encoding a command reply: {e}"),
        }
    }
}

/// Decode a command query, checking that the payload's command matches its key.
fn parse_command(query: &zenoh::query::Query) -> Result<(u64, Command), String> {
    let key = query.key_expr().as_str();
    let Some(ParsedKey::Command(_, name)) = keys::parse(key) else {
        return Err(format!("{key} is not a command key"));
    };
    let payload = query
        .payload()
        .ok_or_else(|| format!("{key}: a command needs a payload"))?
        .to_bytes();
    let env = decode::<Command>(&payload).map_err(|e| e.to_string())?;
    if env.body.name() != name {
        return Err(format!(
            "payload is a {} command but the key says {}",
            env.body.name().as_str(),
            name.as_str()
        ));
    }
    Ok((env.seq, env.body))
}

/// The endpoint for the `index`-th vessel of a fleet: a fixed port moves up by `index`, so
/// `tcp/127.0.0.1:7450` gives vessel 0 port 7450, vessel 1 port 7451, ...; port 0 stays 0.
pub fn endpoint_for_vessel(endpoint: &str, index: usize) -> anyhow::Result<String> {
    let (locator, params) = match endpoint.split_once('#') {
        Some((l, p)) => (l, Some(p)),
        None => (endpoint, None),
    };
    let (host, port) = locator
        .rsplit_once(':')
        .ok_or_else(|| anyhow!("endpoint {endpoint:?} has no port"))?;
    let port: u16 = port
        .parse()
        .with_context(|| format!("endpoint {endpoint:?}: bad port"))?;
    let port = if port == 0 {
        0
    } else {
        u16::try_from(usize::from(port) + index)
            .map_err(|_| anyhow!("endpoint {endpoint:?}: port overflow"))?
    };
    Ok(match params {
        Some(p) => format!("{host}:{port}#{p}"),
        None => format!("{host}:{port}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_move_up_per_vessel() {
        assert_eq!(
            endpoint_for_vessel("tcp/127.0.0.1:7450", 2).expect("ok"),
            "tcp/127.0.0.1:7452"
        );
        assert_eq!(
            endpoint_for_vessel("tcp/127.0.0.1:0", 5).expect("ok"),
            "tcp/127.0.0.1:0"
        );
        assert_eq!(
            endpoint_for_vessel("tcp/[::1]:7000#iface=lo", 1).expect("ok"),
            "tcp/[::1]:7001#iface=lo"
        );
        assert!(endpoint_for_vessel("tcp/127.0.0.1", 0).is_err());
        assert!(endpoint_for_vessel("tcp/127.0.0.1:65535", 1).is_err());
    }
}
