//! What to draw: a lattice (a crystal repeated over cells, with optional bonds), surface
//! meshes, and the [`Style`] they are drawn in.

use super::error::RenderError;
use glam::DVec3;

use super::geom::{frac_to_cart, normalize, reciprocal, v};

type V3 = [f64; 3];
use super::style::{Color, Style};
use super::view::{Camera, Projection, View};
use crate::atoms::bonds::Bond;
use crate::atoms::Crystal;

/// An indexed triangle mesh with vertex normals, in scene units (Å for atoms).
///
/// Normals point to the surface's + side (where the field increases); the renderer colours
/// that side [`Style::plus_side`] and the other [`Style::minus_side`]. The mesh module's
/// `Mesh` converts directly: same positions and normals, `indices` = its triangles
/// flattened.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<[f32; 3]>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
}

impl SurfaceMesh {
    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }

    /// Checks that the arrays fit together.
    ///
    /// # Errors
    /// What is wrong, for [`RenderError::Mesh`].
    pub fn check(&self) -> Result<(), String> {
        if self.normals.len() != self.positions.len() {
            return Err(format!(
                "it has {} positions but {} normals (give one normal per vertex)",
                self.positions.len(),
                self.normals.len()
            ));
        }
        if self.indices.len() % 3 != 0 {
            return Err(format!(
                "its {} indices are not a whole number of triangles",
                self.indices.len()
            ));
        }
        if let Some((n, &i)) = self
            .indices
            .iter()
            .enumerate()
            .find(|(_, &i)| i as usize >= self.positions.len())
        {
            return Err(format!(
                "index {n} is {i}, but there are only {} vertices",
                self.positions.len()
            ));
        }
        if let Some(n) = self.positions.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
            return Err(format!("vertex {n} is not finite"));
        }
        Ok(())
    }

    /// The axis-aligned bounds (min, max) of the vertices, `None` when empty.
    pub fn bounds(&self) -> Option<(V3, V3)> {
        let mut it = self.positions.iter().map(|p| p.map(f64::from));
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| {
            ([0, 1, 2].map(|a| lo[a].min(p[a])), [0, 1, 2].map(|a| hi[a].max(p[a])))
        }))
    }

    /// A UV sphere of `radius` about `centre` with `segments` around (and half as many rings),
    /// normals outward: for tests, examples and markers.
    pub fn sphere(centre: V3, radius: f64, segments: u32) -> SurfaceMesh {
        let segments = segments.max(3);
        let rings = (segments / 2).max(2);
        let mut m = SurfaceMesh::default();
        for r in 0..=rings {
            let theta = std::f64::consts::PI * r as f64 / rings as f64;
            for s in 0..=segments {
                let phi = 2.0 * std::f64::consts::PI * s as f64 / segments as f64;
                let n = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()];
                m.normals.push(n.map(|x| x as f32));
                m.positions.push((v(centre) + v(n) * radius).as_vec3().to_array());
            }
        }
        let row = segments + 1;
        for r in 0..rings {
            for s in 0..segments {
                let (a, b) = (r * row + s, (r + 1) * row + s);
                if r > 0 {
                    m.indices.extend([a, b, a + 1]);
                }
                if r + 1 < rings {
                    m.indices.extend([a + 1, b, b + 1]);
                }
            }
        }
        m
    }
}

/// A crystal repeated over `reps` cells, drawn as spheres, with optional bonds.
#[derive(Clone, Debug, PartialEq)]
pub struct Lattice {
    /// The unit cell and its basis.
    pub crystal: Crystal,
    /// Cells along a, b, c.
    pub reps: [u32; 3],
    /// Bonds of the basis (site i to site j in the cell shifted by `shift`), repeated in every
    /// cell; a bond whose far end lies outside the supercell is left out. Lengths are not used.
    pub bonds: Vec<Bond>,
    /// Where the corner of cell (0, 0, 0) lies.
    pub origin: V3,
    /// Cells `[lo, hi)` cut away: their atoms are left out, and the bonds to them.
    pub cut: Option<CellBox>,
    /// A surface traced from its field through some of the lattice's cells (no mesh).
    pub surface: Option<TracedSurface>,
}

