//! Lowering `conv(a, b)` into cosine sums, so that no evaluator ever sees a convolution.
//!
//! The convolution of two cell-periodic fields is cell-periodic, and its Fourier coefficients
//! are the products of the operands' (times the cell volume). So each `conv` node, innermost
//! first, becomes a new periodic surface `conv#1`, `conv#2`, … appended to the model:
//!
//! 1. **Both operands are cosine sums** ([`as_cosine_sum`]): the result is exact, a sum over
//!    their shared frequencies ([`Spectrum::convolve`]).
//! 2. **One operand is a cosine sum** with frequencies m_j: the result is *exactly* a cosine
//!    sum over those m_j, whose coefficients need the other operand's Fourier coefficients at
//!    the m_j. These come from an FFT of that operand sampled on one cell at
//!    [`sampling_resolution`] (at least 64 and 8× the highest frequency present, per axis).
//!    Where the sampled operand is band-limited below the grid's Nyquist frequency minus the
//!    m_j (sums, products and integer powers of surfaces), the coefficients are exact to
//!    rounding (~10⁻¹⁴). Where min, max or abs put creases in it, its spectrum decays slowly
//!    and aliasing adds an error: measured against 256³ samples, at most 5·10⁻⁵ of the
//!    result's largest value for unions of P, G and D.
//! 3. **Neither is**: both are sampled and transformed; the product's terms whose magnitude
//!    is at least [`LowerOptions::tolerance`] (10⁻⁶) of the largest are kept, at most
//!    [`LowerOptions::max_terms`] (4096): more is an error that names the fix. Bins at a
//!    grid's Nyquist frequency are dropped: their sign of frequency is ambiguous, and at 8×
//!    oversampling they hold only aliasing. conv(union_min(P, G), union_max(P, D)) keeps 443
//!    terms, within 10⁻⁴ of its largest value.
//!
//! # Why cosine sums, not an interpolated FFT grid
//! The classic way to use an FFT convolution in a sampler is to keep the result on its grid
//! and interpolate it (tricubically) wherever the sampler asks. Lowering instead keeps the
//! result's Fourier series, which *is* the exact band-limited interpolant of that grid:
//! - **Exactness.** For cosine-sum operands the result is exact at every point, not only at
//!   grid nodes, and its analytic gradient and Laplacian (the foci of §5 use ρ = ∇²φ) are
//!   exact too; tricubic interpolation has O(h⁴) error in values and O(h²) in second
//!   derivatives, and kinks at cell edges.
//! - **No new kernel.** The CPU evaluator and the GPU codegen already evaluate cosine sums
//!   separably; a lowered model needs no 3D texture, no interpolation shader and no halo:
//!   tiles stay independent (design principle 1), and `--res` is free of the FFT grid's size.

use super::algebra::{as_cosine_sum, is_canonical, Spectrum};
use super::fft::{Complex, Fft3, Fft3Planner, FftError};
use super::SpectralError;
use crate::cpu::Evaluator;
use crate::model::{Expr, Model, PeriodicSurface};
use crate::Domain;
use std::sync::Arc;

/// Settings of [`lower_with`]; [`lower`] uses the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct LowerOptions {
    /// Terms of a convolution of two sampled fields are kept when their magnitude is at least
    /// this fraction of the largest one's.
    pub tolerance: f64,
    /// The most terms a convolution of two sampled fields may keep.
    pub max_terms: usize,
    /// The most samples one operand's grid may hold.
    pub max_samples: usize,
    /// Use the exact routes where an operand is a cosine sum (true), or sample every operand
    /// (false, to test the FFT route against the exact one).
    pub exact: bool,
}

impl Default for LowerOptions {
    fn default() -> Self {
        LowerOptions {
            tolerance: 1e-6,
            max_terms: 4096,
            max_samples: 1 << 24,
            exact: true,
        }
    }
}

/// The model with every `conv(a, b)` replaced by a new periodic surface (`conv#1`, …; see the
/// module docs for how). A model without convolutions comes back unchanged.
///
/// # Errors
/// [`SpectralError`] when the tree is beyond [`crate::model::limits`]
/// ([`SpectralError::Limits`]), when an operand is not periodic over the cell (coordinates, or terms
/// such as X2's of period 2), when the sampled route would need too many samples or keep too
/// many terms, or when sampling fails.
pub fn lower(model: &Model) -> Result<Model, SpectralError> {
    lower_with(model, &LowerOptions::default())
}

