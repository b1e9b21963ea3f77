//! Convolution (§3.2.6): FFT convolution against direct summation, the exact spectral algebra
//! against the FFT, the lowering of Fig. 9, and the Fourier fit's round trips and errors.

use cand_gpu::cpu::Evaluator;
use cand_gpu::fft::{conv, Convolver, Fft3Planner};
use cand_gpu::field::{write_field, FieldMeta};
use cand_gpu::spectral::{self, lower, lower_with, FitError, LowerOptions, SpectralError, Spectrum};
use cand_gpu::{Domain, Expr, Model, PeriodicSurface, Term};
use std::path::Path;
use std::process::Command;

/// A fixed-seed xorshift generator: the same inputs on every run.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// Uniform in [−0.5, 0.5).
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
    fn int(&mut self, lo: i64, hi: i64) -> i64 {
        lo + ((self.next() + 0.5) * (hi - lo + 1) as f64) as i64
    }
    fn values(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }
}

/// A random cosine sum with whole frequencies in [−f, f] and a level.
fn random_surface(rng: &mut Rng, terms: usize, f: i64) -> PeriodicSurface {
    let terms = (0..terms)
        .map(|_| {
            let h = [rng.int(-f, f) as f64, rng.int(-f, f) as f64, rng.int(-f, f) as f64];
            Term::new(1.0 + rng.next(), h, 6.0 * rng.next(), 1.0)
        })
        .collect();
    PeriodicSurface::new(terms).with_level(rng.next())
}

fn sample(expr: &Expr, surfaces: &[PeriodicSurface], res: [u32; 3]) -> Vec<f64> {
    let domain = Domain::new([1; 3], res).unwrap();
    Evaluator::new(expr, surfaces, domain).unwrap().eval_all()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ma, mb) = (mean(a), mean(b));
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    ab / (aa * bb).sqrt()
}

fn model(surfaces: &str, phi: &str) -> Model {
    Model::from_toml(&format!("[surfaces]\n{surfaces}\n[model]\nphi = \"{phi}\"\n"), "test").unwrap()
}

const PGD: &str = "P = { preset = \"P\" }\nG = { preset = \"G\" }\nD = { preset = \"D\" }";

// ---- FFT convolution -------------------------------------------------------------------

/// V/N Σ_q a(q) b(r − q), indices modulo the shape: the oracle.
fn direct(a: &[f64], b: &[f64], shape: [usize; 3], volume: f64) -> Vec<f64> {
    let [nx, ny, nz] = shape;
    let n = nx * ny * nz;
    let idx = |i: usize, j: usize, k: usize| (i * ny + j) * nz + k;
    let mut out = vec![0.0; n];
    for (i, j, k) in (0..nx).flat_map(|i| (0..ny).flat_map(move |j| (0..nz).map(move |k| (i, j, k)))) {
        let mut s = 0.0;
        for (p, q, r) in (0..nx).flat_map(|p| (0..ny).flat_map(move |q| (0..nz).map(move |r| (p, q, r)))) {
            s += a[idx(p, q, r)] * b[idx((i + nx - p) % nx, (j + ny - q) % ny, (k + nz - r) % nz)];
        }
        out[idx(i, j, k)] = s * volume / n as f64;
    }
    out
}

#[test]
fn fft_convolution_matches_direct_summation_on_odd_grids() {
    let mut rng = Rng::new(1);
    let mut planner = Fft3Planner::<f64>::new();
    for shape in [[5, 6, 7], [7, 5, 3], [1, 4, 9], [6, 1, 1], [2, 2, 2], [3, 11, 4]] {
        let n: usize = shape.iter().product();
        let (a, b) = (rng.values(n), rng.values(n));
        let want = direct(&a, &b, shape, 2.5);
        let mut conv = Convolver::new(planner.plan(shape).unwrap(), 2.5).unwrap();
        // Twice, on a dirty output and dirty spectra: nothing may depend on earlier contents.
        for _ in 0..2 {
            let mut got = vec![f64::NAN; n];
            conv.convolve(&a, &b, &mut got).unwrap();
            let err = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
            assert!(err < 1e-13 * max_abs(&want).max(1.0), "{shape:?}: error {err}");
        }
    }
}

