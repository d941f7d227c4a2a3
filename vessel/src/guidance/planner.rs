//! Path planning of paper §2.8.2: D* Lite (Koenig and Likhachev, 2002) on a cost grid, with
//! transitions to non-immediate neighbours, the paper's approximation of Field D*.
//!
//! **Transitions.** From a cell the planner may move to any cell (dx, dy) with
//! max(|dx|, |dy|) ≤ R whose offset is primitive (gcd(|dx|, |dy|) = 1; a longer multiple of it
//! is two shorter moves along the same line, at the same cost). R = 1 is the 8-connected grid.
//! A transition runs centre to centre and costs, for every cell its segment passes through,
//! the length inside that cell times the cell's cost per unit length (the "fractional cost of
//! transition through intermediate cells"): a straight move between two cells costs half of
//! each, a move through a corner touches the two cells beside the corner, and those must not be
//! blocked (no squeezing between two obstacles that meet at a corner). A transition leaving the
//! grid or crossing a blocked cell does not exist. The geometry of each transition is worked
//! out once from exact rational crossing parameters, so a move and its reverse cost the same
//! to the last unit.
//!
//! **Costs** are integers: [`COST_SCALE`] units per cell length at cell cost 1. So D* Lite's
//! keys and any other search over the same transitions (the tests use the `pathfinding` crate's
//! A*) agree exactly, not within a rounding tolerance. The heuristic is the Euclidean distance
//! times 0.999 of the scale, rounded down: with every cell costing at least 1 it is consistent
//! despite the per-cell rounding of transition lengths (a transition over L cell lengths costs
//! at least L·scale − 9 units for R ≤ [`MAX_RADIUS`], and 0.001·scale ≥ 65).
//!
//! **D* Lite** searches from the goal towards the vessel, so when the vessel moves only the key
//! modifier k_m grows, and when cells change only the vertices whose transitions cross them are
//! brought up to date (their rhs recomputed) before the search resumes; the work is
//! proportional to the part of the plan the change affects, not to the grid.

use super::queue::VertexQueue;

/// Cost units per cell length of a cell of cost 1.
pub const COST_SCALE: u64 = 1 << 16;
/// The cost of a cell that may not be entered.
pub const BLOCKED: u16 = u16::MAX;
/// The cost of open water.
pub const FREE: u16 = 1;
/// The longest transition radius allowed, cells.
pub const MAX_RADIUS: usize = 8;

/// A cell [row, column]: row along north, column along east.
pub type Cell = [usize; 2];

/// Why planning could not start.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// The transition radius is outside 1..=[`MAX_RADIUS`].
    #[error("transition radius {0} is outside 1..={MAX_RADIUS}")]
    Radius(usize),
    /// A cell cost of 0 (every cell costs at least 1 per unit length).
    #[error("cell {0:?} has cost 0; costs run from 1 to {BLOCKED} (blocked)")]
    ZeroCost(Cell),
    /// The cost list does not match the grid's size.
    #[error("{costs} costs for a {rows}×{cols} grid")]
    Size {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Costs given.
        costs: usize,
    },
    /// A start or goal off the grid.
    #[error("cell {0:?} is off the {1:?} grid")]
    OffGrid(Cell, [usize; 2]),
}

/// Each cell's cost per unit length, 1 for open water up to [`BLOCKED`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CostGrid {
    rows: usize,
    cols: usize,
    costs: Vec<u16>,
}

impl CostGrid {
    /// A `rows` × `cols` grid of open water.
    pub fn open(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            costs: vec![FREE; rows * cols],
        }
    }

    /// A grid from its costs, row-major.
    pub fn from_costs(rows: usize, cols: usize, costs: Vec<u16>) -> Result<Self, PlanError> {
        if costs.len() != rows * cols {
            return Err(PlanError::Size {
                rows,
                cols,
                costs: costs.len(),
            });
        }
        if let Some(k) = costs.iter().position(|&c| c == 0) {
            return Err(PlanError::ZeroCost([k / cols, k % cols]));
        }
        Ok(Self { rows, cols, costs })
    }

    /// Rows and columns.
    pub fn size(&self) -> [usize; 2] {
        [self.rows, self.cols]
    }

    /// The cost of a cell on the grid.
    pub fn get(&self, [r, c]: Cell) -> u16 {
        self.costs[r * self.cols + c]
    }

    /// Every cost, row-major.
    pub fn costs(&self) -> &[u16] {
        &self.costs
    }

    /// The cells whose cost differs in `newer` (of the same size), with their new costs: what
    /// [`DStarLite::set_costs`] takes. `None` for grids of different sizes.
    pub fn changes_to(&self, newer: &CostGrid) -> Option<Vec<(Cell, u16)>> {
        (self.size() == newer.size()).then(|| {
            self.costs
                .iter()
                .zip(&newer.costs)
                .enumerate()
                .filter(|(_, (a, b))| a != b)
                .map(|(k, (_, &b))| ([k / self.cols, k % self.cols], b))
                .collect()
        })
    }

    fn contains(&self, [r, c]: Cell) -> bool {
        r < self.rows && c < self.cols
    }

    fn shifted(&self, [r, c]: Cell, [dr, dc]: [i32; 2]) -> Option<Cell> {
        let r = r.checked_add_signed(dr as isize)?;
        let c = c.checked_add_signed(dc as isize)?;
        self.contains([r, c]).then_some([r, c])
    }
}

