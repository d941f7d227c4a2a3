//! The shore's copy of a vessel's occupancy grid, rebuilt from `fleet/{id}/map` updates
//! ([`MapUpdate`]): patches are written into it as they arrive, in any order, and a snapshot
//! of everything known goes to a browser that opens the dashboard late.

use crate::messages::{MAP_PATCH_MAX_CELLS, MapPatch, MapPatchError, MapUpdate, NorthEast};

/// The most cells a mirrored grid may have (the vessel's own limit).
pub const MAX_MIRROR_CELLS: u64 = 16 * 1024 * 1024;

/// Why an update was not applied (the mirror is unchanged).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapMirrorError {
    /// The grid's size or geometry is unusable.
    #[error("grid of {rows}x{cols} cells at {resolution_m} m: unusable")]
    Grid {
        /// Rows.
        rows: u32,
        /// Columns.
        cols: u32,
        /// Cell size.
        resolution_m: f64,
    },
    /// A patch reaches outside the grid.
    #[error("patch at ({row}, {col}) of {rows}x{cols} leaves the grid")]
    OutOfGrid {
        /// First row.
        row: u32,
        /// First column.
        col: u32,
        /// Rows.
        rows: u32,
        /// Columns.
        cols: u32,
    },
    /// A patch's cells do not decode.
    #[error(transparent)]
    Patch(#[from] MapPatchError),
    /// A hull point is not finite.
    #[error("a hull point is not finite")]
    Hull,
}

/// A mirrored grid.
#[derive(Debug, Clone, PartialEq)]
pub struct MapMirror {
    /// Cell size, m.
    pub resolution_m: f64,
    /// The south-west corner of cell (0, 0).
    pub origin: NorthEast,
    /// Rows (north).
    pub rows: u32,
    /// Columns (east).
    pub cols: u32,
    /// Cells, row-major, in units of [`crate::messages::MAP_LOG_ODDS_PER_UNIT`]; 0 unknown.
    pub cells: Vec<i8>,
    /// The planner's hulls, as last sent.
    pub hulls: Vec<Vec<NorthEast>>,
    /// The planner's margin, m.
    pub margin_m: f64,
}

impl MapMirror {
    /// An empty mirror for the grid `update` describes.
    fn for_grid(update: &MapUpdate) -> Result<Self, MapMirrorError> {
        let n = u64::from(update.rows) * u64::from(update.cols);
        let r = update.resolution_m;
        let o = update.origin;
        if n == 0
            || n > MAX_MIRROR_CELLS
            || !(r.is_finite() && r > 0.0)
            || !(o.north_m.is_finite() && o.east_m.is_finite())
        {
            return Err(MapMirrorError::Grid {
                rows: update.rows,
                cols: update.cols,
                resolution_m: r,
            });
        }
        Ok(Self {
            resolution_m: r,
            origin: o,
            rows: update.rows,
            cols: update.cols,
            cells: vec![0; n as usize],
            hulls: Vec::new(),
            margin_m: 0.0,
        })
    }

    /// Whether `update` describes this mirror's grid.
    fn same_grid(&self, update: &MapUpdate) -> bool {
        self.rows == update.rows
            && self.cols == update.cols
            && self.resolution_m == update.resolution_m
            && self.origin == update.origin
    }

    /// Applies `update` to `mirror` (starting a new mirror when there is none or the grid
    /// changed). Every patch is checked before any is written: a bad update changes nothing.
    pub fn apply(mirror: &mut Option<Self>, update: &MapUpdate) -> Result<(), MapMirrorError> {
        // A new grid geometry needs a new mirror; check it can be made before anything else.
        let fresh = match mirror.as_ref() {
            Some(m) if m.same_grid(update) => None,
            _ => Some(Self::for_grid(update)?),
        };
        let (rows, cols) = (u64::from(update.rows), u64::from(update.cols));
        let decoded = update
            .patches
            .iter()
            .map(|p| {
                let fits = u64::from(p.row) + u64::from(p.rows) <= rows
                    && u64::from(p.col) + u64::from(p.cols) <= cols;
                if !fits {
                    return Err(MapMirrorError::OutOfGrid {
                        row: p.row,
                        col: p.col,
                        rows: p.rows,
                        cols: p.cols,
                    });
                }
                Ok((p, p.decode()?))
            })
            .collect::<Result<Vec<(&MapPatch, Vec<i8>)>, MapMirrorError>>()?;
        let hull_ok = update
            .hulls
            .iter()
            .flatten()
            .flatten()
            .all(|p| p.north_m.is_finite() && p.east_m.is_finite())
            && update.margin_m.is_finite();
        if !hull_ok {
            return Err(MapMirrorError::Hull);
        }
        // Everything checked: only now is anything written.
        let m = match (fresh, mirror) {
            (Some(made), slot) => slot.insert(made),
            (None, Some(m)) => m,
            (None, None) => {
                return Err(MapMirrorError::Grid {
                    rows: update.rows,
                    cols: update.cols,
                    resolution_m: update.resolution_m,
                });
            }
        };
        let width = m.cols as usize;
        for (p, cells) in decoded {
            for r in 0..p.rows as usize {
                let at = (p.row as usize + r) * width + p.col as usize;
                let from = r * p.cols as usize;
                m.cells[at..at + p.cols as usize]
                    .copy_from_slice(&cells[from..from + p.cols as usize]);
            }
        }
        if let Some(h) = &update.hulls {
            m.hulls = h.clone();
        }
        m.margin_m = update.margin_m;
        Ok(())
    }

