//! What the mesher samples: planes of lattice points from a [`TileSource`] (the far faces of a
//! periodic field wrapped onto the near ones), a sheet's distance field, and the gradients that
//! give vertex normals.

use super::mc::Gradient;
use super::MeshError;
use crate::cpu::Evaluator;
use crate::grid::{Domain, Tile};
use crate::model::{Expr, Model, PeriodicSurface, Term};
use crate::stream::TileSource;
use crate::Error;
use rayon::prelude::*;
use std::f64::consts::FRAC_PI_2;

/// Whether the field repeats over whole cells, so that lattice point `shape` along an axis is
/// sample 0: no coordinates in the expression and every surface cell-periodic.
pub(crate) fn is_periodic(model: &Model) -> bool {
    !model.phi.uses_coords() && model.surfaces.iter().all(PeriodicSurface::is_cell_periodic)
}

/// The sheet's field g = |φ − level| / |∇φ ⊘ cell| − T/2: the distance to the surface to first
/// order, in the unit of `cell`, less half the thickness. The sheet is g ≤ 0.
pub(crate) struct SheetSource {
    domain: Domain,
    how: SheetHow,
    level: f64,
    cell: [f64; 3],
    half: f64,
}

enum SheetHow {
    /// φ is one cosine sum: φ and its three partial derivatives (cosine sums too) by the
    /// separable evaluator.
    Separable(Box<[Evaluator; 4]>),
    /// Any other expression: value and gradient point by point.
    Pointwise(Expr, Vec<PeriodicSurface>),
}

/// ∂φ/∂r_a of a cosine sum: A cos(k·r + p) gives A k_a cos(k·r + p + π/2).
fn partial(s: &PeriodicSurface, a: usize) -> PeriodicSurface {
    PeriodicSurface::new(
        s.terms
            .iter()
            .map(|t| Term::new(t.a * t.wave_vector()[a], t.h, t.p + FRAC_PI_2, t.lambda))
            .collect(),
    )
}

impl SheetSource {
    pub fn new(model: &Model, domain: Domain, level: f64, thickness: f64) -> Result<Self, Error> {
        let expr = model.field();
        let how = match expr.as_cosine_sum(&model.surfaces) {
            Some(s) => {
                let ev = |s: PeriodicSurface| Evaluator::new(&Expr::Surface(0), &[s], domain);
                SheetHow::Separable(Box::new([
                    ev(s.clone())?,
                    ev(partial(&s, 0))?,
                    ev(partial(&s, 1))?,
                    ev(partial(&s, 2))?,
                ]))
            }
            None => {
                // Reject what the evaluator rejects (a convolution) the same way.
                Evaluator::new(&expr, &model.surfaces, domain)?;
                SheetHow::Pointwise(expr, model.surfaces.clone())
            }
        };
        Ok(SheetSource {
            domain,
            how,
            level,
            cell: model.cell,
            half: thickness / 2.0,
        })
    }

    #[inline]
    fn g(&self, v: f64, grad: [f64; 3]) -> f32 {
        let d = v - self.level;
        let n = [0, 1, 2].map(|a| grad[a] / self.cell[a]);
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let g = if len > 0.0 {
            d.abs() / len - self.half
        } else if d == 0.0 {
            -self.half
        } else {
            // A critical point off the surface: far outside the sheet, yet finite for the
            // interpolation.
            1e30
        };
        g as f32
    }
}

impl TileSource for SheetSource {
    fn domain(&self) -> Domain {
        self.domain
    }

