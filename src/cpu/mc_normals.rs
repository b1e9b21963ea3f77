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

/// An edge vertex of a row whose normal comes from the tables: its index in the plane's
/// vertices, its point in the row, its fraction along the edge and whether the edge's low
/// sample is inside.
pub(crate) struct Tabled {
    pub n: usize,
    pub k: usize,
    pub t: f64,
    pub inside: bool,
}

/// The tables of one slab.
pub(crate) struct SepGradient {
    /// Per term: A e^{ip}.
    amp: Vec<(f64, f64)>,
    /// e^{i kx x} at `(plane of the slab) · terms + term`.
    ex: Vec<(f64, f64)>,
    /// e^{i ky y} at `j · terms + term`.
    ey: Vec<(f64, f64)>,
    /// e^{i kz z} at `k · terms + term`.
    ez: Vec<(f64, f64)>,
    /// What a vertex on an edge along each axis needs.
    axes: [Axis; 3],
    /// The sign the gradient carries.
    sign: f64,
}

/// The rotations along one axis: e^{i k_a t / res_a} for each distinct nonzero |k_a|.
struct Axis {
    /// The distinct nonzero |k_a|.
    mag: Vec<f64>,
    /// Per term: its rotation's index (0: k_a = 0, none; 2g + 1: +|k_a| of `mag[g]`,
    /// 2g + 2: its conjugate) and its wave vector.
    terms: Vec<(usize, [f64; 3])>,
    /// 1 / res_a.
    step: f64,
    /// Whether the axis' largest angle, |k_a| / res_a, is within [`SERIES_LIMIT`]: the
    /// rotations by Taylor series, else by `sin_cos`.
    series: bool,
}

/// The largest angle the series of [`Axis::cis`] take: past it, `sin_cos`.
const SERIES_LIMIT: f64 = 0.25;

/// (−1)ⁿ / (2n + 1)!: sin x = x Σ SIN[n] x²ⁿ, to x¹¹. The first term left out, x¹³/13!, is
/// below 1e−17 x for |x| ≤ [`SERIES_LIMIT`].
const SIN: [f64; 6] = {
    let mut c = [0.0; 6];
    let (mut f, mut n) = (1.0, 0);
    while n < 6 {
        c[n] = if n % 2 == 0 { 1.0 / f } else { -1.0 / f };
        f *= ((2 * n + 2) * (2 * n + 3)) as f64;
        n += 1;
    }
    c
};

/// (−1)ⁿ / (2n)!: cos x = Σ COS[n] x²ⁿ, to x¹². The first term left out, x¹⁴/14!, is below
/// 1e−19 for |x| ≤ [`SERIES_LIMIT`].
const COS: [f64; 7] = {
    let mut c = [0.0; 7];
    let (mut f, mut n) = (1.0, 0);
    while n < 7 {
        c[n] = if n % 2 == 0 { 1.0 / f } else { -1.0 / f };
        f *= ((2 * n + 1) * (2 * n + 2)) as f64;
        n += 1;
    }
    c
};

impl Axis {
    fn new(k: &[[f64; 3]], a: usize, res: f64) -> Self {
        let mut mag: Vec<f64> = Vec::new();
        let terms = k
            .iter()
            .map(|k| {
                let m = k[a].abs();
                if m == 0.0 {
                    return (0, *k);
                }
                let g = mag.iter().position(|&x| x == m).unwrap_or_else(|| {
                    mag.push(m);
                    mag.len() - 1
                });
                (2 * g + if k[a] > 0.0 { 1 } else { 2 }, *k)
            })
            .collect();
        // The largest angle: t ≤ 1.
        let x = mag.iter().fold(0.0, |a: f64, &m| a.max(m)) / res;
        Axis {
            mag,
            terms,
            step: 1.0 / res,
            series: x <= SERIES_LIMIT,
        }
    }