/// A box of a lattice's cells, `lo` to `hi` (exclusive) along a, b, c.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellBox {
    /// The first cell.
    pub lo: [u32; 3],
    /// One past the last cell.
    pub hi: [u32; 3],
}

impl CellBox {
    /// Whether cell `q` lies in the box.
    pub fn contains(&self, q: [i64; 3]) -> bool {
        (0..3).all(|a| q[a] >= self.lo[a] as i64 && q[a] < self.hi[a] as i64)
    }
}

/// A periodic surface φ(r) = level (Eq. 3) drawn by tracing its field along each pixel's ray
/// through the lattice walk, with no mesh: the cells of `cells` show it, two-sided in
/// [`Style::plus_side`] and [`Style::minus_side`] as meshes are.
///
/// `surface` is in the lattice's cell: r is fractional along its cell vectors, and it must be
/// periodic in that cell (every h/λ whole), so that every cell holds the same piece of it.
/// Rays step by |φ|/L, with L a bound on |∇φ| from the periodic vector (the largest |Σ ±A k|
/// over the signs of its terms), so no crossing is stepped over.
#[derive(Clone, Debug, PartialEq)]
pub struct TracedSurface {
    /// The field, in the lattice's fractional coordinates; its level is the surface's.
    pub surface: crate::model::surface::PeriodicSurface,
    /// The cells it is drawn in.
    pub cells: CellBox,
}

/// The most cosine terms a traced surface may have.
pub const MAX_TRACED_TERMS: usize = 64;

impl TracedSurface {
    /// Checks that the surface fits the walk: finite, at most [`MAX_TRACED_TERMS`] terms,
    /// periodic in the lattice's cell, and its cells inside the lattice.
    ///
    /// # Errors
    /// What is wrong, for [`RenderError::Lattice`].
    pub fn check(&self, reps: [u32; 3]) -> Result<(), String> {
        let terms = &self.surface.terms;
        if terms.len() > MAX_TRACED_TERMS {
            return Err(format!(
                "its surface has {} terms; a traced surface has at most {MAX_TRACED_TERMS}",
                terms.len()
            ));
        }
        for (n, t) in terms.iter().enumerate() {
            let whole = t.h.iter().all(|h| {
                let x = h / t.lambda;
                x.is_finite() && (x - x.round()).abs() < 1e-9
            });
            if !(t.a.is_finite() && t.p.is_finite() && whole) {
                return Err(format!(
                    "term {n} of its surface is not a finite wave periodic in the lattice's cell (h/λ must be whole)"
                ));
            }
        }
        if !self.surface.level.is_finite() {
            return Err("its surface's level is not finite".to_string());
        }
        let c = self.cells;
        if (0..3).any(|a| c.lo[a] > c.hi[a] || c.hi[a] > reps[a]) {
            return Err(format!(
                "its surface's cells {:?}..{:?} do not lie in the lattice's {reps:?} cells",
                c.lo, c.hi
            ));
        }
        Ok(())
    }
}

impl Lattice {
    /// `crystal` repeated `reps` times, without bonds, from the origin.
    pub fn new(crystal: Crystal, reps: [u32; 3]) -> Self {
        Lattice {
            crystal,
            reps,
            bonds: Vec::new(),
            origin: [0.0; 3],
            cut: None,
            surface: None,
        }
    }

    /// Whether the atoms of cell `q` are drawn: inside the lattice and not cut away.
    pub fn holds(&self, q: [i64; 3]) -> bool {
        (0..3).all(|a| q[a] >= 0 && q[a] < self.reps[a] as i64) && !self.cut.is_some_and(|c| c.contains(q))
    }

