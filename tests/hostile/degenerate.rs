//! Degenerate models: constant fields, non-isolated intersections, non-finite samples, crystal cells.
//!
//! Each degenerate model is refused on both backends with a message that says what is
//! degenerate and what to do, and leaves nothing in the output folder.

use super::{assert_refused, cand_in, listing, text, write};
use std::path::Path;

/// The backends a command runs on here: the CPU, and the GPU where an adapter exists
/// (`CAND_REQUIRE_GPU=1` makes a missing one a failure).
fn backends() -> Vec<&'static str> {
    let mut v = vec!["cpu"];
    if super::common::engine().is_some() {
        v.push("gpu");
    }
    v
}

/// A folder with `model` written as `m.toml` and an empty `out/` for the outputs.
fn setup(model: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", model);
    std::fs::create_dir(dir.path().join("out")).unwrap();
    dir
}

/// Runs `args` on every backend and asserts a clean refusal naming every one of `needles`,
/// with nothing left in `out/`.
#[track_caller]
fn refused_on_every_backend(dir: &Path, args: &[&str], needles: &[&str]) {
    for b in backends() {
        let mut all = args.to_vec();
        all.extend(["--backend", b]);
        let o = cand_in(dir, &all);
        assert_refused(&o, needles);
        assert!(
            listing(&dir.join("out")).is_empty(),
            "{b}: {:?}",
            listing(&dir.join("out"))
        );
    }
}

const P: &str = "[surfaces]\nA = { preset = \"P\" }\nL = { preset = \"lamellar\" }\nR = { preset = \"rod\" }\n";

fn foci_model(phi: &str) -> String {
    format!("{P}[model]\nphi = \"{phi}\"\n[atoms]\nmethod = \"foci\"\nspecies = {{ max = \"Si\", min = \"O\" }}\n")
}

#[test]
fn foci_of_a_constant_field_are_refused() {
    // A cosine sum whose terms cancel, and a sampled field that is exactly zero.
    for phi in ["A - A", "abs(A - A)", "A*A - A*A"] {
        let dir = setup(&foci_model(phi));
        refused_on_every_backend(
            dir.path(),
            &["atoms", "m.toml", "-o", "out/a.xyz"],
            &["is constant over the cell", "no isolated extrema", "terms that cancel"],
        );
    }
}

#[test]
fn an_intersection_that_is_not_a_set_of_points_is_refused() {
    for (surfaces, shape) in [("\"A\", \"A\", \"A\"", "surface"), ("\"A\", \"X\", \"A\"", "curve")] {
        let model = format!(
            "{P}X = {{ preset = \"X1\" }}\n[model]\nphi = \"A\"\n[atoms]\nmethod = \"intersect\"\n\
             surfaces = [{surfaces}]\nspecies = \"Si\"\n"
        );
        let dir = setup(&model);
        for res in ["16", "32"] {
            refused_on_every_backend(
                dir.path(),
                &["atoms", "m.toml", "--res", res, "-o", "out/a.xyz"],
                &[
                    &format!("meet their levels in a {shape}"),
                    "not in isolated points",
                    "transversally",
                ],
            );
        }
    }
}

#[test]
fn foci_on_planes_or_lines_are_refused() {
    // Cosine sums: the Hessian's null directions show the planes and lines exactly.
    for (phi, shape) in [("L", "surface"), ("R", "curve")] {
        let dir = setup(&foci_model(phi));
        refused_on_every_backend(
            dir.path(),
            &["atoms", "m.toml", "-o", "out/a.xyz"],
            &[
                "are not isolated points",
                &format!("they form a {shape}"),
                "lamellar",
                "method = \"intersect\"",
            ],
        );
    }
    // A sampled field (not a cosine sum): its count of foci changes with the grid.
    let dir = setup(&foci_model("abs(L)"));
    refused_on_every_backend(
        dir.path(),
        &["atoms", "m.toml", "-o", "out/a.xyz"],
        &[
            "do not converge as the grid is refined",
            "at --res 32",
            "at --res 16",
            "raise --res",
        ],
    );
}

