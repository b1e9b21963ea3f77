//! The `cand-gpu` command line: one module per subcommand; `main.rs` only dispatches.

mod analyze;
mod args;
mod atoms;
mod atoms_join;
mod backend;
mod bench;
mod bench_mesh;
mod bench_render;
mod check;
mod check_store;
mod eval;
mod eval_args;
mod eval_zarr;
mod fit;
mod info;
mod mesh;
mod mesh_join;
mod parts;
mod parts_args;
mod parts_mesh;
mod presets;
mod progress;
mod refine;
mod render;
mod tile;
mod timing;

use clap::{Parser, Subcommand};

/// Periodic surfaces for computer-aided nano design: sample, mesh, place atoms, render.
///
/// A model file (TOML) names periodic surfaces and combines them with the operations of
/// the periodic surface model (union, difference, xor, intersection, modulation,
/// convolution). Start with `cand-gpu presets`, then `cand-gpu check examples/gyroid.toml`
/// and `cand-gpu eval examples/gyroid.toml -o gyroid.npy`.
#[derive(Parser, Debug)]
#[command(name = "cand-gpu", version, about, long_about, max_term_width = 100)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// List the built-in surfaces: names, closed forms and term counts.
    Presets(presets::Args),
    /// Validate a model file: print a summary, or every error found.
    Check(check::Args),
    /// Sample a model's field on a grid and write it (.npy, .vti, .cube, .raw, .zarr), or at points (--at).
    Eval(eval::Args),
    /// Print the commands that compute a Zarr field (or with --atoms an atom file, with --mesh a mesh) in N parts, one a line.
    Parts(parts::Args),
    /// Check that a Zarr store is complete; list missing shards and the parts to rerun.
    CheckStore(check_store::Args),
    /// Fit the K dominant Fourier terms of a sampled periodic field and write them as a model file.
    Fit(fit::Args),
    /// Refine a periodic vector towards a minimal surface: fit the cosines its symmetry allows to zero mean curvature.
    Refine(refine::Args),
    /// Place atoms at a model's foci or loci, replicate them and write the supercell.
    Atoms(atoms::Args),
    /// Join the part files of `atoms --part I/N` into the atom file one run writes, byte for byte.
    AtomsJoin(atoms_join::Args),
    /// Mesh a model's surface, solid (--solid) or sheet (--sheet T) and write it (.stl, .ply, .obj, .glb).
    Mesh(mesh::Args),
    /// Weld the parts of a mesh (`mesh --part I/N`) into the mesh one run writes (.stl, .ply, .obj, .glb).
    MeshJoin(mesh_join::Args),
    /// Measure a model's surface: area, volume fractions, surface-to-volume, Euler characteristic, genus.
    Analyze(analyze::Args),
    /// Render a model (or, with no file, the default scene) to a PNG or JPEG, offscreen.
    Render(render::Args),
    /// Map a tiling of the hyperbolic plane onto the exact P, D or G: edges (.obj, .glb) or atoms.
    Tile(tile::Args),
    /// The GPU adapters found, the one chosen, its limits and features.
    Info(info::Args),
    /// Time whole runs side by side with their baselines.
    Bench(bench::Args),
}

/// Runs the parsed command line.
///
/// # Errors
/// Whatever the subcommand reports; `main` prints it and exits non-zero.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Presets(a) => presets::run(a),
        Command::Check(a) => check::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Fit(a) => fit::run(a),
        Command::Refine(a) => refine::run(a),
        Command::Parts(a) => parts::run(a),
        Command::CheckStore(a) => check_store::run(a),
        Command::Atoms(a) => atoms::run(a),
        Command::AtomsJoin(a) => atoms_join::run(a),
        Command::Mesh(a) => mesh::run(a),
        Command::MeshJoin(a) => mesh_join::run(a),
        Command::Analyze(a) => analyze::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Info(a) => info::run(a),
        Command::Render(a) => render::run(a),
        Command::Tile(a) => tile::run(a),
    }
}
