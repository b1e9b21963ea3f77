//! Loci by intersection (§4.1): the points where three surfaces meet their levels (Eq. 6).
//!
//! Seeds are the local minima of Eq. 7, Σ (φ_i − b_i)², sampled over one period of the three
//! surfaces; each is refined by damped Gauss–Newton (Levenberg–Marquardt) on the residuals
//! φ_i − b_i with analytic Jacobians. The damping keeps the steps finite where the Jacobian
//! is singular, as it is where surfaces touch. Points whose residual falls under the
//! tolerance are kept and merged modulo the period.

use crate::cpu::Evaluator;
use crate::grid::Domain;
use crate::model::{Expr, PeriodicSurface};

/// A point common to the three surfaces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Locus {
    /// Fractional position within the period, in [0, 1)³.
    pub frac: [f64; 3],
    /// max_i |φ_i − b_i| at the point.
    pub residual: f64,
}

/// Why loci cannot be searched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LociError {
    /// The surfaces have no common period within 8 cells.
    #[error("the surfaces do not repeat within 8 cells along axis {axis} (h/λ is not a ratio of small integers)")]
    NoPeriod {
        /// The axis, 0 to 2.
        axis: usize,
    },
    /// The field could not be evaluated.
    #[error(transparent)]
    Eval(#[from] crate::cpu::EvalError),
    /// The surfaces meet their levels in a curve or a surface, not in isolated points.
    #[error(
        "the three surfaces meet their levels in a {} through ({:.4}, {:.4}, {:.4}) of the period, not in \
         isolated points, so a grid search finds a site per voxel along it and more as --res grows: \
         choose three surfaces whose zero sets cross each other transversally (a surface intersected with \
         itself, or with one that shares its zeros, gives no sites)",
        super::isolation::shape(*dimension),
        frac[0], frac[1], frac[2]
    )]
    NotIsolated {
        /// 1 for a curve, 2 for a surface, 3 where the equations hold in a whole region.
        dimension: usize,
        /// A point of it, in fractions of the period.
        frac: [f64; 3],
    },
}

/// The smallest whole number of cells, per axis, over which all the surfaces repeat.
///
/// # Errors
/// [`LociError::NoPeriod`] when no period up to 8 cells exists.
pub fn period(surfaces: &[&PeriodicSurface]) -> Result<[u32; 3], LociError> {
    let mut p = [1u32; 3];
    for (axis, pa) in p.iter_mut().enumerate() {
        *pa = (1..=8)
            .find(|&n| {
                surfaces.iter().all(|s| {
                    s.terms.iter().all(|t| {
                        let f = t.h[axis] / t.lambda * n as f64;
                        (f - f.round()).abs() < 1e-9
                    })
                })
            })
            .ok_or(LociError::NoPeriod { axis })?;
    }
    Ok(p)
}

/// The points where `surfaces[i] = levels[i]` for all three, over one period, searched from a
/// grid of `res` samples per cell edge. Returns the period (cells per axis) and the loci.
///
/// # Errors
/// [`LociError`] when the surfaces have no common period or cannot be sampled.
pub fn intersect(
    surfaces: [&PeriodicSurface; 3],
    levels: [f64; 3],
    res: u32,
) -> Result<([u32; 3], Vec<Locus>), LociError> {
    let per = period(&surfaces)?;
    let owned: Vec<PeriodicSurface> = surfaces.iter().map(|s| (*s).clone()).collect();
    let eq7 = Expr::Intersection((0..3).map(Expr::Surface).collect(), levels.to_vec());
    let domain = Domain::new(per, [res.max(4); 3]).expect("positive sizes");
    let grid: Vec<f64> = Evaluator::new(&eq7, &owned, domain)?.eval_all();
    let shape = domain.shape().map(|n| n as usize);
    let scale: f64 = owned
        .iter()
        .zip(levels)
        .map(|(s, b)| s.amplitude() + s.level.abs() + b.abs())
        .sum::<f64>()
        .max(1e-300);
    let tol = 1e-9 * scale;
    let mut found: Vec<Locus> = Vec::new();
    for idx in local_minima(&grid, shape) {
        let i = [idx / (shape[1] * shape[2]), idx / shape[2] % shape[1], idx % shape[2]];
        let seed = [0, 1, 2].map(|a| i[a] as f64 / res as f64);
        let (x, residual) = levenberg_marquardt(&owned, levels, seed);
        if residual <= tol {
            let frac = [0, 1, 2].map(|a| crate::atoms::crystal::wrap(x[a] / per[a] as f64));
            let near = |l: &Locus| {
                (0..3).all(|a| {
                    let d = (l.frac[a] - frac[a]).rem_euclid(1.0);
                    d.min(1.0 - d) * (per[a] * res) as f64 <= 0.5
                })
            };
            if !found.iter().any(near) {
                found.push(Locus { frac, residual });
            }
        }
    }
    // A singular Jacobian at a site may be a touching point or a curve of solutions.
    let eqs = equations(&owned, levels);
    for l in &found {
        let x = [0, 1, 2].map(|a| l.frac[a] * per[a] as f64);
        let dimension = super::isolation::dimension(&eqs, x, tol);
        if dimension > 0 {
            return Err(LociError::NotIsolated {
                dimension,
                frac: l.frac.map(crate::atoms::crystal::tidy),
            });
        }
    }
    for l in &mut found {
        l.frac = l.frac.map(crate::atoms::crystal::tidy);
    }
    found.sort_by(|a, b| a.frac.partial_cmp(&b.frac).unwrap_or(std::cmp::Ordering::Equal));
    Ok((per, found))
}

