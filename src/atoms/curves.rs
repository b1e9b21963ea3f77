//! Loci by modulation (§4.2): the curves where a main surface meets its modulating surface,
//! and the points where a third surface cuts them.
//!
//! Each grid cube is split into six tetrahedra along its main diagonal (the Kuhn split, which
//! neighbouring cubes share face by face). In a tetrahedron both fields are linear, and the
//! curve crosses a face where both vanish: a 3×3 solve in barycentric coordinates that uses
//! the face's three samples only, so the two tetrahedra sharing a face find the same point.
//! Segments are chained through their faces into polylines, and every point is then projected
//! onto the exact curve by minimum-norm Gauss–Newton steps with the analytic gradients.

use crate::cpu::Evaluator;
use crate::grid::Domain;
use crate::model::{Expr, PeriodicSurface};
use std::collections::HashMap;

/// A curve as a list of points (cell units); closed when the first and last points coincide.
pub type Polyline = Vec<[f64; 3]>;

/// The six tetrahedra of a cube, as corner numbers (bit 0 = +x, bit 1 = +y, bit 2 = +z).
const TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 3, 2, 7],
    [0, 2, 6, 7],
    [0, 6, 4, 7],
    [0, 4, 5, 7],
    [0, 5, 1, 7],
];

/// The curves where `a = levels[0]` meets `b = levels[1]` over `cells` cells, traced on a grid
/// of `res` samples per cell edge.
///
/// # Errors
/// When the surfaces cannot be sampled.
pub fn curves(
    a: &PeriodicSurface,
    b: &PeriodicSurface,
    levels: [f64; 2],
    cells: [u32; 3],
    res: u32,
) -> Result<Vec<Polyline>, crate::cpu::EvalError> {
    let res = res.max(4);
    // One sample more than the periodic domain along each axis, so the far faces close the grid.
    let n = cells.map(|c| (c * res) as usize + 1);
    let sample = |s: &PeriodicSurface, level: f64| -> Result<Vec<f64>, crate::cpu::EvalError> {
        let d = Domain::new([1; 3], n.map(|x| x as u32)).expect("positive sizes");
        // Sample i of this one-"cell" domain sits at i/n; stretching by res/n puts it at i/res.
        let surf = s
            .clone()
            .with_level(s.level + level)
            .scaled(n.map(|x| res as f64 / x as f64));
        Evaluator::new(&Expr::Surface(0), std::slice::from_ref(&surf), d).map(|e| e.eval_all())
    };
    let (fa, fb) = (sample(a, levels[0])?, sample(b, levels[1])?);
    let id = |i: usize, j: usize, k: usize| (i * n[1] + j) * n[2] + k;
    let pos = |v: usize| [v / (n[1] * n[2]), v / n[2] % n[1], v % n[2]].map(|x| x as f64 / res as f64);
    // Crossing points, one per face, merged by position: where the curve runs through an edge,
    // every face around the edge finds the same point.
    let mut points: Vec<[f64; 3]> = Vec::new();
    let mut by_position: HashMap<[i64; 3], usize> = HashMap::new();
    let mut face_point: HashMap<[usize; 3], Option<usize>> = HashMap::new();
    let mut segments: Vec<[usize; 2]> = Vec::new();
    for i in 0..n[0] - 1 {
        for j in 0..n[1] - 1 {
            for k in 0..n[2] - 1 {
                let corner = |c: usize| id(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2 & 1));
                for tet in TETS {
                    let v = tet.map(corner);
                    let mut hits: Vec<usize> = Vec::with_capacity(4);
                    for skip in 0..4 {
                        let mut face = [v[(skip + 1) % 4], v[(skip + 2) % 4], v[(skip + 3) % 4]];
                        face.sort_unstable();
                        let p = *face_point.entry(face).or_insert_with(|| {
                            crossing(face, &fa, &fb).map(|l| {
                                let pts = face.map(pos);
                                let q = [0, 1, 2].map(|x| l[0] * pts[0][x] + l[1] * pts[1][x] + l[2] * pts[2][x]);
                                let key = q.map(|c| (c * 1e10).round() as i64);
                                *by_position.entry(key).or_insert_with(|| {
                                    points.push(q);
                                    points.len() - 1
                                })
                            })
                        });
                        if let Some(p) = p {
                            if !hits.contains(&p) {
                                hits.push(p);
                            }
                        }
                    }
                    if let [a, b] = hits[..] {
                        segments.push(if a < b { [a, b] } else { [b, a] });
                    }
                }
            }
        }
    }
    segments.sort_unstable();
    segments.dedup();
    let lines = chain(&segments, points.len());
    let sa = a.clone().with_level(a.level + levels[0]);
    let sb = b.clone().with_level(b.level + levels[1]);
    Ok(lines
        .into_iter()
        .map(|l| l.into_iter().map(|p| project(&sa, &sb, points[p])).collect())
        .collect())
}

/// Barycentric coordinates of the point on a face where both linear fields vanish.
fn crossing(face: [usize; 3], fa: &[f64], fb: &[f64]) -> Option<[f64; 3]> {
    let a = face.map(|v| fa[v]);
    let b = face.map(|v| fb[v]);
    // Both must change sign over the face, or the lines cannot meet inside it.
    let spans = |x: [f64; 3]| x.iter().any(|&v| v <= 0.0) && x.iter().any(|&v| v >= 0.0);
    if !spans(a) || !spans(b) {
        return None;
    }
    // Σ l = 1, Σ lᵢ aᵢ = 0, Σ lᵢ bᵢ = 0.
    let l = super::linalg::solve3([[1.0, 1.0, 1.0], a, b], [1.0, 0.0, 0.0], |d| d.abs() >= 1e-300)?;
    l.iter().all(|&x| (-1e-12..=1.0 + 1e-12).contains(&x)).then_some(l)
}

