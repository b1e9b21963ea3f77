//! `cand-gpu eval … -o field.zarr`: a field into a Zarr v3 store, whole or one part of it
//! (`--part I/N`), or only the store's metadata (`--init`).

use super::backend;
use super::eval_args::Args;
use anyhow::{bail, Context};
use cand_gpu::field::zarr::{ZarrAttrs, ZarrLayout, ZarrStore};
use cand_gpu::output::check_paths;
use cand_gpu::parts::{self, PartId};
use cand_gpu::{budget, stream, Domain, Model};
use std::path::Path;
use std::time::Instant;

/// The layout, store and attributes a job's arguments give, checked against what the store
/// holds: shared by `eval` and `parts`.
pub struct Job {
    pub domain: Domain,
    pub layout: ZarrLayout,
    pub model_text: String,
    pub store: ZarrStore,
    pub model: Model,
}

/// Loads the model and plans the store at `output`, refusing a store of another job.
pub fn plan(file: &Path, output: &Path, cells: [u32; 3], res: [u32; 3], tile_mib: u64) -> anyhow::Result<Job> {
    check_paths(&[("the model file", file)], &[("-o", output)])?;
    if let (Ok(m), Ok(o)) = (std::fs::canonicalize(file), std::fs::canonicalize(output)) {
        if m.starts_with(&o) {
            bail!(
                "the model file `{}` is inside the store `{}` that -o writes: move the model file out or give -o another path",
                file.display(),
                output.display()
            );
        }
    }
    let model = Model::load(file)?;
    let model_text = std::fs::read_to_string(file).with_context(|| format!("cannot read `{}`", file.display()))?;
    let domain = Domain::new(cells, res)?;
    let layout = ZarrLayout::new(&domain, budget::samples_in_mib(tile_mib, 4));
    let attrs = ZarrAttrs {
        model: model_text.clone(),
        cells,
        res,
        cell: model.cell,
    };
    let store = ZarrStore::plan(output, layout, &attrs)?;
    Ok(Job {
        domain,
        layout,
        model_text,
        store,
        model,
    })
}

/// Parses `--part`'s text (here, so that a bad one exits 1 with the others' errors).
pub fn parse_part(text: &str) -> anyhow::Result<PartId> {
    Ok(text.parse::<PartId>()?)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let part = args.part.as_deref().map(parse_part).transpose()?;
    let job = plan(
        &args.file,
        &args.output,
        args.cells.unwrap_or([1; 3]),
        args.res.unwrap_or([64; 3]),
        args.tile_mib,
    )?;
    let limits = args.common.limits(&[&args.output]);
    if args.init {
        parts::zarr_budget(&job.layout, &[], job.model_text.len() as u64).check(&limits)?;
        job.store.write_metadata()?;
        if !args.common.quiet {
            eprintln!(
                "initialised {}: {} shards of {}×{}×{} samples in {} slabs",
                args.output.display(),
                job.layout.shards(),
                job.layout.shard[0],
                job.layout.shard[1],
                job.layout.shard[2],
                job.layout.slabs()
            );
        }
        return Ok(());
    }
    let tiles = match part {
        Some(p) => parts::part_tiles(&job.layout, p)?,
        None => job.layout.slab_tiles(0..job.layout.slabs()),
    };
    parts::zarr_budget(&job.layout, &tiles, job.model_text.len() as u64).check(&limits)?;
    let (source, ran_on) = backend::evaluator(&args.common, &job.model, job.domain)?;
    let samples: u64 = tiles.iter().map(|t| t.len()).sum();
    let shards = tiles.len();
    let sink = job.store.sink(&tiles);
    let bar = super::progress::bar(&args.common, samples, "sampling");
    stream::stream_tiles(source.as_ref(), Box::new(sink), &tiles, &mut |done, _| {
        bar.set_position(done)
    })
    .with_context(|| match part {
        Some(p) => format!("part {p} of `{}` failed", args.output.display()),
        None => format!("`{}` failed", args.output.display()),
    })?;
    bar.finish_and_clear();
    if !args.common.quiet {
        let what = part.map_or("all".to_string(), |p| format!("part {p}:"));
        eprintln!(
            "wrote {} {what} {shards} shards, {samples} float32 samples ({:.1} MiB before compression) in {:.2} s on {}",
            args.output.display(),
            samples as f64 * 4.0 / (1 << 20) as f64,
            start.elapsed().as_secs_f64(),
            ran_on
        );
    }
    Ok(())
}
