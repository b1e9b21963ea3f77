//! `cand-gpu parts`: cut a field job into N parts and print one `eval --part I/N` command per
//! line, for a scheduler to run anywhere (a Slurm job array, Dask, GNU parallel); with
//! `--atoms`, one `atoms --part I/N` a line and the `atoms-join` that joins them; with `--mesh`
//! (`parts_mesh.rs`), one `mesh --part I/N` a line and the `mesh-join`.

use super::args::{size, triple, BackendArg};
use super::eval_zarr;
use anyhow::bail;
use cand_gpu::atoms::{bonds, build, AtomFormat};
use cand_gpu::budget::{self, human, Limits};
use cand_gpu::estimate;
use cand_gpu::parts::{self, PartId};
use cand_gpu::Model;
use std::io::Write;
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
pub(super) fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./,=:+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

pub(super) fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or(p.to_path_buf()))
}

/// This program's path for the printed commands, or `cand-gpu`.
pub(super) fn exe() -> String {
    std::env::current_exe()
        .ok()
        .filter(|p| p.is_file())
        .map_or("cand-gpu".to_string(), |p| p.display().to_string())
}

pub(super) fn triple_text(t: [u32; 3]) -> String {
    format!("{},{},{}", t[0], t[1], t[2])
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.atoms {
        return run_atoms(args);
    }
    if args.mesh {
        return super::parts_mesh::run(args);
    }
    if !cand_gpu::field::zarr::is_zarr(&args.output) {
        bail!(
            "parts write a Zarr store, and `{}` is not one: give -o a path ending in .zarr",
            args.output.display()
        );
    }
    if args.parts == 0 {
        bail!("--parts 0: a job has at least one part: give --parts N with N ≥ 1");
    }
    let res = args.res.unwrap_or([64; 3]);
    let job = eval_zarr::plan(&args.file, &args.output, args.cells, res, args.tile_mib)?;
    let limits = Limits::new(args.max_memory, None, &[]);
    let base = [
        shell_word(&exe()),
        "eval".into(),
        shell_word(&absolute(&args.file).display().to_string()),
        format!("--cells {}", triple_text(args.cells)),
        format!("--res {}", triple_text(res)),
        format!("--tile-mib {}", args.tile_mib),
        format!("-o {}", shell_word(&absolute(&args.output).display().to_string())),
    ]
    .join(" ");
    let mut out = std::io::stdout().lock();
    let s = job.layout.shard;
    eprintln!(
        "{}: {} shards of {}×{}×{} samples in {} slabs; first, once: {base} --init",
        args.output.display(),
        job.layout.shards(),
        s[0],
        s[1],
        s[2],
        job.layout.slabs()
    );
    for index in 1..=args.parts {
        let part = PartId {
            index,
            count: args.parts,
        };
        let slabs = parts::part_slabs(&job.layout, part)?;
        let tiles = job.layout.slab_tiles(slabs.clone());
        let plan = parts::zarr_budget(&job.layout, &tiles, job.model_text.len() as u64);
        plan.check(&limits)?;
        writeln!(out, "{base} --part {part} -q")?;
        eprintln!(
            "part {part}: slabs {}..{} ({} shards), memory about {}, disk at most {}",
            slabs.start,
            slabs.end,
            tiles.len(),
            human(plan.memory_bytes()),
            human(plan.disk_bytes())
        );
    }
    Ok(())
}