fn local_minima(g: &[f64], s: [usize; 3]) -> Vec<usize> {
    let mut out = Vec::new();
    for i in 0..s[0] {
        for j in 0..s[1] {
            for k in 0..s[2] {
                let c = g[(i * s[1] + j) * s[2] + k];
                let mut ok = true;
                'n: for di in [s[0] - 1, 0, 1] {
                    for dj in [s[1] - 1, 0, 1] {
                        for dk in [s[2] - 1, 0, 1] {
                            let v = g[((i + di) % s[0] * s[1] + (j + dj) % s[1]) * s[2] + (k + dk) % s[2]];
                            if v < c {
                                ok = false;
                                break 'n;
                            }
                        }
                    }
                }
                if ok {
                    out.push((i * s[1] + j) * s[2] + k);
                }
            }
        }
    }
    out
}

/// Minimises Σ r_i² with r_i = φ_i(x) − b_i; returns the point and max |r_i|.
fn levenberg_marquardt(s: &[PeriodicSurface], b: [f64; 3], x: [f64; 3]) -> ([f64; 3], f64) {
    super::isolation::solve(&equations(s, b), x)
}

/// The equations φ_i(x) − b_i = 0 and their Jacobian.
fn equations<'a>(s: &'a [PeriodicSurface], b: [f64; 3]) -> impl Fn([f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) + 'a {
    move |x| {
        (
            [0, 1, 2].map(|i| s[i].eval(x) - b[i]),
            [0, 1, 2].map(|i| s[i].gradient(x)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::presets::find;

    #[test]
    fn three_planes_meet_at_their_crossings() {
        // cos X, cos Y, cos Z at level 0 meet where each coordinate is ¼ or ¾: 8 points.
        let s = |h: [f64; 3]| PeriodicSurface::new(vec![crate::model::Term::new(1.0, h, 0.0, 1.0)]);
        let (a, b, c) = (s([1.0, 0.0, 0.0]), s([0.0, 1.0, 0.0]), s([0.0, 0.0, 1.0]));
        let (per, loci) = intersect([&a, &b, &c], [0.0; 3], 12).unwrap();
        assert_eq!(per, [1, 1, 1]);
        assert_eq!(loci.len(), 8, "{loci:?}");
        for l in &loci {
            assert!(l.frac.iter().all(|&f| f == 0.25 || f == 0.75), "{l:?}");
        }
    }

    #[test]
    fn tangent_surfaces_still_converge() {
        // cos X = 1 touches its maximum at x = 0: the Jacobian's first row vanishes there.
        let s = |h: [f64; 3]| PeriodicSurface::new(vec![crate::model::Term::new(1.0, h, 0.0, 1.0)]);
        let (a, b, c) = (s([1.0, 0.0, 0.0]), s([0.0, 1.0, 0.0]), s([0.0, 0.0, 1.0]));
        let (_, loci) = intersect([&a, &b, &c], [1.0, 0.0, 0.0], 16).unwrap();
        assert_eq!(loci.len(), 4, "{loci:?}");
        assert!(loci.iter().all(|l| l.frac[0] == 0.0 && l.residual < 1e-8), "{loci:?}");
    }

    #[test]
    fn surfaces_that_meet_in_curves_or_surfaces_are_refused() {
        let p = find("P").unwrap().0.surface(1);
        let x1 = find("X1").unwrap().0.surface(1);
        for res in [12, 16, 24] {
            let e = intersect([&p, &p, &p], [0.0; 3], res).unwrap_err();
            assert!(matches!(e, LociError::NotIsolated { dimension: 2, .. }), "{e}");
            let e = intersect([&p, &x1, &p], [0.0; 3], res).unwrap_err();
            assert!(matches!(e, LociError::NotIsolated { dimension: 1, .. }), "{e}");
        }
    }

    #[test]
    fn grid_surfaces_set_the_period() {
        let p = find("P").unwrap().0.surface(1);
        let x2 = find("X2").unwrap().0.surface(1);
        assert_eq!(period(&[&p, &x2]).unwrap(), [2, 2, 2]);
    }
}
