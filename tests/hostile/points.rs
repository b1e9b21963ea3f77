//! `eval --at`: points files that are not (n, 3) arrays of finite floats, outputs that clash,
//! options that do not combine, poles at a point. Each is refused (exit 1, the file and the fix
//! named, nothing written); an empty array is not an error.

use super::{assert_refused, cand_in, listing, text, write};
use cand_gpu::field::npy::header_from_dict;
use cand_gpu::field::points::f8_dict;
use std::path::Path;

const GYROID: &str = "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n";

/// The backends here: the CPU, and the GPU where an adapter exists (`CAND_REQUIRE_GPU=1`
/// makes a missing one a failure).
fn backends() -> Vec<&'static str> {
    let mut v = vec!["cpu"];
    if super::common::engine().is_some() {
        v.push("gpu");
    }
    v
}

/// A `.npy` file: the header for `dict`, then `data`.
fn npy(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut b = header_from_dict(dict);
    b.extend_from_slice(data);
    b
}

fn f8(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A folder with the gyroid as `m.toml` and an empty `out/`.
fn setup() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    std::fs::create_dir(dir.path().join("out")).unwrap();
    dir
}

/// Runs `eval m.toml --at p.npy -o out/v.npy` plus `extra` on every backend, with `points`
/// as p.npy, and asserts a clean refusal naming every one of `needles`, nothing in `out/`.
#[track_caller]
fn refused(dir: &Path, points: &[u8], extra: &[&str], needles: &[&str]) {
    write(dir, "p.npy", points);
    for b in backends() {
        let mut args = vec!["eval", "m.toml", "--at", "p.npy", "-o", "out/v.npy", "--backend", b];
        args.extend_from_slice(extra);
        let o = cand_in(dir, &args);
        assert_refused(&o, needles);
        assert!(
            listing(&dir.join("out")).is_empty(),
            "{b}: {:?}",
            listing(&dir.join("out"))
        );
    }
}

#[test]
fn points_files_that_are_not_n_by_3_floats_are_refused() {
    let dir = setup();
    let d = dir.path();
    let dict = |descr: &str, fortran: &str, shape: &str| {
        format!("{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape}, }}")
    };
    refused(
        d,
        &npy(&dict("<i8", "False", "(2, 3)"), &[0; 48]),
        &[],
        &["p.npy", "dtype '<i8'", "astype('<f8')"],
    );
    refused(
        d,
        &npy(&dict(">f8", "False", "(2, 3)"), &[0; 48]),
        &[],
        &["p.npy", "dtype '>f8'"],
    );
    refused(
        d,
        &npy(&dict("<f8", "True", "(2, 3)"), &[0; 48]),
        &[],
        &["p.npy", "Fortran order", "ascontiguousarray"],
    );
    for shape in ["(3, 2)", "(6,)", "(1, 2, 3)", "()"] {
        refused(
            d,
            &npy(&dict("<f8", "False", shape), &[0; 48]),
            &[],
            &["p.npy", shape, "(n, 3)", "reshape(-1, 3)"],
        );
    }
    // Truncated data, and a header that claims far more than the file holds: refused from
    // the file's size, before anything is allocated.
    refused(
        d,
        &npy(&f8_dict(&[4, 3]), &f8(&[0.1; 11])),
        &[],
        &["p.npy", "needs 96 data bytes but the file holds 88", "truncated"],
    );
    refused(
        d,
        &npy(&f8_dict(&[1 << 50, 3]), &f8(&[0.1; 3])),
        &[],
        &["p.npy", "needs 27021597764222976 data bytes but the file holds 24"],
    );
    refused(
        d,
        b"\x93NUMPY\x01\x00\xf0\xff{'descr': '<f8'",
        &[],
        &["p.npy", "truncated"],
    );
    refused(d, b"x,y,z\n0,0,0\n", &[], &["p.npy", "magic string", "numpy.save"]);
}