    /// Everything known, as one update: every tile of `tile` × `tile` cells holding a known
    /// cell, `full` set, with the hulls.
    pub fn snapshot(&self, tile: u32) -> MapUpdate {
        let tile = tile.clamp(1, (MAP_PATCH_MAX_CELLS as f64).sqrt() as u32);
        let mut patches = Vec::new();
        let cols = self.cols as usize;
        for row in (0..self.rows).step_by(tile as usize) {
            for col in (0..self.cols).step_by(tile as usize) {
                let rows = tile.min(self.rows - row);
                let width = tile.min(self.cols - col);
                let mut cells = Vec::with_capacity((rows * width) as usize);
                for r in 0..rows as usize {
                    let at = (row as usize + r) * cols + col as usize;
                    cells.extend_from_slice(&self.cells[at..at + width as usize]);
                }
                if cells.iter().any(|c| *c != 0)
                    && let Ok(p) = MapPatch::encode(row, col, rows, width, &cells)
                {
                    patches.push(p);
                }
            }
        }
        MapUpdate {
            resolution_m: self.resolution_m,
            origin: self.origin,
            rows: self.rows,
            cols: self.cols,
            full: true,
            patches,
            hulls: Some(self.hulls.clone()),
            margin_m: self.margin_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn update(patches: Vec<MapPatch>) -> MapUpdate {
        MapUpdate {
            resolution_m: 0.5,
            origin: NorthEast {
                north_m: -10.0,
                east_m: -20.0,
            },
            rows: 40,
            cols: 80,
            full: false,
            patches,
            hulls: None,
            margin_m: 2.5,
        }
    }

    #[test]
    fn patches_land_where_they_say_and_a_snapshot_rebuilds_the_same_grid() {
        let mut m = None;
        let a = MapPatch::encode(2, 3, 2, 3, &[1, 2, 3, 4, 5, 6]).expect("valid");
        let b = MapPatch::encode(39, 70, 1, 10, &[-9; 10]).expect("valid");
        MapMirror::apply(&mut m, &update(vec![a, b])).expect("applies");
        let mirror = m.clone().expect("made");
        assert_eq!(mirror.cells[2 * 80 + 3..2 * 80 + 6], [1, 2, 3]);
        assert_eq!(mirror.cells[3 * 80 + 3..3 * 80 + 6], [4, 5, 6]);
        assert_eq!(mirror.cells[39 * 80 + 70..], [-9; 10]);
        assert_eq!(mirror.cells.iter().filter(|c| **c != 0).count(), 16);
        let snap = mirror.snapshot(32);
        assert!(snap.full && snap.patches.len() == 2, "{snap:?}");
        let mut again = None;
        MapMirror::apply(&mut again, &snap).expect("applies");
        assert_eq!(again.expect("made").cells, mirror.cells);
    }

    #[test]
    fn a_bad_update_changes_nothing() {
        let mut m = None;
        let good = MapPatch::encode(0, 0, 1, 2, &[7, 7]).expect("valid");
        MapMirror::apply(&mut m, &update(vec![good.clone()])).expect("applies");
        let before = m.clone();
        let outside = MapPatch::encode(39, 79, 1, 2, &[1, 1]).expect("valid");
        let mut corrupt = good.clone();
        corrupt.cells = "????".into();
        for bad in [
            update(vec![good.clone(), outside]),
            update(vec![good.clone(), corrupt.clone()]),
            MapUpdate {
                hulls: Some(vec![vec![NorthEast {
                    north_m: f64::NAN,
                    east_m: 0.0,
                }]]),
                ..update(vec![good.clone()])
            },
            MapUpdate {
                rows: 0,
                ..update(vec![])
            },
            // A new geometry with a bad patch: the old mirror stays.
            MapUpdate {
                resolution_m: 0.25,
                ..update(vec![corrupt.clone()])
            },
            MapUpdate {
                resolution_m: f64::INFINITY,
                ..update(vec![])
            },
        ] {
            assert!(MapMirror::apply(&mut m, &bad).is_err(), "{bad:?}");
            assert_eq!(m, before);
        }
        // A new grid geometry starts a new mirror.
        MapMirror::apply(
            &mut m,
            &MapUpdate {
                resolution_m: 0.25,
                ..update(vec![])
            },
        )
        .expect("applies");
        assert!(m.expect("made").cells.iter().all(|c| *c == 0));
    }
}
