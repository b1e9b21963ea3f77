//! Marching cubes, gyroid at level 0 over one cell, on the CPU path and on the GPU.
//!
//! * `extract`: marching cubes alone on precomputed samples (no normals, then with analytic
//!   normals), the work the baselines do.
//! * `indexed`: evaluation + marching cubes with normals into an indexed mesh in memory.
//! * `indexed, one thread`: the same with rayon's work on one thread (the writer thread that
//!   takes the slabs stays), to set beside the one-core baselines.
//! * `stl`: the same streamed into a binary STL file.
//! * `gpu indexed`, `gpu stl`: both with evaluation and marching cubes on the device
//!   (`Mesher::on_gpu`), beside the CPU rows in the same run; skipped, and said so, when no
//!   adapter is found.
//!
//! Baselines on this kind of machine, extraction alone from a precomputed field, one core:
//! VTK 9.7 vtkFlyingEdges3D 256³ 0.096 s (629k triangles); scikit-image 0.26 marching_cubes
//! 256³ 0.43 s. Set `CAND_BENCH_512=1` to add 512³ to the end-to-end group (streamed in slabs,
//! so its memory stays bounded).

use cand_gpu::mesh::mc::{self, Scratch, Slab, TileMesh};
use cand_gpu::mesh::{create_sink, MeshKind, MeshMeta, MeshOptions, Mesher};
use cand_gpu::{Domain, Model};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn sizes() -> Vec<u32> {
    let mut v = vec![128, 256];
    if std::env::var_os("CAND_BENCH_512").is_some() {
        v.push(512);
    }
    v
}

fn mesher(n: u32) -> Mesher {
    let model = Model::preset("G").expect("a preset");
    let mut o = MeshOptions::new(MeshKind::Surface);
    o.tile_samples = 1 << 40; // one slab: the whole field at once
    Mesher::new(&model, Domain::cube(1, n).expect("a domain"), o).expect("a mesher")
}

fn extract(c: &mut Criterion) {
    let mut group = c.benchmark_group("mesh_extract");
    group.sample_size(10);
    for n in [128, 256] {
        let m = mesher(n);
        let values = m.sample(0, n as usize + 1).expect("samples");
        let slab = Slab {
            values: &values,
            x0: 0,
            planes: n as usize + 1,
        };
        let params = m.params();
        let mut scratch = Scratch::default();
        let mut out = TileMesh::default();
        mc::extract(&slab, &params, None, &mut scratch, &mut out).expect("a mesh");
        eprintln!(
            "gyroid {n}³: {} triangles, {} vertices",
            out.triangles.len(),
            out.positions.len()
        );
        group.bench_with_input(BenchmarkId::new("no normals", format!("{n}^3")), &n, |b, _| {
            b.iter(|| mc::extract(&slab, &params, None, &mut scratch, &mut out).expect("a mesh"))
        });
        let gradient = m.gradient();
        group.bench_with_input(BenchmarkId::new("normals", format!("{n}^3")), &n, |b, _| {
            b.iter(|| mc::extract(&slab, &params, gradient, &mut scratch, &mut out).expect("a mesh"))
        });
    }
    group.finish();
}

fn end_to_end(c: &mut Criterion) {
    let mut group = c.benchmark_group("mesh_eval_and_extract");
    group.sample_size(10);
    let dir = tempfile::tempdir().expect("a temporary directory");
    for n in sizes() {
        let model = Model::preset("G").expect("a preset");
        let domain = Domain::cube(1, n).expect("a domain");
        let m = Mesher::new(&model, domain, MeshOptions::new(MeshKind::Surface)).expect("a mesher");
        group.bench_with_input(BenchmarkId::new("indexed", format!("{n}^3")), &n, |b, _| {
            b.iter(|| m.mesh().expect("a mesh"))
        });
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .expect("a thread pool");
        group.bench_with_input(BenchmarkId::new("indexed, one thread", format!("{n}^3")), &n, |b, _| {
            b.iter(|| one.install(|| m.mesh().expect("a mesh")))
        });
        let path = dir.path().join("g.stl");
        let to_stl = |m: &Mesher| {
            let mut sink = create_sink(&path, &MeshMeta::default()).expect("a file");
            m.run(&mut sink, &mut |_, _| {}).expect("written")
        };
        group.bench_with_input(BenchmarkId::new("stl", format!("{n}^3")), &n, |b, _| {
            b.iter(|| to_stl(&m))
        });
        let Some(engine) = engine() else { continue };
        let g = Mesher::new(&model, domain, MeshOptions::new(MeshKind::Surface))
            .and_then(|m| m.on_gpu(engine))
            .expect("a GPU mesher");
        group.bench_with_input(BenchmarkId::new("gpu indexed", format!("{n}^3")), &n, |b, _| {
            b.iter(|| g.mesh().expect("a mesh"))
        });
        group.bench_with_input(BenchmarkId::new("gpu stl", format!("{n}^3")), &n, |b, _| {
            b.iter(|| to_stl(&g))
        });
    }
    group.finish();
}

fn engine() -> Option<&'static cand_gpu::gpu::Engine> {
    static ENGINE: std::sync::OnceLock<Option<cand_gpu::gpu::Engine>> = std::sync::OnceLock::new();
    ENGINE
        .get_or_init(|| {
            cand_gpu::gpu::quiet_loader();
            cand_gpu::gpu::Engine::new(&cand_gpu::gpu::EngineOptions::from_env())
                .map_err(|e| eprintln!("no GPU rows: {e}"))
                .ok()
        })
        .as_ref()
}

criterion_group!(benches, extract, end_to_end);
criterion_main!(benches);
