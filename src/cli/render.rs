//! `cand-gpu render`: a model (or, with no file, the default scene) as a PNG, offscreen.

use super::args::{triple, Common};
use super::progress::Stage;
use cand_gpu::estimate;
use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher};
use cand_gpu::output::check_paths;
use cand_gpu::render::bonds::{lattice_bonds, max_bonds_per_cell, MAX_BONDS_CPU};
use cand_gpu::render::{
    default_camera, default_scene, default_scene_cut, Background, ClipBox, Color, ImageFormat, Lattice, LatticeDraw,
    MeshItem, Polylines, Projection, RenderError, RenderSettings, Renderer, Scene, SurfaceMesh, View, DEFAULT_CELLS,
    DEFAULT_MODEL, DEFAULT_VIEW,
};
use cand_gpu::{budget, Domain, Model};
use std::path::PathBuf;
use std::time::Instant;

/// Samples per cell edge of the search for a model's sites.
const SEARCH_RES: u32 = 32;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML). Without one: the CsCl-type lattice from the P surface's foci,
    /// 80×80×80 cells (1,024,000 atoms), with the octant nearest the camera cut away and the P
    /// surface traced through every cell of the cut.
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
    /// Leave the surface out (for a model with an [atoms] section, or to draw --lines alone;
    /// without a model file, the whole lattice with nothing cut away).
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
    /// Draw the polylines of an OBJ file (its `l` records, in Å in the model's frame) as thin
    /// tubes: a tiling's edges on its surface, as `cand-gpu tile -o net.obj` writes them. Where
    /// the model's surface is drawn they are cut to the cells it is drawn in.
    #[arg(long, value_name = "FILE.obj")]
    pub lines: Option<PathBuf>,
    /// Radius of the tubes in Å. Default: 0.6% of the lines' extent, and at least three times
    /// the sagitta of their segments, so that they show on both sides of the surface they lie on.
    #[arg(long, value_name = "Å", requires = "lines", allow_negative_numbers = true)]
    pub line_radius: Option<f64>,
    /// Colour of the tubes, #rrggbb (default #1f40cc, a deep blue).
    #[arg(long, value_name = "#rrggbb", requires = "lines", value_parser = hex_color)]
    pub line_color: Option<Color>,
    /// How the lattice is drawn: `auto` (the walk where it can), `walk` (a ray per pixel walks
    /// the cells it crosses: the cost follows the pixels, not the atoms) or `instanced` (a quad
    /// per atom and a box per bond, occlusion-culled). `-v` says which drew.
    #[arg(long, value_name = "auto|walk|instanced", default_value = "auto", value_parser = lattice_draw)]
    pub lattice_draw: LatticeDraw,
    #[command(flatten)]
    pub common: Common,
}

fn lattice_draw(s: &str) -> Result<LatticeDraw, String> {
    match s {
        "auto" => Ok(LatticeDraw::Auto),
        "walk" => Ok(LatticeDraw::Walk),
        "instanced" => Ok(LatticeDraw::Instanced),
        other => Err(format!(
            "`{other}` is not a way to draw a lattice: use auto, walk or instanced"
        )),
    }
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
    match s {
        "white" => Ok(Background::Color(Color([1.0; 3]))),
        "black" => Ok(Background::Color(Color([0.0; 3]))),
        "transparent" => Ok(Background::Transparent),
        hex if hex.starts_with('#') => hex_color(hex).map(Background::Color),
        other => Err(format!(
            "`{other}` is not a background: use white, black, transparent or #rrggbb"
        )),
    }
}

/// A colour written #rrggbb.
fn hex_color(hex: &str) -> Result<Color, String> {
    let bad = || format!("`{hex}` is not a #rrggbb colour (e.g. #1f40cc)");
    if !(hex.len() == 7 && hex.starts_with('#') && hex.is_ascii()) {
        return Err(bad());
    }
    let c = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|_| bad());
    Ok(Color([c(1)?, c(3)?, c(5)?].map(|c| c as f32 / 255.0)))
}

/// The tubes' radius when none is given: 0.6% of the lines' extent, and at least three times
/// the sagitta of their segments.
fn default_line_radius(lines: &Polylines) -> f64 {
    let extent = lines.bounds().map_or(0.0, |(lo, hi)| {
        (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt()
    });
    let r = (0.006 * extent).max(3.0 * lines.sagitta());
    if r > 0.0 {
        r
    } else {
        0.05
    }
}

/// The plan a render's surface is checked against once it is counted: the job and its limits.
pub(super) type Checked = Option<(estimate::RenderJob, budget::Limits)>;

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
            estimate::render_counted(&job, counts).check(&limits)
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
/// `--surface-cells` cells of its surface) or a model's surface alone, and `lines` (cut to the
/// box of the model's surface, where one is drawn).
fn scene(
    args: &Args,
    view: &View,
    bond_limit: u64,
    checked: Checked,
    lines: Option<Polylines>,
) -> anyhow::Result<Scene> {
    // The box the model's surface is drawn in: the cells of its mesh from the origin.
    let mut surface_box = None;
    let scene = match &args.file {
        None => {
            anyhow::ensure!(
                args.surface_cells.is_none(),
                "--surface-cells is for a model file with an [atoms] section; the default scene traces the P \
                 surface through the octant it cuts away (leave --surface-cells out)"
            );
            let cells = args.cells.map_or(DEFAULT_CELLS, |c| c[0]);
            if args.no_surface {
                default_scene(cells, None, view)?
            } else {
                default_scene_cut(cells, view)?
            }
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
                    surface_box = meshes.first().and_then(|m: &MeshItem| m.clip);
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
                    if args.no_surface && lines.is_some() {
                        // The lines alone, whole.
                        return with_lines(args, Scene::default(), None, lines);
                    }
                    let cells = args.cells.unwrap_or([1; 3]);
                    let mesh = surface(&model, cells, args.res, checked)?;
                    let c = model.cell;
                    surface_box = Some(ClipBox {
                        origin: [0.0; 3],
                        edges: [
                            [c[0] * cells[0] as f64, 0.0, 0.0],
                            [0.0, c[1] * cells[1] as f64, 0.0],
                            [0.0, 0.0, c[2] * cells[2] as f64],
                        ],
                    });
                    Scene {
                        meshes: vec![MeshItem::new(mesh)],
                        ..Scene::default()
                    }
                }
            }
        }
    };
    let mut scene = with_lines(args, scene, surface_box, lines)?;
    if let (Some(cutoff), Some(lattice)) = (args.bonds, scene.lattice.as_mut()) {
        lattice.bonds = lattice_bonds(&lattice.crystal, cutoff, bond_limit)?;
        if lattice.bonds.is_empty() && !args.common.quiet {
            eprintln!("no two atoms are closer than {cutoff} Å: no bonds drawn");
        }
    }
    Ok(scene)
}

