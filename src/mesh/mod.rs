//! Meshes of a model: the level surface, solids and sheets, streamed tile by tile into files.
//!
//! A [`Mesher`] samples a model's field over a [`Domain`](crate::Domain) in slabs across x, runs marching
//! cubes on each slab ([`mc`], with the crack-free case table of [`tables`]) and hands the
//! slab's vertices and triangles to a [`MeshSink`]: a file writer ([`mod@write`]), an in-memory
//! [`Mesh`], or the measurements of [`analysis`]. Memory is bounded by the slab, not the mesh.
//!
//! Three kinds of mesh ([`MeshKind`]):
//!
//! * **surface**: the level set φ = level over the domain. Periodic fields are sampled with
//!   the far face wrapped onto the near one, so the vertices on opposite faces of the domain
//!   coincide exactly after a translation by the domain's edge vector.
//! * **solid**: the side φ ≤ level (or ≥), closed by caps where the domain boundary cuts it;
//!   watertight (every edge in exactly two triangles), oriented outward.
//! * **sheet**: the wall |φ − level| / |∇φ| ≤ T/2 of thickness T about the surface, meshed as a
//!   solid.
//!
//! Coordinates are cell units × the model's `cell`. Vertex normals come from the analytic
//! gradient of the field at each vertex; they point out of the solid (for a surface, towards
//! increasing φ).
//!
//! ```
//! use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher, Side};
//! use cand_gpu::{Domain, Model};
//! let model = Model::preset("P").unwrap();
//! let options = MeshOptions::new(MeshKind::Solid(Side::Below));
//! let mesh = Mesher::new(&model, Domain::cube(1, 16).unwrap(), options).unwrap().mesh().unwrap();
//! assert!(mesh.is_watertight());
//! assert!((mesh.volume() - 0.5).abs() < 0.01); // P splits the cell in halves
//! ```

pub mod analysis;
pub use crate::cpu::mc;
pub use crate::exact::curved;
mod mesher;
pub mod parts;
pub(crate) mod sample;
pub use crate::cpu::mc_tables as tables;
pub mod write;

use crate::cpu::mc::{cross, sub};
pub use crate::cpu::mc::{signed_volume, Key, MeshCount, MeshError, Side};
pub use analysis::{analyze, level_for_fraction, Analysis, CountCheck, Sampled, Topology};
pub use mesher::{MeshCheck, MeshCounts, Mesher, MESH_BYTES_PER_SAMPLE};
pub use sample::{field_range, no_crossing, RANGE_SAMPLES};
pub use write::{create_sink, MeshBytes, MeshFile, MeshFormat, MeshMeta, Unit};

use std::collections::HashMap;

/// What to mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MeshKind {
    /// The level surface φ = level, open where the domain cuts it.
    Surface,
    /// One side of the level, capped on the domain boundary.
    Solid(Side),
    /// A wall of this thickness centred on the level surface, capped. The thickness is in the
    /// unit of the model's `cell` (cell units when the model gives none).
    Sheet(f64),
}

/// How to mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshOptions {
    /// Surface, solid or sheet.
    pub kind: MeshKind,
    /// The level of the model's field (`Model::field`, already less the model's own level).
    pub level: f64,
    /// Compute vertex normals (from the analytic gradient).
    pub normals: bool,
    /// Report each vertex's owner key (see [`Key`]), for welding and analysis.
    pub keys: bool,
    /// The most samples a slab holds at once (at least one layer of cubes is always taken).
    pub tile_samples: u64,
}

impl MeshOptions {
    /// Level 0, with normals, no keys, slabs of at most 2 Mi samples (about 40 MB of working
    /// memory, reused from slab to slab).
    pub fn new(kind: MeshKind) -> Self {
        MeshOptions {
            kind,
            level: 0.0,
            normals: true,
            keys: false,
            tile_samples: 2 << 20,
        }
    }
}

/// What a mesh is, told to a sink before the first tile.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshInfo {
    /// The domain meshed.
    pub domain: crate::Domain,
    /// Physical lengths of one cell: coordinates are cell units × `cell`.
    pub cell: [f64; 3],
    /// What was meshed.
    pub kind: MeshKind,
    /// The level of the model's field.
    pub level: f64,
    /// The planes of cubes meshed along x: `0..shape[0]` for the whole domain, a part's
    /// planes otherwise ([`Mesher::with_planes`]).
    pub planes: std::ops::Range<u64>,
}

/// One slab of a mesh. Vertices are numbered in the order of their owner [`Key`]s along
/// planes of x (see [`mc`]); `positions[..shared]` were already given by the previous tile and
/// are repeated here only so that this tile's triangles can be drawn from it alone.
#[derive(Clone, Copy, Debug)]
pub struct MeshTile<'a> {
    /// The global index of `positions[0]`.
    pub first: u64,
    /// How many leading vertices belong to the previous tile.
    pub shared: usize,
    /// Vertex positions: cell units × `cell`.
    pub positions: &'a [[f32; 3]],
    /// Unit normals, one per vertex; empty when normals were not asked for.
    pub normals: &'a [[f32; 3]],
    /// Owner keys, one per vertex; empty unless asked for.
    pub keys: &'a [u64],
    /// Triangles as indices into this tile's `positions`, counter-clockwise seen from outside.
    pub triangles: &'a [[u32; 3]],
}