/// [`lower`] with explicit settings.
///
/// # Errors
/// As [`lower`].
pub fn lower_with(model: &Model, options: &LowerOptions) -> Result<Model, SpectralError> {
    // Lowering walks the tree by recursion: a tree built in code is held to the same limits.
    model.phi.check_limits().map_err(SpectralError::Limits)?;
    if !model.phi.has_conv() {
        return Ok(model.clone());
    }
    let mut l = Lowering {
        names: model.names.clone(),
        surfaces: model.surfaces.clone(),
        options,
        planner: Fft3Planner::new(),
        volume: model.cell.iter().product(),
        count: 0,
    };
    let phi = l.expr(&model.phi)?;
    Ok(Model {
        names: l.names,
        surfaces: l.surfaces,
        phi,
        ..model.clone()
    })
}

/// Samples per cell edge used to transform an operand whose highest frequency along each axis
/// is `max_frequency` (cycles per cell): at least 64 and 8× that frequency, rounded up to a
/// size of the form 2^a 3^b 5^c, which the FFT handles fastest.
pub fn sampling_resolution(max_frequency: [u64; 3]) -> [usize; 3] {
    max_frequency.map(|f| smooth_size(64.max(8 * f as usize)))
}

/// The least n' ≥ n with no prime factor above 5.
fn smooth_size(n: usize) -> usize {
    (n..)
        .find(|&m| {
            let mut r = m;
            for p in [2, 3, 5] {
                while r % p == 0 {
                    r /= p;
                }
            }
            r == 1
        })
        .unwrap_or(n)
}

/// A sampled operand's plan and half-spectrum.
type Transformed = (Arc<Fft3<f64>>, Vec<Complex<f64>>);

struct Lowering<'o> {
    names: Vec<String>,
    surfaces: Vec<PeriodicSurface>,
    options: &'o LowerOptions,
    planner: Fft3Planner<f64>,
    volume: f64,
    count: usize,
}

