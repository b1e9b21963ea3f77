//! Atoms on the GPU against the CPU reference: foci of the examples, extrema candidates of
//! random models (cosine sums and finite-difference Laplacians), supercells of random
//! crystals. Runs on whatever adapter wgpu finds (Mesa lavapipe in CI, where
//! `CAND_REQUIRE_GPU=1` makes a missing adapter a failure). Random cases use a fresh seed each
//! run (or `CAND_TEST_SEED`), printed on failure.

mod common;

use std::io::Write as _;
use std::path::Path;
use std::sync::OnceLock;

use cand_gpu::atoms::foci::{self, Candidate, Kind, Search};
use cand_gpu::atoms::write::{write_file, write_file_from, AtomBatches};
use cand_gpu::atoms::{build, Atom, AtomFormat, Crystal, Supercell};
use cand_gpu::gpu::{
    DeviceAtoms, DeviceCandidates, Engine, EngineOptions, GpuField, GpuFoci, GpuSupercell, KernelForm,
};
use cand_gpu::model::{AtomsSpec, Binary, Expr, Extremum, FociField, PeriodicSurface, Term};
use cand_gpu::{Domain, Model};
use common::{seed, Rng};

// ---------------------------------------------------------------------------------------------
// The shared engine and kernels, or a loud skip.

struct Gpu {
    engine: Engine,
    foci: GpuFoci,
    supercell: GpuSupercell,
    /// The supercell kernel in each form ([`KernelForm::ALL`]), whatever the adapter.
    forms: Vec<(KernelForm, GpuSupercell)>,
}

fn gpu() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| {
        // Keeps the Vulkan loader's XDG_RUNTIME_DIR lines out of the output. Every test that
        // opens a device comes here first, so no other thread is in the loader yet.
        cand_gpu::gpu::quiet_loader();
        common::open_engine(&EngineOptions::from_env()).map(|engine| Gpu {
            foci: GpuFoci::new(&engine).expect("the foci kernels compile"),
            supercell: GpuSupercell::new(&engine).expect("the supercell kernel compiles"),
            forms: KernelForm::ALL
                .iter()
                .map(|&f| {
                    let e = engine.with_kernel_form(f);
                    (
                        f,
                        GpuSupercell::new(&e).expect("the supercell kernel compiles in each form"),
                    )
                })
                .collect(),
            engine,
        })
    })
    .as_ref()
}

macro_rules! gpu_or_skip {
    () => {
        match gpu() {
            Some(g) => g,
            None => return,
        }
    };
}

// ---------------------------------------------------------------------------------------------
// Random numbers: SplitMix64 with a printed seed.

fn seeded(name: &str, f: impl FnOnce(&mut Rng)) {
    let s = seed();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut Rng(s))));
    if let Err(e) = r {
        let _ = writeln!(std::io::stderr(), "{name} failed with CAND_TEST_SEED={s}");
        std::panic::resume_unwind(e);
    }
}

/// A surface periodic over one cell: integer h, λ = 1 (or h doubled with λ = 2).
fn random_surface(rng: &mut Rng) -> PeriodicSurface {
    let terms = (0..rng.int(1, 6))
        .map(|_| {
            let h = [0; 3].map(|_| rng.int(-2, 2) as f64);
            let lambda = [1.0, 2.0][rng.int(0, 1) as usize];
            Term::new(
                rng.range(-2.0, 2.0),
                h.map(|x| x * lambda),
                rng.range(-3.2, 3.2),
                lambda,
            )
        })
        .collect();
    PeriodicSurface::new(terms).with_level(rng.range(-0.5, 0.5))
}

/// A random model: a cosine sum (analytic ρ) or, with `sampled`, an operation that is not one
/// (min/max of surfaces), whose ρ is the finite-difference Laplacian.
fn random_model(rng: &mut Rng, sampled: bool) -> Model {
    let surfaces: Vec<PeriodicSurface> = (0..3).map(|_| random_surface(rng)).collect();
    let s = |i: usize| Expr::Surface(i);
    let phi = if sampled {
        match rng.int(0, 3) {
            0 => Expr::binary(Binary::UnionMin, s(0), s(1)),
            1 => Expr::binary(Binary::UnionMax, s(0), s(1)),
            2 => Expr::Extremum(Extremum::Max, vec![s(0), s(1), s(2)]),
            _ => Expr::binary(Binary::DifferenceMin, s(2), s(0)),
        }
    } else {
        match rng.int(0, 2) {
            0 => s(0),
            1 => Expr::binary(
                Binary::Add,
                s(0),
                Expr::binary(Binary::Mul, Expr::Num(rng.range(-2.0, 2.0)), s(1)),
            ),
            _ => Expr::Modulate(Box::new(s(1)), Box::new(s(2)), rng.range(1.0, 5.0)),
        }
    };
    Model::new(vec!["A".into(), "B".into(), "C".into()], surfaces, phi)
}

