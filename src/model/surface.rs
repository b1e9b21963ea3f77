//! Periodic surfaces (Eq. 1) and their periodic vectors ⟨A, H, P, Λ⟩ (Eq. 3).

use std::f64::consts::TAU;

/// One term A cos(2π h·r / λ + p) of a periodic surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Term {
    /// Magnitude A_k.
    pub a: f64,
    /// Reciprocal lattice vector h_k.
    pub h: [f64; 3],
    /// Phase shift p_k, in radians.
    pub p: f64,
    /// Period length λ_k (> 0).
    pub lambda: f64,
}

impl Term {
    /// A cos(2π h·r/λ + p).
    pub fn new(a: f64, h: [f64; 3], p: f64, lambda: f64) -> Self {
        Term { a, h, p, lambda }
    }

    /// The angular wave vector 2π h / λ: the term is A cos(k·r + p).
    #[inline]
    pub fn wave_vector(&self) -> [f64; 3] {
        self.h.map(|h| TAU * h / self.lambda)
    }

    #[inline]
    fn phase_at(&self, r: [f64; 3]) -> f64 {
        let k = self.wave_vector();
        k[0] * r[0] + k[1] * r[1] + k[2] * r[2] + self.p
    }
}

/// φ(r) = Σ_k A_k cos(2π h_k·r/λ_k + p_k) − C (Eq. 1), with r in cell units.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PeriodicSurface {
    /// The rows of the periodic vector ⟨A, H, P, Λ⟩.
    pub terms: Vec<Term>,
    /// The level C subtracted from the sum.
    pub level: f64,
}

impl PeriodicSurface {
    /// A surface of these terms at level 0.
    pub fn new(terms: Vec<Term>) -> Self {
        PeriodicSurface { terms, level: 0.0 }
    }

    /// Builds a surface from the columns of its periodic vector (Eq. 3).
    ///
    /// # Panics
    /// When the columns differ in length; model files are validated before they get here.
    pub fn from_vector(a: &[f64], h: &[[f64; 3]], p: &[f64], lambda: &[f64]) -> Self {
        assert!(a.len() == h.len() && a.len() == p.len() && a.len() == lambda.len());
        let terms = (0..a.len()).map(|k| Term::new(a[k], h[k], p[k], lambda[k])).collect();
        PeriodicSurface::new(terms)
    }

    /// φ(r).
    pub fn eval(&self, r: [f64; 3]) -> f64 {
        self.terms.iter().map(|t| t.a * t.phase_at(r).cos()).sum::<f64>() - self.level
    }

    /// ∇φ(r), analytic.
    pub fn gradient(&self, r: [f64; 3]) -> [f64; 3] {
        let mut g = [0.0; 3];
        for t in &self.terms {
            let s = -t.a * t.phase_at(r).sin();
            let k = t.wave_vector();
            for a in 0..3 {
                g[a] += s * k[a];
            }
        }
        g
    }

    /// ∇²φ(r), analytic: each term contributes −|k|² A cos(k·r + p).
    pub fn laplacian(&self, r: [f64; 3]) -> f64 {
        self.terms
            .iter()
            .map(|t| {
                let k = t.wave_vector();
                -(k[0] * k[0] + k[1] * k[1] + k[2] * k[2]) * t.a * t.phase_at(r).cos()
            })
            .sum()
    }

