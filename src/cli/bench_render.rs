//! `cand-gpu bench render`: the default scene (1,024,000 atoms) from start to finished PNG,
//! per stage in this process and as a whole `cand-gpu render` process, beside the baselines.

use cand_gpu::gpu::{Engine, EngineOptions};
use cand_gpu::render::bench_default;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Timed runs; the table shows the median and the minimum of each stage.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1920x1080", value_parser = super::render::size)]
    pub size: (u32, u32),
    /// Cells along each axis (two atoms per cell).
    #[arg(long, default_value_t = cand_gpu::render::DEFAULT_CELLS)]
    pub cells: u32,
    /// Passed on to `cand-gpu render --res` (the default scene traces its surface: no mesh).
    #[arg(long, default_value_t = 48)]
    pub res: u32,
    /// Pick the GPU adapter whose name contains this text (also: env CAND_ADAPTER).
    #[arg(long, value_name = "SUBSTRING")]
    pub adapter: Option<String>,
}

/// Whole-process times of other renderers for this scene on this kind of machine (2-core
/// x86-64, software OpenGL through llvmpipe), seconds.
const BASELINES: [(&str, f64); 3] = [
    ("OVITO 3.17 Tachyon, no ambient occlusion", 7.6),
    ("OVITO 3.17 OpenGL through llvmpipe", 34.0),
    ("VTK sphere impostors through llvmpipe", 67.0),
];
/// The target for the whole process on lavapipe, seconds.
const TARGET: f64 = 1.5;

pub fn run(args: Args) -> anyhow::Result<()> {
    let runs = args.runs.max(1);
    // Removed when dropped, also after an error or a signal.
    let scratch = cand_gpu::output::ScratchDir::new("cand-gpu-bench-render")?;
    let out = scratch.path().join("bench.png");
    report(&args, runs, &out)
}

fn report(args: &Args, runs: usize, out: &Path) -> anyhow::Result<()> {
    let (w, h) = args.size;
    let options = match &args.adapter {
        Some(name) => EngineOptions {
            adapter: Some(name.clone()),
        },
        None => EngineOptions::from_env(),
    };
    // The machine's load says how far these times can be trusted on a shared machine.
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into());
    // One untimed run first: it fills the OS file cache and Mesa's shader cache, as any
    // earlier run of the command would have.
    let first = in_process(&options, args, out)?;
    let mut per_run = Vec::with_capacity(runs);
    for _ in 0..runs {
        per_run.push(in_process(&options, args, out)?);
    }
    let adapter = per_run[0].1.clone();
    let mut whole = Vec::with_capacity(runs);
    for _ in 0..runs {
        whole.push(spawned(args, out)?);
    }
    println!(
        "default scene: {c}×{c}×{c} cells = {} atoms, the P surface traced through the cut, {w}×{h}, median and min of {runs} \
         runs after one untimed run ({:.2} s); GPU adapter: {adapter}; load average before: {load}",
        2 * (args.cells as u64).pow(3),
        first.0.iter().map(|(_, t)| t.as_secs_f64()).sum::<f64>(),
        c = args.cells
    );
    println!("{:<34} {:>10} {:>10}", "stage", "median (s)", "min (s)");
    let stages: Vec<&str> = per_run[0].0.iter().map(|(s, _)| *s).collect();
    for stage in &stages {
        let times: Vec<f64> = per_run.iter().map(|(r, _)| get(r, stage)).collect();
        println!("{stage:<34} {:>10.3} {:>10.3}", median(&times), min(&times));
    }
    let totals: Vec<f64> = per_run
        .iter()
        .map(|(r, _)| r.iter().map(|(_, t)| t.as_secs_f64()).sum())
        .collect();
    println!(
        "{:<34} {:>10.3} {:>10.3}",
        "total, in this process",
        median(&totals),
        min(&totals)
    );
    let (wall, cpu): (Vec<f64>, Vec<f64>) = whole.into_iter().unzip();
    let m = median(&wall);
    println!(
        "{:<34} {:>10.3} {:>10.3}",
        "whole process (cand-gpu render)",
        m,
        min(&wall)
    );
    println!(
        "{:<34} {:>10.3} {:>10.3}",
        "  its CPU time (user + system)",
        median(&cpu),
        min(&cpu)
    );
    println!("baselines, whole process on this kind of machine (2-core x86-64, llvmpipe):");
    for (name, t) in BASELINES {
        println!("  {name:<44} {t:>6.1} s   {:>5.1}× the median above", t / m);
    }
    println!(
        "  target on lavapipe                           ≤ {TARGET:.1} s   {}",
        if m <= TARGET { "met" } else { "not met" }
    );
    Ok(())
}

/// One run in this process: device, the P surface's mesh, then [`bench_default`]'s stages
/// (model, crystal and scene, pipelines, upload, render stages, PNG encode and rename).
fn in_process(
    options: &EngineOptions,
    args: &Args,
    out: &Path,
) -> anyhow::Result<(Vec<(&'static str, Duration)>, String)> {
    let mut stages = Vec::new();
    let t = Instant::now();
    let engine = Engine::new(options).map_err(|e| {
        anyhow::anyhow!(
            "{e}; `cand-gpu bench render` needs a GPU adapter (lavapipe: apt-get install mesa-vulkan-drivers)"
        )
    })?;
    stages.push(("device (adapter, device)", t.elapsed()));
    // The scene `cand-gpu render` draws: the P surface traced through the cut, no mesh.
    let timings = bench_default(&engine, args.size.0, args.size.1, args.cells, None, out)?;
    stages.extend(timings.stages.iter().copied());
    Ok((stages, timings.adapter))
}

/// Wall time and CPU time of one `cand-gpu render` of the default scene, process start to
/// exit.
fn spawned(args: &Args, out: &Path) -> anyhow::Result<(f64, f64)> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.arg("render")
        .arg("-q")
        .arg("--backend")
        .arg("gpu")
        .args(["--size", &format!("{}x{}", args.size.0, args.size.1)])
        .args(["--cells", &args.cells.to_string()])
        .args(["--res", &args.res.to_string()])
        .arg("-o")
        .arg(out);
    if let Some(a) = &args.adapter {
        cmd.args(["--adapter", a]);
    }
    let (t, cpu) = (Instant::now(), children_cpu());
    let status = cmd.status()?;
    let secs = t.elapsed().as_secs_f64();
    anyhow::ensure!(
        status.success(),
        "`cand-gpu render` of the default scene failed ({status})"
    );
    Ok((secs, children_cpu() - cpu))
}

/// User + system CPU seconds of this process's waited-for children (Linux `/proc`, in its
/// fixed 100 ticks per second; 0 elsewhere). On a shared machine the wall time of a render
/// that uses every core grows with the load; its CPU time much less.
fn children_cpu() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    // cutime and cstime are fields 16 and 17 of the line: 14th and 15th after the name.
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(13) + tick(14)) / 100.0
}

fn get(stages: &[(&str, Duration)], stage: &str) -> f64 {
    stages
        .iter()
        .find(|(s, _)| *s == stage)
        .map_or(0.0, |(_, t)| t.as_secs_f64())
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}
