//! `cand-gpu parts`: cut a field job into N parts and print one `eval --part I/N` command per
//! line, for a scheduler to run anywhere (a Slurm job array, Dask, GNU parallel); with
//! `--atoms`, one `atoms --part I/N` a line and the `atoms-join` that joins them; with `--mesh`
//! (`parts_mesh.rs`), one `mesh --part I/N` a line and the `mesh-join`.

use super::args::BackendArg;
use super::eval_zarr;
use anyhow::bail;
use cand_gpu::atoms::{bonds, build, AtomFormat};
use cand_gpu::budget::{self, human, Limits};
use cand_gpu::estimate;
use cand_gpu::parts::{self, PartId};
use cand_gpu::Model;
use std::io::Write;

pub use super::parts_args::Args;
use super::parts_args::{absolute, exe, print_join, shell_word, triple_text};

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
