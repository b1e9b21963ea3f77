//! `cand-gpu parts`' options and the printing its field, mesh (`parts_mesh.rs`) and atom forms
//! share.

use super::args::{size, triple, BackendArg};
use cand_gpu::atoms::AtomFormat;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z, as for `eval`.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Samples per cell edge, as for `eval` (default 64); with --atoms, as for `atoms`: the
    /// search's, one number (default 32).
    #[arg(long, value_parser = triple, value_name = "N|N1,N2,N3")]
    pub res: Option<[u32; 3]>,
    /// How many parts: each is a slab of whole shards (with --atoms, of whole cell planes
    /// along a), at most one slab more than another.
    #[arg(long, value_name = "N")]
    pub parts: u32,
    /// The Zarr store the parts write (a path ending in .zarr); with --atoms, the atom file
    /// that `atoms-join` writes from the parts, which go beside it (si.xyz: si.3-of-8.xyz.part).
    #[arg(long, short)]
    pub output: PathBuf,
    /// The tile, and so the shard, in MiB of float32 samples, as for `eval`.
    #[arg(long, default_value_t = 64, value_name = "MIB", conflicts_with = "atoms")]
    pub tile_mib: u64,
    /// Print the commands of an atom file in N parts instead (`atoms --part I/N`, one a line,
    /// each a slab of whole cell planes along a), and on stderr the `atoms-join` that joins
    /// them into -o once all are done. The basis is searched here once, on the CPU, for each
    /// part's atoms and estimates.
    #[arg(long, conflicts_with = "mesh")]
    pub atoms: bool,
    /// Print the commands of a mesh in N parts instead (`mesh --part I/N`, one a line, each
    /// whole planes of cubes along x, into PLY parts beside -o: g.stl gives g.3-of-8.ply), and
    /// on stderr the `mesh-join` that welds them into -o. Options of `mesh` for every part
    /// follow `--`: `parts g.toml --mesh --res 512 --parts 8 -o g.stl -- --solid`.
    #[arg(long)]
    pub mesh: bool,
    /// With --mesh, after `--`: the options of `mesh` that every part gets (--solid, --sheet T,
    /// --side, --level, --unit).
    #[arg(last = true, requires = "mesh", value_name = "MESH OPTIONS")]
    pub mesh_options: Vec<String>,
    /// With --atoms: the format, as for `atoms`, when the name of -o does not say.
    #[arg(long, value_enum, requires = "atoms")]
    pub format: Option<AtomFormat>,
    /// With --atoms: `atoms --bonds CUTOFF` for every part.
    #[arg(long, value_name = "CUTOFF", requires = "atoms")]
    pub bonds: Option<f64>,
    /// With --atoms: `atoms --bridge ELEMENT` for every part (needs --bonds).
    #[arg(long, value_name = "ELEMENT", requires = "bonds")]
    pub bridge: Option<String>,
    /// With --atoms: `atoms --backend` for every part (every part must compute its positions
    /// where the others do: give gpu or cpu where the nodes differ).
    #[arg(long, value_enum, requires = "atoms")]
    pub backend: Option<BackendArg>,
    /// Checked against each part's memory estimate, as `eval --max-memory` (default: this
    /// machine's; give the nodes' own).
    #[arg(long, value_name = "SIZE", value_parser = size)]
    pub max_memory: Option<u64>,
}

/// A word for a POSIX shell: as it is when it is plain, else in single quotes.
pub fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./,=:+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or(p.to_path_buf()))
}

/// This program's path for the printed commands, or `cand-gpu`.
pub fn exe() -> String {
    std::env::current_exe()
        .ok()
        .filter(|p| p.is_file())
        .map_or("cand-gpu".to_string(), |p| p.display().to_string())
}

pub fn triple_text(t: [u32; 3]) -> String {
    format!("{},{},{}", t[0], t[1], t[2])
}

/// Prints the `join` command (`atoms-join`, `mesh-join`) of `count` parts named like `first`
/// (part 1), with a glob for the index: `si.*-of-8.xyz.part`.
pub fn print_join(join: &str, first: &Path, count: u32, output: &Path) {
    let name = first.display().to_string();
    let tag = format!("{:0w$}-of-{count}", 1, w = count.to_string().len());
    let (head, rest) = name.rsplit_once(&tag).unwrap_or((&name, ""));
    eprintln!(
        "then, once every part is done: {} {join} {}*{} -o {}",
        shell_word(&exe()),
        shell_word(head),
        shell_word(&format!("-of-{count}{rest}")),
        shell_word(&output.display().to_string())
    );
}