    /// e^{ix} for an angle within the axis' largest.
    #[inline]
    fn cis(&self, x: f64) -> (f64, f64) {
        if !self.series {
            return cis(x);
        }
        let x2 = x * x;
        let s = SIN.iter().rev().fold(0.0, |s, &c| s * x2 + c);
        let c = COS.iter().rev().fold(0.0, |a, &c| a * x2 + c);
        (c, x * s)
    }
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
        SepGradient {
            amp,
            ex,
            ey,
            ez,
            axes: [0, 1, 2].map(|a| Axis::new(&k, a, res[a])),
            sign,
        }
    }

    /// The coefficients of row `j` of plane `i` of the slab: A e^{ip} e^{i(kx x_i + ky y_j)} per term.
    pub(crate) fn row(&self, i: usize, j: usize, out: &mut Vec<(f64, f64)>) {
        let nt = self.amp.len();
        let (ex, ey) = (&self.ex[i * nt..][..nt], &self.ey[j * nt..][..nt]);
        out.clear();
        out.extend(self.amp.iter().zip(ex).zip(ey).map(|((&a, &x), &y)| mul(mul(a, x), y)));
    }

    /// Room for [`at`](Self::at)'s rotations: one for k_a = 0 and two for each distinct
    /// nonzero |k_a| on the axis with the most.
    pub(crate) fn rotations(&self) -> Vec<(f64, f64)> {
        vec![(1.0, 0.0); 1 + 2 * self.axes.iter().map(|a| a.mag.len()).max().unwrap_or(0)]
    }

    /// The unit normals of the vertices `verts` on edges along `axis` of the row whose
    /// coefficients [`row`](Self::row) gave, into `normals`: the physical gradient (the
    /// gradient times `inv_cell`, 1 / cell) normalised, or as [`super::mc::unit_normal`] where
    /// it vanishes. `rot`: from [`rotations`](Self::rotations).
    pub(crate) fn normals<const AXIS: usize>(
        &self,
        row: &[(f64, f64)],
        verts: &[Tabled],
        inv_cell: [f64; 3],
        rot: &mut [(f64, f64)],
        normals: &mut [[f32; 3]],
    ) {
        // The gradients first, then their lengths: the square roots and divisions of one
        // vertex do not wait on the next one's sums.
        let mut g = [[0.0; 3]; 16];
        for chunk in verts.chunks(16) {
            for (g, v) in g.iter_mut().zip(chunk) {
                let d = self.at(row, v.k, AXIS, v.t, rot);
                *g = [d[0] * inv_cell[0], d[1] * inv_cell[1], d[2] * inv_cell[2]];
            }
            for (n, v) in g.iter().zip(chunk) {
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                normals[v.n] = if len > 0.0 && len.is_finite() {
                    let s = 1.0 / len;
                    [(n[0] * s) as f32, (n[1] * s) as f32, (n[2] * s) as f32]
                } else {
                    super::mc::unit_normal([0.0; 3], [1.0; 3], AXIS, v.inside)
                };
            }
        }
    }

    /// The gradient (with respect to cell units, times the sign) at the vertex a fraction `t`
    /// along `axis` from point `k` of the row whose coefficients [`row`](Self::row) gave.
    /// `rot`: from [`rotations`](Self::rotations).
    #[inline(always)]
    pub(crate) fn at(&self, row: &[(f64, f64)], k: usize, axis: usize, t: f64, rot: &mut [(f64, f64)]) -> [f64; 3] {
        let nt = self.amp.len();
        let ax = &self.axes[axis];
        let d = t * ax.step;
        for (g, &m) in ax.mag.iter().enumerate() {
            let (c, s) = ax.cis(m * d);
            rot[2 * g + 1] = (c, s);
            rot[2 * g + 2] = (c, -s);
        }
        let ez = &self.ez[k * nt..][..nt];
        let mut g = [0.0; 3];
        for ((&p, &e), &(r, k)) in row.iter().zip(ez).zip(&ax.terms) {
            // A e^{iθ} = p e rot; the term's gradient is −A sin θ k.
            let (re, im) = mul(p, e);
            let (c, s) = rot[r];
            let f = -(re * s + im * c);
            g[0] += f * k[0];
            g[1] += f * k[1];
            g[2] += f * k[2];
        }
        g.map(|x| self.sign * x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series reach double precision over every axis' largest angle.
    #[test]
    fn rotations_are_sin_cos() {
        for res in [1.0, 2.0, 5.0, 13.0, 64.0, 256.0, 4096.0] {
            use std::f64::consts::TAU;
            for m in [0.5, 1.0, 3.0, TAU, 2.0 * TAU, 3.0 * TAU] {
                let ax = Axis::new(&[[m, 0.0, 0.0]], 0, res);
                for n in 0..=100 {
                    let x = m * n as f64 / 100.0 / res;
                    let (c, s) = ax.cis(x);
                    let tol = 2.5e-16;
                    assert!((c - x.cos()).abs() <= tol && (s - x.sin()).abs() <= tol, "{x}: {c} {s}");
                }
            }
        }
    }
}
