//! `cand-gpu tile`: a Wythoff tiling of the hyperbolic plane mapped onto the exact P, D or G
//! (the paper's Fig. 10), written as edges (polylines) or as atoms at its vertices.

use super::args::{parse_triple, LimitArgs};
use cand_gpu::atoms::{crystal::Supercell, AtomFormat};
use cand_gpu::budget::Budget;
use cand_gpu::estimate;
use cand_gpu::exact::weierstrass::Tpms;
use cand_gpu::output::{check_paths, AtomicFile};
use cand_gpu::tiling::disk::{self, MAX_DISK_SIZE};
use cand_gpu::tiling::net::{format_sequence, rcsr_name, SHELLS};
use cand_gpu::tiling::{PeriodicNet, SurfaceMap, Wythoff};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The most points per edge: past a few hundred a polyline is finer than any renderer needs.
pub const MAX_EDGE_POINTS: usize = 1000;

/// Bytes of one OBJ vertex line (`v` and three fixed-point numbers) plus its index in an `l`
/// record, at the least; GLB stores 12.
const OBJ_POINT_BYTES: u64 = 40;

/// Bytes held per polyline point while the file is built: the point and its encoding.
const POINT_MEMORY: u64 = 24 + OBJ_POINT_BYTES;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The surface: P, D or G (the exact surfaces, in the frame of the presets of these names).
    #[arg(long)]
    pub surface: String,
    /// The tiling: {6,4}, {4,6}, r{6,4}, t{6,4}, t{4,6}, rr{6,4} or tr{6,4} (Wythoff's
    /// construction from the (2,4,6) triangle), or a dual: V4.6.4.6, V4.12.12, V6.8.8,
    /// V4.4.6.4, V4.8.12.
    #[arg(long)]
    pub tiling: String,
    /// Preset cubes along x, y, z: `2` means 2,2,2.
    #[arg(long, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: String,
    /// Output: .obj (OBJ lines) or .glb (glTF lines) for the edges; .xyz/.extxyz, .lmp/.data,
    /// .cif, .vasp or POSCAR, .pdb for atoms at the vertices.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Write the edges that reach into the box of the cells, [0, N1]×[0, N2]×[0, N3] cubes,
    /// whichever cube they belong to, instead of each edge of the periodic net once per cube:
    /// what a picture of the cells needs (`render --lines` cuts them to the box its surface is
    /// drawn in). For .obj and .glb.
    #[arg(long = "box")]
    pub whole_box: bool,
    /// Points per edge, ends included, along the image of the hyperbolic geodesic.
    #[arg(long, default_value_t = 9)]
    pub edge_points: usize,
    /// Edge of the preset cube in Å (the output's unit).
    #[arg(long, default_value_t = 10.0, value_name = "Å")]
    pub cube: f64,
    /// Element of the atoms at the vertices.
    #[arg(long, default_value = "Si")]
    pub species: String,
    /// Also draw the tiling in the Poincaré disk (Fig. 10a) into this PNG: the triangles shaded
    /// by parity, the fundamental triangle red, one tile orange.
    #[arg(long, value_name = "FILE.png")]
    pub disk: Option<PathBuf>,
    /// Side of the disk image, pixels.
    #[arg(long, default_value_t = 800, value_name = "PIXELS")]
    pub disk_size: u32,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// The surface of a name, case-insensitive.
fn surface(name: &str) -> anyhow::Result<Tpms> {
    match name.trim().to_ascii_uppercase().as_str() {
        "P" => Ok(Tpms::P),
        "D" => Ok(Tpms::D),
        "G" => Ok(Tpms::G),
        _ => anyhow::bail!("unknown surface `{name}`: the known are P, D and G"),
    }
}

/// What the output holds, from its name.
enum Output {
    Lines,
    Atoms(AtomFormat),
}

fn output_kind(path: &Path) -> anyhow::Result<Output> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if matches!(ext.as_deref(), Some("obj" | "glb")) {
        return Ok(Output::Lines);
    }
    AtomFormat::from_path(path).map(Output::Atoms).map_err(|_| {
        anyhow::anyhow!(
            "cannot tell from `{}` what to write: .obj or .glb for the edges, .xyz/.extxyz, .lmp/.data, .cif, .vasp (or POSCAR), .pdb for atoms at the vertices",
            path.display()
        )
    })
}

