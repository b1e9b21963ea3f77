//! Points of the exact Schwarz P, Schwarz D and Schoen gyroid G, from their Enneper–Weierstrass
//! representation, placed in the frame of the nodal presets of the same names.
//!
//! # Representation
//!
//! The three surfaces are the Bonnet associates of one minimal immersion of the Riemann surface
//! w² = τ⁸ − 14τ⁴ + 1 (genus 3), τ being the stereographic coordinate of the Gauss map:
//!
//! X(τ) = Re e^{iθ} ∫_{τ_c}^{τ} Φ(τ') dτ',  Φ = (1 − τ², i(1 + τ²), 2τ) · R(τ),  R = 1/√(τ⁸ − 14τ⁴ + 1).
//!
//! This is the Weierstrass form (f(1 − g²)/2, i f(1 + g²)/2, f g) with g = τ and f = 2R, so
//! - Φ·Φ = 0 (conformal), and ds = |R|(1 + |τ|²)|dτ| = (1/√2)|Φ||dτ|;
//! - the unit normal is N(τ) = (2 Re τ, 2 Im τ, |τ|² − 1)/(1 + |τ|²), which is the direction of
//!   X_u × X_v for τ = u + iv (the inverse stereographic map from the north pole; τ = 0 has
//!   N = −z);
//! - the Gaussian curvature is K = −4 / (|R|²(1 + |τ|²)⁴), so dA = dσ/|K| with dσ the area
//!   element of the unit sphere.
//!
//! The metric |R|(1 + |τ|²)|dτ| does not depend on θ: the associates are isometric, and the
//! patch area in τ-units is the same for P, D and G. Only their period lattices differ.
//!
//! # Conventions: the Bonnet angle and the frame
//!
//! The roots of τ⁸ − 14τ⁴ + 1 are τ_c iᵏ and iᵏ/τ_c with τ_c = √(2 − √3) = (√6 − √2)/2: on the
//! real and imaginary axes. Their normals are the ⟨111⟩ directions (the flat points, where the
//! Gauss map branches), so in the τ-frame the cube axes are z and (1, ±1, 0)/√2: the τ-frame is
//! the cube frame turned by 45° about z. (Some sources write τ⁸ + 14τ⁴ + 1, which τ ↦ e^{iπ/4}τ
//! turns into this one: there the roots lie on the diagonals and the frame is not turned, but Φ dτ
//! picks up a factor i, so every Bonnet angle moves by 90°: P and D swap, and G is at
//! 90° − θ_G = 51.985…° up to sign.)
//!
//! The period lattice is computed from the integrals, not imposed: every loop around two branch
//! points a, b is a closed cycle, with period 2 Re e^{iθ} ∫_a^b Φ. After the 45° turn these
//! vectors have components in multiples of one length, whose integer span
//! [`Oracle::new`] reduces and classifies (from the shortest vector and the cell volume):
//! - θ = 90°: simple cubic, edge K(¾) = 2.15651…: **P**;
//! - θ = 0: face-centred, cube edge 2K(¼) = 3.37150…: **D** (the Fd-3m cube of the nodal D);
//! - θ = θ_G = arctan(K(¼)/K(¾)) = 38.01477…°: body-centred, cube edge 2K(¼) cos θ_G
//!   = 2K(¾) sin θ_G = 2.65624…: **G** (the Ia-3d cube). At other angles the six periods span
//!   a dense set, not a lattice.
//!
//! The points are then scaled by 1/(cube edge) and placed by a proper rotation M and a shift:
//! position = M · X / edge + origin, where X(τ_c) = 0 so that the flat point τ_c lands on the
//! origin, and the normal is M · N(τ) (no sign flip). M and the origin were found by trying the
//! 24 proper rotations of the cube after the 45° turn, and the tests hold them:
//! - P: M = R_z(−135°), origin (¼, ¼, ¼), the point of the nodal P on the 3-fold axis;
//! - D: M = R_z(−135°), origin (⅛, ⅛, ⅛), likewise for the nodal D;
//! - G: M = R_x(180°) · R_z(−45°), origin (0, 0, 0), and θ = +θ_G.
//!
//! These points lie on the exact surfaces by symmetry: each is an inversion centre of the
//! nodal form (φ(2c − r) = −φ(r)) on a 3-fold axis, so the exact surface of the same space group
//! passes through it with normal along that axis. Then τ = 0 lands on (½, 0, ¼) for P, normal
//! −z (the mirror image in x ↔ y of the saddle (0, ½, ¼) of the nodal P, a −4 centre, where
//! symmetry fixes the exact P too),
//! on (¼, ¼, 0) for D, normal −z, and on (0, −¼, ⅛) for G, normal +z.
//!
//! The gyroid surface is centrosymmetric; its two labyrinths are enantiomers. Which of them is
//! on the side where φ > 0 is the handedness that the sign of θ fixes: with a proper M and the
//! normal M · N(τ), only θ = +θ_G gives the nodal G; −θ_G gives its mirror image (the tests
//! check that it does not fit).
//!
//! # The fundamental patch
//!
//! The patch is the part of the surface whose normals fill one (2,3,4) spherical triangle, with
//! corners ⟨100⟩ (angle π/4, τ = 0), ⟨110⟩ (π/2, τ_b = (√2 − 1) e^{iπ/4}) and ⟨111⟩ (π/3, the flat
//! point τ_c). It is parametrised by gnomonic coordinates 0 ≤ b ≤ a ≤ 1 of the normal,
//! n ∝ (a + b, a − b, −√2)/√2 in the τ-frame ([`Oracle::patch_tau`]), in which the triangle's
//! sides are straight: b = 0 is the ray arg τ = π/4 (⟨100⟩ to ⟨110⟩), a = b the real axis
//! (⟨100⟩ to ⟨111⟩) and a = 1 the great-circle arc from ⟨110⟩ to ⟨111⟩.
//!
//! A genus-3 unit has total curvature 2πχ = −8π, so its Gauss map covers the sphere twice, that
//! is 2 × 48 = 96 images of the triangle. The primitive cell holds one genus-3 unit, so a cube of
//! edge 1 holds 96 patches for P, 4 × 96 = 384 for D (fcc, four primitive cells per cube) and
//! 2 × 96 = 192 for G (bcc, two). For the gyroid only half of these are images of the patch under
//! its symmetries; the other half are images of the mirror patch over τ̄ ([`Oracle::cube_points`]).
//!
//! # How far the nodal forms are
//!
//! Over the patch (2016 points), the largest distance from the exact surface to the nodal form,
//! by Newton projection onto φ = 0 (first order |φ|/|∇φ| in brackets), in cell units:
//! P 1.191e-2 (1.175e-2), D 7.524e-4 (7.522e-4), G 1.345e-3 (1.345e-3); the normals agree with
//! ∇φ/|∇φ| to a dot product of at least 0.9915 (P), 0.99984 (D) and 0.99984 (G).
//!
//! # Numerics
//!
//! R has a |τ − τ_c|^{−1/2} singularity at the flat point. Writing
//! τ⁸ − 14τ⁴ + 1 = (τ_c − τ) · S(τ) · (7 + 4√3 − τ⁴), S = (τ_c + τ)(τ_c² + τ²), and integrating from
//! τ_c along the straight segment with τ' = τ_c + (τ − τ_c)s², the integrand becomes
//! −2√(τ_c − τ) · Φ_reg(τ_c + (τ − τ_c)s²), with Φ_reg = √(τ_c − τ) Φ, analytic on s ∈ [0, 1]. The
//! other roots keep clear of these paths (the nearest, iτ_c, is 0.37 from the corner τ_b), which
//! leaves the nearest singularity of the s-integrand outside a Bernstein ellipse of parameter
//! about 3 for every τ of the patch, so Gauss–Legendre with [`NODES`] nodes reaches rounding:
//! the tests hold 24 and 64 nodes within 1e-14 in cell units, and a second path, straight from
//! τ = 0 with a composite rule, within 1e-12. The principal square roots of (τ_c − τ), S and 7 + 4√3 − τ⁴ give one continuous branch of
//! R on the patch (with R(0) = 1): their arguments stay in (−π/2, 0], [0, π) and near 0.
//!
//! The period integrals between two branch points a, b use τ = a + (b − a)(1 − cos πv)/2, which
//! turns both square-root ends into a smooth integrand (Gauss–Chebyshev in disguise).
//!
//! Near the flat point the position depends on τ like √|τ − τ_c|: rounding τ by 1e-17 moves
//! the point by about 3e-9. [`Oracle::patch`] therefore puts the corner at τ_c exactly; callers
//! who need points very near the flat point should build τ as τ_c + δ with δ exact.

