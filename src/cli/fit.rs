//! `cand-gpu fit`: the dominant Fourier terms of a sampled periodic field, as a model file.

use super::args::triple;
use anyhow::{bail, Context};
use cand_gpu::field::{cube, cube::BOHR_ANGSTROM, read_cube, read_npy, read_vti, FieldFormat};
use cand_gpu::output::{check_paths, AtomicFile};
use cand_gpu::spectral::{self, Fit};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sampled field: .npy (float32 or float64, shape (nx, ny, nz)), .cube or .vti. Its
    /// samples tile whole periodic cells, the far end excluded (as `cand-gpu eval` writes them).
    pub field: PathBuf,
    /// How many Fourier terms to keep: the K that carry most of the field's energy.
    #[arg(long, value_name = "K")]
    pub terms: usize,
    /// Periodic cells the grid spans along x, y, z: `2` means 2,2,2.
    #[arg(long, value_parser = triple, default_value = "1", value_name = "N|N1,N2,N3")]
    pub cells: [u32; 3],
    /// The model file to write (TOML): a name ending in .toml.
    #[arg(long, short)]
    pub output: PathBuf,
    #[command(flatten)]
    pub limits: super::args::LimitArgs,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    check_paths(&[("the field", &args.field)], &[("-o", &args.output)])?;
    if !args.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        bail!(
            "cannot tell the format of `{}` from its extension: fit writes a model file, use .toml (e.g. -o fit.toml)",
            args.output.display()
        );
    }
    if args.terms == 0 {
        bail!("--terms 0 asks for no terms: give at least 1, e.g. --terms 8");
    }
    // The samples a file can hold, at most: 4 bytes each in binary formats, 2 in text (a
    // digit and a separator); for a cube file no more than its header claims (the reader
    // refuses a file whose values are not the header's count).
    if let Ok(meta) = std::fs::metadata(&args.field) {
        let samples = match FieldFormat::from_path(&args.field) {
            Ok(FieldFormat::Cube) => {
                let claimed = cube::read_cube_shape(&args.field)
                    .map_or(u64::MAX, |s| cand_gpu::budget::product(s.map(|n| n as u64)));
                claimed.min(meta.len() / 2)
            }
            _ => meta.len() / 4,
        };
        cand_gpu::estimate::fit(samples, meta.len()).check(&args.limits.limits(&[&args.output]))?;
    }
    let (shape, values, extent) = read(&args.field)?;
    let cells = args.cells.map(|c| c as usize);
    let fit = spectral::fit(&values, shape, cells, args.terms)
        .with_context(|| format!("cannot fit `{}`", args.field.display()))?;
    let cell = extent.map(|e| [0, 1, 2].map(|a| e[a] / cells[a] as f64));
    let text = model_text(&fit, &args.field, cell);
    let mut file = AtomicFile::create(&args.output)?;
    file.writer()
        .write_all(text.as_bytes())
        .map_err(|io| file.write_error(io))?;
    file.commit()?;
    println!(
        "fitted {} of {} Fourier terms to {}: relative residual {:.3e} (RMS of field − fit over RMS of field); wrote {}",
        fit.surface.terms.len(),
        fit.available,
        args.field.display(),
        fit.residual,
        args.output.display()
    );
    Ok(())
}

/// The shape, the values and, where the format records it, the grid's physical extent.
type Sampled = ([usize; 3], Vec<f32>, Option<[f64; 3]>);

fn read(path: &Path) -> anyhow::Result<Sampled> {
    // A pipe or a device has length 0 too; the readers refuse those by name.
    if std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.len() == 0) {
        bail!(
            "`{}` is empty: give a sampled field (e.g. from `cand-gpu eval model.toml -o field.npy`)",
            path.display()
        );
    }
    Ok(match FieldFormat::from_path(path)? {
        FieldFormat::Npy => {
            let (shape, values) = read_npy(path)?;
            (shape, values, None)
        }
        FieldFormat::Vti => {
            let (shape, spacing, values) = read_vti(path)?;
            (shape, values, Some([0, 1, 2].map(|a| spacing[a] * shape[a] as f64)))
        }
        FieldFormat::Cube => {
            let c = read_cube(path)?;
            let skew = (0..3).any(|a| (0..3).any(|b| a != b && c.voxel[a][b] != 0.0));
            if skew {
                bail!(
                    "`{}` has voxel axes that are not along x, y and z: a fit needs an orthogonal cell",
                    path.display()
                );
            }
            let extent = [0, 1, 2].map(|a| c.voxel[a][a] * c.shape[a] as f64 * BOHR_ANGSTROM);
            (c.shape, c.values, Some(extent))
        }
        FieldFormat::Raw => bail!(
            "`{}` is a .raw file, which does not record its shape: convert it to .npy first",
            path.display()
        ),
    })
}

/// The fit as a model file: one explicit periodic vector `fit`, and `phi = "fit"`.
fn model_text(fit: &Fit, source: &Path, cell: Option<[f64; 3]>) -> String {
    let terms = &fit.surface.terms;
    let mut s = format!(
        "# Fitted by `cand-gpu fit` to {}: {} Fourier terms, relative residual {:.3e}.\n\n[surfaces.fit]\n",
        source.display(),
        terms.len(),
        fit.residual
    );
    s.push_str(&super::args::terms_toml(terms));
    s.push_str("\n[model]\nphi = \"fit\"\n");
    if let Some(c) = cell {
        s.push_str(&format!("cell = [{:?}, {:?}, {:?}]\n", c[0], c[1], c[2]));
    }
    s
}
