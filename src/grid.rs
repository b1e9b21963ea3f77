//! What is sampled and how it is split: [`Domain`], [`Tile`] and [`TilePlan`].
//!
//! A domain is `cells` periodic cells along each axis, sampled `res` times per cell edge.
//! Sample `(i, j, k)` sits at `(i / res[0], j / res[1], k / res[2])` in cell units, computed
//! from the integer index, so two tiles that share a sample compute the same number for it.
//! The far endpoint is excluded: the samples of a periodic field tile space exactly.

use std::fmt;

/// Cells × samples per cell, along x, y and z.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Domain {
    /// Periodic cells along each axis (each ≥ 1).
    pub cells: [u32; 3],
    /// Samples per cell edge along each axis (each ≥ 1).
    pub res: [u32; 3],
}

/// A domain that cannot be sampled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DomainError {
    /// A count of cells or samples is zero.
    #[error("{what} must be at least 1 along every axis (got {got:?})")]
    Zero {
        /// What is zero: cells or samples per cell.
        what: &'static str,
        /// The counts given.
        got: [u32; 3],
    },
    /// The sample count overflows what can be indexed.
    #[error("{samples} samples is too many to index: use fewer cells or a lower --res")]
    TooLarge {
        /// The samples asked for.
        samples: u128,
    },
}

impl Domain {
    /// A domain of `cells` cells, each sampled `res` times per edge.
    ///
    /// # Errors
    /// [`DomainError`] when a count is zero or the total does not fit in `u64`.
    pub fn new(cells: [u32; 3], res: [u32; 3]) -> Result<Self, DomainError> {
        if cells.contains(&0) {
            return Err(DomainError::Zero {
                what: "cells",
                got: cells,
            });
        }
        if res.contains(&0) {
            return Err(DomainError::Zero {
                what: "samples per cell (--res)",
                got: res,
            });
        }
        let d = Domain { cells, res };
        let samples: u128 = d.shape().iter().map(|&n| n as u128).product();
        if samples > (1u128 << 48) || d.shape().iter().any(|&n| n > u32::MAX as u64) {
            return Err(DomainError::TooLarge { samples });
        }
        Ok(d)
    }

    /// One cell sampled `res` times along each axis.
    pub fn cube(cells: u32, res: u32) -> Result<Self, DomainError> {
        Self::new([cells; 3], [res; 3])
    }

    /// Samples along x, y and z: `cells * res`.
    pub fn shape(&self) -> [u64; 3] {
        [0, 1, 2].map(|a| self.cells[a] as u64 * self.res[a] as u64)
    }

    /// Total number of samples.
    pub fn len(&self) -> u64 {
        self.shape().iter().product()
    }

    /// Never true: a valid domain holds at least one sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position of sample index `n` along `axis`, in cell units.
    #[inline]
    pub fn coord(&self, axis: usize, n: u64) -> f64 {
        n as f64 / self.res[axis] as f64
    }

    /// Position of sample `(i, j, k)` in cell units.
    pub fn point(&self, idx: [u64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|a| self.coord(a, idx[a]))
    }

    /// The whole domain as one tile.
    pub fn full_tile(&self) -> Tile {
        Tile {
            start: [0; 3],
            size: self.shape(),
        }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.shape();
        write!(
            f,
            "{}×{}×{} cells × {}×{}×{} samples per cell = {}×{}×{} samples",
            self.cells[0], self.cells[1], self.cells[2], self.res[0], self.res[1], self.res[2], s[0], s[1], s[2]
        )
    }
}

/// A box of samples `[start, start + size)` within a domain. Its values are stored in C
/// order (k fastest), like the whole field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tile {
    /// The global index of the tile's first sample along x, y, z.
    pub start: [u64; 3],
    /// Samples along x, y, z.
    pub size: [u64; 3],
}

impl Tile {
    /// Number of samples in the tile.
    pub fn len(&self) -> u64 {
        self.size.iter().product()
    }

    /// True when the tile holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Offset of local index `(i, j, k)` in the tile's C-order values.
    #[inline]
    pub fn local_offset(&self, i: u64, j: u64, k: u64) -> usize {
        ((i * self.size[1] + j) * self.size[2] + k) as usize
    }
}

/// A split of a domain into tiles of at most `max_samples` samples each.
///
/// Tiles are slabs across `slab_axis` (whole along the other two axes) as long as one layer
/// fits the budget; a layer too big for it is split along the next axes as well. Tiles are
/// listed in order of increasing `start` along the slab axis, so a writer that wants its file
/// in order gets it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TilePlan {
    /// The domain the tiles cover.
    pub domain: Domain,
    /// The tiles, in order.
    pub tiles: Vec<Tile>,
}

