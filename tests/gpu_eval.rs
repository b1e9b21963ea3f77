//! The GPU engine against the CPU reference, sample by sample, on whatever adapter wgpu finds
//! (Mesa lavapipe in CI, where `CAND_REQUIRE_GPU=1` makes a missing adapter a failure).
//!
//! The bound: |gpu − cpu| ≤ 1e-5 · M at every sample, M = `Expr::magnitude(surfaces, extent)`;
//! where M is infinite (division, negative powers) a first-order propagation of f32 rounding
//! through the tree gives the bound at each sample (see `propagated`). Random cases use a fresh
//! seed each run (or `CAND_TEST_SEED`), printed on failure.

mod common;

use cand_gpu::cpu::Evaluator;
use cand_gpu::gpu::KernelConfig;
use cand_gpu::gpu::{Engine, EngineOptions, GpuError, GpuField, GpuPoints};
use cand_gpu::model::{presets, Binary, Expr, Extremum, PeriodicSurface, Term};
use cand_gpu::{Domain, Tile, TilePlan};
use common::{engine, open_engine, seed, Rng};

// ---------------------------------------------------------------------------------------------
// The shared engine, or a loud skip.

macro_rules! engine_or_skip {
    () => {
        match engine() {
            Some(e) => e,
            None => return,
        }
    };
}

// ---------------------------------------------------------------------------------------------
// Random numbers: SplitMix64 with a printed seed.

// ---------------------------------------------------------------------------------------------
// The check: one helper for every entry point.

/// Extent of the domain in cell units: the coordinates' bound.
fn extent(d: &Domain) -> f64 {
    d.cells.iter().copied().max().unwrap_or(1) as f64
}

/// A first-order bound on the f32 error at r: 1e-5 relative at the surfaces, 1e-6 relative
/// per operation. None where it says nothing (a denominator or negative-power base within its
/// own error of zero, or a value beyond f32's range).
fn propagated(e: &Expr, s: &[PeriodicSurface], r: [f64; 3]) -> Option<(f64, f64)> {
    const U: f64 = 1e-6;
    let pr = |e: &Expr| propagated(e, s, r);
    let out = match e {
        Expr::Num(c) => (*c, c.abs() * U),
        Expr::Coord(a) => (r[*a], r[*a].abs() * U),
        Expr::Surface(i) => (s[*i].eval(r), 1e-5 * (s[*i].amplitude() + s[*i].level.abs())),
        Expr::Neg(a) => {
            let (v, d) = pr(a)?;
            (-v, d)
        }
        Expr::Abs(a) => {
            let (v, d) = pr(a)?;
            (v.abs(), d)
        }
        Expr::Pow(a, n) => {
            let (v, d) = pr(a)?;
            let m = *n as f64;
            let val = v.powi(*n);
            let err = if *n >= 0 {
                m * (v.abs() + d).powi(n - 1) * d
            } else {
                if v.abs() <= 2.0 * d {
                    return None;
                }
                -m * (v.abs() - d).powi(n - 1) * d
            };
            (val, err + m.abs() * U * val.abs())
        }
        Expr::Binary(op, a, b) => {
            let ((u, du), (w, dw)) = (pr(a)?, pr(b)?);
            let v = op.apply(u, w);
            let d = match op {
                Binary::Add | Binary::Sub | Binary::Sheet => du + dw + U * (u.abs() + w.abs()),
                Binary::Mul | Binary::Xor => u.abs() * dw + w.abs() * du + du * dw + U * v.abs(),
                Binary::Div => {
                    if w.abs() <= 2.0 * dw {
                        return None;
                    }
                    (du + v.abs() * dw) / (w.abs() - dw) + U * v.abs()
                }
                _ => du.max(dw),
            };
            (v, d)
        }
        Expr::Extremum(_, xs) => {
            let mut d = 0.0f64;
            for x in xs {
                d = d.max(pr(x)?.1);
            }
            (e.eval(s, r), d)
        }
        Expr::Intersection(xs, bs) => {
            let mut d = 0.0;
            for (x, b) in xs.iter().zip(bs) {
                let (u, du) = pr(x)?;
                let t = u - b;
                d += 2.0 * t.abs() * (du + U * b.abs()) + du * du + 3.0 * U * t * t;
            }
            (e.eval(s, r), d)
        }
        Expr::Modulate(a, b, m) => {
            let ((u, du), (w, dw)) = (pr(a)?, pr(b)?);
            (u + w / m, du + dw / m.abs() + U * (u.abs() + (w / m).abs()))
        }
        Expr::Conv(..) => return None,
    };
    (out.0.abs() < 1e30 && out.1.is_finite()).then_some(out)
}