#[test]
fn f32_convolution_stays_within_its_documented_bound() {
    let mut rng = Rng::new(2);
    for shape in [[32, 32, 32], [30, 27, 25]] {
        let n: usize = shape.iter().product();
        let (a, b) = (rng.values(n), rng.values(n));
        let exact = conv(&a, &b, shape, 3.0).unwrap();
        let a32: Vec<f32> = a.iter().map(|&x| x as f32).collect();
        let b32: Vec<f32> = b.iter().map(|&x| x as f32).collect();
        let got = conv(&a32, &b32, shape, 3.0).unwrap();
        // The inputs' own rounding to f32 is part of what f32 costs; the bound covers both.
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let bound = 4.0 * f32::EPSILON as f64 * (n as f64).log2() * 3.0 / n as f64 * norm(&a) * norm(&b);
        let err = got
            .iter()
            .zip(&exact)
            .map(|(&g, w)| (g as f64 - w).abs())
            .fold(0.0, f64::max);
        assert!(err < bound, "{shape:?}: error {err} over the bound {bound}");
    }
}

#[test]
fn fft_errors_name_the_buffer_and_the_fix() {
    let err = conv(&[1.0f64; 8], &[1.0; 7], [2, 2, 2], 1.0).unwrap_err();
    assert!(err.to_string().contains("b holds 7 values"), "{err}");
    let err = conv(&[1.0f64; 8], &[1.0; 8], [2, 2, 2], -1.0).unwrap_err();
    assert!(err.to_string().contains("check the model's `cell`"), "{err}");
    assert!(conv::<f64>(&[], &[], [0, 2, 2], 1.0).is_err());
}

// ---- exact spectral algebra ------------------------------------------------------------

#[test]
fn exact_convolution_of_random_cosine_sums_matches_the_fft() {
    let mut rng = Rng::new(3);
    for case in 0..6 {
        let a = random_surface(&mut rng, 12, 3);
        let mut b = random_surface(&mut rng, 12, 3);
        // Make sure some frequencies are shared, with both signs.
        b.terms.extend(a.terms.iter().take(4).map(|t| Term {
            h: t.h.map(|x| -x),
            ..*t
        }));
        let cell = [1.5, 0.5, 2.0];
        let v: f64 = cell.iter().product();
        let exact = Spectrum::from_surface(&a)
            .unwrap()
            .convolve(&Spectrum::from_surface(&b).unwrap(), v)
            .to_surface();
        let res = [16, 14, 15];
        let surfaces = [a, b, exact];
        let sa = sample(&Expr::Surface(0), &surfaces, res);
        let sb = sample(&Expr::Surface(1), &surfaces, res);
        let want = sample(&Expr::Surface(2), &surfaces, res);
        let got = conv(&sa, &sb, res.map(|r| r as usize), v).unwrap();
        let err = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
        assert!(
            err <= 1e-5 * max_abs(&want),
            "case {case}: error {err} of {}",
            max_abs(&want)
        );
        assert!(
            err <= 1e-11 * max_abs(&want),
            "f64 all through: case {case}: error {err}"
        );
    }
}

#[test]
fn lowering_agrees_between_the_exact_and_the_sampled_routes() {
    let mut rng = Rng::new(4);
    let (a, b) = (random_surface(&mut rng, 10, 2), random_surface(&mut rng, 10, 2));
    let mut m = Model::new(
        vec!["a".into(), "b".into()],
        vec![a, b],
        Expr::Conv(
            Box::new(Expr::Modulate(
                Box::new(Expr::Surface(0)),
                Box::new(Expr::Surface(1)),
                3.0,
            )),
            Box::new(Expr::Surface(1)),
        ),
    );
    m.cell = [2.0, 1.0, 1.0];
    let exact = lower(&m).unwrap();
    let sampled = lower_with(
        &m,
        &LowerOptions {
            exact: false,
            ..LowerOptions::default()
        },
    )
    .unwrap();
    for _ in 0..20 {
        let r = [rng.next() * 3.0, rng.next(), rng.next() + 7.0];
        let (e, s) = (
            exact.phi.eval(&exact.surfaces, r),
            sampled.phi.eval(&sampled.surfaces, r),
        );
        assert!((e - s).abs() < 1e-9 * (1.0 + e.abs()), "{e} vs {s} at {r:?}");
    }
}