use super::complex::{Complex, I};
use super::elliptic;
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};

/// Gauss–Legendre nodes for the patch integrals; 24 already agree with 64 to rounding.
pub const NODES: usize = 40;

/// Gauss–Legendre nodes for the period integrals between branch points, which are longer.
const PERIOD_NODES: usize = 64;

pub use crate::model::tiling::Tpms;

impl Tpms {
    /// The Bravais lattice of its translations in the cube of edge 1.
    pub fn lattice_kind(self) -> LatticeKind {
        match self {
            Tpms::P => LatticeKind::SimpleCubic,
            Tpms::D => LatticeKind::FaceCentred,
            Tpms::G => LatticeKind::BodyCentred,
        }
    }
}

/// A cubic Bravais lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LatticeKind {
    /// One lattice point per cube.
    SimpleCubic,
    /// Four per cube: the corners and the face centres.
    FaceCentred,
    /// Two per cube: the corners and the body centre.
    BodyCentred,
}

impl LatticeKind {
    /// Lattice points (primitive cells) per cube.
    pub fn points_per_cube(self) -> usize {
        match self {
            LatticeKind::SimpleCubic => 1,
            LatticeKind::FaceCentred => 4,
            LatticeKind::BodyCentred => 2,
        }
    }

    /// Cube edge over the shortest lattice vector.
    fn edge_over_shortest(self) -> f64 {
        match self {
            LatticeKind::SimpleCubic => 1.0,
            LatticeKind::FaceCentred => 2f64.sqrt(),
            LatticeKind::BodyCentred => 2.0 / 3f64.sqrt(),
        }
    }

    /// Tell the kind from the shortest vector λ and the primitive volume V: λ³/V is 1, √2 and
    /// 3√3/4 ≈ 1.299 for the three; None if it is none of them.
    fn classify(shortest: f64, volume: f64) -> Option<LatticeKind> {
        let q = shortest.powi(3) / volume;
        [
            LatticeKind::SimpleCubic,
            LatticeKind::FaceCentred,
            LatticeKind::BodyCentred,
        ]
        .into_iter()
        .find(|k| {
            let e = k.edge_over_shortest();
            let want = 1.0 / (e.powi(3) / k.points_per_cube() as f64);
            (q - want).abs() < 1e-9 * want
        })
    }
}

/// A point of an exact surface with its unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Position in cell units, in the frame of the nodal preset.
    pub position: [f64; 3],
    /// Unit normal, pointing to where the nodal φ grows.
    pub normal: [f64; 3],
}

/// Points of one exact TPMS, with the lattice, scale and frame computed once.
#[derive(Clone, Debug)]
pub struct Oracle {
    surface: Tpms,
    theta: f64,
    /// e^{iθ}.
    rot: Complex,
    /// τ-frame to nodal frame, proper.
    m: [[f64; 3]; 3],
    /// 1 / cube edge in τ-units.
    scale: f64,
    origin: [f64; 3],
    nodes: Vec<f64>,
    weights: Vec<f64>,
    lattice: [[f64; 3]; 3],
    periods: Vec<[f64; 3]>,
    kind: LatticeKind,
    patch_area: f64,
}

