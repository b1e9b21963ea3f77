//! Cosine sums as Fourier series: recognising them in expressions, merging their frequencies
//! and convolving them exactly.

use super::fft::Complex;
use crate::model::{Expr, PeriodicSurface, Term};
use std::collections::BTreeMap;

/// How far h/λ may be from a whole number and still count as one: the tolerance of
/// [`PeriodicSurface::is_cell_periodic`].
pub const PERIODIC_TOLERANCE: f64 = 1e-9;

/// The expression as one cosine sum, when it is a linear combination of surfaces: surfaces,
/// constants, `+`, `−`, negation, products and quotients by constants, and `modulate`.
/// `None` for anything else (min, max, products of fields, coordinates, convolutions).
///
/// The terms of the parts are concatenated, not merged, so the result evaluates to exactly the
/// expression; [`Spectrum::from_surface`] merges equal frequencies.
///
/// ```
/// use cand_gpu::spectral::as_cosine_sum;
/// use cand_gpu::Model;
/// let m = Model::from_toml("[surfaces]\nP = { preset = \"P\" }\nG = { preset = \"G\" }\n[model]\nphi = \"modulate(P, G, 2) - 1\"\n", "x").unwrap();
/// let s = as_cosine_sum(&m.phi, &m.surfaces).unwrap();
/// assert_eq!(s.terms.len(), 3 + 6);
/// assert_eq!(s.level, 1.0);
/// ```
pub fn as_cosine_sum(expr: &Expr, surfaces: &[PeriodicSurface]) -> Option<PeriodicSurface> {
    expr.as_cosine_sum(surfaces)
}

/// A cell-periodic field as its Fourier series: f(r) = Σ_m Re(c_m e^{2πi m·r}) over integer
/// frequency vectors m (cycles per cell), one entry per frequency.
///
/// Each pair ±m is stored once, at the *canonical* one of the two: the one whose last nonzero
/// component is positive (the half-space a real FFT along z keeps). c_0, the mean, is real.
/// A term A cos(2π m·r + p) is c_m = A e^{ip}; at −m it is c_m = A e^{−ip}.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Spectrum {
    coeffs: BTreeMap<[i64; 3], Complex<f64>>,
}

/// Whether m is the representative of ±m that a [`Spectrum`] stores.
pub(crate) fn is_canonical(m: [i64; 3]) -> bool {
    match m.iter().rev().find(|&&c| c != 0) {
        Some(&c) => c > 0,
        None => true,
    }
}

impl Spectrum {
    /// The empty series: the zero field.
    pub fn new() -> Self {
        Self::default()
    }

    /// The spectrum of a cell-periodic surface, equal frequencies merged and its level taken
    /// into the mean.
    ///
    /// # Errors
    /// The index of the first term whose h/λ is not a whole vector (to within
    /// [`PERIODIC_TOLERANCE`]), with that h/λ: such a term does not repeat over one cell.
    pub fn from_surface(s: &PeriodicSurface) -> Result<Self, (usize, [f64; 3])> {
        let mut out = Spectrum::new();
        for (n, t) in s.terms.iter().enumerate() {
            let ratio = t.h.map(|h| h / t.lambda);
            if ratio.iter().any(|f| (f - f.round()).abs() >= PERIODIC_TOLERANCE) {
                return Err((n, ratio));
            }
            out.add_term(ratio.map(|f| f.round() as i64), Complex::from_polar(t.a, t.p));
        }
        if s.level != 0.0 {
            out.add(&[0, 0, 0], Complex::new(-s.level, 0.0));
        }
        Ok(out)
    }

    /// Adds A e^{ip} cos-term at frequency m (any sign), folding it onto the canonical ±m.
    pub fn add_term(&mut self, m: [i64; 3], c: Complex<f64>) {
        if m == [0; 3] {
            // A cos(p): only the real part is a value.
            self.add(&m, Complex::new(c.re, 0.0));
        } else if is_canonical(m) {
            self.add(&m, c);
        } else {
            self.add(&m.map(|x| -x), c.conj());
        }
    }

    fn add(&mut self, m: &[i64; 3], c: Complex<f64>) {
        *self.coeffs.entry(*m).or_insert(Complex::new(0.0, 0.0)) += c;
    }

    /// Sets the coefficient of canonical frequency m (see the type's docs).
    pub(crate) fn insert(&mut self, m: [i64; 3], c: Complex<f64>) {
        debug_assert!(is_canonical(m));
        self.coeffs.insert(m, c);
    }

    /// The coefficient c_m of the term at m, with m in either sign (0 where there is none).
    pub fn coefficient(&self, m: [i64; 3]) -> Complex<f64> {
        if is_canonical(m) {
            self.coeffs.get(&m).copied().unwrap_or_default()
        } else {
            self.coeffs.get(&m.map(|x| -x)).map_or(Complex::default(), |c| c.conj())
        }
    }

