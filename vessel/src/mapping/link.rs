//! The occupancy grid on its way to shore (`fleet/{id}/map`, 1 Hz, `DataLow`, dropped when
//! the link is congested): the grid is cut into tiles of [`TILE_CELLS`]², each remembered as
//! last sent, and each message carries, within a byte budget, first the tiles that changed
//! most since they were sent (a cell that is or was an obstacle counting 16 of water), then
//! known tiles again in turn. The refresh makes the shore's
//! copy converge although messages are dropped and although a ground station may start
//! after the vessel; a tile that did not change costs nothing until its refresh turn.
//!
//! Cells are quantised to i8 in units of [`MAP_LOG_ODDS_PER_UNIT`] (the grid's ±4 clamp is
//! ±64), the smallest step the dashboard could show; a cell counts as changed when its
//! quantised value did.

use shared::messages::{MAP_LOG_ODDS_PER_UNIT, MapPatch, MapUpdate, NorthEast};

use super::grid::{OccupancyGrid, STAMP_BLOCK};

/// Tile side, cells (32 × 0.25 m = 8 m): the grid's stamp blocks, so only the tiles written
/// since the last message are read.
pub const TILE_CELLS: usize = STAMP_BLOCK;

/// Bytes a patch costs in the message beyond its cells (field names and numbers).
const PATCH_OVERHEAD_BYTES: usize = 80;

/// Hulls are sent when they change and at least this often, s.
pub const HULL_REFRESH_S: f64 = 5.0;

/// A cell's log-odds as sent.
pub fn quantise(log_odds: f32) -> i8 {
    (log_odds / MAP_LOG_ODDS_PER_UNIT)
        .round()
        .clamp(-127.0, 127.0) as i8
}

/// What the shore has been sent of one grid.
#[derive(Debug, Clone)]
pub struct MapDeltas {
    size: [usize; 2],
    tiles: [usize; 2],
    /// Per tile: its cells as last sent (`None`: never, so the shore holds it unknown).
    sent: Vec<Option<Vec<i8>>>,
    /// The next tile to refresh.
    cursor: usize,
    /// The grid's write count when it was last read.
    seen_writes: u64,
    /// Tiles written since they were last compared (or that did not fit the budget).
    dirty: Vec<bool>,
    budget_bytes: usize,
    hulls_sent: Option<(u64, f64)>,
}

impl MapDeltas {
    /// Nothing sent yet of a grid of `size` (rows, cols); each message at most
    /// `budget_bytes` of patches and hulls (a message always carries at least one patch when
    /// anything changed).
    pub fn new(size: [usize; 2], budget_bytes: usize) -> Self {
        let tiles = [size[0].div_ceil(TILE_CELLS), size[1].div_ceil(TILE_CELLS)];
        Self {
            size,
            tiles,
            sent: vec![None; tiles[0] * tiles[1]],
            cursor: 0,
            seen_writes: 0,
            dirty: vec![false; tiles[0] * tiles[1]],
            budget_bytes,
            hulls_sent: None,
        }
    }

    /// The rows, columns, first row and first column of tile `t`.
    fn tile_span(&self, t: usize) -> [usize; 4] {
        let (ti, tj) = (t / self.tiles[1], t % self.tiles[1]);
        let (row, col) = (ti * TILE_CELLS, tj * TILE_CELLS);
        [
            TILE_CELLS.min(self.size[0] - row),
            TILE_CELLS.min(self.size[1] - col),
            row,
            col,
        ]
    }

    fn tile_cells(&self, grid: &OccupancyGrid, t: usize) -> Vec<i8> {
        let [rows, cols, row, col] = self.tile_span(t);
        let all = grid.cells();
        let width = self.size[1];
        let mut out = Vec::with_capacity(rows * cols);
        for r in row..row + rows {
            out.extend(
                all[r * width + col..r * width + col + cols]
                    .iter()
                    .map(|c| quantise(*c)),
            );
        }
        out
    }

    fn patch(&self, t: usize, cells: &[i8]) -> Option<MapPatch> {
        let [rows, cols, row, col] = self.tile_span(t);
        MapPatch::encode(row as u32, col as u32, rows as u32, cols as u32, cells).ok()
    }

