//! From a model's `[atoms]` section to a [`Crystal`]: foci (§5) or loci by intersection (§4.1)
//! searched in one period, then placed in the physical cell.

use super::cell::{reduce, site_tolerance, Reduction};
use super::crystal::Crystal;
use super::curves::{curves, cuts, Polyline};
use super::foci::{foci, FociError, Focus, Kind};
use super::loci::{intersect, LociError};
use crate::model::{AtomsSpec, FociField, Model};

/// Why a model gives no crystal.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BuildError {
    #[error("the model file has no [atoms] section: add one with `method = \"foci\"` or `method = \"intersect\"`")]
    /// The model has no `[atoms]` table.
    NoAtoms,
    #[error(transparent)]
    /// The foci search failed.
    Foci(#[from] FociError),
    #[error(transparent)]
    /// The loci search failed.
    Loci(#[from] LociError),
    #[error(transparent)]
    /// The field could not be evaluated.
    Eval(#[from] crate::cpu::EvalError),
    #[error(transparent)]
    /// The device search failed.
    Gpu(#[from] crate::gpu::GpuError),
    #[error("the search found no sites: raise --res, or check the levels and surfaces in [atoms]")]
    /// The search found no sites.
    Empty,
    #[error(
        "[[atoms]] sets {first} and {second} both put a site at ({:.4}, {:.4}, {:.4}) of the cell: \
         change the surfaces or levels of one so their sites differ",
        frac[0], frac[1], frac[2]
    )]
    /// Two `[[atoms]]` sets put a site at the same place.
    Overlap {
        /// The first set, counted from 1.
        first: usize,
        /// The second set.
        second: usize,
        /// The shared site, in fractions of the cell.
        frac: [f64; 3],
    },
}

impl From<crate::gpu::GpuFociError> for BuildError {
    fn from(e: crate::gpu::GpuFociError) -> Self {
        match e {
            crate::gpu::GpuFociError::Search(e) => BuildError::Foci(e),
            crate::gpu::GpuFociError::Gpu(e) => BuildError::Gpu(e),
        }
    }
}

/// What the search found, for the user.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// One line per class of site.
    pub classes: Vec<String>,
    /// For loci by modulation: the curves where the main surface meets the modulating one,
    /// over one period, in cell units.
    pub curves: Vec<Polyline>,
    /// The functions' common period in whole cells of the model (the least whole number of
    /// cells along each axis over which every function repeats; a function may also repeat
    /// over a fraction of a cell), over which the sites were searched: the cell before
    /// [`reduce`] cut it to the period of the sites.
    pub period: [u32; 3],
    /// How the searched period was cut down to the period of the sites.
    pub reduction: Reduction,
}

impl Report {
    /// A line on the crystal's cell: its lengths, how it relates to the functions' common
    /// period, and the sites a primitive cell holds when the cell is centred.
    pub fn cell_line(&self, crystal: &Crystal) -> String {
        let (len, _) = crystal.lengths_angles();
        let cell = len.map(|l| format!("{l:.4}")).join(" × ");
        let p = self.period;
        let searched = [0, 1, 2].map(|a| len[a] * self.reduction.divisions[a] as f64);
        let mut line = if self.reduction.is_identity() {
            format!(
                "cell: {cell} Å, the period of the sites and the functions' common period in whole model cells \
                 ({}×{}×{})",
                p[0], p[1], p[2]
            )
        } else {
            let d = self.reduction.divisions;
            format!(
                "cell: {cell} Å, the period of the sites; the functions' common period in whole model cells is \
                 {}×{}×{} ({} Å), which holds {}×{}×{} of these cells",
                p[0],
                p[1],
                p[2],
                searched.map(|l| format!("{l:.4}")).join(" × "),
                d[0],
                d[1],
                d[2]
            )
        };
        if let Some(t) = self.reduction.translations.filter(|&t| t > 1) {
            line.push_str(&format!(
                "; the cell is centred ({t} lattice translations in it), a primitive cell holds {} site{}",
                crystal.sites.len() / t,
                if crystal.sites.len() / t == 1 { "" } else { "s" }
            ));
        }
        line
    }
}

/// The crystal a model's `[atoms]` section describes, searched on `res` samples per cell edge,
/// in the cell of its sites' period (see [`super::cell`]).
///
/// # Errors
/// [`BuildError`] when there is no `[atoms]` section or the search cannot run or finds nothing.
pub fn crystal(model: &Model, res: u32) -> Result<(Crystal, Report), BuildError> {
    crystal_with(model, res, &|m, f, r| Ok(foci(m, f, r)?))
}

/// How a foci search runs: (model, field, samples per edge) to foci, on the CPU or a device.
pub type FociSearch<'a> = dyn Fn(&Model, &FociField, u32) -> Result<Vec<Focus>, BuildError> + 'a;