/// Joins segments that share an end into polylines of point indices: open curves from their
/// ends first, then the closed loops that are left.
fn chain(segments: &[[usize; 2]], n_points: usize) -> Vec<Vec<usize>> {
    let mut at: Vec<Vec<usize>> = vec![Vec::new(); n_points];
    for (s, seg) in segments.iter().enumerate() {
        at[seg[0]].push(s);
        at[seg[1]].push(s);
    }
    let mut used = vec![false; segments.len()];
    let mut lines = Vec::new();
    let ends = (0..n_points).filter(|&p| at[p].len() == 1);
    let starts: Vec<usize> = ends.chain((0..n_points).filter(|&p| !at[p].is_empty())).collect();
    for start in starts {
        let mut line = vec![start];
        let mut p = start;
        while let Some(&s) = at[p].iter().find(|&&s| !used[s]) {
            used[s] = true;
            p = if segments[s][0] == p {
                segments[s][1]
            } else {
                segments[s][0]
            };
            line.push(p);
        }
        if line.len() > 1 {
            lines.push(line);
        }
    }
    lines.sort();
    lines
}

/// Minimum-norm Gauss–Newton steps onto {a = 0, b = 0}, staying put if they wander.
fn project(a: &PeriodicSurface, b: &PeriodicSurface, p: [f64; 3]) -> [f64; 3] {
    let mut x = p;
    for _ in 0..8 {
        let (fa, fb) = (a.eval(x), b.eval(x));
        let (ga, gb) = (a.gradient(x), b.gradient(x));
        let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let (aa, ab, bb) = (dot(ga, ga), dot(ga, gb), dot(gb, gb));
        let det = aa * bb - ab * ab;
        if det.abs() < 1e-12 * (aa * bb).max(1e-300) {
            break;
        }
        // Step = Jᵀ (J Jᵀ)⁻¹ F.
        let (wa, wb) = ((bb * fa - ab * fb) / det, (aa * fb - ab * fa) / det);
        x = [0, 1, 2].map(|i| x[i] - wa * ga[i] - wb * gb[i]);
    }
    let moved = (0..3).map(|i| (x[i] - p[i]).powi(2)).sum::<f64>().sqrt();
    if moved < 0.05 {
        x
    } else {
        p
    }
}

/// Points where `c = level` cuts the curves: sign changes of c along each polyline, refined.
pub fn cuts(lines: &[Polyline], c: &PeriodicSurface, level: f64) -> Vec<[f64; 3]> {
    let f = |p: [f64; 3]| c.eval(p) - level;
    let mut out = Vec::new();
    for l in lines {
        for w in l.windows(2) {
            let (v0, v1) = (f(w[0]), f(w[1]));
            if (v0 <= 0.0) != (v1 <= 0.0) {
                // Secant refinement along the (nearly straight) segment.
                let (mut lo, mut hi, mut flo) = (0.0, 1.0, v0);
                let at = |t: f64| [0, 1, 2].map(|i| w[0][i] + t * (w[1][i] - w[0][i]));
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    let fm = f(at(mid));
                    if (fm <= 0.0) == (flo <= 0.0) {
                        lo = mid;
                        flo = fm;
                    } else {
                        hi = mid;
                    }
                }
                out.push(at(0.5 * (lo + hi)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Term;

    #[test]
    fn two_planes_meet_in_lines() {
        // cos X = 0 and cos Y = 0 meet in four lines parallel to z in one cell.
        let a = PeriodicSurface::new(vec![Term::new(1.0, [1.0, 0.0, 0.0], 0.0, 1.0)]);
        let b = PeriodicSurface::new(vec![Term::new(1.0, [0.0, 1.0, 0.0], 0.0, 1.0)]);
        let lines = curves(&a, &b, [0.0, 0.0], [1, 1, 1], 10).unwrap();
        assert_eq!(lines.len(), 4, "{lines:?}");
        for l in &lines {
            assert!(l.len() >= 10);
            for p in l {
                assert!((p[0] - 0.25).abs().min((p[0] - 0.75).abs()) < 1e-9, "{p:?}");
                assert!((p[1] - 0.25).abs().min((p[1] - 0.75).abs()) < 1e-9, "{p:?}");
            }
        }
        let c = PeriodicSurface::new(vec![Term::new(1.0, [0.0, 0.0, 1.0], 0.0, 1.0)]);
        let pts = cuts(&lines, &c, 0.0);
        assert_eq!(pts.len(), 8);
        assert!(pts.iter().all(|p| (p[2] - 0.25).abs().min((p[2] - 0.75).abs()) < 1e-9));
    }

    #[test]
    fn p_and_its_grid_modulation_meet_on_closed_curves() {
        let p = crate::model::presets::find("P").unwrap().0.surface(1);
        let x = crate::model::presets::find("X(2)").unwrap().0.surface(2);
        let lines = curves(&p, &x, [0.0, 0.0], [1, 1, 1], 24).unwrap();
        assert!(!lines.is_empty());
        // Where X(2)'s nodal planes cross, its gradient vanishes and the projection stops
        // short; everywhere else the points are on the exact curve.
        let all: Vec<[f64; 3]> = lines.iter().flatten().copied().collect();
        let exact = all
            .iter()
            .filter(|q| p.eval(**q).abs() < 1e-8 && x.eval(**q).abs() < 1e-8)
            .count();
        assert!(
            exact as f64 >= 0.95 * all.len() as f64,
            "{exact} of {} on the curve",
            all.len()
        );
        assert!(all.iter().all(|q| p.eval(*q).abs() < 1e-2 && x.eval(*q).abs() < 1e-2));
    }
}
