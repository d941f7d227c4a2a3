//! Zenoh plumbing shared by the vessel and the ground station: one set of connection flags,
//! a config that stays on loopback unless told otherwise, and typed publishers that stamp and
//! sequence every message.

use std::path::PathBuf;

use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority, Reliability};

use crate::codec::{Envelope, Message, Sequencer, encode, encoding_schema, wall_clock_ns};

/// The Zenoh connection flags of both binaries.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh mode: `peer` (default), `client` or `router`.
    #[arg(long = "zenoh-mode", global = true, value_name = "MODE")]
    pub mode: Option<String>,
    /// Endpoint to listen on, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[arg(long = "listen", global = true, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint to connect to, e.g. `tcp/192.168.1.10:7447` (repeatable).
    #[arg(long = "connect", global = true, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file; the flags above override it.
    #[arg(long = "zenoh-config", global = true, value_name = "FILE")]
    pub config_file: Option<PathBuf>,
}

/// A Zenoh configuration problem, with the offending value.
#[derive(Debug, thiserror::Error)]
#[error("zenoh config: {what}: {detail}")]
pub struct ConfigError {
    /// What was being set.
    pub what: String,
    /// What Zenoh said.
    pub detail: String,
}

fn set(config: &mut zenoh::Config, key: &str, json5: &str) -> Result<(), ConfigError> {
    config.insert_json5(key, json5).map_err(|e| ConfigError {
        what: format!("{key} = {json5}"),
        detail: e.to_string(),
    })
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

impl ZenohArgs {
    /// Flags that listen on `listen` and connect to `connect`.
    pub fn loopback(listen: Vec<String>, connect: Vec<String>) -> Self {
        Self {
            mode: None,
            listen,
            connect,
            config_file: None,
        }
    }

    /// Build the session config: the file if given, else the embedded default (peer mode,
    /// multicast scouting off, so nothing leaves the machine unless an endpoint says so); then
    /// the flags. `default_listen` applies when neither the file nor the flags name a listener.
    pub fn config(&self, default_listen: &[String]) -> Result<zenoh::Config, ConfigError> {
        let mut config = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| ConfigError {
                what: format!("reading {}", path.display()),
                detail: e.to_string(),
            })?,
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "mode", "\"peer\"")?;
                set(&mut c, "scouting/multicast/enabled", "false")?;
                // Two links per peer: the reliable one (TCP) and a datagram one (UDP) for
                // best-effort traffic such as heartbeats, where both sides have one.
                set(&mut c, "transport/unicast/max_links", "2")?;
                if !default_listen.is_empty() && self.listen.is_empty() {
                    set(&mut c, "listen/endpoints", &json_list(default_listen))?;
                }
                c
            }
        };
        if let Some(mode) = &self.mode {
            set(
                &mut config,
                "mode",
                &serde_json::to_string(mode).unwrap_or_default(),
            )?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        }
        Ok(config)
    }
}

/// Open a session, with Zenoh's error turned into one that says what failed.
pub async fn open(config: zenoh::Config) -> Result<zenoh::Session, ConfigError> {
    zenoh::open(config).await.map_err(|e| ConfigError {
        what: "opening the session".into(),
        detail: e.to_string(),
    })
}

/// The QoS of a key, as the table in `docs/protocol.md` gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Zenoh priority.
    pub priority: Priority,
    /// Drop or block when congested.
    pub congestion: CongestionControl,
    /// Send at once instead of batching.
    pub express: bool,
    /// `Reliable` rides the session's reliable (TCP) link; `BestEffort` its datagram (UDP)
    /// link when it has one, out of the way of a stalled TCP stream, else the reliable link.
    pub reliability: Reliability,
}