    fn eval_tile(&self, tile: &Tile, out: &mut [f32]) -> Result<(), Error> {
        let n = tile.len() as usize;
        if out.len() != n {
            return Err(crate::cpu::EvalError::OutputSize {
                want: tile.len(),
                got: out.len(),
            }
            .into());
        }
        match &self.how {
            SheetHow::Separable(ev) => {
                let mut bufs: Vec<Vec<f64>> = (0..4).map(|_| vec![0.0; n]).collect();
                for (e, b) in ev.iter().zip(&mut bufs) {
                    e.eval_tile(tile, b)?;
                }
                let (v, gx, gy, gz) = (&bufs[0], &bufs[1], &bufs[2], &bufs[3]);
                out.par_iter_mut()
                    .enumerate()
                    .with_min_len(4096)
                    .for_each(|(q, o)| *o = self.g(v[q], [gx[q], gy[q], gz[q]]));
            }
            SheetHow::Pointwise(expr, surfaces) => {
                let nz = tile.size[2] as usize;
                let ny = tile.size[1] as usize;
                out.par_chunks_mut(nz.max(1)).enumerate().for_each(|(row, o)| {
                    let (i, j) = ((row / ny) as u64, (row % ny) as u64);
                    for (k, o) in o.iter_mut().enumerate() {
                        let idx = [tile.start[0] + i, tile.start[1] + j, tile.start[2] + k as u64];
                        let (v, g) = expr.eval_grad(surfaces, self.domain.point(idx));
                        *o = self.g(v, g);
                    }
                });
            }
        }
        Ok(())
    }
}

/// The outward gradient for vertex normals: ±∇φ for surfaces and solids; for sheets ∇g, the
/// gradient of g = |φ − L| / |∇φ ⊘ cell| − T/2, from the analytic Hessian when φ is a cosine
/// sum (otherwise sign(φ − L) ∇φ, which drops a curvature term of order T·|∇|∇φ|| / |∇φ|).
pub(crate) struct Normals {
    how: NormalHow,
    /// −1 when the solid is the upper side.
    sign: f64,
    /// Sheets: the level L.
    sheet: Option<f64>,
    cell: [f64; 3],
}

enum NormalHow {
    Sum(PeriodicSurface, Vec<Wave>),
    Expr(Expr, Vec<PeriodicSurface>),
}

/// One term A cos(k·r + p) with its wave vector worked out once: the per-vertex gradient is
/// then one sine and a few multiply-adds per term.
struct Wave {
    a: f64,
    k: [f64; 3],
    p: f64,
}

fn waves(s: &PeriodicSurface) -> Vec<Wave> {
    s.terms
        .iter()
        .filter(|t| t.a != 0.0)
        .map(|t| Wave {
            a: t.a,
            k: t.wave_vector(),
            p: t.p,
        })
        .collect()
}

/// ∇φ of a cosine sum: Σ −A sin(k·r + p) k.
fn sum_gradient(waves: &[Wave], r: [f64; 3]) -> [f64; 3] {
    let mut g = [0.0; 3];
    for w in waves {
        let s = -w.a * (w.k[0] * r[0] + w.k[1] * r[1] + w.k[2] * r[2] + w.p).sin();
        for (g, k) in g.iter_mut().zip(w.k) {
            *g += s * k;
        }
    }
    g
}

impl Normals {
    pub fn new(model: &Model, sign: f64, sheet_level: Option<f64>) -> Self {
        let expr = model.field();
        let how = match expr.as_cosine_sum(&model.surfaces) {
            Some(s) => {
                let w = waves(&s);
                NormalHow::Sum(s, w)
            }
            None => NormalHow::Expr(expr, model.surfaces.clone()),
        };
        Normals {
            how,
            sign,
            sheet: sheet_level,
            cell: model.cell,
        }
    }
}

impl Gradient for Normals {
    fn cosine_sum(&self) -> Option<(&PeriodicSurface, f64)> {
        match (&self.how, self.sheet) {
            (NormalHow::Sum(s, _), None) => Some((s, self.sign)),
            _ => None,
        }
    }

