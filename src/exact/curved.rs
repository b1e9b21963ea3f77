//! Integrals over the smooth level surface φ = level, with a marching-cubes mesh as its
//! parameter domain: area, mean curvature and the Gauss–Bonnet integral of the Gaussian
//! curvature.
//!
//! A mesh's own area is second order in the grid spacing and converges unevenly (G at level 0:
//! 3.0980 per cell at res 32, 3.0921 at 128, against the exact 3.0914). Here each triangle
//! P₀P₁P₂ is instead mapped onto the surface itself: the point y(u, v) = P₀ + u(P₁ − P₀) +
//! v(P₂ − P₀) moves along d(u, v), the barycentric blend of the unit normals ∇φ/|∇φ| at the
//! three corners, to where φ = level:
//!
//! x(u, v) = y(u, v) + t(u, v) d(u, v), φ(x) = level,
//!
//! with t found by Newton's method and its derivatives from the implicit function theorem,
//! t_u = −∇φ·(y_u + t d_u) / ∇φ·d. A shared edge depends only on its two corners, so
//! neighbouring triangles map onto abutting patches and the mapped mesh covers the surface
//! exactly once (degree one, where the mesh lies close to the surface). The signed area
//! element (x_u × x_v)·n, with n = ∇φ/|∇φ|, counts a fold of the mesh once with each sign, so
//! the sum is the surface's area with only the quadrature's error: a degree-5 rule of 7
//! points per triangle (Dunavant), smooth integrand, error O(h⁶).
//! [`Rule::Subdivided`] also evaluates each triangle's four halves and returns their sum, with
//! the difference from the whole triangle's rule, ÷ 63 (the O(h⁶) ratio of one halving), as
//! the estimated error.
//!
//! Curvatures come from the field's analytic gradient and Hessian (cosine sums) or, for other
//! expressions, its analytic gradient differenced to fourth order.
//! Everything is in the physical coordinates of the mesh, r ⊙ cell.

use crate::exact::curvature;
use crate::model::{Expr, Model, PeriodicSurface};
use rayon::prelude::*;
use std::f64::consts::TAU;

/// The field φ − level of a model, with its derivatives, in physical coordinates.
pub struct SurfaceField {
    how: How,
    /// Whether φ takes a minimum or maximum of two fields, whose surfaces meet in creases.
    creases: bool,
    level: f64,
    cell: [f64; 3],
}

enum How {
    Sum(PeriodicSurface),
    Expr(Expr, Vec<PeriodicSurface>),
}

/// Step of the fourth-order differences of the gradient, in cell units: the truncation
/// error h⁴|∇⁵φ|/30 and the rounding error ε|∇φ|/h are both near 1e-11 for terms up to
/// |k| ≈ 20 (about |h| = 3).
const HESSIAN_STEP: f64 = 1e-3;

impl SurfaceField {
    /// φ − `level` for `model` (its own level already subtracted, as the mesh is made).
    pub fn new(model: &Model, level: f64) -> Self {
        let expr = model.field();
        use crate::model::Binary::{DifferenceMax, DifferenceMin, UnionMax, UnionMin};
        let creases = expr.any(&|e| {
            matches!(
                e,
                Expr::Extremum(..) | Expr::Binary(UnionMin | UnionMax | DifferenceMin | DifferenceMax, ..)
            )
        });
        let how = match expr.as_cosine_sum(&model.surfaces) {
            Some(s) => How::Sum(s),
            None => How::Expr(expr, model.surfaces.clone()),
        };
        SurfaceField {
            how,
            creases,
            level,
            cell: model.cell,
        }
    }

    fn cell_point(&self, x: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|a| x[a] / self.cell[a])
    }

    /// φ − level and its physical gradient at the physical point `x`.
    pub fn value_gradient(&self, x: [f64; 3]) -> (f64, [f64; 3]) {
        let r = self.cell_point(x);
        let (v, g) = match &self.how {
            How::Sum(s) => (s.eval(r), s.gradient(r)),
            How::Expr(e, surfaces) => e.eval_grad(surfaces, r),
        };
        (v - self.level, [0, 1, 2].map(|a| g[a] / self.cell[a]))
    }

    /// The physical Hessian at the physical point `x`.
    pub fn hessian(&self, x: [f64; 3]) -> [[f64; 3]; 3] {
        let r = self.cell_point(x);
        let m = match &self.how {
            How::Sum(s) => s.hessian(r),
            How::Expr(e, surfaces) => {
                let grad = |a: usize, d: f64| {
                    let mut p = r;
                    p[a] += d;
                    e.eval_grad(surfaces, p).1
                };
                let h = HESSIAN_STEP;
                let mut m = [[0.0; 3]; 3];
                for a in 0..3 {
                    let (p1, m1, p2, m2) = (grad(a, h), grad(a, -h), grad(a, 2.0 * h), grad(a, -2.0 * h));
                    for b in 0..3 {
                        m[b][a] = (8.0 * (p1[b] - m1[b]) - (p2[b] - m2[b])) / (12.0 * h);
                    }
                }
                // Symmetrise: the differences of ∂_b φ along a and of ∂_a φ along b agree to
                // the differences' error.
                for a in 0..3 {
                    for b in 0..a {
                        let s = 0.5 * (m[a][b] + m[b][a]);
                        m[a][b] = s;
                        m[b][a] = s;
                    }
                }
                m
            }
        };
        let c = self.cell;
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| m[a][b] / (c[a] * c[b])))
    }
}

