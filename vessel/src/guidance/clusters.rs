//! Obstacle cell clustering of paper §2.8.1 and the cost grid the planner searches.
//!
//! Occupied cells (occupancy probability above a threshold) are grouped when the gap between
//! two of them, square edge to square edge, is narrower than the vessel's largest dimension
//! (single linkage: a chain of close cells is one cluster). Each cluster is replaced by the
//! convex hull of its cells' corners (Figure 17), so the vessel never tries a gap it could not
//! pass. The hulls are then inflated into the planner's [`CostGrid`]: a cell whose centre lies
//! within `margin_m` of a hull is blocked (half the beam plus a safety distance, so the
//! vessel's centre may go wherever the planner goes), and cost rises linearly from 1 to
//! `caution_cost` over a further `caution_m` towards it, so the plan keeps clear of obstacles
//! when it can and passes close only when it must. Unknown cells cost what open water costs:
//! the vessel may explore.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::planner::{BLOCKED, Cell, CostGrid, FREE};
use crate::mapping::grid::OccupancyGrid;

/// Clustering and inflation settings (the `[planner]` table of the vessel config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    /// A cell is an obstacle above this occupancy probability.
    pub occupied_probability: f64,
    /// Cells closer than this, edge to edge, are one cluster: the vessel's largest
    /// dimension, m.
    pub link_distance_m: f64,
    /// Cells whose centre is within this of a hull are blocked, m.
    pub margin_m: f64,
    /// Beyond the margin, cost falls from `caution_cost` to 1 over this distance, m.
    pub caution_m: f64,
    /// The cost per unit length just outside the margin (open water costs 1).
    pub caution_cost: u16,
}

impl Default for ClusterConfig {
    /// The WAM-V: 4.9 m long, 2.4 m wide. Its centre keeps 2.5 m from every hull, the half
    /// beam plus 1.3 m; turning on the spot there, the hull's corners (2.73 m out) reach
    /// 0.23 m past the margin, short of the buoy, which lies inside its cells' hull.
    fn default() -> Self {
        Self {
            occupied_probability: 0.7,
            link_distance_m: 4.9,
            margin_m: 2.5,
            caution_m: 3.0,
            caution_cost: 6,
        }
    }
}

impl ClusterConfig {
    /// Refuses settings that make no sense, with the reason.
    pub fn check(&self) -> Result<(), String> {
        if !(self.occupied_probability > 0.5 && self.occupied_probability < 1.0) {
            return Err(format!(
                "planner.occupied_probability {} must be in (0.5, 1)",
                self.occupied_probability
            ));
        }
        for (name, v) in [
            ("link_distance_m", self.link_distance_m),
            ("margin_m", self.margin_m),
            ("caution_m", self.caution_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("planner.{name} {v} must be finite and ≥ 0"));
            }
        }
        if !(1..BLOCKED).contains(&self.caution_cost) {
            return Err(format!(
                "planner.caution_cost {} must be in 1..{BLOCKED}",
                self.caution_cost
            ));
        }
        Ok(())
    }
}

/// The convex hull of `points`, counter-clockwise from the lowest (x, then y), extreme points
/// only (points on an edge and repeats left out). Andrew's monotone chain, O(n log n). Fewer
/// than three distinct points, or all collinear, give the distinct extreme points (one or two).
pub fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in [&p[..], &p.iter().rev().copied().collect::<Vec<_>>()[..]] {
        let floor = hull.len();
        for q in pass {
            while hull.len() >= floor + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        // All collinear: the two ends.
        hull.truncate(2);
    }
    hull
}

/// The distance from `p` to the convex polygon `hull` (counter-clockwise), 0 inside it.
pub fn distance_to_hull(p: &Vector2<f64>, hull: &[Vector2<f64>]) -> f64 {
    match hull.len() {
        0 => f64::INFINITY,
        1 => (p - hull[0]).norm(),
        n => {
            let mut inside = n >= 3;
            let mut best = f64::INFINITY;
            for k in 0..n {
                let (a, b) = (hull[k], hull[(k + 1) % n]);
                let ab = b - a;
                let ap = p - a;
                if ab.x * ap.y - ab.y * ap.x < 0.0 {
                    inside = false;
                }
                let t = (ap.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                best = best.min((ap - ab * t).norm());
            }
            if inside { 0.0 } else { best }
        }
    }
}

/// One cluster: its cells and the hull of their corners, in (north, east) metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// The occupied cells grouped.
    pub cells: Vec<Cell>,
    /// The convex hull of their corners, counter-clockwise in (north, east).
    pub hull: Vec<Vector2<f64>>,
}