impl Lowering<'_> {
    fn expr(&mut self, e: &Expr) -> Result<Expr, SpectralError> {
        if !e.has_conv() {
            return Ok(e.clone());
        }
        let b = Box::new;
        Ok(match e {
            Expr::Neg(a) => Expr::Neg(b(self.expr(a)?)),
            Expr::Abs(a) => Expr::Abs(b(self.expr(a)?)),
            Expr::Pow(a, n) => Expr::Pow(b(self.expr(a)?), *n),
            Expr::Binary(op, x, y) => Expr::Binary(*op, b(self.expr(x)?), b(self.expr(y)?)),
            Expr::Extremum(k, xs) => Expr::Extremum(*k, self.list(xs)?),
            Expr::Intersection(xs, levels) => Expr::Intersection(self.list(xs)?, levels.clone()),
            Expr::Modulate(x, y, m) => Expr::Modulate(b(self.expr(x)?), b(self.expr(y)?), *m),
            Expr::Conv(x, y) => {
                let (x, y) = (self.expr(x)?, self.expr(y)?);
                self.conv(&x, &y)?
            }
            leaf => leaf.clone(),
        })
    }

    fn list(&mut self, xs: &[Expr]) -> Result<Vec<Expr>, SpectralError> {
        xs.iter().map(|x| self.expr(x)).collect()
    }

    fn source(&self, e: &Expr) -> String {
        e.to_source(&self.names)
    }

    /// One conv node whose operands are conv-free.
    fn conv(&mut self, a: &Expr, b: &Expr) -> Result<Expr, SpectralError> {
        let (sa, sb) = if self.options.exact {
            (self.exact(a)?, self.exact(b)?)
        } else {
            (None, None)
        };
        let spectrum = match (sa, sb) {
            (Some(sa), Some(sb)) => sa.convolve(&sb, self.volume),
            (Some(known), None) => self.one_sided(b, &known)?,
            (None, Some(known)) => self.one_sided(a, &known)?,
            (None, None) => self.sampled(a, b)?,
        };
        let surface = spectrum.to_surface();
        if surface.terms.is_empty() {
            // The operands share no frequency: the convolution vanishes everywhere.
            return Ok(Expr::Num(0.0));
        }
        self.count += 1;
        // `#` cannot appear in a model file's names, so these never clash with the user's.
        self.names.push(format!("conv#{}", self.count));
        self.surfaces.push(surface);
        Ok(Expr::Surface(self.surfaces.len() - 1))
    }

    /// The operand's spectrum when it is a cosine sum.
    fn exact(&self, e: &Expr) -> Result<Option<Spectrum>, SpectralError> {
        let Some(sum) = as_cosine_sum(e, &self.surfaces) else {
            return Ok(None);
        };
        Spectrum::from_surface(&sum)
            .map(Some)
            .map_err(|(term, ratio)| SpectralError::NotCellPeriodic {
                operand: self.source(e),
                term,
                ratio,
                factor: sum.periodic_factor(),
            })
    }

    /// conv(field, known) with `known` a cosine sum: exactly `known`'s frequencies.
    fn one_sided(&mut self, field: &Expr, known: &Spectrum) -> Result<Spectrum, SpectralError> {
        let res = self.resolution(&[field], known.max_frequency())?;
        let (plan, spec) = self.transform(field, res)?;
        let mut out = Spectrum::new();
        for (m, d) in known.iter() {
            let mut e = coefficient(&plan, &spec, m) * d * self.volume;
            if m == [0; 3] {
                e.im = 0.0;
            }
            out.insert(m, e);
        }
        Ok(out)
    }

    /// conv(a, b) of two sampled fields: the product spectrum, truncated.
    fn sampled(&mut self, a: &Expr, b: &Expr) -> Result<Spectrum, SpectralError> {
        let res = self.resolution(&[a, b], [0; 3])?;
        let (plan, fa) = self.transform(a, res)?;
        let (_, fb) = self.transform(b, res)?;
        let [nx, ny, nz] = plan.shape();
        let nzc = nz / 2 + 1;
        let n = plan.len() as f64;
        let signed = |k: usize, len: usize| -> Option<i64> {
            if len % 2 == 0 && k == len / 2 && len > 1 {
                None
            } else if k > len / 2 {
                Some(k as i64 - len as i64)
            } else {
                Some(k as i64)
            }
        };
        let mut terms: Vec<([i64; 3], Complex<f64>)> = Vec::new();
        for kx in 0..nx {
            for ky in 0..ny {
                for kz in 0..nzc {
                    let (Some(mx), Some(my), Some(mz)) = (signed(kx, nx), signed(ky, ny), signed(kz, nz)) else {
                        continue;
                    };
                    let m = [mx, my, mz];
                    if !is_canonical(m) {
                        continue;
                    }
                    let i = plan.index(kx, ky, kz);
                    // Two-sided coefficients F/N; a canonical pair carries twice their product.
                    let pair = if m == [0; 3] { 1.0 } else { 2.0 };
                    let e = fa[i] * fb[i] * (pair * self.volume / (n * n));
                    if e.norm() > 0.0 {
                        terms.push((m, e));
                    }
                }
            }
        }
        let largest = terms.iter().map(|(_, e)| e.norm()).fold(0.0, f64::max);
        terms.retain(|(_, e)| e.norm() >= self.options.tolerance * largest);
        if terms.len() > self.options.max_terms {
            return Err(SpectralError::TooManyTerms {
                a: self.source(a),
                b: self.source(b),
                count: terms.len(),
                cap: self.options.max_terms,
                tolerance: self.options.tolerance,
            });
        }
        let mut out = Spectrum::new();
        for (m, mut e) in terms {
            if m == [0; 3] {
                e.im = 0.0;
            }
            out.insert(m, e);
        }
        Ok(out)
    }

    /// The grid for sampling `fields` (and resolving `extra` frequencies), after checking that
    /// the fields repeat over the cell.
    fn resolution(&self, fields: &[&Expr], extra: [u64; 3]) -> Result<[usize; 3], SpectralError> {
        let mut f = extra;
        for e in fields {
            if e.uses_coords() {
                return Err(SpectralError::UsesCoordinates {
                    operand: self.source(e),
                });
            }
            for i in surfaces_of(e) {
                let s = &self.surfaces[i];
                let sp = Spectrum::from_surface(s).map_err(|(term, ratio)| SpectralError::NotCellPeriodic {
                    operand: self.names[i].clone(),
                    term,
                    ratio,
                    factor: s.periodic_factor(),
                })?;
                let g = sp.max_frequency();
                for a in 0..3 {
                    f[a] = f[a].max(g[a]);
                }
            }
        }
        let res = sampling_resolution(f);
        if res
            .iter()
            .try_fold(1usize, |n, &r| n.checked_mul(r))
            .is_none_or(|n| n > self.options.max_samples)
        {
            let widest = fields
                .iter()
                .max_by_key(|e| e.depth())
                .map_or(String::new(), |e| self.source(e));
            return Err(SpectralError::TooFine {
                operand: widest,
                res,
                max: self.options.max_samples,
            });
        }
        Ok(res)
    }

    /// Samples `e` over one cell at `res` and transforms it.
    fn transform(&mut self, e: &Expr, res: [usize; 3]) -> Result<Transformed, SpectralError> {
        let domain = Domain::new([1; 3], res.map(|r| r as u32)).map_err(|_| FftError::TooLarge { shape: res })?;
        let values: Vec<f64> = Evaluator::new(e, &self.surfaces, domain)
            .map_err(|source| SpectralError::Sample {
                operand: self.source(e),
                source,
            })?
            .eval_all();
        let plan = self.planner.plan(res)?;
        let mut spec = vec![Complex::default(); plan.spectrum_len()];
        plan.forward(&values, &mut spec)?;
        Ok((plan, spec))
    }
}

