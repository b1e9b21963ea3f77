//! Foci of a periodic field (§5): the extrema of ρ = ∇²φ (Eq. 11), or of φ itself.
//!
//! The field is sampled over one periodic cell; a sample larger (smaller) than its 26
//! neighbours, with periodic wrap, seeds a maximum (minimum). Seeds are refined to sub-voxel
//! accuracy by Newton steps on ∇ρ = 0 with analytic derivatives where the field is a cosine
//! sum, and by a parabola through the neighbours along each axis otherwise. Duplicates are
//! merged modulo the cell, and sites are classed by extremum kind and then by value.

use crate::cpu::Evaluator;
use crate::grid::Domain;
use crate::model::{Binary, Expr, FociField, Model, PeriodicSurface};

/// Whether a focus is a maximum or a minimum.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// A local maximum.
    Max,
    /// A local minimum.
    Min,
}

/// One focus in the periodic cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Focus {
    /// Fractional position in [0, 1)³.
    pub frac: [f64; 3],
    /// Maximum or minimum.
    pub kind: Kind,
    /// The field (ρ or φ) at the focus.
    pub value: f64,
    /// Class within its kind: foci of one kind with distinct values get distinct classes,
    /// numbered by decreasing |value|.
    pub class: usize,
}

/// Why foci cannot be searched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FociError {
    /// A term's h/λ is not an integer vector.
    #[error("the model's field is not periodic over one cell (a term's h/λ is not an integer vector); foci are searched in one periodic cell")]
    NotCellPeriodic,
    /// The field could not be evaluated.
    #[error(transparent)]
    Eval(#[from] crate::cpu::EvalError),
    /// Fewer than 4 samples per cell edge.
    #[error("the foci search needs at least 4 samples per cell edge (got {0})")]
    Resolution(u32),
    /// Samples of the searched field that are ±∞ or NaN (a pole of φ, or of its Laplacian).
    #[error(
        "{count} of {total} samples of the searched field are not finite numbers: the field has a pole (a \
         division by zero or a negative power of zero) or overflows f32 on the grid, so its extrema there \
         mean nothing; change `phi` (for example keep a denominator away from zero: `1 / (A^2 + 0.01)`)"
    )]
    NonFinite {
        /// Samples that are ±∞ or NaN.
        count: u64,
        /// Samples searched.
        total: u64,
    },
    /// Non-finite samples on the second, coarser grid that checks the foci's convergence
    /// ([`convergence_res`]), where the requested grid had none.
    #[error(
        "{count} of {total} samples of the searched field are not finite numbers on the {res}³ grid that checks \
         the foci's convergence (the --res grid had none): the field has a pole (a division by zero or a \
         negative power of zero) or overflows f32 there, so its extrema mean nothing; change `phi` (for \
         example keep a denominator away from zero: `1 / (A^2 + 0.01)`)"
    )]
    NonFiniteCoarse {
        /// Samples that are ±∞ or NaN.
        count: u64,
        /// Samples on the convergence grid.
        total: u64,
        /// The convergence grid's samples per edge.
        res: u32,
    },
    /// The searched field does not vary: every sample is an extremum.
    #[error(
        "{field} is constant over the cell (it varies by at most {range:.3e}, against {bound:.3e}, a bound on \
         what the non-constant terms of `phi` can make it vary by), so it has no isolated extrema to put \
         sites on: check `phi` for terms that cancel (such as `A - A`), or search the foci of another field"
    )]
    Constant {
        /// Which field: ρ = ∇²φ or φ.
        field: &'static str,
        /// An upper bound on max − min of the field (0 for an exactly constant grid).
        range: f64,
        /// The bound on the field's variation the range is measured against: constant
        /// offsets in `phi` do not count (they vary nothing).
        bound: f64,
    },
    /// The searched field varies, but by no more than rounding φ's samples to f32 (the
    /// device's precision; both backends apply the rule) can make it vary: a large constant
    /// offset in `phi` leaves too few significant digits for its variation.
    #[error(
        "{field} varies by {range:.3e} over the cell at --res {res}, no more than rounding the samples of \
         φ (magnitude bound {magnitude:.3e}) to f32 can make it vary ({noise:.3e}): a large constant in `phi` \
         leaves too few digits for the rest; subtract the constant from `phi` (a constant moves no focus)\
         {}",
        if *laplacian { ", or lower --res (the rounding of ρ = ∇²φ grows with res²)" } else { "" }
    )]
    Precision {
        /// Which field: ρ = ∇²φ or φ.
        field: &'static str,
        /// Whether the field is the finite-difference Laplacian of the samples.
        laplacian: bool,
        /// Samples per cell edge.
        res: usize,
        /// max − min of the searched field's extrema.
        range: f64,
        /// How much f32 rounding of φ can make the searched field vary.
        noise: f64,
        /// φ's magnitude bound, constants included.
        magnitude: f64,
    },
    /// A sampled field's foci depend on the grid.
    #[error(
        "the foci of {field} do not converge as the grid is refined: {} at --res {}, {} at --res {}. Either \
         its extrema are not isolated points (planes or lines of extrema, as in a lamellar or rod field), \
         or the grid is too coarse to resolve them: raise --res, and if the count keeps changing, the field \
         has no isolated extrema to put sites on",
        fine.1, fine.0, coarse.1, coarse.0
    )]
    NotConverged {
        /// Which field: ρ = ∇²φ or φ.
        field: &'static str,
        /// The resolution searched and the foci found there.
        fine: (u32, usize),
        /// The second grid's resolution and the foci found there.
        coarse: (u32, usize),
    },
    /// The extrema form curves or surfaces, not points.
    #[error(
        "the extrema of {field} are not isolated points: they form a {} through ({:.4}, {:.4}, {:.4}) of the \
         cell, so a grid search finds a site per voxel along it and more as --res grows (the extrema of \
         a lamellar field are planes, those of a rod field lines): add a term that varies along the flat \
         direction, or place atoms by intersection (`method = \"intersect\"`)",
        super::isolation::shape(*dimension),
        frac[0], frac[1], frac[2]
    )]
    NotIsolated {
        /// Which field: ρ = ∇²φ or φ.
        field: &'static str,
        /// 1 for a curve, 2 for a surface, 3 where the field is flat in a whole region.
        dimension: usize,
        /// A point of it, in cell fractions.
        frac: [f64; 3],
    },
}

