//! `cand-gpu atoms`: atoms from a model's foci or loci, replicated into a supercell and written.

use super::args::{triple, Common};
use anyhow::Context as _;
use cand_gpu::atoms::write::AtomRanges;
use cand_gpu::atoms::{bonds, build, symmetry, AtomFormat, Supercell};
use cand_gpu::backend::Atoms;
use cand_gpu::estimate;
use cand_gpu::output::check_paths;
use cand_gpu::parts::PartId;
use cand_gpu::{budget, Model};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML) with an [atoms] section.
    pub file: PathBuf,
    /// Unit cells in the supercell along a, b, c: `80` means 80,80,80. The unit cell is the
    /// period of the sites (printed as `cell:`), which may be smaller than the functions'.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Output file: .xyz/.extxyz, .lmp/.data (LAMMPS), .cif, .vasp or POSCAR, .pdb.
    #[arg(long, short)]
    pub output: PathBuf,
    /// The format, when the file name does not say (a name that says another one is an error).
    #[arg(long, value_enum)]
    pub format: Option<AtomFormat>,
    /// List the bonds shorter than this (Å) and print coordination statistics.
    #[arg(long, value_name = "CUTOFF")]
    pub bonds: Option<f64>,
    /// Put an atom of this element at the midpoint of every bond (needs --bonds), e.g. O
    /// between the Si of a silicate framework.
    #[arg(long, value_name = "ELEMENT", requires = "bonds")]
    pub bridge: Option<String>,
    /// For `method = "modulation"`: also write the curves where the main surface meets the
    /// modulating one, as OBJ lines (.obj) or glTF lines (.glb), in Å.
    #[arg(long, value_name = "FILE")]
    pub curves: Option<PathBuf>,
    /// Samples per cell edge for the search of foci or loci.
    #[arg(long, default_value_t = 32)]
    pub res: u32,
    /// Compute only part I of N (numbered from 1, e.g. 3/8): the atoms of a slab of whole
    /// cell planes along a, each with the id it has in the whole file, written as a part file
    /// (-o ending in .part, after the format's extension: whole.3-of-8.xyz.part). `cand-gpu
    /// atoms-join` joins the N parts into the file that this command writes without --part,
    /// byte for byte; `cand-gpu parts --atoms` prints the commands. Every part must get the
    /// same model path, --cells, --res, --bonds, --bridge, format and --backend. Rerunning a
    /// part rewrites the same bytes.
    #[arg(long, value_name = "I/N")]
    pub part: Option<String>,
    #[command(flatten)]
    pub common: Common,
}

/// The path whose name says the format: `-o` itself, or for a part `-o` without its final
/// `.part`.
fn format_path(output: &Path, part: Option<PartId>) -> anyhow::Result<PathBuf> {
    if part.is_none() {
        return Ok(output.to_path_buf());
    }
    match output.extension() {
        Some(e) if e == "part" => Ok(output.with_extension("")),
        _ => anyhow::bail!(
            "--part writes a part file, not an atom file: give -o a name ending in .part after the format's extension, e.g. whole.3-of-8.xyz.part (`cand-gpu atoms-join` joins the parts into whole.xyz)"
        ),
    }
}

