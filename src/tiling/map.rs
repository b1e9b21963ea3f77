//! The conformal map from the hyperbolic plane onto the exact P, D and G: the universal cover of
//! each genus-3 surface, tiled by (2,4,6) triangles, laid onto the surface.
//!
//! # Derivation
//!
//! The fundamental patch of [`crate::exact::weierstrass`] (normals in one (2,3,4) spherical
//! triangle) is, as a piece of the Riemann surface, a triangle with angles π/4 at the ⟨100⟩
//! corner A (τ = 0), π/6 at the flat point B (τ = τ_c: twelve patches meet there, since the
//! Gauss map has local degree 2) and π/2 at the ⟨110⟩ corner C (τ = τ_b). Its sides are fixed
//! lines of anti-conformal symmetries of the Riemann surface, so by the uniformisation theorem
//! the universal cover of the genus-3 surface is the Poincaré disk tiled by copies of the
//! hyperbolic (2,4,6) triangle T, each mapped conformally onto one patch, and the reflection
//! group *246 acts on the disk as the conformal automorphisms of the surface's cover.
//!
//! In the disk, T has A = 0, B on the positive real axis and C on the ray arg z = π/4, the third
//! side BC a geodesic (a circle orthogonal to the unit circle). The hyperbolic law of cosines
//! gives cosh AB = cot(π/6) = √3 and cosh AC = cos(π/6)/sin(π/4) = √(3/2), so |B| = tanh(AB/2)
//! = (√3 − 1)/√2 = τ_c (a coincidence of the numbers) and |C| = tanh(AC/2) = 0.3178….
//!
//! The Gauss map composed with the covering, f: z ↦ τ, is meromorphic on the whole disk (the
//! Gauss map of a minimal surface is meromorphic on the surface), maps T onto the spherical
//! triangle with AB onto [0, τ_c], AC onto the ray arg τ = π/4 and BC onto the great circle
//! through τ_b and τ_c, and has f(B) = τ_c with f′(B) = 0 (the angle π/6 doubles to π/3). Both
//! triangles are Schwarz triangles (f is a ratio of Schwarz triangle functions through the upper
//! half plane); rather than the hypergeometric connection formulas we use that the reflections
//! in AB and AC act on both sides as z ↦ z̄ and z ↦ i z̄, so f(z) = z g(z⁴) with g real, a power
//! series that converges out to the nearest pole of f (a copy of the antipodal corner −⟨100⟩,
//! where τ = ∞; the decay of the coefficients puts it near |z| = 0.86). Its [`TERMS`]
//! coefficients are fitted once (Gauss–Newton) so that BC lands on the great circle, the corners
//! on τ_c and τ_b and f′(B) = 0; the residual on BC is 4e-16, the coefficients decay by about
//! 0.13 per term, and fits with 11 to 16 terms agree on T to 3e-15. By the reflection principle
//! and the uniqueness of the conformal map of a triangle with its corners fixed this is the map.
//!
//! # Accuracy (the tests)
//!
//! Angles are kept to 1.3e-9 (central differences of step 1e-5, so the bound is the
//! differences'); random words of *246 (of 246 on G) move points onto the images under the
//! measured isometries to 8e-15; chords integrated around A through the eight triangles there
//! agree with the folded points to 3e-15; and mapped points, moved back by a symmetry of the
//! surface, are the oracle's points of the τ their normals give to 2e-16.
//!
//! The surface point of z ∈ T is the oracle's point of f(z); of z̄ (the mirror triangle) it is
//! the oracle's point of the mirror τ̄. Elsewhere the map follows the group: every z of the disk
//! is folded into T by the three reflections, z = g(z_T), and for g a rotation (an even word) the
//! surface point is S_g(X(z_T)) for a Euclidean isometry S_g of the surface; an odd g is written
//! h·r_AB with h even, and the point is S_h(X(z̄_T)). The isometries of the two generating
//! rotations, by π/2 about A (z ↦ i z) and by π/3 about B, are measured once by integrating the
//! holomorphic form along chords of the disk, dX = Re(form(f(z)) f′(z) dz): in z the form is
//! analytic at the flat points (the √ singularity of the Weierstrass data in τ is cancelled by
//! f′(B) = 0), and it is single-valued, so the two sheets of τ and the periods are resolved by
//! the path. Their linear parts come out as signed permutations and their translations in
//! eighths of the cube, as the space groups require, and are rounded to them.
//!
//! P and D realise the whole of *246: the reflections are Euclidean symmetries too (each side of
//! the patch is either a straight line of the surface, and the reflection a half-turn about it,
//! or a planar geodesic in a mirror plane; r_AB is a half-turn on P and a mirror on D), so the
//! odd words also act by isometries. The gyroid realises only the rotation subgroup 246: since
//! Φ(τ̄) = diag(1, −1, 1) · Φ(τ)‾, the point of τ̄ is the mirror image of the Bonnet associate at
//! −θ at τ, so the reflections of H² are intrinsic isometries of every associate but motions of
//! space only for θ = 0 and π/2; that is why odd words go through the mirror patch.

