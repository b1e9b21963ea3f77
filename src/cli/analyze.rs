//! `cand-gpu analyze`: area, volume fractions and topology of a model's surface.

use super::args::{triple, Common};
use super::backend;
use cand_gpu::mesh::curved::Rule;
use cand_gpu::mesh::Sampled;
use cand_gpu::{Domain, Model};
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
// analyze writes no file: --max-disk is not offered.
#[command(mut_arg("max_disk", |a| a.hide(true).value_parser(super::args::no_disk)))]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z: `2` means 2,2,2.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// Samples per cell edge: `128`, or one per axis.
    #[arg(long, value_parser = triple, default_value = "128", value_name = "N|N1,N2,N3")]
    pub res: [u32; 3],
    /// The level to measure, relative to the model's own level.
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        conflicts_with = "volume_fraction"
    )]
    pub level: f64,
    /// Find the level at which φ ≤ level fills this fraction of the domain (bisection), print
    /// it, and measure there.
    #[arg(long, value_name = "F")]
    pub volume_fraction: Option<f64>,
    /// Also compute the smooth surface's area to about 1e-6 relative, with its estimated
    /// error: each mesh triangle is mapped onto φ = level and integrated by a degree-5 rule
    /// over its four halves (the error estimate is the whole triangle's rule against them).
    /// Takes about five times as long as the curvature alone; --res 32 is usually enough.
    #[arg(long)]
    pub precise: bool,
    #[command(flatten)]
    pub common: Common,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let domain = Domain::new(args.cells, args.res)?;
    let volume_fraction = args.volume_fraction.is_some();
    let limits = args.common.limits(&[]);
    cand_gpu::estimate::analyze(&domain, volume_fraction).check(&limits)?;
    let model = cand_gpu::spectral::lower(&Model::load(&args.file)?)?;
    // The mesh was estimated; it is counted exactly before it is made.
    // Every step of a bisection meshes the solid; on a GPU engine those meshes are made and
    // measured on the device.
    let on = backend::backend(&args.common, &model, domain.len())?;
    let sampled = Sampled::on(&model, domain, on)?.with_check(Box::new(move |m| {
        cand_gpu::estimate::analyze_counted(&domain, volume_fraction, m).check(&limits)
    }));
    let mut out = std::io::stdout().lock();
    let level = match args.volume_fraction {
        Some(f) => {
            let level = sampled.level_for_fraction(f)?;
            writeln!(out, "level for a volume fraction of {f} below it: {level:.9}")?;
            level
        }
        None => args.level,
    };
    // One mesh of the level serves the mesh's measures and the smooth surface's.
    let rule = if args.precise { Rule::Subdivided } else { Rule::Single };
    let (a, smooth) = sampled.measure_and_smooth(level, rule)?;
    let unit = if model.cell == [1.0; 3] {
        "cell units"
    } else {
        "units of the cell"
    };
    writeln!(out, "{}: level {level}, {domain}", args.file.display())?;
    writeln!(out, "per cell ({unit}):")?;
    writeln!(out, "  surface area                   {:.6}", a.area_per_cell)?;
    writeln!(out, "  volume fraction φ ≤ level      {:.6}", a.fraction_below)?;
    writeln!(out, "  volume fraction φ ≥ level      {:.6}", a.fraction_above)?;
    writeln!(out, "  surface / volume of φ ≤ level  {:.6}", a.area_to_volume_below)?;
    writeln!(out, "  surface / volume of φ ≥ level  {:.6}", a.area_to_volume_above)?;
    writeln!(out, "  surface / volume of domain     {:.6}", a.specific_area)?;
    let cells: u64 = domain.cells.iter().map(|&c| c as u64).product();
    match &smooth {
        Ok(s) => {
            if let Some(err) = s.area_error {
                let per = cells as f64;
                writeln!(
                    out,
                    "  surface area, smooth surface   {:.9} ± {:.1e} (relative {:.1e})",
                    s.area / per,
                    err / per,
                    err / s.area
                )?;
            }
            writeln!(out, "  rms mean curvature             {}", number(s.rms_mean_curvature))?;
            writeln!(out, "  max mean curvature             {}", number(s.max_mean_curvature))?;
        }
        Err(e) => writeln!(out, "  curvature: not computed: {e}")?,
    }
    match a.topology {
        Some(t) => {
            writeln!(out, "periodic surface (opposite faces of the domain identified):")?;
            writeln!(
                out,
                "  χ = V − E + F = {} − {} + {} = {}",
                t.vertices, t.edges, t.faces, t.euler
            )?;
            writeln!(
                out,
                "  {} component{}, genus {}; χ per cell {}{}",
                t.components,
                if t.components == 1 { "" } else { "s" },
                t.genus,
                t.euler as f64 / cells as f64,
                if t.closed {
                    ""
                } else {
                    "; NOT closed: some edges lie in other than two triangles (raise --res)"
                }
            )?;
        }
        None => writeln!(out, "topology: not computed, the field is not periodic over the domain")?,
    }
    if let Ok(s) = &smooth {
        writeln!(
            out,
            "  Gauss–Bonnet: ∫K dA / 2π = {:.4} over the domain, {:.4} per cell",
            s.gauss_bonnet_chi,
            s.gauss_bonnet_chi / cells as f64
        )?;
    }
    Ok(())
}

/// Six decimals in the usual range, otherwise four significant digits with an exponent, so
/// that the 1e-9 curvatures of exact surfaces still show.
fn number(v: f64) -> String {
    if v == 0.0 || (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.6}")
    } else {
        format!("{v:.3e}")
    }
}
