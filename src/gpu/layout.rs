//! Structs shared by host and device, `#[repr(C)]` and [`bytemuck::Pod`], mirrored in
//! `wgsl/eval.wgsl`. A test (`gpu::shader_tests`) holds their sizes and offsets equal to naga's
//! layout of the WGSL.

use bytemuck::{Pod, Zeroable};

use super::plan::{DispatchPlan, TileLayout};
use crate::grid::Domain;

/// The uniform that tells one dispatch which rows it covers (WGSL `struct Dispatch`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct Dispatch {
    /// First row of the coefficient window (tile-local row i·ny + j).
    pub row0: u32,
    /// One past the last row of this dispatch.
    pub row_end: u32,
    pub rows_per_wg: u32,
    pub k_blocks: u32,
    /// Workgroups dispatched along x, to linearise the workgroup id.
    pub wg_x: u32,
    /// vec4s per output row.
    pub pitch4: u32,
    /// Rows per x-layer of the tile (its size along y).
    pub ny: u32,
    /// vec4 pairs per group in the z table.
    pub ez_stride: u32,
    /// The tile's first sample, in domain indices.
    pub start: [u32; 3],
    pub _pad0: u32,
    /// Samples per cell along each axis.
    pub res: [u32; 3],
    pub _pad1: u32,
}

impl Dispatch {
    /// The uniform for dispatch `d` of `layout` over `domain`.
    pub fn new(d: &DispatchPlan, layout: &TileLayout, domain: &Domain) -> Self {
        let t = &layout.tile;
        Dispatch {
            row0: d.row0,
            row_end: d.row_end,
            rows_per_wg: d.rows_per_workgroup,
            k_blocks: d.k_blocks,
            wg_x: d.groups[0],
            pitch4: layout.pitch4,
            ny: t.size[1] as u32,
            ez_stride: layout.ez_stride,
            // Domain axes hold at most u32::MAX samples (Domain::new checks), so starts fit.
            start: t.start.map(|s| s as u32),
            _pad0: 0,
            res: domain.res,
            _pad1: 0,
        }
    }
}
