//! Tilings of the hyperbolic plane by Wythoff's construction from the (2,4,6) triangle, and
//! their images on P, D and G modulo the cube's translations.
//!
//! The mirrors of T are m_a (the side BC, opposite A), m_b (CA) and m_c (AB). A tiling is a
//! non-empty set of active mirrors; its generator point p lies on every inactive mirror and at
//! one hyperbolic distance from every active one, so all edges have one length. Each active
//! mirror gives an edge from p to its mirror image, a geodesic crossing the mirror at right
//! angles; each corner V of T of rotation order k (4 at A, 6 at B, 2 at C) carries a tile with 2k
//! sides if both mirrors through V are active, k if one is (none if k = 2: the tile would be a
//! digon, that is an edge), and none if p = V (then V is a vertex).
//!
//! | active | p | name | vertex figure | per unit: V, E, F |
//! |---|---|---|---|---|
//! | a | A | {6,4} | 6.6.6.6 | 12, 24, 8 |
//! | b | B | {4,6} | 4⁶ | 8, 24, 12 |
//! | c | C | r{6,4} | 4.6.4.6 | 24, 48, 20 |
//! | a, c | on CA | t{6,4} | 4.12.12 | 48, 72, 20 |
//! | b, c | on BC | t{4,6} | 6.8.8 | 48, 72, 20 |
//! | a, b | on AB | rr{6,4} | 4.4.6.4 | 48, 96, 44 |
//! | a, b, c | incentre | tr{6,4} | 4.8.12 | 96, 144, 44 |
//!
//! A genus-3 unit is 96 triangles; V − E + F = χ = −4 for every row. The duals (a vertex at
//! each tile's centre, an edge across each edge, a tile about each vertex) swap V and F: the
//! dual of {6,4} is {4,6}, and the others are named by their tiles' vertex configurations,
//! V4.6.4.6, V4.12.12, V6.8.8, V4.4.6.4 and V4.8.12 (the last is the (2,4,6) triangles).
//!
//! On P the vertices of {6,4} are the 12 sodalite sites per cube (the permutations of
//! (½, 0, ¼) and (½, 0, ¾)), joined at √2/4 of the cube edge: the sodalite net **sod**,
//! Im-3m; those of {4,6} are the 8 flat points (¼ or ¾)³, joined along the cube axes at ½: the
//! primitive cubic net **pcu** of half the cube, Pm-3m. On D the vertices of {6,4} (48 per
//! cube) have Im-3m and those of {4,6} (32, the flat points) Fm-3m; on G (24 and 16) Ia-3d and
//! Im-3m, as moyo finds them: the sets of vertices can be more symmetric than the nets, whose
//! groups (with the edges) are Im-3m and Pn-3m on D, Ia-3d and Ia-3d on G. The nets, by their
//! coordination sequences, are nbo and hxg on D, lcs and bcs on G (the module docs of
//! [`super`]).
//!
//! The tiling is laid on a surface triangle by triangle: the 96·(cells per cube) triangles of a
//! cube are the classes of the triangle group modulo the cube's translations, found by a
//! breadth-first search through the reflections, each class carrying the isometry of
//! [`SurfaceMap::word`]. Vertices, edges (by their midpoints) and tiles (by their centres) are
//! then kept once per cube, to 1e-8.

use super::map::{Isometry, Side, SurfaceMap, Triangle, SIDES};
use crate::crystal::symmetry::{space_group, SpaceGroup};
use crate::crystal::Crystal;
use crate::exact::complex::Complex;
use crate::exact::weierstrass::SurfacePoint;
use std::collections::HashMap;

pub use crate::model::tiling::{Sites, Wythoff, TILINGS};

/// The side of T that each of m_a, m_b, m_c is.
pub const MIRRORS: [Side; 3] = [Side::BC, Side::CA, Side::AB];

/// Hyperbolic distance (as sinh d) from z to the geodesic of a side of T.
fn sinh_distance(t: &Triangle, side: Side, z: Complex) -> f64 {
    let q = 1.0 - z.norm();
    match side {
        Side::AB => 2.0 * z.im.abs() / q,
        Side::CA => 2.0 * (z * Complex::cis(-std::f64::consts::FRAC_PI_4)).im.abs() / q,
        Side::BC => ((z - t.bc_centre).norm() - t.bc_radius * t.bc_radius).abs() / (t.bc_radius * q),
    }
}