/// Compares GPU values of `tile` with the CPU reference and panics with the first differing
/// sample and the largest error.
fn check(label: &str, expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain, tile: &Tile, gpu: &[f32]) {
    let cpu = Evaluator::new(expr, surfaces, domain).expect("the CPU evaluates it");
    let mut want = vec![0.0f64; tile.len() as usize];
    cpu.eval_tile(tile, &mut want).expect("sized");
    let m = expr.magnitude(surfaces, extent(&domain));
    let mut first: Option<String> = None;
    let (mut worst, mut worst_at, mut checked) = (0.0f64, 0usize, 0usize);
    for (n, (&g, &c)) in gpu.iter().zip(&want).enumerate() {
        let k = n as u64 % tile.size[2];
        let j = (n as u64 / tile.size[2]) % tile.size[1];
        let i = n as u64 / (tile.size[1] * tile.size[2]);
        let idx = [tile.start[0] + i, tile.start[1] + j, tile.start[2] + k];
        let tol = if m.is_finite() {
            1e-5 * m
        } else {
            match propagated(expr, surfaces, domain.point(idx)) {
                Some((_, d)) => d,
                None => continue,
            }
        };
        checked += 1;
        let err = if c.is_nan() && g.is_nan() {
            0.0
        } else {
            (g as f64 - c).abs()
        };
        // NaN errors count as bad: `err > tol` alone would let them pass.
        let bad = err.is_nan() || err > tol || (g.is_nan() && !c.is_nan());
        if err > worst || err.is_nan() {
            worst = if err.is_nan() { f64::INFINITY } else { err };
            worst_at = n;
        }
        if bad && first.is_none() {
            first = Some(format!(
                "sample {idx:?} (offset {n}): gpu {g} cpu {c} |err| {err:e} > tol {tol:e}"
            ));
        }
    }
    if let Some(f) = first {
        panic!(
            "{label}: GPU differs from CPU over tile {tile:?} of {domain}\n  first: {f}\n  largest |err| {worst:e} at offset {worst_at} \
             (gpu {} cpu {})\n  M = {m:e}; expr = {expr:?}",
            gpu[worst_at], want[worst_at]
        );
    }
    assert!(checked > 0 || !m.is_finite(), "{label}: nothing was compared");
}

/// Evaluates the whole domain and a sub-tile on the GPU into NaN-filled outputs (the second
/// run on the engine's dirty buffers) and checks both.
fn check_model(engine: &Engine, label: &str, expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain, rng: &mut Rng) {
    let gpu = engine
        .evaluator(expr, surfaces, domain)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let full = domain.full_tile();
    let mut out = vec![f32::NAN; full.len() as usize];
    gpu.eval_tile(&full, &mut out)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    check(label, expr, surfaces, domain, &full, &out);
    // Again into device buffers filled with NaN: a sample the kernel skips shows as NaN.
    engine.poison_scratch().expect("poisoned");
    let mut out = vec![f32::NAN; full.len() as usize];
    gpu.eval_tile(&full, &mut out)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    check(
        &format!("{label} (NaN-filled device buffers)"),
        expr,
        surfaces,
        domain,
        &full,
        &out,
    );
    let s = domain.shape();
    let start = [0, 1, 2].map(|a| rng.int(0, s[a] as i64 - 1) as u64);
    let size = [0, 1, 2].map(|a| rng.int(1, (s[a] - start[a]) as i64) as u64);
    let tile = Tile { start, size };
    let mut out = vec![f32::NAN; tile.len() as usize];
    gpu.eval_tile(&tile, &mut out)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    check(
        &format!("{label} (sub-tile, dirty buffers)"),
        expr,
        surfaces,
        domain,
        &tile,
        &out,
    );
}

/// A random domain of a few thousand samples whose sizes are rarely multiples of anything.
fn random_domain(rng: &mut Rng, max_samples: u64) -> Domain {
    loop {
        let cells = [0; 3].map(|_| rng.int(1, 2) as u32);
        let res = [0; 3].map(|_| rng.int(3, 29) as u32);
        let d = Domain::new(cells, res).expect("valid");
        if d.len() <= max_samples {
            return d;
        }
    }
}

fn preset(name: &str) -> PeriodicSurface {
    presets::find(name).expect("a preset").0.surface(1)
}

// ---------------------------------------------------------------------------------------------
// Tests.

#[test]
fn every_preset_matches_the_cpu() {
    let engine = engine_or_skip!();
    let seed = seed();
    let mut rng = Rng(seed);
    for p in presets::PRESETS {
        for n in if p.takes_n { vec![1, 3] } else { vec![1] } {
            let shift = [0; 3].map(|_| rng.range(-0.5, 0.5));
            let surface = p.surface(n).shifted(shift).with_level(rng.range(-0.5, 0.5));
            let domain = random_domain(&mut rng, 12_000);
            let label = format!("preset {} n={n} (seed {seed})", p.name);
            check_model(engine, &label, &Expr::Surface(0), &[surface], domain, &mut rng);
        }
    }
}

