//! Marching cubes on the GPU against the CPU reference on the same samples: the same vertices
//! (keys) in the same order, positions within 1e-5 cell units, the same triangles, on fresh
//! random models every run (seed printed on failure, or set with `CAND_TEST_SEED`), across
//! slab seams, for surfaces, solids and sheets, periodic and not. `CAND_REQUIRE_GPU=1` (CI)
//! makes a missing adapter a failure.

mod common;

/// The embedding example, run by a test here (a binary of its own would cost a link).
#[path = "../examples/embed.rs"]
#[allow(dead_code)]
mod embed;

use cand_gpu::gpu::Engine;
use cand_gpu::mesh::{Mesh, MeshKind, MeshOptions, Mesher, Side};
use cand_gpu::model::{presets, Binary, Extremum};
use cand_gpu::{Domain, Expr, Model};
use common::{engine, seed, Rng};

const SHAPES: [&str; 7] = ["P", "D", "G", "I-WP", "Neovius", "FKS", "Lidinoid"];

/// A random model: one to three shifted presets combined by random operations, sometimes
/// graded along x (not periodic), sometimes in an anisotropic cell.
fn random_model(rng: &mut Rng) -> Model {
    let n = 1 + rng.below(3) as usize;
    let surfaces: Vec<_> = (0..n)
        .map(|_| {
            let (p, m) = presets::find(SHAPES[rng.below(SHAPES.len() as u64) as usize]).expect("a preset");
            p.surface(m).shifted([rng.unit(), rng.unit(), rng.unit()])
        })
        .collect();
    let mut phi = Expr::Surface(0);
    for s in 1..n {
        phi = match rng.below(4) {
            0 => Expr::binary(Binary::Add, phi, Expr::Surface(s)),
            1 => Expr::binary(Binary::UnionMin, phi, Expr::Surface(s)),
            2 => Expr::Extremum(Extremum::Max, vec![phi, Expr::Surface(s)]),
            _ => Expr::Modulate(Box::new(phi), Box::new(Expr::Surface(s)), rng.range(1.0, 5.0)),
        };
    }
    if rng.below(4) == 0 {
        phi = Expr::binary(
            Binary::Sub,
            phi,
            Expr::binary(Binary::Mul, Expr::Num(0.5), Expr::Coord(0)),
        );
    }
    let names = (0..n).map(|s| format!("s{s}")).collect();
    let mut m = Model::new(names, surfaces, phi);
    m.level = rng.range(-0.3, 0.3);
    if rng.below(3) == 0 {
        m.cell = [rng.range(0.5, 3.0), rng.range(0.5, 3.0), rng.range(0.5, 3.0)];
    }
    m
}

fn options(kind: MeshKind, level: f64, tile_samples: u64) -> MeshOptions {
    let mut o = MeshOptions::new(kind);
    o.level = level;
    o.keys = true;
    o.tile_samples = tile_samples;
    o
}

/// The reference: the field sampled on the device, marching cubes on the CPU in thin slabs.
fn cpu_mesh(engine: &Engine, model: &Model, domain: Domain, o: MeshOptions) -> Mesh {
    let mesher = Mesher::new(model, domain, o).expect("a mesher");
    let mesher = match o.kind {
        MeshKind::Sheet(_) => mesher,
        _ => {
            let lowered = cand_gpu::spectral::lower(model).expect("lowered");
            let ev = engine
                .evaluator(&lowered.field(), &lowered.surfaces, mesher.source_domain())
                .expect("an evaluator");
            mesher.with_source(Box::new(ev)).expect("a source")
        }
    };
    mesher.mesh().expect("a CPU mesh")
}

fn gpu_mesh(engine: &Engine, model: &Model, domain: Domain, o: MeshOptions) -> Mesh {
    let mesher = Mesher::new(model, domain, o)
        .expect("a mesher")
        .on_gpu(engine)
        .expect("on the GPU");
    mesher.mesh().expect("a GPU mesh")
}