/// The point at hyperbolic arc length fraction s ∈ [0, 1] along the geodesic from p to q.
pub fn geodesic(p: Complex, q: Complex, s: f64) -> Complex {
    // Move p to 0 by the disk automorphism φ(z) = (z − p)/(1 − p̄z), where geodesics from 0 are
    // diameters, and back.
    let w = (q - p) / (1.0 - p.conj() * q);
    let r = w.abs();
    if r == 0.0 {
        return p;
    }
    let w = w * ((s * r.atanh()).tanh() / r);
    (w + p) / (1.0 + p.conj() * w)
}

/// Bisection for the root of a continuous function with a sign change on [0, 1].
fn bisect(f: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    let flo = f(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) > 0.0) == (flo > 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

impl Wythoff {
    /// The generator point p in the disk (module docs).
    pub fn generator(&self, t: &Triangle) -> Complex {
        let (a, b, c) = (Complex::default(), t.b, t.c);
        let d = |side: Side, z: Complex| sinh_distance(t, side, z);
        match self.active {
            [true, false, false] => a,
            [false, true, false] => b,
            [false, false, true] => c,
            // On CA (from C to A), balancing BC against AB.
            [true, false, true] => geodesic(
                c,
                a,
                bisect(|s| d(Side::BC, geodesic(c, a, s)) - d(Side::AB, geodesic(c, a, s))),
            ),
            // On BC (from B to C), balancing CA against AB.
            [false, true, true] => geodesic(
                b,
                c,
                bisect(|s| d(Side::CA, geodesic(b, c, s)) - d(Side::AB, geodesic(b, c, s))),
            ),
            // On AB (from A to B), balancing BC against CA.
            [true, true, false] => geodesic(
                a,
                b,
                bisect(|s| d(Side::BC, geodesic(a, b, s)) - d(Side::CA, geodesic(a, b, s))),
            ),
            _ => {
                // The incentre, on the bisector of A (arg z = π/8) out to where it meets BC,
                // |e r − o| = ρ: r² − 2 Re(ē o) r + |o|² − ρ² = 0, the smaller root.
                let e = Complex::cis(std::f64::consts::PI / 8.0);
                let h = (e.conj() * t.bc_centre).re;
                let far = e * (h - (h * h - t.bc_centre.norm() + t.bc_radius * t.bc_radius).sqrt());
                let g = |s: f64| geodesic(a, far, s);
                g(bisect(|s| d(Side::BC, g(s)) - d(Side::AB, g(s))))
            }
        }
    }
}

/// One edge of a mapped tiling: a polyline on the surface, its midpoint in [0, 1)³.
#[derive(Clone, Debug)]
pub struct Edge {
    /// Points from one end to the other, in cell units, with the surface's normals there.
    pub points: Vec<SurfacePoint>,
    /// Where the edge crosses its mirror of T (the midpoint, for the tilings that are not
    /// duals), in [0, 1)³.
    pub crossing: [f64; 3],
}

/// One tile: its centre on the surface, in [0, 1)³, and its number of sides.
#[derive(Clone, Copy, Debug)]
pub struct Tile {
    /// The image of the corner of T that it is centred on.
    pub centre: [f64; 3],
    /// Sides (and vertices).
    pub sides: usize,
}

/// A tiling mapped onto a surface, one cube's worth (modulo the cube's translations).
#[derive(Clone, Debug)]
pub struct MappedTiling {
    /// Vertices in [0, 1)³, with their normals.
    pub vertices: Vec<SurfacePoint>,
    /// Edges, each once.
    pub edges: Vec<Edge>,
    /// Tiles, each once.
    pub tiles: Vec<Tile>,
    /// Triangles of the (2,4,6) tiling per cube (96 per genus-3 unit).
    pub triangles: usize,
}

/// Rounding key of a point modulo the cube, at 1e-8 (callers that meet a point near a cell
/// boundary of the rounding look up the neighbours too).
fn key(r: [f64; 3]) -> [i64; 3] {
    r.map(|x| ((x.rem_euclid(1.0) * 1e8).round() as i64).rem_euclid(100_000_000))
}

/// A set of points modulo the cube, equal within 1e-8.
#[derive(Default)]
pub(super) struct PointSet {
    cells: HashMap<[i64; 3], usize>,
}

impl PointSet {
    /// The index of a point within 1e-8 of r (mod 1), if any.
    pub(super) fn find(&self, r: [f64; 3]) -> Option<usize> {
        let k = key(r);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let n = [k[0] + dx, k[1] + dy, k[2] + dz].map(|x| x.rem_euclid(100_000_000));
                    if let Some(&i) = self.cells.get(&n) {
                        return Some(i);
                    }
                }
            }
        }
        None
    }

    /// (index, false) if a point within 1e-8 of r (mod 1) is there, else (next, true) with r
    /// inserted as `next`.
    pub(super) fn find_or_insert(&mut self, r: [f64; 3], next: usize) -> (usize, bool) {
        if let Some(i) = self.find(r) {
            return (i, false);
        }
        let k = key(r);
        self.cells.insert(k, next);
        (next, true)
    }
}

