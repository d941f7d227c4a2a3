//! State estimation, paper §2.6: a generic unscented Kalman filter ([`ukf`]), the vessel's
//! process and measurement models ([`models`]) and the navigation filter that fuses the IMU,
//! magnetometer, GPS and landmark bearings ([`navigator`]).

pub mod models;
pub mod navigator;
pub mod sequence;
pub mod ukf;