/// τ_c = √(2 − √3) = (√6 − √2)/2, the flat point on the positive real axis (normal ⟨111⟩).
pub fn tau_c() -> f64 {
    (6f64.sqrt() - 2f64.sqrt()) / 2.0
}

/// τ_b = (√2 − 1) e^{iπ/4}, the ⟨110⟩ corner of the patch.
pub fn tau_b() -> Complex {
    Complex::from_polar(2f64.sqrt() - 1.0, PI / 4.0)
}

/// 7 + 4√3 = τ⁴ at the outer roots of τ⁸ − 14τ⁴ + 1.
fn w_outer() -> f64 {
    7.0 + 4.0 * 3f64.sqrt()
}

/// √(τ_c − τ) · Φ(τ): analytic near the patch, flat point included.
fn phi_reg(t: Complex) -> [Complex; 3] {
    let tc = tau_c();
    let t2 = t * t;
    let s = (t + tc) * (t2 + tc * tc);
    let r = 1.0 / (s.sqrt() * (w_outer() - t2 * t2).sqrt());
    [(1.0 - t2) * r, I * (1.0 + t2) * r, 2.0 * t * r]
}

/// Φ(τ) on the branch with R(0) = 1; infinite at τ_c.
fn phi(t: Complex) -> [Complex; 3] {
    let d = (tau_c() - t).sqrt();
    phi_reg(t).map(|c| c / d)
}

/// |R(τ)|² (1 + |τ|²)⁴ / 4 = 1/|K|, times |τ_c − τ| to keep it finite at τ_c.
fn inverse_curvature_reg(t: Complex) -> f64 {
    let tc = tau_c();
    let t2 = t * t;
    let s = (t + tc) * (t2 + tc * tc);
    let r2 = 1.0 / (s.abs() * (w_outer() - t2 * t2).abs());
    r2 * (1.0 + t.norm()).powi(4) / 4.0
}

/// Gauss–Legendre nodes and weights on [0, 1], ascending, by Newton's method on Pₙ.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut xs = vec![0.0; n];
    let mut ws = vec![0.0; n];
    for i in 0..n {
        // Tricomi's estimate of the i-th root, then Newton to convergence.
        let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let (pn, pm) = if n == 1 { (x, 1.0) } else { (p1, p0) };
            dp = n as f64 * (x * pn - pm) / (x * x - 1.0);
            let dx = pn / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        xs[n - 1 - i] = 0.5 * (1.0 + x);
        ws[n - 1 - i] = 1.0 / ((1.0 - x * x) * dp * dp);
    }
    (xs, ws)
}

/// ∫ from τ_c to τ of Φ, with τ' = τ_c + (τ − τ_c)s² (module docs).
fn integral_from_flat(t: Complex, nodes: &[f64], weights: &[f64]) -> [Complex; 3] {
    let tc = tau_c();
    let d = t - tc;
    let mut acc = [Complex::default(); 3];
    for (&s, &w) in nodes.iter().zip(weights) {
        let f = phi_reg(Complex::real(tc) + d * (s * s));
        for a in 0..3 {
            acc[a] += f[a] * w;
        }
    }
    let c = -2.0 * (-d).sqrt();
    acc.map(|x| x * c)
}

/// The eight roots of τ⁸ − 14τ⁴ + 1: τ_c iᵏ, then iᵏ/τ_c.
fn branch_points() -> [Complex; 8] {
    let tc = tau_c();
    let mut b = [Complex::default(); 8];
    for k in 0..4 {
        let u = I.powi(k as i32);
        b[k] = u * tc;
        b[k + 4] = u / tc;
    }
    b
}

/// ∫ Φ along the segment between branch points `ia` and `ib`, up to its sign (which depends on
/// the sheet and does not matter for a lattice). τ = a + (b − a)u, u = (1 − cos πv)/2 gives
/// −iπ ∫₀¹ (1 − τ², i(1 + τ²), 2τ)/√Q₂(τ) dv, Q₂ the product over the six other roots, whose square
/// root is followed continuously from node to node.
fn segment_integral(ia: usize, ib: usize, nodes: &[f64], weights: &[f64]) -> [Complex; 3] {
    let bp = branch_points();
    let (a, b) = (bp[ia], bp[ib]);
    let mut acc = [Complex::default(); 3];
    let mut prev: Option<Complex> = None;
    for (&v, &w) in nodes.iter().zip(weights) {
        let u = 0.5 * (1.0 - (PI * v).cos());
        let t = a + (b - a) * u;
        let mut q2 = Complex::real(1.0);
        for (k, &r) in bp.iter().enumerate() {
            if k != ia && k != ib {
                q2 *= t - r;
            }
        }
        let mut r = q2.sqrt();
        if let Some(p) = prev {
            if (r - p).norm() > (r + p).norm() {
                r = -r;
            }
        }
        prev = Some(r);
        let t2 = t * t;
        let p = [1.0 - t2, I * (1.0 + t2), 2.0 * t];
        for c in 0..3 {
            acc[c] += p[c] / r * w;
        }
    }
    acc.map(|x| x * (-I * PI))
}

/// Distance from p to the segment [a, b].
fn segment_distance(p: Complex, a: Complex, b: Complex) -> f64 {
    let d = b - a;
    let t = (((p - a) * d.conj()).re / d.norm()).clamp(0.0, 1.0);
    (a + d * t - p).abs()
}

/// The unit normal of the Gauss map at τ, in the τ-frame.
fn gauss_normal(t: Complex) -> [f64; 3] {
    let q = 1.0 + t.norm();
    [2.0 * t.re / q, 2.0 * t.im / q, (t.norm() - 1.0) / q]
}