/// One transition's geometry, relative to the cell it leaves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Transition {
    /// Where it goes.
    pub offset: [i32; 2],
    /// The cells its segment passes through, each with the length inside it in cost units of
    /// a cost-1 cell (so the lengths sum to about |offset|·[`COST_SCALE`]).
    pub crossed: Vec<([i32; 2], u64)>,
    /// The cells it touches only at a corner: they add no cost but must not be blocked.
    pub corners: Vec<[i32; 2]>,
}

/// Every transition within a radius.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Transitions {
    radius: usize,
    list: Vec<Transition>,
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 { a.abs() } else { gcd(b, a % b) }
}

/// The first-octant transition to (dx, dy), 0 ≤ dy ≤ dx, dx ≥ 1, primitive.
fn first_octant(dx: i64, dy: i64) -> Transition {
    let length = ((dx * dx + dy * dy) as f64).sqrt();
    // Crossings of the segment from (½, ½) to (dx + ½, dy + ½) with the grid lines, as exact
    // fractions of its length: x = k at (2k − 1) / 2dx, y = m at (2m − 1) / 2dy.
    let mut events: Vec<(i64, i64, bool, bool)> = Vec::new(); // (num, den, crosses x, crosses y)
    let (mut k, mut m) = (1, 1);
    while k <= dx || (dy > 0 && m <= dy) {
        let tx = (k <= dx).then_some((2 * k - 1, 2 * dx));
        let ty = (dy > 0 && m <= dy).then_some((2 * m - 1, 2 * dy));
        match (tx, ty) {
            (Some((a, b)), Some((c, d))) if a * d == c * b => {
                events.push((a, b, true, true));
                k += 1;
                m += 1;
            }
            (Some((a, b)), Some((c, d))) if a * d < c * b => {
                events.push((a, b, true, false));
                k += 1;
            }
            (Some((a, b)), None) => {
                events.push((a, b, true, false));
                k += 1;
            }
            (_, Some((c, d))) => {
                events.push((c, d, false, true));
                m += 1;
            }
            (None, None) => unreachable!("the loop runs while a crossing is left"),
        }
    }
    // Each piece's length from the exact fraction (reduced, so mirror-image pieces are
    // computed from identical numbers and come out identical).
    let piece = |(n0, d0): (i64, i64), (n1, d1): (i64, i64)| -> u64 {
        let (num, den) = (n1 * d0 - n0 * d1, d0 * d1);
        let g = gcd(num, den);
        ((num / g) as f64 / (den / g) as f64 * length * COST_SCALE as f64).round() as u64
    };
    let mut crossed = Vec::new();
    let mut corners = Vec::new();
    let (mut x, mut y) = (0i32, 0i32);
    let mut t = (0, 1);
    for (num, den, cx, cy) in events {
        crossed.push(([x, y], piece(t, (num, den))));
        if cx && cy {
            corners.push([x + 1, y]);
            corners.push([x, y + 1]);
        }
        x += i32::from(cx);
        y += i32::from(cy);
        t = (num, den);
    }
    crossed.push(([x, y], piece(t, (1, 1))));
    Transition {
        offset: [dx as i32, dy as i32],
        crossed,
        corners,
    }
}

impl Transition {
    /// The same transition mirrored by `f` (one of the square's eight symmetries).
    fn mapped(&self, f: impl Fn([i32; 2]) -> [i32; 2]) -> Self {
        Self {
            offset: f(self.offset),
            crossed: self.crossed.iter().map(|&(c, l)| (f(c), l)).collect(),
            corners: self.corners.iter().map(|&c| f(c)).collect(),
        }
    }
}

