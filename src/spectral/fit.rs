//! The inverse of sampling: the dominant Fourier terms of a sampled periodic field, as a
//! periodic surface.

use super::fft::{Complex, Fft3Planner, FftError};
use crate::model::{PeriodicSurface, Term};

/// A field's K dominant Fourier terms.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The terms, dominant first: λ = 1, h the frequency in cycles per cell, the mean (if
    /// kept) as the term at h = 0.
    pub surface: PeriodicSurface,
    /// RMS(field − fit) / RMS(field) over the samples.
    pub residual: f64,
    /// Distinct Fourier terms the grid holds, the most that could be kept.
    pub available: usize,
}

/// A field that cannot be fitted. Each variant says what is wrong and how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// K = 0.
    #[error("a fit of 0 terms is empty: ask for at least one, e.g. --terms 8")]
    NoTerms,
    /// No samples.
    #[error("the field has no samples ({}×{}×{}): give a file that holds a sampled field", .shape[0], .shape[1], .shape[2])]
    Empty {
        /// Its shape.
        shape: [usize; 3],
    },
    /// A count of cells that is zero.
    #[error("--cells must be at least 1 along every axis, not {}×{}×{}", .cells[0], .cells[1], .cells[2])]
    ZeroCells {
        /// The cells given.
        cells: [usize; 3],
    },
    /// The samples do not divide into the cells.
    #[error(
        "the grid has {samples} samples along {axis}, which do not divide into {cells} cells: --cells must divide \
         the grid along every axis (the grid is {}×{}×{})",
        .shape[0], .shape[1], .shape[2]
    )]
    CellsMismatch {
        /// "x", "y" or "z".
        axis: &'static str,
        /// Samples along it.
        samples: usize,
        /// Cells asked for along it.
        cells: usize,
        /// The grid's shape.
        shape: [usize; 3],
    },
    /// The values and the shape disagree.
    #[error("the field holds {got} values but its shape {}×{}×{} needs {expected}", .shape[0], .shape[1], .shape[2])]
    Length {
        /// Values given.
        got: usize,
        /// Values the shape needs.
        expected: usize,
        /// The shape.
        shape: [usize; 3],
    },
    /// NaN or an infinity among the samples.
    #[error("sample {index} of the field is {value}: a fit needs finite values everywhere")]
    NotFinite {
        /// Its index in C order.
        index: usize,
        /// The value.
        value: f32,
    },
    /// The field is zero everywhere.
    #[error("the field is zero everywhere: there is nothing to fit")]
    Zero,
    /// The grid includes the far end of the cell.
    #[error(
        "the last {axis} plane of the grid repeats the first: the samples include the far end of the cell, so \
         the grid is not one period; drop the last plane along {axis} (numpy: field[:-1], field[:, :-1] or \
         field[:, :, :-1]), as `cand-gpu eval` samples cells"
    )]
    Endpoint {
        /// "x", "y" or "z".
        axis: &'static str,
    },
    /// The field jumps across the grid's boundary.
    #[error(
        "the field does not repeat across the grid's {axis} boundary: its RMS step there is {wrap:.3e}, against \
         {inside:.3e} between neighbouring samples inside; a Fourier fit needs whole periodic cells, sampled \
         with the far end excluded"
    )]
    NotPeriodic {
        /// "x", "y" or "z".
        axis: &'static str,
        /// RMS difference between the last and the first plane.
        wrap: f64,
        /// RMS difference between neighbouring planes inside.
        inside: f64,
    },
    /// The field does not repeat as often as `--cells` says.
    #[error(
        "the field does not repeat {}×{}×{} times over the grid: {:.1}% of its variance is at frequencies that \
         are not whole per cell; check --cells (how many periodic cells the grid spans along x, y and z)",
        .cells[0], .cells[1], .cells[2], .fraction * 100.0
    )]
    NotRepeating {
        /// The cells given.
        cells: [usize; 3],
        /// The share of the variance off the cells' frequencies.
        fraction: f64,
    },
    /// The FFT could not run.
    #[error(transparent)]
    Fft(#[from] FftError),
}

/// Variance off the cell lattice above this share means `--cells` is wrong.
const OFF_LATTICE: f64 = 1e-2;