fn assert_same(cpu: &Mesh, gpu: &Mesh, cell: [f64; 3], what: &str) {
    assert_eq!(cpu.keys.len(), gpu.keys.len(), "{what}: vertex count");
    assert!(cpu.keys == gpu.keys, "{what}: vertex keys differ");
    assert_eq!(cpu.triangles.len(), gpu.triangles.len(), "{what}: triangle count");
    assert!(cpu.triangles == gpu.triangles, "{what}: triangles differ");
    for (n, (a, b)) in cpu.positions.iter().zip(&gpu.positions).enumerate() {
        for c in 0..3 {
            let d = (a[c] as f64 - b[c] as f64).abs() / cell[c];
            assert!(d <= 1e-5, "{what}: vertex {n} at {a:?} on the CPU, {b:?} on the GPU");
        }
    }
    assert_eq!(cpu.normals.len(), gpu.normals.len(), "{what}: normals");
    for (n, (a, b)) in cpu.normals.iter().zip(&gpu.normals).enumerate() {
        let d = (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max);
        // Normals are the same function at positions that agree to 1e-5 cell units; the
        // gradient's change over that distance bounds the difference.
        assert!(d <= 2e-3, "{what}: normal {n} {a:?} on the CPU, {b:?} on the GPU");
    }
}

#[test]
fn gpu_marching_cubes_equals_the_cpu_on_random_models() {
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    // An engine with small bindings as well, so that the GPU too meshes in many slabs.
    let mut cfg = engine.kernel_config().clone();
    cfg.max_binding = cfg.max_binding.min(1 << 17);
    let thin = engine.with_kernel_config(cfg);
    for case in 0..14 {
        let model = random_model(&mut rng);
        let res = [5 + rng.below(12), 5 + rng.below(12), 5 + rng.below(12)].map(|r| r as u32);
        // Up to three cells along z: rows of up to 49 lattice points, two bit words.
        let cells = [1 + rng.below(2), 1 + rng.below(2), 1 + rng.below(3)].map(|c| c as u32);
        let domain = Domain::new(cells, res).expect("a domain");
        let kind = match rng.below(4) {
            0 => MeshKind::Surface,
            1 => MeshKind::Solid(Side::Below),
            2 => MeshKind::Solid(Side::Above),
            _ => MeshKind::Sheet(rng.range(0.05, 0.3)),
        };
        let level = rng.range(-0.4, 0.4);
        let layer = (domain.shape()[1] + 1) * (domain.shape()[2] + 1);
        let o = options(kind, level, layer * (2 + rng.below(4)));
        let what = format!(
            "seed {seed} case {case}: {} over {domain}, {kind:?} at {level:.3}",
            model.phi.to_source(&model.names)
        );
        let cpu = cpu_mesh(engine, &model, domain, o);
        let e = if case % 2 == 0 { engine } else { &thin };
        assert_same(&cpu, &gpu_mesh(e, &model, domain, o), model.cell, &what);
    }
}

#[test]
fn rows_across_word_boundaries_and_slabs_split_in_halves() {
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    // Rows of 32, 33, 64 and 65 lattice points: whole words, one point over, two words.
    for nz in [31u32, 32, 63, 64] {
        let model = random_model(&mut rng);
        let domain = Domain::new([1, 1, 1], [7, 6, nz]).expect("a domain");
        for kind in [MeshKind::Surface, MeshKind::Solid(Side::Below)] {
            let o = options(kind, rng.range(-0.3, 0.3), 1 << 20);
            let what = format!("seed {seed}: nz {nz}, {kind:?}");
            assert_same(
                &cpu_mesh(engine, &model, domain, o),
                &gpu_mesh(engine, &model, domain, o),
                model.cell,
                &what,
            );
        }
    }
    // Bindings of six planes of vertex slots, on a grid crossed between nearly every pair of
    // samples: a slab's triangles outgrow its binding, so it is meshed in halves and joined.
    let model = Model::preset("G").expect("the gyroid");
    let domain = Domain::new([4, 4, 4], [3, 3, 3]).expect("a domain");
    let plane = (domain.shape()[1] + 1) * (domain.shape()[2] + 1);
    let mut cfg = engine.kernel_config().clone();
    cfg.max_binding = 6 * plane * 16;
    let small = engine.with_kernel_config(cfg);
    for kind in [MeshKind::Surface, MeshKind::Solid(Side::Above)] {
        let o = options(kind, 0.1, 1 << 20);
        let cpu = cpu_mesh(engine, &model, domain, o);
        // Slabs of five layers of cubes, three of them: at least one holds more triangles
        // than its binding.
        let per_slab = cpu.triangles.len() as u64 / 3;
        assert!(
            per_slab * 16 > 6 * plane * 16,
            "the case must split a slab ({per_slab} triangles a slab)"
        );
        assert_same(
            &cpu,
            &gpu_mesh(&small, &model, domain, o),
            model.cell,
            &format!("split {kind:?}"),
        );
        let mut bare = o;
        bare.normals = false;
        bare.keys = false;
        let m = gpu_mesh(&small, &model, domain, bare);
        assert!(m.normals.is_empty() && m.keys.is_empty() && m.triangles == cpu.triangles);
    }
}

