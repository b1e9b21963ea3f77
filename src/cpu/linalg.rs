//! The 3×3 linear solve that the searches for sites share, on glam's f64 matrices, with each
//! caller's own rule for a system too close to singular to trust.

use glam::{DMat3, DVec3};

/// x with `m x = b` (`m` given by rows, as the Hessians and Jacobians are), by the inverse, or
/// `None` when the determinant of `m` fails `regular`.
pub(crate) fn solve3(m: [[f64; 3]; 3], b: [f64; 3], regular: impl FnOnce(f64) -> bool) -> Option<[f64; 3]> {
    let m = DMat3::from_cols_array_2d(&m).transpose();
    let d = m.determinant();
    if !regular(d) {
        return None;
    }
    Some((m.inverse() * DVec3::from_array(b)).to_array())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_by_rows_and_applies_the_rule() {
        let m = [[2.0, 1.0, 0.0], [0.0, 3.0, 1.0], [1.0, 0.0, 4.0]];
        let x = [1.0, -2.0, 0.5];
        let b = [0, 1, 2].map(|r| (0..3).map(|c| m[r][c] * x[c]).sum::<f64>());
        let got = solve3(m, b, |d| d != 0.0).unwrap();
        assert!((0..3).all(|a| (got[a] - x[a]).abs() < 1e-14), "{got:?}");
        let singular = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]];
        assert_eq!(solve3(singular, b, |d| d.abs() > 1e-300), None);
        assert_eq!(solve3(m, b, |_| false), None);
    }
}