    /// The canonical frequencies and their coefficients, in a fixed order.
    pub fn iter(&self) -> impl Iterator<Item = ([i64; 3], Complex<f64>)> + '_ {
        self.coeffs.iter().map(|(m, c)| (*m, *c))
    }

    /// Number of frequencies stored.
    pub fn len(&self) -> usize {
        self.coeffs.len()
    }

    /// Whether no frequency is stored.
    pub fn is_empty(&self) -> bool {
        self.coeffs.is_empty()
    }

    /// The highest |m| along each axis.
    pub fn max_frequency(&self) -> [u64; 3] {
        let mut f = [0u64; 3];
        for m in self.coeffs.keys() {
            for a in 0..3 {
                f[a] = f[a].max(m[a].unsigned_abs());
            }
        }
        f
    }

    /// The convolution ∭ over one cell of f(q) g(r − q) dq, where the cell has physical
    /// volume `volume` and r stays in cell units.
    ///
    /// Over a cell, ∫ e^{2πi m·q} e^{2πi n·(r−q)} dq vanishes unless m = n, so only shared
    /// frequencies survive: cos(k·q + p₁) ⊗ cos(k·(r − q) + p₂) = ½ cos(k·r + p₁ + p₂), and
    /// with k₁ = −k₂ the phase is p₂ − p₁. In coefficients, c_m d_m / 2 for m ≠ 0 and c₀ d₀
    /// for the mean, times the volume. Exact to rounding.
    pub fn convolve(&self, other: &Spectrum, volume: f64) -> Spectrum {
        let (small, large) = if self.len() <= other.len() {
            (self, other)
        } else {
            (other, self)
        };
        let mut out = Spectrum::new();
        for (m, c) in small.iter() {
            if let Some(d) = large.coeffs.get(&m) {
                let half = if m == [0; 3] { 1.0 } else { 0.5 };
                out.insert(m, c * d * (half * volume));
            }
        }
        out
    }

    /// The series as a cosine sum of period-1 terms (λ = 1, h = m), in the spectrum's order;
    /// the mean becomes the term at h = 0. Terms whose magnitude is below 10⁻¹³ of the
    /// largest (cancellations, and frequencies of an exact product that vanish) are dropped.
    pub fn to_surface(&self) -> PeriodicSurface {
        let largest = self.coeffs.values().map(|c| c.norm()).fold(0.0, f64::max);
        let terms = self
            .iter()
            .filter(|(_, c)| c.norm() > 1e-13 * largest)
            .map(|(m, c)| {
                let h = m.map(|x| x as f64);
                if m == [0; 3] {
                    Term::new(c.re, h, 0.0, 1.0)
                } else {
                    Term::new(c.norm(), h, c.arg(), 1.0)
                }
            })
            .collect();
        PeriodicSurface::new(terms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;

    fn model(phi: &str) -> Model {
        let text = format!(
            "[surfaces]\nP = {{ preset = \"P\" }}\nG = {{ preset = \"G\" }}\nB = {{ preset = \"P\", shift = [0.3, 0.3, 0] }}\n[model]\nphi = \"{phi}\"\n"
        );
        Model::from_toml(&text, "test").unwrap()
    }

    #[test]
    fn linear_combinations_are_cosine_sums_and_others_are_not() {
        let r = [0.13, 0.71, 0.42];
        for phi in [
            "P",
            "2 * P - G / 4",
            "-(P + 1)",
            "modulate(P, G, 5)",
            "P * 3 + (-2)",
            "1.5",
        ] {
            let m = model(phi);
            let s = as_cosine_sum(&m.phi, &m.surfaces).unwrap_or_else(|| panic!("{phi}"));
            assert!((s.eval(r) - m.phi.eval(&m.surfaces, r)).abs() < 1e-12, "{phi}");
        }
        for phi in ["P * G", "min(P, G)", "abs(P)", "P + x", "conv(P, G)", "P / G", "P^2"] {
            let m = model(phi);
            assert!(as_cosine_sum(&m.phi, &m.surfaces).is_none(), "{phi}");
        }
    }

    #[test]
    fn spectra_merge_frequencies_and_keep_the_field() {
        let s = PeriodicSurface::new(vec![
            Term::new(1.0, [1.0, 0.0, -1.0], 0.3, 1.0),
            Term::new(0.5, [-1.0, 0.0, 1.0], 0.2, 1.0),
            Term::new(2.0, [2.0, 0.0, 0.0], 0.0, 2.0),
            Term::new(0.7, [0.0; 3], 1.0, 1.0),
        ])
        .with_level(0.25);
        let sp = Spectrum::from_surface(&s).unwrap();
        assert_eq!(sp.len(), 3);
        let back = sp.to_surface();
        for r in [[0.1, 0.2, 0.3], [0.9, 0.5, 0.05]] {
            assert!((back.eval(r) - s.eval(r)).abs() < 1e-12);
        }
        let x2 = PeriodicSurface::new(vec![Term::new(1.0, [1.0, 1.0, 1.0], 0.0, 2.0)]);
        assert_eq!(Spectrum::from_surface(&x2), Err((0, [0.5; 3])));
    }

    #[test]
    fn convolving_cosines_keeps_shared_frequencies_at_half_amplitude() {
        let a = PeriodicSurface::new(vec![Term::new(1.0, [1.0, 0.0, 0.0], 0.4, 1.0)]);
        let b = PeriodicSurface::new(vec![Term::new(3.0, [-1.0, 0.0, 0.0], 0.1, 1.0)]).with_level(2.0);
        let c = Spectrum::from_surface(&a)
            .unwrap()
            .convolve(&Spectrum::from_surface(&b).unwrap(), 2.0)
            .to_surface();
        // k₁ = −k₂: ½ · 1 · 3 · V cos(k₁·r + p₁ − p₂); b's level meets no mean of a.
        let want = |x: f64| 3.0 * (std::f64::consts::TAU * x + 0.4 - 0.1).cos();
        for x in [0.0, 0.3, 0.77] {
            assert!((c.eval([x, 0.5, 0.5]) - want(x)).abs() < 1e-12);
        }
    }
}
