//! `cand-gpu bench mesh`: the gyroid meshed at level 0 over one cell, on the GPU and on the
//! CPU, into memory and into a binary STL file, beside the extraction baselines.

use super::args::Common;
use super::timing::time;
use cand_gpu::mesh::{create_sink, Mesh, MeshKind, MeshMeta, MeshOptions, Mesher};
use cand_gpu::{Domain, Model};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Samples per edge, comma-separated.
    #[arg(long, default_value = "128,256,512", value_delimiter = ',')]
    pub sizes: Vec<u32>,
    /// Runs per measurement; the table shows the median.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    #[command(flatten)]
    pub common: Common,
}

fn mesher(n: u32, normals: bool) -> anyhow::Result<Mesher> {
    let model = Model::preset("G").expect("the gyroid is a preset");
    let mut o = MeshOptions::new(MeshKind::Surface);
    o.normals = normals;
    // The CPU path's largest slab: the whole field where it fits in 1 GiB of working memory.
    o.tile_samples = (1 << 30) / cand_gpu::mesh::MESH_BYTES_PER_SAMPLE;
    Ok(Mesher::new(&model, Domain::cube(1, n)?, o)?)
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    // Removed when dropped, also after an error or a signal.
    let scratch = cand_gpu::output::ScratchDir::new("cand-gpu-bench-mesh")?;
    report(args, scratch.path())
}

fn report(args: &Args, dir: &std::path::Path) -> anyhow::Result<()> {
    let runs = args.runs.max(1);
    let engine = super::backend::engine(&args.common)?;
    let adapter = engine
        .as_ref()
        .map_or("none".to_string(), |e| e.adapter_info().name.clone());
    let stl = dir.join("gyroid.stl");
    println!("gyroid surface, evaluation + marching cubes, median of {runs} runs; GPU adapter: {adapter}");
    println!(
        "{:>5} {:>10} {:>13} {:>12} {:>12} {:>12} {:>12}",
        "n³", "triangles", "(a) GPU mem", "(a) no nrm", "(b) GPU STL", "(c) CPU mem", "(c) CPU STL"
    );
    let to_stl = |m: &Mesher| -> anyhow::Result<()> {
        let mut sink = create_sink(&stl, &MeshMeta::default())?;
        Ok(m.run(&mut sink, &mut |_, _| {})?)
    };
    for &n in &args.sizes {
        let cpu = mesher(n, true)?;
        let mut triangles = 0;
        let mut count = |m: Mesh| triangles = m.triangles.len();
        let (a, a0, b) = match &engine {
            Some(e) => {
                let gpu = mesher(n, true)?.on_gpu(e)?;
                let bare = mesher(n, false)?.on_gpu(e)?;
                count(gpu.mesh()?);
                let a = time(runs, || Ok(drop(gpu.mesh()?)))?;
                let a0 = time(runs, || Ok(drop(bare.mesh()?)))?;
                let b = time(runs, || to_stl(&gpu))?;
                (format!("{a:.3}"), format!("{a0:.3}"), format!("{b:.3}"))
            }
            None => {
                count(cpu.mesh()?);
                ("-".into(), "-".into(), "-".into())
            }
        };
        let c = time(runs, || Ok(drop(cpu.mesh()?)))?;
        let c_stl = time(runs, || to_stl(&cpu))?;
        println!("{n:>5} {triangles:>10} {a:>13} {a0:>12} {b:>12} {c:>12.3} {c_stl:>12.3}");
    }
    println!(
        "seconds; (a) with analytic normals, then without. Baselines, extraction alone from a precomputed field, one core: \
         VTK 9.7 vtkFlyingEdges3D 256³ 0.096 s (629k triangles), scikit-image 0.26 marching_cubes 256³ 0.43 s"
    );
    Ok(())
}
