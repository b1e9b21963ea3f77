//! The reference evaluation of a model over a domain, in f64, tile by tile.
//!
//! Surface sums take the separable route (principle 3 of the design): a term
//! A cos(k·r + p) at sample (i, j, k) is Re(A e^{ip} e^{i kx x_i} e^{i ky y_j} e^{i kz z_k}).
//! Per row (i, j) the terms are summed into one complex coefficient per distinct |kz|, so
//! a voxel costs two multiply-adds per distinct z frequency, not a cosine per term.
//! Operations are applied row by row on the surfaces' row values.
//!
//! The z loop reads contiguous cos and sin tables and is compiled twice, for the baseline
//! x86-64 and for AVX2, chosen at run time (`ZRow`); both do the same operations in the same
//! order (no fused multiply-adds), so the output does not depend on the CPU. The AVX2 form's
//! inner loop is `vmulpd`, `vmulpd`, `vsubpd`, `vaddpd` and `vcvtpd2ps` on four samples at a
//! time (checked in the disassembly once).

use crate::grid::{Domain, Tile};
use crate::model::{Expr, Extremum, PeriodicSurface, Term};
use rayon::prelude::*;

/// Why a model cannot be evaluated pointwise.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error(
        "conv(…) has no pointwise value: lower the model first (cand_gpu::spectral::lower turns each convolution into a cosine sum, exactly or by FFT)"
    )]
    /// The expression holds a convolution, which has no value at a point.
    ConvNotSupported,
    #[error("the output holds {got} values but the tile has {want} samples")]
    /// The output buffer does not match the tile.
    OutputSize {
        /// Samples in the tile.
        want: u64,
        /// Values the buffer holds.
        got: usize,
    },
    /// The tree crosses a limit of [`crate::model::limits`] (which model files are held to
    /// when they are loaded): evaluation recurses once per level.
    #[error("{0}: build a smaller tree (model files are checked for this when they are loaded)")]
    Limits(String),
}

/// One surface's terms grouped by |kz|: the per-row work of the separable method.
#[derive(Clone, Debug)]
struct Separable {
    /// Per term: A e^{ip}, kx, ky, the group it joins and whether it joins conjugated (kz < 0).
    terms: Vec<SepTerm>,
    /// The distinct |kz| values; group 0 may be kz = 0.
    kz: Vec<f64>,
    level: f64,
}

/// One term of a surface in separable form: A e^{ip}, kx, ky, and whether it joins its
/// group conjugated (kz < 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SepTerm {
    /// Re(A e^{ip}).
    pub re: f64,
    /// Im(A e^{ip}).
    pub im: f64,
    /// The wave vector's x component (radians per cell).
    pub kx: f64,
    /// The wave vector's y component.
    pub ky: f64,
    /// Index of the term's |kz| group within its surface.
    pub group: usize,
    /// Whether kz < 0: the term joins its |kz| group conjugated.
    pub conj: bool,
}

/// `terms` in separable form, grouped by |kz|: each term, and the distinct |kz| in order of
/// first appearance (the CPU and the GPU engine group alike).
pub fn group_by_kz<'a>(terms: impl IntoIterator<Item = &'a Term>) -> (Vec<SepTerm>, Vec<f64>) {
    let mut kz: Vec<f64> = Vec::new();
    let terms = terms
        .into_iter()
        .map(|t| {
            let k = t.wave_vector();
            let mag = k[2].abs();
            let group = kz.iter().position(|&g| g == mag).unwrap_or_else(|| {
                kz.push(mag);
                kz.len() - 1
            });
            SepTerm {
                re: t.a * t.p.cos(),
                im: t.a * t.p.sin(),
                kx: k[0],
                ky: k[1],
                group,
                conj: k[2] < 0.0,
            }
        })
        .collect();
    (terms, kz)
}

impl Separable {
    fn new(s: &PeriodicSurface) -> Self {
        let (terms, kz) = group_by_kz(s.terms.iter().filter(|t| t.a != 0.0));
        Separable {
            terms,
            kz,
            level: s.level,
        }
    }
}

