//! `cand-gpu atoms`: atoms from a model's foci or loci, replicated into a supercell and written.

use super::args::{triple, Common};
use cand_gpu::atoms::{bonds, build, symmetry, AtomFormat, Supercell};
use cand_gpu::gpu::{GpuError, GpuFoci, GpuSupercell};
use cand_gpu::output::check_paths;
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
    #[command(flatten)]
    pub common: Common,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut outputs = vec![("-o", args.output.as_path())];
    if let Some(curves) = &args.curves {
        cand_gpu::atoms::write_curves::check_curve_path(curves)?;
        outputs.insert(0, ("--curves", curves.as_path()));
    }
    check_paths(&[("the model file", &args.file)], &outputs)?;
    let format = match (args.format, AtomFormat::from_path(&args.output)) {
        (Some(f), Ok(named)) if f != named => anyhow::bail!(
            "`{}` names the {} format but --format asks for {}: give the file a name that matches, or leave --format out",
            args.output.display(),
            named.name(),
            f.name()
        ),
        (Some(f), _) => f,
        (None, named) => named?,
    };
    if let Some(cutoff) = args.bonds {
        anyhow::ensure!(
            cutoff.is_finite() && cutoff > 0.0,
            "--bonds takes a positive cutoff in Å, not {cutoff}"
        );
    }
    if let Some(b) = &args.bridge {
        anyhow::ensure!(
            cand_gpu::model::file::is_element(b),
            "--bridge takes an element symbol such as O, not `{b}`"
        );
    }
    let paths: Vec<&Path> = outputs.iter().map(|&(_, p)| p).collect();
    let limits = args.common.limits(&paths);
    let model = Model::load(&args.file)?;
    // The search's grid spans the functions' common period (up to 8 cells an axis), read from
    // the surfaces' terms before anything is sampled.
    let search_cost = budget::search_cost(&model, args.res)?;
    budget::atom_search(&search_cost, args.cells, format).check(&limits)?;
    // Convolutions become cosine sums, so the search sees only pointwise fields.
    let model = cand_gpu::spectral::lower(&model)?;
    let engine = super::backend::compute_engine(&args.common, &model, search_cost.samples)?;
    let (mut crystal, report) = match &engine {
        Some(e) => {
            let search = GpuFoci::new(e)?;
            build::crystal_with(&model, args.res, &|m, f, r| Ok(search.foci(m, f, r)?))?
        }
        None => build::crystal(&model, args.res)?,
    };
    // Before the neighbour search and the supercell: bonds from the cutoff and the density of
    // sites, atoms from the basis and --cells.
    budget::atoms(&crystal, args.bonds, args.bridge.is_some(), args.cells, format).check(&limits)?;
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
    // did not start.
    let engine = match engine {
        Some(e) => Some(e),
        None => super::backend::compute_engine(&args.common, &model, cell.len() as u64)?,
    };
    let kernel = engine.as_ref().map(GpuSupercell::new).transpose()?;
    match kernel.as_ref().map(|k| k.stream(&cell, 0)) {
        Some(Ok(mut atoms)) => {
            cand_gpu::atoms::write::write_file_from(&args.output, Some(format), &cell, &comment, Some(&mut atoms))?
        }
        // A basis or an atom count beyond the kernel's limits (its uniform arrays, u32
        // indices) is replicated by the CPU path, which has none; say so.
        Some(Err(e @ GpuError::TooLarge { .. })) => {
            if !args.common.quiet {
                writeln!(err, "replicating on the CPU: {e}")?;
            }
            cand_gpu::atoms::write::write_file(&args.output, Some(format), &cell, &comment)?
        }
        Some(Err(e)) => return Err(e.into()),
        None => cand_gpu::atoms::write::write_file(&args.output, Some(format), &cell, &comment)?,
    }
    if !args.common.quiet {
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
            engine
                .as_ref()
                .map_or("the CPU".to_string(), |e| e.adapter_info().name.clone())
        )?;
    }
    Ok(())
}