// ---------------------------------------------------------------------------------------------
// Foci.

fn examples() -> Vec<(String, Model)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut out = Vec::new();
    let mut paths: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    paths.sort();
    for p in paths {
        if p.extension().is_some_and(|e| e == "toml") {
            let m = Model::load(&p).unwrap();
            if matches!(m.atoms, Some(AtomsSpec::Foci { .. })) {
                out.push((p.file_name().unwrap().to_string_lossy().into_owned(), m));
            }
        }
    }
    out
}

/// Periodic distance (largest axis) between fractional positions.
fn dist(x: [f64; 3], y: [f64; 3]) -> f64 {
    (0..3)
        .map(|k| (x[k] - y[k]).rem_euclid(1.0))
        .map(|d| d.min(1.0 - d))
        .fold(0.0, f64::max)
}

#[test]
fn example_foci_sites_agree_between_gpu_and_cpu() {
    let g = gpu_or_skip!();
    let found = examples();
    let names: Vec<&str> = found.iter().map(|(n, _)| n.as_str()).collect();
    for want in [
        "fig14_bcc_from_p.toml",
        "fig14_bcc_from_d.toml",
        "fig15_basi2_cubic.toml",
        "fig15_basi2_layer.toml",
    ] {
        assert!(names.contains(&want), "{want} is a foci example: {names:?}");
    }
    for (name, model) in &found {
        for res in [16, 24, 31, 32] {
            let (cpu, _) = build::crystal(model, res).unwrap();
            let (gpu, _) = build::crystal_on(model, res, &g.engine).unwrap();
            assert_eq!(cpu.kinds, gpu.kinds, "{name} at {res}");
            assert_eq!(cpu.sites.len(), gpu.sites.len(), "{name} at {res}");
            for (c, d) in cpu.sites.iter().zip(&gpu.sites) {
                assert!(
                    c.kind == d.kind && dist(c.frac, d.frac) < 1e-7,
                    "{name} at {res}: CPU {c:?}, GPU {d:?}"
                );
            }
        }
    }
}

/// The CPU rule applied to the device's own grid, read back: exactly the kernel's answer.
fn cpu_candidates_of(field: &GpuField) -> Vec<Candidate> {
    let n = field.domain().shape()[0] as usize;
    let grid: Vec<f64> = field.read().unwrap().into_iter().map(f64::from).collect();
    foci::candidates(&grid, n)
}

#[test]
fn extrema_kernel_equals_the_cpu_rule_on_the_same_grid() {
    let g = gpu_or_skip!();
    seeded("extrema_kernel_equals_the_cpu_rule_on_the_same_grid", |rng| {
        for case in 0..12 {
            let model = random_model(rng, case % 2 == 1);
            let field = if rng.int(0, 1) == 0 {
                FociField::Laplacian
            } else {
                FociField::Phi
            };
            let res = rng.int(5, 40) as u32;
            let search = foci::search(&model, &field, res).unwrap();
            let grid = g.foci.sample(&search, res).unwrap();
            let gpu = g.foci.candidates(&grid).unwrap().0;
            let cpu = cpu_candidates_of(&grid);
            assert!(!cpu.is_empty(), "case {case}: a periodic field has extrema");
            assert_eq!(gpu, cpu, "case {case}: {:?} at {res}", model.phi);
        }
    });
}

