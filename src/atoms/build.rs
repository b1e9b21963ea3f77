//! From a model's `[atoms]` section to a [`Crystal`]: foci (§5) or loci by intersection (§4.1)
//! searched in one period, then placed in the physical cell.

use super::cell::{reduce, site_tolerance};
use super::crystal::Crystal;
use super::curves::{curves, cuts};
use super::foci::Kind;
use super::loci::intersect;
pub use super::report::{BuildError, Report};
use crate::backend::{Backend, Cpu};
use crate::model::{AtomsSpec, Model};

/// The crystal a model's `[atoms]` section describes, searched on `res` samples per cell edge,
/// in the cell of its sites' period (see [`super::cell`]).
///
/// # Errors
/// [`BuildError`] when there is no `[atoms]` section or the search cannot run or finds nothing.
pub fn crystal(model: &Model, res: u32) -> Result<(Crystal, Report), BuildError> {
    crystal_on(model, res, &Cpu)
}

/// As [`crystal`], with the foci of every set searched by `backend` ([`Backend::foci`]: on a
/// GPU engine, the search grid and its candidates on the device); loci have no device kernel
/// and are searched on the CPU.
///
/// # Errors
/// As [`crystal`], and the backend's own errors.
pub fn crystal_on(model: &Model, res: u32, backend: &dyn Backend) -> Result<(Crystal, Report), BuildError> {
    let (searched, mut report) = unreduced(model, res, backend)?;
    let (crystal, reduction) = reduce(&searched, site_tolerance(res, report.period));
    report.reduction = reduction;
    Ok((crystal, report))
}

/// As [`crystal_on`], in the cell of the functions' common period that was searched (sorted,
/// not reduced; [`Report::period`] says how many model cells): what [`super::sets::merge`]
/// combines.
pub(crate) fn unreduced(model: &Model, res: u32, backend: &dyn Backend) -> Result<(Crystal, Report), BuildError> {
    let mut report = Report::default();
    let crystal = match model.atoms.as_ref().ok_or(BuildError::NoAtoms)? {
        AtomsSpec::Foci { field, max, min } => {
            let found = backend.foci(model, field, res)?;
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
        AtomsSpec::Tiling {
            surface,
            tiling,
            at,
            species,
        } => {
            // The tiling's sites lie on the exact surface, in the cube of the preset of its name.
            report.period = [1; 3];
            let sites = tiling.map(&crate::tiling::SurfaceMap::new(*surface), 3).sites(*at);
            let mut c = Crystal::orthorhombic(model.cell);
            for f in &sites {
                c.push(species, f.map(super::crystal::tidy));
            }
            report.classes.push(format!(
                "{} {} of {} mapped onto the exact {surface:?} → {species}",
                sites.len(),
                at.describe(),
                tiling.name()
            ));
            c
        }
        AtomsSpec::Sets(sets) => {
            let (c, r) = super::sets::merge(model, sets, res, &|one| unreduced(one, res, backend))?;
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
