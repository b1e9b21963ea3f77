//! `cand-gpu render`: a model (or, with no file, the default scene) as a PNG, offscreen.

use super::args::{triple, Common};
use super::progress::Stage;
use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher};
use cand_gpu::output::check_paths;
use cand_gpu::render::bonds::{lattice_bonds, max_bonds_per_cell, MAX_BONDS_CPU};
use cand_gpu::render::{
    default_camera, default_scene, Background, ClipBox, Color, ImageFormat, Lattice, MeshItem, Projection, RenderError,
    RenderSettings, Renderer, Scene, SurfaceMesh, View, DEFAULT_CELLS, DEFAULT_MODEL, DEFAULT_VIEW,
};
use cand_gpu::{budget, Domain, Model};
use std::path::PathBuf;
use std::time::Instant;

/// Samples per cell edge of the search for a model's sites.
const SEARCH_RES: u32 = 32;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML). Without one: the CsCl-type lattice from the P surface's foci,
    /// 80×80×80 cells (1,024,000 atoms), with one cell's P surface.
    pub file: Option<PathBuf>,
    /// The image to write: .png, or .jpg/.jpeg (JPEG, which has no transparent background).
    #[arg(long, short, default_value = "cand.png")]
    pub output: PathBuf,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1920x1080", value_parser = size)]
    pub size: (u32, u32),
    /// View direction [uvw] in the cell's basis, e.g. 111, 001, "1 1 0", "-1 1 0"; default "-4 -3 2".
    #[arg(long)]
    pub view: Option<String>,
    /// Cells to show: the lattice of an [atoms] section (cells of the crystal, the period of
    /// its sites, which `atoms` prints), or the surface of a model without one.
    #[arg(long, value_parser = triple, value_name = "N|N1,N2,N3")]
    pub cells: Option<[u32; 3]>,
    /// Samples per cell edge for the surface mesh.
    #[arg(long, default_value_t = 48)]
    pub res: u32,
    /// Orthographic instead of perspective projection.
    #[arg(long)]
    pub ortho: bool,
    /// Background: white, black, transparent or #rrggbb.
    #[arg(long, default_value = "white", value_parser = background)]
    pub background: Background,
    /// Leave the surface out (for a model with an [atoms] section).
    #[arg(long)]
    pub no_surface: bool,
    /// Cells of the model's surface drawn with the lattice of a model file's [atoms] section,
    /// from the lattice's corner (default: one); e.g. the same as --cells, when the crystal's
    /// cell is the model's, to show the surface through every atom it carries.
    #[arg(long, value_parser = triple, value_name = "N|N1,N2,N3", conflicts_with = "no_surface")]
    pub surface_cells: Option<[u32; 3]>,
    /// Draw bonds as cylinders between atoms closer than CUTOFF Å (as `cand-gpu atoms --bonds`).
    #[arg(long, value_name = "CUTOFF", allow_negative_numbers = true)]
    pub bonds: Option<f64>,
    #[command(flatten)]
    pub common: Common,
}