#[test]
fn a_level_the_field_never_crosses_is_refused() {
    let dir = setup(&format!("{P}[model]\nphi = \"A\"\n"));
    let needles = [
        "never reaches level 5",
        "range from -3.000000 to 3.000000",
        "choose a level",
        "may still be crossed at a higher --res",
    ];
    for kind in [&[][..], &["--solid"][..], &["--sheet", "0.1"][..]] {
        let mut args = vec!["mesh", "m.toml", "--level", "5", "--res", "16", "-o", "out/m.stl"];
        args.extend(kind);
        if kind.first() == Some(&"--solid") {
            // The solid φ ≤ 5 is the whole box: a right answer, not a degenerate one. Its
            // complement is empty.
            args.extend(["--side", "above"]);
        }
        refused_on_every_backend(dir.path(), &args, &needles);
    }
    refused_on_every_backend(
        dir.path(),
        &["analyze", "m.toml", "--level", "5", "--res", "16"],
        &needles,
    );
    // render draws on the adapter whatever the backend; a model with atoms whose surface
    // does not exist says how to draw the atoms alone.
    if super::common::engine().is_some() {
        let dir = setup(&format!("{P}[model]\nphi = \"A + 5\"\n"));
        let o = cand_in(dir.path(), &["render", "m.toml", "--size", "32x32", "-o", "out/m.png"]);
        assert_refused(&o, &["never reaches level 0", "from 2.000000 to 8.000000"]);
        assert!(listing(&dir.path().join("out")).is_empty());
        let dir = setup(&format!(
            "{P}[model]\nphi = \"A + 5\"\n[atoms]\nmethod = \"foci\"\nspecies = {{ max = \"Si\", min = \"O\" }}\n"
        ));
        let o = cand_in(dir.path(), &["render", "m.toml", "--size", "32x32", "-o", "out/m.png"]);
        assert_refused(
            &o,
            &["never reaches level 0", "from 2.000000 to 8.000000", "--no-surface"],
        );
        assert!(listing(&dir.path().join("out")).is_empty());
    }
}

#[test]
fn a_volume_fraction_that_cannot_be_reached_says_so_and_a_reachable_one_is_reached() {
    // max(A, 1) is 1 on 77 % of the cell: no level leaves less than that below it.
    let dir = setup(&format!("{P}[model]\nphi = \"max(A, 1)\"\n"));
    refused_on_every_backend(
        dir.path(),
        &["analyze", "m.toml", "--volume-fraction", "0.3", "--res", "32"],
        &[
            "no level gives a volume fraction of 0.3",
            "choose a fraction in that range",
        ],
    );
    // 1 / (A² + 10⁻³⁰) spans 1/9 to 10³⁰: the bisection starts from the samples' quantiles,
    // so it reaches ½ instead of stopping at a level that fills 0.98.
    let dir = setup(&format!("{P}[model]\nphi = \"1 / (A^2 + 1e-30)\"\n"));
    for b in backends() {
        let o = cand_in(
            dir.path(),
            &[
                "analyze",
                "m.toml",
                "--volume-fraction",
                "0.5",
                "--res",
                "32",
                "--backend",
                b,
            ],
        );
        let t = text(&o);
        assert!(o.status.success(), "{b}: {t}");
        let line = t.lines().find(|l| l.contains("volume fraction φ ≤ level")).unwrap();
        let f: f64 = line.split_whitespace().last().unwrap().parse().unwrap();
        assert!((f - 0.5).abs() < 1e-3, "{b}: {t}");
    }
    // A^-2 itself has poles on the surface: samples there overflow, and are counted. Each
    // backend counts its own samples: f32 cosine sums cancel to zero at more lattice points
    // than the CPU's f64 does, so only the CPU's count is pinned.
    let dir = setup(&format!("{P}[model]\nphi = \"A^-2\"\n"));
    let args = ["analyze", "m.toml", "--volume-fraction", "0.5", "--res", "32"];
    refused_on_every_backend(dir.path(), &args, &["of 35937 samples are not finite numbers"]);
    let o = cand_in(dir.path(), &[&args[..], &["--backend", "cpu"]].concat());
    assert_refused(&o, &["36 of 35937 samples are not finite numbers"]);
}