/// Every class of triangles modulo the cube's translations: (isometry, parity) per class.
pub fn triangle_classes(map: &SurfaceMap) -> Vec<(Isometry, bool)> {
    // A point inside T, off every symmetry element, marks the triangle.
    let mark = Complex::new(0.3, 0.06);
    let mut seen = PointSet::default();
    let start = (Isometry::IDENTITY, false);
    seen.find_or_insert(map.image(&start.0, start.1, mark).position, 0);
    let mut out = vec![start];
    let mut i = 0;
    while i < out.len() {
        let (s, odd) = out[i];
        for side in SIDES {
            let (t, o) = map.extend(s, odd, &[side]);
            let t = t.reduced();
            let (_, new) = seen.find_or_insert(map.image(&t, o, mark).position, out.len());
            if new {
                out.push((t, o));
            }
        }
        i += 1;
    }
    out
}

impl Wythoff {
    /// The tiling mapped onto the surface of `map`, one cube's worth, with `samples` points per
    /// edge (at least 2: the ends).
    pub fn map(&self, map: &SurfaceMap, samples: usize) -> MappedTiling {
        if self.dual {
            return self.map_dual(map, samples);
        }
        let samples = samples.max(2);
        let p = self.generator(map.triangle());
        let corners = corners(map.triangle());
        let classes = triangle_classes(map);
        let (mut vset, mut eset, mut tset) = (PointSet::default(), PointSet::default(), PointSet::default());
        let mut out = MappedTiling {
            vertices: Vec::new(),
            edges: Vec::new(),
            tiles: Vec::new(),
            triangles: classes.len(),
        };
        for (s, odd) in &classes {
            let v = map.image(s, *odd, p);
            if vset.find_or_insert(v.position, out.vertices.len()).1 {
                out.vertices.push(SurfacePoint {
                    position: v.position.map(|x| x.rem_euclid(1.0)),
                    normal: v.normal,
                });
            }
            for (m, &side) in MIRRORS.iter().enumerate() {
                if !self.active[m] {
                    continue;
                }
                let q = map.triangle().reflect(side, p);
                let mid = map.image(s, *odd, geodesic(p, q, 0.5)).position;
                if !eset.find_or_insert(mid, out.edges.len()).1 {
                    continue;
                }
                let shift = mid.map(|x| x.rem_euclid(1.0) - x);
                let points = (0..samples)
                    .map(|i| {
                        let z = geodesic(p, q, i as f64 / (samples - 1) as f64);
                        let r = map.image_of(s, *odd, z);
                        SurfacePoint {
                            position: [0, 1, 2].map(|k| r.position[k] + shift[k]),
                            normal: r.normal,
                        }
                    })
                    .collect();
                out.edges.push(Edge {
                    points,
                    crossing: mid.map(|x| x.rem_euclid(1.0)),
                });
            }
            for &(c, order, through) in &corners {
                let Some(sides) = self.tile_sides(order, through) else {
                    continue;
                };
                let centre = map.image(s, *odd, c).position;
                if tset.find_or_insert(centre, out.tiles.len()).1 {
                    out.tiles.push(Tile {
                        centre: centre.map(|x| x.rem_euclid(1.0)),
                        sides,
                    });
                }
            }
        }
        out
    }
}