use crate::exact::complex::{Complex, I};
use crate::exact::weierstrass::{gauss_legendre, tau_b, tau_c, Oracle, SurfacePoint, Tpms};
use std::f64::consts::FRAC_1_SQRT_2;

/// Terms of the series g in f(z) = z g(z⁴): on T, 11 to 16 terms agree to 3e-15, while more
/// only fit noise (the last coefficients stall near 1e-11 and grow outside |z| = |B|).
pub const TERMS: usize = 13;

/// Within this distance of B in the disk, points are integrated from B (see
/// `SurfaceMap::point_in_triangle`).
const NEAR_FLAT: f64 = 1e-3;

/// Gauss–Legendre nodes on the chords along which the form is integrated.
const CHORD_NODES: usize = 48;

/// An affine isometry r ↦ A r + b of space, in cell units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isometry {
    /// The orthogonal part.
    pub a: [[f64; 3]; 3],
    /// The translation.
    pub b: [f64; 3],
}

impl Isometry {
    /// The identity.
    pub const IDENTITY: Isometry = Isometry {
        a: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        b: [0.0; 3],
    };

    /// The image of a point.
    pub fn apply(&self, r: [f64; 3]) -> [f64; 3] {
        let v = self.turn(r);
        [v[0] + self.b[0], v[1] + self.b[1], v[2] + self.b[2]]
    }

    /// The image of a direction (the linear part only).
    pub fn turn(&self, v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| self.a[i][0] * v[0] + self.a[i][1] * v[1] + self.a[i][2] * v[2])
    }

    /// self ∘ other.
    pub fn then_after(&self, other: &Isometry) -> Isometry {
        let mut a = [[0.0; 3]; 3];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..3).map(|k| self.a[i][k] * other.a[k][j]).sum();
            }
        }
        Isometry {
            a,
            b: self.apply(other.b),
        }
    }

    /// The determinant of the orthogonal part, ±1.
    pub fn det(&self) -> f64 {
        let m = &self.a;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// The inverse map.
    pub fn inverse(&self) -> Isometry {
        let mut a = [[0.0; 3]; 3];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = self.a[j][i];
            }
        }
        let t = Isometry { a, b: [0.0; 3] }.turn(self.b);
        Isometry { a, b: t.map(|x| -x) }
    }

    /// The translation reduced into [0, 1)³: the same map modulo the cube's translations, which
    /// are symmetries of all three surfaces.
    pub fn reduced(mut self) -> Isometry {
        self.b = self.b.map(|x| x.rem_euclid(1.0));
        self
    }
}

/// The hyperbolic (2,4,6) triangle T in the Poincaré disk: A = 0 (angle π/4), B on the positive
/// real axis (π/6), C on the ray arg z = π/4 (π/2).
#[derive(Clone, Copy, Debug)]
pub struct Triangle {
    /// Corner B, the flat point: (√3 − 1)/√2.
    pub b: Complex,
    /// Corner C, the ⟨110⟩ point.
    pub c: Complex,
    /// Centre of the circle that carries the side BC.
    pub bc_centre: Complex,
    /// Its radius.
    pub bc_radius: f64,
}

/// Reflection z ↦ its mirror image in the side AB (the real axis), BC or CA.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The real axis, from A to B.
    AB,
    /// The geodesic from B to C.
    BC,
    /// The ray arg z = π/4, from C to A.
    CA,
}

/// The three sides, in the order that [`Triangle::fold`] tries them.
pub const SIDES: [Side; 3] = [Side::AB, Side::BC, Side::CA];

impl Triangle {
    /// The triangle, from the hyperbolic law of cosines (module docs).
    pub fn new() -> Triangle {
        let rb = (3f64.sqrt() - 1.0) * FRAC_1_SQRT_2;
        let ch = 1.5f64.sqrt();
        let rc = ((ch - 1.0) / (ch + 1.0)).sqrt();
        let b = Complex::real(rb);
        let c = Complex::from_polar(rc, std::f64::consts::FRAC_PI_4);
        // The geodesic through B and C is a circle orthogonal to the unit circle:
        // |o|² = 1 + ρ², so Re(p̄ o) = (1 + |p|²)/2 for p = B, C: two linear equations in o.
        let (r1, r2) = ((1.0 + b.norm()) / 2.0, (1.0 + c.norm()) / 2.0);
        let ox = r1 / b.re;
        let oy = (r2 - c.re * ox) / c.im;
        let o = Complex::new(ox, oy);
        Triangle {
            b,
            c,
            bc_centre: o,
            bc_radius: (o.norm() - 1.0).sqrt(),
        }
    }

    /// The mirror image of z in a side.
    pub fn reflect(&self, side: Side, z: Complex) -> Complex {
        match side {
            Side::AB => z.conj(),
            Side::CA => I * z.conj(),
            Side::BC => {
                let d = z - self.bc_centre;
                self.bc_centre + self.bc_radius * self.bc_radius / d.conj()
            }
        }
    }

    /// Whether z is on the far side of a side from T (with a margin that keeps points on the
    /// sides where they are).
    fn outside(&self, side: Side, z: Complex) -> bool {
        const MARGIN: f64 = 1e-13;
        match side {
            Side::AB => z.im < -MARGIN,
            Side::CA => z.im - z.re > MARGIN,
            Side::BC => (z - self.bc_centre).abs() < self.bc_radius - MARGIN,
        }
    }

