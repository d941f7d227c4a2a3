//! Guidance of paper §2.8: from the occupancy grid to the reference the controller tracks.
//!
//! - [`clusters`] (§2.8.1): occupied cells closer than the vessel's largest dimension grouped,
//!   each group replaced by its convex hull and inflated into a cost grid (Figure 17);
//! - [`planner`] (§2.8.2): D* Lite on that cost grid with transitions to non-immediate
//!   neighbours, the paper's approximation of Field D*, replanned incrementally as the map
//!   changes and the vessel moves;
//! - [`queue`]: D* Lite's priority queue, one entry per vertex;
//! - [`route`]: the planner on board, kept in step with the obstacle map, in metres;
//! - [`trajectory`]: the planned path turned into q_d, q̇_d, q̈_d for the tracking law (§2.4).

pub mod clusters;
pub mod planner;
pub mod queue;
pub mod route;
pub mod trajectory;
