//! End-to-end scenarios, one binary (see the modules).

mod dashboard;
mod estop;
