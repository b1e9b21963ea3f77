//! Headless rendering: lattices of atoms and two-sided surface meshes to PNG, offscreen on
//! any wgpu adapter (Mesa's lavapipe included), with no window or display server.
//!
//! * [`Scene`]: a [`Lattice`] (a crystal repeated over cells, optional bonds, cells cut away
//!   and a [`TracedSurface`] through some of them),
//!   [`MeshItem`]s ([`SurfaceMesh`]es, placed, repeated, clipped, opaque or not) and
//!   [`Polylines`] (tubes: a cylinder per segment, a ball per point), drawn in a [`Style`]
//!   (Jmol colours and Cordero covalent radii, with per-element overrides).
//! * [`View`] and [`Camera`]: crystallographic view directions ("111", "-1 1 0"),
//!   orthographic or perspective, framed so the whole scene is visible.
//! * [`Renderer`]: pipelines made once per device; [`Renderer::upload`] puts a scene on the
//!   device once; [`Renderer::render`] draws it from any camera into an [`Image`], which
//!   [`Image::save`] writes a PNG or a JPEG atomically. Each render reports [`Timings`] per stage.
//!   [`Renderer::render_to`] draws the same image into an application's texture instead
//!   ([`RenderTarget`]: its view and format, and its depth buffer or the renderer's own),
//!   with nothing read back.
//! * [`default_scene_cut`]: what `cand-gpu render` draws, the CsCl-type lattice from the P
//!   surface's foci with the octant nearest the camera cut away and the P surface traced
//!   through the cut; [`default_scene`] the whole lattice; [`bench_default`] times them from
//!   model file to PNG.
//! * [`bonds`]: the bonds to draw for a cutoff, refused before the search when the device
//!   could not hold them.
//! * [`lines`]: polylines from an OBJ file's `v` and `l` records (a tiling's edges, as
//!   `cand-gpu tile` writes them).
//! * [`mod@reference`]: a CPU ray caster with the same camera, lighting and colours, the oracle
//!   for the tests.
//!
//! # How it draws
//! A lattice is ray cast by the lattice walk ([`LatticeDraw`]): one triangle covers the
//! target, and each pixel's ray walks the lattice's cells it crosses (a 3D DDA over the cell
//! grid, clipped to the box the basis reaches), testing only the basis spheres and bonds that
//! reach into each cell and stopping at the first cell whose far side lies beyond the nearest
//! hit. Its cost grows with the cells a ray crosses before it hits, not with the atoms: 10⁹
//! atoms cost about what 10⁶ do, in the same memory. The same walk traces a [`TracedSurface`]
//! from its field (sphere tracing with the bound on |∇φ| its periodic vector gives; no mesh)
//! and leaves out the cells of [`Lattice::cut`]. With 4× MSAA each sample sees its own nearest
//! hit: the central ray also finds the outlines within a pixel's sample spread and whatever
//! may come in front of its hit at another sample (where spheres, bonds and the surface meet);
//! there each sample's ray walks, and each sphere or bond is shaded once per pixel as the
//! impostors shade.
//!
//! Instanced drawing, when asked ([`LatticeDraw::Instanced`]) or for a basis that reaches over
//! more cells than the walk holds:
//! atoms are ray-cast sphere impostors: one screen-facing quad per atom, in front of its
//! sphere, and per pixel the exact ray–sphere hit, its normal and its depth (`frag_depth`).
//! Atom positions are computed on the device from the instance index (cell i, j, k and
//! basis site), so a lattice of any size needs only its basis in memory; draws are split
//! into blocks of at most [`MAX_INSTANCES_PER_DRAW`] instances. Bonds are ray-cast cylinders
//! drawn the same way, and so are the tubes of polylines: their balls and segments go through
//! the atoms' and bonds' pipelines as the sites and bonds of one cell, once, in the first
//! pass. Meshes are triangles, coloured by which side faces the camera: the
//! side their normals point to (the field's + side) in [`Style::plus_side`] (red, as in the
//! paper's Fig. 7) and the other in [`Style::minus_side`] (yellow).
//!
//! Lighting is Blinn–Phong in linear light with a light fixed to the camera. The depth cue
//! ([`DepthCue::Ssao`]) is a post pass over the depth buffer: screen-space ambient occlusion
//! (gaps, rims and deeper layers darken) and depth fog towards the background, as VMD's
//! depth cueing (the far side of the scene fades), which together make a million-atom
//! lattice read as 3D. Antialiasing is 4× MSAA; impostors write per-sample coverage, so
//! sphere outlines are smoothed like triangle edges ([`Antialias`]). The geometry targets
//! hold sRGB-encoded 8-bit values (one encode per fragment, not per sample: a software
//! rasteriser pays for each; BENCHMARKS.md), so MSAA and blending average encoded values.
//!
//! A software rasteriser pays for every fragment, so an opaque lattice seen from outside is
//! drawn in layers from its visible faces, and deeper blocks only where occlusion queries
//! show them visible (see [`plan`]): the picture is the same as drawing every atom. The
//! engine's [`crate::gpu::KernelForm`] says who reads the queries: in the software form (CPU
//! adapters) the host, after each layer, which costs a round trip per layer but stops as soon
//! as the rest is hidden; in the hardware form (GPUs) a kernel on the device, which turns
//! them into the instance counts of the next layer's indirect draws, so every layer goes in
//! one submission with no read-back between them. Both draw the same blocks.
//!
//! # Numerics
//! f32 on the device, positions relative to the scene's centre. Against [`mod@reference`] (f64)
//! the tests hold the per-pixel RMS difference under 2 of 255 levels, and 99% of pixels
//! within 8 levels (edges differ by antialiasing: the GPU shades once per pixel).

pub mod bonds;
mod culling;
mod default;
mod device_cull;
mod error;
mod geom;
pub mod lines;
mod output;
mod passes;
mod pipelines;
pub mod plan;
pub mod reference;
mod renderer;
mod scene;
#[cfg(test)]
mod shader_tests;
pub(crate) mod shaders;
mod style;
mod timings;
pub(crate) mod uniforms;
mod upload;
mod view;
mod walk;

pub use default::{
    bench_default, cut_octant, default_camera, default_scene, default_scene_cut, default_style, DEFAULT_CELLS,
    DEFAULT_MODEL, DEFAULT_PROJECTION, DEFAULT_RADIUS_SCALE, DEFAULT_VIEW, FOCI_RES,
};
pub use error::RenderError;
pub use output::{padded_row_bytes, Image, ImageFormat, JPEG_MAX_SIDE};
pub use renderer::{
    Antialias, LatticeDraw, RenderSettings, RenderTarget, Renderer, AO_MAX_PIXELS, MAX_INSTANCES_PER_DRAW, MAX_QUERIES,
};
pub use scene::{
    CellBox, ClipBox, Lattice, MeshItem, Polylines, Scene, SurfaceMesh, TracedSurface, FRAME_MARGIN, MAX_TRACED_TERMS,
};
pub use style::{
    covalent_radius, jmol_color, linear_to_srgb8, srgb_to_linear, Background, Color, DepthCue, Lighting, Style,
    UNKNOWN_COLOR, UNKNOWN_RADIUS,
};
pub use timings::{Progress, ProgressFn, Timings, REPORT_AFTER};
pub use upload::GpuScene;
pub use view::{Camera, Projection, View};
pub use walk::MAX_WALK_ENTRIES;
