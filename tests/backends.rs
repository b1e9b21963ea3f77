//! One suite for every backend: `check_<stage>(backend, rng)` holds a [`Backend`]'s stages to
//! what is known independently of any backend (the closed form of the field, the level set,
//! symmetry, the crystal's formula), and to the CPU reference where the two must agree bit
//! for bit or within f32's noise. It runs on the CPU reference, on the GPU engine as its
//! adapter chooses, and on the GPU engine forced to the hardware kernel form
//! ([`KernelForm::Hardware`], on lavapipe here). A new backend is tested by one more line at
//! the bottom. Random cases use a fresh seed each run (printed on failure; set
//! `CAND_TEST_SEED` to replay one). `CAND_REQUIRE_GPU=1` (CI) makes a missing adapter a
//! failure.

mod common;

use std::sync::{Arc, OnceLock};

use cand_gpu::atoms::{Crystal, Supercell};
use cand_gpu::backend::{Atoms, Backend, Cpu};
use cand_gpu::gpu::KernelForm;
use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher, Sampled, Side};
use cand_gpu::model::presets;
use cand_gpu::{Domain, Expr, Model, Tile};
use common::{engine, seed, Rng};

/// A preset surface at a random shift, or the union (min) of two of them.
fn random_model(rng: &mut Rng) -> (Model, String) {
    let names = ["P", "D", "G", "I-WP"];
    let pick = |rng: &mut Rng| {
        let name = names[rng.below(names.len() as u64) as usize];
        let (p, n) = presets::find(name).expect("a preset");
        let shift = [rng.unit(), rng.unit(), rng.unit()];
        (p.surface(n).shifted(shift), format!("{name} shifted {shift:.3?}"))
    };
    let (a, what_a) = pick(rng);
    if rng.below(3) == 0 {
        let (b, what_b) = pick(rng);
        let phi = Expr::Binary(
            cand_gpu::model::Binary::UnionMin,
            Box::new(Expr::Surface(0)),
            Box::new(Expr::Surface(1)),
        );
        let model = Model::new(vec!["a".into(), "b".into()], vec![a, b], phi);
        (model, format!("min({what_a}, {what_b})"))
    } else {
        (Model::new(vec!["a".into()], vec![a], Expr::Surface(0)), what_a)
    }
}

/// Sampling into host memory: every sample is the closed form's value at its lattice point,
/// within f32's share of the field's magnitude, over a random tile of a random domain.
fn check_sampling(b: &dyn Backend, rng: &mut Rng, what: &str) {
    for _ in 0..4 {
        let (model, m) = random_model(rng);
        let cells = [1 + rng.below(2) as u32, 1 + rng.below(2) as u32, 1];
        let res = 5 + rng.below(20) as u32;
        let domain = Domain::new(cells, [res; 3]).expect("a domain");
        let shape = domain.shape();
        let start = shape.map(|n| rng.below(n));
        let size = [0, 1, 2].map(|a| 1 + rng.below(shape[a] - start[a]));
        let tile = Tile { start, size };
        let phi = model.field();
        let sampler = b.sampler(&phi, &model.surfaces, domain).expect("a sampler");
        let mut out = vec![0.0f32; tile.len() as usize];
        sampler.eval_tile(&tile, &mut out).expect("samples");
        let bound = 1e-5 * phi.magnitude(&model.surfaces, 2.0) + 1e-6;
        let mut n = 0;
        for i in 0..size[0] {
            for j in 0..size[1] {
                for k in 0..size[2] {
                    let idx = [start[0] + i, start[1] + j, start[2] + k];
                    let r = [0, 1, 2].map(|a| domain.coord(a, idx[a]));
                    let want = phi.eval(&model.surfaces, r);
                    let got = out[n] as f64;
                    assert!(
                        (got - want).abs() <= bound,
                        "{what}: {m} at {idx:?} of {domain}: {got} vs the closed form {want}"
                    );
                    n += 1;
                }
            }
        }
    }
}