/// One expression per operation of the expression tree.
fn every_operation() -> Vec<Expr> {
    let s = Expr::Surface;
    let b = |op, x, y| Expr::binary(op, x, y);
    let mut v = vec![
        Expr::Num(0.75),
        Expr::Coord(0),
        Expr::Coord(1),
        Expr::Coord(2),
        b(Binary::Add, s(0), b(Binary::Mul, Expr::Coord(2), Expr::Num(0.4))),
        Expr::Neg(Box::new(s(0))),
        Expr::Abs(Box::new(s(1))),
        Expr::Pow(Box::new(s(0)), 2),
        Expr::Pow(Box::new(s(2)), 5),
        Expr::Pow(Box::new(s(0)), 0),
        Expr::Pow(Box::new(b(Binary::Add, s(3), Expr::Num(4.0))), -3),
        Expr::Extremum(Extremum::Min, vec![s(0), s(1), s(2)]),
        Expr::Extremum(Extremum::Max, vec![s(3), s(0), Expr::Num(0.2)]),
        Expr::Intersection(vec![s(0), s(1), s(2)], vec![0.25, -0.5, 0.0]),
        Expr::Modulate(Box::new(s(0)), Box::new(s(1)), 5.0),
        Expr::Modulate(Box::new(s(2)), Box::new(s(3)), -0.5),
        // A denominator kept away from zero (|P| ≤ 3), and one that crosses it.
        b(Binary::Div, s(0), b(Binary::Add, s(3), Expr::Num(3.5))),
        b(Binary::Div, s(0), s(1)),
    ];
    for op in [
        Binary::Add,
        Binary::Sub,
        Binary::Mul,
        Binary::UnionMin,
        Binary::UnionMax,
        Binary::DifferenceMin,
        Binary::DifferenceMax,
        Binary::Xor,
        Binary::Sheet,
    ] {
        v.push(b(op, s(0), s(1)));
    }
    v
}

#[test]
fn every_operation_matches_the_cpu() {
    let engine = engine_or_skip!();
    let seed = seed();
    let mut rng = Rng(seed);
    let surfaces: Vec<PeriodicSurface> = ["G", "I-WP", "D", "P"]
        .iter()
        .map(|n| {
            preset(n)
                .shifted([0; 3].map(|_| rng.range(-0.5, 0.5)))
                .with_level(rng.range(-0.3, 0.3))
        })
        .collect();
    for e in every_operation() {
        let domain = random_domain(&mut rng, 12_000);
        check_model(engine, &format!("{e:?} (seed {seed})"), &e, &surfaces, domain, &mut rng);
    }
}

fn random_surface(rng: &mut Rng) -> PeriodicSurface {
    let terms = (0..rng.int(1, 16))
        .map(|_| {
            let h = [0; 3].map(|_| rng.int(-3, 3) as f64);
            let lambda = [1.0, 0.5, 2.0, rng.range(0.4, 3.0)][rng.int(0, 3) as usize];
            Term::new(rng.range(-2.0, 2.0), h, rng.range(-3.2, 3.2), lambda)
        })
        .collect();
    let s = PeriodicSurface::new(terms)
        .shifted([0; 3].map(|_| rng.range(-1.0, 1.0)))
        .with_level(rng.range(-1.0, 1.0));
    if rng.int(0, 2) == 0 {
        s.scaled([0; 3].map(|_| rng.range(0.5, 2.0)))
    } else {
        s
    }
}

fn random_expr(rng: &mut Rng, depth: usize, n_surfaces: usize) -> Expr {
    let leaf = depth == 0 || rng.int(0, 4) == 0;
    if leaf {
        return match rng.int(0, 9) {
            0 => Expr::Num(rng.range(-2.0, 2.0)),
            1 => Expr::Coord(rng.int(0, 2) as usize),
            _ => Expr::Surface(rng.int(0, n_surfaces as i64 - 1) as usize),
        };
    }
    let sub = |rng: &mut Rng| Box::new(random_expr(rng, depth - 1, n_surfaces));
    match rng.int(0, 7) {
        0 => Expr::Neg(sub(rng)),
        1 => Expr::Abs(sub(rng)),
        2 => Expr::Pow(sub(rng), rng.int(-2, 4) as i32),
        3 | 4 => {
            let ops = [
                Binary::Add,
                Binary::Sub,
                Binary::Mul,
                Binary::Div,
                Binary::UnionMin,
                Binary::UnionMax,
                Binary::DifferenceMin,
                Binary::DifferenceMax,
                Binary::Xor,
                Binary::Sheet,
            ];
            Expr::Binary(ops[rng.int(0, 9) as usize], sub(rng), sub(rng))
        }
        5 => {
            let kind = if rng.int(0, 1) == 0 {
                Extremum::Min
            } else {
                Extremum::Max
            };
            Expr::Extremum(kind, (0..rng.int(1, 3)).map(|_| *sub(rng)).collect())
        }
        6 => {
            let n = rng.int(1, 3);
            Expr::Intersection(
                (0..n).map(|_| *sub(rng)).collect(),
                (0..n).map(|_| rng.range(-0.5, 0.5)).collect(),
            )
        }
        _ => {
            let m = rng.range(0.5, 4.0) * if rng.int(0, 1) == 0 { 1.0 } else { -1.0 };
            Expr::Modulate(sub(rng), sub(rng), m)
        }
    }
}