/// Per-tile tables of one surface: e^{i kx x_i}, e^{i ky y_j} per term and e^{i kz z_k} per
/// group. The z tables are split into cosines and sines, each contiguous along the row, so
/// that the inner loop reads two plain f64 streams and the compiler vectorises it.
struct Tables {
    /// A e^{ip} e^{i kx x_i} for term n at `i * terms + n`, conjugated for a term with kz < 0
    /// (which joins its group conjugated): one row's terms are contiguous.
    ex: Vec<(f64, f64)>,
    /// e^{i ky y_j} at `j * terms + n`, conjugated alike, so that the product of the two is
    /// what the term adds to its group's coefficient.
    ey: Vec<(f64, f64)>,
    /// cos(kz z_k), group after group, `nz` values each.
    ez_cos: Vec<f64>,
    /// sin(kz z_k), laid out as `ez_cos`.
    ez_sin: Vec<f64>,
}

fn cis(a: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (c, s)
}

/// A model's field ready to be sampled over one domain: plan once, evaluate many tiles.
pub struct Evaluator {
    expr: Expr,
    surfaces: Vec<PeriodicSurface>,
    separable: Vec<Separable>,
    domain: Domain,
}

impl Evaluator {
    /// Prepares `expr` over `surfaces` for sampling `domain`.
    ///
    /// # Errors
    /// [`EvalError::ConvNotSupported`] when the expression contains a convolution,
    /// [`EvalError::Limits`] when it is deeper or larger than [`crate::model::limits`] allow.
    pub fn new(expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain) -> Result<Self, EvalError> {
        expr.check_limits().map_err(EvalError::Limits)?;
        if expr.has_conv() {
            return Err(EvalError::ConvNotSupported);
        }
        Ok(Evaluator {
            expr: expr.clone(),
            surfaces: surfaces.to_vec(),
            separable: surfaces.iter().map(Separable::new).collect(),
            domain,
        })
    }

