//! The GPU engine sampling the gyroid and I-WP, against the CPU path and the floor.
//!
//! Per preset and size (128³, 256³, 384³ samples):
//! * `gpu_to_host`: the field delivered into a preallocated `Vec<f32>` (`eval_tile`);
//! * `gpu_on_device`: the field left in a preallocated device buffer (`eval_to_field`);
//! * `cpu`: `cpu::Evaluator::eval_tile` into a preallocated `Vec<f32>`;
//! * `floor_fill`: writing the same bytes into host memory (`fill` of a preallocated `Vec`).
//!
//! Peers (numpy's separable method, one core): gyroid 256³ 0.032 s, 384³ 0.102 s; I-WP 384³
//! 0.224 s. Planning (code generation and pipeline compilation) happens once, outside the
//! timed loop: `plan` times it apart, for a model the cache has not seen.
//!
//! Run: `cargo bench --bench eval -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;

use cand_gpu::cpu::Evaluator;
use cand_gpu::gpu::{Engine, EngineOptions, GpuField};
use cand_gpu::model::presets;
use cand_gpu::{Domain, Expr};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn eval(c: &mut Criterion) {
    cand_gpu::gpu::quiet_loader();
    let engine = match Engine::new(&EngineOptions::from_env()) {
        Ok(e) => Some(e),
        Err(e) => {
            eprintln!("no GPU adapter, GPU benchmarks skipped: {e}");
            None
        }
    };
    if let Some(e) = &engine {
        eprintln!(
            "adapter: {} ({:?}, {:?})",
            e.adapter_info().name,
            e.adapter_info().backend,
            e.adapter_info().device_type
        );
    }
    let sizes: Vec<u32> = std::env::var("CAND_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|n| n.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![128, 256, 384]);
    let mut group = c.benchmark_group("eval");
    group.sample_size(10);
    for preset in ["G", "P", "I-WP"] {
        let surfaces = [presets::find(preset).expect("a preset").0.surface(1)];
        let expr = Expr::Surface(0);
        for &n in &sizes {
            let domain = Domain::cube(1, n).expect("a domain");
            let tile = domain.full_tile();
            let mut out = vec![0f32; tile.len() as usize];
            let id = |what: &str| BenchmarkId::new(format!("{preset}/{what}"), format!("{n}^3"));
            if let Some(engine) = &engine {
                let gpu = engine.evaluator(&expr, &surfaces, domain).expect("an evaluator");
                group.bench_function(id("gpu_to_host"), |b| {
                    b.iter(|| gpu.eval_tile(&tile, &mut out).expect("evaluated"))
                });
                let field = GpuField::new(engine, domain).expect("a device field");
                group.bench_function(id("gpu_on_device"), |b| {
                    b.iter(|| gpu.eval_to_field(&field).expect("evaluated"))
                });
            }
            let cpu = Evaluator::new(&expr, &surfaces, domain).expect("no conv");
            group.bench_function(id("cpu"), |b| b.iter(|| cpu.eval_tile(&tile, &mut out).expect("sized")));
            group.bench_function(id("floor_fill"), |b| b.iter(|| out.fill(black_box(0.5))));
        }
    }
    if let Some(engine) = &engine {
        // Planning apart: a structure the cache has not seen yet, so it compiles each time.
        let surfaces = [presets::find("G").expect("a preset").0.surface(1)];
        let domain = Domain::cube(1, 64).expect("a domain");
        let mut k = 0.0;
        group.bench_function("plan/codegen+compile", |b| {
            b.iter(|| {
                k += 1.0;
                // A fresh engine keeps the pipeline cache empty.
                let fresh = Engine::from_device(engine.device().clone(), engine.queue().clone());
                fresh
                    .evaluator(
                        &Expr::Modulate(Box::new(Expr::Surface(0)), Box::new(Expr::Num(k)), 2.0),
                        &surfaces,
                        domain,
                    )
                    .expect("planned")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, eval);
criterion_main!(benches);
