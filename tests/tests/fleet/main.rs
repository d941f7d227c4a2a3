//! End-to-end scenarios, one binary (see the modules).
//!
//! The scenarios run one at a time: each starts a fleet, a station and perhaps a browser, and
//! the e-stop timing check should not share two cores with another scenario's start-up.

mod dashboard;
mod estop;
mod referee;
mod robotx;

/// Held for the whole of each scenario.
pub static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
