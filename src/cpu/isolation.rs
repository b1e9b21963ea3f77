//! Whether a solution of three equations r(x) = 0 in three unknowns is an isolated point.
//!
//! Sites are isolated points: the loci of three surfaces (r = φᵢ − bᵢ, §4.1) and the foci of
//! a field (r = ∇ρ, §5). Where the Jacobian J of r has full rank, the solution is isolated
//! (the implicit function theorem). Where J is singular the solution set may still be a point
//! (two surfaces that touch), or a curve or surface (a surface meeting itself, the planes of
//! maxima of a lamellar field): a grid search then finds a site per voxel along it, and their
//! number grows with the resolution. The test here tells the two apart: from the solution,
//! step a small distance along each null direction of J and solve again. Near an isolated
//! solution the solver comes back; on a curve or surface of solutions it stays where it is.

use nalgebra::{Matrix3, SymmetricEigen};

/// The length of the trial step along a null direction, in the equations' units of length
/// (cells): far above the solver's convergence near a touching point (about 10⁻⁸), far below
/// the distance between distinct sites on any grid the search can run.
pub const STEP: f64 = 1e-3;

/// A singular value of J below this fraction of the largest marks a null direction.
pub const RANK_TOLERANCE: f64 = 1e-6;

/// The residual and the Jacobian (rows are the gradients of the three components) at a point.
pub type Equations<'a> = dyn Fn([f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) + 'a;

/// Levenberg–Marquardt on Σ rᵢ²: the point reached from `x` and max |rᵢ| there.
pub fn solve(f: &Equations, mut x: [f64; 3]) -> ([f64; 3], f64) {
    let cost = |r: [f64; 3]| r.iter().map(|v| v * v).sum::<f64>();
    let (mut r, mut j) = f(x);
    let mut mu = 1e-3;
    for _ in 0..200 {
        // Normal equations (JᵀJ + μ diag(JᵀJ) + μ·ε I) δ = −Jᵀr.
        let mut a = [[0.0; 3]; 3];
        let mut g = [0.0; 3];
        for p in 0..3 {
            for q in 0..3 {
                a[p][q] = (0..3).map(|i| j[i][p] * j[i][q]).sum();
            }
            g[p] = -(0..3).map(|i| j[i][p] * r[i]).sum::<f64>();
        }
        let trace = (a[0][0] + a[1][1] + a[2][2]).max(1e-30);
        let mut damped = a;
        for p in 0..3 {
            damped[p][p] += mu * (a[p][p] + 1e-6 * trace);
        }
        let Some(d) = gauss(damped, g) else { break };
        let trial = [0, 1, 2].map(|p| x[p] + d[p]);
        let (rt, jt) = f(trial);
        if cost(rt) < cost(r) {
            (x, r, j) = (trial, rt, jt);
            mu = (mu * 0.3).max(1e-12);
            if d.iter().map(|v| v.abs()).fold(0.0, f64::max) < 1e-15 {
                break;
            }
        } else {
            mu *= 10.0;
            if mu > 1e12 {
                break;
            }
        }
    }
    (x, r.iter().map(|v| v.abs()).fold(0.0, f64::max))
}

/// The dimension of the solution set of `f` through the solution `x` (0 for an isolated
/// point, 1 for a curve, 2 for a surface, 3 where r vanishes everywhere near `x`); a solver
/// result within `tol` of zero counts as a solution.
pub fn dimension(f: &Equations, x: [f64; 3], tol: f64) -> usize {
    // Start from the solver's own solution, so that a site left a little off it (at its grid
    // seed, say) is not mistaken for a neighbour on a curve.
    let (x, _) = solve(f, x);
    let (_, j) = f(x);
    let m = Matrix3::from_fn(|r, c| j[r][c]);
    let e = SymmetricEigen::new(m.transpose() * m);
    // Eigenvalues of JᵀJ are the squared singular values of J.
    let top = e.eigenvalues.iter().copied().fold(0.0, f64::max);
    (0..3)
        .filter(|&i| e.eigenvalues[i] <= RANK_TOLERANCE * RANK_TOLERANCE * top)
        .filter(|&i| {
            let v = e.eigenvectors.column(i);
            let start = [0, 1, 2].map(|a| x[a] + STEP * v[a]);
            let (y, residual) = solve(f, start);
            let away = (0..3).map(|a| (y[a] - x[a]).powi(2)).sum::<f64>().sqrt();
            residual <= tol && away >= 0.5 * STEP
        })
        .count()
}

