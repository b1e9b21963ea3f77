//! Structs shared by host and device, `#[repr(C)]` and [`bytemuck::Pod`], and how each view
//! fills them (the frame, the meshes' copy order), mirrored in
//! `wgsl/render_common.wgsl` and `wgsl/render_post.wgsl`. A test (`gpu::shader_tests`)
//! holds their sizes and offsets equal to naga's layout of the WGSL in every variant.

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3};

use super::geom::{normalize, v};
use super::plan::Tile;
use super::renderer::RenderSettings;
use super::upload::GpuScene;
use super::view::Camera;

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
    /// The first cell cut away (xyz).
    pub cut_lo: [i32; 4],
    /// One past the last (xyz).
    pub cut_hi: [i32; 4],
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

/// The lattice walk's camera and cell grid (WGSL `struct Walk`, `wgsl/render_lattice.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Walk {
    /// View space to world space relative to the scene centre (column-major).
    pub to_world: [[f32; 4]; 4],
    /// Rows of the inverse cell matrix (xyz each).
    pub to_frac: [[f32; 4]; 3],
    /// The walk's first cell (xyz).
    pub lo: [i32; 4],
    /// One past its last cell (xyz).
    pub hi: [i32; 4],
    /// The first cell whose every item belongs to the lattice (xyz).
    pub inner_lo: [i32; 4],
    /// One past the last such cell (xyz).
    pub inner_hi: [i32; 4],
    /// The first cell that an item of a cut cell reaches (xyz).
    pub near_cut_lo: [i32; 4],
    /// One past the last (xyz).
    pub near_cut_hi: [i32; 4],
    /// The first cell cut away (xyz).
    pub cut_lo: [i32; 4],
    /// One past the last (xyz).
    pub cut_hi: [i32; 4],
    /// The first cell of the traced surface (xyz).
    pub surface_lo: [i32; 4],
    /// One past its last (xyz).
    pub surface_hi: [i32; 4],
    /// The traced surface's level (x), bound on |∇φ| (y) and stopping distance (z).
    pub trace: [f32; 4],
    /// Linear RGB of its + side.
    pub plus: [f32; 4],
    /// Linear RGB of its − side.
    pub minus: [f32; 4],
    /// Spheres that reach into a cell (x), bond entries (y), the most cells a ray visits (z),
    /// the traced surface's terms (w).
    pub counts: [u32; 4],
    /// How far apart a pixel's sample rays can be, per unit of distance or outright (x);
    /// 1 where spheres may meet each other or the traced surface, else 0 (y).
    pub spread: [f32; 4],
}

/// A sphere of the lattice walk (WGSL `struct WalkSphere`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct WalkSphere {
    /// Centre relative to the walked cell's corner (xyz), radius (w).
    pub centre: [f32; 4],
    /// Offset from the walked cell to the cell holding the atom (xyz), basis site (w).
    pub at: [i32; 4],
}

/// A bond of the lattice walk (WGSL `struct WalkBond`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct WalkBond {
    /// Start of the part outside the atoms' spheres, relative to the walked cell's corner
    /// (xyz), radius (w).
    pub a: [f32; 4],
    /// Its end (xyz), and the fraction along it where the colours change (w).
    pub b: [f32; 4],
    /// Offset from the walked cell to the cell holding the bond (xyz), basis bond (w).
    pub at: [i32; 4],
    /// Offset from the walked cell to the cell of the bond's far atom (xyz).
    pub far: [i32; 4],
}

/// A term of a traced surface (WGSL `struct TraceTerm`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct TraceTerm {
    /// The wave vector in world units (xyz) and the amplitude (w).
    pub k: [f32; 4],
    /// The phase (x).
    pub p: [f32; 4],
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

/// Sets each mesh's copy order for this view: near copies first for opaque meshes (fewer
/// shaded fragments), far first for transparent ones (correct blending).
pub(super) fn write_mesh_uniforms(queue: &wgpu::Queue, scene: &GpuScene, camera: &Camera, transparent: bool) {
    if scene.mesh_uniforms.is_empty() {
        return;
    }
    let stride = scene.mesh_stride as usize;
    let mut bytes = vec![0u8; stride * scene.mesh_uniforms.len()];
    for (i, u) in scene.mesh_uniforms.iter().enumerate() {
        let mut u = *u;
        let cell = u.cell.map(|c| glam::Vec4::from_array(c).truncate().as_dvec3());
        // Copies along +cell[a] come nearer the camera when the camera looks against it.
        u.repeat[3] = (0..3)
            .filter(|&a| (cell[a].dot(v(camera.forward)) < 0.0) != transparent)
            .map(|a| 1 << a)
            .sum();
        bytes[i * stride..i * stride + std::mem::size_of::<Mesh>()].copy_from_slice(bytemuck::bytes_of(&u));
    }
    queue.write_buffer(&scene.mesh_params, 0, &bytes);
}