#[test]
fn the_sodalite_cell_holds_the_twelve_t_sites_of_im3m() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig12_sodalite.toml");
    let dir = tempfile::tempdir().unwrap();
    for b in backends() {
        let o = cand_in(
            dir.path(),
            &[
                "atoms",
                model.to_str().unwrap(),
                "--cells",
                "1",
                "-o",
                "s.xyz",
                "--backend",
                b,
            ],
        );
        let t = text(&o);
        assert!(o.status.success(), "{b}: {t}");
        assert!(t.contains("Im-3m (No. 229)"), "{b}: {t}");
        assert!(t.contains("basis: 12 sites per cell (12 Si)"), "{b}: {t}");
        // Both periods are reported: the sites' and the functions' (X2 repeats every 2 cells).
        assert!(
            t.contains("cell: 8.8700 × 8.8700 × 8.8700 Å, the period of the sites"),
            "{b}: {t}"
        );
        assert!(t.contains("common period in whole model cells is 2×2×2"), "{b}: {t}");
        assert!(t.contains("a primitive cell holds 6 sites"), "{b}: {t}");
        let xyz = std::fs::read_to_string(dir.path().join("s.xyz")).unwrap();
        let mut lines = xyz.lines();
        assert_eq!(lines.next(), Some("12"));
        assert!(
            lines
                .next()
                .unwrap()
                .starts_with("Lattice=\"8.87000000 0.00000000 0.00000000 0.00000000 8.87000000"),
            "{xyz}"
        );
        assert_eq!(lines.filter(|l| l.starts_with("Si ")).count(), 12);
    }
}

#[test]
fn non_finite_samples_are_refused_alike_on_both_backends() {
    // A pole everywhere (x / 0, a negative power of zero, 0 / 0), and one that a max does not
    // hide: the CPU's f64 gives ±∞ or NaN, the device the same IEEE values (WGSL alone
    // promises nothing for x / 0), and the host counts them for either backend.
    for phi in ["1 / (A - A)", "(A - A)^-2", "(A - A) / (A - A)", "max(1 / (A - A), A)"] {
        let dir = setup(&format!("{P}[model]\nphi = \"{phi}\"\n"));
        let needles = ["samples are not finite numbers", "a division by zero", "change `phi`"];
        let all = ["4096 of 4096 samples", needles[0], needles[1], needles[2]];
        refused_on_every_backend(dir.path(), &["eval", "m.toml", "--res", "16", "-o", "out/f.npy"], &all);
        refused_on_every_backend(dir.path(), &["eval", "m.toml", "--res", "16", "-o", "out/f.vti"], &all);
        refused_on_every_backend(
            dir.path(),
            &["mesh", "m.toml", "--res", "16", "-o", "out/m.stl"],
            &needles,
        );
        refused_on_every_backend(dir.path(), &["analyze", "m.toml", "--res", "16"], &needles);
        // The foci search sees every non-finite sample: each is a candidate on both backends.
        let dir = setup(&foci_model(phi));
        refused_on_every_backend(
            dir.path(),
            &["atoms", "m.toml", "--res", "16", "-o", "out/a.xyz"],
            &[
                "4096 of 4096 samples of the searched field are not finite numbers",
                "change `phi`",
            ],
        );
    }
    // 1 / A has its poles on the surface: at res 16 some lattice points hit them (more in
    // f32 than in f64, so the counts differ; the refusal does not), whichever backend meshes.
    let dir = setup(&format!("{P}[model]\nphi = \"1 / A\"\n"));
    for kind in [&[][..], &["--solid"][..]] {
        let mut args = vec!["mesh", "m.toml", "--res", "16", "-o", "out/m.ply"];
        args.extend(kind);
        refused_on_every_backend(
            dir.path(),
            &args,
            &["of 4913 samples are not finite numbers", "change `phi`"],
        );
    }
    // ∞ − ∞, ∞ · 0 and NaN + x are NaN on both backends, and ∞ + x or ∞ · x stay infinite,
    // though a WGSL compiler may assume no operand is ever ∞ or NaN and fold t − t to 0: the
    // device decides on the bits. The poles of A / x lie on the plane x = 0: 16² samples.
    for (phi, count) in [
        ("(A / x) - (A / x)", "256 of 4096"),
        ("(A / x) * 0", "256 of 4096"),
        ("0 * (1 / (A - A))", "4096 of 4096"),
        // ∞ + 1 stays ∞, so min(∞ + 1, 5) is 5 where A / x is +∞: only its −∞ and NaN
        // samples are refused.
        ("min((A / x) + 1, 5)", "48 of 4096"),
        ("(1 / (A - A)) * 2 - (1 / (A - A))", "4096 of 4096"),
    ] {
        let dir = setup(&format!("{P}[model]\nphi = \"{phi}\"\n"));
        refused_on_every_backend(
            dir.path(),
            &["eval", "m.toml", "--res", "16", "-o", "out/f.npy"],
            &[&format!("{count} samples are not finite numbers"), "change `phi`"],
        );
    }
    // min, max and the union and difference operations built on them propagate NaN on both
    // backends, so the count sees it (f64::min would drop it; WGSL's min is undefined there).
    for phi in [
        "min((A - A) / (A - A), A)",
        "max(A, (A - A) / (A - A))",
        "union_min(A, (A - A) / (A - A))",
        "union_max((A - A) / (A - A), A)",
        "difference_min(A, (A - A) / (A - A))",
        "difference_max((A - A) / (A - A), A)",
    ] {
        let dir = setup(&format!("{P}[model]\nphi = \"{phi}\"\n"));
        refused_on_every_backend(
            dir.path(),
            &["eval", "m.toml", "--res", "16", "-o", "out/f.npy"],
            &["4096 of 4096 samples are not finite numbers", "change `phi`"],
        );
    }
    // min(∞, A) is A on both backends, as IEEE 754 says: a right answer, written.
    let dir = setup(&format!("{P}[model]\nphi = \"min(1 / (A - A), A)\"\n"));
    for b in backends() {
        let o = cand_in(
            dir.path(),
            &["eval", "m.toml", "--res", "16", "-o", "out/f.npy", "--backend", b],
        );
        assert!(o.status.success(), "{b}: {}", text(&o));
    }
}

