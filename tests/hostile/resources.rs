//! Jobs too big for the machine: refused up front, with the estimate and the flag, or, for a
//! mesh whose exact size is known only once the samples exist, refused after sampling with its
//! exact count, before the mesh is allocated.
//!
//! Every refusal exits 1 and names the estimate ("needs about …"), the limit ("over the limit
//! of …") and the flag that changes it, and leaves the output directory empty. Each test also
//! shows the flag working both ways: a small job the default limits accept is refused under a
//! tiny `--max-memory`. A smooth surface's mesh is planned near its size, not at the grid's
//! worst case, so a job that fits is not refused.

use super::{assert_refused, cand_in, listing, text, write};
use std::path::{Path, PathBuf};

const GYROID: &str = "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n";

const BCC: &str = "[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\ncell = [2.87, 2.87, 2.87]\n\
                   [atoms]\nmethod = \"foci\"\nfield = \"laplacian\"\nspecies = { max = \"Fe\", min = \"Fe\" }\n";

/// A scratch directory with `model.toml` holding `model`, and an empty `out/` for outputs.
fn setup(model: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "model.toml", model);
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    (dir, out)
}

/// Runs `args` (on the CPU) and asserts a clean refusal by `flag` that names the estimate and
/// the limit and every one of `needles`, with nothing left in `out`.
#[track_caller]
fn refused(dir: &Path, out: &Path, args: &[&str], flag: &str, needles: &[&str]) {
    let o = cand_in(dir, &[args, &["--backend", "cpu"]].concat());
    let mut all = vec!["needs ", "over the limit of", flag];
    all.extend_from_slice(needles);
    assert_refused(&o, &all);
    assert_eq!(listing(out), Vec::<String>::new(), "left behind after:\n{}", text(&o));
}

/// Runs a small job `args` (on the CPU): it succeeds with the default limits and is refused
/// with `--max-memory 1K`, leaving nothing behind then.
#[track_caller]
fn small_job_follows_the_flag(dir: &Path, out: &Path, args: &[&str]) {
    let cpu = [args, &["--backend", "cpu"]].concat();
    let o = cand_in(dir, &cpu);
    assert_eq!(
        o.status.code(),
        Some(0),
        "the default limits refuse a small job:\n{}",
        text(&o)
    );
    for name in listing(out) {
        std::fs::remove_file(out.join(name)).unwrap();
    }
    refused(
        dir,
        out,
        &[args, &["--max-memory", "1K"]].concat(),
        "--max-memory",
        &["limit of 1.0 KiB (set by --max-memory)"],
    );
}

#[test]
fn analyze_of_a_huge_grid_is_refused_before_it_samples() {
    // Aborted with "memory allocation of 1049067596804 bytes failed".
    let (dir, out) = setup(GYROID);
    refused(
        dir.path(),
        &out,
        &["analyze", "model.toml", "--cells", "100", "--res", "64"],
        "--max-memory",
        &[
            "`analyze` needs about",
            "262,266,899,201 lattice points",
            "triangles (estimated; counted exactly after sampling)",
        ],
    );
    small_job_follows_the_flag(dir.path(), &out, &["analyze", "model.toml", "--res", "16"]);
}

#[test]
fn atoms_of_a_huge_supercell_are_refused_before_the_file() {
    // Aborted and left a temporary file.
    let (dir, out) = setup(BCC);
    refused(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--cells", "100000", "-o", "out/a.xyz"],
        "--max-memory",
        &["`atoms` needs about", "one atom a cell, at least", "or --cells"],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--cells", "2", "-o", "out/a.xyz"],
    );
}

#[test]
fn atoms_with_an_absurd_bond_cutoff_are_refused_before_the_search() {
    // Ran past 60 s with 2.3 GB resident; `render --bonds` already refused the same cutoff.
    let (dir, out) = setup(BCC);
    refused(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--bonds", "1e9", "-o", "out/a.xyz"],
        "--max-memory",
        &[
            "needs more than 16.0 EiB",
            "bonds (estimated from the cutoff and the density of sites)",
        ],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--bonds", "2.6", "-o", "out/a.xyz"],
    );
}

