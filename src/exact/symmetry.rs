//! The space-group symmetry of a cell-periodic cosine sum, found by testing.
//!
//! An operation x ↦ R x + t maps φ to χ φ when φ(R x + t) = χ φ(x) for every x, with χ = ±1
//! its *character*. The operations of a cubic cell that [`find`] tries are R among the 48
//! signed permutation matrices (the point group m-3m) and t on the grid of eighths of the cell
//! edge, which holds every translation part of the cubic space groups in their standard
//! origins and the nodal forms' frames. Each candidate is tested at pseudo-random points, never
//! at one chosen point, so that an operation passes only where it holds everywhere.
//!
//! The operations found form a group modulo the lattice, and χ is a homomorphism from it to
//! {±1}: the product of two operations that map φ to χ₁φ and χ₂φ maps it to χ₁χ₂φ.

use crate::model::surface::PeriodicSurface;

/// Translations are tested on this grid, in fractions of the cell edge.
pub const TRANSLATION_GRID: i32 = 8;

/// Points at which every candidate operation is tested.
const TEST_POINTS: usize = 24;

/// One operation x ↦ R x + t and its character.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Operation {
    /// The signed permutation matrix R, row-major.
    pub r: [[i32; 3]; 3],
    /// The translation t, in units of 1/[`TRANSLATION_GRID`] of the cell edge, each in 0..8.
    pub t: [i32; 3],
    /// χ: +1 where the operation maps φ to φ, −1 where it maps φ to −φ.
    pub sign: i32,
}

impl Operation {
    /// R x + t, with x in cell units.
    pub fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|a| {
            (0..3).map(|b| self.r[a][b] as f64 * x[b]).sum::<f64>() + self.t[a] as f64 / TRANSLATION_GRID as f64
        })
    }

    /// Rᵀ h: the frequency that e^{2πi h·x} carries after the operation, since
    /// h·(R x + t) = (Rᵀ h)·x + h·t.
    pub fn transpose_times(&self, h: [i32; 3]) -> [i32; 3] {
        [0, 1, 2].map(|a| (0..3).map(|b| self.r[b][a] * h[b]).sum())
    }

    /// h·t in units of 1/[`TRANSLATION_GRID`] of a turn, reduced to 0..8: the phase that the
    /// translation adds to e^{2πi h·x} is 2π·(this)/8.
    pub fn phase_eighths(&self, h: [i32; 3]) -> i32 {
        (0..3)
            .map(|a| h[a] * self.t[a])
            .sum::<i32>()
            .rem_euclid(TRANSLATION_GRID)
    }
}

/// The operations of the m-3m × eighths family that map a surface to ±itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Symmetry {
    /// The operations, the identity first; one per coset of the lattice translations.
    pub ops: Vec<Operation>,
}

impl Symmetry {
    /// How many operations map φ to −φ: none for a surface whose two sides differ, half of
    /// them for one whose sides are congruent (P, D, G).
    pub fn sign_changing(&self) -> usize {
        self.ops.iter().filter(|o| o.sign < 0).count()
    }

    /// Whether a constant term is allowed: only where no operation changes the sign of φ.
    pub fn allows_constant(&self) -> bool {
        self.sign_changing() == 0
    }
}

/// The 48 signed permutation matrices: the point group m-3m of the cube.
pub fn cube_point_group() -> Vec<[[i32; 3]; 3]> {
    const PERMS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let mut out = Vec::with_capacity(48);
    for perm in PERMS {
        for signs in 0..8 {
            let mut r = [[0; 3]; 3];
            for a in 0..3 {
                r[a][perm[a]] = if signs >> a & 1 == 1 { -1 } else { 1 };
            }
            out.push(r);
        }
    }
    out
}

/// Pseudo-random points in the cell from a fixed seed (xorshift), so that runs repeat.
pub(crate) fn random_points(seed: u64, n: usize) -> Vec<[f64; 3]> {
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| [next(), next(), next()]).collect()
}