/// As [`crystal`], with the foci searched by `search` (for example
/// [`crate::gpu::GpuFoci::foci`]); loci are searched on the CPU.
///
/// # Errors
/// As [`crystal`], and the search's own errors.
pub fn crystal_with(model: &Model, res: u32, search: &FociSearch) -> Result<(Crystal, Report), BuildError> {
    let (searched, mut report) = unreduced(model, res, search)?;
    let (crystal, reduction) = reduce(&searched, site_tolerance(res, report.period));
    report.reduction = reduction;
    Ok((crystal, report))
}

/// As [`crystal_with`], in the cell of the functions' common period that was searched (sorted,
/// not reduced; [`Report::period`] says how many model cells): what [`super::sets::merge`]
/// combines.
pub(crate) fn unreduced(model: &Model, res: u32, search: &FociSearch) -> Result<(Crystal, Report), BuildError> {
    let mut report = Report::default();
    let crystal = match model.atoms.as_ref().ok_or(BuildError::NoAtoms)? {
        AtomsSpec::Foci { field, max, min } => {
            let found = search(model, field, res)?;
            report.period = [1; 3];
            let mut c = Crystal::orthorhombic(model.cell);
            let mut per_class: Vec<(Kind, usize, f64, usize)> = Vec::new();
            for f in &found {
                let species = match f.kind {
                    Kind::Max => max,
                    Kind::Min => min,
                };
                match per_class.iter_mut().find(|p| p.0 == f.kind && p.1 == f.class) {
                    Some(p) => p.3 += 1,
                    None => per_class.push((f.kind, f.class, f.value, 1)),
                }
                if let Some(s) = species {
                    c.push(s, f.frac);
                }
            }
            for (kind, class, value, n) in per_class {
                let species = match kind {
                    Kind::Max => max.as_deref(),
                    Kind::Min => min.as_deref(),
                };
                report.classes.push(format!(
                    "{n} {} of class {class} (value {value:.6}) → {}",
                    if kind == Kind::Max { "maxima" } else { "minima" },
                    species.unwrap_or("skipped")
                ));
            }
            c
        }
        AtomsSpec::Intersect {
            surfaces,
            levels,
            species,
        } => {
            let s = surfaces.map(|i| &model.surfaces[i]);
            let (period, loci) = intersect(s, *levels, res)?;
            report.period = period;
            let mut c = Crystal::orthorhombic([0, 1, 2].map(|a| model.cell[a] * period[a] as f64));
            for l in &loci {
                c.push(species, l.frac);
            }
            let names = surfaces.map(|i| model.names[i].as_str());
            report.classes.push(format!(
                "{} points where {} meet their levels {levels:?}, over a period of {}×{}×{} cells → {species}",
                loci.len(),
                names.join(", "),
                period[0],
                period[1],
                period[2]
            ));
            c
        }
        AtomsSpec::Sets(sets) => {
            let (c, r) = super::sets::merge(model, sets, res, search)?;
            report = r;
            c
        }
        AtomsSpec::Modulation {
            surfaces,
            levels,
            species,
        } => {
            let s = surfaces.map(|i| &model.surfaces[i]);
            let period = super::loci::period(&s)?;
            report.period = period;
            let lines = curves(s[0], s[1], [levels[0], levels[1]], period, res)?;
            let mut c = Crystal::orthorhombic([0, 1, 2].map(|a| model.cell[a] * period[a] as f64));
            let mut sites: Vec<[f64; 3]> = Vec::new();
            for p in cuts(&lines, s[2], levels[2]) {
                let f = [0, 1, 2].map(|a| super::crystal::tidy(p[a] / period[a] as f64));
                let tol = 0.5 / (res as f64 * period.iter().copied().max().unwrap_or(1) as f64);
                let same = |q: &[f64; 3]| {
                    (0..3).all(|a| {
                        let d = (q[a] - f[a]).rem_euclid(1.0);
                        d.min(1.0 - d) < tol
                    })
                };
                if !sites.iter().any(same) {
                    sites.push(f);
                }
            }
            for f in &sites {
                c.push(species, *f);
            }
            let names = surfaces.map(|i| model.names[i].as_str());
            report.classes.push(format!(
                "{} curves where {} meets {}, cut by {} at {} points over a period of {}×{}×{} cells → {species}",
                lines.len(),
                names[0],
                names[1],
                names[2],
                sites.len(),
                period[0],
                period[1],
                period[2]
            ));
            report.curves = lines;
            c
        }
    };
    if crystal.sites.is_empty() {
        return Err(BuildError::Empty);
    }
    let mut crystal = crystal;
    crystal.sort();
    Ok((crystal, report))
}
