//! The shore side of the fleet: the Zenoh bus and e-stop heartbeats ([`station`]), the fleet
//! registry ([`registry`]), and the web dashboard and API ([`web`]).

pub mod cli;
pub mod registry;
pub mod station;
pub mod web;