#[test]
fn recorded_foci_kernels_equal_the_blocking_ones() {
    let g = gpu_or_skip!();
    seeded("recorded_foci_kernels_equal_the_blocking_ones", |rng| {
        for case in 0..8 {
            let model = random_model(rng, case % 2 == 1);
            let res = rng.int(5, 32) as u32;
            let search = foci::search(&model, &FociField::Phi, res).unwrap();
            let phi = g.foci.sample(&search, res).unwrap();
            let domain = phi.domain();
            // Blocking: the Laplacian, then its candidates.
            let rho = GpuField::new(&g.engine, domain).unwrap();
            g.foci.laplacian(&phi, &rho).unwrap();
            let (want, want_non_finite) = g.foci.candidates(&rho).unwrap();
            // Recorded: both into one encoder, nothing submitted until the test does; a
            // capacity that may be too small, so the count tells.
            let recorded = GpuField::new(&g.engine, domain).unwrap();
            let capacity = [want.len() as u32, rng.int(0, 3) as u32, rng.int(0, 300) as u32][rng.int(0, 2) as usize];
            let mut encoder = g.engine.device().create_command_encoder(&Default::default());
            g.foci.record_laplacian(&mut encoder, &phi, &recorded).unwrap();
            let found = g.foci.record_candidates(&mut encoder, &recorded, capacity).unwrap();
            assert!(found.buffer.usage().contains(DeviceCandidates::USAGE));
            let bytes = submit_and_read(&g.engine, encoder, &found.buffer, found.bytes());
            let what = format!("case {case}: {:?} at {res}, capacity {capacity}", model.phi);
            let bits = |f: &GpuField| f.read().unwrap().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&recorded), bits(&rho), "{what}: the recorded Laplacian");
            let (got, non_finite) = DeviceCandidates::decode(&bytes);
            assert_eq!(non_finite, want_non_finite, "{what}: non-finite samples");
            match got {
                Ok(got) => assert_eq!(got, want, "{what}: candidates"),
                Err(count) => {
                    assert!(
                        count > capacity as u64,
                        "{what}: an overflow reports more than the room"
                    );
                    assert_eq!(count, want.len() as u64, "{what}: the count of an overflow");
                }
            }
        }
    });
}

#[test]
fn extrema_kernel_keeps_ties_plateaus_and_overflowing_counts() {
    let g = gpu_or_skip!();
    seeded("extrema_kernel_keeps_ties_plateaus_and_overflowing_counts", |rng| {
        for case in 0..6 {
            // A few levels only: plateaus and ties everywhere, and far more candidates than
            // the first buffer holds, so the search must run again with a bigger one.
            let n = rng.int(3, 24) as u32;
            let levels = rng.int(2, 5);
            let domain = Domain::cube(1, n).unwrap();
            let field = GpuField::new(&g.engine, domain).unwrap();
            let pitch = field.row_pitch() as usize;
            let mut host = vec![f32::NAN; n as usize * n as usize * pitch];
            for row in host.chunks_mut(pitch) {
                for v in &mut row[..n as usize] {
                    *v = rng.int(0, levels - 1) as f32;
                }
            }
            g.engine
                .queue()
                .write_buffer(field.buffer(), 0, bytemuck::cast_slice(&host));
            let gpu = g.foci.candidates(&field).unwrap().0;
            let cpu = cpu_candidates_of(&field);
            assert_eq!(gpu, cpu, "case {case}: {n}³ samples, {levels} levels");
            if n >= 16 {
                assert!(
                    gpu.len() > 256,
                    "case {case}: the overflow path ran ({} candidates)",
                    gpu.len()
                );
            }
        }
    });
}

/// The worst of (sample − neighbour) over the 26 neighbours for a maximum (the reverse for a
/// minimum): ≥ 0 where the CPU's f64 grid has the candidate, and small where it is a near-tie.
fn margin(grid: &[f64], n: usize, index: usize, kind: Kind) -> f64 {
    let (i, j, k) = (index / (n * n), index / n % n, index % n);
    let c = grid[index];
    let mut worst = f64::INFINITY;
    for di in [n - 1, 0, 1] {
        for dj in [n - 1, 0, 1] {
            for dk in [n - 1, 0, 1] {
                if (di, dj, dk) == (0, 0, 0) {
                    continue;
                }
                let v = grid[((i + di) % n * n + (j + dj) % n) * n + (k + dk) % n];
                worst = worst.min(if kind == Kind::Max { c - v } else { v - c });
            }
        }
    }
    worst
}