#[test]
fn gpu_meshes_empty_full_and_whole_domain_fields() {
    let Some(engine) = engine() else { return };
    let model = Model::preset("G").expect("the gyroid");
    let domain = Domain::new([2, 1, 1], [12, 13, 11]).expect("a domain");
    // A level above the field's range: no surface; the solid below it is the whole box.
    for (kind, level) in [
        (MeshKind::Surface, 5.0),
        (MeshKind::Solid(Side::Below), 5.0),
        (MeshKind::Solid(Side::Above), 5.0),
        (MeshKind::Surface, 0.0),
    ] {
        let o = options(kind, level, 1 << 20);
        let cpu = cpu_mesh(engine, &model, domain, o);
        let gpu = gpu_mesh(engine, &model, domain, o);
        assert_same(&cpu, &gpu, model.cell, &format!("{kind:?} at {level}"));
        match (kind, level) {
            (MeshKind::Surface, 5.0) | (MeshKind::Solid(Side::Above), 5.0) => assert!(gpu.triangles.is_empty()),
            _ => assert!(!gpu.triangles.is_empty(), "{kind:?} at {level}"),
        }
        if kind == MeshKind::Solid(Side::Below) {
            assert!(gpu.is_watertight());
            assert!((gpu.volume() - 2.0).abs() < 1e-4, "the whole box: {}", gpu.volume());
        }
    }
}

#[test]
fn volume_fractions_and_their_bisection_on_the_gpu_match_the_cpu() {
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    for name in ["P", "D", "G"] {
        let shift = [rng.unit(), rng.unit(), rng.unit()];
        let (p, n) = presets::find(name).expect("a preset");
        let model = Model::new(vec!["s".into()], vec![p.surface(n).shifted(shift)], Expr::Surface(0));
        let res = 10 + rng.below(14) as u32;
        let sampled = cand_gpu::mesh::Sampled::new(&model, Domain::cube(1, res).expect("a domain")).expect("samples");
        let on_gpu = cand_gpu::mesh::Sampled::new(&model, Domain::cube(1, res).expect("a domain"))
            .and_then(|s| s.with_backend(std::sync::Arc::new(engine.clone())))
            .expect("samples");
        let what = format!("seed {seed}: {name} shifted {shift:.3?} at {res}³");
        for _ in 0..4 {
            let level = rng.range(-0.8, 0.8);
            let cpu = sampled.fraction_below(level).expect("a CPU fraction");
            let gpu = on_gpu.fraction_below(level).expect("a GPU fraction");
            assert!((cpu - gpu).abs() < 1e-5, "{what}: level {level}: CPU {cpu}, GPU {gpu}");
        }
        // P, D and G split the cell in halves at level 0, so half the volume is at level ≈ 0.
        let level = on_gpu.level_for_fraction(0.5).expect("a level");
        assert!(level.abs() < 0.05, "{what}: half the volume at level {level}");
        let f = rng.range(0.1, 0.9);
        // On a coarse grid many samples share a value, so the fraction can jump past f at one
        // level: then both backends must refuse it alike (a FractionGap), not disagree.
        match (sampled.level_for_fraction(f), on_gpu.level_for_fraction(f)) {
            (Ok(cpu), Ok(gpu)) => assert!(
                (cpu - gpu).abs() < 1e-4,
                "{what}: fraction {f}: CPU level {cpu}, GPU {gpu}"
            ),
            (Err(cpu), Err(gpu)) => {
                let gap = |e: &cand_gpu::Error| {
                    matches!(e, cand_gpu::Error::Mesh(cand_gpu::mesh::MeshError::FractionGap { .. }))
                };
                assert!(gap(&cpu) && gap(&gpu), "{what}: fraction {f}: CPU {cpu}, GPU {gpu}");
            }
            (cpu, gpu) => panic!("{what}: fraction {f}: CPU {cpu:?}, GPU {gpu:?}"),
        }
    }
}

