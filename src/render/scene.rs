//! What to draw: a lattice (a crystal repeated over cells, with optional bonds), surface
//! meshes, and the [`Style`] they are drawn in.

use super::error::RenderError;
use glam::DVec3;

use super::geom::{frac_to_cart, normalize, reciprocal, v};

type V3 = [f64; 3];
use super::style::Style;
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
}

impl Lattice {
    /// `crystal` repeated `reps` times, without bonds, from the origin.
    pub fn new(crystal: Crystal, reps: [u32; 3]) -> Self {
        Lattice {
            crystal,
            reps,
            bonds: Vec::new(),
            origin: [0.0; 3],
        }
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

/// Framing uses at most this many mesh vertices (over all copies); more use the bounds.
pub const HULL_VERTICES: u64 = 1 << 20;

/// Everything drawn in one picture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Atoms (and bonds).
    pub lattice: Option<Lattice>,
    /// Surfaces.
    pub meshes: Vec<MeshItem>,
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

    /// The largest atom radius drawn (0 without atoms).
    pub fn max_radius(&self) -> f64 {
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
        }
        Ok(())
    }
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
