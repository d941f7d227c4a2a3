//! The planner on board: keeps the D* Lite search of [`super::planner`] in step with the
//! obstacle map, and answers in metres.
//!
//! On each map revision the clusters and the cost grid are rebuilt from the occupancy grid
//! ([`super::clusters`]) and only the cells whose cost changed are handed to D* Lite; a new
//! goal starts a new search, a moved vessel only moves its start. A cell path is turned into
//! few waypoints by pulling the string: from each kept point the path is followed as far as
//! the straight line to the next cell stays clear of blocked cells and costs no more than the
//! cells it replaces plus [`PULL_TOLERANCE`] and the worth of a stop ([`STOP_EQUIVALENT_M`]),
//! since the trajectory generator stops and turns at every waypoint.
//! A start inside the inflated margin of an obstacle (the vessel pushed too close) is moved to
//! the nearest cell outside it; a goal inside one is refused (the vessel would have to touch
//! the obstacle to get there), and the mission holds with that reason.

use serde::{Deserialize, Serialize};
use shared::messages::NorthEast;

use super::clusters::{Cluster, ClusterConfig, clusters, cost_grid};
use super::planner::{BLOCKED, COST_SCALE, Cell, CostGrid, DStarLite, MAX_RADIUS, PlanError};
use crate::mapping::grid::OccupancyGrid;

/// Planner settings (the `[planner]` table of the vessel config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Longest transition, cells (1 = 8-connected; the paper's Field D* approximation
    /// grows better with it, and slower).
    pub transition_radius: usize,
    /// How often the plan is checked against the map while a mission runs, s.
    pub replan_period_s: f64,
    /// Clustering and inflation.
    pub obstacles: ClusterConfig,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            transition_radius: 3,
            replan_period_s: 1.0,
            obstacles: ClusterConfig::default(),
        }
    }
}

impl PlannerConfig {
    /// Refuses settings that make no sense, with the reason.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=MAX_RADIUS).contains(&self.transition_radius) {
            return Err(format!(
                "planner.transition_radius {} must be in 1..={MAX_RADIUS}",
                self.transition_radius
            ));
        }
        if !(self.replan_period_s.is_finite() && self.replan_period_s > 0.0) {
            return Err(format!(
                "planner.replan_period_s {} must be positive",
                self.replan_period_s
            ));
        }
        self.obstacles.check()
    }
}

/// Why no route was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    /// The start or the goal is off the map.
    #[error("({0:.1}, {1:.1}) is off the obstacle map")]
    OffMap(f64, f64),
    /// The obstacles leave no way.
    #[error("no way through the mapped obstacles")]
    NoWay,
    /// The goal itself lies within the margin of a mapped obstacle: going there would mean
    /// touching it, so there is no route.
    #[error("({0:.1}, {1:.1}) lies within the safety margin of a mapped obstacle")]
    GoalBlocked(f64, f64),
    /// The planner refused its input.
    #[error(transparent)]
    Plan(#[from] PlanError),
}

/// The planner's state between calls.
#[derive(Debug, Clone)]
pub struct RoutePlanner {
    config: PlannerConfig,
    clusters: Vec<Cluster>,
    costs: Option<CostGrid>,
    map_revision: Option<u64>,
    search: Option<DStarLite>,
}

