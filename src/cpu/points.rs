//! The field, and optionally its gradient, at arbitrary points, in f64: the reference for
//! `cand-gpu eval --at` and for [`crate::gpu::points`].
//!
//! Each point is evaluated by [`Expr::eval`] (value only) or [`Expr::eval_grad`] (value and
//! forward-mode gradient, with the branch rules of min, max, abs and the differences written
//! there), every surface term by term: no grid, so the separable method of [`super::eval`]
//! does not apply. Points are split into chunks of [`CHUNK`] evaluated in parallel (rayon);
//! the output order is the input order.
//!
//! ```
//! use cand_gpu::cpu::points::eval_points;
//! use cand_gpu::Expr;
//! let gyroid = cand_gpu::model::presets::find("G").unwrap().0.surface(1);
//! let v = eval_points(&Expr::Surface(0), &[gyroid], &[[0.0; 3], [0.25, 0.0, 0.0]], true).unwrap();
//! assert_eq!(v.len(), 8); // [φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z] per point
//! assert!(v[0].abs() < 1e-12); // the gyroid passes through the origin
//! ```

use super::EvalError;
use crate::model::{Expr, PeriodicSurface};
use rayon::prelude::*;

/// Points per parallel chunk: large enough that rayon's scheduling costs nothing beside the
/// cosines, small enough that a few thousand points use every core.
pub const CHUNK: usize = 1024;

/// Values written per point: 1 (φ), or 4 with the gradient (φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z).
pub fn values_per_point(gradient: bool) -> usize {
    if gradient {
        4
    } else {
        1
    }
}

/// Checks that `expr` over `surfaces` has a value at every point: within
/// [`crate::model::limits`], no convolution, surfaces that exist.
///
/// # Errors
/// [`EvalError::Limits`] for a tree past the limits or a surface index past `surfaces`,
/// [`EvalError::ConvNotSupported`] for a convolution (lower the model first:
/// [`crate::spectral::lower()`]).
pub fn check(expr: &Expr, surfaces: &[PeriodicSurface]) -> Result<(), EvalError> {
    expr.check_limits().map_err(EvalError::Limits)?;
    if expr.has_conv() {
        return Err(EvalError::ConvNotSupported);
    }
    if expr.any(&|e| matches!(e, Expr::Surface(i) if *i >= surfaces.len())) {
        return Err(EvalError::Limits(format!(
            "the expression uses a surface past the model's {}",
            surfaces.len()
        )));
    }
    Ok(())
}

/// φ at each of `points` (cell units), or with `gradient` [φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z] per point
/// (derivatives with respect to cell units), in input order: `points.len()` values, or four
/// times as many. Values may be ±∞ or NaN at a pole of the field; the caller decides.
///
/// # Errors
/// What [`check`] refuses.
pub fn eval_points(
    expr: &Expr,
    surfaces: &[PeriodicSurface],
    points: &[[f64; 3]],
    gradient: bool,
) -> Result<Vec<f64>, EvalError> {
    check(expr, surfaces)?;
    let k = values_per_point(gradient);
    let mut out = vec![0.0; points.len() * k];
    out.par_chunks_mut(CHUNK * k)
        .zip(points.par_chunks(CHUNK))
        .for_each(|(out, points)| {
            for (o, &r) in out.chunks_exact_mut(k).zip(points) {
                if gradient {
                    let (v, g) = expr.eval_grad(surfaces, r);
                    o.copy_from_slice(&[v, g[0], g[1], g[2]]);
                } else {
                    o[0] = expr.eval(surfaces, r);
                }
            }
        });
    Ok(out)
}