impl Wythoff {
    /// The sides of the tile at a corner of T of rotation order `order` on the mirrors
    /// `through`: 2k if both mirrors are active, k if one is (and k > 2), else no tile.
    fn tile_sides(&self, order: usize, through: [usize; 2]) -> Option<usize> {
        match through.iter().filter(|&&m| self.active[m]).count() {
            2 => Some(2 * order),
            1 if order > 2 => Some(order),
            _ => None,
        }
    }

    /// The dual: its vertices are the primal's tile centres (the corners of T that carry a
    /// tile), its tiles are centred on the primal's vertices with as many sides as edges meet
    /// there, and each active mirror carries an edge along the side of T between its two
    /// corners, continued through a corner without a tile (C, where the primal's "tile" is a
    /// digon) to the image of the first corner under the half-turn there.
    fn map_dual(&self, map: &SurfaceMap, samples: usize) -> MappedTiling {
        let samples = samples.max(2);
        let primal = Wythoff { dual: false, ..*self }.map(map, 3);
        let t = map.triangle();
        let p = self.generator(t);
        let corners = corners(t);
        let classes = triangle_classes(map);
        let (mut vset, mut eset) = (PointSet::default(), PointSet::default());
        let mut out = MappedTiling {
            vertices: Vec::new(),
            edges: Vec::new(),
            tiles: primal
                .vertices
                .iter()
                .zip(primal.coordination())
                .map(|(v, sides)| Tile {
                    centre: v.position,
                    sides,
                })
                .collect(),
            triangles: classes.len(),
        };
        for (s, odd) in &classes {
            for &(c, order, through) in &corners {
                if self.tile_sides(order, through).is_some() {
                    let v = map.image(s, *odd, c);
                    if vset.find_or_insert(v.position, out.vertices.len()).1 {
                        out.vertices.push(SurfacePoint {
                            position: v.position.map(|x| x.rem_euclid(1.0)),
                            normal: v.normal,
                        });
                    }
                }
            }
            for (m, &side) in MIRRORS.iter().enumerate() {
                if !self.active[m] {
                    continue;
                }
                let on: Vec<&(Complex, usize, [usize; 2])> = corners.iter().filter(|c| c.2.contains(&m)).collect();
                let has = |c: &(Complex, usize, [usize; 2])| self.tile_sides(c.1, c.2).is_some();
                // Through a corner without a tile the edge goes on to the first corner's image
                // in the other mirror there (perpendicular to this one: a half-turn).
                let past = |from: Complex, at: &(Complex, usize, [usize; 2])| {
                    let other = if at.2[0] == m { at.2[1] } else { at.2[0] };
                    t.reflect(MIRRORS[other], from)
                };
                let (a, b) = match (has(on[0]), has(on[1])) {
                    (true, true) => (on[0].0, on[1].0),
                    (true, false) => (on[0].0, past(on[0].0, on[1])),
                    (false, true) => (past(on[1].0, on[0]), on[1].0),
                    (false, false) => continue,
                };
                let cross = geodesic(p, t.reflect(side, p), 0.5);
                let mid = map.image(s, *odd, cross).position;
                if !eset.find_or_insert(mid, out.edges.len()).1 {
                    continue;
                }
                let shift = mid.map(|x| x.rem_euclid(1.0) - x);
                let points = (0..samples)
                    .map(|i| {
                        let r = map.image_of(s, *odd, geodesic(a, b, i as f64 / (samples - 1) as f64));
                        SurfacePoint {
                            position: [0, 1, 2].map(|k| r.position[k] + shift[k]),
                            normal: r.normal,
                        }
                    })
                    .collect();
                out.edges.push(Edge {
                    points,
                    crossing: mid.map(|x| x.rem_euclid(1.0)),
                });
            }
        }
        out
    }
}