impl Transitions {
    /// Every primitive transition with max(|dx|, |dy|) ≤ `radius`.
    pub fn new(radius: usize) -> Result<Self, PlanError> {
        if !(1..=MAX_RADIUS).contains(&radius) {
            return Err(PlanError::Radius(radius));
        }
        let r = radius as i64;
        let mut list = Vec::new();
        for dx in 1..=r {
            for dy in 0..=dx {
                if gcd(dx, dy) != 1 {
                    continue;
                }
                let t = first_octant(dx, dy);
                // The eight symmetries of the square; the diagonal and axis moves are their
                // own mirror images under some, so duplicates are dropped.
                let maps: [fn([i32; 2]) -> [i32; 2]; 8] = [
                    |[a, b]| [a, b],
                    |[a, b]| [b, a],
                    |[a, b]| [-a, b],
                    |[a, b]| [-b, a],
                    |[a, b]| [a, -b],
                    |[a, b]| [b, -a],
                    |[a, b]| [-a, -b],
                    |[a, b]| [-b, -a],
                ];
                for f in maps {
                    let m = t.mapped(f);
                    if !list.iter().any(|o: &Transition| o.offset == m.offset) {
                        list.push(m);
                    }
                }
            }
        }
        Ok(Self { radius, list })
    }

    /// The radius R.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// Every transition.
    pub fn list(&self) -> &[Transition] {
        &self.list
    }

    /// The cost of `t` from `from`, if it stays on the grid and crosses and touches no blocked
    /// cell.
    pub fn cost(&self, grid: &CostGrid, from: Cell, t: &Transition) -> Option<u64> {
        let mut sum = 0u64;
        for &(offset, length) in &t.crossed {
            let c = grid.get(grid.shifted(from, offset)?);
            if c == BLOCKED {
                return None;
            }
            sum += length * u64::from(c);
        }
        for &offset in &t.corners {
            if grid.get(grid.shifted(from, offset)?) == BLOCKED {
                return None;
            }
        }
        Some(sum)
    }

    /// The cells reachable from `from` in one transition, with their costs.
    pub fn successors<'a>(
        &'a self,
        grid: &'a CostGrid,
        from: Cell,
    ) -> impl Iterator<Item = (Cell, u64)> + 'a {
        self.list.iter().filter_map(move |t| {
            let to = grid.shifted(from, t.offset)?;
            Some((to, self.cost(grid, from, t)?))
        })
    }
}

/// The consistent heuristic between two cells: 0.999 of the straight-line cost at cost 1.
pub fn heuristic(a: Cell, b: Cell) -> u64 {
    let dr = a[0] as f64 - b[0] as f64;
    let dc = a[1] as f64 - b[1] as f64;
    ((dr * dr + dc * dc).sqrt() * COST_SCALE as f64 * 0.999) as u64
}

const INF: u64 = u64::MAX;
type Key = (u64, u64);

/// A planned path: the cells from the start to the goal and its cost in [`COST_SCALE`] units.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridPath {
    /// The cells visited, start and goal included.
    pub cells: Vec<Cell>,
    /// The summed transition costs.
    pub cost: u64,
}

/// D* Lite's state over one cost grid, start and goal.
#[derive(Debug, Clone)]
pub struct DStarLite {
    grid: CostGrid,
    transitions: Transitions,
    /// Each vertex's g and rhs, side by side (they are read together).
    vertices: Vec<Vertex>,
    /// U, the inconsistent vertices by key.
    queue: VertexQueue<Key>,
    start: Cell,
    goal: Cell,
    km: u64,
    expansions: u64,
    /// The transitions in linear cell indices, for vertices clear of the grid's edges.
    linear: Vec<LinearTransition>,
    /// Scratch marks for [`Self::set_costs`].
    marks: Vec<u32>,
    mark: u32,
}

/// D* Lite's two estimates of a vertex's cost to the goal.
#[derive(Debug, Clone, Copy)]
struct Vertex {
    /// The cost to the goal as last expanded.
    g: u64,
    /// The one-step lookahead: min over successors of c + g.
    rhs: u64,
}

/// A transition as steps in row-major cell indices of one grid.
#[derive(Debug, Clone)]
struct LinearTransition {
    step: isize,
    crossed: Vec<(isize, u64)>,
    corners: Vec<isize>,
}

impl DStarLite {
    /// A planner from `start` to `goal` over `grid` with transitions of `radius`; nothing is
    /// searched until [`Self::plan`].
    pub fn new(grid: CostGrid, radius: usize, start: Cell, goal: Cell) -> Result<Self, PlanError> {
        let transitions = Transitions::new(radius)?;
        for cell in [start, goal] {
            if !grid.contains(cell) {
                return Err(PlanError::OffGrid(cell, grid.size()));
            }
        }
        let n = grid.rows * grid.cols;
        let cols = grid.cols as isize;
        let linear_of = |[r, c]: [i32; 2]| r as isize * cols + c as isize;
        let linear = transitions
            .list
            .iter()
            .map(|t| LinearTransition {
                step: linear_of(t.offset),
                crossed: t.crossed.iter().map(|&(o, l)| (linear_of(o), l)).collect(),
                corners: t.corners.iter().map(|&o| linear_of(o)).collect(),
            })
            .collect();
        let mut planner = Self {
            linear,
            grid,
            transitions,
            vertices: vec![Vertex { g: INF, rhs: INF }; n],
            queue: VertexQueue::new(n),
            start,
            goal,
            km: 0,
            expansions: 0,
            marks: vec![0; n],
            mark: 0,
        };
        let goal_index = planner.index(goal);
        planner.vertices[goal_index].rhs = 0;
        let key = planner.key(goal_index);
        planner.queue.set(goal_index, key);
        Ok(planner)
    }

