//! Occlusion culling of a lattice for one camera: which blocks of cells each geometry pass
//! draws, in which order, which it tests with occlusion queries, and the uniform of each block
//! (see [`super::plan`] for the schedule of layers).

use glam::DVec3;

use super::geom::{frac_to_cart, reciprocal, v};
use super::plan::{self, Block, Face};
use super::renderer::{MAX_INSTANCES_PER_DRAW, MAX_QUERIES};
use super::uniforms;
use super::upload::LatticeInfo;
use super::view::Camera;

/// Which cells to draw, in which order, for one camera.
pub(super) struct Culling {
    pub(super) reps: [u32; 3],
    pub(super) faces: [Face; 3],
    /// Layer boundaries; empty when not culling (every cell in one layer).
    pub(super) schedule: Vec<u32>,
    pub(super) sites: u32,
    pub(super) bonds: u32,
    pub(super) cell: [[f64; 3]; 3],
    pub(super) origin: DVec3,
    pub(super) recip: [DVec3; 3],
    pub(super) extent_lo: DVec3,
    pub(super) extent_hi: DVec3,
    pub(super) camera: Camera,
    pub(super) edge: u32,
    pub(super) max_cells: u64,
}

impl Culling {
    pub(super) fn new(lattice: Option<&LatticeInfo>, camera: &Camera, enabled: bool) -> Culling {
        let Some(l) = lattice else {
            return Culling {
                reps: [0; 3],
                faces: [Face::Neither; 3],
                schedule: Vec::new(),
                sites: 0,
                bonds: 0,
                cell: [[0.0; 3]; 3],
                origin: DVec3::ZERO,
                recip: [DVec3::ZERO; 3],
                extent_lo: DVec3::ZERO,
                extent_hi: DVec3::ZERO,
                camera: *camera,
                edge: 1,
                max_cells: 1,
            };
        };
        let recip = reciprocal(&l.cell).unwrap_or([DVec3::ZERO; 3]);
        let faces = [0, 1, 2].map(|a| faces_seen(camera, &recip[a], l.origin, l.reps[a]));
        let cull = enabled && faces.iter().any(|&f| f != Face::Neither);
        let per_cell = l.sites.max(l.bonds).max(1) as u64;
        Culling {
            reps: l.reps,
            faces,
            schedule: if cull {
                plan::schedule(l.reps, faces)
            } else {
                Vec::new()
            },
            sites: l.sites,
            bonds: l.bonds,
            cell: l.cell,
            origin: l.origin,
            recip,
            extent_lo: l.extent_lo,
            extent_hi: l.extent_hi,
            camera: *camera,
            edge: plan::block_edge(l.reps),
            max_cells: (MAX_INSTANCES_PER_DRAW / per_cell).max(1),
        }
    }

    /// Layers in the schedule (1 without culling).
    pub(super) fn layers(&self) -> usize {
        self.schedule.len().saturating_sub(1).max(1)
    }

    /// The blocks drawn without a test: the outer layer, or everything.
    pub(super) fn first_layer(&self) -> Vec<Block> {
        if self.sites == 0 && self.bonds == 0 {
            return Vec::new();
        }
        let blocks = if self.schedule.len() < 2 {
            vec![Block::all(self.reps)]
        } else {
            plan::layer(self.reps, self.faces, self.schedule[0], self.schedule[1])
        };
        self.order(blocks.iter().flat_map(|b| b.split(u32::MAX, self.max_cells)).collect())
    }

    /// The occlusion boxes to test after pass `pass`: the box of every cell not yet drawn,
    /// then the blocks of the next layer, at most [`MAX_QUERIES`] in all; and the blocks
    /// past that many, to draw untested (which is always correct).
    pub(super) fn queries_after(&self, pass: usize) -> (Vec<Block>, Vec<Block>) {
        if self.schedule.len() < pass + 3 {
            return (Vec::new(), Vec::new());
        }
        let rest = plan::inner(self.reps, self.faces, self.schedule[pass + 1]);
        if rest.is_empty() {
            return (Vec::new(), Vec::new());
        }
        let next = plan::layer(self.reps, self.faces, self.schedule[pass + 1], self.schedule[pass + 2]);
        let mut tested = vec![rest];
        tested.extend(self.order(next.iter().flat_map(|b| b.split(self.edge, self.max_cells)).collect()));
        let untested = tested.split_off(tested.len().min(MAX_QUERIES as usize));
        (tested, untested)
    }

    /// `blocks` sorted front to back.
    pub(super) fn order(&self, mut blocks: Vec<Block>) -> Vec<Block> {
        let key = |b: &Block| {
            let c = [0, 1, 2].map(|a| (b.lo[a] + b.hi[a]) as f64 / 2.0);
            (self.origin + frac_to_cart(&self.cell, c) - v(self.camera.eye)).dot(v(self.camera.forward))
        };
        blocks.sort_by(|a, b| key(a).total_cmp(&key(b)));
        blocks
    }

    /// The uniform of block `b`: cells, their order (nearer first) and the box holding what
    /// they draw.
    pub(super) fn uniform(&self, b: Block) -> uniforms::Block {
        let mut flip = 0;
        for a in 0..3 {
            let high = if self.camera.is_perspective() {
                let eye = self.recip[a].dot(v(self.camera.eye) - self.origin);
                eye > (b.lo[a] + b.hi[a]) as f64 / 2.0
            } else {
                self.recip[a].dot(v(self.camera.forward)) < 0.0
            };
            if high {
                flip |= 1 << a;
            }
        }
        let d = b.dims();
        let lo = [0, 1, 2].map(|a| (b.lo[a] as f64 + self.extent_lo[a]) as f32);
        let hi = [0, 1, 2].map(|a| ((b.hi[a] as f64 - 1.0) + self.extent_hi[a]) as f32);
        uniforms::Block {
            lo: [b.lo[0], b.lo[1], b.lo[2], flip],
            dims: [d[0], d[1], d[2], self.sites],
            box_lo: [lo[0], lo[1], lo[2], 0.0],
            box_hi: [hi[0], hi[1], hi[2], 0.0],
        }
    }
}

/// The face of lattice axis `a` (reciprocal row `g`, `n` cells) that `camera` sees.
fn faces_seen(camera: &Camera, g: &DVec3, origin: DVec3, n: u32) -> Face {
    if camera.is_perspective() {
        let f = g.dot(v(camera.eye) - origin);
        if f < 0.0 {
            Face::Min
        } else if f > n as f64 {
            Face::Max
        } else {
            Face::Neither
        }
    } else {
        let s = -g.dot(v(camera.forward));
        let scale = g.length();
        if s > 1e-9 * scale {
            Face::Max
        } else if s < -1e-9 * scale {
            Face::Min
        } else {
            Face::Neither
        }
    }
}
