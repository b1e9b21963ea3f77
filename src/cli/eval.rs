//! `cand-gpu eval`: sample a model's field on a grid, or at the points of a file (`--at`), and
//! write it to a file.

use super::args::{BackendArg, Common};
use super::backend;
use anyhow::bail;
use cand_gpu::estimate;
use cand_gpu::field::points::{write_values, PointsFile};
use cand_gpu::field::{create_sink, FieldFormat, FieldMeta};
use cand_gpu::gpu::{GpuError, GpuPoints};
use cand_gpu::output::check_paths;
use cand_gpu::{budget, cpu, stream, Domain, Model};
use std::path::Path;
use std::time::Instant;

pub use super::eval_args::Args;

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(at) = args.at.clone() {
        return run_at(args, &at);
    }
    if args.gradient {
        bail!("--gradient needs --at POINTS.npy: on a grid eval writes φ only (for its gradient, sample a finer grid and difference it)");
    }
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
    let domain = Domain::new(args.cells.unwrap_or([1; 3]), args.res.unwrap_or([64; 3]))?;
    let tile_samples = budget::samples_in_mib(args.tile_mib, 4);
    estimate::eval(&domain, tile_samples, FieldFormat::from_path(&args.output)?)
        .check(&args.common.limits(&[&args.output]))?;
    let meta = FieldMeta {
        domain,
        cell: model.cell,
        comment: format!("cand-gpu eval {}", args.file.display()),
    };
    let (source, ran_on) = backend::evaluator(&args.common, &model, domain)?;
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
            ran_on
        );
    }
    Ok(())
}

/// `eval --at`: φ (and with `--gradient` its gradient) at the points of a `.npy` file, written
/// as a float64 `.npy`.
fn run_at(args: Args, at: &Path) -> anyhow::Result<()> {
    let start = Instant::now();
    if args.cells.is_some() || args.res.is_some() {
        bail!(
            "--at evaluates at the points of {}, so there is no grid: leave out --cells and --res (or leave out --at to sample a grid)",
            at.display()
        );
    }
    if args.part.is_some() || args.init {
        bail!("--part and --init split a grid into a Zarr store's parts; with --at there is no grid: leave them out");
    }
    if FieldFormat::from_path(&args.output).ok() != Some(FieldFormat::Npy) {
        bail!(
            "--at writes a float64 NumPy array: name the output with the .npy extension (not `{}`)",
            args.output.display()
        );
    }
    check_paths(
        &[("the model file", &args.file), ("the points file (--at)", at)],
        &[("-o", &args.output)],
    )?;
    let model = Model::load(&args.file)?;
    let file = PointsFile::open(at)?;
    let per_point = cpu::points::values_per_point(args.gradient);
    estimate::eval_points(file.len() as u64, per_point as u64).check(&args.common.limits(&[&args.output]))?;
    let points = file.read()?;
    let (values, name) = evaluate(&args.common, &model, &points, args.gradient)?;
    if let Some((row, count)) = cpu::points::first_non_finite(&values, per_point) {
        let p = points[row];
        bail!(
            "{count} of the {} values are not finite numbers, the first at row {row} of {} ({}, {}, {}): the field has a pole \
             there (a division by zero or a negative power of zero) or overflows; change `phi` (for example keep a \
             denominator away from zero: `1 / (A^2 + 0.01)`) or leave out such points",
            values.len(),
            at.display(),
            p[0],
            p[1],
            p[2]
        );
    }
    let n = points.len() as u64;
    let shape: &[u64] = if args.gradient { &[n, 4] } else { &[n] };
    write_values(&args.output, shape, &values)?;
    if !args.common.quiet {
        eprintln!(
            "wrote {}: {} float64 values at {n} points ({:.1} MiB) in {:.2} s on {name}",
            args.output.display(),
            if args.gradient { "φ and ∇φ" } else { "φ" },
            values.len() as f64 * 8.0 / (1 << 20) as f64,
            start.elapsed().as_secs_f64(),
        );
    }
    Ok(())
}

/// The values at `points` on the backend `--backend` asks for ([`backend::compute_engine`]),
/// and the name of what computed them.
fn evaluate(common: &Common, model: &Model, points: &[[f64; 3]], gradient: bool) -> anyhow::Result<(Vec<f64>, String)> {
    // Convolutions become cosine sums first, so that every backend evaluates cosine sums only.
    let model = &cand_gpu::spectral::lower(model)?;
    let field = model.field();
    // A point, summed term by term, costs the CPU about what 200 grid samples do (1e6
    // gyroid points in 0.27 s, 256³ samples in 0.02 s): the work `auto` weighs is in samples.
    let work = (points.len() as u64).saturating_mul(256);
    if let Some(engine) = backend::compute_engine(common, model, work)? {
        let gpu = GpuPoints::new(&engine);
        match gpu.eval(&field, &model.surfaces, points, gradient) {
            Ok(values) => return Ok((values, engine.adapter_info().name.clone())),
            // Points the GPU's f32 cannot hold well (far from the cell, values past f32's
            // range): `auto` computes them on the CPU, as it does for models it refuses.
            Err(GpuError::Model(why)) if common.backend == BackendArg::Auto => {
                if !common.quiet {
                    eprintln!("computing on the CPU: {why}");
                }
            }
            Err(e) => return Err(e.into()),
        }
    }
    let values = cpu::points::eval_points(&field, &model.surfaces, points, gradient)?;
    Ok((values, "the CPU".into()))
}
