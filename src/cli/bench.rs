//! `cand-gpu bench`: the benchmarks that time whole runs as a user sees them, side by side with
//! their baselines, printed as one table.

use super::args::Common;
use super::timing::time;
use cand_gpu::atoms::write::{write_file, write_file_from};
use cand_gpu::atoms::{build, AtomFormat, Supercell};
use cand_gpu::gpu::{GpuField, GpuFoci, GpuSupercell};
use cand_gpu::{cpu, Domain, Expr, Model};
use rayon::prelude::*;
use std::hint::black_box;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Sampling the gyroid and I-WP: (a) GPU into host memory, (b) GPU left on the device,
    /// (c) the CPU path, (d) the floor: writing as many bytes into host memory.
    Eval {
        /// Samples per edge, comma-separated.
        #[arg(long, default_value = "128,256,384", value_delimiter = ',')]
        sizes: Vec<u32>,
        /// Runs per measurement; the table shows the median.
        #[arg(long, default_value_t = 7)]
        runs: usize,
        #[command(flatten)]
        common: Common,
    },
    /// A BCC lattice from P's foci, 80×80×80 cells = 1,024,000 atoms, from the model file to a
    /// finished extended XYZ file and to a LAMMPS data file, on the CPU and (when an adapter
    /// is found) the GPU side by side, with the foci search and the positions alone.
    Atoms {
        /// Cells along each axis.
        #[arg(long, default_value_t = 80)]
        cells: u32,
        /// Runs per measurement; the table shows the median.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        #[command(flatten)]
        common: Common,
    },
    /// Meshing the gyroid: (a) GPU evaluation + marching cubes into an indexed mesh in host
    /// memory, (b) the same streamed into a binary STL, (c) the CPU path, both ways.
    Mesh(super::bench_mesh::Args),
    /// The default scene, 1,024,000 atoms at 1920×1080, from start to finished PNG, per stage.
    Render(super::bench_render::Args),
}

const BCC: &str = "[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\ncell = 2.87\n\
                   [atoms]\nmethod = \"foci\"\nspecies = { max = \"Fe\", min = \"Fe\" }\n";

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        What::Atoms { cells, runs, common } => atoms(cells, runs.max(1), &common),
        What::Eval { sizes, runs, common } => eval(&sizes, runs.max(1), &common),
        What::Mesh(args) => super::bench_mesh::run(&args),
        What::Render(a) => super::bench_render::run(a),
    }
}

fn eval(sizes: &[u32], runs: usize, common: &Common) -> anyhow::Result<()> {
    let engine = super::backend::engine(common)?;
    let adapter = engine
        .as_ref()
        .map_or("none".to_string(), |e| e.adapter_info().name.clone());
    println!("field sampling, median of {runs} runs; GPU adapter: {adapter}");
    println!(
        "{:<6} {:>5} {:>12} {:>12} {:>12} {:>12}",
        "model", "n³", "(a) to host", "(b) device", "(c) CPU", "(d) floor"
    );
    for preset in ["G", "I-WP"] {
        let model = Model::preset(preset).expect("a preset");
        for &n in sizes {
            let domain = Domain::cube(1, n)?;
            let tile = domain.full_tile();
            let mut out = vec![0f32; tile.len() as usize];
            let (a, b) = match &engine {
                Some(e) => {
                    let gpu = e.evaluator(&Expr::Surface(0), &model.surfaces, domain)?;
                    let a = time(runs, || Ok(gpu.eval_tile(&tile, &mut out)?))?;
                    let field = GpuField::new(e, domain)?;
                    let b = time(runs, || Ok(gpu.eval_to_field(&field)?))?;
                    (format!("{a:.4}"), format!("{b:.4}"))
                }
                None => ("-".into(), "-".into()),
            };
            let ev = cpu::Evaluator::new(&Expr::Surface(0), &model.surfaces, domain)?;
            let c = time(runs, || Ok(ev.eval_tile(&tile, &mut out)?))?;
            let d = time(runs, || {
                out.fill(black_box(0.5));
                Ok(())
            })?;
            println!("{preset:<6} {n:>5} {a:>12} {b:>12} {c:>12.4} {d:>12.4}");
        }
    }
    println!(
        "seconds; baseline, numpy's separable method on one core: gyroid 256³ 0.032 s, 384³ 0.102 s; I-WP 384³ 0.224 s"
    );
    Ok(())
}

/// Peak resident memory of this process so far, in bytes (Linux; 0 elsewhere).
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