    /// Whether z lies in the closed triangle.
    pub fn contains(&self, z: Complex) -> bool {
        SIDES.iter().all(|&s| !self.outside(s, z))
    }

    /// Fold z of the open disk into T: (z_T, the reflections applied, in order), so that
    /// z = r₁ r₂ … r_k (z_T) for the list r₁, …, r_k.
    pub fn fold(&self, mut z: Complex) -> (Complex, Vec<Side>) {
        let mut word = Vec::new();
        // Each reflection moves z closer to A in the hyperbolic metric, so this ends; the cap
        // only guards against points on or beyond the unit circle.
        for _ in 0..10_000 {
            match SIDES.iter().find(|&&s| self.outside(s, z)) {
                Some(&s) => {
                    z = self.reflect(s, z);
                    word.push(s);
                }
                None => return (z, word),
            }
        }
        (z, word)
    }
}

impl Default for Triangle {
    fn default() -> Self {
        Triangle::new()
    }
}

/// The Gauss map of the covering on the disk, f(z) = z g(z⁴), fitted once (module docs).
#[derive(Clone, Debug)]
pub struct GaussMap {
    /// Coefficients of f in powers of u = z/|B|: f = Σ c_k u^{4k+1}.
    coeffs: Vec<f64>,
    /// |B|.
    scale: f64,
    triangle: Triangle,
    /// Largest distance of f(BC) from the great circle, over a fine sampling, in τ.
    residual: f64,
}

/// Least squares by Householder QR: the x minimising |J x − r|, J given by rows.
// Column-wise reflections read as the textbook's indices; iterators would hide the rows.
#[allow(clippy::needless_range_loop)]
fn least_squares(mut j: Vec<Vec<f64>>, mut r: Vec<f64>) -> Vec<f64> {
    let (m, n) = (j.len(), j[0].len());
    for k in 0..n {
        let norm = (k..m).map(|i| j[i][k] * j[i][k]).sum::<f64>().sqrt();
        let alpha = if j[k][k] > 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (k..m).map(|i| j[i][k]).collect();
        v[0] -= alpha;
        let vv: f64 = v.iter().map(|x| x * x).sum();
        if vv == 0.0 {
            continue;
        }
        for col in k..n {
            let s: f64 = (k..m).map(|i| v[i - k] * j[i][col]).sum::<f64>() * 2.0 / vv;
            for i in k..m {
                j[i][col] -= s * v[i - k];
            }
        }
        let s: f64 = (k..m).map(|i| v[i - k] * r[i]).sum::<f64>() * 2.0 / vv;
        for i in k..m {
            r[i] -= s * v[i - k];
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|c| j[k][c] * x[c]).sum();
        x[k] = (r[k] - s) / j[k][k];
    }
    x
}

/// The great circle through τ_b and τ_c in the stereographic plane: (centre, radius). A circle
/// |τ − o| = ρ is a great circle when it holds antipodes τ and −1/τ̄, that is ρ² = 1 + |o|²,
/// which gives Re(τ̄ o) = (|τ|² − 1)/2 at both points.
fn great_circle() -> (Complex, f64) {
    let (p, q) = (Complex::real(tau_c()), tau_b());
    let (r1, r2) = ((p.norm() - 1.0) / 2.0, (q.norm() - 1.0) / 2.0);
    let ox = r1 / p.re;
    let oy = (r2 - q.re * ox) / q.im;
    let o = Complex::new(ox, oy);
    (o, (1.0 + o.norm()).sqrt())
}

