//! Obstacle mapping of paper §2.7: [`grid`] is the log-odds occupancy grid updated from each
//! camera's detections (§2.7.1, eq. 43-46).

pub mod grid;