impl FociError {
    /// The error with the searched field named as `field` ([`refine`] of a cosine sum does
    /// not know whether it is ρ or φ).
    pub fn for_field(self, field: &FociField) -> FociError {
        match self {
            FociError::NotIsolated { dimension, frac, .. } => FociError::NotIsolated {
                field: field_name(*field == FociField::Laplacian),
                dimension,
                frac,
            },
            e => e,
        }
    }
}

/// A variation below this fraction of a field's magnitude bound is no variation: about ten
/// f32 roundings, so the CPU (f64) and the device (f32) decide alike.
pub const CONSTANT_TOLERANCE: f64 = 1e-6;

/// One f32 rounding step relative to a value (2⁻²³): a sampled field varying by no more than
/// this times its magnitude bound (times 12 n² for a finite-difference ρ) is refused as
/// [`FociError::Precision`] on both backends.
pub const F32_ROUNDING: f64 = 1.0 / (1u64 << 23) as f64;

/// A bound on how much `e` can vary over space: [`Expr::magnitude`] with the constants of
/// top-level sums and differences (a surface's constant term included) left out, since an
/// offset moves no extremum and changes no Laplacian.
fn variation_bound(e: &Expr, surfaces: &[PeriodicSurface]) -> f64 {
    match e {
        Expr::Num(_) => 0.0,
        Expr::Neg(a) => variation_bound(a, surfaces),
        Expr::Binary(Binary::Add | Binary::Sub, a, b) => variation_bound(a, surfaces) + variation_bound(b, surfaces),
        Expr::Surface(i) => varying_amplitude(&surfaces[*i]).1,
        _ => e.magnitude(surfaces, 1.0),
    }
}

