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

#[cfg(test)]
mod tests {
    use super::*;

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
