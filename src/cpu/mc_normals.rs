//! Vertex normals of a cosine sum from per-axis tables: the separable method of
//! [`super::eval`] applied to the gradient.
//!
//! A term A cos(k·r + p) at a vertex on the edge from lattice point (i, j, k) along axis a,
//! a fraction t of the way, has the phase e^{i(k·r + p)} = A e^{ip} e^{i kx x_i} e^{i ky y_j}
//! e^{i kz z_k} e^{i k_a t / res_a}. The first four factors are tabled per plane, row and
//! point of the slab (the first three multiplied once per row); the last is one rotation per
//! distinct |k_a|. A vertex then costs a sine and a cosine per distinct |k_a| (one for the
//! gyroid) and two complex products per term, where the pointwise gradient takes a sine per
//! term. The result is the same gradient to rounding (about 1e-15 relative).

use crate::model::PeriodicSurface;

/// The tables of one slab.
pub(crate) struct SepGradient {
    /// Per term: its wave vector.
    k: Vec<[f64; 3]>,
    /// Per term: A e^{ip}.
    amp: Vec<(f64, f64)>,
    /// e^{i kx x} at `(plane of the slab) · terms + term`.
    ex: Vec<(f64, f64)>,
    /// e^{i ky y} at `j · terms + term`.
    ey: Vec<(f64, f64)>,
    /// e^{i kz z} at `k · terms + term`.
    ez: Vec<(f64, f64)>,
    /// Per axis: the distinct |k_a| of the terms.
    mag: [Vec<f64>; 3],
    /// Per axis and term: the index of its |k_a| in `mag` and the sign of k_a.
    member: [Vec<(usize, f64)>; 3],
    /// Samples per cell along each axis.
    res: [f64; 3],
    /// The sign the gradient carries.
    sign: f64,
}

#[inline]
fn cis(a: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (c, s)
}

#[inline]
fn mul((a, b): (f64, f64), (c, d): (f64, f64)) -> (f64, f64) {
    (a * c - b * d, a * d + b * c)
}

impl SepGradient {
    /// The tables of `sign · ∇s` for planes `x0 .. x0 + planes` of a slab of rows of `ny` × `nz`
    /// lattice points, `res` samples per cell.
    pub(crate) fn new(
        s: &PeriodicSurface,
        sign: f64,
        res: [u32; 3],
        x0: u64,
        planes: usize,
        ny: usize,
        nz: usize,
    ) -> Self {
        let terms: Vec<_> = s.terms.iter().filter(|t| t.a != 0.0).collect();
        let k: Vec<[f64; 3]> = terms.iter().map(|t| t.wave_vector()).collect();
        let amp = terms.iter().map(|t| (t.a * t.p.cos(), t.a * t.p.sin())).collect();
        let res = res.map(f64::from);
        let table = |a: usize, from: u64, n: usize| -> Vec<(f64, f64)> {
            let k = &k;
            (0..n)
                .flat_map(|m| {
                    let r = (from + m as u64) as f64 / res[a];
                    k.iter().map(move |k| cis(k[a] * r))
                })
                .collect()
        };
        let (ex, ey, ez) = (table(0, x0, planes), table(1, 0, ny), table(2, 0, nz));
        let mut mag: [Vec<f64>; 3] = Default::default();
        let member = [0, 1, 2].map(|a| {
            k.iter()
                .map(|k| {
                    let m = k[a].abs();
                    let g = mag[a].iter().position(|&x| x == m).unwrap_or_else(|| {
                        mag[a].push(m);
                        mag[a].len() - 1
                    });
                    (g, if k[a] < 0.0 { -1.0 } else { 1.0 })
                })
                .collect()
        });
        SepGradient {
            k,
            amp,
            ex,
            ey,
            ez,
            mag,
            member,
            res,
            sign,
        }
    }

    /// The coefficients of row `j` of plane `i` of the slab: A e^{ip} e^{i(kx x_i + ky y_j)} per term.
    pub(crate) fn row(&self, i: usize, j: usize, out: &mut Vec<(f64, f64)>) {
        let nt = self.k.len();
        let (ex, ey) = (&self.ex[i * nt..][..nt], &self.ey[j * nt..][..nt]);
        out.clear();
        out.extend(self.amp.iter().zip(ex).zip(ey).map(|((&a, &x), &y)| mul(mul(a, x), y)));
    }

    /// The number of distinct |k_a| on the axis with the most: room for [`at`](Self::at)'s
    /// rotations.
    pub(crate) fn rotations(&self) -> usize {
        self.mag.iter().map(Vec::len).max().unwrap_or(0)
    }

    /// The gradient (with respect to cell units, times the sign) at the vertex a fraction `t`
    /// along `axis` from point `k` of the row whose coefficients [`row`](Self::row) gave.
    /// `rot`: room for [`rotations`](Self::rotations) rotations.
    #[inline]
    pub(crate) fn at(&self, row: &[(f64, f64)], k: usize, axis: usize, t: f64, rot: &mut [(f64, f64)]) -> [f64; 3] {
        let nt = self.k.len();
        let d = t / self.res[axis];
        for (r, &m) in rot.iter_mut().zip(&self.mag[axis]) {
            *r = cis_small(m * d);
        }
        let ez = &self.ez[k * nt..][..nt];
        let mut g = [0.0; 3];
        for (((&p, &e), &(group, s)), k) in row.iter().zip(ez).zip(&self.member[axis]).zip(&self.k) {
            // A e^{iθ} = p e (c + i s sin); the term's gradient is −A sin θ k.
            let (re, im) = mul(p, e);
            let (c, si) = rot[group];
            let f = -(re * (s * si) + im * c);
            g[0] += f * k[0];
            g[1] += f * k[1];
            g[2] += f * k[2];
        }
        g.map(|x| self.sign * x)
    }
}

/// e^{ix}: by its Taylor series for |x| ≤ 1/2 (the rotations of a vertex along an edge of a
/// grid that resolves the term; the first term left out is below 2.3e−17), otherwise by
/// `sin_cos`.
#[inline]
fn cis_small(x: f64) -> (f64, f64) {
    if x.abs() > 0.5 {
        return cis(x);
    }
    // sin x = x (1 − x²/(2·3) (1 − x²/(4·5) (…))) to x¹³, cos x = 1 − x²/(1·2) (1 − …) to x¹⁴.
    const SIN: [f64; 6] = [1.0 / 6.0, 1.0 / 20.0, 1.0 / 42.0, 1.0 / 72.0, 1.0 / 110.0, 1.0 / 156.0];
    const COS: [f64; 7] = [
        1.0 / 2.0,
        1.0 / 12.0,
        1.0 / 30.0,
        1.0 / 56.0,
        1.0 / 90.0,
        1.0 / 132.0,
        1.0 / 182.0,
    ];
    let x2 = x * x;
    let s = SIN.iter().rev().fold(1.0, |s, &q| 1.0 - x2 * q * s);
    let c = COS.iter().rev().fold(1.0, |c, &q| 1.0 - x2 * q * c);
    (c, x * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_rotations_are_sin_cos() {
        for n in -1000..=1000 {
            let x = n as f64 / 1000.0;
            let (c, s) = cis_small(x);
            assert!(
                (c - x.cos()).abs() <= 2e-16 && (s - x.sin()).abs() <= 2e-16,
                "{x}: {c} {s}"
            );
        }
    }
}