/// `e` without the constants of its top-level sums and differences: the same Laplacian, and
/// no offset for f32 samples to lose the field's variation in (`A*A + 80000`). `None` when
/// nothing is left.
fn without_offset(e: &Expr) -> Option<Expr> {
    let boxed = |x: Expr| Box::new(x);
    match e {
        Expr::Num(_) => None,
        Expr::Neg(a) => without_offset(a).map(|x| Expr::Neg(boxed(x))),
        Expr::Binary(op @ (Binary::Add | Binary::Sub), a, b) => match (without_offset(a), without_offset(b)) {
            (None, None) => None,
            (Some(x), None) => Some(x),
            (None, Some(y)) if *op == Binary::Sub => Some(Expr::Neg(boxed(y))),
            (None, Some(y)) => Some(y),
            (Some(x), Some(y)) => Some(Expr::Binary(*op, boxed(x), boxed(y))),
        },
        _ => Some(e.clone()),
    }
}

/// Refuses a grid of `n`³ samples of which `count` are ±∞ or NaN: both backends count them
/// while sampling, before any candidate is extracted.
///
/// # Errors
/// [`FociError::NonFinite`] when `count` is not 0.
pub fn finite(count: u64, n: usize) -> Result<(), FociError> {
    if count > 0 {
        return Err(FociError::NonFinite {
            count,
            total: (n as u64).pow(3),
        });
    }
    Ok(())
}

/// The name of the searched field, for messages.
fn field_name(laplacian: bool) -> &'static str {
    if laplacian {
        "ρ = ∇²φ"
    } else {
        "φ"
    }
}

/// Σ|c_k| over the non-constant wave vectors of `s` after like terms are combined
/// (a cos(θ + p) + b cos(θ + q) is one complex amplitude a e^{ip} + b e^{iq}; the terms of −k
/// join those of k), and Σ|a| over its non-constant terms before: the first bounds half the
/// cosine sum's range, the second is its magnitude bound.
fn varying_amplitude(s: &PeriodicSurface) -> (f64, f64) {
    let mut combined: Vec<([i64; 3], f64, f64)> = Vec::new();
    let mut bound = 0.0;
    for t in &s.terms {
        let q = [0, 1, 2].map(|a| (t.h[a] / t.lambda).round() as i64);
        if q == [0; 3] {
            continue;
        }
        bound += t.a.abs();
        let flip = q.iter().find(|&&v| v != 0).is_some_and(|&v| v < 0);
        let (key, p) = if flip { (q.map(|v| -v), -t.p) } else { (q, t.p) };
        let (re, im) = (t.a * p.cos(), t.a * p.sin());
        match combined.iter_mut().find(|c| c.0 == key) {
            Some(c) => {
                c.1 += re;
                c.2 += im;
            }
            None => combined.push((key, re, im)),
        }
    }
    (combined.iter().map(|c| c.1.hypot(c.2)).sum(), bound)
}

/// What a foci search samples and how it refines: decided from the model alone, so that the
/// CPU and the GPU paths share it.
#[derive(Clone, Debug, PartialEq)]
pub enum Search {
    /// A cosine sum (ρ of a linear combination of surfaces, or such a φ): sampled as one
    /// surface, refined by Newton steps with exact derivatives.
    Analytic(PeriodicSurface),
    /// Any other field: φ sampled, then (for ρ) its periodic finite-difference Laplacian;
    /// refined by a parabola through each seed's neighbours.
    Sampled {
        /// The model's field; for ρ, without the constants of its top-level sums, which
        /// change no Laplacian but would leave f32 samples fewer digits for the rest.
        expr: Expr,
        /// The surfaces it refers to.
        surfaces: Vec<PeriodicSurface>,
        /// Take the periodic Laplacian ([`periodic_laplacian`]) of the sampled φ.
        laplacian: bool,
    },
}

/// A sample that is an extremum of its 26 periodic neighbours: the seed of a focus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Index of the sample in the C-order grid of `res`³ samples over one cell.
    pub index: usize,
    /// Maximum or minimum.
    pub kind: Kind,
    /// The sample and its six face neighbours (+x, −x, +y, −y, +z, −z, wrapped): all that
    /// the parabola of a sampled field needs, so a device grid never comes back whole.
    pub stencil: [f64; 7],
}