#[test]
fn non_finite_coordinates_are_refused_with_their_row() {
    let dir = setup();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let pts = [0.1, 0.2, 0.3, 0.5, 0.5, 0.5, 0.0, 0.1, bad, bad, 0.0, 0.0];
        refused(
            dir.path(),
            &npy(&f8_dict(&[4, 3]), &f8(&pts)),
            &["--gradient"],
            &["p.npy", "row 2", "not a finite number", "isfinite"],
        );
    }
}

#[test]
fn options_that_do_not_combine_are_refused() {
    let dir = setup();
    let d = dir.path();
    let pts = npy(&f8_dict(&[1, 3]), &f8(&[0.1, 0.2, 0.3]));
    refused(d, &pts, &["--cells", "2"], &["--at", "leave out --cells and --res"]);
    refused(d, &pts, &["--res", "8"], &["--at", "leave out --cells and --res"]);
    let o = cand_in(d, &["eval", "m.toml", "--gradient", "-o", "out/v.npy", "--res", "4"]);
    assert_refused(&o, &["--gradient needs --at"]);
    let o = cand_in(d, &["eval", "m.toml", "--at", "p.npy", "-o", "out/v.vti"]);
    assert_refused(&o, &["--at writes", ".npy", "out/v.vti"]);
    // The points file as the output would destroy it.
    let o = cand_in(d, &["eval", "m.toml", "--at", "p.npy", "-o", "p.npy"]);
    assert_refused(&o, &["p.npy", "--at"]);
    assert_eq!(std::fs::read(d.join("p.npy")).unwrap(), pts, "the points are untouched");
    let o = cand_in(d, &["eval", "m.toml", "--at", "missing.npy", "-o", "out/v.npy"]);
    assert_refused(&o, &["missing.npy"]);
    assert!(listing(&d.join("out")).is_empty());
}

#[test]
fn a_pole_at_a_point_is_refused_with_its_row() {
    let dir = setup();
    write(
        dir.path(),
        "m.toml",
        "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G + 1 / x\"\n",
    );
    // 1 / x is infinite where x = 0: rows 1 and 2.
    let pts = npy(&f8_dict(&[3, 3]), &f8(&[0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.5, 0.5]));
    for extra in [&[][..], &["--gradient"][..]] {
        refused(dir.path(), &pts, extra, &["not finite", "row 1", "p.npy", "pole"]);
    }
}

#[test]
fn an_empty_points_array_gives_an_empty_output() {
    let dir = setup();
    write(dir.path(), "p.npy", npy(&f8_dict(&[0, 3]), &[]));
    for b in backends() {
        for (extra, dict) in [(&[][..], f8_dict(&[0])), (&["--gradient"][..], f8_dict(&[0, 4]))] {
            let mut args = vec![
                "eval",
                "m.toml",
                "--at",
                "p.npy",
                "-o",
                "out/v.npy",
                "--backend",
                b,
                "-q",
            ];
            args.extend_from_slice(extra);
            let o = cand_in(dir.path(), &args);
            assert!(o.status.success(), "{b}: {}", text(&o));
            assert_eq!(
                std::fs::read(dir.path().join("out/v.npy")).unwrap(),
                header_from_dict(&dict)
            );
        }
    }
}

#[test]
fn the_plan_and_the_points_file_kind_are_checked_first() {
    let dir = setup();
    let pts = npy(&f8_dict(&[1000, 3]), &f8(&[0.25; 3000]));
    // 1000 points with gradients need about 56 KiB: refused under 16 KiB, before the file is
    // read or the output created.
    refused(
        dir.path(),
        &pts,
        &["--gradient", "--max-memory", "16K"],
        &["`eval --at`", "--max-memory", "split the points file"],
    );
    // A FIFO has no size to check a header against: refused without waiting for a writer.
    if super::fifo(&dir.path().join("fifo.npy")) {
        let o = cand_in(dir.path(), &["eval", "m.toml", "--at", "fifo.npy", "-o", "out/v.npy"]);
        assert_refused(&o, &["fifo.npy", "not a regular file"]);
        assert!(listing(&dir.path().join("out")).is_empty());
    }
}