impl RoutePlanner {
    /// A planner with no map yet.
    pub fn new(config: PlannerConfig) -> Result<Self, String> {
        config.check()?;
        Ok(Self {
            config,
            clusters: Vec::new(),
            costs: None,
            map_revision: None,
            search: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The obstacle clusters of the last map seen.
    pub fn clusters(&self) -> &[Cluster] {
        &self.clusters
    }

    /// The map revision the clusters are of, once a map was seen.
    pub fn map_revision(&self) -> Option<u64> {
        self.map_revision
    }

    /// The cost grid of the last map seen.
    pub fn cost_grid(&self) -> Option<&CostGrid> {
        self.costs.as_ref()
    }

    /// Brings the clusters and costs up to date with `grid` at `revision` (nothing to do if
    /// the revision is the one seen last), and hands the changed cells to the search.
    pub fn update_map(&mut self, grid: &OccupancyGrid, revision: u64) -> Result<(), RouteError> {
        if self.map_revision == Some(revision) && self.costs.is_some() {
            return Ok(());
        }
        let config = &self.config.obstacles;
        self.clusters = clusters(grid, config);
        let costs = cost_grid(grid, &self.clusters, config);
        if let (Some(old), Some(search)) = (&self.costs, &mut self.search)
            && let Some(changes) = old.changes_to(&costs)
        {
            search.set_costs(&changes)?;
        } else {
            self.search = None;
        }
        self.costs = Some(costs);
        self.map_revision = Some(revision);
        Ok(())
    }

    /// Whether the straight run from `a` to `b` crosses no blocked cell, leaving aside any
    /// blocked cells `a` itself is in (a vessel pushed into a margin may leave it). Off the
    /// map counts as clear: the map knows nothing there.
    pub fn is_clear(&self, grid: &OccupancyGrid, a: NorthEast, b: NorthEast) -> bool {
        let Some(costs) = &self.costs else {
            return true;
        };
        let mut leaving = true;
        samples(grid, a, b).all(|cell| {
            let blocked = cell.is_some_and(|c| costs.get(c) == BLOCKED);
            leaving &= blocked;
            leaving || !blocked
        })
    }

    /// The way from `from` to `to` around the mapped obstacles: the points to pass, the last
    /// being `to` itself (just `[to]` when the straight run is the best).
    pub fn route(
        &mut self,
        grid: &OccupancyGrid,
        from: NorthEast,
        to: NorthEast,
    ) -> Result<Vec<NorthEast>, RouteError> {
        let costs = self.costs.as_ref().ok_or(RouteError::NoWay)?;
        let cell = |p: NorthEast| {
            grid.cell_of(p.north_m, p.east_m)
                .ok_or(RouteError::OffMap(p.north_m, p.east_m))
        };
        let start = nearest_open(costs, cell(from)?).ok_or(RouteError::NoWay)?;
        let goal = cell(to)?;
        if costs.get(goal) == BLOCKED {
            return Err(RouteError::GoalBlocked(to.north_m, to.east_m));
        }
        let search = match &mut self.search {
            Some(s) if s.goal() == goal => {
                if s.start() != start {
                    s.move_start(start)?;
                }
                s
            }
            _ => self.search.insert(DStarLite::new(
                costs.clone(),
                self.config.transition_radius,
                start,
                goal,
            )?),
        };
        search.plan();
        let path = search.path().ok_or(RouteError::NoWay)?;
        let mut points: Vec<NorthEast> = path
            .cells
            .iter()
            .map(|&c| {
                let g = grid.centre(c);
                NorthEast {
                    north_m: g.x,
                    east_m: g.y,
                }
            })
            .collect();
        points[0] = from;
        if let Some(last) = points.last_mut() {
            *last = to;
        }
        Ok(pull_string(grid, search.grid(), &points))
    }
}

/// A straight run may cost this much more than the cells it replaces (as a fraction) ...
pub const PULL_TOLERANCE: f64 = 0.1;
/// ... plus what a stop is worth in open-water metres: the trajectory generator stops and
/// turns at every waypoint, which costs about as long as sailing this far.
pub const STOP_EQUIVALENT_M: f64 = 8.0;

/// The cells a straight run from `a` to `b` passes, sampled every quarter cell (`None` off
/// the map).
fn samples(
    grid: &OccupancyGrid,
    a: NorthEast,
    b: NorthEast,
) -> impl Iterator<Item = Option<Cell>> + '_ {
    let (da, db) = (b.north_m - a.north_m, b.east_m - a.east_m);
    let steps = ((da.hypot(db) / (grid.config().resolution_m / 4.0)).ceil() as usize).max(1);
    (0..=steps).map(move |k| {
        let t = k as f64 / steps as f64;
        grid.cell_of(a.north_m + t * da, a.east_m + t * db)
    })
}

/// The cost of the straight run from `a` to `b` in planner units, `None` if it crosses a
/// blocked cell or leaves the map.
fn run_cost(grid: &OccupancyGrid, costs: &CostGrid, a: NorthEast, b: NorthEast) -> Option<f64> {
    let length_cells =
        (b.north_m - a.north_m).hypot(b.east_m - a.east_m) / grid.config().resolution_m;
    let cells: Vec<Option<Cell>> = samples(grid, a, b).collect();
    let per = length_cells * COST_SCALE as f64 / (cells.len() - 1).max(1) as f64;
    let mut sum = 0.0;
    for (k, c) in cells.iter().enumerate() {
        let cost = costs.get((*c)?);
        if cost == BLOCKED {
            return None;
        }
        // Trapezoid: the end samples count half.
        let w = if k == 0 || k + 1 == cells.len() {
            0.5
        } else {
            1.0
        };
        sum += w * per * f64::from(cost);
    }
    Some(sum)
}

/// Fewer points along `points`: each kept point joined to the farthest later point whose
/// straight run is clear and within 1% of the cost of the points it skips. The first point
/// is dropped (it is where the vessel is); the last is kept.
fn pull_string(grid: &OccupancyGrid, costs: &CostGrid, points: &[NorthEast]) -> Vec<NorthEast> {
    let stop_cost = STOP_EQUIVALENT_M / grid.config().resolution_m * COST_SCALE as f64;
    let mut out = Vec::new();
    let mut anchor = 0;
    while anchor + 1 < points.len() {
        let mut along = 0.0;
        let mut best = anchor + 1;
        for next in anchor + 1..points.len() {
            // The cell path itself may graze a margin at a cell corner that the sampling
            // sees as blocked: the string is not pulled past such a step.
            let Some(step) = run_cost(grid, costs, points[next - 1], points[next]) else {
                break;
            };
            along += step;
            match run_cost(grid, costs, points[anchor], points[next]) {
                Some(direct) if direct <= along * (1.0 + PULL_TOLERANCE) + stop_cost => {
                    best = next;
                }
                _ => {}
            }
        }
        out.push(points[best]);
        anchor = best;
    }
    if out.is_empty()
        && let Some(&last) = points.last()
    {
        out.push(last);
    }
    out
}

/// The open (not blocked) cell nearest `cell`, searching outwards ring by ring.
fn nearest_open(costs: &CostGrid, cell: Cell) -> Option<Cell> {
    if costs.get(cell) != BLOCKED {
        return Some(cell);
    }
    let [rows, cols] = costs.size();
    let reach = rows.max(cols);
    for ring in 1..reach {
        let mut best: Option<(f64, Cell)> = None;
        let (r0, c0) = (cell[0] as isize, cell[1] as isize);
        let ring_i = ring as isize;
        for dr in -ring_i..=ring_i {
            for dc in -ring_i..=ring_i {
                if dr.abs() != ring_i && dc.abs() != ring_i {
                    continue;
                }
                let (r, c) = (r0 + dr, c0 + dc);
                if r < 0 || c < 0 || r as usize >= rows || c as usize >= cols {
                    continue;
                }
                let here = [r as usize, c as usize];
                if costs.get(here) != BLOCKED {
                    let d = ((dr * dr + dc * dc) as f64).sqrt();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, here));
                    }
                }
            }
        }
        if let Some((_, c)) = best {
            return Some(c);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::grid::GridConfig;
    use nalgebra::Vector2;

    fn vector(p: NorthEast) -> Vector2<f64> {
        Vector2::new(p.north_m, p.east_m)
    }

    fn ne(north_m: f64, east_m: f64) -> NorthEast {
        NorthEast { north_m, east_m }
    }

    fn field(buoys: &[(f64, f64, f64)]) -> OccupancyGrid {
        let mut grid = OccupancyGrid::new(GridConfig {
            north_m: [0.0, 60.0],
            east_m: [-30.0, 30.0],
            ..GridConfig::default()
        })
        .expect("a valid grid");
        for &(n, e, r) in buoys {
            grid.set_disc(Vector2::new(n, e), r, 3.0);
        }
        grid
    }

    /// The distance from `p` to the polyline through `points`.
    fn clearance(points: &[NorthEast], centre: (f64, f64)) -> f64 {
        let c = Vector2::new(centre.0, centre.1);
        points
            .windows(2)
            .map(|w| {
                let (a, b) = (vector(w[0]), vector(w[1]));
                let t = ((c - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                (a + (b - a) * t - c).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn open_water_is_one_straight_run() {
        let grid = field(&[]);
        let mut r = RoutePlanner::new(PlannerConfig::default()).expect("valid");
        r.update_map(&grid, 1).expect("map");
        let way = r.route(&grid, ne(2.0, 0.0), ne(55.0, 3.0)).expect("a way");
        assert_eq!(way, vec![ne(55.0, 3.0)]);
        assert!(r.is_clear(&grid, ne(2.0, 0.0), ne(55.0, 3.0)));
    }

    #[test]
    fn a_buoy_on_the_line_is_passed_with_its_margin_in_few_waypoints() {
        let grid = field(&[(30.0, 0.0, 0.5)]);
        let mut r = RoutePlanner::new(PlannerConfig::default()).expect("valid");
        r.update_map(&grid, 1).expect("map");
        let (from, to) = (ne(2.0, 0.0), ne(58.0, 0.0));
        assert!(!r.is_clear(&grid, from, to));
        let way = r.route(&grid, from, to).expect("a way");
        assert_eq!(way.last(), Some(&to));
        assert!(way.len() <= 4, "{way:?}");
        let mut poly = vec![from];
        poly.extend(&way);
        let margin = ClusterConfig::default().margin_m;
        let c = clearance(&poly, (30.0, 0.0));
        assert!(c > 0.5 + margin - 0.3, "clearance {c}");
        for w in poly.windows(2) {
            assert!(r.is_clear(&grid, w[0], w[1]), "{w:?}");
        }
    }

    #[test]
    fn a_gap_narrower_than_the_boat_is_not_taken_and_the_map_change_is_replanned() {
        // Two buoys 3 m apart across the line: one hull, so the way goes round both.
        let grid = field(&[(30.0, -1.5, 0.4), (30.0, 1.5, 0.4)]);
        let mut r = RoutePlanner::new(PlannerConfig::default()).expect("valid");
        r.update_map(&grid, 1).expect("map");
        let (from, to) = (ne(2.0, 0.0), ne(58.0, 0.0));
        let way = r.route(&grid, from, to).expect("a way");
        let mut poly = vec![from];
        poly.extend(&way);
        assert!(clearance(&poly, (30.0, 0.0)) > 2.0, "{poly:?}");
        // A third buoy appears; the same planner (same goal) replans incrementally.
        let grid2 = field(&[
            (30.0, -1.5, 0.4),
            (30.0, 1.5, 0.4),
            (15.0, poly[1].east_m, 0.5),
        ]);
        r.update_map(&grid2, 2).expect("map");
        let way2 = r.route(&grid2, from, to).expect("a way");
        let mut poly2 = vec![from];
        poly2.extend(&way2);
        for w in poly2.windows(2) {
            assert!(r.is_clear(&grid2, w[0], w[1]), "{w:?}");
        }
    }

    #[test]
    fn a_start_inside_a_margin_leaves_it_a_goal_inside_one_is_refused_and_so_are_bad_settings() {
        let grid = field(&[(30.0, 0.0, 0.5)]);
        let mut r = RoutePlanner::new(PlannerConfig::default()).expect("valid");
        r.update_map(&grid, 1).expect("map");
        let from = ne(28.6, 0.0);
        assert!(
            r.is_clear(&grid, from, ne(20.0, 0.0)),
            "leaving the margin is clear"
        );
        let way = r.route(&grid, from, ne(58.0, 0.0)).expect("a way out");
        assert_eq!(way.last(), Some(&ne(58.0, 0.0)));
        assert_eq!(
            r.route(&grid, from, ne(90.0, 0.0)),
            Err(RouteError::OffMap(90.0, 0.0))
        );
        // A goal beside the buoy, inside its margin, has no route.
        assert_eq!(
            r.route(&grid, ne(2.0, 0.0), ne(31.0, 0.5)),
            Err(RouteError::GoalBlocked(31.0, 0.5))
        );
        assert!(
            RoutePlanner::new(PlannerConfig {
                transition_radius: 0,
                ..PlannerConfig::default()
            })
            .is_err()
        );
    }
}