    /// The cost grid.
    pub fn grid(&self) -> &CostGrid {
        &self.grid
    }

    /// The transitions.
    pub fn transitions(&self) -> &Transitions {
        &self.transitions
    }

    /// The start.
    pub fn start(&self) -> Cell {
        self.start
    }

    /// The goal.
    pub fn goal(&self) -> Cell {
        self.goal
    }

    /// Vertices expanded (popped and made consistent or underconsistent) since creation.
    pub fn expansions(&self) -> u64 {
        self.expansions
    }

    fn index(&self, [r, c]: Cell) -> usize {
        r * self.grid.cols + c
    }

    fn cell(&self, k: usize) -> Cell {
        [k / self.grid.cols, k % self.grid.cols]
    }

    fn key(&self, k: usize) -> Key {
        let m = self.vertices[k].g.min(self.vertices[k].rhs);
        let h = heuristic(self.start, self.cell(k));
        (m.saturating_add(h).saturating_add(self.km), m)
    }

    fn update_vertex(&mut self, k: usize) {
        if self.vertices[k].g != self.vertices[k].rhs {
            let key = self.key(k);
            if self.queue.key(k) != Some(key) {
                self.queue.set(k, key);
            }
        } else {
            self.queue.remove(k);
        }
    }

    /// Whether every cell within `margin` of `k` is on the grid.
    fn clear_of_edges(&self, k: usize, margin: usize) -> bool {
        let [r, c] = self.cell(k);
        r >= margin && c >= margin && r + margin < self.grid.rows && c + margin < self.grid.cols
    }

    /// The cost of transition `t` from `from`, whose every cell is known to be on the grid.
    fn cost_inside(&self, from: usize, t: &LinearTransition) -> Option<u64> {
        let costs = &self.grid.costs;
        let mut sum = 0u64;
        for &(offset, length) in &t.crossed {
            let c = costs[from.wrapping_add_signed(offset)];
            if c == BLOCKED {
                return None;
            }
            sum += length * u64::from(c);
        }
        if t.corners
            .iter()
            .any(|&o| costs[from.wrapping_add_signed(o)] == BLOCKED)
        {
            return None;
        }
        Some(sum)
    }

    /// Transition `t` from vertex `from` near an edge of the grid: where it goes and its
    /// cost, if it exists.
    fn cost_near_edge(&self, from: usize, t: usize) -> Option<(usize, u64)> {
        let tr = &self.transitions.list[t];
        let cell = self.cell(from);
        let to = self.grid.shifted(cell, tr.offset)?;
        Some((self.index(to), self.transitions.cost(&self.grid, cell, tr)?))
    }

    /// min over successors s' of c(u, s') + g(s').
    fn best_successor_cost(&self, u: usize) -> u64 {
        if self.grid.costs[u] == BLOCKED {
            return INF;
        }
        let via = |(to, c): (usize, u64)| c.saturating_add(self.vertices[to].g);
        if self.clear_of_edges(u, self.transitions.radius) {
            self.linear
                .iter()
                .filter_map(|t| Some((u.wrapping_add_signed(t.step), self.cost_inside(u, t)?)))
                .map(via)
                .min()
                .unwrap_or(INF)
        } else {
            (0..self.linear.len())
                .filter_map(|t| self.cost_near_edge(u, t))
                .map(via)
                .min()
                .unwrap_or(INF)
        }
    }

    /// The vertices with a transition into `u`, with its cost, into `out`.
    fn predecessors(&self, u: usize, out: &mut Vec<(usize, u64)>) {
        out.clear();
        let costs = &self.grid.costs;
        if self.clear_of_edges(u, 2 * self.transitions.radius) {
            // Every predecessor is within R of u and its transitions within R of it.
            for t in &self.linear {
                let from = u.wrapping_add_signed(-t.step);
                if costs[from] != BLOCKED
                    && let Some(c) = self.cost_inside(from, t)
                {
                    out.push((from, c));
                }
            }
        } else {
            let to = self.cell(u);
            for (t, tr) in self.transitions.list.iter().enumerate() {
                let Some(from) = self.grid.shifted(to, [-tr.offset[0], -tr.offset[1]]) else {
                    continue;
                };
                let from = self.index(from);
                if let Some((_, c)) = self.cost_near_edge(from, t) {
                    out.push((from, c));
                }
            }
        }
    }