    /// The Hessian of φ at r, analytic (row-major 3×3).
    pub fn hessian(&self, r: [f64; 3]) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        for t in &self.terms {
            let c = -t.a * t.phase_at(r).cos();
            let k = t.wave_vector();
            for a in 0..3 {
                for b in 0..3 {
                    m[a][b] += c * k[a] * k[b];
                }
            }
        }
        m
    }

    /// φ(r + t): the same surface moved by −t (Fig. 7's B is A shifted by [0.3, 0.3, 0]).
    pub fn shifted(mut self, t: [f64; 3]) -> Self {
        for term in &mut self.terms {
            let k = term.wave_vector();
            term.p += k[0] * t[0] + k[1] * t[1] + k[2] * t[2];
        }
        self
    }

    /// φ(r ⊘ s): the cell stretched by `s` along each axis.
    pub fn scaled(mut self, s: [f64; 3]) -> Self {
        for term in &mut self.terms {
            for a in 0..3 {
                term.h[a] /= s[a];
            }
        }
        self
    }

    /// The same sum with its level C set to `c`.
    pub fn with_level(mut self, c: f64) -> Self {
        self.level = c;
        self
    }

    /// Σ_k |A_k|: a bound on |φ + C| and the scale of the GPU's error bound.
    pub fn amplitude(&self) -> f64 {
        self.terms.iter().map(|t| t.a.abs()).sum()
    }

    /// The same sum times `f`.
    pub fn times(mut self, f: f64) -> Self {
        for t in &mut self.terms {
            t.a *= f;
        }
        self.level *= f;
        self
    }

    /// The sum of two surfaces: the terms of both, the levels added.
    pub fn plus(mut self, other: &PeriodicSurface) -> Self {
        self.terms.extend_from_slice(&other.terms);
        self.level += other.level;
        self
    }

    /// True when every term repeats over one cell: each h_k / λ_k is an integer vector.
    pub fn is_cell_periodic(&self) -> bool {
        self.periodic_factor_within(1) == Some(1)
    }

    /// The least n ≤ 64 for which every n·h_k/λ_k is whole: the surface repeats over n cells
    /// along every axis (X2 gives 2). `None` when no such n exists.
    pub fn periodic_factor(&self) -> Option<u32> {
        self.periodic_factor_within(64)
    }

    /// What makes a surface with this [`periodic_factor`](Self::periodic_factor) repeat over one
    /// cell, in words for a message.
    pub fn repeat_fix(factor: Option<u32>) -> String {
        match factor {
            Some(n) => format!(
                "the same geometry on a cell {n} times larger does repeat: give every surface `scale = {}` \
                 (shifts divided by {n}) and multiply the model's `cell` by {n}",
                1.0 / n as f64
            ),
            None => "make every h/λ a whole number (λ a divisor of h along each axis)".into(),
        }
    }

    fn periodic_factor_within(&self, most: u32) -> Option<u32> {
        (1..=most).find(|&n| {
            self.terms.iter().all(|t| {
                t.h.iter().all(|h| {
                    let f = n as f64 * h / t.lambda;
                    (f - f.round()).abs() < 1e-9 * n as f64
                })
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gyroid_like() -> PeriodicSurface {
        PeriodicSurface::new(vec![
            Term::new(1.3, [1.0, -2.0, 0.5], 0.4, 1.0),
            Term::new(-0.7, [0.0, 3.0, 1.0], -1.1, 0.5),
            Term::new(0.2, [2.0, 1.0, -1.0], 2.0, 2.0),
        ])
        .with_level(0.1)
    }

    fn fd_grad(s: &PeriodicSurface, r: [f64; 3], h: f64) -> [f64; 3] {
        [0, 1, 2].map(|a| {
            let (mut p, mut m) = (r, r);
            p[a] += h;
            m[a] -= h;
            (s.eval(p) - s.eval(m)) / (2.0 * h)
        })
    }

    #[test]
    fn gradient_and_laplacian_match_finite_differences() {
        let s = gyroid_like();
        for r in [[0.1, 0.2, 0.3], [0.77, -0.4, 1.9], [0.0, 0.0, 0.0]] {
            let g = s.gradient(r);
            let f = fd_grad(&s, r, 1e-5);
            for a in 0..3 {
                assert!((g[a] - f[a]).abs() < 1e-6 * (1.0 + g[a].abs()), "{g:?} vs {f:?}");
            }
            let h = 1e-4;
            let lap_fd: f64 = (0..3)
                .map(|a| {
                    let (mut p, mut m) = (r, r);
                    p[a] += h;
                    m[a] -= h;
                    (s.eval(p) - 2.0 * s.eval(r) + s.eval(m)) / (h * h)
                })
                .sum();
            assert!((s.laplacian(r) - lap_fd).abs() < 1e-4 * (1.0 + lap_fd.abs()));
            let hs = s.hessian(r);
            assert!((hs[0][0] + hs[1][1] + hs[2][2] - s.laplacian(r)).abs() < 1e-9);
        }
    }

    #[test]
    fn shift_scale_level() {
        let s = gyroid_like();
        let t = [0.3, 0.3, 0.0];
        let r = [0.12, 0.55, 0.9];
        let moved = s.clone().shifted(t);
        assert!((moved.eval(r) - s.eval([r[0] + 0.3, r[1] + 0.3, r[2]])).abs() < 1e-12);
        let sc = s.clone().scaled([2.0, 1.0, 0.5]);
        assert!((sc.eval(r) - s.eval([r[0] / 2.0, r[1], r[2] / 0.5])).abs() < 1e-12);
        assert!((s.clone().with_level(0.6).eval(r) - (s.eval(r) + 0.1 - 0.6)).abs() < 1e-12);
    }
}