    /// The domain this evaluator samples.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    fn tables(&self, s: &Separable, tile: &Tile) -> Tables {
        let d = &self.domain;
        let axis = |a: usize| (tile.start[a]..tile.start[a] + tile.size[a]).map(move |n| d.coord(a, n));
        let conj = |(re, im): (f64, f64), c: bool| if c { (re, -im) } else { (re, im) };
        let ex = axis(0)
            .flat_map(|x| {
                s.terms.iter().map(move |t| {
                    let (c, si) = cis(t.kx * x);
                    conj((t.re * c - t.im * si, t.re * si + t.im * c), t.conj)
                })
            })
            .collect();
        let ey = axis(1)
            .flat_map(|y| s.terms.iter().map(move |t| conj(cis(t.ky * y), t.conj)))
            .collect();
        let (mut ez_cos, mut ez_sin) = (Vec::new(), Vec::new());
        for &kz in &s.kz {
            for (c, s) in axis(2).map(|z| cis(kz * z)) {
                ez_cos.push(c);
                ez_sin.push(s);
            }
        }
        Tables { ex, ey, ez_cos, ez_sin }
    }

    /// Evaluates the field over `tile` into `out` (C order within the tile).
    ///
    /// # Errors
    /// [`EvalError::OutputSize`] when `out` does not hold exactly `tile.len()` values.
    pub fn eval_tile<T: Sample>(&self, tile: &Tile, out: &mut [T]) -> Result<(), EvalError> {
        if out.len() as u64 != tile.len() {
            return Err(EvalError::OutputSize {
                want: tile.len(),
                got: out.len(),
            });
        }
        if tile.is_empty() {
            return Ok(());
        }
        let tables: Vec<Tables> = self.separable.iter().map(|s| self.tables(s, tile)).collect();
        let (ny, nz) = (tile.size[1] as usize, tile.size[2] as usize);
        // Tasks of whole rows, about 16 Ki samples each: large enough that rayon's per-task
        // cost vanishes, small enough that both cores stay busy to the end of a tile.
        let rows_per_task = (16384 / nz).max(1);
        out.par_chunks_mut(nz * rows_per_task).enumerate().for_each_init(
            || Rows {
                free: Vec::new(),
                coeff: Vec::new(),
                nz,
            },
            |rows, (task, block)| {
                for (r, dst) in block.chunks_mut(nz).enumerate() {
                    let row = task * rows_per_task + r;
                    let ctx = RowCtx {
                        i: row / ny,
                        j: row % ny,
                        tile,
                        tables: &tables,
                    };
                    if let Expr::Surface(s) = self.expr {
                        // The common case: the sum goes straight into the output row.
                        self.surface_row(s, &ctx, dst, &mut rows.coeff);
                    } else {
                        let buf = self.row(&self.expr, &ctx, rows);
                        dst.iter_mut().zip(&buf).for_each(|(d, &v)| *d = T::from_f64(v));
                        rows.give(buf);
                    }
                }
            },
        );
        Ok(())
    }

    /// The field over the whole domain, in C order. For tests and small domains.
    pub fn eval_all<T: Sample>(&self) -> Vec<T> {
        let tile = self.domain.full_tile();
        let mut out = vec![T::from_f64(0.0); tile.len() as usize];
        self.eval_tile(&tile, &mut out).expect("sized to the tile");
        out
    }

    /// One row of surface `s` written straight into `out`: the per-group sums are formed in
    /// short f64 chunks that stay in L1, then stored as `T`.
    fn surface_row<T: Sample>(&self, s: usize, ctx: &RowCtx, out: &mut [T], coeff: &mut Vec<(f64, f64)>) {
        let sep = &self.separable[s];
        let tab = &ctx.tables[s];
        let nt = sep.terms.len();
        coeff.clear();
        coeff.resize(sep.kz.len(), (0.0, 0.0));
        let (xs, ys) = (&tab.ex[ctx.i * nt..][..nt], &tab.ey[ctx.j * nt..][..nt]);
        for ((t, &(xr, xi)), &(yr, yi)) in sep.terms.iter().zip(xs).zip(ys) {
            let c = &mut coeff[t.group];
            c.0 += xr * yr - xi * yi;
            c.1 += xr * yi + xi * yr;
        }
        // The kz = 0 group is constant along the row.
        let base = coeff
            .iter()
            .zip(&sep.kz)
            .filter(|(_, &kz)| kz == 0.0)
            .map(|(c, _)| c.0)
            .sum::<f64>()
            - sep.level;
        let row = ZRow {
            base,
            coeff,
            kz: &sep.kz,
            ez_cos: &tab.ez_cos,
            ez_sin: &tab.ez_sin,
        };
        row.sum_dispatch(out);
    }

    /// One row of `e`, in a buffer taken from `rows`.
    fn row(&self, e: &Expr, ctx: &RowCtx, rows: &mut Rows) -> Vec<f64> {
        let mut out = match e {
            Expr::Num(c) => {
                let mut b = rows.take();
                b.fill(*c);
                return b;
            }
            Expr::Coord(a) => {
                let mut b = rows.take();
                let d = &self.domain;
                match a {
                    0 => b.fill(d.coord(0, ctx.tile.start[0] + ctx.i as u64)),
                    1 => b.fill(d.coord(1, ctx.tile.start[1] + ctx.j as u64)),
                    _ => b
                        .iter_mut()
                        .enumerate()
                        .for_each(|(k, v)| *v = d.coord(2, ctx.tile.start[2] + k as u64)),
                }
                return b;
            }
            Expr::Surface(s) => {
                let mut b = rows.take();
                let mut coeff = std::mem::take(&mut rows.coeff);
                self.surface_row(*s, ctx, &mut b, &mut coeff);
                rows.coeff = coeff;
                return b;
            }
            Expr::Neg(a) | Expr::Abs(a) | Expr::Pow(a, _) => self.row(a, ctx, rows),
            Expr::Binary(_, a, _) | Expr::Modulate(a, _, _) => self.row(a, ctx, rows),
            Expr::Extremum(_, xs) | Expr::Intersection(xs, _) => self.row(&xs[0], ctx, rows),
            Expr::Conv(..) => unreachable!("rejected by Evaluator::new"),
        };
        match e {
            Expr::Neg(_) => out.iter_mut().for_each(|v| *v = -*v),
            Expr::Abs(_) => out.iter_mut().for_each(|v| *v = v.abs()),
            Expr::Pow(_, n) => out.iter_mut().for_each(|v| *v = v.powi(*n)),
            Expr::Binary(op, _, b) => {
                let rhs = self.row(b, ctx, rows);
                let op = *op;
                out.iter_mut().zip(&rhs).for_each(|(v, &w)| *v = op.apply(*v, w));
                rows.give(rhs);
            }
            Expr::Modulate(_, b, m) => {
                let rhs = self.row(b, ctx, rows);
                out.iter_mut().zip(&rhs).for_each(|(v, &w)| *v += w / m);
                rows.give(rhs);
            }
            Expr::Extremum(kind, xs) => {
                for x in &xs[1..] {
                    let rhs = self.row(x, ctx, rows);
                    let f = if *kind == Extremum::Min {
                        crate::model::expr::min_nan
                    } else {
                        crate::model::expr::max_nan
                    };
                    out.iter_mut().zip(&rhs).for_each(|(v, &w)| *v = f(*v, w));
                    rows.give(rhs);
                }
            }
            Expr::Intersection(xs, bs) => {
                out.iter_mut().for_each(|v| *v = (*v - bs[0]).powi(2));
                for (x, b) in xs[1..].iter().zip(&bs[1..]) {
                    let rhs = self.row(x, ctx, rows);
                    out.iter_mut().zip(&rhs).for_each(|(v, &w)| *v += (w - b).powi(2));
                    rows.give(rhs);
                }
            }
            _ => unreachable!("leaves returned above"),
        }
        out
    }

    /// The field at one point: the same semantics as a sample, for checking and refinement.
    pub fn eval_point(&self, r: [f64; 3]) -> f64 {
        self.expr.eval(&self.surfaces, r)
    }
}