/// How each triangle is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// The 7-point degree-5 rule over each triangle.
    Single,
    /// The rule over each triangle's four halves, with the whole-triangle rule as the error
    /// estimate.
    Subdivided,
}

/// Integrals over the smooth surface covered by a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceIntegrals {
    /// Area of the smooth surface (the mesh's units squared).
    pub area: f64,
    /// Estimated error of `area` ([`Rule::Subdivided`] only).
    pub area_error: Option<f64>,
    /// √(∫H² dA / ∫dA), H = ½∇·(∇φ/|∇φ|), in the mesh's units⁻¹.
    pub rms_mean_curvature: f64,
    /// The largest |H| at the quadrature points.
    pub max_mean_curvature: f64,
    /// ∫K dA / 2π: the Euler characteristic by Gauss–Bonnet, for a closed surface.
    pub gauss_bonnet_chi: f64,
}

/// Why the smooth surface could not be integrated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CurvedError {
    /// φ is a minimum or maximum of fields (a union or difference): its surface is made of
    /// pieces that meet in creases, where the curvature is not defined and the quadrature
    /// would not converge.
    #[error("φ takes a minimum or maximum of fields (a union or difference, §3.2), so its surface has creases where the pieces meet: the curvature is not defined there and the smooth area is not computed (the mesh's area above still is)")]
    Creases,
    /// ∇φ vanishes on or near the surface, or Newton's method found no point of it.
    #[error("{failed} of {points} quadrature points found no smooth point of the surface (∇φ = 0 there, or a crease): the surface is not smooth, so its curvature and precise area are not defined")]
    NotSmooth {
        /// Points that failed.
        failed: u64,
        /// Points tried.
        points: u64,
    },
}

/// Dunavant's degree-5 rule on the reference triangle: barycentric (u, v) and weights that
/// sum to 1.
const RULE: [(f64, f64, f64); 7] = {
    const A1: f64 = 0.059_715_871_789_770;
    const B1: f64 = 0.470_142_064_105_115;
    const W1: f64 = 0.132_394_152_788_506;
    const A2: f64 = 0.797_426_985_353_087;
    const B2: f64 = 0.101_286_507_323_456;
    const W2: f64 = 0.125_939_180_544_827;
    [
        (1.0 / 3.0, 1.0 / 3.0, 0.225),
        (A1, B1, W1),
        (B1, A1, W1),
        (B1, B1, W1),
        (A2, B2, W2),
        (B2, A2, W2),
        (B2, B2, W2),
    ]
};

/// The four halves of the reference triangle, as (origin, u edge, v edge) in (u, v).
const HALVES: [[(f64, f64); 3]; 4] = [
    [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)],
    [(0.5, 0.0), (1.0, 0.0), (0.5, 0.5)],
    [(0.0, 0.5), (0.5, 0.5), (0.0, 1.0)],
    [(0.5, 0.0), (0.5, 0.5), (0.0, 0.5)],
];

/// Sums over quadrature points: area, ∫H², ∫K, max |H|, failures, points.
#[derive(Clone, Copy, Default)]
struct Sums {
    area: f64,
    coarse_area: f64,
    h2: f64,
    k: f64,
    max_h: f64,
    failed: u64,
    points: u64,
}

impl Sums {
    fn add(mut self, o: Sums) -> Sums {
        self.area += o.area;
        self.coarse_area += o.coarse_area;
        self.h2 += o.h2;
        self.k += o.k;
        self.max_h = self.max_h.max(o.max_h);
        self.failed += o.failed;
        self.points += o.points;
        self
    }
}

/// One mesh triangle and its corners' normals.
struct Patch<'a> {
    field: &'a SurfaceField,
    p: [[f64; 3]; 3],
    d: [[f64; 3]; 3],
}

