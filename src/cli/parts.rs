//! `cand-gpu parts`: cut a field job into N parts and print one `eval --part I/N` command per
//! line, for a scheduler to run anywhere (a Slurm job array, Dask, GNU parallel).

use super::args::{size, triple};
use super::eval_zarr;
use anyhow::bail;
use cand_gpu::budget::{human, Limits};
use cand_gpu::parts::{self, PartId};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z, as for `eval`.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Samples per cell edge, as for `eval`.
    #[arg(long, value_parser = triple, default_value = "64", value_name = "N|N1,N2,N3")]
    pub res: [u32; 3],
    /// How many parts: each is a slab of whole shards, at most one slab more than another.
    #[arg(long, value_name = "N")]
    pub parts: u32,
    /// The Zarr store the parts write (a path ending in .zarr).
    #[arg(long, short)]
    pub output: PathBuf,
    /// The tile, and so the shard, in MiB of float32 samples, as for `eval`.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    pub tile_mib: u64,
    /// Checked against each part's memory estimate, as `eval --max-memory` (default: this
    /// machine's; give the nodes' own).
    #[arg(long, value_name = "SIZE", value_parser = size)]
    pub max_memory: Option<u64>,
}

/// A word for a POSIX shell: as it is when it is plain, else in single quotes.
fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./,=:+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or(p.to_path_buf()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !cand_gpu::field::zarr::is_zarr(&args.output) {
        bail!(
            "parts write a Zarr store, and `{}` is not one: give -o a path ending in .zarr",
            args.output.display()
        );
    }
    if args.parts == 0 {
        bail!("--parts 0: a job has at least one part: give --parts N with N ≥ 1");
    }
    let job = eval_zarr::plan(&args.file, &args.output, args.cells, args.res, args.tile_mib)?;
    let limits = Limits::new(args.max_memory, None, &[]);
    let triple_text = |t: [u32; 3]| format!("{},{},{}", t[0], t[1], t[2]);
    let exe = std::env::current_exe()
        .ok()
        .filter(|p| p.is_file())
        .map_or("cand-gpu".to_string(), |p| p.display().to_string());
    let base = [
        shell_word(&exe),
        "eval".into(),
        shell_word(&absolute(&args.file).display().to_string()),
        format!("--cells {}", triple_text(args.cells)),
        format!("--res {}", triple_text(args.res)),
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