#[test]
fn random_models_match_the_cpu() {
    let engine = engine_or_skip!();
    let seed = seed();
    let mut rng = Rng(seed);
    let cases: usize = std::env::var("CAND_GPU_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(24);
    for case in 0..cases {
        let surfaces: Vec<PeriodicSurface> = (0..rng.int(1, 4)).map(|_| random_surface(&mut rng)).collect();
        let depth = rng.int(0, 4) as usize;
        let expr = random_expr(&mut rng, depth, surfaces.len());
        let domain = random_domain(&mut rng, 9_000);
        let label = format!("random case {case} (CAND_TEST_SEED={seed})");
        check_model(engine, &label, &expr, &surfaces, domain, &mut rng);
    }
}

#[test]
fn the_gpu_kernel_shape_matches_the_cpu_too() {
    let engine = engine_or_skip!();
    // The shape a discrete GPU gets (64 lanes, one vec4 per lane, one row per workgroup,
    // 256-byte alignments), run here on whatever adapter there is.
    let base = engine.kernel_config().clone();
    let gpu_like = KernelConfig {
        workgroup: 64.min(engine.limits().max_compute_invocations_per_workgroup),
        blocks: 1,
        uniform_align: base.uniform_align.max(256),
        storage_align: base.storage_align.max(256),
        cpu_threads: 0,
        ..base
    };
    let engine = engine.with_kernel_config(gpu_like);
    let seed = seed();
    let mut rng = Rng(seed);
    let surfaces: Vec<PeriodicSurface> = (0..4).map(|_| random_surface(&mut rng)).collect();
    for e in every_operation().into_iter().step_by(3) {
        let domain = random_domain(&mut rng, 12_000);
        check_model(
            &engine,
            &format!("GPU shape: {e:?} (seed {seed})"),
            &e,
            &surfaces,
            domain,
            &mut rng,
        );
    }
    let domain = Domain::new([1, 2, 1], [70, 33, 300]).expect("valid");
    check_model(
        &engine,
        &format!("GPU shape, many windows (seed {seed})"),
        &Expr::Surface(2),
        &surfaces,
        domain,
        &mut rng,
    );
}

#[test]
fn a_domain_beyond_one_binding_is_tiled_and_matches_the_cpu() {
    let engine = engine_or_skip!();
    // 330³ f32 samples are 137 MiB: more than lavapipe's 128 MiB storage binding.
    let domain = Domain::new([3, 3, 3], [110, 110, 110]).expect("valid");
    assert!(domain.len() * 4 > 128 << 20);
    let surfaces = [preset("G").shifted([0.1, 0.2, 0.3]).with_level(0.1), preset("I-WP")];
    let expr = Expr::binary(
        Binary::UnionMin,
        Expr::Surface(0),
        Expr::Modulate(Box::new(Expr::Surface(1)), Box::new(Expr::Coord(2)), 4.0),
    );
    let gpu = engine.evaluator(&expr, &surfaces, domain).expect("an evaluator");
    let mut streamed = vec![f32::NAN; domain.len() as usize];
    gpu.eval_tile(&domain.full_tile(), &mut streamed)
        .expect("streamed through the host");
    // Compare slab by slab so the f64 reference stays small.
    let slabs = TilePlan::new(domain, 4 << 20, 0);
    let layer = (domain.shape()[1] * domain.shape()[2]) as usize;
    for t in &slabs.tiles {
        let part = &streamed[t.start[0] as usize * layer..][..t.len() as usize];
        check("330³ streamed", &expr, &surfaces, domain, t, part);
    }
    drop(streamed);
    // The same field kept on the device, in slabs, read back; the buffer starts as NaN.
    let field = GpuField::new(engine, domain).expect("a device field");
    let nan = vec![f32::NAN; (field.buffer().size() / 4) as usize];
    engine
        .queue()
        .write_buffer(field.buffer(), 0, bytemuck::cast_slice(&nan));
    drop(nan);
    gpu.eval_to_field(&field).expect("kept on the device");
    assert_eq!(field.row_pitch(), 332);
    let back = field.read().expect("read back");
    for t in slabs.tiles.iter().step_by(3) {
        let part = &back[t.start[0] as usize * layer..][..t.len() as usize];
        check("330³ on the device", &expr, &surfaces, domain, t, part);
    }
}

#[test]
fn an_application_device_can_be_embedded() {
    if engine().is_none() {
        return;
    }
    // The application's own instance, adapter and device.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("an adapter");
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("application device"),
        ..Default::default()
    }))
    .expect("a device");
    let engine = Engine::from_device(device.clone(), queue.clone());
    let domain = Domain::new([2, 1, 1], [17, 31, 13]).expect("valid");
    let surfaces = [preset("D").with_level(0.2)];
    let gpu = engine
        .evaluator(&Expr::Surface(0), &surfaces, domain)
        .expect("an evaluator");
    let field = gpu.eval_to_device().expect("a device field");
    // The application reads the buffer itself.
    let bytes = field.buffer().size();
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("application staging"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("application copy"),
    });
    encoder.copy_buffer_to_buffer(field.buffer(), 0, &staging, 0, bytes);
    queue.submit([encoder.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("mapped"));
    device.poll(wgpu::PollType::wait_indefinitely()).expect("polled");
    let raw: Vec<f32> = bytemuck::cast_slice(&staging.slice(..).get_mapped_range().expect("a view")).to_vec();
    let pitch = field.row_pitch() as usize;
    let dense: Vec<f32> = raw.chunks(pitch).flat_map(|row| row[..13].to_vec()).collect();
    check(
        "embedded device",
        &Expr::Surface(0),
        &surfaces,
        domain,
        &domain.full_tile(),
        &dense,
    );
    check(
        "embedded eval_all",
        &Expr::Surface(0),
        &surfaces,
        domain,
        &domain.full_tile(),
        &gpu.eval_all().expect("eval_all"),
    );
}