/// Meshing in slabs: the periodic solid is closed, its vertices lie on the level set within
/// linear interpolation's error, and the mesh is the CPU reference's (the same triangles, the
/// same vertex order, positions within 1e-5 cell units) whatever the slabs.
fn check_mesh(b: &Arc<dyn Backend>, rng: &mut Rng, what: &str) {
    for _ in 0..3 {
        let (model, m) = random_model(rng);
        let res = 12 + rng.below(14) as u32;
        let domain = Domain::cube(1, res).expect("a domain");
        let level = rng.range(-0.4, 0.4);
        let kind = [
            MeshKind::Surface,
            MeshKind::Solid(Side::Below),
            MeshKind::Solid(Side::Above),
        ][rng.below(3) as usize];
        let mut options = MeshOptions::new(kind);
        options.level = level;
        // Slabs of a few planes, so that seams are crossed.
        options.tile_samples = (res as u64 + 1).pow(2) * (2 + rng.below(6));
        let case = format!("{what}: {m}, {kind:?} at level {level:.3}, {res}³");
        let mesh = Mesher::new(&model, domain, options)
            .and_then(|x| x.on(b.clone()))
            .and_then(|x| x.mesh())
            .expect("a mesh");
        let reference = Mesher::new(&model, domain, options)
            .and_then(|x| x.mesh())
            .expect("a mesh");
        assert!(!mesh.triangles.is_empty(), "{case}: no triangles");
        assert_eq!(mesh.triangles, reference.triangles, "{case}: triangles");
        assert_eq!(mesh.positions.len(), reference.positions.len(), "{case}: vertices");
        for (p, q) in mesh.positions.iter().zip(&reference.positions) {
            let d = (0..3).map(|a| (p[a] - q[a]).abs()).fold(0.0, f32::max);
            assert!(d < 1e-5, "{case}: vertex {p:?} vs {q:?}");
        }
        if kind != MeshKind::Surface {
            assert!(mesh.is_watertight(), "{case}: a capped solid is closed");
        }
        if model.surfaces.len() > 1 {
            continue; // min(φ1, φ2) has a crease, where interpolation's error is first order
        }
        // φ'' ≤ (2π)² · Σ|A| along an edge of length 1/res: |φ(v) − level| ≤ that · h² / 8.
        let phi = model.field();
        let curvature = 4.0 * std::f64::consts::PI.powi(2) * phi.magnitude(&model.surfaces, 1.0);
        let bound = curvature / (8.0 * (res as f64).powi(2)) + 1e-5;
        for t in &mesh.triangles {
            for &v in t {
                let p = mesh.positions[v as usize].map(f64::from);
                let on_box = p.iter().any(|&x| x < 1e-6 || x > 1.0 - 1e-6);
                let off = (phi.eval(&model.surfaces, p) - level).abs();
                // Caps lie on the box's faces, anywhere inside the solid.
                assert!(
                    on_box || off <= bound,
                    "{case}: vertex {p:?} is {off} off the level set"
                );
            }
        }
    }
}

/// Volumes: P, D and G at level 0 split the cell in halves by symmetry; at random levels a
/// backend's volume of the same samples is the reference's, and grows with the level.
fn check_volume(b: &Arc<dyn Backend>, rng: &mut Rng, what: &str) {
    for name in ["P", "D", "G"] {
        let (p, n) = presets::find(name).expect("a preset");
        let shift = [rng.unit(), rng.unit(), rng.unit()];
        let model = Model::new(vec!["s".into()], vec![p.surface(n).shifted(shift)], Expr::Surface(0));
        let res = 20 + rng.below(12) as u32;
        let domain = Domain::cube(1, res).expect("a domain");
        let case = format!("{what}: {name} shifted {shift:.3?} at {res}³");
        let on = Sampled::on(&model, domain, b.clone()).expect("samples");
        let half = on.fraction_below(0.0).expect("a fraction");
        assert!(
            (half - 0.5).abs() < 2e-3,
            "{case}: half the cell at level 0, got {half}"
        );
        let reference = Sampled::new(&model, domain)
            .and_then(|s| s.with_backend(b.clone()))
            .expect("samples");
        let mut last = 0.0;
        let mut levels: Vec<f64> = (0..3).map(|_| rng.range(-0.8, 0.8)).collect();
        levels.sort_by(f64::total_cmp);
        for level in levels {
            let got = reference.fraction_below(level).expect("a fraction");
            let want = Sampled::new(&model, domain)
                .and_then(|s| s.fraction_below(level))
                .expect("a fraction");
            assert!(
                (got - want).abs() < 1e-5,
                "{case}: level {level}: {got} vs the reference {want}"
            );
            assert!(got >= last - 1e-9, "{case}: the fraction grows with the level");
            last = got;
        }
    }
}

/// Foci: the P surface's ρ = ∇²φ = −(2π)²φ has its maxima at the cell's centre, where φ is
/// least, and its minima at the corner (Fig. 14), wherever the cell is shifted to; found at a
/// random grid.
fn check_foci(b: &dyn Backend, rng: &mut Rng, what: &str) {
    let (p, n) = presets::find("P").expect("a preset");
    for _ in 0..2 {
        let shift = [rng.unit(), rng.unit(), rng.unit()];
        let mut model = Model::new(vec!["P".into()], vec![p.surface(n).shifted(shift)], Expr::Surface(0));
        model.atoms = Some(cand_gpu::model::AtomsSpec::Foci {
            field: cand_gpu::model::FociField::Laplacian,
            max: Some("Cs".into()),
            min: Some("Cl".into()),
        });
        let res = 16 + rng.below(17) as u32;
        let case = format!("{what}: P shifted {shift:.3?} at {res}");
        let found = b
            .foci(&model, &cand_gpu::model::FociField::Laplacian, res)
            .expect("foci");
        assert_eq!(found.len(), 2, "{case}: {found:?}");
        for f in &found {
            // A shift of the surface by s moves its foci by −s (the field is φ(r + s)).
            let centre = match f.kind {
                cand_gpu::atoms::foci::Kind::Max => 0.5,
                cand_gpu::atoms::foci::Kind::Min => 0.0,
            };
            for a in 0..3 {
                let d = (f.frac[a] - (centre - shift[a])).rem_euclid(1.0);
                assert!(d.min(1.0 - d) < 1e-6, "{case}: {f:?}");
            }
        }
        let (crystal, _) = cand_gpu::atoms::build::crystal_on(&model, res, b).expect("a crystal");
        assert_eq!(crystal.sites.len(), 2, "{case}");
    }
}