    /// The next message for `grid` (whose size must be the one given to [`Self::new`]) at
    /// vessel time `time_s`, with the planner's `hulls` of map revision `hull_revision` and
    /// its `margin_m`. Tiles it carries count as sent.
    pub fn next(
        &mut self,
        grid: &OccupancyGrid,
        time_s: f64,
        hulls: (u64, &[Vec<NorthEast>]),
        margin_m: f64,
    ) -> MapUpdate {
        let c = grid.config();
        let mut update = MapUpdate {
            resolution_m: c.resolution_m,
            origin: NorthEast {
                north_m: c.north_m[0],
                east_m: c.east_m[0],
            },
            rows: self.size[0] as u32,
            cols: self.size[1] as u32,
            full: false,
            patches: Vec::new(),
            hulls: None,
            margin_m,
        };
        let mut used = 0;
        let (revision, hull_list) = hulls;
        let hulls_due = self
            .hulls_sent
            .is_none_or(|(r, t)| r != revision || time_s - t >= HULL_REFRESH_S);
        if hulls_due {
            let rounded: Vec<Vec<NorthEast>> = hull_list
                .iter()
                .map(|h| {
                    h.iter()
                        .map(|p| NorthEast {
                            north_m: (p.north_m * 100.0).round() / 100.0,
                            east_m: (p.east_m * 100.0).round() / 100.0,
                        })
                        .collect()
                })
                .collect();
            used += serde_json::to_string(&rounded).map_or(0, |s| s.len());
            update.hulls = Some(rounded);
            self.hulls_sent = Some((revision, time_s));
        }
        // Changed tiles, most changed first; only tiles written since they were last looked
        // at can have changed.
        for (d, stamp) in self.dirty.iter_mut().zip(grid.block_stamps()) {
            *d |= *stamp > self.seen_writes;
        }
        self.seen_writes = grid.writes();
        let mut changed: Vec<(usize, usize, Vec<i8>)> = (0..self.sent.len())
            .filter(|&t| self.dirty[t])
            .filter_map(|t| {
                let now = self.tile_cells(grid, t);
                // Obstacles first: a changed cell that is or was occupied weighs 16.
                let weight = |before: i8, after: i8| {
                    if before == after {
                        0
                    } else if before > 0 || after > 0 {
                        16
                    } else {
                        1
                    }
                };
                let differing: usize = match &self.sent[t] {
                    Some(before) => before.iter().zip(&now).map(|(a, b)| weight(*a, *b)).sum(),
                    None => now.iter().map(|v| weight(0, *v)).sum(),
                };
                (differing > 0).then_some((differing, t, now))
            })
            .collect();
        self.dirty.fill(false);
        changed.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut carried = vec![false; self.sent.len()];
        let mut all_changes_fit = true;
        for (_, t, cells) in changed {
            // Too little left for any tile: the rest wait (compressing them would be wasted).
            if !all_changes_fit && used + 2 * PATCH_OVERHEAD_BYTES > self.budget_bytes {
                self.dirty[t] = true;
                continue;
            }
            let Some(p) = self.patch(t, &cells) else {
                continue;
            };
            let cost = p.cells.len() + PATCH_OVERHEAD_BYTES;
            if used + cost > self.budget_bytes && !update.patches.is_empty() {
                all_changes_fit = false;
                self.dirty[t] = true;
                continue;
            }
            used += cost;
            update.patches.push(p);
            self.sent[t] = Some(cells);
            carried[t] = true;
        }
        // Then known tiles again, in turn, within a quarter of the budget (so an unchanged
        // map costs a quarter of it).
        let refresh_limit = used.max(self.budget_bytes * 3 / 4) + self.budget_bytes / 4;
        let known = self.sent.iter().filter(|s| s.is_some()).count();
        let changes_sent = update.patches.len();
        let mut refreshed = 0;
        for step in 0..self.sent.len() {
            if changes_sent + refreshed >= known {
                break;
            }
            let t = (self.cursor + step) % self.sent.len();
            if carried[t] {
                continue;
            }
            let Some(cells) = &self.sent[t] else {
                continue;
            };
            let Some(p) = self.patch(t, cells) else {
                continue;
            };
            let cost = p.cells.len() + PATCH_OVERHEAD_BYTES;
            if used + cost > self.budget_bytes.min(refresh_limit) {
                self.cursor = t;
                break;
            }
            used += cost;
            update.patches.push(p);
            carried[t] = true;
            refreshed += 1;
            self.cursor = (t + 1) % self.sent.len();
        }
        update.full = all_changes_fit
            && self
                .sent
                .iter()
                .zip(&carried)
                .all(|(s, c)| s.is_none() || *c);
        update
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::grid::GridConfig;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use shared::map::MapMirror;

    fn grid() -> OccupancyGrid {
        OccupancyGrid::new(GridConfig {
            north_m: [-50.0, 50.0],
            east_m: [-40.0, 40.0],
            ..GridConfig::default()
        })
        .expect("valid")
    }

    fn quantised(g: &OccupancyGrid) -> Vec<i8> {
        g.cells().iter().map(|c| quantise(*c)).collect()
    }

    /// Buoys and swept water as a mapping vessel makes them: discs of occupied cells, a
    /// band of free ones.
    fn mark(g: &mut OccupancyGrid, rng: &mut ChaCha8Rng) {
        let [rows, cols] = g.size();
        let (i0, j0) = (rng.random_range(0..rows), rng.random_range(0..cols));
        for di in 0..60 {
            for dj in 0..60 {
                let (i, j) = (i0 + di, j0 + dj);
                if i < rows && j < cols {
                    let lo = g.log_odds([i, j]);
                    g.set_log_odds([i, j], lo - 0.4);
                }
            }
        }
        for _ in 0..3 {
            let (i, j) = (rng.random_range(2..rows - 2), rng.random_range(2..cols - 2));
            for (di, dj) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                g.set_log_odds([i + di, j + dj], 3.0);
            }
        }
    }

