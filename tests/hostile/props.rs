//! Random models, deep, long, degenerate and non-finite ones among them, through `check`,
//! `eval`, `mesh` and `atoms` on both backends. Every run ends in exit 0 or 1 (no abort, no
//! hang), a refused run leaves no file, what `check` passes `eval` samples, and the CPU and
//! the GPU accept the same models, except where `check` notes that only the GPU refuses.
//!
//! `PROPTEST_CASES` sets the number of cases (default 24: a few seconds in release).

use super::listing;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError};
use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A run that takes longer than this is a hang: the models here sample 6³ points.
const HANG: Duration = Duration::from_secs(60);

/// A leaf of an expression: surfaces (A, B periodic or not, C derived), coordinates, numbers.
fn leaf() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("A"),
        Just("B"),
        Just("C"),
        Just("x"),
        Just("z"),
        Just("pi"),
        Just("0"),
        Just("1.5"),
        Just("-2"),
        Just("1e308"),
        Just("1e-300"),
    ]
    .prop_map(String::from)
}

/// An expression over the leaves with every operation of the language.
fn expression() -> impl Strategy<Value = String> {
    leaf().prop_recursive(4, 24, 3, |inner| {
        let pair = (inner.clone(), inner.clone());
        prop_oneof![
            (pair.clone(), prop::sample::select(vec!["+", "-", "*", "/"]))
                .prop_map(|((a, b), op)| format!("{a} {op} {b}")),
            inner.clone().prop_map(|a| format!("-({a})")),
            (
                inner.clone(),
                prop::sample::select(vec![-3, -1, 0, 2, 7, 40, 16_777_216, 16_777_217])
            )
                .prop_map(|(a, n)| format!("({a})^{n}")),
            inner.clone().prop_map(|a| format!("abs({a})")),
            (
                pair.clone(),
                prop::sample::select(vec!["min", "max", "union_min", "union_max", "difference_min", "xor"])
            )
                .prop_map(|((a, b), f)| format!("{f}({a}, {b})")),
            inner.clone().prop_map(|a| format!("sheet({a}, 0.1)")),
            (pair.clone(), prop::sample::select(vec!["0", "0.5", "5"]))
                .prop_map(|((a, b), m)| format!("modulate({a}, {b}, {m})")),
            (pair.clone(), inner.clone()).prop_map(|((a, b), c)| format!("intersection({a}, {b}, {c})")),
            pair.prop_map(|(a, b)| format!("conv({a}, {b})")),
        ]
    })
}

/// An expression, then a shape that stresses it: deep, long, degenerate or non-finite.
fn phi() -> impl Strategy<Value = String> {
    let depth = prop::sample::select(vec![3usize, 255, 256, 10_000]);
    let length = prop::sample::select(vec![2usize, 20, 257, 50_000]);
    (expression(), depth, length).prop_flat_map(|(e, d, n)| {
        prop_oneof![
            3 => Just(e.clone()),
            1 => Just(format!("{}{e}{}", "abs(".repeat(d), ")".repeat(d))),
            1 => Just(format!("{}({e})", "-".repeat(d))),
            1 => Just(vec![format!("({e})"); n].join(" + ")),
            1 => Just(format!("max({})", vec![e.clone(); n].join(", "))),
            1 => Just(format!("({e}) - ({e})")),
            1 => Just(format!("1 / (({e}) - ({e}))")),
            1 => Just(format!("1e308 * 1e308 * ({e})")),
            1 => Just(format!("({e}) / 0")),
        ]
    })
}

/// A whole model file: surfaces (a preset, an explicit vector that may not repeat over the
/// cell or may be all zero, a derived one), the field, a level (maybe not finite), a cell and
/// a way to place atoms.
fn model() -> impl Strategy<Value = String> {
    let preset = prop::sample::select(vec!["P", "G", "D", "X2", "lamellar", "rod", "sphere"]);
    let amplitude = prop::sample::select(vec!["1", "0", "1e300", "-0.5"]);
    let lambda = prop::sample::select(vec!["1", "0.5", "0.7"]);
    let derived = prop::sample::select(vec!["A + B", "union_min(A, B)", "conv(A, A)", "A * 0", "B"]);
    let level = prop::sample::select(vec!["0", "0", "0", "0.3", "-1e10", "nan", "inf"]);
    let cell = prop::sample::select(vec!["1", "[2, 3, 0.5]", "1e-9"]);
    let atoms = prop::sample::select(vec![
        "",
        "[atoms]\nmethod = \"foci\"\nspecies = { max = \"Si\" }\n",
        "[atoms]\nmethod = \"foci\"\nfield = \"phi\"\nspecies = { max = \"Cs\", min = \"Cl\" }\n",
        "[atoms]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"B\", \"A\"]\nspecies = \"Si\"\n",
    ]);
    (preset, amplitude, lambda, derived, phi(), level, cell, atoms).prop_map(|(p, a, l, d, phi, level, cell, atoms)| {
        format!(
            "[surfaces]\nA = {{ preset = \"{p}\" }}\nB = {{ A = [{a}, 1], H = [[1, 0, 0], [0, 2, 1]], L = [{l}, 1] }}\n\
             C = \"{d}\"\n[model]\nphi = \"{phi}\"\nlevel = {level}\ncell = {cell}\n{atoms}"
        )
    })
}