    /// Number of atoms.
    pub fn atoms(&self) -> u64 {
        self.crystal.sites.len() as u64 * self.cells()
    }

    /// Number of cells.
    pub fn cells(&self) -> u64 {
        self.reps.iter().map(|&r| r as u64).product()
    }

    /// The supercell's edge vectors.
    pub fn extent(&self) -> [V3; 3] {
        [0, 1, 2].map(|i| (v(self.crystal.cell[i]) * self.reps[i] as f64).to_array())
    }

    /// The eight corners of the supercell.
    pub fn corners(&self) -> Vec<V3> {
        let e = self.extent();
        (0..8)
            .map(|i| {
                (v(self.origin) + frac_to_cart(&e, [(i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2) as f64])).to_array()
            })
            .collect()
    }
}

/// A box to clip a mesh to: a corner and three edge vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipBox {
    /// The corner the edges start from.
    pub origin: V3,
    /// The edges (a parallelepiped, so a cell of any lattice).
    pub edges: [V3; 3],
}

impl ClipBox {
    /// The fractional coordinates of `p` in the box ([0, 1]³ inside), `None` when the edges
    /// are degenerate.
    pub fn fractional(&self, p: V3) -> Option<V3> {
        let rows = reciprocal(&self.edges)?;
        let d = v(p) - v(self.origin);
        Some(rows.map(|g| g.dot(d)))
    }
}

/// A mesh placed in the scene: repeated over `repeat` cells of `cell` from `origin`, and
/// optionally clipped to a box, so a few copies of one cell's periodic surface give any
/// window of it.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshItem {
    /// The mesh of one cell (or any mesh, with `repeat` = [1, 1, 1]).
    pub mesh: SurfaceMesh,
    /// The lattice vectors the repeats step along and the clip box is spanned by.
    pub cell: [V3; 3],
    /// Where the first repeat's cell starts (the mesh is translated by it).
    pub origin: V3,
    /// Copies along a, b, c.
    pub repeat: [u32; 3],
    /// Discard what lies outside this box (marching cubes can overhang a cell by rounding;
    /// repeated copies, by design).
    pub clip: Option<ClipBox>,
    /// 1 for opaque; less blends the mesh over what lies behind (triangles sorted back to
    /// front per view; repeats drawn far to near).
    pub opacity: f32,
}

impl MeshItem {
    /// `mesh` once, unclipped, opaque.
    pub fn new(mesh: SurfaceMesh) -> Self {
        MeshItem {
            mesh,
            cell: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            origin: [0.0; 3],
            repeat: [1, 1, 1],
            clip: None,
            opacity: 1.0,
        }
    }

    /// The mesh of one cell of `cell`, placed at `origin` and clipped to that cell.
    pub fn cell_mesh(mesh: SurfaceMesh, cell: [V3; 3], origin: V3) -> Self {
        MeshItem {
            cell,
            origin,
            clip: Some(ClipBox { origin, edges: cell }),
            ..MeshItem::new(mesh)
        }
    }

    /// Copies drawn.
    pub fn copies(&self) -> u64 {
        self.repeat.iter().map(|&r| r as u64).product()
    }

