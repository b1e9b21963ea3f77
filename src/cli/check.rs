//! `cand-gpu check`: validate a model file.

use cand_gpu::Model;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
}

/// Loads the model as `eval` does, lowering included, so that `check` refuses what a run
/// would refuse; where only the GPU would refuse it, a note says so.
pub fn run(args: Args) -> anyhow::Result<()> {
    let model = Model::load(&args.file)?;
    let lowered = cand_gpu::spectral::lower(&model)?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}: ok", args.file.display())?;
    write!(out, "{}", model.summary())?;
    if let Err(e) = cand_gpu::gpu::check_portable(&lowered.field(), &lowered.surfaces) {
        writeln!(
            out,
            "note: `--backend gpu` would refuse this model; the CPU samples it, as `--backend auto` does: {e}"
        )?;
    }
    Ok(())
}