/// The z part of one surface row: `base` plus each varying |kz| group's coefficient times
/// its cos/sin table, summed in group order and stored as `T`.
struct ZRow<'a> {
    base: f64,
    coeff: &'a [(f64, f64)],
    kz: &'a [f64],
    ez_cos: &'a [f64],
    ez_sin: &'a [f64],
}

impl ZRow<'_> {
    /// [`sum`](Self::sum) compiled for the widest vectors the CPU has: the same operations in
    /// the same order (no fused multiply-adds), so every form gives the same bits.
    fn sum_dispatch<T: Sample>(&self, out: &mut [T]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, as just checked.
            return unsafe { self.sum_avx2(out) };
        }
        self.sum(out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sum_avx2<T: Sample>(&self, out: &mut [T]) {
        self.sum(out)
    }

    /// Short f64 chunks that stay in L1; each loop reads contiguous streams, so it vectorises.
    #[inline(always)]
    fn sum<T: Sample>(&self, out: &mut [T]) {
        const CHUNK: usize = 64;
        // The groups that vary along z are added to `base` one after the other, in order (as
        // the GPU kernel does); the last one goes straight into the output.
        let varying = |g: &usize| self.kz[*g] != 0.0;
        let last = (0..self.coeff.len()).rev().find(varying);
        let first = (0..self.coeff.len()).find(varying).unwrap_or(0);
        let two = (0..self.coeff.len()).filter(varying).count() == 2;
        let mut acc = [0.0f64; CHUNK];
        let (ec, es) = (self.ez_cos, self.ez_sin);
        let (base, nz) = (self.base, out.len());
        for start in (0..nz).step_by(CHUNK) {
            let len = CHUNK.min(nz - start);
            let dst = &mut out[start..start + len];
            let Some(last) = last else {
                dst.iter_mut().for_each(|d| *d = T::from_f64(base));
                continue;
            };
            let (ur, ui) = self.coeff[last];
            let at = last * nz + start;
            let (c, s) = (&ec[at..at + len], &es[at..at + len]);
            if first == last {
                for ((d, &c), &s) in dst.iter_mut().zip(c).zip(s) {
                    *d = T::from_f64(base + (ur * c - ui * s));
                }
                continue;
            }
            if two {
                // Two varying groups (I-WP, D): one pass, no partial sums through memory, the
                // same additions in the same order.
                let (vr, vi) = self.coeff[first];
                let at = first * nz + start;
                let (c0, s0) = (&ec[at..at + len], &es[at..at + len]);
                for ((((d, &c0), &s0), &c), &s) in dst.iter_mut().zip(c0).zip(s0).zip(c).zip(s) {
                    *d = T::from_f64((base + (vr * c0 - vi * s0)) + (ur * c - ui * s));
                }
                continue;
            }
            let acc = &mut acc[..len];
            acc.fill(base);
            for g in (first..last).filter(varying) {
                let (ur, ui) = self.coeff[g];
                let at = g * nz + start;
                let (c, s) = (&ec[at..at + len], &es[at..at + len]);
                for ((a, &c), &s) in acc.iter_mut().zip(c).zip(s) {
                    *a += ur * c - ui * s;
                }
            }
            for (((d, &a), &c), &s) in dst.iter_mut().zip(acc.iter()).zip(c).zip(s) {
                *d = T::from_f64(a + (ur * c - ui * s));
            }
        }
    }
}

/// Per-thread row buffers, reused across rows.
struct Rows {
    free: Vec<Vec<f64>>,
    coeff: Vec<(f64, f64)>,
    nz: usize,
}