/// The operations x ↦ R x + t (R in m-3m, t in eighths) with φ(R x + t) = ±φ(x), tested at
/// pseudo-random points to a tolerance relative to Σ|A_k| + |C|.
///
/// The surface's frequencies h/λ should be whole (a cell-periodic surface); otherwise no
/// translation but 0 passes and the result is the surface's point symmetry at the origin.
pub fn find(surface: &PeriodicSurface) -> Symmetry {
    let scale = surface.amplitude() + surface.level.abs();
    let tolerance = 1e-9 * scale.max(f64::MIN_POSITIVE);
    let points = random_points(0x2545_f491_4f6c_dd1d, TEST_POINTS);
    let values: Vec<f64> = points.iter().map(|&x| surface.eval(x)).collect();
    let mut ops = Vec::new();
    let n = TRANSLATION_GRID;
    for r in cube_point_group() {
        for t in (0..n * n * n).map(|i| [i / (n * n), i / n % n, i % n]) {
            let op = Operation { r, t, sign: 1 };
            // The first point decides the sign; the rest confirm it.
            let first = surface.eval(op.apply(points[0]));
            let sign = if (first - values[0]).abs() <= tolerance {
                1
            } else if (first + values[0]).abs() <= tolerance {
                -1
            } else {
                continue;
            };
            let holds = points
                .iter()
                .zip(&values)
                .skip(1)
                .all(|(&x, &v)| (surface.eval(op.apply(x)) - sign as f64 * v).abs() <= tolerance);
            if holds {
                ops.push(Operation { sign, ..op });
            }
        }
    }
    // The identity first, then a fixed order: the search order is already deterministic, and
    // the identity (R = I, t = 0) is found first because I is the first matrix tried.
    Symmetry { ops }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::presets::find as preset;

    fn symmetry(name: &str) -> Symmetry {
        find(&preset(name).unwrap().0.surface(1))
    }

    #[test]
    fn the_identity_comes_first() {
        let s = symmetry("G");
        assert_eq!(
            s.ops[0],
            Operation {
                r: [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                t: [0; 3],
                sign: 1
            }
        );
    }

    /// Pm-3m with the body-centring translation changing the sign: 48 × 2 operations.
    #[test]
    fn the_nodal_p_has_pm3m_and_a_sign_changing_centring() {
        let s = symmetry("P");
        assert_eq!(s.ops.len(), 96);
        assert_eq!(s.sign_changing(), 48);
        assert!(s.ops.iter().any(|o| o.t == [4, 4, 4] && o.r[0][0] == 1 && o.sign == -1));
        assert!(!s.allows_constant());
    }

    /// Ia-3d: 48 point operations × 2 for the centring; inversion changes the sign.
    #[test]
    fn the_nodal_gyroid_has_ia3d_with_inversion_changing_the_sign() {
        let s = symmetry("G");
        assert_eq!(s.ops.len(), 96);
        assert_eq!(s.sign_changing(), 48);
    }

    /// D in the nodal frame repeats, sides swapped, every half cell edge: Pn-3m of edge ½,
    /// 48 × 8 operations modulo the cell, half of them (the Fd-3m cosets that swap the
    /// labyrinths) changing the sign. I-WP: Im-3m, no sign changes.
    #[test]
    fn the_nodal_d_and_iwp_have_their_groups() {
        let d = symmetry("D");
        assert_eq!(d.ops.len(), 384);
        assert_eq!(d.sign_changing(), 192);
        let iwp = symmetry("I-WP");
        assert_eq!(iwp.ops.len(), 96);
        assert!(iwp.allows_constant());
    }

    #[test]
    fn every_operation_found_holds_at_other_points() {
        for name in ["P", "D", "G", "I-WP"] {
            let surface = preset(name).unwrap().0.surface(1);
            for op in symmetry(name).ops {
                for x in random_points(99, 10) {
                    let d = surface.eval(op.apply(x)) - op.sign as f64 * surface.eval(x);
                    assert!(d.abs() < 1e-12, "{name} {op:?}");
                }
            }
        }
    }
}