/// Checks that `model`'s field can be searched at `res` and decides how.
///
/// # Errors
/// [`FociError`] when the field is not periodic over one cell, `res` is below 4, or the field
/// is a cosine sum whose terms cancel ([`FociError::Constant`]).
pub fn search(model: &Model, field: &FociField, res: u32) -> Result<Search, FociError> {
    if res < 4 {
        return Err(FociError::Resolution(res));
    }
    if model.field().any(&|e| matches!(e, Expr::Coord(_))) || model.surfaces.iter().any(|s| !s.is_cell_periodic()) {
        return Err(FociError::NotCellPeriodic);
    }
    let expr = model.field();
    let analytic = |s: PeriodicSurface| {
        let (varying, bound) = varying_amplitude(&s);
        if bound == 0.0 || varying <= CONSTANT_TOLERANCE * bound {
            return Err(FociError::Constant {
                field: field_name(*field == FociField::Laplacian),
                range: 2.0 * varying,
                bound,
            });
        }
        Ok(Search::Analytic(s))
    };
    Ok(match (expr.as_cosine_sum(&model.surfaces), field) {
        (Some(sum), FociField::Laplacian) => analytic(laplacian_surface(&sum))?,
        (Some(sum), FociField::Phi) => analytic(sum)?,
        (None, f) => Search::Sampled {
            expr: match f {
                FociField::Laplacian => without_offset(&expr).unwrap_or(Expr::Num(0.0)),
                FociField::Phi => expr,
            },
            surfaces: model.surfaces.clone(),
            laplacian: *f == FociField::Laplacian,
        },
    })
}