    fn at(&self, r: [f64; 3]) -> [f64; 3] {
        let Some(level) = self.sheet else {
            let g = match &self.how {
                NormalHow::Sum(_, w) => sum_gradient(w, r),
                NormalHow::Expr(e, surfaces) => e.eval_grad(surfaces, r).1,
            };
            return g.map(|x| self.sign * x);
        };
        match &self.how {
            NormalHow::Sum(s, w) => {
                let d = s.eval(r) - level;
                let side = if d < 0.0 { -1.0 } else { 1.0 };
                // In physical coordinates R = r ⊙ cell: n = ∇_R φ, H_R = ∂²φ/∂R², and
                // ∇_R g = sign(d) n/|n| − |d| H_R n / |n|³; returned as ∂g/∂r = cell ⊙ ∇_R g.
                let c = self.cell;
                let g = sum_gradient(w, r);
                let n = [0, 1, 2].map(|a| g[a] / c[a]);
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if len == 0.0 {
                    return [0.0; 3];
                }
                let h = s.hessian(r);
                let hn = [0, 1, 2].map(|a| (0..3).map(|b| h[a][b] / (c[a] * c[b]) * n[b]).sum::<f64>());
                let k = d.abs() / (len * len * len);
                [0, 1, 2].map(|a| c[a] * (side * n[a] / len - k * hn[a]))
            }
            NormalHow::Expr(e, surfaces) => {
                let (v, g) = e.eval_grad(surfaces, r);
                let side = if v < level { -1.0 } else { 1.0 };
                g.map(|x| side * x)
            }
        }
    }
}

/// Checks that a source covers the lattice points the mesh needs.
pub(crate) fn check_source(source: &dyn TileSource, shape: [u64; 3], wrap: bool) -> Result<(), MeshError> {
    let got = source.domain().shape();
    let want = if wrap { shape } else { shape.map(|n| n + 1) };
    if (0..3).any(|a| got[a] < want[a]) {
        return Err(MeshError::SourceDomain { want, got });
    }
    Ok(())
}

/// The refusal of `level`, which the field never crosses over `domain`:
/// [`MeshError::NoCrossing`] with the field's range there ([`field_range`]), or the error
/// that range met.
pub fn no_crossing(model: &Model, domain: crate::grid::Domain, level: f64) -> Error {
    match field_range(model, domain) {
        Ok((lowest, highest)) => MeshError::NoCrossing { level, lowest, highest }.into(),
        Err(e) => e,
    }
}

/// Samples per axis, at most, that [`field_range`] takes over a domain.
pub const RANGE_SAMPLES: u64 = 96;

/// The smallest and largest finite value of `model`'s field (φ less the model's level) on a
/// lattice of at most [`RANGE_SAMPLES`] points per axis spanning `domain` (its own lattice
/// when that is no finer), evaluated pointwise in f64: what an error says when a level
/// finds no surface.
///
/// # Errors
/// [`Error::NonFinite`] when any of those samples is ±∞ or NaN: the range of such a field
/// says nothing, its poles do.
pub fn field_range(model: &Model, domain: crate::grid::Domain) -> Result<(f64, f64), Error> {
    let field = model.field();
    let shape = domain.shape();
    // The lattice has shape + 1 points per axis, ends included.
    let n = shape.map(|s| (s + 1).clamp(1, RANGE_SAMPLES));
    let mut range = (f64::INFINITY, f64::NEG_INFINITY);
    let mut non_finite = 0;
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let idx = [i, j, k];
                // Spread the points over the whole lattice, ends included.
                let r = [0, 1, 2].map(|a| {
                    let at = if n[a] > 1 { idx[a] * shape[a] / (n[a] - 1) } else { 0 };
                    at as f64 / domain.res[a] as f64
                });
                let v = field.eval(&model.surfaces, r);
                if v.is_finite() {
                    range = (range.0.min(v), range.1.max(v));
                } else {
                    non_finite += 1;
                }
            }
        }
    }
    if non_finite > 0 {
        return Err(Error::NonFinite {
            count: non_finite,
            total: n.iter().product(),
        });
    }
    Ok(range)
}