impl MeshTile<'_> {
    /// The vertices this tile adds: `positions[shared..]`.
    pub fn new_vertices(&self) -> std::ops::Range<usize> {
        self.shared..self.positions.len()
    }
}

/// Where a mesh goes, tile by tile: a file writer, a [`Mesh`] in memory, an analysis.
pub trait MeshSink: Send {
    /// Called once before the first tile.
    ///
    /// # Errors
    /// When the sink cannot start (e.g. a header cannot be written).
    fn begin(&mut self, info: &MeshInfo) -> Result<(), crate::Error>;
    /// Takes the next tile, in order of increasing x.
    ///
    /// # Errors
    /// When the tile cannot be written.
    fn write_tile(&mut self, tile: &MeshTile) -> Result<(), crate::Error>;
    /// Called once after the last tile: counts are patched in, files renamed into place.
    ///
    /// # Errors
    /// When the sink cannot be completed; a file is then removed, never left half-written.
    fn finish(&mut self) -> Result<(), crate::Error>;
}

/// An indexed triangle mesh in memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, in the order of their owner keys.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals (empty when not asked for).
    pub normals: Vec<[f32; 3]>,
    /// Owner keys (empty unless asked for).
    pub keys: Vec<u64>,
    /// Counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl MeshSink for Mesh {
    fn begin(&mut self, _info: &MeshInfo) -> Result<(), crate::Error> {
        *self = Mesh::default();
        Ok(())
    }

    fn write_tile(&mut self, tile: &MeshTile) -> Result<(), crate::Error> {
        let base = self.positions.len() as u64 - tile.shared as u64;
        let count = self.positions.len() as u64 + tile.new_vertices().len() as u64;
        if count > u32::MAX as u64 {
            return Err(MeshError::TooManyVertices {
                format: "in-memory (u32)",
                count,
                limit: u32::MAX as u64,
            }
            .into());
        }
        let new = tile.new_vertices();
        // Reserved before they are copied, so that a failure is an error, never an abort.
        fn room<T>(n: usize, what: &'static str) -> MeshError {
            MeshError::Allocation {
                what,
                bytes: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
            }
        }
        let n = new.len();
        self.positions
            .try_reserve(n)
            .map_err(|_| room::<[f32; 3]>(n, "the vertices of a mesh"))?;
        if !tile.normals.is_empty() {
            self.normals
                .try_reserve(n)
                .map_err(|_| room::<[f32; 3]>(n, "the vertex normals of a mesh"))?;
        }
        if !tile.keys.is_empty() {
            self.keys
                .try_reserve(n)
                .map_err(|_| room::<u64>(n, "the vertex keys of a mesh"))?;
        }
        let t = tile.triangles.len();
        self.triangles
            .try_reserve(t)
            .map_err(|_| room::<[u32; 3]>(t, "the triangles of a mesh"))?;
        self.positions.extend_from_slice(&tile.positions[new.clone()]);
        if !tile.normals.is_empty() {
            self.normals.extend_from_slice(&tile.normals[new.clone()]);
        }
        if !tile.keys.is_empty() {
            self.keys.extend_from_slice(&tile.keys[new]);
        }
        let b = base as u32;
        self.triangles.extend(tile.triangles.iter().map(|t| t.map(|v| v + b)));
        Ok(())
    }

    fn finish(&mut self) -> Result<(), crate::Error> {
        Ok(())
    }
}

impl Mesh {
    /// Whether every edge is shared by exactly two triangles that traverse it in opposite
    /// directions: a closed, consistently oriented surface.
    pub fn is_watertight(&self) -> bool {
        self.open_edges() == 0
    }

    /// Directed edges without their reverse, plus those used more than once: 0 when watertight.
    pub fn open_edges(&self) -> usize {
        let mut count: HashMap<(u32, u32), i32> = HashMap::with_capacity(self.triangles.len() * 3);
        for t in &self.triangles {
            for s in 0..3 {
                *count.entry((t[s], t[(s + 1) % 3])).or_default() += 1;
            }
        }
        count
            .iter()
            .filter(|(&(a, b), &n)| n != 1 || count.get(&(b, a)) != Some(&1))
            .count()
    }

    /// The total area.
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| triangle_area(self.corners(t))).sum()
    }

    /// The signed volume enclosed (divergence theorem); positive for outward-oriented closed meshes.
    pub fn volume(&self) -> f64 {
        self.triangles.iter().map(|t| signed_volume(self.corners(t))).sum()
    }

    fn corners(&self, t: &[u32; 3]) -> [[f64; 3]; 3] {
        t.map(|v| self.positions[v as usize].map(f64::from))
    }
}

/// Area of a triangle.
pub fn triangle_area(p: [[f64; 3]; 3]) -> f64 {
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}