fn atoms(cells: u32, runs: usize, common: &Common) -> anyhow::Result<()> {
    // Removed when dropped, also after an error or a signal.
    let scratch = cand_gpu::output::ScratchDir::new("cand-gpu-bench")?;
    let dir = scratch.path();
    let model_path = dir.join("bcc.toml");
    std::fs::write(&model_path, BCC)?;
    // The device is opened once, as an application would; kernels are compiled in every
    // GPU run, as `cand-gpu atoms` does.
    let engine = super::backend::engine(common)?;
    let adapter = engine
        .as_ref()
        .map_or("none".to_string(), |e| e.adapter_info().name.clone());
    let reps = [cells; 3];
    println!(
        "BCC from P's foci, {cells}×{cells}×{cells} cells = {} atoms, median of {runs} runs; GPU adapter: {adapter}",
        2 * (cells as u64).pow(3)
    );
    println!(
        "{:<34} {:>10} {:>10} {:>8} {:>10} {:>14}",
        "stage", "CPU (s)", "GPU (s)", "GPU/CPU", "file (MB)", "peak RSS (MB)"
    );
    let row = |name: &str, cpu: f64, gpu: Option<f64>, mb: Option<f64>| {
        let (g, r) = match gpu {
            Some(g) => (format!("{g:.3}"), format!("{:.2}", g / cpu)),
            None => ("-".into(), "-".into()),
        };
        let mb = mb.map_or("-".to_string(), |m| format!("{m:.1}"));
        println!(
            "{name:<34} {cpu:>10.3} {g:>10} {r:>8} {mb:>10} {:>14.1}",
            peak_rss() as f64 / 1e6
        );
    };
    let model = Model::load(&model_path)?;
    let spec = cand_gpu::model::FociField::Laplacian;
    for res in [32, 64] {
        let cpu = time(runs, || {
            black_box(cand_gpu::atoms::foci::foci(&model, &spec, res)?);
            Ok(())
        })?;
        let gpu = match &engine {
            Some(e) => {
                let search = GpuFoci::new(e)?;
                Some(time(runs, || {
                    black_box(search.foci(&model, &spec, res)?);
                    Ok(())
                })?)
            }
            None => None,
        };
        row(&format!("foci search, {res}³ samples"), cpu, gpu, None);
    }
    let (crystal, _) = build::crystal(&model, 32)?;
    let cell = Supercell::new(&crystal, reps);
    let cpu = time(runs, || {
        let s: f64 = (0..cell.len()).into_par_iter().map(|n| cell.atom(n).pos[0]).sum();
        black_box(s);
        Ok(())
    })?;
    let gpu = match &engine {
        Some(e) => {
            let kernel = GpuSupercell::new(e)?;
            Some(time(runs, || {
                let mut stream = kernel.stream(&cell, 0)?;
                let mut s = 0.0;
                while let Some(batch) = stream.next_atoms()? {
                    s += batch.iter().map(|a| a.pos[0]).sum::<f64>();
                }
                black_box(s);
                Ok(())
            })?)
        }
        None => None,
    };
    row("positions only (no text)", cpu, gpu, None);
    for (format, ext) in [(AtomFormat::Extxyz, "xyz"), (AtomFormat::Lammps, "lmp")] {
        let out = dir.join(format!("bcc.{ext}"));
        let cpu = time(runs, || {
            let model = Model::load(&model_path)?;
            let (crystal, _) = build::crystal(&model, 32)?;
            write_file(
                &out,
                Some(format),
                &Supercell::new(&crystal, reps),
                "cand-gpu bench atoms",
            )?;
            Ok(())
        })?;
        let size = std::fs::metadata(&out)?.len() as f64 / 1e6;
        let gpu = match &engine {
            Some(e) => Some(time(runs, || {
                let model = Model::load(&model_path)?;
                let (crystal, _) = build::crystal_on(&model, 32, e)?;
                let cell = Supercell::new(&crystal, reps);
                let kernel = GpuSupercell::new(e)?;
                let mut stream = kernel.stream(&cell, 0)?;
                write_file_from(&out, Some(format), &cell, "cand-gpu bench atoms", Some(&mut stream))?;
                Ok(())
            })?),
            None => None,
        };
        row(&format!("model → {} file", format.name()), cpu, gpu, Some(size));
    }
    drop(scratch);
    println!("baselines (one core, this kind of machine): LAMMPS create_atoms + write_data 2.59 s; ASE build 4.85 s + extxyz write 8.70 s");
    Ok(())
}