#[test]
fn gpu_candidates_match_the_cpu_search_up_to_near_ties() {
    let g = gpu_or_skip!();
    seeded("gpu_candidates_match_the_cpu_search_up_to_near_ties", |rng| {
        for case in 0..16 {
            let sampled = case % 2 == 1;
            let model = random_model(rng, sampled);
            let res = rng.int(6, 36) as u32;
            let n = res as usize;
            let search = foci::search(&model, &FociField::Laplacian, res).unwrap();
            let cpu_grid = foci::sample(&search, res).unwrap();
            let gpu_field = g.foci.sample(&search, res).unwrap();
            let gpu_grid = gpu_field.read().unwrap();
            // The grid's bound: the evaluator's 1e-5 · M, and for the finite-difference ρ that
            // error through the stencil's weights (12 n² in all) plus f32 rounding of its sums.
            let tol = match &search {
                Search::Analytic(s) => 1e-5 * (s.amplitude() + s.level.abs()),
                Search::Sampled { expr, surfaces, .. } => {
                    let m = expr.magnitude(surfaces, 1.0);
                    12.0 * (n * n) as f64 * (1e-5 * m + 8.0 * m * f32::EPSILON as f64)
                }
            };
            let worst = cpu_grid
                .iter()
                .zip(&gpu_grid)
                .map(|(c, g)| (c - *g as f64).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= tol,
                "case {case}: grid error {worst} > {tol} ({:?}, {res})",
                model.phi
            );
            let cpu = foci::candidates(&cpu_grid, n);
            let gpu = g.foci.candidates(&gpu_field).unwrap().0;
            assert!(!cpu.is_empty() && !gpu.is_empty(), "case {case}");
            let key = |c: &Candidate| (c.index, c.kind);
            let cpu_keys: Vec<_> = cpu.iter().map(key).collect();
            let gpu_keys: Vec<_> = gpu.iter().map(key).collect();
            for (index, kind) in cpu_keys.iter().filter(|k| !gpu_keys.contains(k)) {
                let m = margin(&cpu_grid, n, *index, *kind);
                assert!(
                    m <= 2.0 * tol,
                    "case {case}: CPU {kind:?} at {index} (margin {m}) missing on the GPU"
                );
            }
            for (index, kind) in gpu_keys.iter().filter(|k| !cpu_keys.contains(k)) {
                let m = margin(&cpu_grid, n, *index, *kind);
                assert!(
                    m >= -2.0 * tol,
                    "case {case}: GPU {kind:?} at {index} (margin {m}) is no CPU candidate"
                );
            }
        }
    });
}

#[test]
fn non_periodic_models_are_refused_on_the_gpu_as_on_the_cpu() {
    let g = gpu_or_skip!();
    let m = Model::new(
        vec!["X".into()],
        vec![PeriodicSurface::new(vec![Term::new(1.0, [1.0, 0.0, 0.0], 0.0, 0.7)])],
        Expr::Surface(0),
    );
    let err = g.foci.foci(&m, &FociField::Laplacian, 16).unwrap_err();
    assert!(
        matches!(
            err,
            cand_gpu::gpu::GpuFociError::Search(foci::FociError::NotCellPeriodic)
        ),
        "{err}"
    );
}

#[test]
fn a_gpu_shaped_engine_with_staging_readbacks_agrees_too() {
    // Skips (or fails under CAND_REQUIRE_GPU=1) like every other test here.
    gpu_or_skip!();
    // An application's device without mappable storage buffers: every readback goes through a
    // staging copy, as on discrete GPUs; and 64 lanes per workgroup, as a GPU gets.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("an adapter");
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("application device"),
        ..Default::default()
    }))
    .expect("a device");
    let base = Engine::from_device(device, queue);
    let config = cand_gpu::gpu::KernelConfig {
        workgroup: 64.min(base.limits().max_compute_invocations_per_workgroup),
        // The kernels' GPU shape too, so their stores go through staging copies as on a GPU.
        form: KernelForm::Hardware,
        ..base.kernel_config().clone()
    };
    let engine = base.with_kernel_config(config);
    let other = Gpu {
        foci: GpuFoci::new(&engine).expect("the foci kernels compile"),
        supercell: GpuSupercell::new(&engine).expect("the supercell kernel compiles"),
        forms: Vec::new(),
        engine,
    };
    seeded("a_gpu_shaped_engine_with_staging_readbacks_agrees_too", |rng| {
        for (name, model) in examples() {
            let (cpu, _) = build::crystal(&model, 24).unwrap();
            let (gpu, _) = build::crystal_on(&model, 24, &other.engine).unwrap();
            assert_eq!(cpu.sites.len(), gpu.sites.len(), "{name}");
            for (c, d) in cpu.sites.iter().zip(&gpu.sites) {
                assert!(
                    c.kind == d.kind && dist(c.frac, d.frac) < 1e-7,
                    "{name}: CPU {c:?}, GPU {d:?}"
                );
            }
        }
        for case in 0..4 {
            let model = random_model(rng, case % 2 == 1);
            let res = rng.int(5, 30) as u32;
            let search = foci::search(&model, &FociField::Laplacian, res).unwrap();
            let grid = other.foci.sample(&search, res).unwrap();
            assert_eq!(
                other.foci.candidates(&grid).unwrap().0,
                cpu_candidates_of(&grid),
                "case {case}"
            );
        }
        for case in 0..4 {
            let crystal = random_crystal(rng);
            let reps = [0; 3].map(|_| rng.int(1, 9) as u32);
            let batch = rng.int(1, 300) as u64;
            check_stream(
                &other,
                &crystal,
                reps,
                batch,
                &format!("staging case {case}: {reps:?}, batch {batch}"),
            );
        }
    });
}