    /// Runs the search until the start is consistent; the path is then [`Self::path`].
    pub fn plan(&mut self) {
        let start = self.index(self.start);
        let goal = self.index(self.goal);
        let mut preds = Vec::with_capacity(self.linear.len());
        while let Some((k_old, u)) = self.queue.top() {
            if !(k_old < self.key(start) || self.vertices[start].rhs > self.vertices[start].g) {
                break;
            }
            let k_new = self.key(u);
            if k_old < k_new {
                self.queue.set(u, k_new);
                continue;
            }
            self.expansions += 1;
            if self.vertices[u].g > self.vertices[u].rhs {
                self.vertices[u].g = self.vertices[u].rhs;
                self.queue.remove(u);
                let gu = self.vertices[u].g;
                self.predecessors(u, &mut preds);
                for &(s, c) in &preds {
                    if s != goal {
                        let via = c.saturating_add(gu);
                        if via < self.vertices[s].rhs {
                            self.vertices[s].rhs = via;
                            self.update_vertex(s);
                        }
                    }
                }
            } else {
                let g_old = self.vertices[u].g;
                self.vertices[u].g = INF;
                self.predecessors(u, &mut preds);
                preds.push((u, 0));
                for &(s, c) in &preds {
                    if s != goal && (s == u || self.vertices[s].rhs == c.saturating_add(g_old)) {
                        self.vertices[s].rhs = self.best_successor_cost(s);
                    }
                    self.update_vertex(s);
                }
            }
        }
    }

    /// The vessel is now at `start` (call [`Self::plan`] before reading the path).
    pub fn move_start(&mut self, start: Cell) -> Result<(), PlanError> {
        if !self.grid.contains(start) {
            return Err(PlanError::OffGrid(start, self.grid.size()));
        }
        self.km = self.km.saturating_add(heuristic(self.start, start));
        self.start = start;
        Ok(())
    }

    /// Changes cell costs: every vertex with a transition crossing or touching a changed cell
    /// has its rhs recomputed (call [`Self::plan`] before reading the path). Cells off the grid
    /// and costs of 0 are refused before anything changes.
    pub fn set_costs(&mut self, changes: &[(Cell, u16)]) -> Result<(), PlanError> {
        for &(cell, cost) in changes {
            if !self.grid.contains(cell) {
                return Err(PlanError::OffGrid(cell, self.grid.size()));
            }
            if cost == 0 {
                return Err(PlanError::ZeroCost(cell));
            }
        }
        self.mark = self.mark.wrapping_add(1);
        if self.mark == 0 {
            self.marks.fill(0);
            self.mark = 1;
        }
        let mut affected = Vec::new();
        let r = self.transitions.radius as i32;
        for &(cell, cost) in changes {
            let k = self.index(cell);
            if self.grid.costs[k] == cost {
                continue;
            }
            self.grid.costs[k] = cost;
            // A transition's cells lie within its bounding box, so every vertex with a
            // transition through `cell` is within R of it (both ways).
            for dr in -r..=r {
                for dc in -r..=r {
                    if let Some(u) = self.grid.shifted(cell, [dr, dc]) {
                        let ku = self.index(u);
                        if self.marks[ku] != self.mark {
                            self.marks[ku] = self.mark;
                            affected.push(ku);
                        }
                    }
                }
            }
        }
        let goal = self.index(self.goal);
        for u in affected {
            if u != goal {
                self.vertices[u].rhs = self.best_successor_cost(u);
            }
            self.update_vertex(u);
        }
        Ok(())
    }

    /// The cost from the start to the goal, if there is a path (after [`Self::plan`]).
    pub fn cost(&self) -> Option<u64> {
        let s = self.index(self.start);
        (self.vertices[s].rhs != INF).then_some(self.vertices[s].rhs)
    }

