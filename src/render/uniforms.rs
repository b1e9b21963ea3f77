//! Structs shared by host and device, `#[repr(C)]` and [`bytemuck::Pod`], mirrored in
//! `wgsl/render_common.wgsl` and `wgsl/render_post.wgsl`. A test (`gpu::shader_tests`)
//! holds their sizes and offsets equal to naga's layout of the WGSL in every variant.

use bytemuck::{Pod, Zeroable};

/// Per tile: camera, lens, light and the lattice (WGSL `struct Frame`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Frame {
    /// World (relative to the scene centre) → view.
    pub view: [[f32; 4]; 4],
    /// View → clip, narrowed to the tile.
    pub proj: [[f32; 4]; 4],
    /// Full image size in render pixels (x, y), and the tile's first render pixel (z, w).
    pub viewport: [f32; 4],
    /// Half-extents of the view (x, y; at unit distance for perspective), 1 for perspective (z).
    pub lens: [f32; 4],
    /// Near and far distances (x, y).
    pub depth: [f32; 4],
    /// Unit direction towards the light, view space (xyz).
    pub light: [f32; 4],
    /// Ambient, diffuse, specular, shininess.
    pub material: [f32; 4],
    /// The unit cell's vectors a, b, c (xyz).
    pub cell: [[f32; 4]; 3],
    /// The corner of cell (0, 0, 0), relative to the scene centre (xyz).
    pub origin: [f32; 4],
    /// Cells along a, b, c, and sites per cell.
    pub reps: [u32; 4],
    /// Bonds per cell (x).
    pub counts: [u32; 4],
}

/// Per draw (a dynamic uniform offset): which block of cells, in which order, and for
/// occlusion queries its bounding box (WGSL `struct Block`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Block {
    /// First cell (xyz) and, in w, a bit per axis that counts that axis from its high end
    /// (front to back).
    pub lo: [u32; 4],
    /// Cells along each axis (xyz) and items per cell (w: sites, or bonds).
    pub dims: [u32; 4],
    /// Occlusion box, in cells from the origin: low corner (xyz).
    pub box_lo: [f32; 4],
    /// High corner (xyz).
    pub box_hi: [f32; 4],
}

/// One basis site (WGSL `struct Site`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Site {
    /// Cartesian offset within its cell.
    pub pos: [f32; 3],
    /// Drawn radius.
    pub radius: f32,
    /// Linear RGB (a unused).
    pub color: [f32; 4],
}

/// One basis bond (WGSL `struct BondItem`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Bond {
    /// Start (site i) within its cell.
    pub a: [f32; 3],
    /// Cylinder radius.
    pub radius: f32,
    /// End (site j, shifted), relative to the same cell.
    pub b: [f32; 3],
    /// Padding to the WGSL layout.
    pub _pad: f32,
    /// Linear RGB of the half at `a`.
    pub color_a: [f32; 4],
    /// Linear RGB of the half at `b`.
    pub color_b: [f32; 4],
    /// The cell shift to site j's cell (xyz).
    pub shift: [i32; 4],
}

/// One mesh item (a dynamic uniform offset; WGSL `struct MeshParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Mesh {
    /// Translation of the first copy, relative to the scene centre (xyz).
    pub origin: [f32; 4],
    /// The vectors the copies step along (xyz each).
    pub cell: [[f32; 4]; 3],
    /// Copies along each axis (xyz), and in w the axes to count from the high end.
    pub repeat: [u32; 4],
    /// Rows: world (relative to `clip_origin`) → fractional coordinates of the clip box.
    pub clip: [[f32; 4]; 3],
    /// The clip box's corner relative to `origin` (xyz).
    pub clip_origin: [f32; 4],
    /// Linear RGB of the + side, and opacity (w).
    pub plus: [f32; 4],
    /// Linear RGB of the − side.
    pub minus: [f32; 4],
    /// Clip on (x ≠ 0).
    pub flags: [u32; 4],
}

/// The post pass (WGSL `struct Post`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Post {
    /// Full image size in render pixels (x, y); the tile's first render pixel (z, w).
    pub viewport: [f32; 4],
    /// As [`Frame::lens`].
    pub lens: [f32; 4],
    /// Near and far distances, and the range (first, last) of scene depths for fog.
    pub depth: [f32; 4],
    /// Occlusion radius (scene units), occlusion strength, fog.
    pub cue: [f32; 4],
    /// Background in linear RGB, and its alpha (0 for transparent).
    pub background: [f32; 4],
    /// Depth cue on (x), most pixels of the occlusion radius (y).
    pub flags: [u32; 4],
}