/// `scene` with `lines` added, cut to `surface_box` when there is one, at their radius (the
/// default, [`default_line_radius`], of what is left, unless --line-radius gives one).
fn with_lines(
    args: &Args,
    mut scene: Scene,
    surface_box: Option<ClipBox>,
    lines: Option<Polylines>,
) -> anyhow::Result<Scene> {
    if let Some(mut lines) = lines {
        let file = args
            .lines
            .as_deref()
            .unwrap_or(std::path::Path::new("the lines"))
            .display();
        let sag = lines.sagitta();
        if let Some(b) = surface_box {
            lines = lines.clipped(&b, 1e-6);
            let size = b
                .edges
                .map(|e| format!("{:.4}", e.iter().map(|x| x * x).sum::<f64>().sqrt()));
            anyhow::ensure!(
                lines.points() > 0,
                "none of the polylines of `{file}` crosses the box of the surface drawn (from the origin, {} Å): \
                 are they in the model's frame and in Å (`cand-gpu tile --cube` sets their cube's edge)? \
                 To draw them whole, add --no-surface",
                size.join(" × ")
            );
        }
        if args.line_radius.is_none() {
            lines.radius = default_line_radius(&lines);
        }
        if !args.common.quiet {
            let count = |n: usize, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
            eprintln!(
                "drawing {} of `{file}` ({}) as tubes of radius {:.4} Å",
                count(lines.lines.len(), "polyline"),
                count(lines.segments().count(), "segment"),
                lines.radius
            );
            if lines.radius < 2.0 * sag {
                eprintln!(
                    "note: the tubes are thinner than twice the sagitta of their segments ({:.4} Å): between \
                     points they can sink into the surface; give a larger --line-radius, or more points per edge",
                    sag
                );
            }
        }
        scene.lines.push(lines);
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
/// ([`estimate::render`]), known before anything is built.
fn plan(args: &Args) -> anyhow::Result<estimate::RenderJob> {
    // The lattice's sites are searched at a fixed resolution, over the functions' common
    // period for loci.
    let search = match &args.file {
        None => Some(estimate::search_cost(
            &Model::from_toml(DEFAULT_MODEL, "the default scene")?,
            cand_gpu::render::FOCI_RES,
        )?),
        Some(path) => {
            let model = Model::load(path)?;
            match model.atoms {
                Some(_) => Some(estimate::search_cost(&model, SEARCH_RES)?),
                None => None,
            }
        }
    };
    let has_atoms = search.is_some();
    let surface_cells = match (&args.file, has_atoms) {
        (Some(_), false) => args.cells.unwrap_or([1; 3]),
        _ => [1; 3],
    };
    let job = estimate::RenderJob {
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
        // The file's size bounds its points; one that cannot be read is refused when read.
        lines_file: args
            .lines
            .as_ref()
            .and_then(|p| std::fs::metadata(p).ok())
            .filter(|m| m.is_file())
            .map_or(0, |m| m.len()),
    };
    Ok(job)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let mut inputs: Vec<(&str, &std::path::Path)> = args.file.iter().map(|f| ("the model file", f.as_path())).collect();
    inputs.extend(args.lines.iter().map(|f| ("the lines file (--lines)", f.as_path())));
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
    if let Some(r) = args.line_radius {
        anyhow::ensure!(
            r.is_finite() && r > 0.0,
            "--line-radius takes a positive radius in Å, not {r}; give e.g. --line-radius 0.1"
        );
    }
    let job = plan(&args)?;
    let limits = args.common.limits(&[&args.output]);
    estimate::render(&job).check(&limits)?;
    // Read before the device and the scene, so that a bad file fails at once.
    let lines = match &args.lines {
        Some(path) => {
            // The default radius follows the lines drawn, once they are cut to the surface.
            let mut l = Polylines::new(
                cand_gpu::render::lines::read_obj(path)?,
                args.line_radius.unwrap_or(0.0),
            );
            if let Some(c) = args.line_color {
                l.color = c;
            }
            Some(l)
        }
        None => None,
    };
    let engine = super::backend::engine(&args.common)?;
    let bond_limit = engine.as_ref().map_or(MAX_BONDS_CPU, |e| {
        max_bonds_per_cell(e.limits().max_storage_buffer_binding_size as u64)
    });
    let stage = Stage::start(&args.common, "building the scene (atoms, surface mesh, bonds, lines)");
    // The surface was estimated; it is counted exactly before it is made.
    let scene = scene(&args, &view, bond_limit, Some((job, limits)), lines);
    stage.done();
    let scene = scene?;
    let scene_time = start.elapsed();
    let settings = RenderSettings {
        background: args.background,
        lattice: args.lattice_draw,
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