/// The word for a solution set of `dimension`: "point", "curve", "surface" or "region".
pub fn shape(dimension: usize) -> &'static str {
    ["point", "curve", "surface", "region"][dimension.min(3)]
}

/// Gaussian elimination with partial pivoting; `None` for a singular or non-finite system.
pub fn gauss(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let mut a = [
        [m[0][0], m[0][1], m[0][2], b[0]],
        [m[1][0], m[1][1], m[1][2], b[1]],
        [m[2][0], m[2][1], m[2][2], b[2]],
    ];
    for c in 0..3 {
        let p = (c..3).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        a.swap(c, p);
        if a[c][c].abs() < 1e-300 {
            return None;
        }
        let pivot = a[c];
        for row in &mut a[c + 1..] {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
        }
    }
    let mut x = [0.0; 3];
    for r in (0..3).rev() {
        x[r] = (a[r][3] - (r + 1..3).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    #[test]
    fn crossing_planes_are_points_and_a_repeated_plane_is_not() {
        // cos X, cos Y, cos Z = 0 meet at (¼, ¼, ¼): an isolated point.
        let planes = |x: [f64; 3]| {
            (
                x.map(|v| (TAU * v).cos()),
                [
                    [-TAU * (TAU * x[0]).sin(), 0.0, 0.0],
                    [0.0, -TAU * (TAU * x[1]).sin(), 0.0],
                    [0.0, 0.0, -TAU * (TAU * x[2]).sin()],
                ],
            )
        };
        assert_eq!(dimension(&planes, [0.25; 3], 1e-9), 0);
        // cos X = 0 three times: the plane x = ¼.
        let one = |x: [f64; 3]| {
            let g = [-TAU * (TAU * x[0]).sin(), 0.0, 0.0];
            ([(TAU * x[0]).cos(); 3], [g; 3])
        };
        assert_eq!(dimension(&one, [0.25, 0.3, 0.7], 1e-9), 2);
        // cos X = 0, cos Y = 0 and cos X = 0 again: the line x = y = ¼.
        let line = |x: [f64; 3]| {
            let (gx, gy) = (
                [-TAU * (TAU * x[0]).sin(), 0.0, 0.0],
                [0.0, -TAU * (TAU * x[1]).sin(), 0.0],
            );
            (
                [(TAU * x[0]).cos(), (TAU * x[1]).cos(), (TAU * x[0]).cos()],
                [gx, gy, gx],
            )
        };
        assert_eq!(dimension(&line, [0.25, 0.25, 0.1], 1e-9), 1);
    }

    #[test]
    fn a_touching_point_is_isolated() {
        // cos X = 1 touches at x = 0 (a singular Jacobian there), cos Y = cos Z = 0.
        let touch = |x: [f64; 3]| {
            (
                [(TAU * x[0]).cos() - 1.0, (TAU * x[1]).cos(), (TAU * x[2]).cos()],
                [
                    [-TAU * (TAU * x[0]).sin(), 0.0, 0.0],
                    [0.0, -TAU * (TAU * x[1]).sin(), 0.0],
                    [0.0, 0.0, -TAU * (TAU * x[2]).sin()],
                ],
            )
        };
        assert_eq!(dimension(&touch, [0.0, 0.25, 0.25], 1e-9), 0);
    }
}