/// The number of triangles in a binary STL file, checked against its length.
fn stl_triangles(bytes: &[u8]) -> u32 {
    assert!(
        !bytes.starts_with(b"solid"),
        "a binary STL header must not start with `solid`"
    );
    let n = u32::from_le_bytes(bytes[80..84].try_into().expect("a count"));
    assert_eq!(
        bytes.len() as u64,
        84 + 50 * n as u64,
        "the file holds its count of triangles"
    );
    n
}

#[test]
fn the_cli_meshes_on_the_gpu() {
    if engine().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary directory");
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/gyroid.toml");
    let mut counts = Vec::new();
    for backend in ["gpu", "cpu"] {
        let out = dir.path().join(format!("{backend}.stl"));
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
            .args([
                "mesh",
                model,
                "--cells",
                "2",
                "--res",
                "20",
                "--solid",
                "--backend",
                backend,
                "-o",
            ])
            .arg(&out)
            .output()
            .expect("cand-gpu runs");
        let said = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{backend}: {said}");
        assert_eq!(
            said.contains("meshed on the CPU"),
            backend == "cpu",
            "{backend}: {said}"
        );
        counts.push(stl_triangles(&std::fs::read(&out).expect("the file")));
    }
    // The two backends sample the field in f32 and f64: samples that lie on the level may
    // fall to either side, and nothing else differs.
    let (gpu, cpu) = (counts[0] as f64, counts[1] as f64);
    assert!((gpu - cpu).abs() <= 0.01 * cpu, "GPU {gpu} triangles, CPU {cpu}");
}

/// Meshes `model` with a check that records what it is told, and returns the mesh and the last
/// counts seen.
fn counted(mesher: Mesher) -> (Mesh, cand_gpu::mesh::MeshCounts) {
    use std::sync::{Arc, Mutex};
    let seen = Arc::new(Mutex::new(cand_gpu::mesh::MeshCounts::default()));
    let log = seen.clone();
    let mesh = mesher
        .with_check(Box::new(move |c| {
            *log.lock().unwrap() = *c;
            Ok(())
        }))
        .mesh()
        .expect("a mesh");
    let last = *seen.lock().unwrap();
    (mesh, last)
}

#[test]
fn gpu_checks_are_told_the_cpus_exact_counts() {
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    // Small bindings: slabs meshed in halves are counted part by part.
    let mut cfg = engine.kernel_config().clone();
    cfg.max_binding = cfg.max_binding.min(1 << 15);
    let thin = engine.with_kernel_config(cfg);
    for case in 0..8 {
        let model = random_model(&mut rng);
        let res = [6 + rng.below(10), 6 + rng.below(10), 6 + rng.below(10)].map(|r| r as u32);
        let domain = Domain::new([1, 1, 1 + rng.below(2) as u32], res).expect("a domain");
        let kind = match rng.below(3) {
            0 => MeshKind::Surface,
            1 => MeshKind::Solid(Side::Below),
            _ => MeshKind::Sheet(rng.range(0.05, 0.3)),
        };
        let o = options(kind, rng.range(-0.3, 0.3), 1 << 20);
        let what = format!("seed {seed} case {case}: {domain}, {kind:?}");
        let (cpu, c) = counted(Mesher::new(&model, domain, o).expect("a mesher"));
        let e = if case % 2 == 0 { engine } else { &thin };
        let (gpu, g) = counted(
            Mesher::new(&model, domain, o)
                .expect("a mesher")
                .on_gpu(e)
                .expect("on the GPU"),
        );
        assert_eq!(gpu.triangles.len(), cpu.triangles.len(), "{what}");
        assert_eq!(g.total.triangles, cpu.triangles.len() as u64, "{what}: GPU count");
        assert_eq!(c.total.triangles, cpu.triangles.len() as u64, "{what}: CPU count");
        assert!(g.total.vertices >= gpu.positions.len() as u64, "{what}");
    }
    // A check that refuses ends the GPU run with its error, before the mesh is made.
    let model = Model::preset("G").expect("G");
    let refusal = cand_gpu::budget::Budget::new("`test`", "lower --res").memory("triangles", 1, 1 << 40);
    let limits = cand_gpu::budget::Limits::new(Some(1 << 20), None, &[]);
    let e = Mesher::new(
        &model,
        Domain::cube(1, 16).unwrap(),
        MeshOptions::new(MeshKind::Surface),
    )
    .expect("a mesher")
    .on_gpu(engine)
    .expect("on the GPU")
    .with_check(Box::new(move |_| refusal.check(&limits)))
    .mesh()
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("`test` needs about 1.0 TiB") && e.contains("--max-memory"),
        "{e}"
    );
}