/// The two-sided Fourier coefficient at m (either sign) of a field whose half-spectrum is
/// `spec`: F(m) / N, with F(−m) = conj F(m).
fn coefficient(plan: &Fft3<f64>, spec: &[Complex<f64>], m: [i64; 3]) -> Complex<f64> {
    let [nx, ny, _] = plan.shape();
    let (m, conj) = if m[2] < 0 { (m.map(|x| -x), true) } else { (m, false) };
    let wrap = |k: i64, n: usize| k.rem_euclid(n as i64) as usize;
    let c = spec[plan.index(wrap(m[0], nx), wrap(m[1], ny), m[2] as usize)] / plan.len() as f64;
    if conj {
        c.conj()
    } else {
        c
    }
}

/// The indices of the surfaces an expression refers to.
fn surfaces_of(e: &Expr) -> Vec<usize> {
    let mut out = Vec::new();
    let mut stack = vec![e];
    while let Some(x) = stack.pop() {
        if let Expr::Surface(i) = x {
            if !out.contains(i) {
                out.push(*i);
            }
        }
        stack.extend(x.children());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(surfaces: &str, phi: &str) -> Model {
        Model::from_toml(&format!("[surfaces]\n{surfaces}\n[model]\nphi = \"{phi}\"\n"), "test").unwrap()
    }

    #[test]
    fn trees_built_in_code_beyond_the_limits_are_refused() {
        let mut m = model("A = { preset = \"P\" }", "conv(A, A)");
        for _ in 0..1_000 {
            m.phi = Expr::binary(crate::model::Binary::Add, m.phi, Expr::Num(1.0));
        }
        let e = lower(&m).unwrap_err();
        assert!(matches!(e, SpectralError::Limits(_)), "{e}");
        assert!(e.to_string().contains("MAX_DEPTH"), "{e}");
    }

    #[test]
    fn resolutions_are_fft_friendly_and_oversampled() {
        assert_eq!(sampling_resolution([0, 1, 2]), [64, 64, 64]);
        assert_eq!(sampling_resolution([10, 9, 17]), [80, 72, 144]);
        assert_eq!(smooth_size(121), 125);
    }

    #[test]
    fn models_without_conv_come_back_unchanged() {
        let m = model("G = { preset = \"G\" }", "G + 1");
        assert_eq!(lower(&m).unwrap(), m);
    }

    #[test]
    fn disjoint_frequencies_convolve_to_zero_and_names_count_up() {
        let m = model(
            "P = { preset = \"P\" }\nG = { preset = \"G\" }",
            "conv(P, G) + conv(P, P) + conv(conv(P, P), P)",
        );
        let l = lower(&m).unwrap();
        assert!(!l.phi.has_conv());
        assert_eq!(&l.names[2..], ["conv#1", "conv#2", "conv#3"]);
        // conv(P, P) = ½ P in a unit cell; conv(½P, P) = ¼ P.
        let r = [0.1, 0.4, 0.7];
        let p = m.surfaces[0].eval(r);
        assert!((l.phi.eval(&l.surfaces, r) - 0.75 * p).abs() < 1e-12);
    }

    #[test]
    fn the_cell_volume_scales_the_integral() {
        let mut m = model("P = { preset = \"P\" }", "conv(P, P)");
        m.cell = [2.0, 3.0, 0.5];
        let l = lower(&m).unwrap();
        let r = [0.2, 0.3, 0.9];
        assert!((l.phi.eval(&l.surfaces, r) - 1.5 * m.surfaces[0].eval(r)).abs() < 1e-12);
    }

    #[test]
    fn periodic_factors() {
        let x2 = crate::Model::preset("X2").unwrap();
        assert_eq!(x2.surfaces[0].periodic_factor(), Some(2));
        let odd = PeriodicSurface::new(vec![crate::Term::new(1.0, [0.1234567, 0.0, 0.0], 0.0, 1.0)]);
        assert_eq!(odd.periodic_factor(), None);
    }
}