#[test]
fn models_differing_only_in_numbers_share_a_pipeline() {
    if engine().is_none() {
        return;
    }
    // An engine of its own, so the pipeline count is this test's.
    let Some(engine) = open_engine(&EngineOptions::from_env()) else {
        return;
    };
    let domain = Domain::cube(1, 10).expect("valid");
    let make = |m: f64, level: f64, shift: f64| {
        let s = [preset("G").shifted([shift, 0.0, 0.0]).with_level(level), preset("P")];
        let e = Expr::Modulate(
            Box::new(Expr::Surface(0)),
            Box::new(Expr::binary(Binary::Sheet, Expr::Surface(1), Expr::Num(m))),
            3.0 * m,
        );
        (e, s)
    };
    let (e1, s1) = make(0.3, 0.1, 0.0);
    let (e2, s2) = make(0.7, -0.4, 0.25);
    let g1 = engine.evaluator(&e1, &s1, domain).expect("first");
    let g2 = engine.evaluator(&e2, &s2, domain).expect("second");
    assert_eq!(engine.cached_pipelines(), 1, "numbers must not make a new pipeline");
    let mut rng = Rng(7);
    for (g, e, s) in [(&g1, &e1, &s1), (&g2, &e2, &s2)] {
        check(
            "shared pipeline",
            e,
            s,
            domain,
            &domain.full_tile(),
            &g.eval_all().expect("eval"),
        );
    }
    check_model(&engine, "shared pipeline, sub-tiles", &e2, &s2, domain, &mut rng);
    let (e3, s3) = (
        Expr::binary(Binary::UnionMax, Expr::Surface(1), Expr::Surface(0)),
        s1.clone(),
    );
    engine.evaluator(&e3, &s3, domain).expect("third");
    assert_eq!(engine.cached_pipelines(), 2, "another structure is another pipeline");
}

#[test]
fn every_stage_compiles_once_per_engine() {
    if engine().is_none() {
        return;
    }
    // An engine of its own, so the pipeline count is this test's.
    let Some(engine) = open_engine(&EngineOptions::from_env()) else {
        return;
    };
    let stages = || {
        cand_gpu::gpu::GpuMarcher::new(&engine).expect("marching cubes");
        cand_gpu::gpu::GpuFoci::new(&engine).expect("foci");
        cand_gpu::gpu::GpuSupercell::new(&engine).expect("supercell");
    };
    stages();
    let compiled = engine.cached_pipelines();
    assert!(
        compiled >= 3,
        "each stage's pipelines are in the engine's cache: {compiled}"
    );
    stages();
    assert_eq!(engine.cached_pipelines(), compiled, "a second `new` compiles nothing");
}

#[test]
fn errors_are_values() {
    let engine = engine_or_skip!();
    let s = [preset("G")];
    let domain = Domain::cube(1, 8).expect("valid");
    let conv = Expr::Conv(Box::new(Expr::Surface(0)), Box::new(Expr::Surface(0)));
    let err = engine.evaluator(&conv, &s, domain).expect_err("conv is refused");
    assert!(
        matches!(err, GpuError::Model(_)) && err.to_string().contains("FFT"),
        "{err}"
    );
    assert!(matches!(
        engine.evaluator(&Expr::Surface(3), &s, domain).err(),
        Some(GpuError::Model(_))
    ));
    let gpu = engine.evaluator(&Expr::Surface(0), &s, domain).expect("an evaluator");
    let mut short = vec![0.0; 10];
    assert!(matches!(
        gpu.eval_tile(&domain.full_tile(), &mut short),
        Err(GpuError::OutputSize { want: 512, got: 10 })
    ));
    let outside = Tile {
        start: [4, 0, 0],
        size: [5, 1, 1],
    };
    assert!(matches!(
        gpu.eval_tile(&outside, &mut [0.0; 5]),
        Err(GpuError::TileOutside { .. })
    ));
    // A field far beyond the device's buffer size is refused before anything is allocated.
    let huge = Domain::cube(40, 100).expect("valid");
    let err = engine
        .evaluator(&Expr::Surface(0), &s, huge)
        .expect("an evaluator")
        .eval_to_device()
        .expect_err("too large");
    assert!(
        matches!(err, GpuError::TooLarge { .. }) && err.to_string().contains("bytes"),
        "{err}"
    );
    let err = Engine::new(&EngineOptions {
        adapter: Some("no such adapter 1234".into()),
    })
    .expect_err("no match");
    assert!(matches!(err, GpuError::AdapterNotFound { .. }), "{err}");
}

#[test]
fn a_destroyed_device_gives_errors_not_panics() {
    if engine().is_none() {
        return;
    }
    let engine = Engine::new(&EngineOptions::from_env()).expect("a second engine");
    let domain = Domain::cube(1, 12).expect("valid");
    let gpu = engine
        .evaluator(&Expr::Surface(0), &[preset("P")], domain)
        .expect("an evaluator");
    gpu.eval_all().expect("works before");
    engine.device().destroy();
    let err = gpu.eval_all().expect_err("fails after");
    eprintln!("after destroy: {err}");
    assert!(
        matches!(
            err,
            GpuError::DeviceLost { .. } | GpuError::Device { .. } | GpuError::Readback { .. }
        ),
        "{err}"
    );
}