/// Both kernel forms of marching cubes on one device: the same vertices (keys) in the same
/// order, positions and normals bit for bit, the same triangles.
fn assert_identical(a: &Mesh, b: &Mesh, what: &str) {
    assert_eq!(a.keys.len(), b.keys.len(), "{what}: vertex count");
    assert!(a.keys == b.keys, "{what}: vertex keys differ");
    assert_eq!(a.triangles.len(), b.triangles.len(), "{what}: triangle count");
    if let Some(n) = (0..a.triangles.len()).find(|&n| a.triangles[n] != b.triangles[n]) {
        panic!("{what}: triangle {n}: {:?} and {:?}", a.triangles[n], b.triangles[n]);
    }
    let bits = |v: &[[f32; 3]]| v.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    let (pa, pb) = (bits(&a.positions), bits(&b.positions));
    if let Some(n) = (0..pa.len()).find(|&n| pa[n] != pb[n]) {
        panic!("{what}: vertex {n} at {:?} and {:?}", a.positions[n], b.positions[n]);
    }
    assert!(bits(&a.normals) == bits(&b.normals), "{what}: normals differ");
}

#[test]
fn both_kernel_forms_make_the_same_mesh_on_random_models() {
    use cand_gpu::gpu::KernelForm;
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    let forms = KernelForm::ALL.map(|f| engine.with_kernel_form(f));
    // Small bindings as well: many slabs, and slabs meshed in halves.
    let thin = forms.clone().map(|e| {
        let mut cfg = e.kernel_config().clone();
        cfg.max_binding = cfg.max_binding.min(1 << 16);
        e.with_kernel_config(cfg)
    });
    for case in 0..16 {
        let model = random_model(&mut rng);
        let res = [4 + rng.below(13), 4 + rng.below(13), 4 + rng.below(13)].map(|r| r as u32);
        let cells = [1 + rng.below(2), 1 + rng.below(2), 1 + rng.below(3)].map(|c| c as u32);
        let domain = Domain::new(cells, res).expect("a domain");
        let kind = match case % 4 {
            0 => MeshKind::Surface,
            1 => MeshKind::Solid(Side::Below),
            2 => MeshKind::Solid(Side::Above),
            _ => MeshKind::Sheet(rng.range(0.05, 0.3)),
        };
        let level = rng.range(-0.4, 0.4);
        let layer = (domain.shape()[1] + 1) * (domain.shape()[2] + 1);
        let mut o = options(kind, level, layer * (2 + rng.below(5)));
        o.normals = rng.below(4) != 0;
        // Thin bindings where even the densest layer of cubes fits one (at most five
        // triangles of 16 bytes a cube, three vertices a point on two planes).
        let engines = if case % 3 == 2 && layer <= 400 { &thin } else { &forms };
        let what = format!(
            "seed {seed} case {case}: {} over {domain}, {kind:?} at {level:.3}",
            model.phi.to_source(&model.names)
        );
        let software = gpu_mesh(&engines[0], &model, domain, o);
        let hardware = gpu_mesh(&engines[1], &model, domain, o);
        assert_eq!(engines[1].kernel_config().form, KernelForm::Hardware);
        assert_identical(&software, &hardware, &what);
    }
}

#[test]
fn both_kernel_forms_give_the_same_volumes() {
    use cand_gpu::gpu::KernelForm;
    let Some(engine) = engine() else { return };
    let forms = KernelForm::ALL.map(|f| std::sync::Arc::new(engine.with_kernel_form(f)));
    let seed = seed();
    let mut rng = Rng(seed);
    for _ in 0..4 {
        let model = random_model(&mut rng);
        let res = 6 + rng.below(14) as u32;
        let domain = Domain::new([1, 1, 1 + rng.below(2) as u32], [res; 3]).expect("a domain");
        // One set of samples, its volumes summed by each form.
        let sampled = [0, 1].map(|f| {
            cand_gpu::mesh::Sampled::new(&model, domain)
                .and_then(|s| s.with_backend(forms[f].clone()))
                .expect("samples")
        });
        for _ in 0..3 {
            let level = rng.range(-0.6, 0.6);
            let [sw, hw] = [0, 1].map(|f| sampled[f].fraction_below(level).expect("a fraction"));
            // The same triangles' volumes, summed in another order and precision: f32 noise.
            assert!(
                (sw - hw).abs() <= 1e-6,
                "seed {seed}: {} at level {level}: software {sw}, hardware {hw}",
                model.phi.to_source(&model.names)
            );
        }
    }
}

