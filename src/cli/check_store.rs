//! `cand-gpu check-store`: is a Zarr store complete? Lists missing shards (and the parts that
//! write them) and temporary files left by a killed writer; exit 0 when complete, 1 if not.

use anyhow::bail;
use cand_gpu::field::zarr::{self, ZarrLayout};
use cand_gpu::parts::{self, PartId};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The store (a directory ending in .zarr).
    pub store: PathBuf,
    /// The number of parts the job was cut into: the parts to rerun are named.
    #[arg(long, value_name = "N")]
    pub parts: Option<u32>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let report = zarr::inspect(&args.store)?;
    let layout = report.layout;
    let mut out = std::io::stdout().lock();
    let part_of = |slab: u64| -> anyhow::Result<Option<PartId>> {
        let Some(count) = args.parts else { return Ok(None) };
        for index in 1..=count {
            let p = PartId { index, count };
            if parts::part_slabs(&layout, p)?.contains(&slab) {
                return Ok(Some(p));
            }
        }
        Ok(None)
    };
    let mut rerun = BTreeSet::new();
    for s in &report.missing {
        match part_of(s[0])? {
            Some(p) => {
                writeln!(out, "missing {} (part {p})", ZarrLayout::shard_key(*s))?;
                rerun.insert(p.index);
            }
            None => writeln!(out, "missing {}", ZarrLayout::shard_key(*s))?,
        }
    }
    for t in &report.leftovers {
        writeln!(
            out,
            "temporary file left by a killed writer: {t} (safe to remove once no part runs)"
        )?;
    }
    let total = layout.shards();
    if report.missing.is_empty() {
        writeln!(out, "{}: complete, {total} of {total} shards", args.store.display())?;
        return Ok(());
    }
    let parts_text = if rerun.is_empty() {
        String::new()
    } else {
        let n = args.parts.unwrap_or(0);
        let list: Vec<String> = rerun.iter().map(|i| format!("{i}/{n}")).collect();
        format!("; rerun --part {}", list.join(", "))
    };
    bail!(
        "`{}` is incomplete: {} of its {total} shards are missing{parts_text}",
        args.store.display(),
        report.missing.len()
    )
}