// ---------------------------------------------------------------------------------------------
// Supercells.

fn random_crystal(rng: &mut Rng) -> Crystal {
    let mut cell = [[0.0; 3]; 3];
    for (a, row) in cell.iter_mut().enumerate() {
        row[a] = rng.range(1.0, 10.0);
        if rng.int(0, 1) == 1 {
            // Triclinic: tilt the vector.
            for (b, x) in row.iter_mut().enumerate() {
                if b != a {
                    *x = rng.range(-3.0, 3.0);
                }
            }
        }
    }
    let mut c = Crystal {
        cell,
        kinds: Vec::new(),
        sites: Vec::new(),
    };
    let symbols = ["Si", "O", "Ba", "Fe"];
    for _ in 0..rng.int(1, 7) {
        let s = symbols[rng.int(0, 3) as usize];
        let f = [0; 3].map(|_| match rng.int(0, 5) {
            0 => 0.0,
            1 => 1.0 - 1e-9,
            _ => rng.unit(),
        });
        c.push(s, f);
    }
    c.sort();
    c
}

/// Every atom of the stream against the CPU's, within the stated bound.
fn check_stream(g: &Gpu, crystal: &Crystal, reps: [u32; 3], batch: u64, what: &str) {
    let cell = Supercell::new(crystal, reps);
    let mut stream = g.supercell.stream(&cell, batch).unwrap();
    let mut n = 0u64;
    while let Some(atoms) = stream.next_atoms().unwrap() {
        for a in atoms {
            let want = cell.atom(n);
            check_atom(crystal, &cell, n, a, &want, what);
            n += 1;
        }
    }
    assert_eq!(n, cell.len(), "{what}: atoms streamed");
}

fn check_atom(crystal: &Crystal, cell: &Supercell, n: u64, got: &Atom, want: &Atom, what: &str) {
    assert_eq!(got.kind, want.kind, "{what}: kind of atom {n}");
    let reps = cell.reps;
    let idx = [0, 1, 2].map(|a| (want.frac[a] * reps[a] as f64).floor().min(reps[a] as f64 - 1.0));
    for x in 0..3 {
        // |Δ| ≤ 2⁻²¹ · Σₐ (iₐ + 1) |cₐ,ₓ| (see cand_gpu::gpu::supercell).
        let extent: f64 = (0..3).map(|a| (idx[a] + 1.0) * crystal.cell[a][x].abs()).sum();
        let bound = extent * 2f64.powi(-21) + 1e-12;
        let d = (got.pos[x] - want.pos[x]).abs();
        assert!(
            d <= bound,
            "{what}: atom {n} axis {x}: GPU {got:?} CPU {want:?}, |Δ| {d} > {bound}"
        );
        let df = (got.frac[x] - want.frac[x]).abs();
        assert!(
            df <= 2f64.powi(-21),
            "{what}: atom {n} frac {x}: GPU {got:?} CPU {want:?}"
        );
        assert!(
            (0.0..1.0).contains(&got.frac[x]),
            "{what}: atom {n} frac in [0, 1): {got:?}"
        );
    }
}