/// The corners of T: (position, rotation order, the two mirrors through it).
pub fn corners(t: &Triangle) -> [(Complex, usize, [usize; 2]); 3] {
    [(Complex::default(), 4, [1, 2]), (t.b, 6, [0, 2]), (t.c, 2, [0, 1])]
}

impl MappedTiling {
    /// The sites in [0, 1)³: vertices, tile centres or edge midpoints (where each edge crosses
    /// its mirror).
    pub fn sites(&self, at: Sites) -> Vec<[f64; 3]> {
        match at {
            Sites::Vertices => self.vertices.iter().map(|v| v.position).collect(),
            Sites::Tiles => self.tiles.iter().map(|t| t.centre).collect(),
            Sites::Edges => self.edges.iter().map(|e| e.crossing).collect(),
        }
    }

    /// The vertices as a crystal of one species in a cube of edge `edge` Å.
    pub fn vertex_crystal(&self, species: &str, edge: f64) -> Crystal {
        let mut c = Crystal::orthorhombic([edge; 3]);
        for v in &self.vertices {
            c.push(species, v.position);
        }
        c.sort();
        c
    }

    /// The space group of the vertices (positions equal within 1e-6 of the cube edge), by moyo.
    pub fn vertex_space_group(&self) -> Option<SpaceGroup> {
        space_group(&self.vertex_crystal("Si", 1.0), 1e-6)
    }