/// What one point of a patch contributes: the area element (per unit u·v area) and H, K.
struct Point {
    da: f64,
    h: f64,
    k: f64,
}

impl Patch<'_> {
    /// The surface point over (u, v), by Newton's method along d.
    fn point(&self, u: f64, v: f64) -> Option<Point> {
        let lerp = |q: &[[f64; 3]; 3]| [0, 1, 2].map(|a| q[0][a] + u * (q[1][a] - q[0][a]) + v * (q[2][a] - q[0][a]));
        let edge = |q: &[[f64; 3]; 3], i: usize| [0, 1, 2].map(|a| q[i][a] - q[0][a]);
        let (y, d) = (lerp(&self.p), lerp(&self.d));
        let mut t = 0.0;
        let at = |t: f64| self.field.value_gradient(add(y, d, t));
        let (mut value, mut g) = at(t);
        // Rounding leaves steps near ε times the coordinates' size; once a step is well below
        // that scale, Newton's quadratic convergence makes one more step the last.
        let scale = 1.0 + y.iter().chain(&self.field.cell).fold(0.0f64, |m, v| m.max(v.abs()));
        let mut converged = false;
        let mut last = false;
        for _ in 0..40 {
            let slope = dot(g, d);
            if !(slope.abs() > 0.0) || !value.is_finite() {
                return None;
            }
            let step = value / slope;
            t -= step;
            (value, g) = at(t);
            if last || value == 0.0 {
                converged = true;
                break;
            }
            last = step.abs() <= 1e-10 * (scale + t.abs());
        }
        let x = add(y, d, t);
        let slope = dot(g, d);
        if !converged || !(slope.abs() > 0.0) {
            return None;
        }
        let (yu, yv, du, dv) = (edge(&self.p, 1), edge(&self.p, 2), edge(&self.d, 1), edge(&self.d, 2));
        let tu = -dot(g, add(yu, du, t)) / slope;
        let tv = -dot(g, add(yv, dv, t)) / slope;
        let xu = add(add(yu, du, t), d, tu);
        let xv = add(add(yv, dv, t), d, tv);
        let len = dot(g, g).sqrt();
        let da = dot(cross(xu, xv), g) / len;
        let m = self.field.hessian(x);
        Some(Point {
            da,
            h: curvature::mean(g, m),
            k: curvature::gaussian(g, m),
        })
    }

    /// The rule over the sub-triangle `q` of the reference triangle (area ratio `scale`).
    fn rule(&self, q: [(f64, f64); 3], scale: f64, sums: &mut Sums, coarse: bool) {
        for &(a, b, w) in &RULE {
            let u = q[0].0 + a * (q[1].0 - q[0].0) + b * (q[2].0 - q[0].0);
            let v = q[0].1 + a * (q[1].1 - q[0].1) + b * (q[2].1 - q[0].1);
            sums.points += 1;
            let Some(p) = self.point(u, v) else {
                sums.failed += 1;
                continue;
            };
            // The reference triangle has area ½.
            let wa = 0.5 * scale * w * p.da;
            if coarse {
                sums.coarse_area += wa;
                continue;
            }
            sums.area += wa;
            sums.h2 += wa * p.h * p.h;
            sums.k += wa * p.k;
            sums.max_h = sums.max_h.max(p.h.abs());
        }
    }
}