#[test]
fn the_report_names_the_adapter() {
    if engine().is_none() {
        return;
    }
    let report = cand_gpu::gpu::adapters_report(&EngineOptions::from_env());
    assert!(
        report.contains("chosen: [") && report.contains("max_storage_buffer_binding_size"),
        "{report}"
    );
}

// ---------------------------------------------------------------------------------------------
// Points (`eval --at`): the field and its gradient at arbitrary points, GPU against CPU.

/// Bounds over the points within `r` cells of the origin: |value| ≤ m, every gradient
/// component ≤ g, |value| ≥ lo (0 where nothing is known).
fn point_bounds(e: &Expr, s: &[PeriodicSurface], r: f64) -> (f64, f64, f64) {
    let b = |e: &Expr| point_bounds(e, s, r);
    match e {
        Expr::Num(c) => (c.abs(), 0.0, c.abs()),
        Expr::Coord(_) => (r, 1.0, 0.0),
        Expr::Surface(i) => {
            let g = s[*i]
                .terms
                .iter()
                .map(|t| t.a.abs() * t.wave_vector().iter().fold(0.0f64, |m, k| m.max(k.abs())))
                .sum();
            (s[*i].amplitude() + s[*i].level.abs(), g, 0.0)
        }
        Expr::Neg(a) | Expr::Abs(a) => b(a),
        Expr::Pow(a, n) => {
            let (m, g, lo) = b(a);
            let k = *n as f64;
            if *n >= 0 {
                (m.powi(*n), k * m.powi(n - 1) * g, lo.powi(*n))
            } else {
                (lo.powi(*n), -k * lo.powi(n - 1) * g, m.powi(*n))
            }
        }
        Expr::Binary(op, a, c) => {
            let ((ma, ga, la), (mb, gb, lb)) = (b(a), b(c));
            match op {
                Binary::Add | Binary::Sub => (ma + mb, ga + gb, (la - mb).max(lb - ma).max(0.0)),
                Binary::Sheet => (ma + mb, ga + gb, 0.0),
                Binary::Mul | Binary::Xor => (ma * mb, ga * mb + ma * gb, la * lb),
                Binary::Div => (ma / lb, ga / lb + ma * gb / (lb * lb), la / mb),
                _ => (ma.max(mb), ga.max(gb), 0.0),
            }
        }
        Expr::Extremum(_, xs) => xs
            .iter()
            .map(b)
            .fold((0.0, 0.0, 0.0), |(m, g, _), (mx, gx, _)| (m.max(mx), g.max(gx), 0.0)),
        Expr::Intersection(xs, ls) => xs.iter().zip(ls).fold((0.0, 0.0, 0.0), |(m, g, _), (x, l)| {
            let (mx, gx, _) = b(x);
            (m + (mx + l.abs()).powi(2), g + 2.0 * (mx + l.abs()) * gx, 0.0)
        }),
        Expr::Modulate(a, c, k) => {
            let ((ma, ga, _), (mb, gb, _)) = (b(a), b(c));
            (ma + mb / k.abs(), ga + gb / k.abs(), 0.0)
        }
        Expr::Conv(..) => (f64::INFINITY, f64::INFINITY, 0.0),
    }
}

/// Whether a branch of min, max, abs or a difference is within `tol` (times its operands'
/// bounds) of switching at r: there the backends may take different branches, whose
/// gradients differ.
fn near_tie(e: &Expr, s: &[PeriodicSurface], r: [f64; 3], tol: f64) -> bool {
    let v = |e: &Expr| e.eval(s, r);
    let m = |e: &Expr| point_bounds(e, s, 4.0).0;
    let here = match e {
        Expr::Abs(a) | Expr::Binary(Binary::Sheet, a, _) => v(a).abs() < tol * m(a),
        Expr::Binary(Binary::UnionMin | Binary::UnionMax, a, b) => (v(a) - v(b)).abs() < tol * (m(a) + m(b)),
        Expr::Binary(Binary::DifferenceMin | Binary::DifferenceMax, a, b) => (v(a) + v(b)).abs() < tol * (m(a) + m(b)),
        Expr::Extremum(_, xs) => {
            let vals: Vec<f64> = xs.iter().map(v).collect();
            let scale: f64 = xs.iter().map(m).sum();
            (0..vals.len()).any(|i| (i + 1..vals.len()).any(|j| (vals[i] - vals[j]).abs() < tol * scale))
        }
        _ => false,
    };
    here || e.children().into_iter().any(|c| near_tie(c, s, r, tol))
}

/// The largest |h/λ| along one axis among the surfaces `e` uses.
fn largest_frequency(e: &Expr, s: &[PeriodicSurface]) -> f64 {
    let mut f = 0.0f64;
    fn used(e: &Expr, out: &mut Vec<usize>) {
        if let Expr::Surface(i) = e {
            out.push(*i);
        }
        e.children().into_iter().for_each(|c| used(c, out));
    }
    let mut slots = Vec::new();
    used(e, &mut slots);
    for i in slots {
        for t in &s[i].terms {
            f = t.h.iter().fold(f, |f, h| f.max((h / t.lambda).abs()));
        }
    }
    f
}

