//! The symmetry-adapted cosine basis: the real functions a [`Symmetry`] allows, family by
//! family in order of |h|².
//!
//! A *family* is the set of integer frequencies h that the 48 signed permutations of the cube
//! make of one h: (1, 0, 0) gives the six ±x, ±y, ±z. Averaging e^{2πi h·x} over the group
//! with the character,
//!
//! P e^{2πi h·x} = (1/|G|) Σ_g χ(g) e^{2πi h·(R_g x + t_g)},
//!
//! gives a function f with f(g x) = χ(g) f(x) for every operation g; its real and imaginary
//! parts are two real such functions. Within a family, those of independent coefficient
//! vectors are kept, as they come (a family of P gives cos X + cos Y + cos Z, not an
//! orthonormalised mixture): zero where the symmetry forbids the family, one or a few where it
//! allows it. The constant function is a family of its own, allowed only where no operation
//! changes the sign of φ.

use super::symmetry::{cube_point_group, Symmetry, TRANSLATION_GRID};
use crate::model::surface::{PeriodicSurface, Term};
use std::f64::consts::{FRAC_1_SQRT_2, TAU};

/// The most families `--families` may ask for: past this the basis has thousands of
/// functions and the least-squares problem tens of megabytes, and no preset needs as many.
pub const MAX_FAMILIES: usize = 40;

/// The most waves (distinct frequencies, ±h counted once) a basis may hold.
pub const MAX_WAVES: usize = 4096;

/// Families are searched up to this |h|², so that a symmetry that forbids almost every
/// frequency still ends the search.
const MAX_NORM2: i32 = 3 * 40 * 40;

/// α cos(2π m·x) + β sin(2π m·x), one wave of a basis function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wave {
    /// The frequency, in cycles per cell; of ±m the one whose last nonzero component is positive.
    pub m: [i32; 3],
    /// α.
    pub cos: f64,
    /// β.
    pub sin: f64,
}

/// A real function allowed by the symmetry: a sum of waves of one family.
#[derive(Clone, Debug, PartialEq)]
pub struct Function {
    /// Which family (index into [`Basis::families`]) it belongs to.
    pub family: usize,
    /// Its waves.
    pub waves: Vec<Wave>,
}

/// One family of frequencies and how many basis functions it gave.
#[derive(Clone, Debug, PartialEq)]
pub struct Family {
    /// The representative h, components sorted descending and non-negative: (2, 1, 0).
    pub h: [i32; 3],
    /// |h|².
    pub norm2: i32,
    /// The number of basis functions of this family.
    pub functions: usize,
}

/// The basis: the constant where it is allowed, then the functions of the first families
/// that give any.
#[derive(Clone, Debug, PartialEq)]
pub struct Basis {
    /// The families in order of |h|², then of h; the constant, where allowed, is family 0
    /// with h = (0, 0, 0).
    pub families: Vec<Family>,
    /// The functions, family by family.
    pub functions: Vec<Function>,
}

/// Why no basis could be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BasisError {
    /// Zero families asked for.
    #[error("--families 0 asks for no cosines: give at least 1, e.g. --families 5")]
    NoFamilies,
    /// More families than [`MAX_FAMILIES`].
    #[error(
        "--families {0} is more than the {MAX_FAMILIES} this engine fits (the basis would grow past thousands of \
         cosines, and no cubic minimal surface needs as many): give at most {MAX_FAMILIES}, e.g. --families 5"
    )]
    TooManyFamilies(usize),
    /// The basis would hold more than [`MAX_WAVES`] waves.
    #[error("{families} families hold {waves} distinct cosines, more than the {MAX_WAVES} this engine fits: ask for fewer families")]
    TooManyWaves {
        /// Families asked for.
        families: usize,
        /// Waves they hold.
        waves: usize,
    },
    /// The symmetry forbids all but a few families up to the search bound.
    #[error("the symmetry allows only {found} families with |h|² ≤ {MAX_NORM2}: ask for at most {found}")]
    TooFewAllowed {
        /// Families found.
        found: usize,
    },
}

/// e^{2πi k/8} for k in 0..8, with the exact values of the eighth roots of unity, so that
/// coefficients that vanish by symmetry come out as zeros, not as 1e-17.
fn root_of_unity(k: i32) -> (f64, f64) {
    const S: f64 = FRAC_1_SQRT_2;
    const TABLE: [(f64, f64); 8] = [
        (1.0, 0.0),
        (S, S),
        (0.0, 1.0),
        (-S, S),
        (-1.0, 0.0),
        (-S, -S),
        (0.0, -1.0),
        (S, -S),
    ];
    debug_assert_eq!(TRANSLATION_GRID, 8);
    TABLE[k.rem_euclid(8) as usize]
}

/// Whether m is the one of ±m whose last nonzero component is positive.
pub fn is_canonical(m: [i32; 3]) -> bool {
    match m.iter().rev().find(|&&c| c != 0) {
        Some(&c) => c > 0,
        None => true,
    }
}