impl GaussMap {
    /// Fit the series (a few milliseconds).
    ///
    /// # Panics
    ///
    /// If the fit leaves BC further than 1e-12 from the great circle: a bug here, not a
    /// condition of any input.
    pub fn new() -> GaussMap {
        let terms = TERMS;
        let tri = Triangle::new();
        let scale = tri.b.re;
        let (o, rho) = great_circle();
        // Points on BC, crowded towards B where the series converges slowest.
        let arc = |s: f64| {
            let (pb, pc) = ((tri.b - tri.bc_centre).arg(), (tri.c - tri.bc_centre).arg());
            tri.bc_centre + Complex::from_polar(tri.bc_radius, pb + (pc - pb) * s)
        };
        let samples = 3 * terms;
        let arc_pts: Vec<Complex> = (0..samples)
            .map(|i| arc(0.5 * (1.0 - (std::f64::consts::PI * (i as f64 + 0.5) / samples as f64).cos())))
            .collect();
        let mut map = GaussMap {
            coeffs: vec![0.0; terms],
            scale,
            triangle: tri,
            residual: 0.0,
        };
        // A start between the two corner ratios, |f(B)|/|B| = 1 and |f(C)|/|C| ≈ 1.30.
        map.coeffs[0] = 1.15;
        for _ in 0..30 {
            let mut rows = Vec::new();
            let mut res = Vec::new();
            for &z in &arc_pts {
                let w = map.eval(z) - o;
                let d = w.abs();
                let u = z / scale;
                rows.push(
                    (0..terms)
                        .map(|k| (w.conj() * u.powi(4 * k as i32 + 1)).re / d)
                        .collect::<Vec<_>>(),
                );
                res.push(rho - d);
            }
            // The corners, weighted up: f(B) = τ_c, |f(C)| = |τ_b|, f′(B) = 0.
            let wgt = 10.0;
            let ub = tri.b / scale;
            rows.push((0..terms).map(|k| wgt * ub.powi(4 * k as i32 + 1).re).collect());
            res.push(wgt * (tau_c() - map.eval(tri.b).re));
            let uc = tri.c / scale;
            let fc = map.eval(tri.c);
            rows.push(
                (0..terms)
                    .map(|k| wgt * (fc.conj() * uc.powi(4 * k as i32 + 1)).re / fc.abs())
                    .collect(),
            );
            res.push(wgt * (tau_b().abs() - fc.abs()));
            rows.push(
                (0..terms)
                    .map(|k| wgt * (4 * k + 1) as f64 * ub.powi(4 * k as i32).re)
                    .collect(),
            );
            res.push(-wgt * map.derivative(tri.b).re * scale);
            let step = least_squares(rows, res);
            for (c, s) in map.coeffs.iter_mut().zip(&step) {
                *c += s;
            }
            if step.iter().fold(0.0f64, |a, s| a.max(s.abs())) < 1e-15 {
                break;
            }
        }
        map.residual = (0..=1000)
            .map(|i| ((map.eval(arc(i as f64 / 1000.0)) - o).abs() - rho).abs())
            .fold(0.0, f64::max);
        assert!(map.residual < 1e-12, "the Gauss map fit left {:e} on BC", map.residual);
        map
    }

    /// f(z) = τ, the Gauss map's coordinate (stereographic, as in the oracle) at z.
    pub fn eval(&self, z: Complex) -> Complex {
        let u = z / self.scale;
        let u4 = u.powi(4);
        let mut acc = Complex::default();
        for &c in self.coeffs.iter().rev() {
            acc = acc * u4 + c;
        }
        acc * u
    }

    /// f′(z).
    pub fn derivative(&self, z: Complex) -> Complex {
        let u = z / self.scale;
        let u4 = u.powi(4);
        let mut acc = Complex::default();
        for (k, &c) in self.coeffs.iter().enumerate().rev() {
            acc = acc * u4 + c * (4 * k + 1) as f64;
        }
        acc / self.scale
    }

    /// f at a point of T, exact at the corners (where the oracle's points are most sensitive
    /// to τ: like √|τ − τ_c| at the flat point).
    pub fn tau_in_triangle(&self, z: Complex) -> Complex {
        let t = &self.triangle;
        if z == Complex::default() {
            Complex::default()
        } else if z == t.b {
            Complex::real(tau_c())
        } else if z == t.c {
            tau_b()
        } else {
            self.eval(z)
        }
    }

    /// The largest distance of f(BC) from the great circle through τ_b and τ_c.
    pub fn residual(&self) -> f64 {
        self.residual
    }

    /// The fitted coefficients c_k of f = Σ c_k (z/|B|)^{4k+1}.
    pub fn coefficients(&self) -> &[f64] {
        &self.coeffs
    }
}

impl Default for GaussMap {
    fn default() -> Self {
        GaussMap::new()
    }
}

/// The map from the Poincaré disk onto one exact surface (module docs).
#[derive(Clone, Debug)]
pub struct SurfaceMap {
    oracle: Oracle,
    gauss: GaussMap,
    triangle: Triangle,
    /// The isometries of r_i r_j (rows i, columns j, in [`SIDES`] order): the rotations.
    pairs: [[Isometry; 3]; 3],
    /// The isometry of r_AB where it is one (P, D), None for the gyroid.
    mirror: Option<Isometry>,
}

/// The Euclidean isometry, rounded to a signed permutation and eighths, that maps the points
/// `from` onto `to`, or None if no such isometry fits to 1e-9.
fn fit_isometry(from: &[[f64; 3]], to: &[[f64; 3]]) -> Option<Isometry> {
    let d = |p: &[[f64; 3]], i: usize| [0, 1, 2].map(|k| p[i][k] - p[0][k]);
    let x = [d(from, 1), d(from, 2), d(from, 3)];
    let y = [d(to, 1), d(to, 2), d(to, 3)];
    // A x_i = y_i for the three differences: A = Y X⁻¹ (columns), by Cramer's rule.
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    // Rows of x are the vectors; solve for each row r of A: r · x_i = y_i[row].
    let dx = det(&x);
    let mut a = [[0.0; 3]; 3];
    for (row, ar) in a.iter_mut().enumerate() {
        for (col, v) in ar.iter_mut().enumerate() {
            let mut m = x;
            for i in 0..3 {
                m[i][col] = y[i][row];
            }
            *v = (det(&m) / dx).round();
        }
    }
    let iso = Isometry { a, b: [0.0; 3] };
    let t = iso.turn(from[0]);
    let b = [0, 1, 2].map(|k| ((to[0][k] - t[k]) * 8.0).round() / 8.0);
    let iso = Isometry { a, b };
    let fits = from.iter().zip(to).all(|(p, q)| {
        let r = iso.apply(*p);
        (0..3).all(|k| (r[k] - q[k]).abs() < 1e-9)
    });
    let orthogonal = (0..3).all(|i| (0..3).map(|j| a[i][j].abs()).sum::<f64>() == 1.0);
    (fits && orthogonal).then_some(iso)
}