impl Rows {
    fn take(&mut self) -> Vec<f64> {
        self.free.pop().unwrap_or_else(|| vec![0.0; self.nz])
    }

    fn give(&mut self, b: Vec<f64>) {
        self.free.push(b);
    }
}

struct RowCtx<'a> {
    i: usize,
    j: usize,
    tile: &'a Tile,
    tables: &'a [Tables],
}

/// A sample type a field can be written as.
pub trait Sample: Copy + Send + Sync {
    /// The f64 sample rounded to this type.
    fn from_f64(v: f64) -> Self;
}

impl Sample for f32 {
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Sample for f64 {
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{presets, Binary};

    #[test]
    fn separable_rows_match_pointwise_evaluation() {
        let names = ["G", "I-WP", "X2", "Lidinoid", "mesh"];
        let surfaces: Vec<PeriodicSurface> = names
            .iter()
            .enumerate()
            .map(|(n, name)| {
                presets::find(name)
                    .unwrap()
                    .0
                    .surface(1)
                    .shifted([0.1 * n as f64, -0.2, 0.05])
                    .with_level(0.1 * n as f64)
            })
            .collect();
        let expr = Expr::binary(
            Binary::UnionMin,
            Expr::Modulate(Box::new(Expr::Surface(0)), Box::new(Expr::Surface(1)), 3.0),
            Expr::Intersection(
                vec![Expr::Surface(2), Expr::Surface(3), Expr::Surface(4)],
                vec![0.1, 0.0, -0.2],
            ),
        );
        let domain = Domain::new([2, 1, 3], [5, 7, 4]).unwrap();
        let ev = Evaluator::new(&expr, &surfaces, domain).unwrap();
        let tile = Tile {
            start: [3, 2, 1],
            size: [4, 5, 9],
        };
        let mut out = vec![f64::NAN; tile.len() as usize];
        ev.eval_tile(&tile, &mut out).unwrap();
        for i in 0..4 {
            for j in 0..5 {
                for k in 0..9 {
                    let r = domain.point([3 + i, 2 + j, 1 + k]);
                    let want = expr.eval(&surfaces, r);
                    let got = out[tile.local_offset(i, j, k)];
                    assert!((got - want).abs() < 1e-12, "at {r:?}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn conv_is_a_clear_error() {
        let e = Expr::Conv(Box::new(Expr::Num(1.0)), Box::new(Expr::Num(2.0)));
        let err = Evaluator::new(&e, &[], Domain::cube(1, 4).unwrap()).err().unwrap();
        assert!(err.to_string().contains("FFT"));
    }

    /// The vectorised form of the z sum is chosen by the CPU; every form must give the same
    /// bits as the plain one, on fresh random rows of one to four groups, rows shorter and
    /// longer than a chunk, and a constant group among them.
    #[test]
    fn every_form_of_the_z_sum_gives_the_same_bits() {
        let mut seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
            | 1;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for groups in 1..=4 {
            for nz in [1, 7, 64, 200] {
                let kz: Vec<f64> = (0..groups).map(|g| if g == 1 { 0.0 } else { 1.0 + g as f64 }).collect();
                let coeff: Vec<(f64, f64)> = (0..groups).map(|_| (next(), next())).collect();
                let ez_cos: Vec<f64> = (0..groups * nz).map(|_| next()).collect();
                let ez_sin: Vec<f64> = (0..groups * nz).map(|_| next()).collect();
                let row = ZRow {
                    base: next(),
                    coeff: &coeff,
                    kz: &kz,
                    ez_cos: &ez_cos,
                    ez_sin: &ez_sin,
                };
                let (mut plain, mut chosen) = (vec![0.0f64; nz], vec![0.0f64; nz]);
                row.sum(&mut plain);
                row.sum_dispatch(&mut chosen);
                assert_eq!(
                    plain.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    chosen.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                );
                // And the sum is the one written out: base, then each varying group in order.
                for k in 0..nz {
                    let mut v = row.base;
                    for g in (0..groups).filter(|&g| kz[g] != 0.0) {
                        v += coeff[g].0 * ez_cos[g * nz + k] - coeff[g].1 * ez_sin[g * nz + k];
                    }
                    assert_eq!(v.to_bits(), plain[k].to_bits(), "groups {groups}, nz {nz}, k {k}");
                }
            }
        }
    }
}