    /// The path from the start, each step to the successor minimising c + g (after
    /// [`Self::plan`]); `None` when the goal cannot be reached.
    pub fn path(&self) -> Option<GridPath> {
        self.cost()?;
        let goal = self.index(self.goal);
        let mut at = self.index(self.start);
        let mut cells = vec![self.start];
        let mut cost = 0u64;
        while at != goal {
            let from = self.cell(at);
            let (next, c) = self
                .transitions
                .successors(&self.grid, from)
                .filter(|&(to, _)| self.vertices[self.index(to)].g != INF)
                .min_by_key(|&(to, c)| c.saturating_add(self.vertices[self.index(to)].g))?;
            cost += c;
            at = self.index(next);
            cells.push(next);
            if cells.len() > self.vertices.len() {
                return None;
            }
        }
        Some(GridPath { cells, cost })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pathfinding::prelude::astar;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A* from the `pathfinding` crate over the same transitions: the independent search.
    fn astar_cost(grid: &CostGrid, t: &Transitions, start: Cell, goal: Cell) -> Option<u64> {
        astar(
            &start,
            |&c| t.successors(grid, c).collect::<Vec<_>>(),
            |&c| heuristic(c, goal),
            |&c| c == goal,
        )
        .map(|(_, cost)| cost)
    }

    fn random_grid(rng: &mut ChaCha8Rng, rows: usize, cols: usize, blocked: f64) -> CostGrid {
        let costs = (0..rows * cols)
            .map(|_| {
                if rng.random_bool(blocked) {
                    BLOCKED
                } else {
                    rng.random_range(1..=4)
                }
            })
            .collect();
        CostGrid::from_costs(rows, cols, costs).expect("costs of 1 and up")
    }

    fn open_cell(rng: &mut ChaCha8Rng, grid: &CostGrid) -> Cell {
        loop {
            let c = [
                rng.random_range(0..grid.rows),
                rng.random_range(0..grid.cols),
            ];
            if grid.get(c) != BLOCKED {
                return c;
            }
        }
    }

    #[test]
    fn transitions_of_radius_1_are_the_8_neighbours_at_1_and_root_2() {
        let t = Transitions::new(1).expect("radius 1");
        assert_eq!(t.list().len(), 8);
        let grid = CostGrid::open(3, 3);
        for tr in t.list() {
            let c = t.cost(&grid, [1, 1], tr).expect("open grid");
            let diagonal = tr.offset[0] != 0 && tr.offset[1] != 0;
            let want = if diagonal { 2f64.sqrt() } else { 1.0 };
            assert!((c as f64 / COST_SCALE as f64 - want).abs() < 1e-4, "{tr:?}");
            assert_eq!(tr.corners.len(), if diagonal { 2 } else { 0 });
        }
        // Radius 2 adds the knight's moves, radius 3 the (3, 1) and (3, 2) families.
        assert_eq!(Transitions::new(2).expect("radius 2").list().len(), 16);
        assert_eq!(Transitions::new(3).expect("radius 3").list().len(), 32);
        assert_eq!(Transitions::new(0), Err(PlanError::Radius(0)));
        assert_eq!(Transitions::new(9), Err(PlanError::Radius(9)));
    }

    #[test]
    fn a_transition_costs_its_length_through_each_cell_and_its_reverse_the_same() {
        for radius in 1..=MAX_RADIUS {
            let t = Transitions::new(radius).expect("a valid radius");
            for tr in t.list() {
                let length: u64 = tr.crossed.iter().map(|&(_, l)| l).sum();
                let exact = f64::from(tr.offset[0]).hypot(f64::from(tr.offset[1]));
                let err = length as f64 - exact * COST_SCALE as f64;
                assert!(err.abs() <= tr.crossed.len() as f64 / 2.0, "{tr:?}");
                // The reverse transition crosses the point-mirrored cells for the same lengths.
                let back = t
                    .list()
                    .iter()
                    .find(|o| o.offset == [-tr.offset[0], -tr.offset[1]])
                    .expect("the reverse transition");
                let mut a: Vec<_> = tr.crossed.clone();
                let mut b: Vec<_> = back
                    .crossed
                    .iter()
                    .map(|&([x, y], l)| ([x + tr.offset[0], y + tr.offset[1]], l))
                    .collect();
                a.sort();
                b.sort();
                assert_eq!(a, b, "{tr:?}");
            }
        }
        // (2, 1) runs ¼ of its length in its first cell, ½ in the two cells it steps through
        // ((1, 0) and (1, 1)), ¼ in the last.
        let t = first_octant(2, 1);
        let l = 5f64.sqrt() * COST_SCALE as f64;
        let want = [
            ([0, 0], 0.25),
            ([1, 0], 0.25),
            ([1, 1], 0.25),
            ([2, 1], 0.25),
        ];
        assert_eq!(t.crossed.len(), 4);
        for ((cell, len), (wc, wf)) in t.crossed.iter().zip(want) {
            assert_eq!(*cell, wc);
            assert!((*len as f64 - wf * l).abs() <= 0.5);
        }
    }

    #[test]
    fn the_heuristic_is_consistent_over_every_transition() {
        for radius in 1..=MAX_RADIUS {
            let t = Transitions::new(radius).expect("a valid radius");
            let grid = CostGrid::open(2 * MAX_RADIUS + 1, 2 * MAX_RADIUS + 1);
            let from = [MAX_RADIUS, MAX_RADIUS];
            for goal in [[0, 0], [3, 11], [16, 16], [8, 8], [0, 16]] {
                for (to, c) in t.successors(&grid, from) {
                    assert!(heuristic(from, goal) <= c + heuristic(to, goal));
                }
            }
        }
    }

    #[test]
    fn with_radius_1_and_unit_costs_it_equals_8_connected_a_star() {
        // An independent 8-connected grid: orthogonal steps 1, diagonal √2 (in micro-units),
        // no diagonal past a blocked orthogonal neighbour.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..40 {
            let (rows, cols) = (rng.random_range(5..40), rng.random_range(5..40));
            let costs = (0..rows * cols)
                .map(|_| if rng.random_bool(0.3) { BLOCKED } else { FREE })
                .collect();
            let grid = CostGrid::from_costs(rows, cols, costs).expect("costs of 1 and up");
            let (start, goal) = (open_cell(&mut rng, &grid), open_cell(&mut rng, &grid));
            let open = |r: i64, c: i64| {
                r >= 0
                    && c >= 0
                    && (r as usize) < rows
                    && (c as usize) < cols
                    && grid.get([r as usize, c as usize]) != BLOCKED
            };
            let eight = astar(
                &start,
                |&[r, c]: &Cell| {
                    let (r, c) = (r as i64, c as i64);
                    let mut out = Vec::new();
                    for (dr, dc) in [
                        (-1, -1),
                        (-1, 0),
                        (-1, 1),
                        (0, -1),
                        (0, 1),
                        (1, -1),
                        (1, 0),
                        (1, 1),
                    ] {
                        let diagonal = dr != 0 && dc != 0;
                        if open(r + dr, c + dc)
                            && (!diagonal || (open(r + dr, c) && open(r, c + dc)))
                        {
                            let cost = if diagonal { 1_414_214u64 } else { 1_000_000 };
                            out.push(([(r + dr) as usize, (c + dc) as usize], cost));
                        }
                    }
                    out
                },
                |&[r, c]| {
                    let d = (r as f64 - goal[0] as f64).hypot(c as f64 - goal[1] as f64);
                    (d * 1e6 * 0.999) as u64
                },
                |&c| c == goal,
            )
            .map(|(_, c)| c as f64 / 1e6);
            let mut d = DStarLite::new(grid.clone(), 1, start, goal).expect("a valid planner");
            d.plan();
            let mine = d.cost().map(|c| c as f64 / COST_SCALE as f64);
            match (mine, eight) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-3, "{a} vs {b}"),
                (None, None) => {}
                other => panic!("reachability differs: {other:?}"),
            }
        }
    }

    #[test]
    fn d_star_lite_equals_a_star_on_random_grids_before_and_after_random_changes() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for trial in 0..30 {
            let radius = 1 + trial % 4;
            let (rows, cols) = (rng.random_range(8..45), rng.random_range(8..45));
            let grid = random_grid(&mut rng, rows, cols, 0.2);
            let (start, goal) = (open_cell(&mut rng, &grid), open_cell(&mut rng, &grid));
            let mut d = DStarLite::new(grid, radius, start, goal).expect("a valid planner");
            d.plan();
            for round in 0..6 {
                let want = astar_cost(d.grid(), d.transitions(), d.start(), d.goal());
                assert_eq!(d.cost(), want, "trial {trial} round {round}");
                if let Some(path) = d.path() {
                    assert_eq!(Some(path.cost), want);
                    assert_eq!(path.cells.first(), Some(&d.start()));
                    assert_eq!(path.cells.last(), Some(&d.goal()));
                }
                // Change a random patch (some cells blocked, some freed, some re-costed),
                // sometimes move the start one step along the path, and replan.
                let centre = open_cell(&mut rng, d.grid());
                let mut changes = Vec::new();
                for _ in 0..rng.random_range(1..20) {
                    let cell = [
                        (centre[0] + rng.random_range(0..5)).min(rows - 1),
                        (centre[1] + rng.random_range(0..5)).min(cols - 1),
                    ];
                    if cell == d.goal() || cell == d.start() {
                        continue;
                    }
                    let cost = match rng.random_range(0..3) {
                        0 => BLOCKED,
                        1 => FREE,
                        _ => rng.random_range(2..6),
                    };
                    changes.push((cell, cost));
                }
                d.set_costs(&changes).expect("cells on the grid");
                if rng.random_bool(0.5)
                    && let Some(path) = d.path()
                    && path.cells.len() > 1
                {
                    d.move_start(path.cells[1]).expect("on the grid");
                }
                d.plan();
            }
        }
    }

    #[test]
    fn longer_transitions_never_give_longer_paths() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let grid = random_grid(&mut rng, 30, 30, 0.15);
            let (start, goal) = (open_cell(&mut rng, &grid), open_cell(&mut rng, &grid));
            let costs: Vec<_> = (1..=4)
                .map(|radius| {
                    let mut d =
                        DStarLite::new(grid.clone(), radius, start, goal).expect("a valid planner");
                    d.plan();
                    d.cost()
                })
                .collect();
            for (k, pair) in costs.windows(2).enumerate() {
                // A long transition's cells form an 8-connected chain, so what one radius
                // reaches every radius reaches, and no longer.
                assert_eq!(pair[0].is_some(), pair[1].is_some());
                if let [Some(shorter_radius), Some(longer_radius)] = pair {
                    assert!(longer_radius <= shorter_radius, "radius {}", k + 2);
                }
            }
        }
        // In open water a long transition is the straight line: (0,0) to (10,5) costs √125.
        let mut d =
            DStarLite::new(CostGrid::open(12, 12), 5, [0, 0], [10, 5]).expect("a valid planner");
        d.plan();
        let c = d.cost().expect("a path") as f64 / COST_SCALE as f64;
        assert!((c - 125f64.sqrt()).abs() < 1e-3, "{c}");
        let mut d =
            DStarLite::new(CostGrid::open(12, 12), 1, [0, 0], [10, 5]).expect("a valid planner");
        d.plan();
        let c8 = d.cost().expect("a path") as f64 / COST_SCALE as f64;
        assert!((c8 - (5.0 + 5.0 * 2f64.sqrt())).abs() < 1e-3, "{c8}");
    }

    #[test]
    fn a_walled_goal_has_no_path_and_bad_input_is_refused() {
        let mut grid = CostGrid::open(10, 10);
        for k in 0..10 {
            grid.costs[5 * 10 + k] = BLOCKED;
        }
        let mut d = DStarLite::new(grid, 2, [0, 0], [9, 9]).expect("a valid planner");
        d.plan();
        assert_eq!(d.cost(), None);
        assert_eq!(d.path(), None);
        // Opening one cell of the wall opens the way.
        d.set_costs(&[([5, 3], FREE)]).expect("on the grid");
        d.plan();
        assert!(d.path().expect("a path").cells.contains(&[5, 3]));
        assert_eq!(
            d.set_costs(&[([5, 4], FREE), ([10, 0], FREE)]),
            Err(PlanError::OffGrid([10, 0], [10, 10]))
        );
        assert_eq!(
            d.grid().get([5, 4]),
            BLOCKED,
            "a refused batch changes nothing"
        );
        assert_eq!(
            d.set_costs(&[([1, 1], 0)]),
            Err(PlanError::ZeroCost([1, 1]))
        );
        assert!(DStarLite::new(CostGrid::open(4, 4), 1, [0, 0], [4, 0]).is_err());
        assert!(CostGrid::from_costs(2, 2, vec![1; 3]).is_err());
    }

    /// A* from scratch over the same transitions, counting the vertices it expands.
    fn astar_expansions(d: &DStarLite) -> (Option<u64>, u64) {
        let mut expanded = 0u64;
        let goal = d.goal();
        let cost = astar(
            &d.start(),
            |&c| {
                expanded += 1;
                d.transitions().successors(d.grid(), c).collect::<Vec<_>>()
            },
            |&c| heuristic(c, goal),
            |&c| c == goal,
        )
        .map(|(_, cost)| cost);
        (cost, expanded)
    }

    #[test]
    fn replanning_after_a_change_near_the_vessel_expands_far_fewer_vertices_than_a_star() {
        // Walls across the way with a gap each, at alternating ends, so a search from scratch
        // explores most of the grid; then an obstacle appears just ahead of the vessel.
        let n = 150;
        let mut grid = CostGrid::open(n, n);
        for (k, row) in (20..n - 10).step_by(25).enumerate() {
            for col in 0..n {
                let gap = if k % 2 == 0 { col > n - 12 } else { col < 11 };
                if !gap {
                    grid.costs[row * n + col] = BLOCKED;
                }
            }
        }
        let mut d = DStarLite::new(grid, 3, [3, 75], [n - 3, 75]).expect("a valid planner");
        d.plan();
        let first = d.expansions();
        let path = d.path().expect("a path");
        let ahead = path.cells[3];
        let wall: Vec<_> = (0..4)
            .flat_map(|dr| (0..4).map(move |dc| ([ahead[0] + dr, ahead[1] + dc - 2], BLOCKED)))
            .collect();
        d.set_costs(&wall).expect("cells on the grid");
        d.plan();
        let replan = d.expansions() - first;
        let (cost, from_scratch) = astar_expansions(&d);
        assert_eq!(d.cost(), cost);
        assert!(
            replan * 10 < from_scratch,
            "replan {replan} vs A* {from_scratch}"
        );
    }
}
