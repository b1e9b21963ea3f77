//! Output paths: clashes with inputs and with each other, formats, temp names, signals.

use super::{assert_refused, cand_in, listing, text, write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const GYROID: &str = "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n";
const BCC: &str = "[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\ncell = 2.87\n\
                   [atoms]\nmethod = \"foci\"\nspecies = { max = \"Fe\", min = \"Fe\" }\n";

/// Starts `cand-gpu` with `args` in `dir`, its output captured.
fn spawn_in(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_cand-gpu"))
        .args(args)
        .current_dir(dir)
        .env("CAND_ADAPTER", "")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// The hidden temporary file that a run is writing in `dir`, once it appears; `None` when the
/// run ends first. Gives up (a failure) after two minutes without either.
fn temp_file(dir: &Path, child: &mut Child) -> Option<PathBuf> {
    let start = Instant::now();
    loop {
        let found = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.file_name().unwrap().to_string_lossy().ends_with(".tmp"));
        if found.is_some() {
            return found;
        }
        if child.try_wait().unwrap().is_some() {
            return None;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no temporary file appeared in {dir:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends `signal` (`INT`, `TERM`, `HUP`) to `child` with kill(1).
fn kill(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(child.id().to_string())
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill -{signal} failed");
}

/// Waits for `child` to end after a signal; kills it (a failure) when it has not ended after
/// two minutes, so a cleanup that hangs fails the test instead of hanging it.
fn ended(mut child: Child, what: &str) -> std::process::Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("{what} did not end after the signal");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn interrupted_writes_remove_their_temp_files_and_exit_128_plus_the_signal() {
    let cases: [(&str, &[&str], &str, i32); 7] = [
        (
            GYROID,
            &["eval", "m.toml", "--res", "400", "--backend", "cpu", "-o", "o.npy"],
            "INT",
            130,
        ),
        (
            GYROID,
            &["eval", "m.toml", "--res", "400", "--backend", "cpu", "-o", "o.vti"],
            "TERM",
            143,
        ),
        (
            GYROID,
            &["eval", "m.toml", "--res", "300", "--backend", "cpu", "-o", "o.cube"],
            "HUP",
            129,
        ),
        (
            GYROID,
            &["mesh", "m.toml", "--res", "400", "--backend", "cpu", "-o", "o.stl"],
            "INT",
            130,
        ),
        (
            GYROID,
            &["mesh", "m.toml", "--res", "400", "--backend", "cpu", "-o", "o.ply"],
            "TERM",
            143,
        ),
        (
            BCC,
            &["atoms", "m.toml", "--cells", "200", "--backend", "cpu", "-o", "o.xyz"],
            "INT",
            130,
        ),
        (
            BCC,
            &["atoms", "m.toml", "--cells", "200", "--backend", "cpu", "-o", "o.lmp"],
            "HUP",
            129,
        ),
    ];
    for (model, args, signal, code) in cases {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "m.toml", model);
        let mut child = spawn_in(dir.path(), args);
        let tmp = temp_file(dir.path(), &mut child);
        assert!(tmp.is_some(), "{args:?} ended before its temporary file was seen");
        kill(&child, signal);
        let out = ended(child, &format!("{args:?}"));
        let t = text(&out);
        assert_eq!(
            out.status.code(),
            Some(code),
            "{args:?} after SIG{signal}: {:?}\n{t}",
            out.status
        );
        let output = args.last().unwrap();
        assert!(
            t.contains(&format!(
                "interrupted by SIG{signal}: removed the unfinished `{output}`"
            )),
            "{args:?}: {t}"
        );
        assert_eq!(listing(dir.path()), ["m.toml"], "{args:?} after SIG{signal}");
    }
}

#[test]
fn a_field_file_is_never_sized_ahead_of_its_data() {
    // 6400³ samples are 1 TB: the temporary file grows with what is written. The disk limit
    // is lifted so that the run starts here, where it would be refused up front; the test
    // stops it once its temporary file appears, and nothing stays.
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    let full = 6400u64.pow(3) * 4;
    for output in ["big.npy", "big.cube"] {
        let mut child = spawn_in(
            dir.path(),
            &[
                "eval",
                "m.toml",
                "--cells",
                "100",
                "--res",
                "64",
                "--backend",
                "cpu",
                "--max-disk",
                "2000T",
                "-o",
                output,
            ],
        );
        let Some(tmp) = temp_file(dir.path(), &mut child) else {
            let out = child.wait_with_output().unwrap();
            panic!(
                "{output}: the run ended before its temporary file appeared:\n{}",
                text(&out)
            );
        };
        let len = std::fs::metadata(&tmp).map_or(0, |m| m.len());
        assert!(len < full / 100, "{output}: the temporary file is already {len} bytes");
        kill(&child, "TERM");
        let out = ended(child, output);
        assert_eq!(out.status.code(), Some(143), "{}", text(&out));
        assert_eq!(listing(dir.path()), ["m.toml"], "{output}");
    }
}

#[test]
fn temp_names_fit_the_file_system_whatever_the_output_name() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    let npy = format!("{}.npy", "a".repeat(250));
    let stl = format!("{}.stl", "é".repeat(125));
    assert_eq!((npy.len(), stl.len()), (254, 254));
    let o = cand_in(dir.path(), &["eval", "m.toml", "--res", "8", "-q", "-o", &npy]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = cand_in(dir.path(), &["mesh", "m.toml", "--res", "8", "-q", "-o", &stl]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let mut want = vec![npy, stl, "m.toml".to_string()];
    want.sort();
    assert_eq!(listing(dir.path()), want);
}

#[test]
fn an_output_that_is_an_input_or_another_output_is_refused_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.toml", GYROID);
    write(d, "b.toml", BCC);
    std::os::unix::fs::symlink("m.toml", d.join("link.toml")).unwrap();
    std::fs::create_dir(d.join("sub")).unwrap();
    let o = cand_in(d, &["eval", "m.toml", "--res", "8", "-q", "-o", "x.npy"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let before = listing(d);
    let cases: [(&[&str], &[&str]); 7] = [
        (
            &["render", "m.toml", "-o", "m.toml"],
            &["`m.toml` (-o)", "the model file `m.toml`", "give -o another path"],
        ),
        (
            &["render", "m.toml", "-o", "./link.toml"],
            &["`./link.toml` (-o)", "the model file `m.toml`"],
        ),
        (
            &["eval", "./m.toml", "-o", "m.toml"],
            &["`m.toml` (-o)", "the model file `./m.toml`"],
        ),
        (
            &["mesh", "m.toml", "-o", "sub/../m.toml"],
            &["(-o) is the same file as the model file"],
        ),
        (
            &["fit", "x.npy", "--terms", "3", "-o", "x.npy"],
            &["`x.npy` (-o)", "the field `x.npy`", "destroy the input"],
        ),
        (
            &["atoms", "b.toml", "--curves", "o.obj", "-o", "o.obj"],
            &["`o.obj` (-o)", "the output of --curves `o.obj`", "give -o another path"],
        ),
        (
            &["atoms", "b.toml", "-o", "b.toml", "--format", "cif"],
            &["`b.toml` (-o)", "the model file `b.toml`"],
        ),
    ];
    for (args, needles) in cases {
        let o = cand_in(d, args);
        assert_refused(&o, needles);
        assert_eq!(listing(d), before, "{args:?}");
    }
    assert_eq!(std::fs::read_to_string(d.join("m.toml")).unwrap(), GYROID);
    assert_eq!(std::fs::read_to_string(d.join("b.toml")).unwrap(), BCC);
}

#[test]
fn every_extension_names_one_format_and_an_unknown_one_lists_the_known() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.toml", GYROID);
    write(d, "b.toml", BCC);
    let o = cand_in(d, &["eval", "m.toml", "--res", "8", "-q", "-o", "x.npy"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let before = listing(d);
    let cases: [(&[&str], &[&str]); 9] = [
        (
            &["atoms", "b.toml", "-o", "POSCAR.xyz", "--format", "poscar"],
            &[
                "`POSCAR.xyz` names the extended XYZ format",
                "POSCAR",
                "leave --format out",
            ],
        ),
        (
            &["eval", "m.toml", "-o", "f.jpg"],
            &["`f.jpg`", ".npy, .vti, .cube, .raw"],
        ),
        (
            &["mesh", "m.toml", "-o", "f.xyz"],
            &["`f.xyz`", ".stl, .ply, .obj or .glb"],
        ),
        (
            &["atoms", "b.toml", "-o", "f.stl"],
            &["`f.stl`", ".xyz/.extxyz, .lmp/.data, .cif", "--format"],
        ),
        (
            &["atoms", "b.toml", "-o", "f.cif", "--format", "pdb"],
            &["`f.cif` names the CIF format", "PDB"],
        ),
        (
            &["atoms", "b.toml", "-o", "f.xyz", "--curves", "c.stl"],
            &["`c.stl`", ".obj", ".glb"],
        ),
        (&["render", "m.toml", "-o", "f.gif"], &["`f.gif`", ".png, .jpg, .jpeg"]),
        (
            &["render", "m.toml", "-o", "f.jpg", "--background", "transparent"],
            &["`f.jpg`", "no transparency", ".png"],
        ),
        (&["fit", "x.npy", "--terms", "3", "-o", "f.npy"], &["`f.npy`", ".toml"]),
    ];
    for (args, needles) in cases {
        let o = cand_in(d, args);
        assert_refused(&o, needles);
        assert_eq!(listing(d), before, "{args:?}");
    }
}

#[test]
fn render_to_jpg_writes_a_real_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    let o = cand_in(
        dir.path(),
        &[
            "render",
            "m.toml",
            "--size",
            "48x32",
            "--res",
            "16",
            "--backend",
            "cpu",
            "-q",
            "-o",
            "pic.jpg",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(listing(dir.path()), ["m.toml", "pic.jpg"]);
    let bytes = std::fs::read(dir.path().join("pic.jpg")).unwrap();
    assert_eq!(
        &bytes[..3],
        [0xFF, 0xD8, 0xFF],
        "not a JPEG: {:?}",
        &bytes[..8.min(bytes.len())]
    );
    let image = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg).expect("decodes as JPEG");
    assert_eq!((image.width(), image.height()), (48, 32));
}

#[test]
fn a_device_or_a_fifo_output_is_written_to_not_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "b.toml", BCC);
    let o = cand_in(d, &["atoms", "b.toml", "--format", "extxyz", "-o", "/dev/null"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device());
    let fifo = d.join("pipe.xyz");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let o = cand_in(d, &["atoms", "b.toml", "-o", "pipe.xyz"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(reader.join().unwrap().contains("Lattice="));
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    assert_eq!(listing(d), ["b.toml", "pipe.xyz"]);
}

#[test]
fn a_symlinked_output_is_written_through_the_link() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.toml", GYROID);
    std::fs::create_dir(d.join("real")).unwrap();
    std::os::unix::fs::symlink("real/x.npy", d.join("link.npy")).unwrap();
    let o = cand_in(d, &["eval", "m.toml", "--res", "8", "-q", "-o", "link.npy"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(std::fs::symlink_metadata(d.join("link.npy"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(std::fs::read(d.join("real/x.npy")).unwrap().starts_with(b"\x93NUMPY"));
    assert_eq!(listing(d), ["link.npy", "m.toml", "real"]);
    assert_eq!(listing(&d.join("real")), ["x.npy"]);
}

#[test]
fn a_missing_output_directory_or_a_too_large_jpeg_is_refused_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.toml", GYROID);
    write(d, "b.toml", BCC);
    let before = listing(d);
    let cases: [(&[&str], &[&str]); 4] = [
        (
            &["render", "m.toml", "--backend", "cpu", "-o", "nod/x.png"],
            &["cannot create `nod/x.png`", "create the directory first"],
        ),
        (
            &["eval", "m.toml", "--res", "8", "-o", "m.toml/x.npy"],
            &["cannot create `m.toml/x.npy`", "a parent of the path is a file"],
        ),
        (
            &["atoms", "b.toml", "-o", "x.xyz", "--curves", "nod/c.obj"],
            &["cannot create `nod/c.obj`", "create the directory first"],
        ),
        (
            &[
                "render",
                "m.toml",
                "--backend",
                "cpu",
                "--size",
                "70000x2",
                "-o",
                "a.jpg",
            ],
            &["`a.jpg` is a JPEG", "at most 65535 px", "70000x2", "write a .png"],
        ),
    ];
    for (args, needles) in cases {
        let o = cand_in(d, args);
        assert_refused(&o, needles);
        assert_eq!(text(&o).trim().lines().count(), 1, "{args:?}: {}", text(&o));
        assert_eq!(listing(d), before, "{args:?}");
    }
}