/// The frame uniform of `tile` for `camera`: matrices (the tile's part of the view), lens,
/// depth range, lighting and the lattice.
pub(super) fn frame_uniform(
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    tile: &Tile,
    ss: u32,
) -> Frame {
    let aspect = settings.width as f64 / settings.height as f64;
    let (w, h) = (settings.width as f64, settings.height as f64);
    // The tile's part of the full view, as a scale and shift of clip-space x and y.
    let (x0, x1) = (tile.rx as f64, tile.rx as f64 + tile.rw as f64);
    let (y0, y1) = (tile.ry as f64, tile.ry as f64 + tile.rh as f64);
    let (nx0, nx1) = (2.0 * x0 / w - 1.0, 2.0 * x1 / w - 1.0);
    let (ny0, ny1) = (1.0 - 2.0 * y0 / h, 1.0 - 2.0 * y1 / h);
    let (sx, sy) = (2.0 / (nx1 - nx0), 2.0 / (ny0 - ny1));
    let (cx, cy) = ((nx0 + nx1) / 2.0, (ny0 + ny1) / 2.0);
    let window = DMat4::from_cols_array_2d(&[
        [sx, 0.0, 0.0, 0.0],
        [0.0, sy, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [-sx * cx, -sy * cy, 0.0, 1.0],
    ]);
    let proj = window * DMat4::from_cols_array_2d(&camera.projection_matrix(aspect));
    let [hx, hy] = camera.half_extent(aspect);
    let l = &scene.lighting;
    let light = normalize(v(l.direction.map(f64::from))).unwrap_or(DVec3::Z);
    let (cell, origin, reps, bonds) = match &scene.lattice {
        Some(lat) => (
            lat.cell.map(v),
            lat.origin - scene.centre,
            [lat.reps[0], lat.reps[1], lat.reps[2], lat.sites],
            lat.bonds,
        ),
        None => ([DVec3::ZERO; 3], DVec3::ZERO, [0; 4], 0),
    };
    let v4 = |v: DVec3| v.as_vec3().extend(0.0).to_array();
    let none = super::scene::CellBox { lo: [0; 3], hi: [0; 3] };
    let cut = scene.lattice.as_ref().and_then(|l| l.cut).unwrap_or(none);
    Frame {
        view: DMat4::from_cols_array_2d(&camera.view_matrix(scene.centre.to_array()))
            .as_mat4()
            .to_cols_array_2d(),
        proj: proj.as_mat4().to_cols_array_2d(),
        viewport: [
            (w * ss as f64) as f32,
            (h * ss as f64) as f32,
            (tile.rx * ss as i64) as f32,
            (tile.ry * ss as i64) as f32,
        ],
        lens: [
            hx as f32,
            hy as f32,
            if camera.is_perspective() { 1.0 } else { 0.0 },
            0.0,
        ],
        depth: [camera.near as f32, camera.far as f32, 0.0, 0.0],
        light: v4(light),
        material: [l.ambient, l.diffuse, l.specular, l.shininess],
        cell: cell.map(v4),
        origin: v4(origin),
        reps,
        counts: [bonds, 0, 0, 0],
        cut_lo: [cut.lo[0] as i32, cut.lo[1] as i32, cut.lo[2] as i32, 0],
        cut_hi: [cut.hi[0] as i32, cut.hi[1] as i32, cut.hi[2] as i32, 0],
    }
}

/// The frame of the scene's lines: `frame`'s camera and lighting, with the lattice replaced by
/// one cell at the scene's centre that holds `balls` sites and `segments` bonds (their
/// positions are relative to the centre already), so that the atoms' and bonds' pipelines
/// draw them as they are.
pub(super) fn line_frame(frame: &Frame, balls: u32, segments: u32) -> Frame {
    Frame {
        cell: [[0.0; 4]; 3],
        origin: [0.0; 4],
        reps: [1, 1, 1, balls],
        counts: [segments, 0, 0, 0],
        cut_lo: [0; 4],
        cut_hi: [0; 4],
        ..*frame
    }
}

/// The block of the lines' draws: the one cell of [`line_frame`], `balls` items.
pub(super) fn line_block(balls: u32) -> Block {
    Block {
        lo: [0; 4],
        dims: [1, 1, 1, balls],
        box_lo: [0.0; 4],
        box_hi: [0.0; 4],
    }
}