/// `n` random points in [-r, r)³.
fn random_points(rng: &mut Rng, n: usize, r: f64) -> Vec<[f64; 3]> {
    (0..n).map(|_| [0; 3].map(|_| rng.range(-r, r))).collect()
}

/// The largest errors seen, relative to each check's tolerance unit, over a test (printed
/// for the record: `cargo test -- --nocapture`).
#[derive(Default)]
struct Worst {
    value: f64,
    gradient: f64,
    /// Largest |gpu − cpu| of a value and of a gradient component.
    abs_value: f64,
    abs_gradient: f64,
    /// Points whose gradients were compared, and those skipped near a branch tie.
    compared: usize,
    skipped: usize,
}

impl Worst {
    fn report(&self, what: &str) {
        println!(
            "points, {what}: largest |gpu − cpu| {:.2e} (values), {:.2e} (gradients); relative to the bound's \
             unit M·F {:.2e}, G·F {:.2e}; gradients compared at {} points, {} skipped near a branch tie",
            self.abs_value, self.abs_gradient, self.value, self.gradient, self.compared, self.skipped
        );
    }
}

/// Evaluates `expr` at `points` on both backends, with and without the gradient, and checks
/// every value within 1e-5 · M · F and every gradient component within 1e-5 · G · F (the
/// bound of `cand_gpu::gpu::points`, 5 times over): M and G bound |φ| and |∂φ| over the
/// points' extent R, F = 1 + 2π f_max R' with R' = 1 for fields periodic with the cell
/// (wrapped into it) and R otherwise. Gradients are skipped near a branch tie.
fn check_points(
    gpu: &GpuPoints,
    label: &str,
    expr: &Expr,
    s: &[PeriodicSurface],
    points: &[[f64; 3]],
    worst: &mut Worst,
) {
    let extent = points.iter().flatten().fold(1.0f64, |m, c| m.max(c.abs()));
    let wrapped = cand_gpu::gpu::points::periodic_with_cell(expr, s);
    let reach = if wrapped { 1.0 } else { extent };
    let f = 1.0 + std::f64::consts::TAU * largest_frequency(expr, s) * reach;
    let (m, g, _) = point_bounds(expr, s, extent);
    let cpu_v = cand_gpu::cpu::points::eval_points(expr, s, points, false).unwrap();
    let cpu_g = cand_gpu::cpu::points::eval_points(expr, s, points, true).unwrap();
    let gpu_v = gpu
        .eval(expr, s, points, false)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let gpu_g = gpu
        .eval(expr, s, points, true)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    assert_eq!(gpu_v.len(), points.len(), "{label}");
    assert_eq!(gpu_g.len(), 4 * points.len(), "{label}");
    let (mut skipped, mut compared) = (0usize, 0usize);
    for (i, r) in points.iter().enumerate() {
        // Where the bound is infinite (a division by something that can be 0), the
        // first-order propagation of the grid tests, times F, at this point.
        let tol_v = if m.is_finite() {
            1e-5 * m * f
        } else {
            match propagated(expr, s, *r) {
                Some((_, d)) => d * f,
                None => continue,
            }
        };
        for (what, gv, cv) in [
            ("φ", gpu_v[i], cpu_v[i]),
            ("φ (gradient kernel)", gpu_g[4 * i], cpu_g[4 * i]),
        ] {
            let err = (gv - cv).abs();
            assert!(
                err <= tol_v,
                "{label}: point {i} {r:?}: {what} gpu {gv} cpu {cv}, |err| {err:e} > {tol_v:e} (M {m:e}, F {f})"
            );
            worst.value = worst.value.max(err / (m * f));
            worst.abs_value = worst.abs_value.max(err);
        }
        if !g.is_finite() || near_tie(expr, s, *r, 1e-4 * f) {
            skipped += 1;
            continue;
        }
        compared += 1;
        let tol_g = 1e-5 * g * f;
        for a in 0..3 {
            let (gv, cv) = (gpu_g[4 * i + 1 + a], cpu_g[4 * i + 1 + a]);
            let err = (gv - cv).abs();
            assert!(
                err <= tol_g,
                "{label}: point {i} {r:?}: ∂φ/∂{} gpu {gv} cpu {cv}, |err| {err:e} > {tol_g:e} (G {g:e}, F {f})",
                ["x", "y", "z"][a]
            );
            worst.gradient = worst.gradient.max(err / (g * f));
            worst.abs_gradient = worst.abs_gradient.max(err);
        }
    }
    worst.compared += compared;
    worst.skipped += skipped;
}