/// The foci of `model`'s field over one cell, searched on a grid of `res` samples per edge.
///
/// # Errors
/// [`FociError`] when the field is not periodic over one cell, cannot be sampled, is constant
/// or has extrema that are not isolated points.
pub fn foci(model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, FociError> {
    let search = search(model, field, res)?;
    let grid = sample(&search, res)?;
    finite(grid.iter().filter(|v| !v.is_finite()).count() as u64, res as usize)?;
    let found = refine(&search, &candidates(&grid, res as usize), res as usize).map_err(|e| e.for_field(field))?;
    if let Some(coarse) = convergence_res(&search, res) {
        let grid = sample(&search, coarse)?;
        finite(grid.iter().filter(|v| !v.is_finite()).count() as u64, coarse as usize)
            .map_err(|e| coarse_grid(e, coarse))?;
        let other = refine(&search, &candidates(&grid, coarse as usize), coarse as usize)?;
        converged(&search, (res, found.len()), (coarse, other.len()))?;
    }
    Ok(found)
}

/// A non-finite refusal from the convergence grid of `coarse` samples per edge, which the
/// user did not ask for: the message names it.
pub fn coarse_grid(e: FociError, coarse: u32) -> FociError {
    match e {
        FociError::NonFinite { count, total } => FociError::NonFiniteCoarse {
            count,
            total,
            res: coarse,
        },
        e => e,
    }
}

/// The second grid on which a sampled field's foci are counted (see [`converged`]): half
/// the resolution, or twice it where half would be below 4. `None` for cosine sums, whose
/// extrema [`refine`] tests for isolation exactly.
pub fn convergence_res(search: &Search, res: u32) -> Option<u32> {
    match search {
        Search::Analytic(_) => None,
        Search::Sampled { .. } => Some(if res / 2 >= 4 { res / 2 } else { res * 2 }),
    }
}

/// Checks that a sampled field's foci do not depend on the grid: as many at `res` as on the
/// second grid of [`convergence_res`]. Isolated extrema resolved by both grids give the same
/// count; planes or lines of extrema give a site per voxel along them, a count that grows
/// with the resolution.
///
/// # Errors
/// [`FociError::NotConverged`] when the counts differ.
pub fn converged(search: &Search, fine: (u32, usize), coarse: (u32, usize)) -> Result<(), FociError> {
    match search {
        Search::Sampled { laplacian, .. } if fine.1 != coarse.1 => Err(FociError::NotConverged {
            field: field_name(*laplacian),
            fine,
            coarse,
        }),
        _ => Ok(()),
    }
}

/// The grid whose extrema seed the foci of `search`: `res`³ samples over one cell in C order,
/// of the cosine sum, or of φ (and its periodic Laplacian) for other fields.
///
/// # Errors
/// [`FociError`] when the field cannot be sampled.
pub fn sample(search: &Search, res: u32) -> Result<Vec<f64>, FociError> {
    let domain = Domain::cube(1, res).map_err(|_| FociError::Resolution(res))?;
    Ok(match search {
        Search::Analytic(s) => Evaluator::new(&Expr::Surface(0), std::slice::from_ref(s), domain)?.eval_all(),
        Search::Sampled {
            expr,
            surfaces,
            laplacian,
        } => {
            let phi: Vec<f64> = Evaluator::new(expr, surfaces, domain)?.eval_all();
            if *laplacian {
                periodic_laplacian(&phi, res as usize)
            } else {
                phi
            }
        }
    })
}

/// Refines candidates found on a grid of `n` samples per edge into foci: Newton steps or a
/// parabola by `search`, then merged modulo the cell and classed. The result does not depend
/// on the candidates' order.
///
/// Both backends end here, so they refuse alike; both have refused non-finite grids
/// ([`finite`]) before. A sampled grid's range is read off the
/// candidates: the largest sample of a non-constant periodic grid is always a maximum
/// candidate (on a plateau, the plateau's rim is), the smallest a minimum one.
///
/// # Errors
/// [`FociError::Constant`] when the samples vary by no more than [`CONSTANT_TOLERANCE`] of
/// what the field's non-constant terms can make it vary by; [`FociError::Precision`] when
/// they vary by no more than f32 rounding of φ's magnitude can ([`F32_ROUNDING`]);
/// [`FociError::NotIsolated`] when a cosine sum's extremum lies on a curve or surface of
/// extrema (see [`super::isolation`]).
pub fn refine(search: &Search, candidates: &[Candidate], n: usize) -> Result<Vec<Focus>, FociError> {
    if let Search::Sampled {
        expr,
        surfaces,
        laplacian,
    } = search
    {
        let top = candidates.iter().filter(|c| c.kind == Kind::Max).map(|c| c.stencil[0]);
        let bottom = candidates.iter().filter(|c| c.kind == Kind::Min).map(|c| c.stencil[0]);
        let range = match (top.clone().reduce(f64::max), bottom.clone().reduce(f64::min)) {
            (Some(t), Some(b)) => t - b,
            _ => 0.0,
        };
        // A finite-difference Laplacian is bounded by 12 n² times φ's bound; a constant
        // offset in φ changes neither it nor φ's extrema, so it does not count.
        let scale = if *laplacian { 12.0 * (n * n) as f64 } else { 1.0 };
        let mut bound = scale * variation_bound(expr, surfaces);
        if !bound.is_finite() {
            bound = top.chain(bottom).map(f64::abs).fold(0.0, f64::max);
        }
        // What rounding φ's samples to f32 can do: the offset counts here. Where it can do
        // more than the constant tolerance allows, a constant offset dominates `phi`, and a
        // range within it says so (the device's f32 may have rounded the variation away).
        let magnitude = expr.magnitude(surfaces, 1.0);
        let noise = scale * F32_ROUNDING * magnitude;
        let offset_dominates = magnitude.is_finite() && noise > CONSTANT_TOLERANCE * bound;
        if !offset_dominates && (range.is_nan() || range <= CONSTANT_TOLERANCE * bound) {
            return Err(FociError::Constant {
                field: field_name(*laplacian),
                range,
                bound,
            });
        }
        if offset_dominates && (range.is_nan() || range <= noise) {
            return Err(FociError::Precision {
                field: field_name(*laplacian),
                laplacian: *laplacian,
                res: n,
                range,
                noise,
                magnitude,
            });
        }
    }
    let mut sorted = candidates.to_vec();
    // Merging keeps the first of equal values, so fix the order: device searches report
    // candidates in whatever order their threads ran.
    sorted.sort_by_key(|c| (c.index, c.kind));
    let mut found = Vec::with_capacity(sorted.len());
    for c in &sorted {
        let seed = [c.index / (n * n), c.index / n % n, c.index % n];
        let (frac, value) = match search {
            Search::Analytic(s) => newton(s, seed.map(|i| i as f64 / n as f64), c.kind, 1.0 / n as f64),
            Search::Sampled { .. } => parabola(&c.stencil, n, seed),
        };
        found.push(Focus {
            frac: frac.map(crate::crystal::wrap),
            kind: c.kind,
            value,
            class: 0,
        });
    }
    let mut merged = merge(found, 0.5 / n as f64);
    if let Search::Analytic(s) = search {
        // At a singular Hessian, a step along its null directions tells a degenerate but
        // isolated extremum from a line or plane of them.
        let gradient_bound: f64 = s
            .terms
            .iter()
            .map(|t| t.a.abs() * t.wave_vector().iter().map(|k| k * k).sum::<f64>().sqrt())
            .sum();
        let eqs = |x: [f64; 3]| (s.gradient(x), s.hessian(x));
        for f in &merged {
            let dimension = super::isolation::dimension(&eqs, f.frac, 1e-9 * gradient_bound);
            if dimension > 0 {
                return Err(FociError::NotIsolated {
                    field: "the searched field",
                    dimension,
                    frac: f.frac,
                });
            }
        }
    }
    classify(&mut merged);
    Ok(merged)
}

/// ∇² of a cosine sum: each term times −|k|²; the constant drops out.
pub fn laplacian_surface(s: &PeriodicSurface) -> PeriodicSurface {
    let terms = s
        .terms
        .iter()
        .map(|t| {
            let k = t.wave_vector();
            crate::model::Term {
                a: -(k[0] * k[0] + k[1] * k[1] + k[2] * k[2]) * t.a,
                ..*t
            }
        })
        .filter(|t| t.a != 0.0)
        .collect();
    PeriodicSurface::new(terms)
}

/// The 7-point Laplacian of a periodic grid of spacing 1/n (cell units), wrapping at the
/// cell boundary as §6 warns it must.
pub fn periodic_laplacian(g: &[f64], n: usize) -> Vec<f64> {
    let at = |i: usize, j: usize, k: usize| g[(i % n * n + j % n) * n + k % n];
    let h2 = 1.0 / (n * n) as f64;
    let mut out = vec![0.0; g.len()];
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let c = at(i, j, k);
                let s = at(i + 1, j, k)
                    + at(i + n - 1, j, k)
                    + at(i, j + 1, k)
                    + at(i, j + n - 1, k)
                    + at(i, j, k + 1)
                    + at(i, j, k + n - 1);
                out[(i * n + j) * n + k] = (s - 6.0 * c) / h2;
            }
        }
    }
    out
}