fn matvec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn matmul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn rot_z(angle: f64) -> [[f64; 3]; 3] {
    let (s, c) = angle.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// The Hermite-style echelon basis of the integer span of `rows` (None if the rank is below 3).
fn integer_basis(mut rows: Vec<[i64; 3]>) -> Option<[[i64; 3]; 3]> {
    let mut basis = [[0; 3]; 3];
    for (col, slot) in basis.iter_mut().enumerate() {
        loop {
            let p = (0..rows.len())
                .filter(|&i| rows[i][col] != 0)
                .min_by_key(|&i| rows[i][col].abs())?;
            let pr = rows[p];
            let mut clean = true;
            for (i, r) in rows.iter_mut().enumerate() {
                if i != p && r[col] != 0 {
                    let q = r[col] / pr[col];
                    for k in 0..3 {
                        r[k] -= q * pr[k];
                    }
                    clean &= r[col] == 0;
                }
            }
            if clean {
                *slot = pr;
                rows.remove(p);
                break;
            }
        }
    }
    Some(basis)
}

/// Pairwise (Gauss) reduction of a 3D lattice basis, shortest first.
fn reduce(mut b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    for _ in 0..100 {
        let mut changed = false;
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    let mu = (dot(b[i], b[j]) / dot(b[j], b[j])).round();
                    if mu != 0.0 {
                        b[i] = [0, 1, 2].map(|k| b[i][k] - mu * b[j][k]);
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    b.sort_by(|x, y| dot(*x, *x).total_cmp(&dot(*y, *y)));
    b
}

fn det(b: &[[f64; 3]; 3]) -> f64 {
    b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0])
}

/// The greatest common divisor of two non-negative reals that are integer multiples of one
/// length up to rounding: Euclid's algorithm, stopping at remainders below `tol`.
fn real_gcd(mut a: f64, mut b: f64, tol: f64) -> f64 {
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    while b > tol {
        let r = a % b;
        let r = r.min(b - r);
        a = b;
        b = r;
    }
    a
}

/// An affine symmetry r ↦ A r + b of a nodal form, with φ(A r + b) = side · φ(r).
struct Symmetry {
    a: [[f64; 3]; 3],
    b: [f64; 3],
    side: f64,
}

impl Symmetry {
    /// The image of a point, reduced into [0, 1)³, its normal still pointing where φ grows.
    fn apply(&self, p: SurfacePoint) -> SurfacePoint {
        let r = matvec(&self.a, p.position);
        SurfacePoint {
            position: [0, 1, 2].map(|k| (r[k] + self.b[k]).rem_euclid(1.0)),
            normal: matvec(&self.a, p.normal).map(|x| self.side * x),
        }
    }
}

/// The symmetries of the nodal preset of the surface modulo the unit cube (signed
/// permutations with translations in eighths that map φ to ±φ), as [`super::symmetry::find`]
/// finds them.
fn symmetries(surface: Tpms) -> Vec<Symmetry> {
    let phi = crate::model::presets::find(surface.preset_name())
        .expect("the TPMS presets exist")
        .0
        .surface(1);
    let grid = super::symmetry::TRANSLATION_GRID as f64;
    super::symmetry::find(&phi)
        .ops
        .iter()
        .map(|op| Symmetry {
            a: op.r.map(|row| row.map(f64::from)),
            b: op.t.map(|t| t as f64 / grid),
            side: op.sign as f64,
        })
        .collect()
}

impl Oracle {
    /// Compute the period lattice, the scale and the frame of one surface (about a millisecond).
    ///
    /// # Panics
    ///
    /// If the integrals do not give a cubic lattice of the surface's kind, which would be a bug
    /// in this module, not a condition of the input.
    pub fn new(surface: Tpms) -> Oracle {
        let theta_g = (elliptic::k(0.25) / elliptic::k(0.75)).atan();
        // The 45° turn from the τ-frame to cube axes, then a cube rotation (module docs).
        let (theta, m, origin) = match surface {
            Tpms::P => (FRAC_PI_2, rot_z(-0.75 * PI), [0.25; 3]),
            Tpms::D => (0.0, rot_z(-0.75 * PI), [0.125; 3]),
            Tpms::G => {
                let rx = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
                (theta_g, matmul(&rx, &rot_z(-0.25 * PI)), [0.0; 3])
            }
        };
        Oracle::with_frame(surface, theta, m, origin)
    }

    /// An oracle with a given Bonnet angle, proper rotation and origin; the scale and the lattice
    /// come from the integrals. The tests use it to check that other frames do not fit.
    fn with_frame(surface: Tpms, theta: f64, m: [[f64; 3]; 3], origin: [f64; 3]) -> Oracle {
        let (nodes, weights) = gauss_legendre(NODES);
        let rot = Complex::cis(theta);

        // Periods 2 Re e^{iθ}∫_a^b Φ over segments that keep clear of the other roots, in the
        // nodal orientation but τ-units.
        let (pn, pw) = gauss_legendre(PERIOD_NODES);
        let bp = branch_points();
        let mut raw = Vec::new();
        for i in 0..8 {
            for j in i + 1..8 {
                let clear = (0..8)
                    .filter(|&k| k != i && k != j)
                    .all(|k| segment_distance(bp[k], bp[i], bp[j]) > 0.3);
                if clear {
                    let w = segment_integral(i, j, &pn, &pw);
                    raw.push(matvec(&m, w.map(|c| 2.0 * (rot * c).re)));
                }
            }
        }

        // Components are integer multiples of one length g: find it, then the integer span.
        let big = raw.iter().flatten().fold(0.0f64, |a, &x| a.max(x.abs()));
        let tol = 1e-9 * big;
        let g = raw
            .iter()
            .flatten()
            .map(|x| x.abs())
            .filter(|&x| x > tol)
            .fold(0.0, |a, x| real_gcd(a, x, tol));
        let ints: Vec<[i64; 3]> = raw.iter().map(|v| v.map(|x| (x / g).round() as i64)).collect();
        let off = raw
            .iter()
            .zip(&ints)
            .flat_map(|(v, n)| (0..3).map(move |k| (v[k] - n[k] as f64 * g).abs()));
        let off = off.fold(0.0, f64::max);
        assert!(off < tol, "periods are not commensurate: off by {off:e}");
        let basis = integer_basis(ints).expect("the periods span space");
        let basis = reduce(basis.map(|r| r.map(|x| x as f64 * g)));
        let mut shortest = f64::INFINITY;
        for c in 0..125 {
            let n = [c % 5, c / 5 % 5, c / 25].map(|x| x as f64 - 2.0);
            if n != [0.0; 3] {
                let v = [0, 1, 2].map(|k| n[0] * basis[0][k] + n[1] * basis[1][k] + n[2] * basis[2][k]);
                shortest = shortest.min(dot(v, v).sqrt());
            }
        }
        let kind = LatticeKind::classify(shortest, det(&basis).abs()).expect("the period lattice is cubic");
        let scale = 1.0 / (shortest * kind.edge_over_shortest());

        let mut oracle = Oracle {
            surface,
            theta,
            rot,
            m,
            scale,
            origin,
            nodes,
            weights,
            lattice: basis.map(|r| r.map(|x| x * scale)),
            periods: raw.iter().map(|v| v.map(|x| x * scale)).collect(),
            kind,
            patch_area: 0.0,
        };
        oracle.patch_area = oracle.integrate_patch_area(NODES);
        oracle
    }

    /// Which surface this is.
    pub fn surface(&self) -> Tpms {
        self.surface
    }

    /// The Bonnet angle θ in radians: π/2 for P, 0 for D, +arctan(K(¼)/K(¾)) for G, the sign
    /// that gives the nodal G's handedness with the normal of [`Oracle::point`].
    pub fn bonnet_angle(&self) -> f64 {
        self.theta
    }

    /// A reduced basis of the period lattice (shortest first), in cell units and the nodal frame,
    /// as found from the integrals: ±unit vectors for P, ⟨½ ½ 0⟩ for D, ⟨½ ½ ½⟩ for G.
    pub fn lattice(&self) -> [[f64; 3]; 3] {
        self.lattice
    }

    /// The kind of the period lattice found from the integrals.
    pub fn lattice_kind(&self) -> LatticeKind {
        self.kind
    }

    /// Every period computed (loops around pairs of branch points), cell units, nodal frame,
    /// unrounded: each is a lattice vector up to the quadrature error.
    pub fn periods(&self) -> &[[f64; 3]] {
        &self.periods
    }

    /// The cube edge in the units of τ-integrals (K(¾) for P, 2K(¼) for D, 2K(¼) cos θ_G for G);
    /// positions are the integrals divided by it.
    pub fn edge(&self) -> f64 {
        1.0 / self.scale
    }

    /// The point with Gauss-map coordinate τ, for τ in the closed patch: the triangle with
    /// corners 0, [`tau_b`] and [`tau_c`] bounded by [0, τ_c], [0, τ_b] and the great-circle arc
    /// from τ_b to τ_c (the image of [`Oracle::patch_tau`]), or in its mirror image τ̄ (the
    /// mirror patch, which [`Oracle::cube_points`] uses). The integral runs from τ_c along a
    /// straight segment; elsewhere it continues analytically for a while, but only these two
    /// triangles are tested. Finite everywhere, the flat point τ_c included.
    pub fn point(&self, tau: Complex) -> SurfacePoint {
        self.point_with(tau, &self.nodes, &self.weights)
    }

    fn point_with(&self, tau: Complex, nodes: &[f64], weights: &[f64]) -> SurfacePoint {
        let f = integral_from_flat(tau, nodes, weights);
        let x = matvec(&self.m, f.map(|c| (self.rot * c).re));
        SurfacePoint {
            position: [0, 1, 2].map(|k| self.scale * x[k] + self.origin[k]),
            normal: matvec(&self.m, gauss_normal(tau)),
        }
    }

    /// τ for gnomonic coordinates (a, b) of the normal, 0 ≤ b ≤ a ≤ 1: (0, 0) is τ = 0 (⟨100⟩),
    /// (1, 0) is τ_b (⟨110⟩), (1, 1) is τ_c (⟨111⟩, the flat point), and the sides of the triangle
    /// are the sides of the patch.
    pub fn patch_tau(a: f64, b: f64) -> Complex {
        if a == 1.0 && b == 1.0 {
            // Exactly, since positions there depend on τ like √|τ − τ_c| (module docs).
            return Complex::real(tau_c());
        }
        let n = (1.0 + a * a + b * b).sqrt();
        Complex::new((a + b) * FRAC_1_SQRT_2, (a - b) * FRAC_1_SQRT_2) / (n + 1.0)
    }

    /// About `n` points (at least 3) over the whole patch, on a triangular grid of the gnomonic
    /// coordinates with m + 1 points per side, (m + 1)(m + 2)/2 ≥ n: corners (the flat point
    /// included) and edges are on it. Row by row in a, then b.
    pub fn patch(&self, n: usize) -> Vec<SurfacePoint> {
        let mut m = 1;
        while (m + 1) * (m + 2) / 2 < n {
            m += 1;
        }
        let mut out = Vec::with_capacity((m + 1) * (m + 2) / 2);
        for i in 0..=m {
            for j in 0..=i {
                out.push(self.point(Oracle::patch_tau(i as f64 / m as f64, j as f64 / m as f64)));
            }
        }
        out
    }

    /// The area per cube of edge 1, in closed form: 3K(¼)/K(¾) for P, 3K(¾)/K(¼) for D,
    /// 3/sin 2θ_G for G.
    pub fn area_per_cube(&self) -> f64 {
        let (k1, k3) = (elliptic::k(0.25), elliptic::k(0.75));
        match self.surface {
            Tpms::P => 3.0 * k1 / k3,
            Tpms::D => 3.0 * k3 / k1,
            Tpms::G => 3.0 / (2.0 * (k1 / k3).atan()).sin(),
        }
    }

    /// How many images of the patch tile a cube of edge 1: 96 per genus-3 unit (module docs)
    /// times the primitive cells per cube, 96, 384 and 192.
    pub fn patches_per_cube(&self) -> usize {
        96 * self.kind.points_per_cube()
    }

    /// The area of the patch in cell units, integrated numerically over the normals' triangle.
    pub fn patch_area(&self) -> f64 {
        self.patch_area
    }

    /// ∫ dσ/|K| over the spherical triangle in gnomonic coordinates, dσ = da db/(1 + a² + b²)^{3/2},
    /// with the Duffy map a = 1 − tu, b = 1 − t (Jacobian t) that cancels the 1/|τ − τ_c| of 1/|K|
    /// at the flat-point corner: a tensor Gauss–Legendre rule then converges exponentially.
    fn integrate_patch_area(&self, order: usize) -> f64 {
        let (x, w) = gauss_legendre(order);
        let tc = Complex::real(tau_c());
        let mut sum = 0.0;
        for (&t, &wt) in x.iter().zip(&w) {
            for (&u, &wu) in x.iter().zip(&w) {
                let (a, b) = (1.0 - t * u, 1.0 - t);
                let tau = Oracle::patch_tau(a, b);
                let sphere = (1.0 + a * a + b * b).powf(-1.5);
                sum += wt * wu * t * sphere * inverse_curvature_reg(tau) / (tc - tau).abs();
            }
        }
        sum * self.scale * self.scale
    }

    /// The patch copied over the cube [0, 1)³ by the symmetries of the surface: `n` points per
    /// patch ([`Oracle::patch`]), each copy r ↦ A r + b reduced modulo 1, with the normal turned
    /// by ±A so that it still points where the nodal φ grows. Points that two copies share (on
    /// their common edges) are kept once.
    ///
    /// The symmetries are those of the nodal preset, φ(A r + b) = ±φ(r), with A a signed
    /// permutation and b in eighths, found by trying them: the exact surface has the space group
    /// of its nodal form (side-swapping operations included: Im-3m for P, Pn-3m of cell edge ½ for D,
    /// Ia-3d for G). For the
    /// gyroid every symmetry turns normals by a proper rotation (the side-swapping ones are
    /// improper), so they reach only 24 of the 48 triangles of normals: the other half of the
    /// surface is the image of the mirror patch τ ↦ τ̄, which is added for all three surfaces
    /// (for P and D it only repeats copies). [`Oracle::cube_copies`] counts the copies.
    pub fn cube_points(&self, n: usize) -> Vec<SurfacePoint> {
        self.copies(n).2
    }

    /// The number of distinct copies of the patch that [`Oracle::cube_points`] lays over the cube;
    /// it equals [`Oracle::patches_per_cube`].
    pub fn cube_copies(&self) -> usize {
        self.copies(3).1
    }

    /// (copies of the direct patch, copies of both, the points).
    fn copies(&self, n: usize) -> (usize, usize, Vec<SurfacePoint>) {
        let ops = symmetries(self.surface);
        let mut m = 1;
        while (m + 1) * (m + 2) / 2 < n {
            m += 1;
        }
        let mut taus = Vec::new();
        for i in 0..=m {
            for j in 0..=i {
                taus.push(Oracle::patch_tau(i as f64 / m as f64, j as f64 / m as f64));
            }
        }
        let direct: Vec<SurfacePoint> = taus.iter().map(|&t| self.point(t)).collect();
        let mirror: Vec<SurfacePoint> = taus.iter().map(|&t| self.point(t.conj())).collect();
        // An interior point tells the copies apart.
        let marks = [Oracle::patch_tau(0.6, 0.3), Oracle::patch_tau(0.6, 0.3).conj()].map(|t| self.point(t));
        let key = |r: [f64; 3]| r.map(|x| ((x.rem_euclid(1.0) * 1e9).round() as i64).rem_euclid(1_000_000_000));
        let mut copies = std::collections::HashSet::new();
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        let mut direct_copies = 0;
        for (patch, mark) in [(&direct, marks[0]), (&mirror, marks[1])] {
            for op in &ops {
                if !copies.insert(key(op.apply(mark).position)) {
                    continue;
                }
                for p in patch {
                    let q = op.apply(*p);
                    if seen.insert(key(q.position)) {
                        out.push(q);
                    }
                }
            }
            if direct_copies == 0 {
                direct_copies = copies.len();
            }
        }
        (direct_copies, copies.len(), out)
    }

    /// The holomorphic form e^{iθ}Φ(τ), rotated and scaled into the nodal frame: d(position) =
    /// Re(form(τ) dτ). Infinite at τ_c.
    pub fn form(&self, tau: Complex) -> [Complex; 3] {
        let f = phi(tau).map(|c| self.rot * c * self.scale);
        [0, 1, 2].map(|r| f[0] * self.m[r][0] + f[1] * self.m[r][1] + f[2] * self.m[r][2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::presets;
    use crate::model::surface::PeriodicSurface;

    const ALL: [Tpms; 3] = [Tpms::P, Tpms::D, Tpms::G];

    fn nodal(s: Tpms) -> PeriodicSurface {
        presets::find(s.preset_name()).unwrap().0.surface(1)
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        dot(d, d).sqrt()
    }

    fn norm(v: [f64; 3]) -> f64 {
        dot(v, v).sqrt()
    }

    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }

    /// (max first-order distance |φ|/|∇φ|, min normal · ∇φ/|∇φ|) of points from a nodal form.
    fn against_nodal(points: &[SurfacePoint], phi: &PeriodicSurface) -> (f64, f64) {
        let (mut far, mut worst) = (0.0f64, 1.0f64);
        for p in points {
            let g = phi.gradient(p.position);
            far = far.max(phi.eval(p.position).abs() / norm(g));
            worst = worst.min(dot(p.normal, g) / norm(g));
        }
        (far, worst)
    }

    #[test]
    fn the_closed_form_areas_and_the_gyroid_angle() {
        let want = [(Tpms::P, 2.3451029), (Tpms::D, 3.8377847), (Tpms::G, 3.0914438)];
        for (s, a) in want {
            let o = Oracle::new(s);
            assert!((o.area_per_cube() - a).abs() < 1e-7, "{s:?}: {}", o.area_per_cube());
        }
        assert!((Oracle::new(Tpms::G).bonnet_angle().to_degrees() - 38.01477398910807).abs() < 1e-12);
        assert_eq!(Oracle::new(Tpms::P).bonnet_angle(), FRAC_PI_2);
        assert_eq!(Oracle::new(Tpms::D).bonnet_angle(), 0.0);
    }

    /// Every computed period is a vector of the expected lattice in the edge-1 cube, and the
    /// reduced basis spans exactly that lattice (its volume is 1/points per cube).
    #[test]
    fn the_period_lattices_are_cubic_of_the_right_kind() {
        let theta_g = (elliptic::k(0.25) / elliptic::k(0.75)).atan();
        let edges = [
            elliptic::k(0.75),
            2.0 * elliptic::k(0.25),
            2.0 * elliptic::k(0.25) * theta_g.cos(),
        ];
        for (s, edge) in ALL.into_iter().zip(edges) {
            let o = Oracle::new(s);
            assert_eq!(o.lattice_kind(), s.lattice_kind(), "{s:?}");
            assert!((o.edge() - edge).abs() < 1e-13, "{s:?}: edge {} vs {edge}", o.edge());
            let in_lattice = |v: [f64; 3]| {
                let n = v.map(|x| 2.0 * x);
                let r = n.map(|x| x.round());
                let off = (0..3).map(|k| (n[k] - r[k]).abs()).fold(0.0, f64::max);
                let parity = r.map(|x| x.rem_euclid(2.0) as i32);
                let ok = match s.lattice_kind() {
                    LatticeKind::SimpleCubic => parity == [0; 3],
                    LatticeKind::FaceCentred => (parity[0] + parity[1] + parity[2]) % 2 == 0,
                    LatticeKind::BodyCentred => parity[0] == parity[1] && parity[1] == parity[2],
                };
                ok && off < 1e-12
            };
            assert!(o.periods().len() >= 6);
            for v in o.periods() {
                assert!(in_lattice(*v), "{s:?}: period {v:?}");
                assert!(norm(*v) > 0.5, "{s:?}: period {v:?}");
            }
            let b = o.lattice();
            for v in b {
                assert!(in_lattice(v), "{s:?}: basis {v:?}");
            }
            let volume = det(&b).abs();
            let want = 1.0 / s.lattice_kind().points_per_cube() as f64;
            assert!((volume - want).abs() < 1e-13, "{s:?}: volume {volume}");
        }
    }

    #[test]
    fn the_patch_tiles_the_cube_with_the_closed_form_area() {
        for s in ALL {
            let o = Oracle::new(s);
            let total = o.patches_per_cube() as f64 * o.patch_area();
            assert!(
                (total / o.area_per_cube() - 1.0).abs() < 1e-9,
                "{s:?}: {total} vs {}",
                o.area_per_cube()
            );
            // A lower order agrees: the Duffy map leaves an analytic integrand.
            let low = o.integrate_patch_area(24);
            assert!((low / o.patch_area() - 1.0).abs() < 1e-12, "{s:?}");
        }
        assert_eq!([96, 384, 192], ALL.map(|s| Oracle::new(s).patches_per_cube()));
    }

    /// The symmetry copies tile the cube: as many as the count from the Gauss map, and all on
    /// the nodal surface with matching normals.
    #[test]
    fn the_cube_copies_are_as_many_as_the_patches_per_cube() {
        let want = [(Tpms::P, 1.2e-2), (Tpms::D, 7.5e-4), (Tpms::G, 1.3e-3)];
        for (s, far_want) in want {
            let o = Oracle::new(s);
            assert_eq!(o.cube_copies(), o.patches_per_cube(), "{s:?}");
            // The gyroid's symmetries turn normals only by rotations: half the copies.
            let (direct, both, _) = o.copies(3);
            assert_eq!(direct, if s == Tpms::G { both / 2 } else { both }, "{s:?}");
            let points = o.cube_points(10);
            let (far, worst) = against_nodal(&points, &nodal(s));
            assert!(far < 1.2 * far_want && worst > 0.99, "{s:?}: {far:e}, {worst}");
            assert!(points.iter().all(|p| p.position.iter().all(|x| (0.0..1.0).contains(x))));
        }
    }

    /// Φ is isotropic, the metric is |Φ||dτ|/√2, the normal is X_u × X_v, and form() is the
    /// derivative of point().
    #[test]
    fn the_representation_is_conformal_with_the_stated_metric_and_normal() {
        for s in ALL {
            let o = Oracle::new(s);
            for &(a, b) in &[(0.0, 0.0), (0.3, 0.1), (0.9, 0.5), (1.0, 0.99)] {
                let t = Oracle::patch_tau(a, b);
                let f = o.form(t);
                let sq = f[0] * f[0] + f[1] * f[1] + f[2] * f[2];
                let len2: f64 = f.iter().map(|c| c.norm()).sum();
                assert!(sq.abs() < 1e-14 * len2, "{s:?}: Φ·Φ = {sq}");
                let xu = f.map(|c| c.re);
                let xv = f.map(|c| (I * c).re);
                assert!((dot(xu, xu) - 0.5 * len2).abs() < 1e-13 * len2);
                assert!(dot(xu, xv).abs() < 1e-13 * len2);
                let n = o.point(t).normal;
                let c = cross(xu, xv);
                assert!(
                    (dot(c, n) / norm(c) - 1.0).abs() < 1e-13,
                    "{s:?}: normal against X_u × X_v"
                );
                let h = 1e-6;
                let d = [0, 1, 2]
                    .map(|k| (o.point(t + h).position[k] - o.point(t - Complex::real(h)).position[k]) / (2.0 * h));
                assert!(dist(d, xu) < 1e-6 * norm(xu), "{s:?}: {d:?} vs {xu:?}");
            }
        }
    }

    /// Two orders of the flat-point rule agree to rounding, and so does a second path: straight
    /// from τ = 0 with a composite Gauss–Legendre rule on form(), for points away from τ_c.
    #[test]
    fn points_agree_between_quadrature_orders_and_paths() {
        let (n24, w24) = gauss_legendre(24);
        let (n64, w64) = gauss_legendre(64);
        let (n16, w16) = gauss_legendre(16);
        for s in ALL {
            let o = Oracle::new(s);
            let base = o.point(Complex::real(0.0)).position;
            let mut worst_order = 0.0f64;
            let mut worst_path = 0.0f64;
            for i in 0..=12 {
                for j in 0..=i {
                    let t = Oracle::patch_tau(i as f64 / 12.0, j as f64 / 12.0);
                    let a = o.point_with(t, &n24, &w24).position;
                    let b = o.point_with(t, &n64, &w64).position;
                    worst_order = worst_order.max(dist(a, b));
                    if (t - tau_c()).abs() > 0.05 {
                        let panels = 32;
                        let mut x = base;
                        for p in 0..panels {
                            for (&u, &w) in n16.iter().zip(&w16) {
                                let f = o.form(t * ((p as f64 + u) / panels as f64));
                                for k in 0..3 {
                                    x[k] += (f[k] * t).re * w / panels as f64;
                                }
                            }
                        }
                        worst_path = worst_path.max(dist(x, o.point(t).position));
                    }
                }
            }
            assert!(worst_order < 1e-14, "{s:?}: orders differ by {worst_order:e}");
            assert!(worst_path < 1e-12, "{s:?}: paths differ by {worst_path:e}");
        }
    }

    #[test]
    fn points_at_and_near_the_flat_point_are_finite_and_continuous() {
        for s in ALL {
            let o = Oracle::new(s);
            let c = o.point(Complex::real(tau_c()));
            assert!(c.position.iter().all(|x| x.is_finite()));
            for k in 1..=14 {
                let eps = 10f64.powi(-k);
                for angle in [PI, 5.0 * PI / 6.0, 2.0 * PI / 3.0] {
                    let p = o.point(Complex::real(tau_c()) + Complex::from_polar(eps, angle));
                    let d = dist(p.position, c.position);
                    assert!(d.is_finite() && d < 0.5 * eps.sqrt(), "{s:?}: ε {eps:e}: {d:e}");
                    assert!(dist(p.normal, c.normal) < 2.0 * eps, "{s:?}");
                }
            }
        }
    }

    /// The placement: the nodal forms are within their known distances of the exact surfaces, and
    /// the normals agree; the other gyroid (−θ_G) does not fit.
    #[test]
    fn the_patch_lies_on_the_nodal_surface_of_the_same_name() {
        let want = [(Tpms::P, 1.2e-2), (Tpms::D, 7.5e-4), (Tpms::G, 1.3e-3)];
        for (s, far_want) in want {
            let o = Oracle::new(s);
            let (far, worst) = against_nodal(&o.patch(600), &nodal(s));
            assert!((far / far_want - 1.0).abs() < 0.2, "{s:?}: max distance {far:e}");
            assert!(worst > 0.99, "{s:?}: normal · ∇φ/|∇φ| down to {worst}");
        }
        let g = Oracle::new(Tpms::G);
        let mirror = Oracle::with_frame(Tpms::G, -g.bonnet_angle(), g.m, g.origin);
        let (far, worst) = against_nodal(&mirror.patch(100), &nodal(Tpms::G));
        assert!(far > 1e-2 || worst < 0.0, "the other gyroid fits: {far:e}, {worst}");
    }

    /// The corners sit on the points that symmetry fixes, where the nodal forms vanish too.
    #[test]
    fn the_corners_are_at_the_symmetric_points() {
        let r3 = 1.0 / 3f64.sqrt();
        let cases = [
            (Tpms::P, [0.5, 0.0, 0.25], [0.0, 0.0, -1.0], [0.25; 3], [-r3; 3]),
            (Tpms::D, [0.25, 0.25, 0.0], [0.0, 0.0, -1.0], [0.125; 3], [-r3; 3]),
            (Tpms::G, [0.0, -0.25, 0.125], [0.0, 0.0, 1.0], [0.0; 3], [r3; 3]),
        ];
        for (s, face, face_n, flat, flat_n) in cases {
            let o = Oracle::new(s);
            let phi = nodal(s);
            let p = o.point(Complex::real(0.0));
            assert!(dist(p.position, face) < 1e-14, "{s:?}: {:?}", p.position);
            assert!(dist(p.normal, face_n) < 1e-15, "{s:?}");
            let q = o.point(Complex::real(tau_c()));
            assert!(
                dist(q.position, flat) < 1e-15 && dist(q.normal, flat_n) < 1e-15,
                "{s:?}"
            );
            assert!(phi.eval(face).abs() < 1e-14 && phi.eval(flat).abs() < 1e-14, "{s:?}");
            let patch = o.patch(50);
            assert_eq!(patch[0], p);
            assert_eq!(*patch.last().unwrap(), q);
        }
        // The exact P's saddle (0, ½, ¼) is the x ↔ y mirror image of the τ = 0 corner.
        let p = Oracle::new(Tpms::P).point(Complex::real(0.0)).position;
        assert!(dist([p[1], p[0], p[2]], [0.0, 0.5, 0.25]) < 1e-14);
    }
}