#[test]
fn atoms_with_a_huge_search_grid_are_refused() {
    let (dir, out) = setup(BCC);
    refused(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--res", "100000", "-o", "out/a.xyz"],
        "--max-memory",
        &["search samples", "lower --res"],
    );
}

#[test]
fn render_of_a_huge_lattice_is_refused_before_the_scene() {
    // Ran until killed while memory grew.
    let (dir, out) = setup(BCC);
    refused(
        dir.path(),
        &out,
        &["render", "model.toml", "--cells", "100000", "-o", "out/r.png"],
        "--max-memory",
        &["`render` needs about", "100,000 lattice cells along the longest edge"],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &[
            "render",
            "model.toml",
            "--cells",
            "1",
            "--res",
            "8",
            "--size",
            "32x24",
            "-o",
            "out/r.png",
        ],
    );
}

#[test]
fn render_of_a_huge_surface_repeat_is_refused_before_the_scene() {
    // Ran until killed while memory grew.
    let (dir, out) = setup(BCC);
    refused(
        dir.path(),
        &out,
        &["render", "model.toml", "--surface-cells", "100000", "-o", "out/r.png"],
        "--max-memory",
        &["1,000,000,000,000,000 surface copies", "--surface-cells"],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &[
            "render",
            "model.toml",
            "--cells",
            "1",
            "--surface-cells",
            "2",
            "--res",
            "8",
            "--size",
            "32x24",
            "-o",
            "out/r.png",
        ],
    );
}

#[test]
fn render_of_a_huge_surface_mesh_is_refused() {
    let (dir, out) = setup(GYROID);
    refused(
        dir.path(),
        &out,
        &["render", "model.toml", "--cells", "1000", "-o", "out/r.png"],
        "--max-memory",
        &["surface triangles (estimated"],
    );
}

#[test]
fn eval_larger_than_the_free_disk_is_refused_up_front() {
    let (dir, out) = setup(GYROID);
    let free = cand_gpu::budget::free_space(&out).expect("the free space of a temporary directory");
    // Cells of 64³ float32 samples (1 MiB each) until the file is twice the free space.
    let cells = ((2 * free) as f64 / (1 << 20) as f64).cbrt().ceil().max(1.0) as u64;
    assert!(
        cells * 64 <= 1 << 16,
        "the free disk ({free} bytes) is beyond what a domain can fill"
    );
    let cells = cells.to_string();
    refused(
        dir.path(),
        &out,
        &[
            "eval",
            "model.toml",
            "--cells",
            &cells,
            "--res",
            "64",
            "-o",
            "out/f.npy",
        ],
        "--max-disk",
        &["of disk space", "the free space where", "samples × 4 B"],
    );
    // The same job with a disk limit set by hand names the flag as its origin.
    refused(
        dir.path(),
        &out,
        &[
            "eval",
            "model.toml",
            "--cells",
            "100",
            "--res",
            "64",
            "-o",
            "out/f.npy",
            "--max-disk",
            "1G",
        ],
        "--max-disk",
        &["976.6 GiB of disk space", "(set by --max-disk)"],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &["eval", "model.toml", "--res", "16", "-o", "out/f.npy"],
    );
    refused(
        dir.path(),
        &out,
        &[
            "eval",
            "model.toml",
            "--res",
            "16",
            "-o",
            "out/f.npy",
            "--max-disk",
            "1K",
        ],
        "--max-disk",
        &["limit of 1.0 KiB"],
    );
}