impl TilePlan {
    /// Plans tiles of at most `max_samples` samples (at least one sample), slabs across
    /// `slab_axis` (0 = x, 2 = z).
    pub fn new(domain: Domain, max_samples: u64, slab_axis: usize) -> Self {
        assert!(slab_axis < 3, "slab axis is 0, 1 or 2");
        let max = max_samples.max(1);
        let shape = domain.shape();
        // Axes from slowest to fastest varying within a tile: the slab axis first, then the
        // others in their C order.
        let others: Vec<usize> = (0..3).filter(|&a| a != slab_axis).collect();
        let order = [slab_axis, others[0], others[1]];
        // Choose per-axis chunk sizes: keep the fast axes whole while they fit.
        let mut chunk = shape;
        let mut budget = max;
        for &a in order.iter().rev() {
            if shape[a] <= budget {
                budget /= shape[a];
            } else {
                chunk[a] = budget.max(1);
                budget = 1;
            }
        }
        // Axes slower than a split axis are split into single layers.
        let mut split_seen = false;
        for &a in order.iter().rev() {
            if split_seen {
                chunk[a] = chunk[a].min(budget.max(1));
            }
            if chunk[a] < shape[a] {
                split_seen = true;
            }
        }
        let mut tiles = Vec::new();
        let steps = |a: usize| (0..shape[a]).step_by(chunk[a] as usize);
        for s0 in steps(order[0]) {
            for s1 in steps(order[1]) {
                for s2 in steps(order[2]) {
                    let mut start = [0u64; 3];
                    let mut size = [0u64; 3];
                    for (&a, s) in order.iter().zip([s0, s1, s2]) {
                        start[a] = s;
                        size[a] = chunk[a].min(shape[a] - s);
                    }
                    tiles.push(Tile { start, size });
                }
            }
        }
        TilePlan { domain, tiles }
    }

    /// Plans tiles whose `bytes_per_sample`-sized values fit `budget_bytes`.
    pub fn with_budget(domain: Domain, budget_bytes: u64, bytes_per_sample: u64, slab_axis: usize) -> Self {
        Self::new(domain, budget_bytes / bytes_per_sample.max(1), slab_axis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covers_exactly(plan: &TilePlan, max: u64) {
        let s = plan.domain.shape();
        let mut seen = vec![0u8; plan.domain.len() as usize];
        for t in &plan.tiles {
            assert!(t.len() <= max.max(1), "tile {t:?} over budget {max}");
            for i in 0..t.size[0] {
                for j in 0..t.size[1] {
                    for k in 0..t.size[2] {
                        let g = ((t.start[0] + i) * s[1] + t.start[1] + j) * s[2] + t.start[2] + k;
                        seen[g as usize] += 1;
                    }
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "every sample in exactly one tile");
    }

    #[test]
    fn plans_cover_every_sample_once() {
        for (cells, res) in [([1, 1, 1], [7, 5, 3]), ([2, 3, 1], [5, 4, 9]), ([1, 2, 3], [13, 1, 6])] {
            let d = Domain::new(cells, res).unwrap();
            for max in [1, 2, 7, 30, 64, 100, 1000, 10_000] {
                for axis in 0..3 {
                    covers_exactly(&TilePlan::new(d, max, axis), max);
                }
            }
        }
    }

    #[test]
    fn slabs_when_a_layer_fits() {
        let d = Domain::cube(1, 10).unwrap();
        let p = TilePlan::new(d, 250, 0);
        assert_eq!(p.tiles.len(), 5);
        assert!(p.tiles.iter().all(|t| t.size == [2, 10, 10]));
        let p = TilePlan::new(d, 250, 2);
        assert!(p.tiles.iter().all(|t| t.size == [10, 10, 2]));
    }

    #[test]
    fn sample_positions_come_from_integer_indices() {
        let d = Domain::new([3, 1, 2], [10, 7, 3]).unwrap();
        assert_eq!(d.shape(), [30, 7, 6]);
        assert_eq!(d.point([10, 7, 3]), [1.0, 1.0, 1.0]);
        assert_eq!(d.coord(0, 29), 2.9);
    }

    #[test]
    fn bad_domains_are_errors() {
        assert!(matches!(Domain::new([0, 1, 1], [4; 3]), Err(DomainError::Zero { .. })));
        assert!(matches!(Domain::new([1; 3], [4, 0, 4]), Err(DomainError::Zero { .. })));
        assert!(matches!(
            Domain::new([u32::MAX; 3], [u32::MAX; 3]),
            Err(DomainError::TooLarge { .. })
        ));
    }
}
