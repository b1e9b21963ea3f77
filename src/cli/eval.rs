//! `cand-gpu eval`: sample a model's field and write it to a file.

use super::args::{triple, Common};
use super::backend;
use cand_gpu::field::{create_sink, FieldFormat, FieldMeta};
use cand_gpu::output::check_paths;
use cand_gpu::{budget, stream, Domain, Model};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z: `2` means 2,2,2.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Samples per cell edge: `64`, or one per axis, `64,64,32`.
    #[arg(long, value_parser = triple, default_value = "64", value_name = "N|N1,N2,N3")]
    pub res: [u32; 3],
    /// Output file; the format follows the extension: .npy, .vti (ParaView), .cube (VESTA, VMD),
    /// .raw, or .zarr (a Zarr v3 store, a directory: Python's zarr, dask and xarray read it).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Zarr only: compute part I of N (numbered from 1, e.g. 3/8), a slab of whole shards, and
    /// write just its shards. Every part must get the same model, --cells, --res and
    /// --tile-mib; `cand-gpu parts` prints the commands. Rerunning a part rewrites the same bytes.
    #[arg(long, value_name = "I/N")]
    pub part: Option<String>,
    /// Zarr only: write the store's metadata (zarr.json) and no samples, before the parts run
    /// (each part also writes it when it is missing, with the same bytes).
    #[arg(long, conflicts_with = "part")]
    pub init: bool,
    /// Largest tile held in memory at once, in MiB of float32 samples. For .zarr it also sets the
    /// shard: one tile is one shard file.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    pub tile_mib: u64,
    #[command(flatten)]
    pub common: Common,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if cand_gpu::field::zarr::is_zarr(&args.output) {
        return super::eval_zarr::run(args);
    }
    if args.part.is_some() || args.init {
        anyhow::bail!(
            "--part and --init write a Zarr store, and `{}` is not one: give -o a path ending in .zarr, or leave --part and --init out",
            args.output.display()
        );
    }
    let start = Instant::now();
    check_paths(&[("the model file", &args.file)], &[("-o", &args.output)])?;
    FieldFormat::from_path(&args.output).map_err(|e| anyhow::anyhow!("{e}, or .zarr (a Zarr v3 store)"))?;
    let model = Model::load(&args.file)?;
    let domain = Domain::new(args.cells, args.res)?;
    let tile_samples = budget::samples_in_mib(args.tile_mib, 4);
    budget::eval(&domain, tile_samples, FieldFormat::from_path(&args.output)?)
        .check(&args.common.limits(&[&args.output]))?;
    let meta = FieldMeta {
        domain,
        cell: model.cell,
        comment: format!("cand-gpu eval {}", args.file.display()),
    };
    let source = backend::evaluator(&args.common, &model, domain)?;
    let sink = create_sink(&args.output, &meta)?;
    let bar = super::progress::bar(&args.common, domain.len(), "sampling");
    stream::stream(source.as_ref(), sink, tile_samples, &mut |done, _| {
        bar.set_position(done)
    })?;
    bar.finish_and_clear();
    if !args.common.quiet {
        let s = domain.shape();
        let mib = domain.len() as f64 * 4.0 / (1 << 20) as f64;
        eprintln!(
            "wrote {}: {}×{}×{} float32 samples ({mib:.1} MiB) in {:.2} s on {}",
            args.output.display(),
            s[0],
            s[1],
            s[2],
            start.elapsed().as_secs_f64(),
            source.name()
        );
    }
    Ok(())
}
