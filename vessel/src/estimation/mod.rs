//! State estimation, paper §2.6: a generic unscented Kalman filter ([`ukf`]) and the vessel's
//! process and measurement models ([`models`]).

pub mod models;
pub mod ukf;