#[test]
fn a_field_non_finite_everywhere_is_refused_before_its_candidates_are_extracted() {
    // Every sample NaN: counted apart while sampling, not extracted as 200³ candidates (which
    // the device could not hold in one binding).
    let dir = setup(&foci_model("(A - A) / (A - A)"));
    refused_on_every_backend(
        dir.path(),
        &["atoms", "m.toml", "--res", "200", "-o", "out/a.xyz"],
        &[
            "8000000 of 8000000 samples of the searched field are not finite numbers",
            "change `phi`",
        ],
    );
}

#[test]
fn a_constant_offset_does_not_make_a_field_constant() {
    // ρ = ∇²φ of A·A varies by about 940 whatever constant is added to φ; the offset moves
    // no focus, so the sites are those of A·A.
    let sites = |phi: &str, b: &str| {
        let dir = setup(&foci_model(phi));
        let o = cand_in(dir.path(), &["atoms", "m.toml", "-o", "out/a.xyz", "--backend", b]);
        assert!(o.status.success(), "{phi} on {b}: {}", text(&o));
        std::fs::read_to_string(dir.path().join("out/a.xyz"))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    for b in backends() {
        assert_eq!(sites("A*A + 80000", b), sites("A*A", b), "{b}");
    }
    // An offset the search cannot take off (a surface's level) that leaves f32 too few
    // digits for ρ says so, on both backends.
    let model = foci_model("B + A*A").replace("[model]", "B = { preset = \"P\", level = 1e9 }\n[model]");
    let dir = setup(&model);
    refused_on_every_backend(
        dir.path(),
        &["atoms", "m.toml", "-o", "out/a.xyz"],
        &[
            "no more than rounding the samples of φ",
            "subtract the constant from `phi`",
            "lower --res",
        ],
    );
}

#[test]
fn a_mesh_made_in_slabs_says_its_non_finite_count_is_one_slab_s() {
    // 1 / A at res 64 in 1 MiB tiles: the mesh stops at the first slab with a pole, and the
    // count it gives is that slab's, said so, not the grid's (a device that meshes the grid
    // in one slab gives the grid's).
    let dir = setup(&format!("{P}[model]\nphi = \"1 / A\"\n"));
    let args = ["mesh", "m.toml", "--res", "64", "--tile-mib", "1", "-o", "out/m.stl"];
    refused_on_every_backend(dir.path(), &args, &["are not finite numbers", "change `phi`"]);
    for b in backends() {
        let mut all = args.to_vec();
        all.extend(["--backend", b]);
        let e = text(&cand_in(dir.path(), &all));
        let slab = e.contains("samples in x planes 0..=") && e.contains("the first slab of the mesh with any");
        assert!(slab || e.contains("of 274625 samples are"), "{b}: {e}");
        if b == "cpu" {
            assert!(slab, "{e}");
        }
    }
}

#[test]
fn the_cell_of_sampled_foci_does_not_depend_on_the_resolution() {
    // φ = B³ + B repeats every half cell; its sampled foci are as accurate as a parabola
    // through the samples, so sites one period apart differ by a fraction of a voxel, not
    // by 1e-6: odd and even grids alike give the 2 Å cell with one maximum and one minimum.
    let model = "[surfaces]\nB = { A = [1, 1, 1], H = [[2, 0, 0], [0, 2, 0], [0, 0, 2]] }\n\
                 [model]\nphi = \"B*B*B + B\"\ncell = 4\n[atoms]\nmethod = \"foci\"\nfield = \"phi\"\n\
                 species = { max = \"Si\", min = \"O\" }\n";
    let dir = setup(model);
    for b in backends() {
        for res in ["31", "32", "33", "47", "48"] {
            let o = cand_in(
                dir.path(),
                &["atoms", "m.toml", "--res", res, "-o", "out/a.xyz", "--backend", b],
            );
            let t = text(&o);
            assert!(o.status.success(), "{b} --res {res}: {t}");
            assert!(t.contains("cell: 2.0000 × 2.0000 × 2.0000 Å"), "{b} --res {res}: {t}");
            let xyz = std::fs::read_to_string(dir.path().join("out/a.xyz")).unwrap();
            assert_eq!(xyz.lines().next(), Some("2"), "{b} --res {res}: {xyz}");
        }
    }
}

#[test]
fn values_past_f32_are_refused_by_the_gpu_before_it_runs_and_computed_by_the_cpu() {
    // x − x of an x past f32's range is NaN on the device and 0 in the CPU's f64: the GPU
    // refuses such a model up front (also where coordinates grow it over many cells), `check`
    // notes it, and the CPU writes the right answer.
    for (surfaces, phi, cells) in [
        (
            "A = { preset = \"P\" }\nB = { A = [1e300], H = [[1, 0, 0]] }",
            "(B - B) + A",
            "1",
        ),
        ("A = { preset = \"P\" }", "(x^20 * 1e30) - (x^20 * 1e30) + A", "100,1,1"),
    ] {
        let dir = setup(&format!("[surfaces]\n{surfaces}\n[model]\nphi = \"{phi}\"\n"));
        let eval = |backend: &str| {
            cand_in(
                dir.path(),
                &[
                    "eval",
                    "m.toml",
                    "--cells",
                    cells,
                    "--res",
                    "4",
                    "--backend",
                    backend,
                    "-o",
                    "out/f.npy",
                ],
            )
        };
        let cpu = eval("cpu");
        assert_eq!(cpu.status.code(), Some(0), "{phi}: {}", text(&cpu));
        let (_, values) = cand_gpu::field::read_npy(&dir.path().join("out/f.npy")).unwrap();
        assert!(values.iter().all(|v| v.is_finite()), "{phi}");
        std::fs::remove_file(dir.path().join("out/f.npy")).unwrap();
        if backends().contains(&"gpu") {
            let gpu = eval("gpu");
            assert_refused(&gpu, &["past the", "of f32", "--backend cpu"]);
            assert!(listing(&dir.path().join("out")).is_empty());
        }
        if cells == "1" {
            let check = cand_in(dir.path(), &["check", "m.toml"]);
            assert_eq!(check.status.code(), Some(0), "{}", text(&check));
            assert!(
                text(&check).contains("note: `--backend gpu` would refuse"),
                "{}",
                text(&check)
            );
        }
    }
}