pub(super) fn size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or("give the size as WIDTHxHEIGHT, e.g. 1920x1080")?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{v}` is not a whole number of pixels"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 {
        return Err("width and height must be at least 1 pixel".into());
    }
    Ok((w, h))
}

fn background(s: &str) -> Result<Background, String> {
    let rgb = |r: u8, g: u8, b: u8| Background::Color(Color([r, g, b].map(|c| c as f32 / 255.0)));
    match s {
        "white" => Ok(rgb(255, 255, 255)),
        "black" => Ok(rgb(0, 0, 0)),
        "transparent" => Ok(Background::Transparent),
        hex if hex.len() == 7 && hex.starts_with('#') => {
            let c = |i: usize| {
                u8::from_str_radix(&hex[i..i + 2], 16).map_err(|_| format!("`{hex}` is not a #rrggbb colour"))
            };
            Ok(rgb(c(1)?, c(3)?, c(5)?))
        }
        other => Err(format!(
            "`{other}` is not a background: use white, black, transparent or #rrggbb"
        )),
    }
}

/// The plan a render's surface is checked against once it is counted: the job and its limits.
pub(super) type Checked = Option<(budget::RenderJob, budget::Limits)>;

/// One cell (or `cells`) of the model's surface as a render mesh, in Å; with `checked`, the
/// mesh's exact size is checked against the render's plan before it is made.
///
/// # Errors
/// When the field does not cross its level over `cells` ([`cand_gpu::mesh::MeshError::NoCrossing`],
/// with the field's range), the plan's refusal, and meshing errors.
pub(super) fn surface(model: &Model, cells: [u32; 3], res: u32, checked: Checked) -> anyhow::Result<SurfaceMesh> {
    let domain = Domain::new(cells, [res; 3])?;
    let mut mesher = Mesher::new(model, domain, MeshOptions::new(MeshKind::Surface))?;
    if let Some((job, limits)) = checked {
        mesher = mesher.with_check(Box::new(move |counts| {
            budget::render_counted(&job, counts).check(&limits)
        }));
    }
    let m = mesher.mesh()?;
    if m.triangles.is_empty() {
        // The field does not cross its level here: say so, with its range, rather than draw nothing.
        return Err(cand_gpu::mesh::no_crossing(model, domain, 0.0).into());
    }
    // The indices at their exact size: a failure is an error, never an abort.
    let mut indices = Vec::new();
    indices
        .try_reserve_exact(m.triangles.len() * 3)
        .map_err(|_| cand_gpu::mesh::MeshError::Allocation {
            what: "the indices of the surface mesh",
            bytes: m.triangles.len() as u64 * 12,
        })?;
    indices.extend(m.triangles.into_iter().flatten());
    Ok(SurfaceMesh {
        positions: m.positions,
        normals: m.normals,
        indices,
    })
}

/// The scene `args` describe: the default scene, a model's lattice (with one or
/// `--surface-cells` cells of its surface) or a model's surface alone.
fn scene(args: &Args, view: &View, bond_limit: u64, checked: Checked) -> anyhow::Result<Scene> {
    let mut scene = match &args.file {
        None => {
            anyhow::ensure!(
                args.surface_cells.is_none(),
                "--surface-cells is for a model file with an [atoms] section; the default scene shows one cell \
                 of the P surface at the lattice's corner (leave --surface-cells out)"
            );
            let model = Model::from_toml(DEFAULT_MODEL, "the default scene")?;
            let mesh = if args.no_surface {
                None
            } else {
                Some(surface(&model, [1; 3], args.res, checked)?)
            };
            default_scene(args.cells.map_or(DEFAULT_CELLS, |c| c[0]), mesh, view)?
        }
        Some(path) => {
            let model = cand_gpu::spectral::lower(&Model::load(path)?)?;
            match model.atoms {
                Some(_) => {
                    let (crystal, _) = cand_gpu::atoms::build::crystal(&model, SEARCH_RES)?;
                    let reps = args.cells.unwrap_or([3; 3]);
                    let meshes = match args.no_surface {
                        true => Vec::new(),
                        false => surface(&model, [1; 3], args.res, checked)
                            .map(|m| vec![surface_item(m, &model, args.surface_cells.unwrap_or([1; 3]))])
                            .map_err(|e| anyhow::anyhow!("{e}; to draw the atoms alone, add --no-surface"))?,
                    };
                    Scene {
                        lattice: Some(Lattice::new(crystal, reps)),
                        meshes,
                        ..Scene::default()
                    }
                }
                None => {
                    anyhow::ensure!(
                        args.surface_cells.is_none(),
                        "--surface-cells is for a model with an [atoms] section; for the surface of `{}` alone, \
                         give the cells with --cells",
                        path.display()
                    );
                    anyhow::ensure!(
                        args.bonds.is_none(),
                        "--bonds needs atoms, and `{}` has no [atoms] section: add one, or leave --bonds out",
                        path.display()
                    );
                    let mesh = surface(&model, args.cells.unwrap_or([1; 3]), args.res, checked)?;
                    Scene {
                        meshes: vec![MeshItem::new(mesh)],
                        ..Scene::default()
                    }
                }
            }
        }
    };
    if let (Some(cutoff), Some(lattice)) = (args.bonds, scene.lattice.as_mut()) {
        lattice.bonds = lattice_bonds(&lattice.crystal, cutoff, bond_limit)?;
        if lattice.bonds.is_empty() && !args.common.quiet {
            eprintln!("no two atoms are closer than {cutoff} Å: no bonds drawn");
        }
    }
    Ok(scene)
}

/// One model cell's surface repeated over `cells` cells from the origin, clipped to them.
fn surface_item(mesh: SurfaceMesh, model: &Model, cells: [u32; 3]) -> MeshItem {
    let c = model.cell;
    let cell = [[c[0], 0.0, 0.0], [0.0, c[1], 0.0], [0.0, 0.0, c[2]]];
    let edges = [0, 1, 2].map(|a| cell[a].map(|x| x * cells[a] as f64));
    MeshItem {
        repeat: cells,
        clip: Some(ClipBox {
            origin: [0.0; 3],
            edges,
        }),
        ..MeshItem::cell_mesh(mesh, cell, [0.0; 3])
    }
}

/// What the scene `args` describe draws (see [`scene`]), for its resource plan
/// ([`budget::render`]), known before anything is built.
fn plan(args: &Args) -> anyhow::Result<budget::RenderJob> {
    // The lattice's sites are searched at a fixed resolution, over the functions' common
    // period for loci.
    let search = match &args.file {
        None => Some(budget::search_cost(
            &Model::from_toml(DEFAULT_MODEL, "the default scene")?,
            cand_gpu::render::FOCI_RES,
        )?),
        Some(path) => {
            let model = Model::load(path)?;
            match model.atoms {
                Some(_) => Some(budget::search_cost(&model, SEARCH_RES)?),
                None => None,
            }
        }
    };
    let has_atoms = search.is_some();
    let surface_cells = match (&args.file, has_atoms) {
        (Some(_), false) => args.cells.unwrap_or([1; 3]),
        _ => [1; 3],
    };
    let job = budget::RenderJob {
        size: args.size,
        surface: match args.no_surface {
            true => None,
            false => Some(Domain::new(surface_cells, [args.res; 3])?),
        },
        surface_repeats: args.surface_cells.unwrap_or([1; 3]),
        lattice: match &args.file {
            None => Some([args.cells.map_or(DEFAULT_CELLS, |c| c[0]); 3]),
            Some(_) if has_atoms => Some(args.cells.unwrap_or([3; 3])),
            Some(_) => None,
        },
        search,
        format: ImageFormat::from_path(&args.output)?,
    };
    Ok(job)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let inputs: Vec<(&str, &std::path::Path)> = args.file.iter().map(|f| ("the model file", f.as_path())).collect();
    check_paths(&inputs, &[("-o", &args.output)])?;
    let format = ImageFormat::from_path(&args.output)?;
    format.check_size(&args.output, args.size.0, args.size.1)?;
    if !format.has_alpha() && matches!(args.background, Background::Transparent) {
        return Err(RenderError::NoAlpha {
            path: args.output.clone(),
        }
        .into());
    }
    let (width, height) = args.size;
    let view = View::parse(args.view.as_deref().unwrap_or(DEFAULT_VIEW))?;
    if let Some(cutoff) = args.bonds {
        // Before any work, so a typo fails at once.
        anyhow::ensure!(
            cutoff.is_finite() && cutoff > 0.0,
            "--bonds takes a positive cutoff in Å, not {cutoff}; give e.g. --bonds 3.0"
        );
    }
    let job = plan(&args)?;
    let limits = args.common.limits(&[&args.output]);
    budget::render(&job).check(&limits)?;
    let engine = super::backend::engine(&args.common)?;
    let bond_limit = engine.as_ref().map_or(MAX_BONDS_CPU, |e| {
        max_bonds_per_cell(e.limits().max_storage_buffer_binding_size as u64)
    });
    let stage = Stage::start(&args.common, "building the scene (atoms, surface mesh, bonds)");
    // The surface was estimated; it is counted exactly before it is made.
    let scene = scene(&args, &view, bond_limit, Some((job, limits)));
    stage.done();
    let scene = scene?;
    let scene_time = start.elapsed();
    let settings = RenderSettings {
        background: args.background,
        ..RenderSettings::new(width, height)
    };
    let projection = if args.ortho {
        Projection::Orthographic
    } else {
        Projection::Perspective { fov_y: 30.0 }
    };
    let camera = match args.file {
        None if !args.ortho => default_camera(&scene, &view, width, height)?,
        _ => scene.camera(&view, projection, width, height)?,
    };
    let (image, timings) = match &engine {
        Some(engine) => {
            let stage = Stage::start(&args.common, "preparing the device (pipelines, upload)");
            let prepared = Renderer::new(engine).and_then(|r| Ok((r.upload(&scene)?, r)));
            stage.done();
            let (gpu, mut renderer) = prepared?;
            let stage = Stage::start(&args.common, "rendering");
            renderer.set_progress(stage.reports());
            let rendered = renderer.render(&gpu, &camera, &settings);
            stage.done();
            let (image, t) = rendered?;
            (image, Some(t))
        }
        None => {
            if !args.common.quiet {
                eprintln!("rendering with the CPU reference ray caster (slow for large scenes)");
            }
            let stage = Stage::start(&args.common, "ray casting on the CPU");
            let image = cand_gpu::render::reference::ray_cast(&scene, &camera, &settings);
            stage.done();
            (image, None)
        }
    };
    let stage = Stage::start(&args.common, &format!("writing the {}", format.name()));
    let saved = image.save(&args.output);
    stage.done();
    saved?;
    if !args.common.quiet {
        eprintln!(
            "wrote {} ({width}×{height}) in {:.2} s",
            args.output.display(),
            start.elapsed().as_secs_f64()
        );
    }
    if args.common.verbose {
        eprintln!(
            "  device + scene (model, atoms, mesh, bonds) {:.3} s",
            scene_time.as_secs_f64()
        );
        if let Some(t) = timings {
            eprintln!("{t}");
        }
    }
    Ok(())
}