/// `parts --atoms`: one `atoms --part I/N` a line, the join on stderr.
fn run_atoms(args: Args) -> anyhow::Result<()> {
    if args.parts == 0 {
        bail!("--parts 0: a job has at least one part: give --parts N with N ≥ 1");
    }
    let format = match (args.format, AtomFormat::from_path(&args.output)) {
        (Some(f), Ok(named)) if f != named => bail!(
            "`{}` names the {} format but --format asks for {}: give the file a name that matches, or leave --format out",
            args.output.display(),
            named.name(),
            f.name()
        ),
        (Some(f), _) => f,
        (None, named) => named?,
    };
    let res = match args.res {
        None => 32,
        Some([a, b, c]) if a == b && b == c => a,
        Some(r) => bail!(
            "--res {}: with --atoms it is the search's samples per cell edge, one number (e.g. --res 32)",
            triple_text(r)
        ),
    };
    super::atoms::check_bonds(args.bonds, args.bridge.as_deref())?;
    let count = args.parts;
    let first = PartId { index: 1, count };
    cand_gpu::atoms::parts::part_planes(args.cells, first)?;
    let limits = Limits::new(args.max_memory, None, &[]);
    // The basis, searched as each part searches it (on the CPU here: only its size matters).
    let model = Model::load(&args.file)?;
    let search_cost = estimate::search_cost(&model, res)?;
    let search_plan = |cells| estimate::atom_search(&search_cost, cells, format);
    search_plan(args.cells).check(&limits)?;
    let (mut crystal, _) = build::crystal(&cand_gpu::spectral::lower(&model)?, res)?;
    if let Some(cutoff) = args.bonds {
        let list = bonds::neighbours_at_most(&crystal, cutoff, limits.memory.bytes / budget::BOND_BYTES)?;
        if let Some(species) = &args.bridge {
            crystal = bonds::bridge(&crystal, &list, species);
        }
    }
    let output = absolute(&args.output);
    let mut base = vec![
        shell_word(&exe()),
        "atoms".into(),
        shell_word(&absolute(&args.file).display().to_string()),
        format!("--cells {}", triple_text(args.cells)),
        format!("--res {res}"),
        format!("--format {}", format.key()),
    ];
    if let Some(b) = args.bonds {
        base.push(format!("--bonds {b}"));
    }
    if let Some(b) = &args.bridge {
        base.push(format!("--bridge {}", shell_word(b)));
    }
    if let Some(b) = args.backend {
        let key = match b {
            BackendArg::Auto => "auto",
            BackendArg::Gpu => "gpu",
            BackendArg::Cpu => "cpu",
        };
        base.push(format!("--backend {key}"));
    }
    let base = base.join(" ");
    let sites = crystal.sites.len() as u64;
    let [c0, c1, c2] = args.cells.map(u64::from);
    eprintln!(
        "{}: {} atoms ({sites} a cell) in {c0} cell planes along a of {c1}×{c2} cells; each part searches the basis again",
        output.display(),
        sites * c0 * c1 * c2,
    );
    let mut out = std::io::stdout().lock();
    for index in 1..=count {
        let part = PartId { index, count };
        let planes = cand_gpu::atoms::parts::part_planes(args.cells, part)?;
        let cells = [(planes.end - planes.start) as u32, args.cells[1], args.cells[2]];
        let plan = estimate::atoms(&crystal, args.bonds, args.bridge.is_some(), cells, format);
        plan.check(&limits)?;
        let path = cand_gpu::atoms::parts::part_path(&output, part);
        writeln!(
            out,
            "{base} -o {} --part {part} -q",
            shell_word(&path.display().to_string())
        )?;
        eprintln!(
            "part {part}: cell planes {}..{} ({} atoms), memory about {}, disk at least {}",
            planes.start,
            planes.end,
            sites * (planes.end - planes.start) * c1 * c2,
            human(plan.memory_bytes().max(search_plan(cells).memory_bytes())),
            human(plan.disk_bytes())
        );
    }
    print_join(
        "atoms-join",
        &cand_gpu::atoms::parts::part_path(&output, first),
        count,
        &output,
    );
    Ok(())
}

/// Prints the `join` command (`atoms-join`, `mesh-join`) of `count` parts named like `first`
/// (part 1), with a glob for the index: `si.*-of-8.xyz.part`.
pub(super) fn print_join(join: &str, first: &Path, count: u32, output: &Path) {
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