#[test]
fn gpu_supercells_equal_cpu_supercells_on_random_crystals() {
    let g = gpu_or_skip!();
    seeded("gpu_supercells_equal_cpu_supercells_on_random_crystals", |rng| {
        for case in 0..20 {
            let crystal = random_crystal(rng);
            let reps = [0; 3].map(|_| rng.int(1, 9) as u32);
            // Small batches cross kind and cell boundaries; 0 is the default size.
            let batch = [0, 1, 7, rng.int(2, 500) as u64][rng.int(0, 3) as usize];
            check_stream(
                g,
                &crystal,
                reps,
                batch,
                &format!("case {case}: {reps:?}, batch {batch}, {crystal:?}"),
            );
        }
    });
}

#[test]
fn gpu_ranges_of_a_supercell_are_its_stream_bit_for_bit() {
    let g = gpu_or_skip!();
    seeded("gpu_ranges_of_a_supercell_are_its_stream_bit_for_bit", |rng| {
        for case in 0..12 {
            let crystal = random_crystal(rng);
            let reps = [0; 3].map(|_| rng.int(1, 6) as u32);
            let cell = Supercell::new(&crystal, reps);
            let mut whole = Vec::new();
            let mut stream = g.supercell.stream(&cell, 0).unwrap();
            while let Some(atoms) = stream.next_atoms().unwrap() {
                whole.extend_from_slice(atoms);
            }
            let n = cell.len();
            for _ in 0..4 {
                let (a, b) = (rng.below(n + 1), rng.below(n + 1));
                let range = a.min(b)..a.max(b);
                let batch = [0, 1, rng.int(2, 50) as u64][rng.int(0, 2) as usize];
                let mut got = Vec::new();
                let mut stream = g.supercell.stream_range(&cell, range.clone(), batch).unwrap();
                while let Some(atoms) = stream.next_atoms().unwrap() {
                    got.extend_from_slice(atoms);
                }
                let want = &whole[range.start as usize..range.end as usize];
                assert_eq!(got.len(), want.len(), "case {case}: {reps:?} {range:?}");
                for (j, (x, y)) in got.iter().zip(want).enumerate() {
                    let bits = |a: &Atom| (a.kind, a.pos.map(f64::to_bits), a.frac.map(f64::to_bits));
                    assert_eq!(
                        bits(x),
                        bits(y),
                        "case {case}: {reps:?} {range:?} atom {}",
                        range.start + j as u64
                    );
                }
            }
            assert!(g.supercell.stream_range(&cell, 0..n + 1, 0).is_err(), "past the end");
        }
    });
}

/// The atoms `range` of `cell` from `kernel`'s stream, in batches of `batch`.
fn streamed(kernel: &GpuSupercell, cell: &Supercell, range: std::ops::Range<u64>, batch: u64) -> Vec<Atom> {
    let mut got = Vec::new();
    let mut stream = kernel.stream_range(cell, range, batch).unwrap();
    while let Some(atoms) = stream.next_atoms().unwrap() {
        got.extend_from_slice(atoms);
    }
    got
}

/// The bits of an atom, for equality that tells -0 from 0.
fn bits(a: &Atom) -> (usize, [u64; 3], [u64; 3]) {
    (a.kind, a.pos.map(f64::to_bits), a.frac.map(f64::to_bits))
}

fn assert_same_bits(got: &[Atom], want: &[Atom], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: atoms");
    if let Some(i) = (0..got.len()).find(|&i| bits(&got[i]) != bits(&want[i])) {
        let differing = (0..got.len()).filter(|&i| bits(&got[i]) != bits(&want[i])).count();
        panic!(
            "{what}: {differing} atoms differ, the first is {i}: {:?} against {:?}",
            got[i], want[i]
        );
    }
}

#[test]
fn supercell_kernel_forms_agree_bit_for_bit_on_random_crystals() {
    let g = gpu_or_skip!();
    seeded("supercell_kernel_forms_agree_bit_for_bit_on_random_crystals", |rng| {
        for case in 0..16 {
            let crystal = random_crystal(rng);
            let reps = [0; 3].map(|_| rng.int(1, 9) as u32);
            let cell = Supercell::new(&crystal, reps);
            let n = cell.len();
            let (a, b) = (rng.below(n + 1), rng.below(n + 1));
            let range = if rng.int(0, 2) == 0 { 0..n } else { a.min(b)..a.max(b) };
            let batch = [0, 1, 7, rng.int(2, 500) as u64][rng.int(0, 3) as usize];
            let what = format!("case {case}: {reps:?}, atoms {range:?}, batch {batch}, {crystal:?}");
            let (_, software) = &g.forms[0];
            let want = streamed(software, &cell, range.clone(), batch);
            for (form, kernel) in &g.forms[1..] {
                // Another batch size: batches must not matter either.
                let other = [0, 3, rng.int(2, 300) as u64][rng.int(0, 2) as usize];
                let got = streamed(kernel, &cell, range.clone(), other);
                assert_same_bits(
                    &got,
                    &want,
                    &format!("{form:?} form (batch {other}) against software, {what}"),
                );
                for (i, a) in got.iter().enumerate() {
                    let at = range.start + i as u64;
                    check_atom(
                        &crystal,
                        &cell,
                        at,
                        a,
                        &cell.atom(at),
                        &format!("{form:?} form, {what}"),
                    );
                }
            }
        }
    });
}

