//! Lattice planes from a tile source, slab after slab: what marching cubes reads on the host.

use super::{slab_planes, Backend, Cpu, MeshField};
use crate::grid::Tile;
use crate::stream::TileSource;
use crate::Error;
use rayon::prelude::*;

/// Reads planes of lattice points `[0, shape]` along y and z from a tile source.
pub(crate) struct Planes<'a> {
    pub source: &'a dyn TileSource,
    pub shape: [u64; 3],
    /// Lattice point `shape` is sample 0 (periodic field); otherwise the source's domain
    /// reaches one sample beyond `shape`.
    pub wrap: bool,
}

impl Planes<'_> {
    /// Fills `out` with planes `x .. x + n` (`n · (ny + 1) · (nz + 1)` values).
    pub fn fill(&self, x: u64, n: usize, out: &mut [f32], tmp: &mut Vec<f32>) -> Result<(), Error> {
        let [sx, sy, sz] = self.shape;
        let (py, pz) = (sy as usize + 1, sz as usize + 1);
        debug_assert_eq!(out.len(), n * py * pz);
        if n == 0 {
            return Ok(());
        }
        if !self.wrap {
            let tile = Tile {
                start: [x, 0, 0],
                size: [n as u64, sy + 1, sz + 1],
            };
            return self.source.eval_tile(&tile, out);
        }
        // Planes below sx come straight from the source; plane sx is plane 0 again.
        let direct = (sx.min(x + n as u64).saturating_sub(x)) as usize;
        let mut scatter = |from_x: u64, count: usize, first_out: usize| -> Result<(), Error> {
            let tile = Tile {
                start: [from_x, 0, 0],
                size: [count as u64, sy, sz],
            };
            tmp.resize(tile.len() as usize, 0.0);
            self.source.eval_tile(&tile, tmp)?;
            let (ny, nz) = (sy as usize, sz as usize);
            let dst = &mut out[first_out * py * pz..(first_out + count) * py * pz];
            dst.par_chunks_mut(py * pz)
                .zip(tmp.par_chunks(ny * nz))
                .for_each(|(d, s)| {
                    for j in 0..ny {
                        d[j * pz..j * pz + nz].copy_from_slice(&s[j * nz..(j + 1) * nz]);
                        d[j * pz + nz] = s[j * nz];
                    }
                    let (head, tail) = d.split_at_mut(ny * pz);
                    tail.copy_from_slice(&head[..pz]);
                });
            Ok(())
        };
        if direct > 0 {
            scatter(x, direct, 0)?;
        }
        if direct < n {
            debug_assert_eq!(direct + 1, n, "only plane sx wraps");
            scatter(0, 1, direct)?;
        }
        Ok(())
    }
}

/// Planes of cubes in a slab whose samples, held on the host, stay within `max_samples`: at
/// least one, at most the mesh's.
pub(crate) fn host_cubes(shape: [u64; 3], max_samples: u64) -> u64 {
    (max_samples / plane_len(shape) as u64)
        .saturating_sub(1)
        .clamp(1, shape[0].max(1))
}

/// The values of one lattice plane: `(ny + 1) · (nz + 1)`.
pub(crate) fn plane_len(shape: [u64; 3]) -> usize {
    ((shape[1] + 1) * (shape[2] + 1)) as usize
}

/// A field's lattice planes in host memory, slab after slab: the plane two slabs share is
/// carried over, not sampled again.
pub(crate) struct HostPlanes<'a> {
    source: Source<'a>,
    wrap: bool,
    /// The last slab's samples, and the x of its last plane.
    pub values: Vec<f32>,
    last: Option<u64>,
    tmp: Vec<f32>,
}

/// A sampler the marcher made (the model's field) or one it was lent.
pub(crate) enum Source<'a> {
    Owned(Box<dyn TileSource>),
    Lent(&'a dyn TileSource),
}

impl<'a> HostPlanes<'a> {
    /// The host source of `field`: the CPU evaluator of a model's field, or the field given.
    pub fn source(cpu: &Cpu, field: MeshField<'a>) -> Result<(Source<'a>, bool), Error> {
        Ok(match field {
            MeshField::Model {
                expr,
                surfaces,
                domain,
                wrap,
            } => (Source::Owned(cpu.sampler(expr, surfaces, domain)?), wrap),
            MeshField::Host { source, wrap } => (Source::Lent(source), wrap),
        })
    }

    pub fn new(source: Source<'a>, wrap: bool) -> Self {
        HostPlanes {
            source,
            wrap,
            values: Vec::new(),
            last: None,
            tmp: Vec::new(),
        }
    }

    /// Fills [`values`](Self::values) with lattice planes `x0 ..= x1` of a mesh of `shape`.
    pub fn fill(&mut self, x0: u64, x1: u64, shape: [u64; 3]) -> Result<(), Error> {
        let plane = plane_len(shape);
        let planes = slab_planes(x0, x1);
        let carried = usize::from(self.last == Some(x0) && self.values.len() >= plane);
        if carried == 1 {
            let last = self.values.len() - plane;
            self.values.copy_within(last.., 0);
        }
        self.values.resize(planes * plane, 0.0);
        let source: &dyn TileSource = match &self.source {
            Source::Owned(s) => s.as_ref(),
            Source::Lent(s) => *s,
        };
        let result = Planes {
            source,
            shape,
            wrap: self.wrap,
        }
        .fill(
            x0 + carried as u64,
            planes - carried,
            &mut self.values[carried * plane..],
            &mut self.tmp,
        );
        self.last = result.is_ok().then_some(x1);
        result
    }
}