/// A field sampled and meshed into buffers recorded in one encoder, without a readback, against
/// the blocking forms: the same field bit for bit, the same vertices (positions bit for bit)
/// and triangles as one slab of `GpuMarcher::extract`, normals computed on the device within
/// f32 noise of the host's (where |∇φ| is not near zero), and overflow flagged, not drawn.
#[test]
fn meshes_recorded_into_an_encoder_equal_the_blocking_forms() {
    use cand_gpu::gpu::{GpuMarcher, KernelForm, MeshCapacity, SlabField};
    use cand_gpu::mesh::mc::TileMesh;
    let Some(engine) = engine() else { return };
    let seed = seed();
    let mut rng = Rng(seed);
    for case in 0..8 {
        let form = KernelForm::ALL[case % 2];
        let e = engine.with_kernel_form(form);
        let marcher = GpuMarcher::new(&e).expect("a marcher");
        let model = random_model(&mut rng);
        let res = [4 + rng.below(12), 4 + rng.below(12), 4 + rng.below(12)].map(|r| r as u32);
        let cells = [1 + rng.below(2), 1 + rng.below(2), 1 + rng.below(2)].map(|c| c as u32);
        let domain = Domain::new(cells, res).expect("a domain");
        let kind = [
            MeshKind::Surface,
            MeshKind::Solid(Side::Below),
            MeshKind::Solid(Side::Above),
        ][case % 3];
        let level = rng.range(-0.4, 0.4);
        let o = options(kind, level, 1 << 30);
        let mesher = Mesher::new(&model, domain, o).expect("a mesher");
        let p = mesher.params();
        let source = mesher.source_domain();
        let wrap = source.shape() == domain.shape();
        let what = format!(
            "seed {seed} case {case} ({form:?}): {} over {domain}, {kind:?} at {level:.3}",
            model.phi.to_source(&model.names)
        );
        let expr = model.field();
        let ev = e.evaluator(&expr, &model.surfaces, source).expect("an evaluator");

        // Recorded: one encoder, one submission, nothing read back until the checks.
        let mut encoder = e.device().create_command_encoder(&Default::default());
        let field = ev.record_to_device(&mut encoder).expect("a recorded field");
        let capacity = MeshCapacity::bound(domain.shape(), p.caps);
        let mesh = marcher
            .record_mesh(&mut encoder, &field, &p, capacity, Some((&expr, &model.surfaces)))
            .expect("a recorded mesh");
        e.queue().submit([encoder.finish()]);
        let got = mesh.read().expect("the mesh read back");

        // Blocking: the same field, and the mesh of one slab read back.
        let blocking = ev.eval_to_device().expect("a field").read().expect("read back");
        let recorded = field.read().expect("read back");
        assert!(
            blocking.iter().zip(&recorded).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{what}: recorded and blocking fields differ"
        );
        let mut want = TileMesh::default();
        let planes = domain.shape()[0] as usize + 1;
        marcher
            .extract(
                SlabField::Device { evaluator: &ev, wrap },
                0,
                planes,
                &p,
                mesher.gradient(),
                &mut want,
            )
            .expect("a blocking mesh");
        let counts = mesh.read_counts().expect("counts");
        assert!(!counts.overflow, "{what}");
        assert_eq!(counts.vertices as usize, want.positions.len(), "{what}: vertices");
        assert_eq!(counts.triangles as usize, want.triangles.len(), "{what}: triangles");
        assert!(got.triangles == want.triangles, "{what}: triangles differ");
        let bits = |v: &[[f32; 3]]| v.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
        assert!(
            bits(&got.positions) == bits(&want.positions),
            "{what}: positions differ"
        );
        // Normals: the same rule at the same points, f32 on the device and f64 on the host.
        let mut worst = 0.0f32;
        for (n, (a, b)) in got.normals.iter().zip(&want.normals).enumerate() {
            let d = (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max);
            worst = worst.max(d);
            assert!(d <= 2e-3, "{what}: normal {n}: {a:?} on the device, {b:?} on the host");
        }
        eprintln!(
            "{what}: {} vertices, largest normal difference {worst:e}",
            got.positions.len()
        );

        // Too small a capacity: flagged, and the draw arguments draw nothing.
        if want.triangles.len() > 1 {
            let mut encoder = e.device().create_command_encoder(&Default::default());
            let small = MeshCapacity {
                vertices: want.positions.len() as u32,
                triangles: want.triangles.len() as u32 - 1,
            };
            let mesh = marcher
                .record_mesh(&mut encoder, &field, &p, small, None)
                .expect("a recorded mesh");
            e.queue().submit([encoder.finish()]);
            let c = mesh.read_counts().expect("counts");
            assert!(c.overflow, "{what}: overflow not flagged");
            assert_eq!(c.triangles as usize, want.triangles.len(), "{what}: counted triangles");
            assert!(mesh.read().is_err(), "{what}: an overflowed mesh must not read back");
        }
    }
}

