//! `cand-gpu parts --mesh`: one `mesh --part I/N` command a line, each part's planes, memory and
//! disk on stderr, then the `mesh-join` that welds the parts into the whole mesh.

use super::parts_args::{absolute, exe, print_join, shell_word, triple_text, Args};
use anyhow::bail;
use cand_gpu::budget::{self, human, Limits};
use cand_gpu::estimate;
use cand_gpu::mesh::parts::part_path;
use cand_gpu::mesh::{MeshFormat, MESH_BYTES_PER_SAMPLE};
use cand_gpu::parts::{split, PartId};
use cand_gpu::Domain;
use std::io::Write;

/// Bytes of a part's PLY per vertex (six floats and the key) and per triangle.
const PART_VERTEX_BYTES: u64 = 32;
const PART_TRIANGLE_BYTES: u64 = 13;

pub fn run(args: Args) -> anyhow::Result<()> {
    MeshFormat::from_path(&args.output)?;
    if args.parts == 0 {
        bail!("--parts 0: a job has at least one part: give --parts N with N ≥ 1");
    }
    // The options that define the job are parts'; every part must get the same.
    for o in &args.mesh_options {
        let flag = o.split('=').next().unwrap_or(o);
        if [
            "--part",
            "-o",
            "--output",
            "--cells",
            "--res",
            "--tile-mib",
            "-q",
            "--quiet",
        ]
        .contains(&flag)
        {
            bail!("`{o}` after `--`: `parts` gives every part its own {flag}; give --cells, --res and --tile-mib before `--`");
        }
    }
    let res = args.res.unwrap_or([64; 3]);
    let domain = Domain::new(args.cells, res)?;
    let planes = domain.shape()[0];
    if args.parts as u64 > planes {
        bail!(
            "--parts {}: the domain has {planes} planes of cubes along x: give at most {planes} parts, or more --cells or --res",
            args.parts
        );
    }
    let caps = args
        .mesh_options
        .iter()
        .any(|o| o == "--solid" || o.starts_with("--sheet"));
    let tile_samples = budget::samples_in_mib(args.tile_mib, MESH_BYTES_PER_SAMPLE);
    let limits = Limits::new(args.max_memory, None, &[]);
    // Every part holds what one run holds (a slab at a time), and writes its share of the mesh.
    let plan = estimate::mesh(&domain, tile_samples, caps);
    plan.check(&limits)?;
    let whole = budget::mesh_estimate(&domain, caps);
    let output = absolute(&args.output);
    let mut base = vec![
        shell_word(&exe()),
        "mesh".into(),
        shell_word(&absolute(&args.file).display().to_string()),
        format!("--cells {}", triple_text(args.cells)),
        format!("--res {}", triple_text(res)),
        format!("--tile-mib {}", args.tile_mib),
    ];
    base.extend(args.mesh_options.iter().map(|o| shell_word(o)));
    let base = base.join(" ");
    eprintln!(
        "{}: {planes} planes of cubes along x ({domain}); each part meshes whole planes",
        output.display()
    );
    let mut out = std::io::stdout().lock();
    let count = args.parts;
    for index in 1..=count {
        let part = PartId { index, count };
        let range = split(planes, part).expect("at most as many parts as planes");
        let share = |n: u64| (n as u128 * (range.end - range.start) as u128).div_ceil(planes as u128) as u64;
        let disk = share(whole.vertices) * PART_VERTEX_BYTES + share(whole.triangles) * PART_TRIANGLE_BYTES;
        let path = part_path(&output, part);
        writeln!(
            out,
            "{base} --part {part} -o {} -q",
            shell_word(&path.display().to_string())
        )?;
        eprintln!(
            "part {part}: planes {}..{}, memory about {}, disk about {}",
            range.start,
            range.end,
            human(plan.memory_bytes()),
            human(disk)
        );
    }
    print_join(
        "mesh-join",
        &part_path(&output, PartId { index: 1, count }),
        count,
        &output,
    );
    Ok(())
}