impl SurfaceMap {
    /// The map onto one surface: the oracle, the Gauss map and the isometries of the generating
    /// rotations (a few milliseconds).
    ///
    /// # Panics
    ///
    /// If the measured isometries are not symmetries of the surface's space group to 1e-9: a bug
    /// here, not a condition of the input.
    pub fn new(surface: Tpms) -> SurfaceMap {
        let oracle = Oracle::new(surface);
        let gauss = GaussMap::new();
        let triangle = Triangle::new();
        let mut map = SurfaceMap {
            oracle,
            gauss,
            triangle,
            pairs: [[Isometry::IDENTITY; 3]; 3],
            mirror: None,
        };
        // Four points of T in general position, near the corner each rotation turns about.
        let t = triangle;
        let near_a = [(0.12, 0.03), (0.2, 0.05), (0.15, 0.1), (0.25, 0.02)].map(|(x, y)| Complex::new(x, y));
        let near_b =
            [(-0.06, 0.01), (-0.1, 0.03), (-0.05, 0.015), (-0.08, 0.005)].map(|(x, y)| t.b + Complex::new(x, y));
        let rot_a = map.measure(&near_a, |z| I * z);
        let rot_b = map.measure(&near_b, |z| t.reflect(Side::BC, z.conj()));
        let rot_a = rot_a.expect("the quarter turn about A is a symmetry");
        let rot_b = rot_b.expect("the sixth turn about B is a symmetry");
        // r_CA r_AB = rotation about A, r_BC r_AB = rotation about B; the others follow.
        let (ra, rb) = (rot_a, rot_b);
        let (ia, ib) = (ra.inverse(), rb.inverse());
        let id = Isometry::IDENTITY;
        // Indices: AB = 0, BC = 1, CA = 2. r_i r_j = (r_i r_AB)(r_AB r_j).
        let with_ab = [id, rb, ra]; // r_i r_AB
        let ab_with = [id, ib, ia]; // r_AB r_j
        for (row, left) in map.pairs.iter_mut().zip(&with_ab) {
            for (slot, right) in row.iter_mut().zip(&ab_with) {
                // Not reduced modulo the cube: these are the maps of the disk's rotations
                // themselves, so that images stay continuous across the sides of T.
                *slot = left.then_after(right);
            }
        }
        let pts: Vec<[f64; 3]> = near_a
            .iter()
            .map(|&z| map.point_in_triangle(z, false).position)
            .collect();
        let mirrored: Vec<[f64; 3]> = near_a
            .iter()
            .map(|&z| map.point_in_triangle(z, true).position)
            .collect();
        map.mirror = fit_isometry(&pts, &mirrored);
        map
    }

    /// The isometry S with X(g z) = S X(z) for the rotation g, measured by integrating the form
    /// from z to g z along a chord, at the points `zs` of T.
    fn measure(&self, zs: &[Complex], g: impl Fn(Complex) -> Complex) -> Option<Isometry> {
        let from: Vec<[f64; 3]> = zs.iter().map(|&z| self.point_in_triangle(z, false).position).collect();
        let to: Vec<[f64; 3]> = zs
            .iter()
            .zip(&from)
            .map(|(&z, &x)| self.integrate(z, x, g(z)))
            .collect();
        fit_isometry(&from, &to)
    }

    /// X(z₁) from X(z₀) = x₀ by integrating dX = Re(form(f(z)) f′(z) dz) along the chord from
    /// z₀ to z₁, with z₀ in T or its mirror (where the oracle's branch of the form holds) and the
    /// branch followed from node to node. The chord must keep off the flat points, where the
    /// form is finite but evaluated as ∞ · 0.
    pub fn integrate(&self, z0: Complex, x0: [f64; 3], z1: Complex) -> [f64; 3] {
        let (nodes, weights) = gauss_legendre(CHORD_NODES);
        let dz = z1 - z0;
        let mut acc = [0.0; 3];
        let mut prev: Option<[Complex; 3]> = None;
        for (&s, &w) in nodes.iter().zip(&weights) {
            let z = z0 + dz * s;
            let tau = self.gauss.eval(z);
            let fp = self.gauss.derivative(z) * dz;
            let mut v = self.oracle.form(tau).map(|c| c * fp);
            if let Some(p) = prev {
                let dist = |sgn: f64| (0..3).map(|k| (v[k] * sgn - p[k]).norm()).sum::<f64>();
                if dist(-1.0) < dist(1.0) {
                    v = v.map(|c| -c);
                }
            }
            prev = Some(v);
            for k in 0..3 {
                acc[k] += w * v[k].re;
            }
        }
        [0, 1, 2].map(|k| x0[k] + acc[k])
    }

