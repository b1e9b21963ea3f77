//! Curvatures of a level set φ = c, from the field's gradient g and Hessian M at a point.
//!
//! With n = g/|g| the unit normal, pointing to where φ grows:
//! - mean curvature H = ½ ∇·n = (|g|² tr M − gᵀ M g) / (2 |g|³);
//! - Gaussian curvature K = gᵀ adj(M) g / |g|⁴.
//!
//! The sign of H follows the sign of φ: the sphere φ = |r|² − R² has H = +1/R, and −φ gives
//! −1/R. K does not depend on the sign. Both are in the units of the coordinates that g and
//! M are taken in: cell units give H·a and K·a² for a cubic cell of edge a.

/// Mean curvature ½ ∇·(∇φ/|∇φ|) of the level set through the point; NaN where ∇φ = 0.
pub fn mean(g: [f64; 3], m: [[f64; 3]; 3]) -> f64 {
    let g2 = dot(g, g);
    let trace = m[0][0] + m[1][1] + m[2][2];
    (g2 * trace - dot(g, mul(m, g))) / (2.0 * g2 * g2.sqrt())
}

/// Gaussian curvature of the level set through the point; NaN where ∇φ = 0.
pub fn gaussian(g: [f64; 3], m: [[f64; 3]; 3]) -> f64 {
    let g2 = dot(g, g);
    dot(g, mul(adjugate(m), g)) / (g2 * g2)
}

/// The adjugate (transposed cofactor matrix) of a symmetric or general 3×3 matrix.
fn adjugate(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c = |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    [
        [c(1, 2, 1, 2), -c(0, 2, 1, 2), c(0, 1, 1, 2)],
        [-c(1, 2, 0, 2), c(0, 2, 0, 2), -c(0, 1, 0, 2)],
        [c(1, 2, 0, 1), -c(0, 2, 0, 1), c(0, 1, 0, 1)],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mul(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    m.map(|row| dot(row, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// φ = |r|² − R² at a point of radius R: gradient 2r, Hessian 2I.
    #[test]
    fn a_sphere_has_h_one_over_r_and_k_one_over_r_squared() {
        let radius = 1.7;
        for dir in [[1.0, 0.0, 0.0], [0.6, 0.0, 0.8], [0.48, 0.6, 0.64]] {
            let r = dir.map(|d: f64| d * radius);
            let g = r.map(|x| 2.0 * x);
            let m = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]];
            assert!((mean(g, m) - 1.0 / radius).abs() < 1e-14);
            assert!((gaussian(g, m) - 1.0 / (radius * radius)).abs() < 1e-14);
            let neg = m.map(|row| row.map(|x| -x));
            assert!((mean(g.map(|x| -x), neg) + 1.0 / radius).abs() < 1e-14);
            assert!((gaussian(g.map(|x| -x), neg) - 1.0 / (radius * radius)).abs() < 1e-14);
        }
    }

    /// φ = x² + y² − R², a cylinder: H = 1/(2R), K = 0.
    #[test]
    fn a_cylinder_has_half_the_curvature_and_no_gaussian_curvature() {
        let radius = 0.8;
        let r = [radius * 0.6, radius * 0.8, 0.3];
        let g = [2.0 * r[0], 2.0 * r[1], 0.0];
        let m = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]];
        assert!((mean(g, m) - 0.5 / radius).abs() < 1e-14);
        assert!(gaussian(g, m).abs() < 1e-14);
    }

    /// The nodal P, cos X + cos Y + cos Z, at its saddle (0, ½, ¼): the normal is along z and
    /// the principal curvatures are ∓M_xx/|g| = ±2π, so H = 0 and K = −(2π)².
    #[test]
    fn the_nodal_p_saddle_point_is_minimal_there() {
        use std::f64::consts::TAU;
        let r = [0.0, 0.5, 0.25];
        let (x, y, z) = (TAU * r[0], TAU * r[1], TAU * r[2]);
        let g = [-TAU * x.sin(), -TAU * y.sin(), -TAU * z.sin()];
        let t2 = TAU * TAU;
        let m = [
            [-t2 * x.cos(), 0.0, 0.0],
            [0.0, -t2 * y.cos(), 0.0],
            [0.0, 0.0, -t2 * z.cos()],
        ];
        assert!(mean(g, m).abs() < 1e-12);
        let k = gaussian(g, m);
        assert!((k + t2).abs() < 1e-9, "{k}");
    }
}
