//! Everything the vessel and the shore must agree on: the Zenoh key space ([`keys`]), the wire
//! messages ([`messages`]), how they are framed on the wire ([`codec`]) and the WGS-84 geodesy
//! that turns GPS fixes into the local NED frame ([`geodesy`]).
//!
//! `docs/protocol.md` is the human-readable contract; this crate is the machine-checked one.

#[cfg(feature = "bus")]
pub mod bus;
pub mod codec;
pub mod geodesy;
pub mod keys;
pub mod map;
pub mod messages;
pub mod mission;
pub mod schema;

pub use codec::{DecodeError, Envelope, SCHEMA_VERSION};