    /// The surface point of z ∈ T (or of z̄ in the mirror triangle if `mirrored`). Near the
    /// flat point B the oracle's point of τ = f(z) would carry the rounding of τ as
    /// 1e-16/|z − B| (positions go like √|τ − τ_c| there), so within [`NEAR_FLAT`] of B the
    /// form is integrated from B along the chord instead, where z is a good coordinate.
    fn point_in_triangle(&self, z: Complex, mirrored: bool) -> SurfacePoint {
        let b = self.triangle.b;
        let zm = if mirrored { z.conj() } else { z };
        if (z - b).abs() < NEAR_FLAT {
            let flat = self.oracle.point(Complex::real(tau_c()));
            let tau = self.gauss.eval(zm);
            let normal = self.oracle.point(tau).normal;
            // Closer than 1e-12, B itself is nearer than the rounding of f would allow (f(z) may
            // round to τ_c, where the form is ∞ · 0); X moves by |X′| · 1e-12 there.
            let position = if (z - b).abs() < 1e-12 {
                flat.position
            } else {
                self.integrate(b, flat.position, zm)
            };
            return SurfacePoint { position, normal };
        }
        let tau = self.gauss.tau_in_triangle(z);
        self.oracle.point(if mirrored { tau.conj() } else { tau })
    }

    /// Which surface.
    pub fn surface(&self) -> Tpms {
        self.oracle.surface()
    }

    /// The oracle of the exact surface.
    pub fn oracle(&self) -> &Oracle {
        &self.oracle
    }

    /// The Gauss map of the covering.
    pub fn gauss(&self) -> &GaussMap {
        &self.gauss
    }

    /// The triangle T.
    pub fn triangle(&self) -> &Triangle {
        &self.triangle
    }

    /// The isometry of the reflection in AB where it is a symmetry of the surface (P and D);
    /// None for the gyroid, which realises only the rotations.
    pub fn mirror(&self) -> Option<Isometry> {
        self.mirror
    }

    /// The isometry of the rotation r_i r_j (a product of two reflections in sides of T).
    pub fn rotation(&self, i: Side, j: Side) -> Isometry {
        self.pairs[side_index(i)][side_index(j)]
    }

    /// The isometry S and the parity of a word r₁ … r_k: the word is h (even, parity false) or
    /// h r_AB (odd, parity true) with S the isometry of the rotation h.
    pub fn word(&self, word: &[Side]) -> (Isometry, bool) {
        self.extend(Isometry::IDENTITY, false, word)
    }

    /// The element g r₁ … r_k for g given as (isometry, parity) like [`SurfaceMap::word`]'s
    /// answer. The translations are not reduced, so that images stay continuous in z.
    pub fn extend(&self, mut s: Isometry, mut odd: bool, word: &[Side]) -> (Isometry, bool) {
        for &r in word {
            // Even: h r = (h r r_AB) r_AB, odd part r r_AB. Odd: h r_AB r, even part r_AB r.
            let step = if odd {
                self.pairs[0][side_index(r)]
            } else {
                self.pairs[side_index(r)][0]
            };
            s = s.then_after(&step);
            odd = !odd;
        }
        (s, odd)
    }

    /// The surface point of g(z) for the element g = (s, odd) and any z of the disk (folded
    /// into T first), unreduced: continuous in z across the sides of the triangles.
    pub fn image_of(&self, s: &Isometry, odd: bool, z: Complex) -> SurfacePoint {
        let (zt, word) = self.triangle.fold(z);
        let (s, odd) = self.extend(*s, odd, &word);
        self.image(&s, odd, zt)
    }

    /// The image under the triangle-group element (isometry `s`, parity `odd`, as from
    /// [`SurfaceMap::word`]) of the point z of T, unreduced (continuous in z).
    pub fn image(&self, s: &Isometry, odd: bool, z: Complex) -> SurfacePoint {
        // An odd word is h r_AB: its image of z is h(z̄), and the point of z̄ is the mirror
        // patch's point of f(z)‾.
        let p = self.point_in_triangle(z, odd);
        // The oracle's normal is along X_u × X_v for τ = u + iv, so along X_x × X_y for z = x + iy
        // (f is holomorphic); the isometry turns that by det(A)·A.
        let sign = s.det();
        SurfacePoint {
            position: s.apply(p.position),
            normal: s.turn(p.normal).map(|x| sign * x),
        }
    }

    /// The surface point of any z of the open disk, its position reduced into [0, 1)³, its normal
    /// along X_x × X_y for z = x + iy: a continuous normal of the covering, which on the
    /// triangles that side-swapping symmetries reach points to where the nodal φ falls.
    pub fn point(&self, z: Complex) -> SurfacePoint {
        let p = self.image_of(&Isometry::IDENTITY, false, z);
        SurfacePoint {
            position: p.position.map(|x| x.rem_euclid(1.0)),
            normal: p.normal,
        }
    }
}