impl Qos {
    /// Telemetry: `Data`, dropped when congested.
    pub const TELEMETRY: Qos = Qos {
        priority: Priority::Data,
        congestion: CongestionControl::Drop,
        express: false,
        reliability: Reliability::Reliable,
    };
    /// Bulk telemetry (maps): `DataLow`, dropped.
    pub const BULK: Qos = Qos {
        priority: Priority::DataLow,
        congestion: CongestionControl::Drop,
        express: false,
        reliability: Reliability::Reliable,
    };
    /// Camera thumbnails: `Background`, dropped.
    pub const BACKGROUND: Qos = Qos {
        priority: Priority::Background,
        congestion: CongestionControl::Drop,
        express: false,
        reliability: Reliability::Reliable,
    };
    /// Health: `Data`, but blocking, so that a kill is never dropped on the way to shore.
    pub const HEALTH: Qos = Qos {
        priority: Priority::Data,
        congestion: CongestionControl::Block,
        express: true,
        reliability: Reliability::Reliable,
    };
    /// Heartbeats: `RealTime`, express, best effort: a heartbeat a TCP retransmission would
    /// deliver late is worth less than the next one 100 ms later, so they take the datagram
    /// link where there is one (see `docs/reliability.md`).
    pub const HEARTBEAT: Qos = Qos {
        priority: Priority::RealTime,
        congestion: CongestionControl::Drop,
        express: true,
        reliability: Reliability::BestEffort,
    };
    /// Commands and their replies: `InteractiveHigh`, blocking.
    pub const COMMAND: Qos = Qos {
        priority: Priority::InteractiveHigh,
        congestion: CongestionControl::Block,
        express: true,
        reliability: Reliability::Reliable,
    };
}

/// The Zenoh encoding of messages of kind `T`: JSON with the kind and schema version.
pub fn encoding<T: Message>() -> Encoding {
    Encoding::APPLICATION_JSON.with_schema(encoding_schema::<T>())
}

/// A publisher of one message kind on one key, which stamps and sequences what it sends.
#[derive(Debug)]
pub struct TypedPublisher<T> {
    publisher: zenoh::pubsub::Publisher<'static>,
    seq: Sequencer,
    bytes_sent: u64,
    _kind: std::marker::PhantomData<fn(T)>,
}

/// Why a message was not published.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The message could not be encoded (a NaN, say); nothing was sent.
    #[error(transparent)]
    Encode(#[from] crate::codec::EncodeError),
    /// Zenoh refused.
    #[error("zenoh put on {key}: {detail}")]
    Zenoh {
        /// The key.
        key: String,
        /// What Zenoh said.
        detail: String,
    },
}

impl<T: Message> TypedPublisher<T> {
    /// Declare a publisher on `key` with `qos`.
    pub async fn declare(
        session: &zenoh::Session,
        key: String,
        qos: Qos,
    ) -> Result<Self, PublishError> {
        let publisher = session
            .declare_publisher(key.clone())
            .priority(qos.priority)
            .congestion_control(qos.congestion)
            .express(qos.express)
            .reliability(qos.reliability)
            .encoding(encoding::<T>())
            .await
            .map_err(|e| PublishError::Zenoh {
                key,
                detail: e.to_string(),
            })?;
        Ok(Self {
            publisher,
            seq: Sequencer::default(),
            bytes_sent: 0,
            _kind: std::marker::PhantomData,
        })
    }

    /// Publish `body`, stamped `stamp_ns` on the sender's clock. Returns the bytes sent.
    pub async fn put(&mut self, stamp_ns: i64, body: T) -> Result<usize, PublishError> {
        let envelope = Envelope::new(self.seq.next_seq(), stamp_ns, wall_clock_ns(), body);
        let bytes = encode(&envelope)?;
        let n = bytes.len();
        self.publisher
            .put(bytes)
            .await
            .map_err(|e| PublishError::Zenoh {
                key: self.publisher.key_expr().to_string(),
                detail: e.to_string(),
            })?;
        self.bytes_sent += n as u64;
        Ok(n)
    }

    /// Total payload bytes sent so far.
    pub fn bytes_sent(&self) -> u64 {
        self.bytes_sent
    }
}