    /// The number of edges at each vertex (in the order of `vertices`), from the edges' ends.
    pub fn coordination(&self) -> Vec<usize> {
        let mut set = PointSet::default();
        for (i, v) in self.vertices.iter().enumerate() {
            set.find_or_insert(v.position, i);
        }
        let mut count = vec![0; self.vertices.len()];
        for e in &self.edges {
            for end in [e.points[0], e.points[e.points.len() - 1]] {
                if let Some(i) = set.find(end.position) {
                    count[i] += 1;
                }
            }
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exact::weierstrass::Tpms;
    use crate::tiling::map::tests::{nodal_ops, off_surface};

    const ALL: [Tpms; 3] = [Tpms::P, Tpms::D, Tpms::G];

    /// Per genus-3 unit: (vertices, edges, tiles, coordination), from Gauss–Bonnet and the
    /// stabilisers of the generator point.
    const PER_UNIT: [(&str, [usize; 4]); 7] = [
        ("{6,4}", [12, 24, 8, 4]),
        ("{4,6}", [8, 24, 12, 6]),
        ("r{6,4}", [24, 48, 20, 4]),
        ("t{6,4}", [48, 72, 20, 3]),
        ("t{4,6}", [48, 72, 20, 3]),
        ("rr{6,4}", [48, 96, 44, 4]),
        ("tr{6,4}", [96, 144, 44, 3]),
    ];

    #[test]
    fn counts_per_unit_agree_on_the_three_surfaces() {
        for s in ALL {
            let m = SurfaceMap::new(s);
            let units = m.oracle().lattice_kind().points_per_cube();
            for (name, [v, e, f, k]) in PER_UNIT {
                let t = Wythoff::by_name(name).unwrap().map(&m, 3);
                assert_eq!(t.triangles, 96 * units, "{s:?} {name}");
                let got = [t.vertices.len(), t.edges.len(), t.tiles.len()];
                assert_eq!(got, [v * units, e * units, f * units], "{s:?} {name}");
                assert!(t.coordination().iter().all(|&c| c == k), "{s:?} {name}");
                // V − E + F = χ = −4 per unit.
                assert_eq!(v as i64 - e as i64 + f as i64, -4);
            }
        }
    }

    #[test]
    fn the_duals_swap_vertices_and_tiles() {
        for s in ALL {
            let m = SurfaceMap::new(s);
            let units = m.oracle().lattice_kind().points_per_cube();
            for (name, active, dual, _) in TILINGS {
                if !dual {
                    continue;
                }
                let d = Wythoff { active, dual }.map(&m, 3);
                let p = Wythoff { active, dual: false }.map(&m, 3);
                assert_eq!(d.triangles, 96 * units);
                let got = [d.vertices.len(), d.edges.len(), d.tiles.len()];
                assert_eq!(got, [p.tiles.len(), p.edges.len(), p.vertices.len()], "{s:?} {name}");
                // A dual vertex meets as many edges as its primal tile has sides.
                let mut degrees = d.coordination();
                let mut sides: Vec<usize> = p.tiles.iter().map(|t| t.sides).collect();
                degrees.sort_unstable();
                sides.sort_unstable();
                assert_eq!(degrees, sides, "{s:?} {name}");
            }
        }
    }

    #[test]
    fn the_regular_tilings_on_p_are_sodalite_and_the_flat_points() {
        let m = SurfaceMap::new(Tpms::P);
        let has = |pts: &[SurfacePoint], r: [f64; 3]| {
            pts.iter().any(|p| {
                (0..3).all(|k| {
                    let d = (p.position[k] - r[k]).rem_euclid(1.0);
                    d.min(1.0 - d) < 1e-12
                })
            })
        };
        // {6,4}: the sodalite sites, the twelve permutations of (½, 0, ¼) and (½, 0, ¾).
        let sod = Wythoff::by_name("{6,4}").unwrap().map(&m, 2);
        let perms = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        for q in [0.25, 0.75] {
            for p in perms {
                let base = [0.5, 0.0, q];
                assert!(has(&sod.vertices, [base[p[0]], base[p[1]], base[p[2]]]));
            }
        }
        // {4,6}: the eight flat points (¼ or ¾)³, where τ⁸ − 14τ⁴ + 1 vanishes.
        let flat = Wythoff::by_name("{4,6}").unwrap().map(&m, 2);
        for c in 0..8 {
            let r = [c & 1, c >> 1 & 1, c >> 2].map(|b| 0.25 + 0.5 * b as f64);
            assert!(has(&flat.vertices, r), "{r:?}");
        }
    }

    #[test]
    fn vertices_and_edge_points_lie_on_the_exact_surface() {
        for s in ALL {
            let m = SurfaceMap::new(s);
            let ops = nodal_ops(s);
            for name in ["{6,4}", "{4,6}", "tr{6,4}", "V4.8.12"] {
                // Three points an edge, its ends and its middle, keep the test near a second.
                let t = Wythoff::by_name(name).unwrap().map(&m, 3);
                let edges = t.edges.iter().flat_map(|e| e.points.iter());
                let worst = t
                    .vertices
                    .iter()
                    .chain(edges)
                    .map(|&v| off_surface(&m, &ops, v))
                    .fold(0.0, f64::max);
                assert!(worst < 1e-12, "{s:?} {name}: {worst:e}");
            }
        }
    }

    /// The same points lie on the `-exact` presets to the presets' own accuracy, through the
    /// evaluation `cand-gpu eval --at` runs (φ and ∇φ at points, f64): within 1e-7 cell edges.
    #[test]
    fn vertices_and_edge_points_lie_on_the_exact_presets() {
        for (s, preset) in [(Tpms::P, "P-exact"), (Tpms::D, "D-exact"), (Tpms::G, "G-exact")] {
            let m = SurfaceMap::new(s);
            let surfaces = [crate::model::presets::find(preset).unwrap().0.surface(1)];
            for name in ["{6,4}", "{4,6}"] {
                let t = Wythoff::by_name(name).unwrap().map(&m, 5);
                let points: Vec<[f64; 3]> = t
                    .vertices
                    .iter()
                    .chain(t.edges.iter().flat_map(|e| e.points.iter()))
                    .map(|p| p.position)
                    .collect();
                let v =
                    crate::cpu::points::eval_points(&crate::model::Expr::Surface(0), &surfaces, &points, true).unwrap();
                let worst = v
                    .chunks(4)
                    .map(|p| p[0].abs() / (p[1] * p[1] + p[2] * p[2] + p[3] * p[3]).sqrt())
                    .fold(0.0, f64::max);
                assert!(worst <= 1e-7, "{preset} {name}: {worst:e}");
            }
        }
    }

    #[test]
    fn space_groups_of_the_vertices() {
        // Sodalite (Im-3m) and the flat points of P, a primitive cubic net of half the cube
        // (Pm-3m).
        let p = SurfaceMap::new(Tpms::P);
        let g = |m: &SurfaceMap, name: &str| {
            Wythoff::by_name(name)
                .unwrap()
                .map(m, 2)
                .vertex_space_group()
                .unwrap()
                .number
        };
        assert_eq!(g(&p, "{6,4}"), 229);
        assert_eq!(g(&p, "{4,6}"), 221);
        // On D and G, as measured (the vertex sets can be more symmetric than the surface):
        // Im-3m and Fm-3m on D, Ia-3d and Im-3m on G.
        let d = SurfaceMap::new(Tpms::D);
        let gy = SurfaceMap::new(Tpms::G);
        assert_eq!([g(&d, "{6,4}"), g(&d, "{4,6}")], [229, 225]);
        assert_eq!([g(&gy, "{6,4}"), g(&gy, "{4,6}")], [230, 229]);
    }

    #[test]
    fn sites_are_vertices_tile_centres_or_edge_midpoints() {
        let m = SurfaceMap::new(Tpms::P);
        let t = Wythoff::by_name("{6,4}").unwrap().map(&m, 3);
        assert_eq!(t.sites(Sites::Vertices).len(), 12);
        // The tiles of {6,4} are centred on the flat points, its edges on the ⟨110⟩ points:
        // the vertices of {4,6} and, as sites, the same 24 midpoints.
        let flat = Wythoff::by_name("{4,6}").unwrap().map(&m, 3);
        let close = |a: &[[f64; 3]], b: &[[f64; 3]]| {
            a.len() == b.len()
                && a.iter().all(|p| {
                    b.iter().any(|q| {
                        (0..3).all(|k| {
                            let d = (p[k] - q[k]).rem_euclid(1.0);
                            d.min(1.0 - d) < 1e-12
                        })
                    })
                })
        };
        assert!(close(&t.sites(Sites::Tiles), &flat.sites(Sites::Vertices)));
        assert!(close(&t.sites(Sites::Edges), &flat.sites(Sites::Edges)));
        assert_eq!(Sites::by_name("edges"), Some(Sites::Edges));
        assert_eq!(Sites::by_name("faces"), None);
    }

    #[test]
    fn a_model_file_places_atoms_on_a_tiling() {
        let toml = |tiling: &str, at: &str| {
            format!(
                "[surfaces]\nP = {{ preset = \"P\" }}\n[model]\nphi = \"P\"\ncell = [8.9, 8.9, 8.9]\n\
                 [atoms]\nmethod = \"tiling\"\nsurface = \"P\"\ntiling = \"{tiling}\"\nat = \"{at}\"\nspecies = \"Si\"\n"
            )
        };
        let model = crate::Model::from_toml(&toml("{6,4}", "vertices"), "inline").unwrap();
        let (crystal, _) = crate::atoms::build::crystal(&model, 8).unwrap();
        assert_eq!(crystal.sites.len(), 12);
        assert_eq!(space_group(&crystal, 1e-4).unwrap().number, 229);
        for (tiling, at, want) in [("{7,3}", "vertices", "{6,4}, {4,6}"), ("{6,4}", "faces", "\"tiles\"")] {
            let e = crate::Model::from_toml(&toml(tiling, at), "inline")
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e}");
        }
    }

    #[test]
    fn names_parse_and_unknown_names_do_not() {
        assert!(Wythoff::by_name(" { 6 , 4 } ").is_some());
        assert!(Wythoff::by_name("{7,3}").is_none());
        assert!(Wythoff::names().contains("tr{6,4}"));
        for (name, _, _, _) in TILINGS {
            assert_eq!(Wythoff::by_name(name).unwrap().name(), name);
        }
    }

    #[test]
    fn geodesics_run_between_their_ends() {
        let (p, q) = (Complex::new(0.1, 0.2), Complex::new(-0.3, 0.5));
        assert!((geodesic(p, q, 0.0) - p).abs() < 1e-15 && (geodesic(p, q, 1.0) - q).abs() < 1e-15);
    }
}