/// The samples of a periodic grid (C order, `n` per edge) that are ≥ (≤) all 26 periodic
/// neighbours and > (<) at least one, in index order: maxima (minima). A sample that is both
/// (impossible unless all neighbours are equal, which the strict part excludes) counts as a
/// maximum. A sample that is not finite is never a candidate: [`finite`] refuses such a grid
/// first. `wgsl/foci_extrema.wgsl` applies the same rule.
pub fn candidates(g: &[f64], n: usize) -> Vec<Candidate> {
    let at = |i: usize, j: usize, k: usize| g[(i % n * n + j % n) * n + k % n];
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let c = g[(i * n + j) * n + k];
                let (mut ge, mut le, mut gt, mut lt) = (true, true, false, false);
                for di in [n - 1, 0, 1] {
                    for dj in [n - 1, 0, 1] {
                        for dk in [n - 1, 0, 1] {
                            if (di, dj, dk) == (0, 0, 0) {
                                continue;
                            }
                            let v = at(i + di, j + dj, k + dk);
                            ge &= c >= v;
                            le &= c <= v;
                            gt |= c > v;
                            lt |= c < v;
                        }
                    }
                }
                let kind = if !c.is_finite() {
                    continue;
                } else if ge && gt {
                    Kind::Max
                } else if le && lt {
                    Kind::Min
                } else {
                    continue;
                };
                out.push(Candidate {
                    index: (i * n + j) * n + k,
                    kind,
                    stencil: [
                        c,
                        at(i + 1, j, k),
                        at(i + n - 1, j, k),
                        at(i, j + 1, k),
                        at(i, j + n - 1, k),
                        at(i, j, k + 1),
                        at(i, j, k + n - 1),
                    ],
                });
            }
        }
    }
    out
}

