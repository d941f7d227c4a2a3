//! The shore side of the fleet: the Zenoh bus and e-stop heartbeats ([`station`]), the fleet
//! registry ([`registry`]), the web dashboard and API ([`web`]), and session recording to MCAP
//! ([`recording`]).

pub mod bench;
pub mod cli;
pub mod congestion;
pub mod link;
pub mod recording;
pub mod registry;
pub mod replay;
pub mod station;
pub mod web;