/// The embedding example draws, with its own pipeline, what the CPU ray caster sees of the
/// CPU's mesh of the same gyroid from the same camera (no antialiasing on either side: both
/// take the pixel's centre), and its device mesh holds as many vertices and triangles as
/// marching cubes on the CPU makes of the same samples.
#[test]
fn the_embedding_example_draws_what_the_cpu_ray_caster_sees() {
    use cand_gpu::render::{reference, Antialias, Background, MeshItem, RenderSettings, Scene, SurfaceMesh};
    let Some(engine) = engine() else { return };
    let (w, h) = (200, 150);
    let out = embed::run(engine.device(), engine.queue(), w, h).expect("the example runs");
    let (model, domain) = embed::model_and_domain().expect("the example's model");
    let same_samples = cpu_mesh(engine, &model, domain, options(MeshKind::Surface, 0.0, 1 << 30));
    assert!(!out.counts.overflow && out.counts.non_finite == 0);
    assert_eq!(out.counts.vertices as usize, same_samples.positions.len(), "vertices");
    assert_eq!(out.counts.triangles as usize, same_samples.triangles.len(), "triangles");

    let mut o = MeshOptions::new(MeshKind::Surface);
    o.level = 0.0;
    let cpu = Mesher::new(&model, domain, o)
        .expect("a mesher")
        .mesh()
        .expect("the CPU mesh");
    let scene = Scene {
        meshes: vec![MeshItem::new(SurfaceMesh {
            positions: cpu.positions,
            normals: cpu.normals,
            indices: cpu.triangles.into_iter().flatten().collect(),
        })],
        style: embed::style(),
        ..Scene::default()
    };
    let camera = embed::camera(&model, w, h).expect("the camera");
    let settings = RenderSettings {
        background: Background::Color(embed::BACKGROUND),
        antialias: Antialias::Off,
        ..RenderSettings::new(w, h)
    };
    let want = reference::ray_cast(&scene, &camera, &settings);
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render-tests");
    std::fs::create_dir_all(&dir).expect("a directory for the pictures");
    out.image.save_png(&dir.join("embed_gpu.png")).expect("saved");
    want.save_png(&dir.join("embed_cpu.png")).expect("saved");
    let (mut sum, mut over) = (0.0, 0usize);
    for (p, q) in out.image.rgba.chunks(4).zip(want.rgba.chunks(4)) {
        sum += (0..4).map(|k| (p[k] as f64 - q[k] as f64).powi(2)).sum::<f64>();
        over += (0..4).any(|k| p[k].abs_diff(q[k]) > 8) as usize;
    }
    let n = (w * h) as f64;
    let (rms, over8) = ((sum / (4.0 * n)).sqrt(), over as f64 / n);
    eprintln!("embed: rms {rms:.3}, {:.3}% of pixels over 8 levels", 100.0 * over8);
    // tests/render.rs holds its renderer to rms 2 and 1% of pixels over 8 levels; here the
    // meshes differ by f32 against f64 samples as well, which moves silhouettes by a pixel.
    assert!(
        rms <= 2.0 && over8 <= 0.01,
        "embed: rms {rms:.3}, {:.2}% over 8 levels",
        100.0 * over8
    );
    let distinct: std::collections::HashSet<&[u8]> = out.image.rgba.chunks(4).collect();
    assert!(distinct.len() > 50, "the picture is nearly blank");
}
