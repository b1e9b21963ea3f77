//! `cand-gpu mesh`: a model's surface, solid or sheet as a triangle mesh file.

use super::args::{triple, Common};
use super::backend;
use anyhow::Context;
use cand_gpu::estimate;
use cand_gpu::mesh::parts::{create_part_sink, PartJob};
use cand_gpu::mesh::{
    create_sink, MeshFormat, MeshInfo, MeshKind, MeshMeta, MeshOptions, MeshSink, MeshTile, Mesher, Side, Unit,
    MESH_BYTES_PER_SAMPLE,
};
use cand_gpu::output::check_paths;
use cand_gpu::parts::{self, PartId};
use cand_gpu::{budget, Domain, Model};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z: `3` means 3,3,3.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Samples per cell edge: `64`, or one per axis, `64,64,32`.
    #[arg(long, value_parser = triple, default_value = "64", value_name = "N|N1,N2,N3")]
    pub res: [u32; 3],
    /// Mesh the solid side of the level (see --side), capped where the domain cuts it.
    #[arg(long, conflicts_with = "sheet")]
    pub solid: bool,
    /// Mesh a sheet: a wall of thickness T centred on the surface, capped; T in the unit of the
    /// model's cell (cell units when the model gives no cell).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub sheet: Option<f64>,
    /// With --solid, the side that is solid: below (φ ≤ level) or above (φ ≥ level).
    #[arg(long, value_enum, default_value_t = SideArg::Below, requires = "solid")]
    pub side: SideArg,
    /// The level to mesh, relative to the model's own level.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub level: f64,
    /// The unit of the model's cell lengths (mm, um, nm, angstrom): recorded in the file; GLB is
    /// also scaled to metres, glTF's unit.
    #[arg(long, value_parser = unit)]
    pub unit: Option<Unit>,
    /// Output file; the format follows the extension: .stl, .ply, .obj, .glb.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Largest slab of samples held in memory at once, in MiB of working memory.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    pub tile_mib: u64,
    /// Mesh only part I of N (numbered from 1): its whole planes of cubes along x, into a PLY
    /// that keeps each vertex's key (-o parts/3.ply). Give every part the same model and
    /// options; `cand-gpu mesh-join` welds them into the mesh one run writes, byte for byte.
    #[arg(long, value_name = "I/N")]
    pub part: Option<String>,
    #[command(flatten)]
    pub common: Common,
}

/// The `--side` choices.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum SideArg {
    Below,
    Above,
}

fn unit(s: &str) -> Result<Unit, String> {
    s.parse()
}

/// Counts what passes on to the file.
struct Counted<'a> {
    inner: &'a mut dyn MeshSink,
    model: &'a Model,
    domain: Domain,
    level: f64,
    /// A part may hold no triangles; only the whole mesh must.
    part: bool,
    vertices: u64,
    triangles: u64,
}

