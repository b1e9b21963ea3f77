//! The built binary, end to end.

use cand_gpu::field::read_npy;
use std::path::Path;
use std::process::{Command, Output};

fn cand(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
        .args(args)
        .env("CAND_ADAPTER", "")
        .output()
        .expect("the binary runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn examples() -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_example_passes_check() {
    let all = examples();
    assert!(all.len() >= 10, "the paper's figures have examples");
    for f in all {
        let o = cand(&["check", f.to_str().unwrap()]);
        assert!(o.status.success(), "{}: {}", f.display(), text(&o));
        assert!(text(&o).contains("phi = "));
    }
}

#[test]
fn presets_lists_every_family() {
    let o = cand(&["presets"]);
    assert!(o.status.success());
    let t = text(&o);
    for name in [
        "P ", "D ", "G ", "I-WP", "Neovius", "FKS", "F-RD", "Lidinoid", "split-P", "lamellar", "rod", "sphere", "mesh",
        "X1", "X2", "X(n)",
    ] {
        assert!(t.contains(name), "{name} missing from\n{t}");
    }
}

#[test]
fn eval_writes_the_documented_npy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gyroid.npy");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/gyroid.toml");
    let o = cand(&[
        "eval",
        model.to_str().unwrap(),
        "--cells",
        "2",
        "--res",
        "5,6,7",
        "--backend",
        "cpu",
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (shape, values) = read_npy(&out).unwrap();
    assert_eq!(shape, [10, 12, 14]);
    let g = |r: [f64; 3]| {
        let [x, y, z] = r.map(|v| std::f64::consts::TAU * v);
        x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()
    };
    for (n, v) in values.iter().enumerate() {
        let (i, j, k) = (n / (12 * 14), n / 14 % 12, n % 14);
        let want = g([i as f64 / 5.0, j as f64 / 6.0, k as f64 / 7.0]);
        assert!((*v as f64 - want).abs() < 1e-6, "[{i},{j},{k}]: {v} vs {want}");
    }
}

#[test]
fn bad_input_fails_cleanly_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[surfaces]\nA = { preset = \"P\" }\n[model]\nphi = \"A +\"\n").unwrap();
    let out = dir.path().join("out.npy");
    let o = cand(&["eval", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let t = text(&o);
    assert!(t.contains("bad.toml:4:11") && t.contains('^'), "{t}");
    assert!(!out.exists());

    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/gyroid.toml");
    let nowhere = dir.path().join("missing/dir/out.npy");
    let o = cand(&[
        "eval",
        model.to_str().unwrap(),
        "--res",
        "4",
        "-o",
        nowhere.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("missing/dir"), "{}", text(&o));

    for args in [["--res", "0"], ["--cells", "1,2"]] {
        let o = cand(&[
            "eval",
            model.to_str().unwrap(),
            args[0],
            args[1],
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        assert!(!text(&o).contains("panicked"), "{}", text(&o));
    }
    let o = cand(&[
        "eval",
        model.to_str().unwrap(),
        "-o",
        dir.path().join("x.png").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && text(&o).contains(".npy"), "{}", text(&o));
    let o = cand(&["check", dir.path().join("none.toml").to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("cannot read model file"));
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only bad.toml is left"
    );
}

#[test]
fn conv_is_lowered_and_evaluated() {
    // Fig. 9: conv(D, A) with D = B ⊕ₘ C is ½ B in a unit cell, C's fine features filtered out.
    let dir = tempfile::tempdir().unwrap();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig09_convolution.toml");
    let out = dir.path().join("c.npy");
    let o = cand(&[
        "eval",
        model.to_str().unwrap(),
        "--res",
        "8",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (shape, values) = read_npy(&out).unwrap();
    assert_eq!(shape, [8, 8, 8]);
    let m = cand_gpu::Model::load(&model).unwrap();
    let b = &m.surfaces[m.names.iter().position(|n| n == "B").unwrap()];
    for (n, v) in values.iter().enumerate() {
        let r = [n / 64, (n / 8) % 8, n % 8].map(|i| i as f64 / 8.0);
        assert!((*v as f64 - 0.5 * b.eval(r)).abs() < 1e-5, "sample {n}");
    }
}

#[test]
fn render_bonds_draw_and_bad_cutoffs_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig14_bcc_from_p.toml");
    let model = model.to_str().unwrap();
    let render = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "render",
            model,
            "--cells",
            "2",
            "--no-surface",
            "--size",
            "160x120",
            "-q",
            "-o",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        (cand(&args), out)
    };
    let (o, plain) = render("plain.png", &[]);
    assert!(o.status.success(), "{}", text(&o));
    // BCC iron's nearest neighbours are 2.49 Å apart.
    let (o, bonded) = render("bonds.png", &["--bonds", "2.6"]);
    assert!(o.status.success(), "{}", text(&o));
    let (a, b) = (
        image::open(&plain).unwrap().to_rgb8(),
        image::open(&bonded).unwrap().to_rgb8(),
    );
    let changed = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
    assert!(changed > 200, "bonds changed only {changed} pixels");
    for (cutoff, says) in [
        ("0", "positive cutoff"),
        ("-2", "positive cutoff"),
        ("nan", "positive cutoff"),
        ("1e4", "give a cutoff a little over the nearest-neighbour distance"),
    ] {
        let (o, out) = render("bad.png", &["--bonds", cutoff]);
        assert_eq!(o.status.code(), Some(1), "--bonds {cutoff}: {}", text(&o));
        assert!(
            text(&o).contains(says) && !text(&o).contains("panicked"),
            "{}",
            text(&o)
        );
        assert!(!out.exists(), "--bonds {cutoff} left a file");
    }
    let gyroid = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/gyroid.toml");
    let out = dir.path().join("g.png");
    let o = cand(&[
        "render",
        gyroid.to_str().unwrap(),
        "--bonds",
        "2",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("no [atoms] section"),
        "{}",
        text(&o)
    );
    assert!(!out.exists());
}

#[test]
fn render_quiet_prints_nothing_and_verbose_prints_stages() {
    let dir = tempfile::tempdir().unwrap();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig11_tiled_p_crystal.toml");
    let out = dir.path().join("f11.png");
    let args = |extra: &'static str| {
        let mut a = vec![
            "render",
            model.to_str().unwrap(),
            "--cells",
            "2",
            "--surface-cells",
            "2",
            "--size",
            "160x120",
            "-o",
            out.to_str().unwrap(),
        ];
        a.push(extra);
        a
    };
    let o = cand(&args("-q"));
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        o.stdout.is_empty() && o.stderr.is_empty(),
        "--quiet printed: {}",
        text(&o)
    );
    assert!(out.exists());
    let o = cand(&args("-v"));
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("wrote") && t.contains("scene"), "{t}");
    // No progress line is drawn when stderr is not a terminal.
    assert!(!t.contains('\u{1b}'), "escape codes on a non-terminal: {t:?}");
}

/// A Python with `dask[distributed]`, `zarr` and `numpy`: a virtual environment under the
/// target directory, made once and kept between runs. `None` (after a loud note) only where no
/// `python3` exists; a failure to make the environment or install into it is a failure.
fn dask_python() -> Option<std::path::PathBuf> {
    use std::io::Write as _;
    if Command::new("python3").arg("--version").output().is_err() {
        let _ = writeln!(
            std::io::stderr(),
            "\n!!!!!!!! SKIPPING THE DASK TEST: no python3 on PATH\n!!!!!!!! install Python 3 with venv and pip (Debian: apt-get install python3 python3-venv python3-pip)\n"
        );
        return None;
    }
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dask-venv");
    let python = venv.join("bin/python");
    let ready = |p: &Path| {
        Command::new(p)
            .args(["-c", "import dask.distributed, dask.array, zarr, numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !ready(&python) {
        let o = Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(&venv)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "python3 -m venv failed (Debian: apt-get install python3-venv): {}",
            text(&o)
        );
        let o = Command::new(&python)
            .args(["-m", "pip", "install", "-q", "dask[distributed]", "zarr", "numpy"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "pip install dask[distributed] zarr numpy failed: {}",
            text(&o)
        );
        assert!(ready(&python), "the packages were installed but do not import");
    }
    Some(python)
}

#[test]
fn dask_computes_a_zarr_field_in_parts_and_survives_a_killed_worker() {
    let Some(python) = dask_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let store = dir.path().join("gyroid.zarr");
    let marker = dir.path().join("killed-once");
    let run = |model: &Path, store: &Path, extra: &[&str]| {
        Command::new(&python)
            .arg(root.join("examples/distributed/dask_field.py"))
            .arg(model)
            .args([
                "--res",
                "256",
                "--parts",
                "8",
                "--tile-mib",
                "2",
                "--workers",
                "2",
                "-o",
            ])
            .arg(store)
            .args(extra)
            .env("CAND_GPU", env!("CARGO_BIN_EXE_cand-gpu"))
            .env("CAND_ADAPTER", "")
            .output()
            .unwrap()
    };
    let started = std::time::Instant::now();
    let o = run(
        &root.join("examples/gyroid.toml"),
        &store,
        &["--kill-part", "3", "--marker", marker.to_str().unwrap()],
    );
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(marker.exists(), "the worker of part 3 was killed once");
    assert!(t.contains("random samples agree with numpy's gyroid"), "{t}");
    eprintln!(
        "dask: 256³ in 8 parts on 2 workers, a worker killed: {:.1} s",
        started.elapsed().as_secs_f64()
    );
    // Complete and correct, read by the crate's own reader, with no temporary file left.
    let (shape, values) = cand_gpu::field::zarr::read_zarr(&store).unwrap();
    assert_eq!(shape, [256; 3]);
    let g = |i: usize| {
        let (x, y, z) = (i / 65536, i / 256 % 256, i % 256);
        let [x, y, z] = [x, y, z].map(|n| std::f64::consts::TAU * n as f64 / 256.0);
        x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()
    };
    for i in (0..values.len()).step_by(9973) {
        assert!(
            (values[i] as f64 - g(i)).abs() < 1e-5,
            "sample {i}: {} vs {}",
            values[i],
            g(i)
        );
    }
    let report = cand_gpu::field::zarr::inspect(&store).unwrap();
    assert!(report.missing.is_empty() && report.leftovers.is_empty(), "{report:?}");

    // A part that fails is named, with its reason, and the run exits non-zero.
    let bad = dir.path().join("pole.toml");
    std::fs::write(&bad, "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G / 0\"\n").unwrap();
    let o = run(&bad, &dir.path().join("pole.zarr"), &["--no-check"]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("part 1 failed (exit 1)") && t.contains("not finite"), "{t}");
}