/// Groups `cells` (of side `resolution_m`) whose edge-to-edge gap is below `link_distance_m`.
/// Clusters come out in order of their first cell, cells in input order.
pub fn cluster_cells(cells: &[Cell], resolution_m: f64, link_distance_m: f64) -> Vec<Vec<Cell>> {
    // Union-find over the cells, comparing only cells in neighbouring buckets of a side at
    // least the link distance.
    let mut parent: Vec<usize> = (0..cells.len()).collect();
    fn root(parent: &mut [usize], mut k: usize) -> usize {
        while parent[k] != k {
            parent[k] = parent[parent[k]];
            k = parent[k];
        }
        k
    }
    let bucket = ((link_distance_m / resolution_m).ceil() as usize + 1).max(1);
    let mut buckets: std::collections::HashMap<[usize; 2], Vec<usize>> = Default::default();
    for (k, c) in cells.iter().enumerate() {
        buckets
            .entry([c[0] / bucket, c[1] / bucket])
            .or_default()
            .push(k);
    }
    let gap = |a: Cell, b: Cell| {
        let d = |x: usize, y: usize| (x.abs_diff(y) as f64 - 1.0).max(0.0);
        d(a[0], b[0]).hypot(d(a[1], b[1])) * resolution_m
    };
    for (k, c) in cells.iter().enumerate() {
        let [bi, bj] = [c[0] / bucket, c[1] / bucket];
        for ni in bi.saturating_sub(1)..=bi + 1 {
            for nj in bj.saturating_sub(1)..=bj + 1 {
                let Some(others) = buckets.get(&[ni, nj]) else {
                    continue;
                };
                for &o in others {
                    if o > k && gap(*c, cells[o]) < link_distance_m {
                        let (a, b) = (root(&mut parent, k), root(&mut parent, o));
                        if a != b {
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    let mut index_of_root = std::collections::HashMap::new();
    let mut clusters: Vec<Vec<Cell>> = Vec::new();
    for (k, c) in cells.iter().enumerate() {
        let r = root(&mut parent, k);
        let i = *index_of_root.entry(r).or_insert_with(|| {
            clusters.push(Vec::new());
            clusters.len() - 1
        });
        clusters[i].push(*c);
    }
    clusters
}

/// The occupied cells of `grid`, north-major.
pub fn occupied_cells(grid: &OccupancyGrid, occupied_probability: f64) -> Vec<Cell> {
    let threshold = (occupied_probability / (1.0 - occupied_probability)).ln() as f32;
    let [_, cols] = grid.size();
    grid.cells()
        .iter()
        .enumerate()
        .filter(|&(_, &l)| l > threshold)
        .map(|(k, _)| [k / cols, k % cols])
        .collect()
}

/// The clusters of `grid`'s occupied cells with their hulls.
pub fn clusters(grid: &OccupancyGrid, config: &ClusterConfig) -> Vec<Cluster> {
    let cfg = grid.config();
    let r = cfg.resolution_m;
    let occupied = occupied_cells(grid, config.occupied_probability);
    cluster_cells(&occupied, r, config.link_distance_m)
        .into_iter()
        .map(|cells| {
            let corners: Vec<Vector2<f64>> = cells
                .iter()
                .flat_map(|&[i, j]| {
                    let (n, e) = (cfg.north_m[0] + i as f64 * r, cfg.east_m[0] + j as f64 * r);
                    [
                        Vector2::new(n, e),
                        Vector2::new(n + r, e),
                        Vector2::new(n, e + r),
                        Vector2::new(n + r, e + r),
                    ]
                })
                .collect();
            Cluster {
                hull: convex_hull(&corners),
                cells,
            }
        })
        .collect()
}

/// The planner's cost grid over `grid`'s cells: the hulls inflated (blocked within the margin,
/// a falling caution cost beyond it), open water and unknown cells 1.
pub fn cost_grid(grid: &OccupancyGrid, clusters: &[Cluster], config: &ClusterConfig) -> CostGrid {
    let [rows, cols] = grid.size();
    let mut costs = vec![FREE; rows * cols];
    let r = grid.config().resolution_m;
    let reach = config.margin_m + config.caution_m;
    for cluster in clusters {
        let (lo, hi) = cluster.hull.iter().fold(
            (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let cell_range = |lo: f64, hi: f64, origin: f64, n: usize| {
            let a = ((lo - reach - origin) / r).floor().max(0.0) as usize;
            let b = (((hi + reach - origin) / r).ceil().max(0.0) as usize).min(n);
            a..b
        };
        for i in cell_range(lo.x, hi.x, grid.config().north_m[0], rows) {
            for j in cell_range(lo.y, hi.y, grid.config().east_m[0], cols) {
                let d = distance_to_hull(&grid.centre([i, j]), &cluster.hull);
                let cost = if d <= config.margin_m {
                    BLOCKED
                } else if d < reach {
                    let f = 1.0 - (d - config.margin_m) / config.caution_m;
                    (1.0 + f * f64::from(config.caution_cost - 1)).round() as u16
                } else {
                    FREE
                };
                let c = &mut costs[i * cols + j];
                *c = (*c).max(cost);
            }
        }
    }
    CostGrid::from_costs(rows, cols, costs).expect("every cost is at least 1")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::grid::GridConfig;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn the_hull_leaves_out_inner_edge_and_repeated_points() {
        let square = [
            v(0.0, 0.0),
            v(2.0, 0.0),
            v(1.0, 0.0),
            v(2.0, 2.0),
            v(0.0, 2.0),
            v(1.0, 1.0),
            v(2.0, 2.0),
            v(0.0, 1.0),
        ];
        assert_eq!(
            convex_hull(&square),
            vec![v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0), v(0.0, 2.0)]
        );
        assert_eq!(
            convex_hull(&[v(0.0, 0.0), v(1.0, 1.0), v(2.0, 2.0)]),
            vec![v(0.0, 0.0), v(2.0, 2.0)]
        );
        assert_eq!(convex_hull(&[v(3.0, 3.0), v(3.0, 3.0)]), vec![v(3.0, 3.0)]);
        assert!(convex_hull(&[]).is_empty());
    }

    #[test]
    fn distance_to_a_hull_is_zero_inside_and_to_the_nearest_edge_outside() {
        let h = convex_hull(&[v(0.0, 0.0), v(4.0, 0.0), v(4.0, 2.0), v(0.0, 2.0)]);
        assert_eq!(distance_to_hull(&v(1.0, 1.0), &h), 0.0);
        assert!((distance_to_hull(&v(5.0, 1.0), &h) - 1.0).abs() < 1e-12);
        assert!((distance_to_hull(&v(7.0, 6.0), &h) - 5.0).abs() < 1e-12);
        let segment = convex_hull(&[v(0.0, 0.0), v(2.0, 0.0)]);
        assert!((distance_to_hull(&v(1.0, -3.0), &segment) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn cells_closer_than_the_link_distance_chain_into_one_cluster() {
        // At 0.5 m cells and a 2 m link: a gap of 3 empty cells (1.5 m) links, 4 (2 m) does not.
        let cells = [[0, 0], [0, 4], [0, 9], [10, 10], [11, 11]];
        let clusters = cluster_cells(&cells, 0.5, 2.0);
        assert_eq!(
            clusters,
            vec![vec![[0, 0], [0, 4]], vec![[0, 9]], vec![[10, 10], [11, 11]]]
        );
        // Diagonal gaps are Euclidean: (3, 3) empty cells apart is 2.12 m.
        assert_eq!(cluster_cells(&[[0, 0], [4, 4]], 0.5, 2.0).len(), 2);
        assert_eq!(cluster_cells(&[[0, 0], [3, 4]], 0.5, 2.0).len(), 1);
        // A long chain is one cluster however far its ends are apart.
        let chain: Vec<Cell> = (0..40).map(|k| [k * 3, 0]).collect();
        assert_eq!(cluster_cells(&chain, 0.5, 2.0).len(), 1);
    }

    #[test]
    fn two_buoys_closer_than_the_boat_become_one_blocked_hull() {
        let mut grid = OccupancyGrid::new(GridConfig {
            north_m: [0.0, 40.0],
            east_m: [0.0, 40.0],
            resolution_m: 0.5,
            ..GridConfig::default()
        })
        .expect("a valid grid");
        // Two 1 m obstacles 3 m apart (a gap narrower than 4.9 m), one far away.
        for (n, e) in [(10.0, 10.0), (10.0, 14.0), (30.0, 30.0)] {
            for dn in [-0.25, 0.25] {
                for de in [-0.25, 0.25] {
                    let cell = grid.cell_of(n + dn, e + de).expect("on the grid");
                    grid.set_log_odds(cell, 3.0);
                }
            }
        }
        let config = ClusterConfig::default();
        let found = clusters(&grid, &config);
        assert_eq!(found.len(), 2);
        assert_eq!(found[0].cells.len(), 8);
        let costs = cost_grid(&grid, &found, &config);
        let at = |n: f64, e: f64| costs.get(grid.cell_of(n, e).expect("on the grid"));
        // The gap between the pair is blocked; open water far off is free; the caution band
        // falls off with distance.
        assert_eq!(at(10.2, 12.1), BLOCKED);
        assert_eq!(at(20.2, 20.2), FREE);
        let near = at(10.2, 17.6);
        let farther = at(10.2, 18.6);
        assert!(
            near > farther && farther > FREE && near < BLOCKED,
            "{near} {farther}"
        );
    }
}