/// Supercells: every atom of a random range is the formula's, r = (f + n) · cell, grouped by
/// kind in basis order.
fn check_supercell(b: &dyn Backend, rng: &mut Rng, what: &str) {
    let mut c = Crystal::orthorhombic([rng.range(2.0, 6.0), rng.range(2.0, 6.0), rng.range(2.0, 6.0)]);
    let species = ["Si", "O", "Na"];
    for _ in 0..1 + rng.below(6) {
        let s = species[rng.below(3) as usize];
        c.push(s, [rng.unit(), rng.unit(), rng.unit()]);
    }
    c.sort();
    let reps = [
        1 + rng.below(5) as u32,
        1 + rng.below(5) as u32,
        1 + rng.below(5) as u32,
    ];
    let cell = Supercell::new(&c, reps);
    let n = cell.len();
    let start = rng.below(n);
    let range = start..start + 1 + rng.below(n - start);
    let case = format!("{what}: {} sites × {reps:?}, atoms {range:?}", c.sites.len());
    let atoms: Vec<cand_gpu::atoms::Atom> = match b.supercell(&cell).expect("a supercell") {
        Atoms::FromIndices { .. } => range.clone().map(|i| cell.atom(i)).collect(),
        Atoms::Batches(mut ranges) => {
            let mut batches = ranges.range(range.clone()).expect("a range");
            let mut all = Vec::new();
            while let Some(batch) = batches.next_batch().expect("a batch") {
                all.extend_from_slice(batch);
            }
            all
        }
    };
    assert_eq!(atoms.len() as u64, range.end - range.start, "{case}");
    // The formula, from the crystal's sites: kinds in order, then cells in C order, then sites.
    let mut want = Vec::new();
    for (kind, _) in c.kinds.iter().enumerate() {
        let sites: Vec<[f64; 3]> = c.sites.iter().filter(|s| s.kind == kind).map(|s| s.frac).collect();
        for i in 0..reps[0] {
            for j in 0..reps[1] {
                for k in 0..reps[2] {
                    for f in &sites {
                        let cf = [f[0] + i as f64, f[1] + j as f64, f[2] + k as f64];
                        want.push((kind, [0, 1, 2].map(|a| cf[a] * c.cell[a][a])));
                    }
                }
            }
        }
    }
    for (n, a) in range.clone().zip(&atoms) {
        let (kind, pos) = want[n as usize];
        assert_eq!(a.kind, kind, "{case}: atom {n}");
        for ax in 0..3 {
            assert!(
                (a.pos[ax] - pos[ax]).abs() < 1e-4,
                "{case}: atom {n}: {:?} vs {pos:?}",
                a.pos
            );
        }
    }
}

/// The GPU engine forced to the hardware kernel form, made once.
fn hardware() -> Option<&'static cand_gpu::gpu::Engine> {
    static HARDWARE: OnceLock<Option<cand_gpu::gpu::Engine>> = OnceLock::new();
    HARDWARE
        .get_or_init(|| engine().map(|e| e.with_kernel_form(KernelForm::Hardware)))
        .as_ref()
}

/// Runs `check` on a backend with a fresh seed, printed on failure.
fn run(backend: Option<Arc<dyn Backend>>, stage: &str, check: impl Fn(&Arc<dyn Backend>, &mut Rng, &str)) {
    let Some(b) = backend else { return };
    let seed = seed();
    let what = format!("seed {seed}, {} ({stage})", b.name());
    check(&b, &mut Rng(seed), &what);
}

macro_rules! suite {
    ($config:ident, $backend:expr) => {
        mod $config {
            use super::*;

            fn backend() -> Option<Arc<dyn Backend>> {
                $backend
            }

            #[test]
            fn sampling() {
                run(backend(), "sampling", |b, rng, w| {
                    check_sampling(b.as_ref(), rng, w)
                });
            }

            #[test]
            fn meshing() {
                run(backend(), "meshing", check_mesh);
            }

            #[test]
            fn volumes() {
                run(backend(), "volumes", check_volume);
            }

            #[test]
            fn foci() {
                run(backend(), "foci", |b, rng, w| check_foci(b.as_ref(), rng, w));
            }

            #[test]
            fn supercells() {
                run(backend(), "supercells", |b, rng, w| {
                    check_supercell(b.as_ref(), rng, w)
                });
            }
        }
    };
}

suite!(cpu, Some(Arc::new(Cpu)));
suite!(gpu, engine().map(|e| Arc::new(e.clone()) as Arc<dyn Backend>));
suite!(
    gpu_hardware_form,
    hardware().map(|e| Arc::new(e.clone()) as Arc<dyn Backend>)
);