/// Integrates over the smooth surface that the triangles `triangles` (physical corners, wound
/// as marching cubes winds the walls of φ ≤ level, so that their normals point up ∇φ) mesh.
///
/// # Errors
/// [`CurvedError::Creases`] for a union or difference, [`CurvedError::NotSmooth`] where the surface has points with ∇φ = 0 or creases that the
/// mapping cannot cross.
pub fn integrate(
    field: &SurfaceField,
    triangles: &[[[f64; 3]; 3]],
    rule: Rule,
) -> Result<SurfaceIntegrals, CurvedError> {
    if field.creases {
        return Err(CurvedError::Creases);
    }
    let sums = triangles
        .par_iter()
        .fold(Sums::default, |mut sums, &p| {
            let mut d = [[0.0; 3]; 3];
            for i in 0..3 {
                let g = field.value_gradient(p[i]).1;
                let len = dot(g, g).sqrt();
                if !(len > 0.0 && len.is_finite()) {
                    sums.failed += 1;
                    sums.points += 1;
                    return sums;
                }
                d[i] = g.map(|x| x / len);
            }
            let patch = Patch { field, p, d };
            let whole = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)];
            match rule {
                Rule::Single => patch.rule(whole, 1.0, &mut sums, false),
                Rule::Subdivided => {
                    patch.rule(whole, 1.0, &mut sums, true);
                    for q in HALVES {
                        patch.rule(q, 0.25, &mut sums, false);
                    }
                }
            }
            sums
        })
        .reduce(Sums::default, Sums::add);
    if sums.failed > 0 {
        return Err(CurvedError::NotSmooth {
            failed: sums.failed,
            points: sums.points,
        });
    }
    let area = sums.area;
    Ok(SurfaceIntegrals {
        area,
        area_error: (rule == Rule::Subdivided).then(|| (sums.area - sums.coarse_area).abs() / 63.0),
        rms_mean_curvature: if area > 0.0 {
            (sums.h2 / area).max(0.0).sqrt()
        } else {
            0.0
        },
        max_mean_curvature: sums.max_h,
        gauss_bonnet_chi: sums.k / TAU,
    })
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a + s·b.
fn add(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Domain;
    use crate::mesh::Sampled;
    use std::f64::consts::PI;

    fn sampled(phi: &str, cell: f64, res: u32) -> Sampled {
        let text = format!(
            "[surfaces]\nP = {{ preset = \"P\" }}\nG = {{ preset = \"G\" }}\nD = {{ preset = \"D\" }}\n\
             PX = {{ preset = \"P-exact\" }}\nDX = {{ preset = \"D-exact\" }}\nGX = {{ preset = \"G-exact\" }}\nIX = {{ preset = \"I-WP-exact\" }}\n\
             [model]\nphi = \"{phi}\"\ncell = [{cell}, {cell}, {cell}]\n"
        );
        let model = Model::from_toml(&text, "test").unwrap();
        Sampled::new(&model, Domain::cube(1, res).unwrap()).unwrap()
    }

    /// A sphere of radius 0.3: area 4πR², H = 1/R everywhere, χ = 2, known to the rule's
    /// error at a coarse grid; in a cell of edge 2, every length doubles.
    #[test]
    fn a_sphere_is_integrated_to_its_closed_forms() {
        let phi = "(x - 0.5)^2 + (y - 0.5)^2 + (z - 0.5)^2 - 0.09";
        for cell in [1.0, 2.0] {
            let r = 0.3 * cell;
            let s = sampled(phi, cell, 24).smooth(0.0, Rule::Subdivided).unwrap();
            let area = 4.0 * PI * r * r;
            assert!((s.area - area).abs() < 1e-9 * area, "{} vs {area}", s.area);
            let err = s.area_error.unwrap();
            assert!(err < 1e-8 * area && err >= 0.0, "{err}");
            assert!(
                (s.rms_mean_curvature - 1.0 / r).abs() < 1e-7,
                "{}",
                s.rms_mean_curvature
            );
            assert!((s.max_mean_curvature - 1.0 / r).abs() < 1e-7);
            assert!((s.gauss_bonnet_chi - 2.0).abs() < 1e-8, "{}", s.gauss_bonnet_chi);
        }
    }

    /// Gauss–Bonnet holds for any surface of the topology: the nodal P has genus 3 per cell
    /// (χ = −4), the nodal G genus 5 per cube (χ = −8), the nodal D genus 9 (χ = −16), though
    /// none of them is minimal.
    #[test]
    fn gauss_bonnet_gives_the_euler_characteristic_of_the_nodal_surfaces() {
        for (phi, chi) in [("P", -4.0), ("G", -8.0), ("D", -16.0)] {
            let s = sampled(phi, 1.0, 32).smooth(0.0, Rule::Single).unwrap();
            assert!((s.gauss_bonnet_chi - chi).abs() < 1e-3, "{phi}: {}", s.gauss_bonnet_chi);
            assert!(s.rms_mean_curvature > 0.1, "{phi}: the nodal form is not minimal");
        }
    }

    /// The area converges at the rule's order: two grids agree far below the mesh's own
    /// error, and within the estimated error.
    #[test]
    fn precise_areas_agree_across_grids_within_their_estimates() {
        // Unions and differences have creases: no precise answer is claimed for them.
        for phi in ["max(P, G)", "union_min(P, G)", "difference_max(P, G)"] {
            let e = sampled(phi, 1.0, 8).smooth(0.0, Rule::Subdivided).unwrap_err();
            assert!(e.to_string().contains("creases"), "{e}");
        }
        for phi in ["P", "G"] {
            let coarse = sampled(phi, 1.0, 20).smooth(0.0, Rule::Subdivided);
            let fine = sampled(phi, 1.0, 40).smooth(0.0, Rule::Subdivided);
            let (c, f) = (coarse.unwrap(), fine.unwrap());
            let diff = (c.area - f.area).abs();
            assert!(diff < 1e-7 * f.area, "{phi}: {} vs {}", c.area, f.area);
            assert!(
                diff <= 20.0 * c.area_error.unwrap() + 1e-12,
                "{phi}: {diff} vs {:?}",
                c.area_error
            );
        }
    }

    /// φ's sign fixes H's: −P has the opposite mean curvature, the same Gaussian.
    #[test]
    fn the_sign_of_the_field_fixes_the_sign_of_h() {
        let a = sampled("P - 0.5", 1.0, 24);
        let b = sampled("0.5 - P", 1.0, 24);
        let (sa, sb) = (
            a.smooth(0.0, Rule::Single).unwrap(),
            b.smooth(0.0, Rule::Single).unwrap(),
        );
        assert!((sa.area - sb.area).abs() < 1e-9);
        assert!(
            (sa.gauss_bonnet_chi - sb.gauss_bonnet_chi).abs() < 1e-6,
            "{} vs {}",
            sa.gauss_bonnet_chi,
            sb.gauss_bonnet_chi
        );
        let field = |s: &str| {
            SurfaceField::new(
                &Model::from_toml(
                    &format!("[surfaces]\nP = {{ preset = \"P\" }}\n[model]\nphi = \"{s}\"\n"),
                    "t",
                )
                .unwrap(),
                0.0,
            )
        };
        let x = [0.1, 0.2, 0.3];
        let (fa, fb) = (field("P - 0.5"), field("0.5 - P"));
        let h = |f: &SurfaceField| curvature::mean(f.value_gradient(x).1, f.hessian(x));
        assert!((h(&fa) + h(&fb)).abs() < 1e-12 && h(&fa).abs() > 0.1);
    }

    /// The differenced Hessian of an expression matches the analytic one of the same cosine sum.
    #[test]
    fn the_differenced_hessian_matches_the_analytic_one() {
        let model = |phi: &str| {
            Model::from_toml(
                &format!(
                    "[surfaces]\nG = {{ preset = \"G\" }}\nI = {{ preset = \"I-WP\" }}\n[model]\nphi = \"{phi}\"\n"
                ),
                "t",
            )
            .unwrap()
        };
        let sum = SurfaceField::new(&model("G + 0.3 * I"), 0.0);
        // abs(·) of a positive field is the same field, but not a cosine sum.
        let expr = SurfaceField::new(&model("abs(G + 0.3 * I + 10) - 10"), 0.0);
        assert!(matches!(expr.how, How::Expr(..)));
        for x in [[0.1, 0.2, 0.3], [0.71, 0.05, 0.9], [0.33, 0.66, 0.01]] {
            let (a, b) = (sum.hessian(x), expr.hessian(x));
            for i in 0..3 {
                for j in 0..3 {
                    assert!(
                        (a[i][j] - b[i][j]).abs() < 1e-7 * (1.0 + a[i][j].abs()),
                        "{a:?} vs {b:?}"
                    );
                }
            }
        }
    }

    /// The refined presets are minimal surfaces to the targets: their smooth areas within
    /// 2·10⁻⁶ of the Weierstrass oracle's closed forms (I-WP: 3.46410 ± 10⁻⁵, from fits), rms
    /// mean curvature under 10⁻⁴ cell edges⁻¹, and P-exact's Gauss–Bonnet χ −4.
    #[test]
    fn the_exact_presets_reach_their_areas_and_zero_mean_curvature() {
        use crate::exact::weierstrass::{Oracle, Tpms};
        let sampled = |name: &str| sampled(name, 1.0, 16);
        for (name, area, tolerance) in [
            ("PX", Oracle::new(Tpms::P).area_per_cube(), 2e-6),
            ("DX", Oracle::new(Tpms::D).area_per_cube(), 2e-6),
            ("GX", Oracle::new(Tpms::G).area_per_cube(), 2e-6),
            ("IX", 3.46410, 1e-5 / 3.46410),
        ] {
            let s = sampled(name).smooth(0.0, Rule::Subdivided).unwrap();
            assert!(
                (s.area - area).abs() <= tolerance * area,
                "{name}: area {} vs {area}",
                s.area
            );
            assert!(s.area_error.unwrap() < 1e-7 * area, "{name}: {:?}", s.area_error);
            assert!(s.rms_mean_curvature <= 1e-4, "{name}: rms H {}", s.rms_mean_curvature);
            if name == "PX" {
                assert!((s.gauss_bonnet_chi + 4.0).abs() < 0.01, "{}", s.gauss_bonnet_chi);
            }
        }
    }
}
