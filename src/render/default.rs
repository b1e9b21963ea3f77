//! The default scene: the CsCl-type lattice that the P surface's foci give (the paper's
//! Fig. 14 with two species: Cs at the cell centres, Cl at the corners), 80×80×80 cells =
//! 1,024,000 atoms; [`default_scene_cut`] cuts away the octant nearest the camera and traces
//! the P surface through every cell of the cut (what `cand-gpu render` draws), and
//! [`default_scene`] shows the whole lattice with an optional one-cell mesh of the surface at
//! the corner nearest the camera. [`bench_default`] times them from model file to PNG.
//!
//! # Passing in the P surface
//! The renderer does not depend on the mesh module. Mesh one cell of the model's field and
//! convert (positions are already in Å, normals point to the + side):
//!
//! ```ignore
//! use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher};
//! let model = cand_gpu::Model::from_toml(cand_gpu::render::DEFAULT_MODEL, "default scene")?;
//! let m = Mesher::new(&model, cand_gpu::Domain::cube(1, 32)?, MeshOptions::new(MeshKind::Surface))?.mesh()?;
//! let p_mesh = cand_gpu::render::SurfaceMesh {
//!     positions: m.positions,
//!     normals: m.normals,
//!     indices: m.triangles.into_iter().flatten().collect(),
//! };
//! let view = cand_gpu::render::View::parse(cand_gpu::render::DEFAULT_VIEW)?;
//! let scene = cand_gpu::render::default_scene(80, Some(p_mesh), &view)?;
//! let camera = cand_gpu::render::default_camera(&scene, &view, 1920, 1080)?;
//! ```

use std::path::Path;
use std::time::Instant;

use super::error::RenderError;
use super::geom::frac_to_cart;
use super::renderer::{RenderSettings, Renderer};
use super::scene::{CellBox, ClipBox, Lattice, MeshItem, Scene, SurfaceMesh, TracedSurface};
use super::style::Style;
use super::timings::Timings;
use super::view::{Camera, Projection, View};
use crate::gpu::Engine;
use crate::model::Expr;
use crate::Model;

/// The model of the default scene.
pub const DEFAULT_MODEL: &str = "[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\ncell = 4.12\n\
                                 [atoms]\nmethod = \"foci\"\nspecies = { max = \"Cs\", min = \"Cl\" }\n";
/// Cells along each axis of the default scene.
pub const DEFAULT_CELLS: u32 = 80;
/// The default view: a corner of the lattice, its three faces foreshortened differently;
/// the two side faces end in Cl layers and the top in Cs, so both species show.
pub const DEFAULT_VIEW: &str = "-4 -3 2";
/// Samples per cell edge of the foci search.
pub const FOCI_RES: u32 = 32;
/// The default scene's camera lens.
pub const DEFAULT_PROJECTION: Projection = Projection::Perspective { fov_y: 30.0 };

/// The CsCl-type lattice of [`DEFAULT_MODEL`] over `cells`³ cells (Cs at the cell centres,
/// Cl at the corners), with `p_mesh` (one cell of the P surface, in Å from the cell's corner;
/// see the module docs for how to make it) shown over one cell centred on the Cl at the
/// lattice corner nearest the camera for `view`.
///
/// # Errors
/// [`RenderError::Scene`] if the model or its foci search fails (neither should).
pub fn default_scene(cells: u32, p_mesh: Option<SurfaceMesh>, view: &View) -> Result<Scene, RenderError> {
    let model = Model::from_toml(DEFAULT_MODEL, "the default scene").map_err(|e| RenderError::Scene(e.to_string()))?;
    scene_of(&model, cells, p_mesh, view)
}

/// What `cand-gpu render` draws without a model file: the lattice of [`default_scene`] over
/// `cells`³ cells with the octant nearest the camera for `view` cut away ([`cut_octant`]),
/// and the P surface the atoms are the foci of running through every cell of the cut, traced
/// from its field (a [`TracedSurface`]: no mesh).
///
/// # Errors
/// As [`default_scene`].
pub fn default_scene_cut(cells: u32, view: &View) -> Result<Scene, RenderError> {
    let model = Model::from_toml(DEFAULT_MODEL, "the default scene").map_err(|e| RenderError::Scene(e.to_string()))?;
    cut_scene_of(&model, cells, view)
}

fn cut_scene_of(model: &Model, cells: u32, view: &View) -> Result<Scene, RenderError> {
    let mut scene = scene_of(model, cells, None, view)?;
    let Expr::Surface(i) = model.phi else {
        return Err(RenderError::Scene(
            "the default model's field is not one surface".to_string(),
        ));
    };
    let mut surface = model.surfaces[i].clone();
    surface.level += model.level;
    let octant = cut_octant(cells, view);
    if let Some(l) = scene.lattice.as_mut() {
        l.cut = Some(octant);
        l.surface = Some(TracedSurface { surface, cells: octant });
    }
    Ok(scene)
}