/// How one run ended.
struct Run {
    code: i32,
    text: String,
    /// Whether it left only the model in its directory.
    clean: bool,
}

/// Runs `cand-gpu args` in a fresh directory holding `m.toml`; a run past [`HANG`] fails
/// the test.
fn run(text: &str, args: &[&str]) -> Result<Run, TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.toml"), text).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
        .args(args)
        .current_dir(dir.path())
        .env("CAND_ADAPTER", "")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drained on their own threads, so that a full pipe cannot stall the child.
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = Vec::new();
            let _ = r.read_to_end(&mut s);
            String::from_utf8_lossy(&s).into_owned()
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > HANG {
            let _ = child.kill();
            let _ = child.wait();
            return Err(TestCaseError::fail(format!(
                "`cand-gpu {}` ran past {HANG:?}: a hang",
                args.join(" ")
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let text = format!("{}{}", out.join().unwrap(), err.join().unwrap());
    let Some(code) = status.code() else {
        return Err(TestCaseError::fail(format!(
            "`cand-gpu {}` was killed by a signal ({status:?}):\n{text}",
            args.join(" ")
        )));
    };
    let clean = listing(dir.path()) == ["m.toml"];
    Ok(Run { code, text, clean })
}

/// The model's first lines and the length of the rest, for a failure message.
fn shown(text: &str) -> String {
    text.lines()
        .map(|l| match l.char_indices().nth(200) {
            Some((cut, _)) => format!("{}… ({} bytes)", &l[..cut], l.len()),
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn check_model(text: &str) -> Result<(), TestCaseError> {
    let model = shown(text);
    let check = run(text, &["check", "m.toml"])?;
    prop_assert!(
        check.code == 0 || check.code == 1,
        "check exited {}:\n{}\n{model}",
        check.code,
        check.text
    );
    prop_assert!(!check.text.contains("panicked"), "{}\n{model}", check.text);
    let gpu_refuses = check.text.contains("note: `--backend gpu` would refuse");
    if check.code == 0 {
        ACCEPTED.fetch_add(1, Ordering::Relaxed);
    }
    let commands: [(&str, &str); 3] = [("eval", "out.npy"), ("mesh", "out.stl"), ("atoms", "out.xyz")];
    for (command, output) in commands {
        let mut codes = Vec::new();
        for backend in ["cpu", "gpu"] {
            // 7 samples a cell put no lattice point where the presets' symmetry makes a sum of
            // cosines exactly zero (at res 6, P = cos 60° + cos 60° + cos 180° at (⅙, ⅙, ½)):
            // there f64 computes ±1e-16 and f32 computes 0, so a pole or a touching level on
            // such a point is judged apart by the two backends (README, "Degenerate models").
            let args = [command, "m.toml", "--res", "7", "--backend", backend, "-o", output];
            let r = run(text, &args)?;
            let what = format!("`cand-gpu {}`", args.join(" "));
            prop_assert!(
                r.code == 0 || r.code == 1,
                "{what} exited {}:\n{}\n{model}",
                r.code,
                r.text
            );
            prop_assert!(!r.text.contains("panicked"), "{what} panicked:\n{}\n{model}", r.text);
            if r.code == 1 {
                prop_assert!(r.clean, "{what} failed and left a file:\n{}\n{model}", r.text);
            }
            if check.code == 1 {
                prop_assert_eq!(r.code, 1, "check refused, {} ran:\n{}\n{}", what, check.text, model);
            }
            // `check` reads the model, not its samples: after it passes, only samples that are
            // not finite (a pole on the grid) may stop a CPU `eval`.
            if command == "eval" && backend == "cpu" && check.code == 0 {
                prop_assert!(
                    r.code == 0 || r.text.contains("samples are not finite numbers"),
                    "check passed, {} refused:\n{}\n{}",
                    what,
                    r.text,
                    model
                );
            }
            if command == "eval" && backend == "gpu" && r.code == 0 {
                // The GPU must really run: the report names the adapter, not the CPU.
                prop_assert!(
                    !r.text.contains("on the CPU"),
                    "{what} did not use the GPU:\n{}",
                    r.text
                );
            }
            if r.code == 0 {
                RAN.fetch_add(1, Ordering::Relaxed);
            }
            codes.push((r.code, r.text));
        }
        let (cpu, gpu) = (&codes[0], &codes[1]);
        let documented = gpu_refuses && cpu.0 == 0 && gpu.0 == 1;
        prop_assert!(
            cpu.0 == gpu.0 || documented,
            "`{command}`: the CPU exited {} and the GPU {}:\ncpu: {}\ngpu: {}\n{model}",
            cpu.0,
            gpu.0,
            cpu.1,
            gpu.1
        );
    }
    Ok(())
}

/// Models that `check` passed, and runs that wrote their output: so a run shows how much of
/// the generator reached the stages.
static ACCEPTED: AtomicUsize = AtomicUsize::new(0);
static RAN: AtomicUsize = AtomicUsize::new(0);

#[test]
fn random_models_end_in_an_answer_or_a_clean_refusal_on_both_backends() {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(24);
    let mut runner = proptest::test_runner::TestRunner::new(Config {
        cases,
        max_shrink_iters: 16,
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&model(), |text| check_model(&text));
    eprintln!(
        "{cases} random models: {} passed check, {} runs wrote their output",
        ACCEPTED.load(Ordering::Relaxed),
        RAN.load(Ordering::Relaxed)
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}