    /// Points whose hull holds everything drawn: the clip box's corners when clipped, else
    /// every vertex of every copy (so a surface is framed by its own extent), or for very
    /// large meshes the corners of their bounds.
    pub fn hull(&self) -> Vec<V3> {
        let Some((lo, hi)) = self.mesh.bounds() else {
            return Vec::new();
        };
        let box_corners = |o: V3, e: &[V3; 3]| -> Vec<V3> {
            (0..8)
                .map(|i| (v(o) + frac_to_cart(e, [0, 1, 2].map(|a| (i >> a & 1) as f64))).to_array())
                .collect()
        };
        if let Some(c) = &self.clip {
            return box_corners(c.origin, &c.edges);
        }
        let shifts: Vec<DVec3> = (0..self.repeat[0])
            .flat_map(|i| (0..self.repeat[1]).flat_map(move |j| (0..self.repeat[2]).map(move |k| [i, j, k])))
            .map(|c| v(self.origin) + frac_to_cart(&self.cell, c.map(f64::from)))
            .collect();
        if self.mesh.positions.len() as u64 * shifts.len() as u64 <= HULL_VERTICES {
            return shifts
                .iter()
                .flat_map(|s| {
                    self.mesh
                        .positions
                        .iter()
                        .map(move |p| (v(p.map(f64::from)) + *s).to_array())
                })
                .collect();
        }
        let r = self.repeat.map(|n| n.saturating_sub(1) as f64);
        let mut out = Vec::with_capacity(64);
        for i in 0..8 {
            let corner = [0, 1, 2].map(|a| if i >> a & 1 == 0 { lo[a] } else { hi[a] });
            for j in 0..8 {
                let shift = frac_to_cart(&self.cell, [0, 1, 2].map(|a| if j >> a & 1 == 0 { 0.0 } else { r[a] }));
                out.push((v(corner) + shift + v(self.origin)).to_array());
            }
        }
        out
    }
}

/// Polylines drawn as tubes, such as the edges of a tiling on a surface: every point within
/// `radius` of a polyline, that is a cylinder along each segment and a ball at each point, in
/// one colour, lit like the atoms. Consecutive equal points count once.
#[derive(Clone, Debug, PartialEq)]
pub struct Polylines {
    /// The polylines, each a list of points in scene units.
    pub lines: Vec<Vec<V3>>,
    /// The tube's radius.
    pub radius: f64,
    /// Its colour.
    pub color: Color,
}

impl Polylines {
    /// The colour of lines unless one is given: a deep blue, apart from the surfaces' red and
    /// yellow sides.
    pub const DEFAULT_COLOR: Color = Color([0.12, 0.25, 0.80]);

    /// `lines` drawn at `radius` in [`Polylines::DEFAULT_COLOR`].
    pub fn new(lines: Vec<Vec<V3>>, radius: f64) -> Self {
        Polylines {
            lines,
            radius,
            color: Self::DEFAULT_COLOR,
        }
    }

