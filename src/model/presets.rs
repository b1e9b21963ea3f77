//! Named periodic surfaces: the cubic TPMS approximations of Table 1, the mesophases of
//! Table 2, the grid surfaces of Eqs. 8–10, and the other nodal surfaces lattice designers use.
//!
//! Each preset has a closed form, written as it is printed in the literature, and a periodic
//! vector derived from it by expanding products of sines and cosines into sums of cosines
//! (sin θ = cos(θ − π/2), cos α cos β = ½[cos(α+β) + cos(α−β)]). The tests hold the two equal.
//! With X = 2πx, Y = 2πy, Z = 2πz and r in cell units.

use super::exact_presets::{Row, D_EXACT, G_EXACT, IWP_EXACT, P_EXACT};
use super::surface::{PeriodicSurface, Term};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// A named surface: its closed form and how to build its periodic vector.
pub struct Preset {
    /// Canonical name, as a model file writes it.
    pub name: &'static str,
    /// Other spellings accepted in model files.
    pub aliases: &'static [&'static str],
    /// What it is.
    pub description: &'static str,
    /// The closed form with X = 2πx, Y = 2πy, Z = 2πz.
    pub formula: &'static str,
    build: fn(u32) -> Vec<Term>,
    closed: fn([f64; 3], u32) -> f64,
    /// Whether the name takes an integer argument, as X(n) does.
    pub takes_n: bool,
}

impl Preset {
    /// The preset's periodic vector; `n` is the argument of X(n) and ignored by the others.
    pub fn surface(&self, n: u32) -> PeriodicSurface {
        PeriodicSurface::new((self.build)(n))
    }

    /// The closed form at r (cell units).
    pub fn closed_form(&self, r: [f64; 3], n: u32) -> f64 {
        (self.closed)(r, n)
    }
}

/// cos(n·X) as one term of unit magnitude.
fn cos(n: [f64; 3]) -> Vec<Term> {
    vec![Term::new(1.0, n, 0.0, 1.0)]
}

/// sin(n·X) = cos(n·X − π/2).
fn sin(n: [f64; 3]) -> Vec<Term> {
    vec![Term::new(1.0, n, -FRAC_PI_2, 1.0)]
}

/// The product of cosine sums of period 1, expanded into a cosine sum.
fn prod(factors: &[Vec<Term>]) -> Vec<Term> {
    let (first, rest) = factors.split_first().expect("a product has factors");
    let mut acc = first.clone();
    for f in rest {
        let mut next = Vec::with_capacity(acc.len() * f.len() * 2);
        for a in &acc {
            for b in f {
                let h = |s: f64| [0, 1, 2].map(|i| a.h[i] + s * b.h[i]);
                let amp = 0.5 * a.a * b.a;
                next.push(Term::new(amp, h(1.0), a.p + b.p, 1.0));
                next.push(Term::new(amp, h(-1.0), a.p - b.p, 1.0));
            }
        }
        acc = next;
    }
    acc
}

fn scale(f: f64, terms: Vec<Term>) -> Vec<Term> {
    terms.into_iter().map(|t| Term { a: t.a * f, ..t }).collect()
}

fn sum(parts: Vec<Vec<Term>>) -> Vec<Term> {
    parts.into_iter().flatten().collect()
}

fn constant(c: f64) -> Vec<Term> {
    vec![Term::new(c, [0.0; 3], 0.0, 1.0)]
}

const X: [f64; 3] = [1.0, 0.0, 0.0];
const Y: [f64; 3] = [0.0, 1.0, 0.0];
const Z: [f64; 3] = [0.0, 0.0, 1.0];

fn m(f: f64, v: [f64; 3]) -> [f64; 3] {
    v.map(|x| x * f)
}

/// The four rows of Eq. 8, times n.
fn grid_rows(n: f64) -> [[f64; 3]; 4] {
    [[1.0, -1.0, -1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0]].map(|h| m(n, h))
}

