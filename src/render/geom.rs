//! The cell conventions of the renderer's host side, on glam's f64 vectors (the device gets
//! f32). A cell is three vectors a, b, c (rows of `[[f64; 3]; 3]`, as the public types hold
//! them); fractional coordinates are along them.

use glam::{DMat3, DVec3};

/// An array as glam's vector.
pub(crate) fn v(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

/// The matrix whose columns are the cell's vectors: it maps fractional to Cartesian
/// coordinates.
pub(crate) fn cell_matrix(cell: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(cell)
}

/// `f` (fractional, along the rows of `cell`) in Cartesian coordinates.
pub(crate) fn frac_to_cart(cell: &[[f64; 3]; 3], f: [f64; 3]) -> DVec3 {
    cell_matrix(cell) * v(f)
}

/// `a` scaled to unit length, or `None` when it is (close to) zero or not finite.
pub(crate) fn normalize(a: DVec3) -> Option<DVec3> {
    let n = a.length();
    (n > 1e-12 && n.is_finite()).then(|| a * (1.0 / n))
}

/// The rows of the inverse of [`cell_matrix`]: `fractional(p)[i] = rows[i].dot(p)`. They are
/// the reciprocal vectors (without 2π), normal to the cell's faces. `None` for a degenerate
/// cell (|a · (b × c)| below 10⁻¹² or not finite).
pub(crate) fn reciprocal(cell: &[[f64; 3]; 3]) -> Option<[DVec3; 3]> {
    let [a, b, c] = cell.map(v);
    let volume = a.dot(b.cross(c));
    if volume.abs() < 1e-12 || !volume.is_finite() {
        return None;
    }
    let s = 1.0 / volume;
    Some([b.cross(c) * s, c.cross(a) * s, a.cross(b) * s])
}

/// The world wave vector k = 2π Σ (h_i/λ) g_i of a periodic surface's term whose h is along
/// the cell with reciprocal rows `recip`: its cosine is cos(k·(x − origin) + p).
pub(crate) fn wave_vector(t: &crate::model::Term, recip: &[DVec3; 3]) -> DVec3 {
    (0..3).map(|i| recip[i] * (t.h[i] / t.lambda)).sum::<DVec3>() * std::f64::consts::TAU
}

/// A bound on |∇φ| for φ = Σ A cos(k·u + p), from the terms' A·k: |∇φ| = |Σ A k sin(…)| is
/// at most the largest |Σ ±A k| over the signs (a convex function of the sines peaks at a
/// corner of their cube), found by trying every sign for up to 16 terms; Σ |A|·|k| beyond.
/// For the P surface the corners give √3·|k| where the sum gives 3·|k|: sphere tracing
/// steps that much further.
pub(crate) fn gradient_bound(ak: &[DVec3]) -> f64 {
    let sum = ak.iter().map(|v| v.length()).sum::<f64>();
    if ak.is_empty() || ak.len() > 16 {
        return sum;
    }
    // The first sign fixed: −s gives the same length as s.
    let corners = 1u32 << (ak.len() - 1);
    let corner = |signs: u32| {
        ak.iter()
            .enumerate()
            .map(|(i, &v)| if i > 0 && signs >> (i - 1) & 1 == 1 { -v } else { v })
            .sum::<DVec3>()
            .length()
    };
    (0..corners).map(corner).fold(0.0, f64::max).min(sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gradient_bound_is_tight_for_p_and_holds_on_random_sums() {
        let k = 2.0;
        let p = [DVec3::X * k, DVec3::Y * k, DVec3::Z * k];
        assert!((gradient_bound(&p) - 3f64.sqrt() * k).abs() < 1e-12);
        // Random sums: the bound holds at random points and is at most Σ |A||k|.
        let mut seed = 0x9e3779b97f4a7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for n in [1, 3, 9, 20] {
            let terms: Vec<(DVec3, f64)> = (0..n)
                .map(|_| (DVec3::new(next(), next(), next()) * 3.0, next() * 3.0))
                .collect();
            let ak: Vec<DVec3> = terms.iter().map(|&(k, _)| k * 0.7).collect();
            let bound = gradient_bound(&ak);
            assert!(bound <= ak.iter().map(|v| v.length()).sum::<f64>() + 1e-12);
            for _ in 0..200 {
                let u = DVec3::new(next(), next(), next()) * 5.0;
                let grad: DVec3 = terms.iter().map(|&(k, p)| -0.7 * (k.dot(u) + p).sin() * k).sum();
                assert!(
                    grad.length() <= bound + 1e-9,
                    "{n} terms: |∇φ| {} over {bound}",
                    grad.length()
                );
            }
        }
    }

    #[test]
    fn reciprocal_rows_invert_the_cell() {
        let cell = [[2.0, 0.0, 0.0], [1.0, 3.0, 0.0], [0.5, -1.0, 4.0]];
        let rows = reciprocal(&cell).unwrap();
        let m = cell_matrix(&cell).inverse();
        for (i, r) in rows.iter().enumerate() {
            assert!((*r - m.row(i)).abs().max_element() < 1e-15);
        }
        let p = frac_to_cart(&cell, [0.25, 0.5, 0.75]);
        assert!((DVec3::from_array(rows.map(|r| r.dot(p))) - DVec3::new(0.25, 0.5, 0.75)).length() < 1e-15);
        assert!(reciprocal(&[[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
        assert!(normalize(DVec3::splat(1e-13)).is_none());
    }
}