    /// The balls: every point of every polyline, consecutive equal points once.
    pub fn balls(&self) -> impl Iterator<Item = V3> + '_ {
        self.lines.iter().flat_map(|l| {
            l.iter()
                .enumerate()
                .filter(move |&(i, p)| i == 0 || l[i - 1] != *p)
                .map(|(_, p)| *p)
        })
    }

    /// The cylinders: every segment between two different consecutive points.
    pub fn segments(&self) -> impl Iterator<Item = (V3, V3)> + '_ {
        self.lines
            .iter()
            .flat_map(|l| l.windows(2).filter(|w| w[0] != w[1]).map(|w| (w[0], w[1])))
    }

    /// Points over all polylines.
    pub fn points(&self) -> usize {
        self.lines.iter().map(Vec::len).sum()
    }

    /// About how far the segments stray from the smooth curves through the points (their
    /// sagitta): a quarter of the largest distance of a point from the chord between its two
    /// neighbours, which is four times a segment's sagitta for evenly spaced points on a
    /// circle. A tube thicker than this shows on both sides of a surface the points lie on.
    pub fn sagitta(&self) -> f64 {
        let mut worst = 0.0f64;
        for l in &self.lines {
            for w in l.windows(3) {
                let (a, p, b) = (v(w[0]), v(w[1]), v(w[2]));
                let ab = b - a;
                let len2 = ab.length_squared();
                let t = if len2 > 0.0 {
                    ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                worst = worst.max((p - (a + ab * t)).length());
            }
        }
        worst / 4.0
    }

    /// The axis-aligned bounds (min, max) of the points, `None` without any.
    pub fn bounds(&self) -> Option<(V3, V3)> {
        bounds(self.lines.iter().flatten().copied())
    }

    /// Checks that the tubes can be drawn.
    ///
    /// # Errors
    /// What is wrong, for [`RenderError::Lines`].
    pub fn check(&self) -> Result<(), String> {
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!("the radius must be a positive length, not {}", self.radius));
        }
        for (n, l) in self.lines.iter().enumerate() {
            if let Some(i) = l.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
                return Err(format!("point {i} of polyline {n} is not finite"));
            }
        }
        Ok(())
    }

    /// The same polylines cut to the box `clip` (its faces widened by `slack` of its edges, so
    /// that lines lying in a face stay): the parts of each segment inside, runs of them joined
    /// into polylines again. Points on the faces are kept, parts of no length dropped.
    pub fn clipped(&self, clip: &ClipBox, slack: f64) -> Polylines {
        let (lo, hi) = (-slack, 1.0 + slack);
        let frac = |p: V3| clip.fractional(p);
        let mut out = Vec::new();
        for l in &self.lines {
            let mut run: Vec<V3> = Vec::new();
            for w in l.windows(2) {
                let (Some(a), Some(b)) = (frac(w[0]), frac(w[1])) else {
                    return Polylines {
                        lines: Vec::new(),
                        ..self.clone()
                    };
                };
                // Liang–Barsky: the parameters t0 ≤ t1 of the segment inside the box.
                let (mut t0, mut t1) = (0.0f64, 1.0f64);
                for k in 0..3 {
                    let d = b[k] - a[k];
                    if d == 0.0 {
                        if a[k] < lo || a[k] > hi {
                            t1 = -1.0;
                        }
                        continue;
                    }
                    let (ta, tb) = ((lo - a[k]) / d, (hi - a[k]) / d);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
                if t1 < t0 {
                    if run.len() > 1 {
                        out.push(std::mem::take(&mut run));
                    }
                    run.clear();
                    continue;
                }
                let at = |t: f64| [0, 1, 2].map(|k| w[0][k] + t * (w[1][k] - w[0][k]));
                let (p, q) = (
                    if t0 == 0.0 { w[0] } else { at(t0) },
                    if t1 == 1.0 { w[1] } else { at(t1) },
                );
                if run.last() != Some(&p) {
                    if run.len() > 1 {
                        out.push(std::mem::take(&mut run));
                    }
                    run = vec![p];
                }
                if q != p {
                    run.push(q);
                }
                if t1 < 1.0 {
                    if run.len() > 1 {
                        out.push(std::mem::take(&mut run));
                    }
                    run.clear();
                }
            }
            if run.len() > 1 {
                out.push(run);
            }
        }
        Polylines {
            lines: out,
            ..self.clone()
        }
    }
}

/// Framing uses at most this many mesh vertices (over all copies); more use the bounds.
pub const HULL_VERTICES: u64 = 1 << 20;

/// Everything drawn in one picture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Atoms (and bonds).
    pub lattice: Option<Lattice>,
    /// Surfaces.
    pub meshes: Vec<MeshItem>,
    /// Polylines drawn as tubes.
    pub lines: Vec<Polylines>,
    /// How it looks.
    pub style: Style,
}