fn ang(r: [f64; 3]) -> (f64, f64, f64) {
    (TAU * r[0], TAU * r[1], TAU * r[2])
}

/// The terms of a coefficient table of [`super::exact_presets`].
fn table(rows: &[Row]) -> Vec<Term> {
    rows.iter().map(|&(a, h, p)| Term::new(a, h, p, 1.0)).collect()
}

/// A coefficient table summed directly: the closed form of the refined presets.
fn table_sum(rows: &[Row], r: [f64; 3]) -> f64 {
    rows.iter()
        .map(|&(a, h, p)| a * (TAU * (h[0] * r[0] + h[1] * r[1] + h[2] * r[2]) + p).cos())
        .sum()
}

/// Every preset, in the order `cand-gpu presets` lists them.
pub static PRESETS: &[Preset] = &[
    Preset {
        name: "P",
        aliases: &["primitive", "schwarz-p"],
        description: "Schwarz P (Table 1, Eq. 4)",
        formula: "cos X + cos Y + cos Z",
        build: |_| sum(vec![cos(X), cos(Y), cos(Z)]),
        closed: |r, _| {
            let (x, y, z) = ang(r);
            x.cos() + y.cos() + z.cos()
        },
        takes_n: false,
    },
    Preset {
        name: "D",
        aliases: &["diamond", "schwarz-d"],
        description: "Schwarz D, diamond (Table 1)",
        formula: "cos X cos Y cos Z − sin X sin Y sin Z",
        build: |_| sum(vec![prod(&[cos(X), cos(Y), cos(Z)]), scale(-1.0, prod(&[sin(X), sin(Y), sin(Z)]))]),
        closed: |r, _| {
            let (x, y, z) = ang(r);
            x.cos() * y.cos() * z.cos() - x.sin() * y.sin() * z.sin()
        },
        takes_n: false,
    },
    Preset {
        name: "G",
        aliases: &["gyroid"],
        description: "Schoen gyroid (Table 1, Eq. 5)",
        formula: "sin X cos Y + sin Y cos Z + sin Z cos X",
        build: |_| sum(vec![prod(&[sin(X), cos(Y)]), prod(&[sin(Y), cos(Z)]), prod(&[sin(Z), cos(X)])]),
        closed: |r, _| {
            let (x, y, z) = ang(r);
            x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()
        },
        takes_n: false,
    },
    Preset {
        name: "I-WP",
        aliases: &["iwp"],
        description: "Schoen I-WP (Table 1)",
        formula: "2(cos X cos Y + cos Y cos Z + cos Z cos X) − (cos 2X + cos 2Y + cos 2Z)",
        build: |_| {
            sum(vec![
                scale(2.0, prod(&[cos(X), cos(Y)])),
                scale(2.0, prod(&[cos(Y), cos(Z)])),
                scale(2.0, prod(&[cos(Z), cos(X)])),
                scale(-1.0, cos(m(2.0, X))),
                scale(-1.0, cos(m(2.0, Y))),
                scale(-1.0, cos(m(2.0, Z))),
            ])
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            2.0 * (x.cos() * y.cos() + y.cos() * z.cos() + z.cos() * x.cos())
                - ((2.0 * x).cos() + (2.0 * y).cos() + (2.0 * z).cos())
        },
        takes_n: false,
    },
    Preset {
        name: "P-exact",
        aliases: &["primitive-exact", "schwarz-p-exact"],
        description: "Schwarz P, the minimal surface: P refined to zero mean curvature (3 families, rms H·a 5e-6). \
                      Within 2e-8 cell edges of the exact P (nodal P: 1.2e-2); area per cube off by 2e-8 \
                      (nodal P: +7.5e-3 of 2.3451029)",
        formula: "Σ A cos(2π h·r + p) over the table of model::exact_presets::P_EXACT",
        build: |_| table(P_EXACT),
        closed: |r, _| table_sum(P_EXACT, r),
        takes_n: false,
    },
    Preset {
        name: "D-exact",
        aliases: &["diamond-exact", "schwarz-d-exact"],
        description: "Schwarz D, the minimal surface: D refined to zero mean curvature (3 families, rms H·a 2e-6). \
                      Within 3e-9 cell edges of the exact D (nodal D: 7.5e-4); area per cube off by under 1e-6 \
                      (nodal D: +2.6e-4 of 3.8377847)",
        formula: "Σ A cos(2π h·r + p) over the table of model::exact_presets::D_EXACT",
        build: |_| table(D_EXACT),
        closed: |r, _| table_sum(D_EXACT, r),
        takes_n: false,
    },
    Preset {
        name: "G-exact",
        aliases: &["gyroid-exact"],
        description: "Schoen's gyroid, the minimal surface: G refined to zero mean curvature (8 families, rms H·a \
                      2e-5). Within 6e-8 cell edges of the exact gyroid (nodal G: 1.3e-3); area per cube off by \
                      1e-7 (nodal G: +2.0e-4 of 3.0914438)",
        formula: "Σ A cos(2π h·r + p) over the table of model::exact_presets::G_EXACT",
        build: |_| table(G_EXACT),
        closed: |r, _| table_sum(G_EXACT, r),
        takes_n: false,
    },
    Preset {
        name: "I-WP-exact",
        aliases: &["iwp-minimal"],
        description: "Schoen's I-WP, the minimal surface: I-WP refined to zero mean curvature (12 families, \
                      rms H·a 9e-5), 4.7e-2 cell edges from the nodal I-WP; area 3.464105 per cube \
                      (nodal I-WP: 3.553561, +2.6%)",
        formula: "Σ A cos(2π h·r + p) over the table of model::exact_presets::IWP_EXACT",
        build: |_| table(IWP_EXACT),
        closed: |r, _| table_sum(IWP_EXACT, r),
        takes_n: false,
    },
    Preset {
        name: "Neovius",
        aliases: &["c(p)"],
        description: "Neovius C(P)",
        formula: "3(cos X + cos Y + cos Z) + 4 cos X cos Y cos Z",
        build: |_| sum(vec![scale(3.0, sum(vec![cos(X), cos(Y), cos(Z)])), scale(4.0, prod(&[cos(X), cos(Y), cos(Z)]))]),
        closed: |r, _| {
            let (x, y, z) = ang(r);
            3.0 * (x.cos() + y.cos() + z.cos()) + 4.0 * x.cos() * y.cos() * z.cos()
        },
        takes_n: false,
    },
    Preset {
        name: "FKS",
        aliases: &["fischer-koch-s", "fischer-koch"],
        description: "Fischer–Koch S",
        formula: "cos 2X sin Y cos Z + cos X cos 2Y sin Z + sin X cos Y cos 2Z",
        build: |_| {
            sum(vec![
                prod(&[cos(m(2.0, X)), sin(Y), cos(Z)]),
                prod(&[cos(X), cos(m(2.0, Y)), sin(Z)]),
                prod(&[sin(X), cos(Y), cos(m(2.0, Z))]),
            ])
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            (2.0 * x).cos() * y.sin() * z.cos() + x.cos() * (2.0 * y).cos() * z.sin() + x.sin() * y.cos() * (2.0 * z).cos()
        },
        takes_n: false,
    },
    Preset {
        name: "F-RD",
        aliases: &["frd"],
        description: "Schoen F-RD",
        formula: "4 cos X cos Y cos Z − (cos 2X cos 2Y + cos 2Y cos 2Z + cos 2Z cos 2X)",
        build: |_| {
            sum(vec![
                scale(4.0, prod(&[cos(X), cos(Y), cos(Z)])),
                scale(-1.0, prod(&[cos(m(2.0, X)), cos(m(2.0, Y))])),
                scale(-1.0, prod(&[cos(m(2.0, Y)), cos(m(2.0, Z))])),
                scale(-1.0, prod(&[cos(m(2.0, Z)), cos(m(2.0, X))])),
            ])
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            let (c2x, c2y, c2z) = ((2.0 * x).cos(), (2.0 * y).cos(), (2.0 * z).cos());
            4.0 * x.cos() * y.cos() * z.cos() - (c2x * c2y + c2y * c2z + c2z * c2x)
        },
        takes_n: false,
    },
    Preset {
        name: "Lidinoid",
        aliases: &["lidinoid-h"],
        description: "Lidin's lidinoid",
        formula: "½(sin 2X cos Y sin Z + sin 2Y cos Z sin X + sin 2Z cos X sin Y) − ½(cos 2X cos 2Y + cos 2Y cos 2Z + cos 2Z cos 2X) + 0.15",
        build: |_| {
            sum(vec![
                scale(0.5, prod(&[sin(m(2.0, X)), cos(Y), sin(Z)])),
                scale(0.5, prod(&[sin(m(2.0, Y)), cos(Z), sin(X)])),
                scale(0.5, prod(&[sin(m(2.0, Z)), cos(X), sin(Y)])),
                scale(-0.5, prod(&[cos(m(2.0, X)), cos(m(2.0, Y))])),
                scale(-0.5, prod(&[cos(m(2.0, Y)), cos(m(2.0, Z))])),
                scale(-0.5, prod(&[cos(m(2.0, Z)), cos(m(2.0, X))])),
                constant(0.15),
            ])
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            let (s2x, s2y, s2z) = ((2.0 * x).sin(), (2.0 * y).sin(), (2.0 * z).sin());
            let (c2x, c2y, c2z) = ((2.0 * x).cos(), (2.0 * y).cos(), (2.0 * z).cos());
            0.5 * (s2x * y.cos() * z.sin() + s2y * z.cos() * x.sin() + s2z * x.cos() * y.sin())
                - 0.5 * (c2x * c2y + c2y * c2z + c2z * c2x)
                + 0.15
        },
        takes_n: false,
    },
    Preset {
        name: "split-P",
        aliases: &["splitp", "split p"],
        description: "Fogden–Hyde split P",
        formula: "1.1(sin 2X sin Z cos Y + sin 2Y sin X cos Z + sin 2Z sin Y cos X) − 0.2(cos 2X cos 2Y + cos 2Y cos 2Z + cos 2Z cos 2X) − 0.4(cos 2X + cos 2Y + cos 2Z)",
        build: |_| {
            sum(vec![
                scale(1.1, prod(&[sin(m(2.0, X)), sin(Z), cos(Y)])),
                scale(1.1, prod(&[sin(m(2.0, Y)), sin(X), cos(Z)])),
                scale(1.1, prod(&[sin(m(2.0, Z)), sin(Y), cos(X)])),
                scale(-0.2, prod(&[cos(m(2.0, X)), cos(m(2.0, Y))])),
                scale(-0.2, prod(&[cos(m(2.0, Y)), cos(m(2.0, Z))])),
                scale(-0.2, prod(&[cos(m(2.0, Z)), cos(m(2.0, X))])),
                scale(-0.4, sum(vec![cos(m(2.0, X)), cos(m(2.0, Y)), cos(m(2.0, Z))])),
            ])
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            let (s2x, s2y, s2z) = ((2.0 * x).sin(), (2.0 * y).sin(), (2.0 * z).sin());
            let (c2x, c2y, c2z) = ((2.0 * x).cos(), (2.0 * y).cos(), (2.0 * z).cos());
            1.1 * (s2x * z.sin() * y.cos() + s2y * x.sin() * z.cos() + s2z * y.sin() * x.cos())
                - 0.2 * (c2x * c2y + c2y * c2z + c2z * c2x)
                - 0.4 * (c2x + c2y + c2z)
        },
        takes_n: false,
    },
    Preset {
        name: "lamellar",
        aliases: &["lamella", "layers"],
        description: "lamellar phase, layers normal to z (Table 2)",
        formula: "cos Z",
        build: |_| cos(Z),
        closed: |r, _| (TAU * r[2]).cos(),
        takes_n: false,
    },
    Preset {
        name: "rod",
        aliases: &["rods", "hexagonal"],
        description: "rod phase, cylinders along z (Table 2)",
        formula: "4 cos X + 4 cos Y + 3",
        // Table 2's vector as printed: A = [1,1,3,3,3], H = ±x, ±y, 0.
        build: |_| {
            vec![
                Term::new(1.0, X, 0.0, 1.0),
                Term::new(1.0, Y, 0.0, 1.0),
                Term::new(3.0, m(-1.0, X), 0.0, 1.0),
                Term::new(3.0, m(-1.0, Y), 0.0, 1.0),
                Term::new(3.0, [0.0; 3], 0.0, 1.0),
            ]
        },
        closed: |r, _| {
            let (x, y, _) = ang(r);
            4.0 * x.cos() + 4.0 * y.cos() + 3.0
        },
        takes_n: false,
    },
    Preset {
        name: "sphere",
        aliases: &["spheres", "micelle"],
        description: "spherical micelles (Table 2)",
        formula: "4(cos X + cos Y + cos Z) + 9",
        // Table 2's vector as printed: A = [1,1,1,3,3,3,9], H = ±x, ±y, ±z, 0.
        build: |_| {
            vec![
                Term::new(1.0, X, 0.0, 1.0),
                Term::new(1.0, Y, 0.0, 1.0),
                Term::new(1.0, Z, 0.0, 1.0),
                Term::new(3.0, m(-1.0, X), 0.0, 1.0),
                Term::new(3.0, m(-1.0, Y), 0.0, 1.0),
                Term::new(3.0, m(-1.0, Z), 0.0, 1.0),
                Term::new(9.0, [0.0; 3], 0.0, 1.0),
            ]
        },
        closed: |r, _| {
            let (x, y, z) = ang(r);
            4.0 * (x.cos() + y.cos() + z.cos()) + 9.0
        },
        takes_n: false,
    },
    Preset {
        name: "mesh",
        aliases: &["membrane"],
        description: "perforated lamellae: layers normal to z with a square grid of holes of period ½ \
                      (an interpretation: Table 2's row is garbled)",
        formula: "cos Z + 0.6(cos 2X + cos 2Y)",
        build: |_| vec![Term::new(1.0, Z, 0.0, 1.0), Term::new(0.6, X, 0.0, 0.5), Term::new(0.6, Y, 0.0, 0.5)],
        closed: |r, _| {
            let (x, y, z) = ang(r);
            z.cos() + 0.6 * ((2.0 * x).cos() + (2.0 * y).cos())
        },
        takes_n: false,
    },
    Preset {
        name: "X1",
        aliases: &[],
        description: "grid surface (Eq. 8)",
        formula: "4 cos X cos Y cos Z",
        build: |_| grid_rows(1.0).into_iter().map(|h| Term::new(1.0, h, 0.0, 1.0)).collect(),
        closed: |r, _| {
            let (x, y, z) = ang(r);
            4.0 * x.cos() * y.cos() * z.cos()
        },
        takes_n: false,
    },
    Preset {
        name: "X2",
        aliases: &[],
        description: "grid surface (Eq. 9) of period 2",
        formula: "4 sin(πx) sin(πy) sin(πz)",
        build: |_| {
            let p = [FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2];
            grid_rows(1.0).into_iter().zip(p).map(|(h, p)| Term::new(1.0, h, p, 2.0)).collect()
        },
        closed: |r, _| 4.0 * (PI * r[0]).sin() * (PI * r[1]).sin() * (PI * r[2]).sin(),
        takes_n: false,
    },
    Preset {
        name: "X(n)",
        aliases: &["xn"],
        description: "grid surface of frequency n (Eq. 10), written X(3)",
        formula: "4 cos nX cos nY cos nZ",
        build: |n| grid_rows(n as f64).into_iter().map(|h| Term::new(1.0, h, 0.0, 1.0)).collect(),
        closed: |r, n| {
            let (x, y, z) = ang(r);
            let n = n as f64;
            4.0 * (n * x).cos() * (n * y).cos() * (n * z).cos()
        },
        takes_n: true,
    },
];