/// Refuses a `--bonds` cutoff that is not a positive length and a `--bridge` that is not an
/// element.
pub fn check_bonds(bonds: Option<f64>, bridge: Option<&str>) -> anyhow::Result<()> {
    if let Some(cutoff) = bonds {
        anyhow::ensure!(
            cutoff.is_finite() && cutoff > 0.0,
            "--bonds takes a positive cutoff in Å, not {cutoff}"
        );
    }
    if let Some(b) = bridge {
        anyhow::ensure!(
            cand_gpu::model::file::is_element(b),
            "--bridge takes an element symbol such as O, not `{b}`"
        );
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let part = args.part.as_deref().map(str::parse::<PartId>).transpose()?;
    match part {
        // A scheduler's log says which part failed, and why.
        Some(p) => {
            let output = args.output.clone();
            run_part(args, part).with_context(|| format!("part {p} (`{}`) failed", output.display()))
        }
        None => run_part(args, None),
    }
}

/// `atoms`, whole or part `part`.
fn run_part(args: Args, part: Option<PartId>) -> anyhow::Result<()> {
    let t0 = Instant::now();
    if part.is_some() && args.curves.is_some() {
        anyhow::bail!(
            "--curves writes one small file that does not depend on --cells: write it in a run without --part, e.g. `cand-gpu atoms {} --cells 1 --curves {} -o cell.xyz`",
            args.file.display(),
            args.curves.as_ref().map_or(String::new(), |c| c.display().to_string())
        );
    }
    let planes = part
        .map(|p| cand_gpu::atoms::parts::part_planes(args.cells, p))
        .transpose()?;
    if part.is_some() {
        cand_gpu::atoms::parts::check_part_path(&args.output)?;
    }
    // The plans count the atoms of this run: the part's planes, or all of them.
    let run_cells = match &planes {
        Some(p) => [(p.end - p.start) as u32, args.cells[1], args.cells[2]],
        None => args.cells,
    };
    let mut outputs = vec![("-o", args.output.as_path())];
    if let Some(curves) = &args.curves {
        cand_gpu::atoms::write_curves::check_curve_path(curves)?;
        outputs.insert(0, ("--curves", curves.as_path()));
    }
    check_paths(&[("the model file", &args.file)], &outputs)?;
    let named_path = format_path(&args.output, part)?;
    let format = match (args.format, AtomFormat::from_path(&named_path)) {
        (Some(f), Ok(named)) if f != named => anyhow::bail!(
            "`{}` names the {} format but --format asks for {}: give the file a name that matches, or leave --format out",
            args.output.display(),
            named.name(),
            f.name()
        ),
        (Some(f), _) => f,
        (None, Err(_)) if part.is_some() => anyhow::bail!(
            "cannot tell the atom format of `{}` from its name: put the format's extension before .part (.xyz/.extxyz, .lmp/.data, .cif, .vasp, .pdb: whole.3-of-8.xyz.part), or give --format",
            args.output.display()
        ),
        (None, named) => named?,
    };
    check_bonds(args.bonds, args.bridge.as_deref())?;
    let paths: Vec<&Path> = outputs.iter().map(|&(_, p)| p).collect();
    let limits = args.common.limits(&paths);
    let model = Model::load(&args.file)?;
    // The search's grid spans the functions' common period (up to 8 cells an axis), read from
    // the surfaces' terms before anything is sampled.
    let search_cost = estimate::search_cost(&model, args.res)?;
    estimate::atom_search(&search_cost, run_cells, format).check(&limits)?;
    // Convolutions become cosine sums, so the search sees only pointwise fields.
    let model = cand_gpu::spectral::lower(&model)?;
    let search = super::backend::backend(&args.common, &model, search_cost.samples)?;
    let (mut crystal, report) = build::crystal_on(&model, args.res, search.as_ref())?;
    // Before the neighbour search and the supercell: bonds from the cutoff and the density of
    // sites, atoms from the basis and --cells.
    estimate::atoms(&crystal, args.bonds, args.bridge.is_some(), run_cells, format).check(&limits)?;
    let mut err = std::io::stderr().lock();
    if !args.common.quiet {
        for line in &report.classes {
            writeln!(err, "{line}")?;
        }
    }
    if let Some(cutoff) = args.bonds {
        // The estimate can be passed (sites that cluster); the list stops at the memory limit.
        let list = bonds::neighbours_at_most(&crystal, cutoff, limits.memory.bytes / budget::BOND_BYTES)?;
        if !args.common.quiet {
            for line in bonds::summary(&crystal, &list) {
                writeln!(err, "{line}")?;
            }
        }
        if let Some(species) = &args.bridge {
            crystal = bonds::bridge(&crystal, &list, species);
        }
    }
    if let Some(path) = &args.curves {
        anyhow::ensure!(
            matches!(model.atoms, Some(cand_gpu::model::AtomsSpec::Modulation { .. })),
            "--curves needs `method = \"modulation\"` in [atoms]"
        );
        cand_gpu::atoms::write_curves::write_curves(path, &report.curves, model.cell)?;
    }
    let t_search = t0.elapsed();
    let cell = Supercell::new(&crystal, args.cells);
    if !args.common.quiet {
        match symmetry::space_group(&crystal, 1e-3) {
            Some(g) => writeln!(err, "space group of the basis: {} (No. {})", g.symbol, g.number)?,
            None => writeln!(err, "space group of the basis: not found")?,
        }
        let counts: Vec<String> = crystal
            .kinds
            .iter()
            .zip(crystal.counts())
            .map(|(k, n)| format!("{n} {k}"))
            .collect();
        writeln!(
            err,
            "basis: {} sites per cell ({})",
            crystal.sites.len(),
            counts.join(", ")
        )?;
        writeln!(err, "{}", report.cell_line(&crystal))?;
    }
    let comment = format!(
        "cand-gpu atoms {} --cells {}",
        args.file.display(),
        args.cells.map(|c| c.to_string()).join(",")
    );
    // The supercell is a job of its own: a large one may want the GPU that a small search
    // did not start. A part decides by the whole supercell, as the run without --part does,
    // so that its atoms are computed where that run computes them.
    let search_on_gpu = search.engine().is_some();
    let replicate = match search_on_gpu {
        true => search,
        false => super::backend::backend(&args.common, &model, cell.len())?,
    };
    let mut kernel = match replicate.supercell(&cell)? {
        Atoms::Batches(ranges) => Some(ranges),
        Atoms::FromIndices { why } => {
            if let (Some(why), false) = (why, args.common.quiet) {
                writeln!(err, "replicating on the CPU: {why}")?;
            }
            None
        }
    };
    match (part, &mut kernel) {
        (None, Some(k)) => {
            let mut atoms = k.range(0..cell.len())?;
            cand_gpu::atoms::write::write_file_from(&args.output, Some(format), &cell, &comment, Some(&mut *atoms))?
        }
        (None, None) => cand_gpu::atoms::write::write_file(&args.output, Some(format), &cell, &comment)?,
        (Some(part), kernel) => {
            let on = |gpu: bool| if gpu { "the GPU" } else { "the CPU" };
            let made_by = format!(
                "cand-gpu {}, search on {}, positions on {}",
                env!("CARGO_PKG_VERSION"),
                on(search_on_gpu),
                on(kernel.is_some())
            );
            let source = kernel.as_mut().map(|r| r.as_mut() as &mut dyn AtomRanges);
            let atoms =
                cand_gpu::atoms::parts::write_part_file(&args.output, format, &cell, &comment, part, &made_by, source)?;
            if !args.common.quiet {
                let planes = planes.clone().unwrap_or_default();
                writeln!(
                    err,
                    "wrote {}: part {part}, {atoms} of the {} atoms ({}, cell planes {}..{} of {} along a) in {:.2} s",
                    args.output.display(),
                    cell.len(),
                    format.name(),
                    planes.start,
                    planes.end,
                    args.cells[0],
                    t0.elapsed().as_secs_f64()
                )?;
            }
        }
    }
    if !args.common.quiet && part.is_none() {
        writeln!(
            err,
            "wrote {}: {} atoms ({}) in {:.2} s",
            args.output.display(),
            cell.len(),
            format.name(),
            t0.elapsed().as_secs_f64()
        )?;
    }
    if args.common.verbose {
        writeln!(
            err,
            "  search {:.3} s, write {:.3} s, on {}",
            t_search.as_secs_f64(),
            (t0.elapsed() - t_search).as_secs_f64(),
            replicate.name()
        )?;
    }
    Ok(())
}