impl Scene {
    /// The basis that crystallographic view directions refer to: the lattice's cell, or the
    /// first mesh's.
    pub fn cell(&self) -> [V3; 3] {
        match (&self.lattice, self.meshes.first()) {
            (Some(l), _) => l.crystal.cell,
            (None, Some(m)) => m.cell,
            (None, None) => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    /// The largest atom, bond or tube radius drawn (0 without any).
    pub fn max_radius(&self) -> f64 {
        let tubes = self
            .lines
            .iter()
            .filter(|l| l.points() > 0)
            .map(|l| l.radius)
            .fold(0.0, f64::max);
        tubes.max(self.lattice_radius())
    }

    fn lattice_radius(&self) -> f64 {
        self.lattice.as_ref().map_or(0.0, |l| {
            l.crystal
                .kinds
                .iter()
                .map(|k| self.style.radius(k))
                .fold(0.0, f64::max)
                .max(if l.bonds.is_empty() {
                    0.0
                } else {
                    self.style.bond_radius
                })
        })
    }

    /// Points whose hull, with spheres of [`max_radius`](Self::max_radius) about them, holds
    /// everything drawn.
    pub fn hull(&self) -> Vec<V3> {
        let mut out: Vec<V3> = self
            .lattice
            .iter()
            .filter(|l| l.atoms() > 0)
            .flat_map(|l| l.corners())
            .collect();
        for m in &self.meshes {
            out.extend(m.hull());
        }
        for l in &self.lines {
            if (l.points() as u64) <= HULL_VERTICES {
                out.extend(l.lines.iter().flatten());
            } else if let Some((lo, hi)) = l.bounds() {
                out.extend((0..8).map(|i| [0, 1, 2].map(|a| if i >> a & 1 == 0 { lo[a] } else { hi[a] })));
            }
        }
        out
    }

    /// The camera that looks along `view` (in the scene's cell basis, up = its c axis) and
    /// frames everything, for an image of `width` × `height`.
    ///
    /// # Errors
    /// [`RenderError::EmptyScene`] when there is nothing to frame, [`RenderError::Camera`]
    /// when the view direction has no length in this cell.
    pub fn camera(&self, view: &View, projection: Projection, width: u32, height: u32) -> Result<Camera, RenderError> {
        let cell = self.cell();
        let back = view
            .towards_camera(&cell)
            .ok_or_else(|| RenderError::Camera(format!("the view {view} has no length in this cell")))?;
        let forward = normalize(-v(back)).map_or([0.0, 0.0, -1.0], |u| u.to_array());
        let aspect = width.max(1) as f64 / height.max(1) as f64;
        Camera::frame(
            &self.hull(),
            self.max_radius(),
            forward,
            view.up(&cell),
            projection,
            aspect,
            FRAME_MARGIN,
        )
    }

    /// Checks meshes and lattice before anything goes to the device.
    ///
    /// # Errors
    /// [`RenderError::Mesh`] or [`RenderError::Lattice`] saying what is wrong.
    pub fn check(&self) -> Result<(), RenderError> {
        for (index, m) in self.meshes.iter().enumerate() {
            m.mesh.check().map_err(|why| RenderError::Mesh { index, why })?;
            if !(0.0..=1.0).contains(&m.opacity) {
                return Err(RenderError::Mesh {
                    index,
                    why: format!("its opacity {} is not in [0, 1]", m.opacity),
                });
            }
        }
        for (index, l) in self.lines.iter().enumerate() {
            l.check().map_err(|why| RenderError::Lines { index, why })?;
        }
        if let Some(l) = &self.lattice {
            if reciprocal(&l.crystal.cell).is_none() {
                return Err(RenderError::Lattice(
                    "its cell vectors are degenerate (zero volume)".to_string(),
                ));
            }
            let n = l.crystal.sites.len();
            if let Some(b) = l.bonds.iter().find(|b| b.i >= n || b.j >= n) {
                return Err(RenderError::Lattice(format!(
                    "a bond joins sites {} and {}, but the basis has {n} sites",
                    b.i, b.j
                )));
            }
            if l.crystal.sites.iter().any(|s| s.kind >= l.crystal.kinds.len()) {
                return Err(RenderError::Lattice(
                    "a site names a kind the crystal does not list".to_string(),
                ));
            }
            if let Some(t) = &l.surface {
                t.check(l.reps).map_err(RenderError::Lattice)?;
            }
        }
        Ok(())
    }
}

/// The axis-aligned bounds (min, max) of points, `None` for none.
fn bounds(mut points: impl Iterator<Item = V3>) -> Option<(V3, V3)> {
    let first = points.next()?;
    Some(points.fold((first, first), |(lo, hi), p| {
        ([0, 1, 2].map(|a| lo[a].min(p[a])), [0, 1, 2].map(|a| hi[a].max(p[a])))
    }))
}

/// Fraction of the image left free around the framed scene, on the tighter side.
pub const FRAME_MARGIN: f64 = 0.04;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sphere_mesh_is_well_formed() {
        let m = SurfaceMesh::sphere([1.0, 2.0, 3.0], 2.0, 16);
        m.check().unwrap();
        assert_eq!(m.triangles(), 16 * 2 * (8 - 1));
        let (lo, hi) = m.bounds().unwrap();
        assert!((lo[2] - 1.0).abs() < 1e-6 && (hi[2] - 5.0).abs() < 1e-6);
    }

    #[test]
    fn polylines_are_balls_and_segments_cut_to_a_box() {
        let l = Polylines::new(
            vec![
                vec![[-1.0, 0.5, 0.5], [0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [2.0, 0.5, 0.5]],
                vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
                vec![[3.0, 3.0, 3.0], [4.0, 3.0, 3.0]],
            ],
            0.1,
        );
        // The repeated point is one ball and no segment.
        assert_eq!(l.balls().count(), 7);
        assert_eq!(l.segments().count(), 4);
        let unit = ClipBox {
            origin: [0.0; 3],
            edges: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        };
        let c = l.clipped(&unit, 1e-9);
        // Across the box, cut at its faces; along an edge of the box, kept; outside, dropped.
        assert_eq!(c.lines.len(), 2);
        let want = [[-1e-9, 0.5, 0.5], [0.5, 0.5, 0.5], [1.0 + 1e-9, 0.5, 0.5]];
        assert_eq!(c.lines[0].len(), 3);
        for (p, q) in c.lines[0].iter().zip(want) {
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-15), "{:?}", c.lines[0]);
        }
        assert_eq!(c.lines[1], l.lines[1]);
        assert_eq!((c.radius, c.color), (l.radius, l.color));
        // A polyline that leaves the box and comes back is two.
        let out_and_back = Polylines::new(vec![vec![[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [0.5, 0.6, 0.5]]], 0.1);
        assert_eq!(out_and_back.clipped(&unit, 0.0).lines.len(), 2);
        assert!(l.check().is_ok());
        let mut bad = l.clone();
        bad.lines[1][1][2] = f64::NAN;
        assert!(bad.check().unwrap_err().contains("point 1 of polyline 1"));
        bad.radius = 0.0;
        assert!(bad.check().unwrap_err().contains("positive"));
    }

    #[test]
    fn the_sagitta_of_points_on_a_circle_is_that_of_its_chords() {
        // 16 points a turn on a circle of radius 2: each chord's sagitta is 2 (1 − cos(π/16)).
        let circle: Vec<[f64; 3]> = (0..=16)
            .map(|i| {
                let t = std::f64::consts::PI * i as f64 / 8.0;
                [2.0 * t.cos(), 2.0 * t.sin(), 0.0]
            })
            .collect();
        let l = Polylines::new(vec![circle], 0.1);
        let exact = 2.0 * (1.0 - (std::f64::consts::PI / 16.0).cos());
        assert!(
            (l.sagitta() / exact - 1.0).abs() < 0.02,
            "{} against {exact}",
            l.sagitta()
        );
        let scene = Scene {
            lines: vec![l],
            ..Scene::default()
        };
        assert_eq!(scene.max_radius(), 0.1);
        assert_eq!(scene.hull().len(), 17);
    }

    #[test]
    fn malformed_meshes_say_what_is_wrong() {
        let mut m = SurfaceMesh::sphere([0.0; 3], 1.0, 8);
        m.indices.push(10_000);
        assert!(m.check().unwrap_err().contains("whole number"));
        m.indices.extend([0, 0]);
        assert!(m.check().unwrap_err().contains("10000"));
        m.normals.pop();
        assert!(m.check().unwrap_err().contains("normals"));
    }
}