/// The bytes of `buffer` after `encoder` runs, copied back by the test itself (as an
/// application would).
fn submit_and_read(engine: &Engine, mut encoder: wgpu::CommandEncoder, buffer: &wgpu::Buffer, bytes: u64) -> Vec<u8> {
    let device = engine.device();
    let size = bytes.max(4).next_multiple_of(4);
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size.min(buffer.size()));
    engine.queue().submit([encoder.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("mapped"));
    device.poll(wgpu::PollType::wait_indefinitely()).expect("polled");
    let out = staging.slice(..).get_mapped_range().expect("mapped range")[..bytes as usize].to_vec();
    staging.unmap();
    out
}

#[test]
fn recorded_supercells_equal_their_streams_in_both_forms() {
    let g = gpu_or_skip!();
    // A binding limit of a few dozen atoms, so that recordings take several dispatches.
    let small: Vec<(KernelForm, GpuSupercell)> = KernelForm::ALL
        .iter()
        .map(|&form| {
            let config = cand_gpu::gpu::KernelConfig {
                max_binding: 37 * 32 * 4,
                form,
                ..g.engine.kernel_config().clone()
            };
            (form, GpuSupercell::new(&g.engine.with_kernel_config(config)).unwrap())
        })
        .collect();
    seeded("recorded_supercells_equal_their_streams_in_both_forms", |rng| {
        for case in 0..8 {
            let crystal = random_crystal(rng);
            let reps = [0; 3].map(|_| rng.int(1, 7) as u32);
            let cell = Supercell::new(&crystal, reps);
            let n = cell.len();
            for (form, kernel) in g.forms.iter().chain(&small) {
                // Two recordings in one encoder: a range, then the whole supercell.
                let (a, b) = (rng.below(n + 1), rng.below(n + 1));
                let part = a.min(b)..a.max(b);
                let engine = &g.engine;
                let mut encoder = engine.device().create_command_encoder(&Default::default());
                let first = kernel.record(&mut encoder, &cell, part.clone()).unwrap();
                let whole = kernel.record(&mut encoder, &cell, 0..n).unwrap();
                assert!(whole.buffer.usage().contains(DeviceAtoms::USAGE));
                assert_eq!((first.first, first.count), (part.start, part.end - part.start));
                let what = format!("case {case}, {form:?} form: {reps:?}, {crystal:?}");
                let bytes = submit_and_read(engine, encoder, &whole.buffer, n * 32);
                let got = DeviceAtoms::decode(&bytes, crystal.kinds.len()).unwrap();
                assert_same_bits(
                    &got,
                    &streamed(kernel, &cell, 0..n, 0),
                    &format!("recorded whole, {what}"),
                );
                let encoder = engine.device().create_command_encoder(&Default::default());
                let bytes = submit_and_read(engine, encoder, &first.buffer, first.count * 32);
                let got = DeviceAtoms::decode(&bytes, crystal.kinds.len()).unwrap();
                assert_same_bits(
                    &got,
                    &streamed(kernel, &cell, part.clone(), 5),
                    &format!("recorded {part:?}, {what}"),
                );
            }
        }
    });
}

#[test]
fn gpu_supercell_of_millions_of_atoms_keeps_its_bound_at_the_far_corner() {
    let g = gpu_or_skip!();
    seeded(
        "gpu_supercell_of_millions_of_atoms_keeps_its_bound_at_the_far_corner",
        |rng| {
            let mut crystal = random_crystal(rng);
            crystal.sites.truncate(2);
            let reps = [rng.int(90, 130) as u32, rng.int(90, 130) as u32, 80];
            check_stream(g, &crystal, reps, 0, &format!("{reps:?}, {crystal:?}"));
        },
    );
}