    #[test]
    fn the_shore_copy_converges_within_the_budget_though_messages_are_lost() {
        let mut g = grid();
        let budget = 4000;
        let mut deltas = MapDeltas::new(g.size(), budget);
        let mut shore = None;
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let hulls = vec![vec![
            NorthEast {
                north_m: 1.0,
                east_m: 1.0,
            },
            NorthEast {
                north_m: 1.0,
                east_m: 2.0,
            },
            NorthEast {
                north_m: 2.123_456,
                east_m: 1.5,
            },
        ]];
        for second in 0..60 {
            mark(&mut g, &mut rng);
            let u = deltas.next(&g, second as f64, (second / 10, &hulls), 2.5);
            let bytes = serde_json::to_string(&u).expect("json").len();
            assert!(bytes <= budget + 400, "second {second}: {bytes} bytes");
            // A third of the messages never arrive.
            if rng.random::<f64>() > 1.0 / 3.0 {
                MapMirror::apply(&mut shore, &u).expect("applies");
            }
        }
        // The vessel stops mapping; the refresh carries what was lost.
        let mut converged_after = None;
        for second in 60..400 {
            let u = deltas.next(&g, second as f64, (6, &hulls), 2.5);
            MapMirror::apply(&mut shore, &u).expect("applies");
            if shore.as_ref().expect("made").cells == quantised(&g) {
                converged_after = Some(second - 60);
                break;
            }
        }
        let after = converged_after.expect("the shore's copy converges");
        eprintln!("converged {after} s after the last change");
        let m = shore.expect("made");
        assert_eq!(m.hulls[0][2].north_m, 2.12, "hull points in cm");
        assert_eq!(m.margin_m, 2.5);
    }

    #[test]
    fn an_unchanged_map_costs_only_its_refresh_and_a_small_one_is_sent_whole() {
        let mut g = grid();
        let mut deltas = MapDeltas::new(g.size(), 4000);
        let none = deltas.next(&g, 0.0, (0, &[]), 2.5);
        assert!(
            none.patches.is_empty() && none.full,
            "nothing known: {none:?}"
        );
        g.set_log_odds([10, 10], 4.0);
        g.set_log_odds([200, 150], -2.0);
        let u = deltas.next(&g, 1.0, (0, &[]), 2.5);
        assert_eq!(u.patches.len(), 2);
        assert!(u.full, "both known tiles are in it");
        assert!(
            u.hulls.is_none(),
            "hulls unchanged within the refresh period"
        );
        let again = deltas.next(&g, 2.0, (0, &[]), 2.5);
        assert_eq!(again.patches.len(), 2, "the refresh re-sends known tiles");
        let later = deltas.next(&g, 1.0 + HULL_REFRESH_S, (0, &[]), 2.5);
        assert!(later.hulls.is_some(), "hulls every {HULL_REFRESH_S} s");
        assert_eq!(quantise(4.0), 64);
        assert_eq!(quantise(-0.4), -6);
        assert_eq!(quantise(f32::NAN), 0);
    }
}