/// ∭ over the unit cell of a(q) b(r − q) dq by the rectangle rule on `n`³ points: exact for
/// band-limited integrands of frequency below n.
fn integrate(m: &Model, a: &Expr, b: &Expr, r: [f64; 3], n: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..n * n * n {
        let q = [(i / (n * n)) as f64, ((i / n) % n) as f64, (i % n) as f64].map(|x| x / n as f64);
        let d = [r[0] - q[0], r[1] - q[1], r[2] - q[2]];
        s += a.eval(&m.surfaces, q) * b.eval(&m.surfaces, d);
    }
    s * m.cell.iter().product::<f64>() / (n * n * n) as f64
}

#[test]
fn one_and_no_cosine_sum_operands_match_direct_integration() {
    for phi in [
        "conv(P * G, P + D)",
        "conv(xor(P, P), D * G)",
        "conv(P^2 - G, modulate(P, D, 2))",
    ] {
        let m = model(PGD, phi);
        let Expr::Conv(a, b) = &m.phi else { unreachable!() };
        let l = lower(&m).unwrap();
        for r in [[0.1, 0.2, 0.3], [0.77, 0.5, 0.05]] {
            let want = integrate(&m, a, b, r, 12);
            let got = l.phi.eval(&l.surfaces, r);
            assert!(
                (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{phi} at {r:?}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn creased_operands_convolve_to_better_than_one_part_in_ten_thousand() {
    // union_min puts a crease in the operand, so its spectrum decays slowly; the one-sided
    // route samples it at 64³ (8× its frequency, at least 64). Reference: the same at 192³.
    let m = model(PGD, "conv(union_min(P, G), P)");
    let Expr::Conv(a, _) = &m.phi else { unreachable!() };
    let l = lower(&m).unwrap();
    let fine = sample(a, &m.surfaces, [192; 3]);
    let coarse = sample(&Expr::Surface(3), &l.surfaces, [192; 3]);
    let p = sample(&Expr::Surface(0), &m.surfaces, [192; 3]);
    let want = conv(&fine, &p, [192; 3], 1.0).unwrap();
    let err = coarse.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
    assert!(err < 1e-4 * max_abs(&want), "error {err} of {}", max_abs(&want));
}

// ---- Fig. 9 ----------------------------------------------------------------------------

fn fig09() -> Model {
    Model::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig09_convolution.toml")).unwrap()
}

#[test]
fn fig09_convolution_gives_back_b() {
    let m = fig09();
    let b = m.names.iter().position(|n| n == "B").unwrap();
    let l = lower(&m).unwrap();
    assert!(!l.field().has_conv());
    assert_eq!(l.names.last().unwrap(), "conv#1");
    let res = [32; 3];
    let got = sample(&l.field(), &l.surfaces, res);
    let want = sample(&Expr::Surface(b), &m.surfaces, res);
    let c = correlation(&got, &want);
    assert!(c >= 0.999, "correlation {c}");
    // Exactly ½ B: A's frequencies are P's, C's (G at half the period) are none of them.
    for (g, w) in got.iter().zip(&want) {
        assert!((g - 0.5 * w).abs() < 1e-12);
    }
}

#[test]
fn fig09_by_fft_of_the_samples_gives_back_b_too() {
    let m = fig09();
    let Expr::Conv(d, a) = &m.phi else { unreachable!() };
    let b = m.names.iter().position(|n| n == "B").unwrap();
    let res = [48; 3];
    let sd: Vec<f32> = sample(d, &m.surfaces, res).iter().map(|&x| x as f32).collect();
    let sa: Vec<f32> = sample(a, &m.surfaces, res).iter().map(|&x| x as f32).collect();
    let got: Vec<f64> = conv(&sd, &sa, [48; 3], 1.0)
        .unwrap()
        .iter()
        .map(|&x| x as f64)
        .collect();
    let want = sample(&Expr::Surface(b), &m.surfaces, res);
    let c = correlation(&got, &want);
    assert!(c >= 0.999, "correlation {c}");
}

// ---- lowering errors -------------------------------------------------------------------

#[test]
fn surfaces_that_do_not_repeat_over_the_cell_are_refused_with_the_fix() {
    // A model file is refused when it is loaded, at the conv operand, with the same fix.
    let text = "[surfaces]\nP = { preset = \"P\" }\nX = { preset = \"X2\" }\n[model]\nphi = \"conv(P, X)\"\n";
    let msg = Model::from_toml(text, "test").unwrap_err().to_string();
    assert!(
        msg.contains("`X`") && msg.contains("test:5:") && msg.contains("scale = 0.5"),
        "{msg}"
    );
    // A model built in code reaches the lowering, which refuses it the same way.
    let (p, x) = (Model::preset("P").unwrap(), Model::preset("X2").unwrap());
    let surfaces = vec![p.surfaces[0].clone(), x.surfaces[0].clone()];
    let names = vec!["P".to_string(), "X".to_string()];
    let s = |i| Box::new(Expr::Surface(i));
    let conv = Model::new(names.clone(), surfaces.clone(), Expr::Conv(s(0), s(1)));
    let err = lower(&conv).unwrap_err();
    assert!(
        matches!(err, SpectralError::NotCellPeriodic { factor: Some(2), .. }),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("`X`") && msg.contains("0.5") && msg.contains("scale = 0.5"),
        "{msg}"
    );
    let x_coord = Expr::Binary(cand_gpu::model::Binary::Mul, s(0), Box::new(Expr::Coord(0)));
    let m = Model::new(names, surfaces, Expr::Conv(Box::new(x_coord), s(0)));
    let err = lower(&m).unwrap_err();
    assert!(err.to_string().contains("uses the coordinates"), "{err}");
}

#[test]
fn too_many_terms_is_an_error_that_names_the_fix() {
    let m = model(PGD, "conv(union_min(P, G), union_max(P, D))");
    let options = LowerOptions {
        max_terms: 50,
        ..LowerOptions::default()
    };
    let err = lower_with(&m, &options).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, SpectralError::TooManyTerms { cap: 50, .. }), "{msg}");
    assert!(msg.contains("write one operand as a sum of surfaces"), "{msg}");
    let err = lower_with(
        &model(PGD, "conv(P * G, P * D)"),
        &LowerOptions {
            max_samples: 1000,
            ..LowerOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, SpectralError::TooFine { .. }), "{err}");
}

// ---- fit -------------------------------------------------------------------------------

fn sample_f32(m: &Model, cells: [u32; 3], res: [u32; 3]) -> Vec<f32> {
    let domain = Domain::new(cells, res).unwrap();
    Evaluator::new(&m.field(), &m.surfaces, domain).unwrap().eval_all()
}

#[test]
fn fit_recovers_preset_terms() {
    for (preset, cells, res) in [
        ("P", [1, 1, 1], [16, 16, 16]),
        ("G", [2, 1, 3], [8, 12, 8]),
        ("I-WP", [1, 2, 1], [12, 10, 9]),
    ] {
        let m = Model::preset(preset).unwrap();
        let want = Spectrum::from_surface(&m.surfaces[0]).unwrap();
        let values = sample_f32(&m, cells, res);
        let shape = [0, 1, 2].map(|a| (cells[a] * res[a]) as usize);
        let fit = spectral::fit(&values, shape, cells.map(|c| c as usize), want.len()).unwrap();
        assert!(fit.residual < 1e-6, "{preset}: residual {}", fit.residual);
        let got = Spectrum::from_surface(&fit.surface).unwrap();
        assert_eq!(got.len(), want.len(), "{preset}");
        for (k, c) in want.iter() {
            assert!((got.coefficient(k) - c).norm() < 1e-6, "{preset} at {k:?}");
        }
        // One term fewer leaves a residual.
        let short = spectral::fit(&values, shape, cells.map(|c| c as usize), want.len() - 1).unwrap();
        assert!(short.residual > 0.1, "{preset}");
    }
}

#[test]
fn fit_errors_say_what_to_fix() {
    let p = Model::preset("P").unwrap();
    let values = sample_f32(&p, [1; 3], [12; 3]);
    let fit = |v: &[f32], shape, cells, k| spectral::fit(v, shape, cells, k).unwrap_err();
    assert_eq!(fit(&values, [12; 3], [1; 3], 0), FitError::NoTerms);
    let e = fit(&values, [12; 3], [1, 5, 1], 3);
    assert!(e.to_string().contains("do not divide into 5 cells"), "{e}");
    assert!(matches!(fit(&[], [0, 4, 4], [1; 3], 3), FitError::Empty { .. }));
    let e = fit(&values, [12; 3], [2, 1, 1], 3);
    assert!(matches!(e, FitError::NotRepeating { .. }), "{e}");
    assert!(e.to_string().contains("check --cells"), "{e}");
    // A grid with the far end included (numpy's linspace default).
    let n = 13;
    let ends: Vec<f32> = (0..n * n * n)
        .map(|i| {
            let r = [i / (n * n), (i / n) % n, i % n].map(|k| k as f64 / (n - 1) as f64);
            p.surfaces[0].eval(r) as f32
        })
        .collect();
    let e = fit(&ends, [n; 3], [1; 3], 3);
    assert!(matches!(e, FitError::Endpoint { axis: "x" }), "{e}");
    // A field that is not periodic at all.
    let ramp = sample_f32(&model("P = { preset = \"P\" }", "P + 10 * y"), [1; 3], [24; 3]);
    let e = fit(&ramp, [24; 3], [1; 3], 3);
    assert!(matches!(e, FitError::NotPeriodic { axis: "y", .. }), "{e}");
    let mut nan = values.clone();
    nan[5] = f32::NAN;
    assert!(matches!(
        fit(&nan, [12; 3], [1; 3], 3),
        FitError::NotFinite { index: 5, .. }
    ));
}

fn cand(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
        .args(args)
        .env("CAND_ADAPTER", "")
        .output()
        .expect("the binary runs")
}

#[test]
fn fit_command_writes_a_model_that_loads_and_reproduces_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let g = Model::preset("G").unwrap();
    let domain = Domain::new([2, 2, 1], [10, 10, 12]).unwrap();
    let meta = FieldMeta {
        domain,
        cell: [3.0, 3.0, 3.0],
        comment: "G".into(),
    };
    let values: Vec<f32> = Evaluator::new(&g.field(), &g.surfaces, domain).unwrap().eval_all();
    for ext in ["npy", "vti", "cube"] {
        let field = dir.path().join(format!("g.{ext}"));
        write_field(&field, &meta, &values).unwrap();
        let out = dir.path().join(format!("fit_{ext}.toml"));
        let o = cand(&[
            "fit",
            field.to_str().unwrap(),
            "--terms",
            "6",
            "--cells",
            "2,2,1",
            "-o",
            out.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{ext}: {stdout}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(stdout.contains("relative residual"), "{stdout}");
        let fitted = Model::load(&out).unwrap();
        if ext != "npy" {
            for a in 0..3 {
                assert!((fitted.cell[a] - 3.0).abs() < 1e-4, "{ext}: cell {:?}", fitted.cell);
            }
        }
        let back: Vec<f32> = Evaluator::new(&fitted.field(), &fitted.surfaces, domain)
            .unwrap()
            .eval_all();
        let err = back.iter().zip(&values).map(|(b, v)| (b - v).abs()).fold(0.0, f32::max);
        // .cube stores 5 significant digits.
        assert!(err < 1e-4, "{ext}: error {err}");
    }
}

#[test]
fn fit_command_failures_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = Model::preset("P").unwrap();
    let domain = Domain::cube(1, 10).unwrap();
    let meta = FieldMeta {
        domain,
        cell: [1.0; 3],
        comment: String::new(),
    };
    let values: Vec<f32> = Evaluator::new(&p.field(), &p.surfaces, domain).unwrap().eval_all();
    let field = dir.path().join("p.npy");
    write_field(&field, &meta, &values).unwrap();
    let empty = dir.path().join("empty.npy");
    std::fs::write(&empty, b"").unwrap();
    let out = dir.path().join("out.toml");
    for (args, says) in [
        (vec![field.to_str().unwrap(), "--terms", "0"], "at least 1"),
        (
            vec![field.to_str().unwrap(), "--terms", "3", "--cells", "3"],
            "--cells must divide",
        ),
        (vec![empty.to_str().unwrap(), "--terms", "3"], "is empty"),
    ] {
        let mut all = vec!["fit"];
        all.extend(args);
        all.extend(["-o", out.to_str().unwrap()]);
        let o = cand(&all);
        let text = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(text.contains(says), "{all:?}: {text}");
        assert!(!out.exists());
    }
    let entries = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(entries, 2, "no temporary file is left behind");
}