fn normalise(name: &str) -> String {
    name.chars()
        .filter(|c| !matches!(c, '-' | '_' | ' ' | '–'))
        .flat_map(char::to_lowercase)
        .collect()
}

/// Looks a preset up by name or alias (case, spaces, `-` and `_` ignored). `X(3)` gives the
/// grid surface X(n) with n = 3.
pub fn find(name: &str) -> Option<(&'static Preset, u32)> {
    let key = normalise(name);
    if let Some(rest) = key.strip_prefix("x(").and_then(|r| r.strip_suffix(')')) {
        let n: u32 = rest.parse().ok().filter(|&n| n >= 1)?;
        return PRESETS.iter().find(|p| p.takes_n).map(|p| (p, n));
    }
    PRESETS
        .iter()
        .find(|p| !p.takes_n && (normalise(p.name) == key || p.aliases.iter().any(|a| normalise(a) == key)))
        .map(|p| (p, 1))
}

/// The names a model file may use, for error messages.
pub fn names() -> Vec<&'static str> {
    PRESETS.iter().map(|p| p.name).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so these unit tests need no dev-dependency.
    fn points(seed: u64, n: usize) -> Vec<[f64; 3]> {
        let mut s = seed;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        (0..n).map(|_| [next(), next(), next()]).collect()
    }

    #[test]
    fn every_preset_vector_equals_its_closed_form() {
        for p in PRESETS {
            for n in [1, 2, 5] {
                let s = p.surface(n);
                for r in points(0x9e3779b97f4a7c15 ^ n as u64, 500) {
                    let (a, b) = (s.eval(r), p.closed_form(r, n));
                    assert!((a - b).abs() <= 1e-12, "{} n={n} at {r:?}: {a} vs {b}", p.name);
                }
            }
        }
    }

    #[test]
    fn expansions_have_the_papers_term_counts() {
        let count = |n: &str| find(n).unwrap().0.surface(1).terms.len();
        assert_eq!(count("P"), 3);
        assert_eq!(count("D"), 8);
        assert_eq!(count("G"), 6);
        assert_eq!(count("I-WP"), 9);
        assert_eq!(count("X1"), 4);
        assert_eq!(count("rod"), 5);
        assert_eq!(count("sphere"), 7);
    }

    #[test]
    fn no_two_presets_share_a_name() {
        // A preset may spell its own name twice ("I-WP" and "iwp"); two presets may not share one.
        let mut seen = std::collections::HashMap::new();
        for p in PRESETS {
            for n in std::iter::once(&p.name).chain(p.aliases) {
                let owner = *seen.entry(normalise(n)).or_insert(p.name);
                assert_eq!(owner, p.name, "{n} of {} is {owner}'s", p.name);
            }
        }
        assert_eq!(find("P-exact").unwrap().0.name, "P-exact");
        assert_eq!(find("gyroid exact").unwrap().0.name, "G-exact");
        assert_eq!(find("iwp-exact").unwrap().0.name, "I-WP-exact");
        assert_eq!(find("P").unwrap().0.name, "P");
    }

    #[test]
    fn names_are_found_loosely() {
        assert_eq!(find("iwp").unwrap().0.name, "I-WP");
        assert_eq!(find("Gyroid").unwrap().0.name, "G");
        assert_eq!(find("split P").unwrap().0.name, "split-P");
        assert_eq!(find("X(4)").map(|(p, n)| (p.name, n)), Some(("X(n)", 4)));
        assert!(find("X(0)").is_none());
        assert!(find("Q").is_none());
    }
}