fn scene_of(model: &Model, cells: u32, p_mesh: Option<SurfaceMesh>, view: &View) -> Result<Scene, RenderError> {
    let (crystal, _) = crate::atoms::build::crystal(model, FOCI_RES).map_err(|e| RenderError::Scene(e.to_string()))?;
    let cell = crystal.cell;
    let lattice = Lattice::new(crystal, [cells; 3]);
    let meshes = p_mesh
        .map(|mesh| {
            // The lattice point (a Cl site) at the corner nearest the camera, and one cell of
            // the surface centred on it: the surface's chamber round that Cl, half outside the
            // lattice where nothing hides it. Eight copies of the one-cell mesh cover the
            // window; the clip box cuts it out.
            let corner: [f64; 3] = [0, 1, 2].map(|a| match view.uvw[a].partial_cmp(&0.0) {
                Some(std::cmp::Ordering::Greater) => cells.saturating_sub(1) as f64,
                Some(std::cmp::Ordering::Less) => 0.0,
                _ => (cells / 2) as f64,
            });
            let at = |shift: f64| frac_to_cart(&cell, corner.map(|c| c + shift)).to_array();
            vec![MeshItem {
                mesh,
                cell,
                origin: at(-1.0),
                repeat: [2, 2, 2],
                clip: Some(ClipBox {
                    origin: at(-0.5),
                    edges: cell,
                }),
                // Translucent, as the paper's Fig. 14 draws atoms enclosed by their surfaces.
                opacity: DEFAULT_MESH_OPACITY,
            }]
        })
        .unwrap_or_default();
    Ok(Scene {
        lattice: Some(lattice),
        meshes,
        lines: Vec::new(),
        style: default_style(),
    })
}

/// The octant of a `cells`³ lattice nearest the camera for `view`: half the cells along each
/// axis, on the side the camera looks from (all of them along an axis the view is normal to).
pub fn cut_octant(cells: u32, view: &View) -> CellBox {
    let half = cells / 2;
    let (lo, hi): (Vec<u32>, Vec<u32>) = (0..3)
        .map(|a| match view.uvw[a].partial_cmp(&0.0) {
            Some(std::cmp::Ordering::Greater) => (half, cells),
            Some(std::cmp::Ordering::Less) => (0, cells - half),
            _ => (0, cells),
        })
        .unzip();
    CellBox {
        lo: [lo[0], lo[1], lo[2]],
        hi: [hi[0], hi[1], hi[2]],
    }
}

/// The default scene's style: covalent radii × [`DEFAULT_RADIUS_SCALE`], so the Cs spheres
/// nearly touch and the lattice reads as a solid block, with Cl showing in the hollows.
pub fn default_style() -> Style {
    Style {
        radius_scale: DEFAULT_RADIUS_SCALE,
        ..Style::default()
    }
}

/// Opacity of the default scene's P surface.
pub const DEFAULT_MESH_OPACITY: f32 = 0.6;

/// Factor on covalent radii in the default scene.
pub const DEFAULT_RADIUS_SCALE: f64 = 0.8;

/// The default camera for `scene` seen along `view` in a `width` × `height` image.
///
/// # Errors
/// As [`Scene::camera`].
pub fn default_camera(scene: &Scene, view: &View, width: u32, height: u32) -> Result<Camera, RenderError> {
    scene.camera(view, DEFAULT_PROJECTION, width, height)
}

/// Times the default scene at `width` × `height` from the model file's text to the PNG at
/// `out`: parse, foci search, scene, pipelines, upload, render (plan, draw, post, readback)
/// and PNG (encode and write). Device creation is the caller's (`Engine::new`), to be timed
/// beside it. Without `p_mesh` the scene is [`default_scene_cut`]'s, what `cand-gpu render`
/// draws; with it, [`default_scene`]'s lattice and that one-cell mesh.
///
/// # Errors
/// Any [`RenderError`] of the stages.
pub fn bench_default(
    engine: &Engine,
    width: u32,
    height: u32,
    cells: u32,
    p_mesh: Option<SurfaceMesh>,
    out: &Path,
) -> Result<Timings, RenderError> {
    let mut t = Timings::default();
    let view = View::parse(DEFAULT_VIEW)?;
    let model = t
        .time("model", || Model::from_toml(DEFAULT_MODEL, "the default scene"))
        .map_err(|e| RenderError::Scene(e.to_string()))?;
    let scene = t.time("crystal + scene", || match p_mesh {
        Some(mesh) => scene_of(&model, cells, Some(mesh), &view),
        None => cut_scene_of(&model, cells, &view),
    })?;
    let mut renderer = t.time("pipelines", || Renderer::new(engine))?;
    let gpu = t.time("upload", || renderer.upload(&scene))?;
    let camera = default_camera(&scene, &view, width, height)?;
    let (image, rt) = renderer.render(&gpu, &camera, &RenderSettings::new(width, height))?;
    t.merge(&rt);
    let start = Instant::now();
    image.save_png(out)?;
    t.add("png", start.elapsed());
    Ok(t)
}