impl MeshSink for Counted<'_> {
    fn begin(&mut self, info: &MeshInfo) -> Result<(), cand_gpu::Error> {
        self.inner.begin(info)
    }

    fn write_tile(&mut self, tile: &MeshTile) -> Result<(), cand_gpu::Error> {
        self.vertices += tile.new_vertices().len() as u64;
        self.triangles += tile.triangles.len() as u64;
        self.inner.write_tile(tile)
    }

    fn finish(&mut self) -> Result<(), cand_gpu::Error> {
        // No triangles: the level is not crossed. Refuse, so the file is never committed.
        if self.triangles == 0 && !self.part {
            return Err(cand_gpu::mesh::no_crossing(self.model, self.domain, self.level));
        }
        self.inner.finish()
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    check_paths(&[("the model file", &args.file)], &[("-o", &args.output)])?;
    let format = MeshFormat::from_path(&args.output)?;
    // Parsed here rather than by clap, so a bad part exits 1 like every refused input.
    let part: Option<PartId> = args.part.as_deref().map(str::parse).transpose()?;
    if part.is_some() && format != MeshFormat::Ply {
        return Err(cand_gpu::mesh::MeshError::PartFormat {
            path: args.output.clone(),
        }
        .into());
    }
    // Convolutions become cosine sums first, as for every backend.
    let domain = Domain::new(args.cells, args.res)?;
    let tile_samples = budget::samples_in_mib(args.tile_mib, MESH_BYTES_PER_SAMPLE);
    let caps = args.solid || args.sheet.is_some();
    let limits = args.common.limits(&[&args.output]);
    estimate::mesh(&domain, tile_samples, caps).check(&limits)?;
    let model = cand_gpu::spectral::lower(&Model::load(&args.file)?)?;
    let kind = match (args.solid, args.sheet) {
        (_, Some(t)) => MeshKind::Sheet(t),
        (true, None) => MeshKind::Solid(match args.side {
            SideArg::Below => Side::Below,
            SideArg::Above => Side::Above,
        }),
        (false, None) => MeshKind::Surface,
    };
    let mut options = MeshOptions::new(kind);
    options.level = args.level;
    options.tile_samples = tile_samples;
    options.keys = part.is_some();
    // Each slab's mesh was estimated; it is counted exactly before it is made.
    let mut mesher = Mesher::new(&model, domain, options)?.with_check(Box::new(move |counts| {
        estimate::mesh_counted(&domain, tile_samples, counts).check(&limits)
    }));
    // A part takes the backend the whole job would: the rule looks at the whole domain.
    mesher = mesher.on(backend::backend(&args.common, &model, domain.len())?)?;
    let ran_on = mesher.backend().name();
    let meta = MeshMeta {
        comment: format!("mesh {}", args.file.display()),
        unit: args.unit,
    };
    // Created before any work, so a bad path or extension fails at once and leaves nothing.
    let mut file = match part {
        None => create_sink(&args.output, &meta)?,
        Some(part) => {
            let planes = parts::split(domain.shape()[0], part).ok_or_else(|| {
                anyhow::anyhow!(
                    "--part {part}: the domain has {} planes of cubes along x, fewer than {} parts: give at most {} \
                     parts, or more --cells or --res",
                    domain.shape()[0],
                    part.count,
                    domain.shape()[0]
                )
            })?;
            mesher = mesher.with_planes(planes)?;
            // What makes the mesh: the model's text and every option that changes a vertex.
            let text = std::fs::read(&args.file)?;
            let options = format!(
                "{:?} {:?} {:?} {:?} {:?}",
                args.cells, args.res, kind, args.level, args.unit
            );
            let job = PartJob {
                part,
                job: parts::job_hash(&[&text, options.as_bytes(), meta.comment.as_bytes()]),
                backend: match mesher.backend().engine() {
                    Some(engine) => engine.adapter_info().name.clone(),
                    None => "cpu".to_string(),
                },
            };
            create_part_sink(&args.output, &meta, job)?
        }
    };
    let mut sink = Counted {
        inner: &mut file,
        model: &model,
        domain,
        level: args.level,
        part: part.is_some(),
        vertices: 0,
        triangles: 0,
    };
    let planes = mesher.planes();
    let bar = super::progress::bar(&args.common, planes.end - planes.start, "meshing");
    let ran = mesher.run(&mut sink, &mut |done, _| bar.set_position(done));
    match part {
        // A scheduler's log then says which part failed and why.
        Some(p) => ran.with_context(|| format!("part {p} of the mesh, `{}`, failed", args.output.display()))?,
        None => ran?,
    }
    bar.finish_and_clear();
    if !args.common.quiet {
        let of = match part {
            Some(p) => format!(
                ", part {p}: planes {}..{} of {}",
                planes.start,
                planes.end,
                domain.shape()[0]
            ),
            None => String::new(),
        };
        eprintln!(
            "wrote {}: {} triangles, {} vertices ({domain}{of}) in {:.2} s, meshed on {ran_on}",
            args.output.display(),
            sink.triangles,
            sink.vertices,
            start.elapsed().as_secs_f64(),
        );
    }
    Ok(())
}