/// The distinct signed permutations of h.
fn orbit(h: [i32; 3]) -> Vec<[i32; 3]> {
    let mut out: Vec<[i32; 3]> = cube_point_group()
        .iter()
        .map(|r| [0, 1, 2].map(|a| (0..3).map(|b| r[a][b] * h[b]).sum()))
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The representatives (a ≥ b ≥ c ≥ 0) of the families with |h|² = n, in descending order of h.
fn families_of_norm(n: i32) -> Vec<[i32; 3]> {
    let mut out = Vec::new();
    let top = (n as f64).sqrt() as i32 + 1;
    for a in 0..=top {
        for b in 0..=a {
            for c in 0..=b {
                if a * a + b * b + c * c == n {
                    out.push([a, b, c]);
                }
            }
        }
    }
    out.reverse();
    out
}

/// The functions one family gives under the symmetry: the independent real and imaginary
/// parts of the group averages of e^{2πi h·x} over h in the family.
fn family_functions(symmetry: &Symmetry, h: [i32; 3]) -> Vec<Vec<Wave>> {
    let members = orbit(h);
    let waves: Vec<[i32; 3]> = members.iter().copied().filter(|&m| is_canonical(m)).collect();
    let index = |m: [i32; 3]| {
        waves
            .binary_search(&m)
            .expect("the orbit is closed under the point group")
    };
    let mut kept: Vec<Vec<f64>> = Vec::new();
    let mut residuals: Vec<Vec<f64>> = Vec::new();
    for &h in &members {
        // The coefficients c_m of P e^{2πi h·x} at canonical m, as (α, β) per wave for Re
        // and for Im.
        let mut re = vec![0.0; 2 * waves.len()];
        let mut im = vec![0.0; 2 * waves.len()];
        for op in &symmetry.ops {
            // The operation contributes κ e^{iθ_m}, κ = χ e^{2πi h·t}, θ_m = 2π m·x, m = Rᵀ h.
            let m = op.transpose_times(h);
            let (c, s) = root_of_unity(op.phase_eighths(h));
            let (kr, ki) = (op.sign as f64 * c, op.sign as f64 * s);
            // Re(κ e^{iθ}) = Re κ cos θ − Im κ sin θ and Im(κ e^{iθ}) = Im κ cos θ + Re κ sin θ;
            // at m = −m', sin θ_m = −sin θ_m' flips the sines.
            let (k, flip) = if is_canonical(m) {
                (index(m), 1.0)
            } else {
                (index(m.map(|x| -x)), -1.0)
            };
            re[2 * k] += kr;
            re[2 * k + 1] -= flip * ki;
            im[2 * k] += ki;
            im[2 * k + 1] += flip * kr;
        }
        for candidate in [re, im] {
            let norm = candidate.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm < 1e-9 {
                continue;
            }
            // Gram–Schmidt against the kept ones decides independence; the candidate itself
            // is kept, scaled so that its largest coefficient is ±1 and its first one positive.
            let mut rest = candidate.clone();
            for q in &residuals {
                let d: f64 = rest.iter().zip(q).map(|(a, b)| a * b).sum();
                rest.iter_mut().zip(q).for_each(|(a, b)| *a -= d * b);
            }
            let rest_norm = rest.iter().map(|x| x * x).sum::<f64>().sqrt();
            if rest_norm < 1e-8 * norm {
                continue;
            }
            residuals.push(rest.iter().map(|x| x / rest_norm).collect());
            let big = candidate.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let first = candidate.iter().find(|x| x.abs() > 1e-9 * big).copied().unwrap_or(1.0);
            let f = first.signum() / big;
            kept.push(candidate.iter().map(|x| clean(x * f)).collect());
        }
    }
    kept.into_iter()
        .map(|v| {
            waves
                .iter()
                .enumerate()
                .map(|(k, &m)| Wave {
                    m,
                    cos: v[2 * k],
                    sin: v[2 * k + 1],
                })
                .filter(|w| w.cos != 0.0 || w.sin != 0.0)
                .collect()
        })
        .collect()
}

/// Rounds coefficients that are zero, ±1, ±½ or ±1/√2 up to rounding onto those values.
fn clean(x: f64) -> f64 {
    for v in [0.0, 1.0, 0.5, FRAC_1_SQRT_2] {
        if (x.abs() - v).abs() < 1e-12 {
            return v.copysign(x);
        }
    }
    x
}

/// Whether `families` is a count [`build`] accepts: at least 1, at most [`MAX_FAMILIES`].
///
/// # Errors
/// [`BasisError::NoFamilies`] or [`BasisError::TooManyFamilies`].
pub fn check_families(families: usize) -> Result<(), BasisError> {
    match families {
        0 => Err(BasisError::NoFamilies),
        n if n > MAX_FAMILIES => Err(BasisError::TooManyFamilies(n)),
        _ => Ok(()),
    }
}

/// The basis of the constant (where allowed) and the first `families` families with |h| > 0
/// that the symmetry allows.
///
/// # Errors
/// [`BasisError`] for 0 or more than [`MAX_FAMILIES`] families, or a basis past [`MAX_WAVES`].
pub fn build(symmetry: &Symmetry, families: usize) -> Result<Basis, BasisError> {
    check_families(families)?;
    let mut basis = Basis {
        families: Vec::new(),
        functions: Vec::new(),
    };
    if symmetry.allows_constant() {
        basis.families.push(Family {
            h: [0; 3],
            norm2: 0,
            functions: 1,
        });
        basis.functions.push(Function {
            family: 0,
            waves: vec![Wave {
                m: [0; 3],
                cos: 1.0,
                sin: 0.0,
            }],
        });
    }
    let mut found = 0;
    let mut waves = 0;
    for n in 1..=MAX_NORM2 {
        for h in families_of_norm(n) {
            let functions = family_functions(symmetry, h);
            if functions.is_empty() {
                continue;
            }
            let family = basis.families.len();
            waves += orbit(h).len() / 2;
            if waves > MAX_WAVES {
                return Err(BasisError::TooManyWaves { families, waves });
            }
            basis.families.push(Family {
                h,
                norm2: n,
                functions: functions.len(),
            });
            basis
                .functions
                .extend(functions.into_iter().map(|waves| Function { family, waves }));
            found += 1;
            if found == families {
                return Ok(basis);
            }
        }
    }
    Err(BasisError::TooFewAllowed { found })
}

impl Function {
    /// f(x).
    pub fn eval(&self, x: [f64; 3]) -> f64 {
        self.waves
            .iter()
            .map(|w| {
                let th = TAU * (w.m[0] as f64 * x[0] + w.m[1] as f64 * x[1] + w.m[2] as f64 * x[2]);
                w.cos * th.cos() + w.sin * th.sin()
            })
            .sum()
    }
}

impl Basis {
    /// Σ_j c_j f_j as a periodic vector: one term per wave with a nonzero amplitude, the
    /// constant as a term with h = 0, level 0.
    pub fn surface(&self, c: &[f64]) -> PeriodicSurface {
        let mut terms = Vec::new();
        for (f, &cj) in self.functions.iter().zip(c) {
            for w in &f.waves {
                let (a, b) = (cj * w.cos, cj * w.sin);
                if a == 0.0 && b == 0.0 {
                    continue;
                }
                // α cos θ + β sin θ = A cos(θ + p) with A = |(α, β)|, p = −atan2(β, α).
                let h = w.m.map(|x| x as f64);
                // (+ 0.0 turns −0 into 0, which prints as a plain 0.)
                terms.push(Term::new(a.hypot(b), h, -b.atan2(a) + 0.0, 1.0));
            }
        }
        PeriodicSurface::new(terms)
    }

    /// The coefficients of the least-squares projection of `surface` (a cell-periodic cosine
    /// sum) onto the basis, family by family (families share no waves, and the waves of
    /// one family are orthogonal with equal norms, so the projection is a small Gram system per
    /// family). Frequencies outside the basis are dropped.
    pub fn project(&self, surface: &PeriodicSurface) -> Vec<f64> {
        use std::collections::HashMap;
        // The seed's (α, β) at each canonical frequency, its constant included (as −C).
        let mut spectrum: HashMap<[i32; 3], (f64, f64)> = HashMap::new();
        spectrum.insert([0; 3], (-surface.level, 0.0));
        for t in &surface.terms {
            let m = t.h.map(|h| (h / t.lambda).round() as i32);
            // A cos(θ + p) = A cos p cos θ − A sin p sin θ; at −m, θ → −θ flips the sine, and
            // at m = 0 there is no sine.
            let (a, mut b) = (t.a * t.p.cos(), -t.a * t.p.sin());
            let m = if is_canonical(m) {
                m
            } else {
                b = -b;
                m.map(|x| -x)
            };
            if m == [0; 3] {
                b = 0.0;
            }
            let e = spectrum.entry(m).or_insert((0.0, 0.0));
            e.0 += a;
            e.1 += b;
        }
        let mut c = vec![0.0; self.functions.len()];
        for family in 0..self.families.len() {
            let idx: Vec<usize> = (0..self.functions.len())
                .filter(|&j| self.functions[j].family == family)
                .collect();
            let n = idx.len();
            let dot = |f: &Function, g: &Function| -> f64 {
                f.waves
                    .iter()
                    .map(|w| {
                        g.waves
                            .iter()
                            .find(|v| v.m == w.m)
                            .map_or(0.0, |v| w.cos * v.cos + w.sin * v.sin)
                    })
                    .sum()
            };
            let gram = nalgebra::DMatrix::from_fn(n, n, |a, b| dot(&self.functions[idx[a]], &self.functions[idx[b]]));
            let rhs = nalgebra::DVector::from_fn(n, |a, _| {
                self.functions[idx[a]]
                    .waves
                    .iter()
                    .map(|w| spectrum.get(&w.m).map_or(0.0, |s| w.cos * s.0 + w.sin * s.1))
                    .sum()
            });
            if let Some(sol) = gram.lu().solve(&rhs) {
                for (a, &j) in idx.iter().enumerate() {
                    c[j] = sol[a];
                }
            }
        }
        c
    }

    /// The total number of waves (cosines of the periodic vector at most).
    pub fn waves(&self) -> usize {
        self.functions.iter().map(|f| f.waves.len()).sum()
    }
}