/// The Newton step `m⁻¹ b`, or `None` for a Hessian whose determinant is not finite or at
/// most 10⁻¹² of its largest entry cubed.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let scale = m.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max).powi(3);
    super::linalg::solve3(m, b, |d| d.abs() > 1e-12 * scale && d.is_finite())
}

/// Newton steps on ∇s = 0 from `x`, each step at most one voxel `h`; falls back to the seed
/// when the Hessian is singular or the iteration wanders off the seed's basin.
fn newton(s: &PeriodicSurface, seed: [f64; 3], kind: Kind, h: f64) -> ([f64; 3], f64) {
    let mut x = seed;
    for _ in 0..30 {
        let g = s.gradient(x);
        let Some(step) = solve3(s.hessian(x), g) else { break };
        let len = step.iter().map(|v| v * v).sum::<f64>().sqrt();
        let damp = if len > h { h / len } else { 1.0 };
        x = [0, 1, 2].map(|a| x[a] - damp * step[a]);
        if len < 1e-14 {
            break;
        }
    }
    let moved = (0..3).map(|a| (x[a] - seed[a]).powi(2)).sum::<f64>().sqrt();
    let better = match kind {
        Kind::Max => s.eval(x) >= s.eval(seed),
        Kind::Min => s.eval(x) <= s.eval(seed),
    };
    if moved <= 2.0 * h && better {
        (x, s.eval(x))
    } else {
        (seed, s.eval(seed))
    }
}