#[test]
fn mesh_and_fit_follow_the_memory_limit() {
    let (dir, out) = setup(GYROID);
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &["mesh", "model.toml", "--res", "16", "-o", "out/m.stl"],
    );
    let o = cand_in(
        dir.path(),
        &["eval", "model.toml", "--res", "16", "-o", "f.npy", "--backend", "cpu"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let fit = ["fit", "f.npy", "--terms", "2", "-o", "out/fit.toml"];
    let o = cand_in(dir.path(), &fit);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    std::fs::remove_file(out.join("fit.toml")).unwrap();
    let o = cand_in(dir.path(), &[&fit[..], &["--max-memory", "1K"]].concat());
    assert_refused(&o, &["`fit` needs about", "limit of 1.0 KiB", "--max-memory"]);
    assert_eq!(listing(&out), Vec::<String>::new());
}

#[test]
fn sizes_that_are_not_sizes_are_refused_with_an_example() {
    let (dir, _out) = setup(GYROID);
    for bad in ["lots", "-1G", "8X"] {
        let o = cand_in(dir.path(), &["analyze", "model.toml", &format!("--max-memory={bad}")]);
        assert_eq!(o.status.code(), Some(2), "clap's usage error:\n{}", text(&o));
        assert!(text(&o).contains("e.g. 8G or 512M"), "{}", text(&o));
    }
}

#[test]
fn a_field_file_that_claims_a_huge_grid_is_read_as_what_it_holds() {
    // Aborted with "memory allocation of 4000000000000000 bytes failed": the reader reserved
    // what the header claimed.
    let (dir, out) = setup(GYROID);
    let cube = "c\nc\n0 0 0 0\n100000 0.1 0 0\n100000 0 0.1 0\n100000 0 0 0.1\n1 2\n";
    write(dir.path(), "huge.cube", cube);
    let o = cand_in(dir.path(), &["fit", "huge.cube", "--terms", "1", "-o", "out/fit.toml"]);
    assert_refused(&o, &["huge.cube", "needs 1000000000000000 values but it holds 2"]);
    assert_eq!(listing(&out), Vec::<String>::new());
}

#[test]
fn fit_refuses_a_fifo_without_waiting_for_a_writer() {
    let (dir, out) = setup(GYROID);
    if !super::fifo(&dir.path().join("f.npy")) {
        return;
    }
    let o = cand_in(dir.path(), &["fit", "f.npy", "--terms", "2", "-o", "out/fit.toml"]);
    assert_refused(&o, &["f.npy", "not a regular file"]);
    assert_eq!(listing(&out), Vec::<String>::new());
}

#[test]
fn atoms_by_modulation_plan_their_costlier_search() {
    // The modulation search holds about a kilobyte a sample: --res 512 would need 170 GB.
    let (dir, out) = setup(GYROID);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/fig13_modulation_loci.toml");
    refused(
        dir.path(),
        &out,
        &[
            "atoms",
            model,
            "--res",
            "512",
            "-o",
            "out/a.xyz",
            "--max-memory",
            "100G",
        ],
        "--max-memory",
        &[
            "135,005,697 search samples (one cell, 512 a cell edge) × 1280 B",
            "lower --res",
        ],
    );
}

/// Planes across x: cos(2π·12x) has 24 level planes per cell, three times the triangles of the
/// estimate that plans smooth surfaces (8 per square of a cell's faces).
const PLANES: &str = "[surfaces]\nS = { A = [1], H = [[12, 0, 0]] }\n[model]\nphi = \"S\"\n";

/// What the grid's worst case (5 triangles a cube, 3 vertices a lattice point) planned for an
/// `analyze` of `res`³ samples, as the plans did before meshes were counted.
fn worst_case_analysis(res: u32) -> u64 {
    use cand_gpu::budget::{lattice_points, mesh_bound};
    use cand_gpu::estimate::{ANALYZE_TRIANGLE_BYTES, ANALYZE_VERTEX_BYTES};
    let d = cand_gpu::Domain::cube(1, res).unwrap();
    let m = mesh_bound(&d, true);
    lattice_points(&d) * 4 + m.vertices * ANALYZE_VERTEX_BYTES + m.triangles * ANALYZE_TRIANGLE_BYTES
}

#[test]
fn smooth_surfaces_run_where_the_grids_worst_case_refused() {
    let (dir, out) = setup(GYROID);
    // About 130 MiB at the worst case; the gyroid's real mesh takes a tenth of that.
    assert!(worst_case_analysis(64) > 64 << 20);
    let o = cand_in(
        dir.path(),
        &[
            "analyze",
            "model.toml",
            "--res",
            "64",
            "--max-memory",
            "64M",
            "--backend",
            "cpu",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("1 component, genus 5"), "{}", text(&o));
    // A slab mesh the same way: 3 × 5 triangles a cube of a 96³ slab was 190 MiB.
    let o = cand_in(
        dir.path(),
        &[
            "mesh",
            "model.toml",
            "--res",
            "96",
            "-o",
            "out/m.stl",
            "--max-memory",
            "64M",
            "--backend",
            "cpu",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(listing(&out), ["m.stl"]);
}

#[test]
fn a_mesh_over_the_limit_is_refused_after_sampling_with_its_exact_count() {
    let (dir, out) = setup(PLANES);
    // Planned up front at about 18 MiB, counted after sampling at 22.8 MiB.
    let o = cand_in(
        dir.path(),
        &[
            "analyze",
            "model.toml",
            "--res",
            "64",
            "--max-memory",
            "20M",
            "--backend",
            "cpu",
        ],
    );
    assert_refused(
        &o,
        &[
            "`analyze` needs about 22.8 MiB of memory, over the limit of 20.0 MiB (set by --max-memory)",
            "219,648 triangles (counted after sampling) × 66 B",
            "lower --cells or --res, or set the limit with --max-memory SIZE (e.g. --max-memory 23M)",
        ],
    );
    // The same surface as a file, slab by slab: the first slab's exact mesh is over the limit,
    // and the temporary file is gone.
    let mesh = [
        "mesh",
        "model.toml",
        "--res",
        "64",
        "-o",
        "out/m.stl",
        "--max-memory",
        "16M",
    ];
    refused(
        dir.path(),
        &out,
        &mesh,
        "--max-memory",
        &[
            "`mesh` needs about 21.0 MiB",
            "589,824 triangles of 3 slab meshes (counted after sampling, largest slab) × 12 B",
        ],
    );
    // Given the room it asks for, it runs.
    let o = cand_in(
        dir.path(),
        &[&mesh[..6], &["--max-memory", "22M", "--backend", "cpu"]].concat(),
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    std::fs::remove_file(out.join("m.stl")).unwrap();
    // A render's surface the same way.
    refused(
        dir.path(),
        &out,
        &[
            "render",
            "model.toml",
            "--res",
            "64",
            "--size",
            "32x24",
            "-o",
            "out/r.png",
            "--max-memory",
            "141M",
        ],
        "--max-memory",
        &[
            "`render` needs about",
            "surface triangles (counted after sampling; ×6 held)",
        ],
    );
}

/// Loci by intersection of P with surfaces of wavelength `l` cells: the functions' common
/// period is `l`×`l`×`l` cells, and the search samples all of it.
fn long_period_loci(l: u32) -> String {
    format!(
        "[surfaces]\nA = {{ preset = \"P\" }}\n\
         U = {{ A = [1, 1, 1, 1], H = [[1, -1, -1], [1, -1, 1], [1, 1, -1], [1, 1, 1]], P = [0, 0, 0, 0], L = [{l}, {l}, {l}, {l}] }}\n\
         V = {{ A = [1, 1, 1], H = [[2, 0, 0], [0, 2, 0], [0, 0, 2]], P = [0, 0, 0], L = [{l}, {l}, {l}] }}\n\
         [model]\nphi = \"intersection(A, U, V)\"\ncell = [8.87, 8.87, 8.87]\n\
         [atoms]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"U\", \"V\"]\nlevels = [0.0, 0.0, 0.0]\nspecies = \"Si\"\n"
    )
}

#[test]
fn loci_searches_plan_the_functions_whole_period() {
    // Accepted, then peaked at 138 MB resident: the plan counted 64³ samples of one cell, not
    // the 256³ of the 4×4×4 cells searched.
    let (dir, out) = setup(&long_period_loci(4));
    refused(
        dir.path(),
        &out,
        &[
            "atoms",
            "model.toml",
            "--res",
            "64",
            "-o",
            "out/a.xyz",
            "--max-memory",
            "30M",
        ],
        "--max-memory",
        &["16,777,216 search samples (the functions' common period of 4×4×4 cells, 64 a cell edge) × 12 B"],
    );
    small_job_follows_the_flag(
        dir.path(),
        &out,
        &["atoms", "model.toml", "--res", "8", "-o", "out/a.xyz"],
    );
}

#[test]
fn render_plans_the_search_for_its_sites() {
    // The renderer searches the sites at 32 samples a cell edge over the whole period: 256³
    // samples for a period of 8×8×8 cells, which its plan left out.
    let (dir, out) = setup(&long_period_loci(8));
    refused(
        dir.path(),
        &out,
        &[
            "render",
            "model.toml",
            "--no-surface",
            "--cells",
            "1",
            "--size",
            "32x24",
            "-o",
            "out/r.png",
            "--max-memory",
            "250M",
        ],
        "--max-memory",
        &["16,777,216 search samples (the functions' common period of 8×8×8 cells, 32 a cell edge) × 12 B"],
    );
}

#[cfg(target_os = "linux")]
#[test]
fn the_default_memory_limit_heeds_the_process_limits() {
    // A job under `ulimit -v` (or in a cgroup) was planned against physical memory, passed,
    // and was killed for memory; the default limit is now the least of them, and says which.
    let (dir, out) = setup(GYROID);
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" analyze model.toml --res 400 --backend cpu")
        .arg(env!("CARGO_BIN_EXE_cand-gpu"))
        .current_dir(dir.path())
        .env("CAND_ADAPTER", "")
        .output()
        .expect("sh runs");
    assert_refused(
        &o,
        &[
            "`analyze` needs about",
            "limit of 768.0 MiB (75% of the 1.0 GiB process limit RLIMIT_AS, `ulimit -v`)",
        ],
    );
    assert_eq!(listing(&out), Vec::<String>::new());
}

#[test]
fn a_cube_file_is_planned_by_the_grid_its_header_claims() {
    // A cube file holds 13 bytes a value; the plan counted one sample every 2 bytes and
    // refused fits 6.5 times smaller than its estimate.
    let (dir, out) = setup(GYROID);
    let o = cand_in(
        dir.path(),
        &["eval", "model.toml", "--res", "32", "-o", "f.cube", "--backend", "cpu"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let fit = ["fit", "f.cube", "--terms", "2", "-o", "out/fit.toml"];
    // 32³ samples at 80 B and the file's 0.4 MiB: about 3 MiB.
    let o = cand_in(dir.path(), &[&fit[..], &["--max-memory", "4M"]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    std::fs::remove_file(out.join("fit.toml")).unwrap();
    let o = cand_in(dir.path(), &[&fit[..], &["--max-memory", "2M"]].concat());
    assert_refused(
        &o,
        &[
            "`fit` needs about 2.9 MiB",
            "32,768 samples × 80 B",
            "file bytes (read whole)",
        ],
    );
    assert_eq!(listing(&out), Vec::<String>::new());
}

#[test]
fn analyze_writes_no_file_and_takes_no_disk_limit() {
    // --max-disk was accepted and had no effect.
    let (dir, _out) = setup(GYROID);
    let o = cand_in(dir.path(), &["analyze", "model.toml", "--res", "8", "--max-disk", "1G"]);
    assert_eq!(o.status.code(), Some(2), "a usage error:\n{}", text(&o));
    assert!(
        text(&o).contains("writes no file, so there is no disk to limit: leave --max-disk out"),
        "{}",
        text(&o)
    );
    let help = text(&cand_in(dir.path(), &["analyze", "--help"]));
    assert!(help.contains("--max-memory") && !help.contains("--max-disk"), "{help}");
    let help = text(&cand_in(dir.path(), &["mesh", "--help"]));
    assert!(help.contains("Checked by eval, atoms and render"), "{help}");
}