/// The boundary step may be this many times the RMS step inside before the field counts as
/// not periodic: generous, since a periodic field's wrap step is just one more step.
const JUMP: f64 = 8.0;

const AXES: [&str; 3] = ["x", "y", "z"];

/// The `terms` dominant Fourier terms of a field sampled on a grid of `shape` (C order, z
/// fastest) that spans `cells` periodic cells, far ends excluded.
///
/// Terms are ranked by the share of the field's energy Σ f² they carry, so the K kept give the
/// least residual of any K Fourier terms (Parseval). Frequencies are in cycles per cell: bin k
/// of an axis spanning c cells is frequency k / c, and only whole ones are kept. At a grid's
/// Nyquist frequency the sign is ambiguous; that term is written with the positive one.
///
/// # Errors
/// [`FitError`] when K = 0, the grid is empty, `cells` does not divide it, a value is not
/// finite, the field is zero, or the field does not repeat over the grid or the cells.
pub fn fit(values: &[f32], shape: [usize; 3], cells: [usize; 3], terms: usize) -> Result<Fit, FitError> {
    if terms == 0 {
        return Err(FitError::NoTerms);
    }
    if shape.contains(&0) {
        return Err(FitError::Empty { shape });
    }
    if cells.contains(&0) {
        return Err(FitError::ZeroCells { cells });
    }
    for a in 0..3 {
        if shape[a] % cells[a] != 0 {
            return Err(FitError::CellsMismatch {
                axis: AXES[a],
                samples: shape[a],
                cells: cells[a],
                shape,
            });
        }
    }
    let expected: usize = shape.iter().product();
    if values.len() != expected {
        return Err(FitError::Length {
            got: values.len(),
            expected,
            shape,
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(FitError::NotFinite { index, value });
    }
    let field: Vec<f64> = values.iter().map(|&v| v as f64).collect();
    let energy: f64 = field.iter().map(|v| v * v).sum();
    if energy == 0.0 {
        return Err(FitError::Zero);
    }
    check_boundaries(&field, shape)?;

    let plan = Fft3Planner::new().plan(shape)?;
    let mut spec = vec![Complex::default(); plan.spectrum_len()];
    plan.forward(&field, &mut spec)?;
    let n = plan.len() as f64;

    // Every distinct ±k pair once: (bin, energy it carries, whether it is its own conjugate).
    let bins = Bins::new(shape);
    let mut candidates: Vec<(usize, [i64; 3], f64, bool)> = Vec::new();
    let (mut off_lattice, mut variance) = (0.0, 0.0);
    for (i, k, own_conjugate) in bins.pairs() {
        // Σ f² = Σ |F|² / N over the full spectrum; a pair holds two conjugate bins.
        let weight = spec[i].norm_sqr() / n * if own_conjugate { 1.0 } else { 2.0 };
        if k != [0; 3] {
            variance += weight;
        }
        if (0..3).all(|a| k[a] % cells[a] as i64 == 0) {
            candidates.push((i, k, weight, own_conjugate));
        } else {
            off_lattice += weight;
        }
    }
    if variance > 0.0 && off_lattice > OFF_LATTICE * variance {
        return Err(FitError::NotRepeating {
            cells,
            fraction: off_lattice / variance,
        });
    }
    let available = candidates.len();
    // Dominant first; ties in bin order, so the output is deterministic.
    candidates.sort_by(|x, y| y.2.total_cmp(&x.2).then(x.0.cmp(&y.0)));
    let kept = &candidates[..terms.min(available)];
    let left: f64 = off_lattice + candidates[kept.len()..].iter().map(|c| c.2).sum::<f64>();
    let surface = PeriodicSurface::new(
        kept.iter()
            .map(|&(i, k, _, own_conjugate)| {
                let h = [0, 1, 2].map(|a| (k[a] / cells[a] as i64) as f64);
                let f = spec[i] / n;
                if own_conjugate {
                    Term::new(f.re, h, 0.0, 1.0)
                } else {
                    Term::new(2.0 * f.norm(), h, f.arg(), 1.0)
                }
            })
            .collect(),
    );
    Ok(Fit {
        surface,
        residual: (left.max(0.0) / energy).sqrt(),
        available,
    })
}

/// The half-spectrum's bins of one grid, each ±k pair once.
struct Bins {
    shape: [usize; 3],
}

impl Bins {
    fn new(shape: [usize; 3]) -> Self {
        Bins { shape }
    }

    /// The signed frequency of bin k of an axis of n samples (Nyquist taken as +n/2).
    fn signed(k: usize, n: usize) -> i64 {
        if 2 * k > n {
            k as i64 - n as i64
        } else {
            k as i64
        }
    }

    /// (index in the half-spectrum, signed frequency, whether the bin is its own conjugate)
    /// for one bin of every ±k pair.
    fn pairs(&self) -> impl Iterator<Item = (usize, [i64; 3], bool)> + '_ {
        let [nx, ny, nz] = self.shape;
        let nzc = nz / 2 + 1;
        (0..nx).flat_map(move |kx| {
            (0..ny).flat_map(move |ky| {
                (0..nzc).filter_map(move |kz| {
                    // The conjugate of bin (kx, ky, kz) is (−kx, −ky, −kz) modulo the shape.
                    let neg = [(nx - kx) % nx, (ny - ky) % ny, (nz - kz) % nz];
                    let conj_in_half = neg[2] < nzc;
                    let own = neg == [kx, ky, kz];
                    // Where both bins of a pair are stored (kz = 0 and the Nyquist plane), take
                    // the one with the smaller index.
                    // Stored [kx][kz][ky], as the plan keeps half-spectra (Fft3::index).
                    let index = |kx: usize, ky: usize, kz: usize| (kx * nzc + kz) * ny + ky;
                    if conj_in_half && !own && index(neg[0], neg[1], neg[2]) < index(kx, ky, kz) {
                        return None;
                    }
                    let k = [Self::signed(kx, nx), Self::signed(ky, ny), Self::signed(kz, nz)];
                    Some((index(kx, ky, kz), k, own))
                })
            })
        })
    }
}

/// Refuses grids that include the far end of the cell or that jump across their boundary.
fn check_boundaries(field: &[f64], shape: [usize; 3]) -> Result<(), FitError> {
    let stride = [shape[1] * shape[2], shape[2], 1];
    for a in 0..3 {
        let n = shape[a];
        if n < 3 {
            continue;
        }
        // RMS differences between neighbouring planes: across the boundary, inside, and the
        // first step (which tells a repeated end plane from a field constant along the axis).
        let (mut wrap, mut inside, mut first) = (0.0, 0.0, 0.0);
        for (idx, &v) in field.iter().enumerate() {
            let i = (idx / stride[a]) % n;
            if i + 1 == n {
                let w = field[idx - i * stride[a]];
                wrap += (w - v) * (w - v);
            } else {
                let w = field[idx + stride[a]];
                inside += (w - v) * (w - v);
                if i == 0 {
                    first += (w - v) * (w - v);
                }
            }
        }
        let planes = (field.len() / n) as f64;
        let (wrap, first) = ((wrap / planes).sqrt(), (first / planes).sqrt());
        let inside = (inside / (planes * (n - 1) as f64)).sqrt();
        if inside == 0.0 {
            // Constant along this axis: nothing to tell.
            continue;
        }
        if wrap <= 1e-6 * inside && first > 1e-6 * inside {
            return Err(FitError::Endpoint { axis: AXES[a] });
        }
        if wrap > JUMP * inside {
            return Err(FitError::NotPeriodic {
                axis: AXES[a],
                wrap,
                inside,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pair_is_listed_once() {
        for shape in [[4, 6, 8], [5, 3, 7], [2, 1, 2], [1, 1, 1]] {
            let bins = Bins::new(shape);
            let mut seen = std::collections::HashSet::new();
            let mut count = 0;
            for (_, k, own) in bins.pairs() {
                let wrap = |k: [i64; 3]| [0, 1, 2].map(|a| k[a].rem_euclid(shape[a] as i64));
                assert!(seen.insert(wrap(k)), "{shape:?}: {k:?} twice");
                if !own {
                    assert!(seen.insert(wrap(k.map(|x| -x))), "{shape:?}: −{k:?} twice");
                }
                count += if own { 1 } else { 2 };
            }
            assert_eq!(
                count,
                shape.iter().product::<usize>(),
                "{shape:?}: every bin of the full spectrum"
            );
        }
    }
}