/// A parabola through each axis's neighbours: the sub-voxel offset of a sampled extremum,
/// from the seed's stencil (see [`Candidate::stencil`]).
fn parabola(stencil: &[f64; 7], n: usize, seed: [usize; 3]) -> ([f64; 3], f64) {
    let c = stencil[0];
    let mut frac = [0.0; 3];
    let mut value = c;
    for a in 0..3 {
        let (vp, vm) = (stencil[1 + 2 * a], stencil[2 + 2 * a]);
        let curv = vp - 2.0 * c + vm;
        let off = if curv.abs() > 1e-300 {
            (0.5 * (vm - vp) / curv).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        frac[a] = (seed[a] as f64 + off) / n as f64;
        value += 0.25 * (vp - vm) * off;
    }
    (frac, value)
}

fn periodic_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3)
        .map(|i| {
            let d = (a[i] - b[i]).rem_euclid(1.0);
            d.min(1.0 - d).powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// Merges foci of one kind closer than `tol` (periodic distance, cell units), keeping the
/// most extreme; sorts the result by kind, then position.
fn merge(mut found: Vec<Focus>, tol: f64) -> Vec<Focus> {
    found.sort_by(|a, b| {
        let key = |f: &Focus| if f.kind == Kind::Max { -f.value } else { f.value };
        a.kind.cmp(&b.kind).then(key(a).total_cmp(&key(b)))
    });
    let mut kept: Vec<Focus> = Vec::new();
    for f in found {
        if !kept
            .iter()
            .any(|k| k.kind == f.kind && periodic_distance(k.frac, f.frac) < tol)
        {
            kept.push(f);
        }
    }
    for f in &mut kept {
        f.frac = f.frac.map(crate::crystal::tidy);
    }
    kept.sort_by(|a, b| {
        a.kind
            .cmp(&b.kind)
            .then(a.frac.partial_cmp(&b.frac).unwrap_or(std::cmp::Ordering::Equal))
    });
    kept
}

/// Numbers classes within each kind by distinct value (relative tolerance 1e-6 of the range).
fn classify(foci: &mut [Focus]) {
    let range = foci.iter().map(|f| f.value.abs()).fold(0.0, f64::max).max(1e-300);
    for kind in [Kind::Max, Kind::Min] {
        let mut values: Vec<f64> = foci.iter().filter(|f| f.kind == kind).map(|f| f.value).collect();
        values.sort_by(|a, b| b.abs().total_cmp(&a.abs()));
        values.dedup_by(|a, b| (*a - *b).abs() <= 1e-6 * range);
        for f in foci.iter_mut().filter(|f| f.kind == kind) {
            f.class = values
                .iter()
                .position(|v| (v - f.value).abs() <= 1e-6 * range)
                .unwrap_or(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(text: &str) -> Model {
        Model::from_toml(text, "t.toml").unwrap()
    }

    #[test]
    fn p_has_two_foci_at_the_corner_and_the_centre() {
        let m = model("[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\n");
        for res in [8, 13, 32] {
            let f = foci(&m, &FociField::Laplacian, res).unwrap();
            assert_eq!(f.len(), 2, "{f:?}");
            assert_eq!((f[0].kind, f[0].frac), (Kind::Max, [0.5; 3]));
            assert_eq!((f[1].kind, f[1].frac), (Kind::Min, [0.0; 3]));
            assert_eq!((f[0].class, f[1].class), (0, 0));
        }
    }

    #[test]
    fn sampled_fields_agree_with_analytic_ones() {
        // A shifted P inside a union is not a cosine sum, so this takes the sampled path; its
        // foci must land near the analytic ones of the same P.
        let m =
            model("[surfaces]\nP = { preset = \"P\", shift = [0.1, 0.2, 0.05] }\n[model]\nphi = \"max(P, P - 1)\"\n");
        let f = foci(&m, &FociField::Phi, 40).unwrap();
        assert_eq!(f.len(), 2, "{f:?}");
        let want_max = [0.9, 0.8, 0.95];
        let d = periodic_distance(f[0].frac, want_max);
        assert!(f[0].kind == Kind::Max && d < 0.01, "{f:?}");
        let lap = periodic_laplacian(&vec![1.0; 27], 3);
        assert!(lap.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn constant_fields_and_flat_extrema_are_refused() {
        let m = |phi: &str| {
            model(&format!(
                "[surfaces]\nA = {{ preset = \"P\" }}\nL = {{ preset = \"lamellar\" }}\nR = {{ preset = \"rod\" }}\n\
                 [model]\nphi = \"{phi}\"\n"
            ))
        };
        for phi in ["A - A", "2 * A - A - A", "abs(A - A)"] {
            for field in [FociField::Laplacian, FociField::Phi] {
                let e = foci(&m(phi), &field, 16).unwrap_err();
                assert!(matches!(e, FociError::Constant { .. }), "{phi}: {e}");
            }
        }
        for (phi, dim) in [("L", 2), ("R", 1)] {
            match foci(&m(phi), &FociField::Laplacian, 16) {
                Err(FociError::NotIsolated { dimension, field, .. }) => {
                    assert_eq!((dimension, field), (dim, "ρ = ∇²φ"), "{phi}")
                }
                other => panic!("{phi}: {other:?}"),
            }
        }
        let e = foci(&m("abs(L)"), &FociField::Phi, 16).unwrap_err();
        assert!(matches!(e, FociError::NotConverged { .. }), "{e}");
        // A field that only nearly cancels is still a field: A's foci.
        assert_eq!(foci(&m("A - 0.5 * A"), &FociField::Laplacian, 16).unwrap().len(), 2);
    }

    #[test]
    fn non_periodic_fields_are_refused() {
        let m = model("[surfaces]\nX = { preset = \"X2\" }\n[model]\nphi = \"X\"\n");
        assert_eq!(foci(&m, &FociField::Laplacian, 16), Err(FociError::NotCellPeriodic));
    }
}