#[test]
fn points_match_the_cpu_for_presets_and_operations() {
    let engine = engine_or_skip!();
    let gpu = GpuPoints::new(engine);
    let seed = seed();
    let mut rng = Rng(seed);
    let mut worst = Worst::default();
    for p in presets::PRESETS {
        let n = if p.takes_n { 3 } else { 1 };
        let surface = p
            .surface(n)
            .shifted([0; 3].map(|_| rng.range(-0.5, 0.5)))
            .with_level(rng.range(-0.5, 0.5));
        let points = {
            let n = rng.int(1, 700) as usize;
            random_points(&mut rng, n, 2.0)
        };
        let label = format!("preset {} (seed {seed})", p.name);
        check_points(&gpu, &label, &Expr::Surface(0), &[surface], &points, &mut worst);
    }
    let surfaces: Vec<PeriodicSurface> = ["G", "I-WP", "D", "P"]
        .iter()
        .map(|n| {
            preset(n)
                .shifted([0; 3].map(|_| rng.range(-0.5, 0.5)))
                .with_level(rng.range(-0.3, 0.3))
        })
        .collect();
    for e in every_operation() {
        let points = {
            let n = rng.int(1, 900) as usize;
            random_points(&mut rng, n, 2.0)
        };
        check_points(
            &gpu,
            &format!("{e:?} (seed {seed})"),
            &e,
            &surfaces,
            &points,
            &mut worst,
        );
    }
    worst.report("presets and operations");
    assert!(
        worst.compared > 4 * worst.skipped,
        "gradients compared at {} points, skipped at {}",
        worst.compared,
        worst.skipped
    );
}

#[test]
fn points_match_the_cpu_for_random_models_far_points_and_many_batches() {
    let engine = engine_or_skip!();
    let seed = seed();
    let mut rng = Rng(seed);
    let mut worst = Worst::default();
    // Batches of 8 points: every model below runs in many batches, the last one partial.
    let small = GpuPoints::new(engine).with_batch(8);
    let gpu = GpuPoints::new(engine);
    for case in 0..24 {
        let surfaces: Vec<PeriodicSurface> = (0..rng.int(1, 4)).map(|_| random_surface(&mut rng)).collect();
        let depth = rng.int(0, 3) as usize;
        let expr = random_expr(&mut rng, depth, surfaces.len());
        let points = {
            let n = rng.int(1, 300) as usize;
            random_points(&mut rng, n, 1.5)
        };
        let label = format!("random case {case} (CAND_TEST_SEED={seed})");
        let g = if case % 3 == 0 { &small } else { &gpu };
        check_points(g, &label, &expr, &surfaces, &points, &mut worst);
    }
    // Far from the origin: a periodic field is wrapped into the cell, so its error stays that
    // of one cell; a field of the coordinates is not, and its error grows with the distance.
    let gyroid = vec![preset("G").with_level(0.1)];
    let far = random_points(&mut rng, 1001, 1000.0);
    check_points(
        &small,
        &format!("far gyroid (seed {seed})"),
        &Expr::Surface(0),
        &gyroid,
        &far,
        &mut worst,
    );
    let graded = Expr::binary(
        Binary::Add,
        Expr::Surface(0),
        Expr::binary(Binary::Mul, Expr::Num(0.01), Expr::Coord(2)),
    );
    check_points(
        &gpu,
        &format!("graded gyroid (seed {seed})"),
        &graded,
        &gyroid,
        &far,
        &mut worst,
    );
    worst.report("random models, far points");
}

#[test]
fn points_refuse_what_f32_cannot_hold_and_keep_their_layout() {
    let engine = engine_or_skip!();
    let gpu = GpuPoints::new(engine);
    let gyroid = vec![preset("G")];
    let graded = Expr::binary(Binary::Add, Expr::Surface(0), Expr::Coord(0));
    // A field of the coordinates, beyond MAX_COORD: refused, not silently imprecise.
    let err = gpu.eval(&graded, &gyroid, &[[1e5, 0.0, 0.0]], false).unwrap_err();
    assert!(
        matches!(err, GpuError::Model(_)) && err.to_string().contains("--backend cpu"),
        "{err}"
    );
    // A periodic field at the same point is wrapped, and fine.
    let v = gpu.eval(&Expr::Surface(0), &gyroid, &[[1e5, 0.0, 0.0]], false).unwrap();
    assert!(v[0].abs() < 1e-5, "{v:?}");
    // A convolution has no pointwise value.
    let conv = Expr::Conv(Box::new(Expr::Surface(0)), Box::new(Expr::Surface(0)));
    assert!(matches!(
        gpu.eval(&conv, &gyroid, &[[0.0; 3]], false),
        Err(GpuError::Model(_))
    ));
    // No points, no values; a pole is ∞ on both backends.
    assert!(gpu.eval(&Expr::Surface(0), &gyroid, &[], true).unwrap().is_empty());
    let pole = Expr::binary(Binary::Div, Expr::Num(1.0), Expr::Coord(0));
    let v = gpu.eval(&pole, &gyroid, &[[0.1, 0.2, 0.3], [0.0; 3]], true).unwrap();
    assert!(v[0].is_finite() && !v[4].is_finite(), "{v:?}");
    // The same model twice uses one compiled kernel per form; values do not depend on the batch.
    let pts: Vec<[f64; 3]> = (0..37)
        .map(|i| [i as f64 * 0.031, 0.5 - i as f64 * 0.017, 0.2])
        .collect();
    let a = gpu.eval(&Expr::Surface(0), &gyroid, &pts, true).unwrap();
    let b = GpuPoints::new(engine)
        .with_batch(4)
        .eval(&Expr::Surface(0), &gyroid, &pts, true)
        .unwrap();
    assert_eq!(a, b);
}