#[test]
fn gpu_written_files_match_cpu_written_files_within_the_bound() {
    let g = gpu_or_skip!();
    let model = examples()
        .into_iter()
        .find(|(n, _)| n == "fig15_basi2_cubic.toml")
        .unwrap()
        .1;
    let (crystal, _) = build::crystal(&model, 24).unwrap();
    let cell = Supercell::new(&crystal, [5, 4, 3]);
    let dir = tempfile::tempdir().unwrap();
    for (format, ext) in [
        (AtomFormat::Extxyz, "xyz"),
        (AtomFormat::Lammps, "lmp"),
        (AtomFormat::Cif, "cif"),
        (AtomFormat::Poscar, "vasp"),
        (AtomFormat::Pdb, "pdb"),
    ] {
        let (a, b) = (
            dir.path().join(format!("cpu.{ext}")),
            dir.path().join(format!("gpu.{ext}")),
        );
        write_file(&a, Some(format), &cell, "t").unwrap();
        let mut stream = g.supercell.stream(&cell, 100).unwrap();
        write_file_from(&b, Some(format), &cell, "t", Some(&mut stream)).unwrap();
        let (a, b) = (std::fs::read_to_string(a).unwrap(), std::fs::read_to_string(b).unwrap());
        assert_eq!(a.lines().count(), b.lines().count(), "{ext}");
        for (la, lb) in a.lines().zip(b.lines()) {
            let (wa, wb): (Vec<&str>, Vec<&str>) = (la.split_whitespace().collect(), lb.split_whitespace().collect());
            assert_eq!(wa.len(), wb.len(), "{ext}: {la} / {lb}");
            for (x, y) in wa.iter().zip(&wb) {
                // The bound, plus one unit of the last printed digit (rounding may flip it).
                let unit = x.split_once('.').map_or(1.0, |(_, d)| 10f64.powi(-(d.len() as i32)));
                match (x.parse::<f64>(), y.parse::<f64>()) {
                    (Ok(x), Ok(y)) => assert!((x - y).abs() <= 2e-5 + unit, "{ext}: {la} / {lb}"),
                    _ => assert_eq!(x, y, "{ext}: {la} / {lb}"),
                }
            }
        }
    }
}

/// A source that stops one atom short.
struct Short(Vec<Atom>, bool);

impl AtomBatches for Short {
    fn next_batch(&mut self) -> std::io::Result<Option<&[Atom]>> {
        if std::mem::replace(&mut self.1, true) {
            return Ok(None);
        }
        Ok(Some(&self.0[1..]))
    }
}

#[test]
fn a_source_that_ends_early_is_an_error_and_leaves_no_file() {
    let mut c = Crystal::orthorhombic([2.0; 3]);
    c.push("Fe", [0.0; 3]);
    let cell = Supercell::new(&c, [2, 2, 2]);
    let atoms: Vec<Atom> = (0..cell.len()).map(|n| cell.atom(n)).collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("short.xyz");
    let mut short = Short(atoms, false);
    let err = write_file_from(&path, None, &cell, "t", Some(&mut short)).unwrap_err();
    assert!(err.to_string().contains("7"), "{err}");
    assert!(!path.exists());
}

#[test]
fn cli_backend_gpu_writes_the_same_lattice_as_the_cpu() {
    gpu_or_skip!();
    let dir = tempfile::tempdir().unwrap();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig14_bcc_from_d.toml");
    let mut texts = Vec::new();
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("{backend}.xyz"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
            .args([
                "atoms",
                model.to_str().unwrap(),
                "--cells",
                "3,2,4",
                "--backend",
                backend,
                "-o",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        texts.push(std::fs::read_to_string(out).unwrap());
    }
    let (a, b) = (&texts[0], &texts[1]);
    assert_eq!(a.lines().count(), b.lines().count());
    for (la, lb) in a.lines().zip(b.lines()).skip(2) {
        let wa: Vec<&str> = la.split_whitespace().collect();
        let wb: Vec<&str> = lb.split_whitespace().collect();
        assert_eq!(wa[0], wb[0]);
        for k in 1..4 {
            let (x, y): (f64, f64) = (wa[k].parse().unwrap(), wb[k].parse().unwrap());
            assert!((x - y).abs() <= 2e-5, "{la} / {lb}");
        }
    }
}