/// The polylines (cell units) scaled to Å: OBJ `v` and `l` records, or glTF lines (GLB).
fn write_lines(path: &Path, lines: &[Vec<[f64; 3]>], cube: f64, comment: &str) -> anyhow::Result<()> {
    let glb = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let bytes = if glb {
        cand_gpu::atoms::write_curves::glb(lines, [cube; 3])
    } else {
        let mut out = Vec::new();
        writeln!(out, "# {comment}: {} edges, Å", lines.len())?;
        for p in lines.iter().flatten() {
            writeln!(out, "v {:.6} {:.6} {:.6}", p[0] * cube, p[1] * cube, p[2] * cube)?;
        }
        let mut first = 1;
        for l in lines {
            let idx: Vec<String> = (first..first + l.len()).map(|i| i.to_string()).collect();
            writeln!(out, "l {}", idx.join(" "))?;
            first += l.len();
        }
        out
    };
    let mut file = AtomicFile::create(path)?;
    file.file()
        .write_all(&bytes)
        .map_err(|e| anyhow::anyhow!("writing `{}`: {e}", path.display()))?;
    file.commit()?;
    Ok(())
}

/// Runs `cand-gpu tile`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let surface = surface(&args.surface)?;
    let tiling = Wythoff::by_name(&args.tiling)
        .ok_or_else(|| anyhow::anyhow!("unknown tiling `{}`: the known are {}", args.tiling, Wythoff::names()))?;
    let cells = parse_triple(&args.cells).map_err(|e| anyhow::anyhow!("--cells: {e:#}"))?;
    anyhow::ensure!(
        (2..=MAX_EDGE_POINTS).contains(&args.edge_points),
        "--edge-points takes 2 to {MAX_EDGE_POINTS} (the ends included), not {}",
        args.edge_points
    );
    anyhow::ensure!(
        args.cube.is_finite() && args.cube > 0.0,
        "--cube takes a positive edge in Å, not {}",
        args.cube
    );
    anyhow::ensure!(
        cand_gpu::model::file::is_element(&args.species),
        "--species takes an element symbol such as Si, not `{}`",
        args.species
    );
    let kind = output_kind(&args.output)?;
    anyhow::ensure!(
        !args.whole_box || matches!(kind, Output::Lines),
        "--box picks the edges drawn over the cells, for .obj or .glb; `{}` takes atoms at the vertices, \
         each once: leave --box out",
        args.output.display()
    );
    let mut outputs = vec![("-o", args.output.as_path())];
    if let Some(disk) = &args.disk {
        anyhow::ensure!(
            disk.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")),
            "--disk writes a PNG: give it a .png name, not `{}`",
            disk.display()
        );
        anyhow::ensure!(
            (16..=MAX_DISK_SIZE).contains(&args.disk_size),
            "--disk-size takes 16 to {MAX_DISK_SIZE} pixels, not {}",
            args.disk_size
        );
        outputs.push(("--disk", disk.as_path()));
    }
    check_paths(&[], &outputs)?;

    // The map and one cube's tiling take milliseconds whatever the input, so the plan is
    // checked with their exact counts, before anything is replicated or written.
    let map = SurfaceMap::new(surface);
    let t = tiling.map(&map, args.edge_points);
    let cubes = cells.iter().map(|&c| u64::from(c)).fold(1u64, u64::saturating_mul);
    // With --box the cubes around the cells lend the edges that reach into them.
    let searched = match args.whole_box {
        true => cells.iter().map(|&c| u64::from(c) + 2).fold(1u64, u64::saturating_mul),
        false => cubes,
    };
    let paths: Vec<&Path> = outputs.iter().map(|&(_, p)| p).collect();
    let limits = args.limits.limits(&paths);
    let mut plan = match kind {
        Output::Lines => {
            let points = (t.edges.len() as u64)
                .saturating_mul(args.edge_points as u64)
                .saturating_mul(searched);
            Budget::new("`tile`", "lower --cells or --edge-points")
                .memory("edge points", points, POINT_MEMORY)
                .disk("edge points", points, OBJ_POINT_BYTES)
        }
        Output::Atoms(format) => {
            let atoms = (t.vertices.len() as u64).saturating_mul(cubes);
            Budget::new("`tile`", "lower --cells")
                .memory("vertices", t.vertices.len() as u64, estimate::SITE_BYTES)
                .disk("atoms", atoms, estimate::atom_bytes(format))
        }
    };
    if args.disk.is_some() {
        // The RGBA image and its RGB copy for the encoder; the PNG at most its stored rows.
        let pixels = u64::from(args.disk_size).pow(2);
        plan = plan
            .memory("disk image pixels", pixels, 7)
            .disk("disk image (at most)", pixels, 4);
    }
    plan.check(&limits)?;

    let mut err = std::io::stderr().lock();
    if !args.quiet {
        let units = map.oracle().lattice_kind().points_per_cube();
        let mut sides: Vec<usize> = t.tiles.iter().map(|f| f.sides).collect();
        sides.sort_unstable();
        sides.dedup();
        let by_sides: Vec<String> = sides
            .iter()
            .map(|&s| format!("{} {s}-gons", t.tiles.iter().filter(|f| f.sides == s).count()))
            .collect();
        writeln!(
            err,
            "{} on {surface:?}: per preset cube ({units} genus-3 unit{}, {} triangles): {} vertices, {} edges, {} tiles ({})",
            args.tiling.trim(),
            if units == 1 { "" } else { "s" },
            t.triangles,
            t.vertices.len(),
            t.edges.len(),
            t.tiles.len(),
            by_sides.join(", ")
        )?;
        let coordination = t.coordination();
        let (lo, hi) = (
            coordination.iter().min().copied().unwrap_or(0),
            coordination.iter().max().copied().unwrap_or(0),
        );
        if lo == hi {
            writeln!(err, "coordination of the net: {lo}")?;
        } else {
            writeln!(err, "coordination of the net: {lo} to {hi}")?;
        }
        let net = PeriodicNet::of(&t);
        let sequences = net.coordination_sequences(SHELLS);
        for (cs, n) in &sequences {
            let whose = if sequences.len() == 1 {
                String::new()
            } else {
                format!(" ({n} of the vertices)")
            };
            writeln!(err, "coordination sequence{whose}: {}", format_sequence(cs))?;
        }
        let group = |g: Option<cand_gpu::atoms::symmetry::SpaceGroup>| {
            g.map_or("not found".to_string(), |g| format!("{} (No. {})", g.symbol, g.number))
        };
        writeln!(err, "space group of the vertices: {}", group(t.vertex_space_group()))?;
        writeln!(
            err,
            "space group of the net (vertices and edges): {}",
            group(net.space_group())
        )?;
        match rcsr_name(surface, tiling.name(), &net) {
            Some(name) => writeln!(err, "the RCSR net {name} (its coordination sequence and space group)")?,
            None => writeln!(err, "RCSR name: not identified here")?,
        }
    }
    let (from, span) = match args.whole_box {
        true => (-1.0, cells.map(|c| u64::from(c) + 2)),
        false => (0.0, cells.map(u64::from)),
    };
    let shifts: Vec<[f64; 3]> = (0..searched)
        .map(|i| {
            let (a, b) = (span[0], span[1]);
            [i % a, i / a % b, i / (a * b)].map(|x| x as f64 + from)
        })
        .collect();
    // An edge reaches into the box when a point of it other than its ends lies there (within
    // 1e-9 of a cube edge: edges in the faces count), or both its ends do.
    let in_box = |p: &[f64; 3]| (0..3).all(|k| (-1e-9..=cells[k] as f64 + 1e-9).contains(&p[k]));
    let reaches = |l: &Vec<[f64; 3]>| {
        !args.whole_box || l[1..l.len() - 1].iter().any(in_box) || (in_box(&l[0]) && in_box(&l[l.len() - 1]))
    };
    let comment = format!(
        "cand-gpu tile --surface {surface:?} --tiling {} --cells {}{}",
        args.tiling.trim(),
        cells.map(|c| c.to_string()).join(","),
        if args.whole_box { " --box" } else { "" }
    );
    let written = match kind {
        Output::Lines => {
            let lines: Vec<Vec<[f64; 3]>> = shifts
                .iter()
                .flat_map(|s| {
                    t.edges.iter().map(move |e| {
                        e.points
                            .iter()
                            .map(|p| [0, 1, 2].map(|k| p.position[k] + s[k]))
                            .collect()
                    })
                })
                .filter(reaches)
                .collect();
            write_lines(&args.output, &lines, args.cube, &comment)?;
            format!("{} edges as lines", lines.len())
        }
        Output::Atoms(format) => {
            let crystal = t.vertex_crystal(&args.species, args.cube);
            let cell = Supercell::new(&crystal, cells);
            cand_gpu::atoms::write::write_file(&args.output, Some(format), &cell, &comment)?;
            format!("{} atoms ({})", cell.len(), format.name())
        }
    };
    if let Some(disk) = &args.disk {
        let picture = disk::draw(&tiling, args.disk_size);
        let image = cand_gpu::render::Image {
            width: picture.size,
            height: picture.size,
            rgba: picture.rgba,
            opaque: true,
        };
        image.save_png(disk)?;
        if !args.quiet {
            writeln!(
                err,
                "wrote {}: the Poincaré disk, {} pixels square",
                disk.display(),
                args.disk_size
            )?;
        }
    }
    if !args.quiet {
        writeln!(
            err,
            "wrote {}: {written} in {:.2} s",
            args.output.display(),
            t0.elapsed().as_secs_f64()
        )?;
    }
    Ok(())
}