fn side_index(s: Side) -> usize {
    match s {
        Side::AB => 0,
        Side::BC => 1,
        Side::CA => 2,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::presets;

    const ALL: [Tpms; 3] = [Tpms::P, Tpms::D, Tpms::G];

    /// A fixed-seed generator of uniform numbers in [0, 1).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }

        /// A point of the disk with |z| < r.
        fn disk(&mut self, r: f64) -> Complex {
            Complex::from_polar(r * self.next().sqrt(), 2.0 * std::f64::consts::PI * self.next())
        }

        fn side(&mut self) -> Side {
            SIDES[(self.next() * 3.0) as usize % 3]
        }
    }

    /// Distance modulo the cube.
    fn periodic_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
        (0..3)
            .map(|k| {
                let d = (a[k] - b[k]).rem_euclid(1.0);
                d.min(1.0 - d).powi(2)
            })
            .sum::<f64>()
            .sqrt()
    }

    /// Whether an isometry maps the nodal form of the surface to ± itself.
    fn is_nodal_symmetry(s: Tpms, iso: &Isometry) -> bool {
        let phi = presets::find(s.preset_name()).unwrap().0.surface(1);
        let probes = [
            [0.1234, 0.3456, 0.7891],
            [0.6543, 0.2109, 0.0987],
            [0.4321, 0.8765, 0.5555],
        ];
        [1.0, -1.0].iter().any(|&side| {
            probes
                .iter()
                .all(|&r| (phi.eval(iso.apply(r)) - side * phi.eval(r)).abs() < 1e-12)
        })
    }

    #[test]
    fn the_gauss_map_takes_the_triangle_onto_the_spherical_one() {
        let g = GaussMap::new();
        let t = Triangle::new();
        assert!(g.residual() < 1e-14, "{:e}", g.residual());
        assert!((g.eval(t.b).re - tau_c()).abs() < 1e-14);
        assert!((g.eval(t.c) - tau_b()).abs() < 1e-14);
        assert!(g.derivative(t.b).abs() < 1e-10);
        // The corner angles: π/4 at A is kept, π/6 at B doubles (f − τ_c ≈ c (z − B)²), and at
        // C the right angle stays.
        let (h, dir) = (1e-4, Complex::cis(5.0 * std::f64::consts::PI / 6.0));
        let w = g.eval(t.b + dir * h) - tau_c();
        // The side BC leaves B at π − π/6 in the disk and its image at π − π/3.
        assert!((w.arg() - 2.0 * std::f64::consts::PI / 3.0).abs() < 1e-3, "{}", w.arg());
        // Interior points land inside the spherical triangle: 0 ≤ arg ≤ π/4 and inside the circle.
        let mut rng = Lcg(7);
        let (o, rho) = great_circle();
        for _ in 0..500 {
            let z = rng.disk(0.6);
            if t.contains(z) {
                let tau = g.eval(z);
                assert!(tau.arg() > -1e-12 && tau.arg() < std::f64::consts::FRAC_PI_4 + 1e-12);
                assert!((tau - o).abs() <= rho + 1e-12);
            }
        }
    }

    #[test]
    fn the_map_is_conformal() {
        let mut rng = Lcg(11);
        let h = 1e-5;
        for s in ALL {
            let m = SurfaceMap::new(s);
            let mut worst = 0.0f64;
            for _ in 0..200 {
                let z = rng.disk(0.8);
                // Unreduced, so that neighbours across a side of the tiling stay neighbours.
                let x = |d: Complex| m.image_of(&Isometry::IDENTITY, false, z + d).position;
                let (xp, xm, yp, ym) = (x(Complex::real(h)), x(Complex::real(-h)), x(I * h), x(-I * h));
                let dx: Vec<f64> = (0..3).map(|k| (xp[k] - xm[k]) / (2.0 * h)).collect();
                let dy: Vec<f64> = (0..3).map(|k| (yp[k] - ym[k]) / (2.0 * h)).collect();
                let (nx, ny) = (
                    dx.iter().map(|a| a * a).sum::<f64>().sqrt(),
                    dy.iter().map(|a| a * a).sum::<f64>().sqrt(),
                );
                let cos = (0..3).map(|k| dx[k] * dy[k]).sum::<f64>() / (nx * ny);
                worst = worst.max(cos.abs()).max((nx / ny - 1.0).abs());
            }
            assert!(worst < 1e-6, "{s:?}: {worst:e}");
        }
    }

    #[test]
    fn the_generating_rotations_are_symmetries_of_the_right_orders() {
        for s in ALL {
            let m = SurfaceMap::new(s);
            let (a, b) = (m.rotation(Side::CA, Side::AB), m.rotation(Side::BC, Side::AB));
            let c = m.rotation(Side::CA, Side::BC);
            for (iso, order) in [(a, 4), (b, 6), (c, 2)] {
                assert!(is_nodal_symmetry(s, &iso), "{s:?}: {iso:?}");
                let mut p = Isometry::IDENTITY;
                for k in 1..=order {
                    p = p.then_after(&iso).reduced();
                    assert_eq!(p == Isometry::IDENTITY.reduced(), k == order, "{s:?} order {order}");
                }
            }
            // The reflections are isometries of P and D, not of the gyroid.
            assert_eq!(m.mirror().is_some(), s != Tpms::G, "{s:?}");
            if let Some(r) = m.mirror() {
                assert!(is_nodal_symmetry(s, &r), "{s:?}");
            }
        }
    }

    #[test]
    fn group_related_points_land_on_symmetry_related_points() {
        let mut rng = Lcg(3);
        for s in ALL {
            let m = SurfaceMap::new(s);
            let mut worst = 0.0f64;
            for _ in 0..300 {
                let z = rng.disk(0.7);
                let len = 1 + (rng.next() * 12.0) as usize;
                let mut word: Vec<Side> = (0..len).map(|_| rng.side()).collect();
                // The gyroid realises only the even words; P and D every word.
                if s == Tpms::G && word.len() % 2 == 1 {
                    word.pop();
                }
                // w(z), folded, against S_w applied to the point of z.
                let mut wz = z;
                for &r in word.iter().rev() {
                    wz = m.triangle().reflect(r, wz);
                }
                if wz.abs() > 0.95 {
                    continue;
                }
                let (iso, odd) = m.word(&word);
                let direct = m.point(wz).position;
                let via = if odd {
                    // h r_AB: on P and D, r_AB acts by the mirror isometry.
                    let r = m.mirror().expect("odd words only on P and D");
                    iso.then_after(&r).apply(m.point(z).position)
                } else {
                    iso.apply(m.point(z).position)
                };
                worst = worst.max(periodic_distance(direct, via));
                assert!(is_nodal_symmetry(s, &iso), "{s:?} {word:?}");
            }
            assert!(worst < 1e-12, "{s:?}: {worst:e}");
        }
    }

    #[test]
    fn integrating_the_form_across_triangles_agrees_with_the_group() {
        // Around A at |z| = 0.4, through the eight triangles of its star, by chords: an
        // independent continuation against the folded points.
        for s in ALL {
            let m = SurfaceMap::new(s);
            let z0 = Complex::from_polar(0.4, 0.1);
            let mut x = m.point(z0).position;
            let mut z = z0;
            let mut worst = 0.0f64;
            for k in 1..=60 {
                let next = Complex::from_polar(0.4, 0.1 + 0.1 * k as f64);
                x = m.integrate(z, x, next);
                z = next;
                worst = worst.max(periodic_distance(x, m.point(z).position));
            }
            assert!(worst < 1e-12, "{s:?}: {worst:e}");
        }
    }

    /// How far a mapped point is from the oracle's point with the same normal, over the
    /// symmetries `ops` of the surface: each mapped point, moved back by one of them, should be
    /// the oracle's point of the τ that its normal gives.
    pub(crate) fn off_surface(m: &SurfaceMap, ops: &[Isometry], p: SurfacePoint) -> f64 {
        let o = m.oracle();
        // The oracle's frame from three normals: M e_x, M e_y, −M e_z.
        let cols = [
            o.point(Complex::real(1.0)).normal,
            o.point(I).normal,
            o.point(Complex::default()).normal,
        ];
        let to_tau = |n: [f64; 3]| {
            let v = [0, 1, 2].map(|c| (0..3).map(|k| cols[c][k] * n[k]).sum::<f64>());
            let t = Complex::new(v[0], v[1]) / (1.0 + v[2]);
            // At the flat point itself the position goes like √|τ − τ_c|: the rounding of the
            // normal must not count.
            if (t - tau_c()).abs() < 1e-9 {
                Complex::real(tau_c())
            } else {
                t
            }
        };
        let (centre, rho) = great_circle();
        let mut best = f64::INFINITY;
        for op in ops {
            let inv = op.inverse();
            let y = inv.apply(p.position);
            for sign in [1.0, -1.0] {
                let tau = to_tau(inv.turn(p.normal).map(|x| sign * x));
                // Only normals in the patch or its mirror (the oracle's domain), with a margin.
                let t = if tau.im < 0.0 { tau.conj() } else { tau };
                if t.arg() <= std::f64::consts::FRAC_PI_4 + 1e-9 && (t - centre).abs() <= rho + 1e-9 {
                    best = best.min(periodic_distance(o.point(tau).position, y));
                }
            }
        }
        best
    }

    #[test]
    fn points_lie_on_the_exact_surface() {
        let mut rng = Lcg(5);
        for s in ALL {
            let m = SurfaceMap::new(s);
            let ops = nodal_ops(s);
            let worst = (0..60)
                .map(|_| off_surface(&m, &ops, m.point(rng.disk(0.9))))
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "{s:?}: {worst:e}");
        }
    }

    /// The symmetries of the nodal form modulo the cube (signed permutations, translations in
    /// eighths), as [`crate::exact::symmetry::find`] finds them.
    pub(crate) fn nodal_ops(s: Tpms) -> Vec<Isometry> {
        let phi = presets::find(s.preset_name()).unwrap().0.surface(1);
        let grid = crate::exact::symmetry::TRANSLATION_GRID as f64;
        crate::exact::symmetry::find(&phi)
            .ops
            .iter()
            .map(|op| Isometry {
                a: op.r.map(|row| row.map(f64::from)),
                b: op.t.map(|t| t as f64 / grid),
            })
            .collect()
    }
}