/// The first value of `values` (grouped `per_point` to a point) that is not finite: its point's
/// index, and how many values are not finite in all.
pub fn first_non_finite(values: &[f64], per_point: usize) -> Option<(usize, u64)> {
    let first = values.iter().position(|v| !v.is_finite())?;
    let count = values.iter().filter(|v| !v.is_finite()).count() as u64;
    Some((first / per_point.max(1), count))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::presets::{self, PRESETS};
    use crate::model::{Binary, Extremum};

    /// Random points in [-2, 2)³, xorshift from a fixed seed.
    fn points(seed: u64, n: usize) -> Vec<[f64; 3]> {
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        (0..n).map(|_| [next(), next(), next()]).collect()
    }

    fn surface(name: &str) -> PeriodicSurface {
        presets::find(name).unwrap().0.surface(1)
    }

    #[test]
    fn values_are_the_presets_closed_forms() {
        let pts = points(0x51ed_270b_2716_0f91, 3000);
        for p in PRESETS {
            let s = vec![p.surface(2).with_level(0.3)];
            let v = eval_points(&Expr::Surface(0), &s, &pts, false).unwrap();
            let vg = eval_points(&Expr::Surface(0), &s, &pts, true).unwrap();
            assert_eq!(v.len(), pts.len());
            assert_eq!(vg.len(), 4 * pts.len());
            for (i, r) in pts.iter().enumerate() {
                let want = p.closed_form(*r, 2) - 0.3;
                assert!((v[i] - want).abs() <= 1e-12, "{} at {r:?}: {} vs {want}", p.name, v[i]);
                assert_eq!(vg[4 * i], v[i], "{}: the value is the same with the gradient", p.name);
            }
        }
    }

    /// Models with every kind of branch and product in the tree.
    fn models() -> Vec<(Expr, Vec<PeriodicSurface>)> {
        let s = |i| Expr::Surface(i);
        let b = |op, x, y| Expr::binary(op, x, y);
        let four = vec![
            surface("G"),
            surface("P"),
            surface("D"),
            surface("I-WP").with_level(0.2),
        ];
        vec![
            (s(0), four.clone()),
            (b(Binary::UnionMin, s(0), s(1)), four.clone()),
            (b(Binary::DifferenceMax, s(0), s(2)), four.clone()),
            (b(Binary::DifferenceMin, s(3), s(1)), four.clone()),
            (Expr::Modulate(Box::new(s(0)), Box::new(s(1)), 3.0), four.clone()),
            (Expr::Intersection(vec![s(0), s(1)], vec![0.1, -0.2]), four.clone()),
            (Expr::Extremum(Extremum::Max, vec![s(0), s(2), s(3)]), four.clone()),
            (b(Binary::Sheet, s(0), Expr::Num(0.3)), four.clone()),
            (b(Binary::Div, s(0), b(Binary::Add, Expr::Num(3.0), s(1))), four.clone()),
            (Expr::Pow(Box::new(s(1)), 3), four.clone()),
            (
                Expr::Pow(Box::new(b(Binary::Add, Expr::Num(2.5), s(1))), -2),
                four.clone(),
            ),
            (Expr::Abs(Box::new(b(Binary::Xor, s(0), s(2)))), four.clone()),
            (
                b(Binary::Add, s(0), b(Binary::Mul, Expr::Coord(2), Expr::Coord(0))),
                four.clone(),
            ),
            (b(Binary::Sub, s(3), Expr::Coord(1)), four),
        ]
    }

    #[test]
    fn gradients_match_central_differences() {
        let pts = points(0x2545_f491_4f6c_dd1d, 400);
        let h = 1e-6;
        for (e, s) in models() {
            let g = eval_points(&e, &s, &pts, true).unwrap();
            for (i, r) in pts.iter().enumerate() {
                let v = &g[4 * i..4 * i + 4];
                assert_eq!(v[0].to_bits(), e.eval_grad(&s, *r).0.to_bits());
                for a in 0..3 {
                    let (mut lo, mut hi) = (*r, *r);
                    lo[a] -= h;
                    hi[a] += h;
                    let (fl, fh) = (e.eval(&s, lo), e.eval(&s, hi));
                    // A branch switch (min, max, abs) between the two samples: the central
                    // difference straddles a kink and says nothing.
                    let mid = e.eval(&s, *r);
                    let kink = ((fh - mid) - (mid - fl)).abs() > 1e-6 * (1.0 + mid.abs());
                    if kink {
                        continue;
                    }
                    let fd = (fh - fl) / (2.0 * h);
                    let tol = 1e-6 * (1.0 + v[1 + a].abs() + mid.abs());
                    assert!(
                        (fd - v[1 + a]).abs() <= tol,
                        "{e:?} at {r:?} axis {a}: analytic {} vs difference {fd}",
                        v[1 + a]
                    );
                }
            }
        }
    }

    #[test]
    fn many_points_keep_their_order_across_chunks() {
        let pts = points(7, 3 * CHUNK + 17);
        let s = vec![surface("D")];
        let v = eval_points(&Expr::Surface(0), &s, &pts, false).unwrap();
        for (i, r) in pts.iter().enumerate() {
            assert_eq!(v[i].to_bits(), s[0].eval(*r).to_bits(), "point {i}");
        }
        assert!(eval_points(&Expr::Surface(0), &s, &[], true).unwrap().is_empty());
    }

    #[test]
    fn refusals_and_non_finite_values() {
        let s = vec![surface("G")];
        let conv = Expr::Conv(Box::new(Expr::Surface(0)), Box::new(Expr::Surface(0)));
        assert_eq!(
            eval_points(&conv, &s, &[[0.0; 3]], false),
            Err(EvalError::ConvNotSupported)
        );
        assert!(matches!(
            eval_points(&Expr::Surface(1), &s, &[[0.0; 3]], false),
            Err(EvalError::Limits(_))
        ));
        // 1 / x is infinite where x = 0.
        let pole = Expr::binary(Binary::Div, Expr::Num(1.0), Expr::Coord(0));
        let v = eval_points(&pole, &s, &[[0.1, 0.2, 0.3], [0.0; 3]], true).unwrap();
        assert_eq!(first_non_finite(&v, 4).map(|f| f.0), Some(1));
        assert_eq!(first_non_finite(&[1.0, 2.0], 1), None);
    }
}
