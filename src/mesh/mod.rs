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
pub mod curved;
pub mod mc;
mod mesher;
pub mod parts;
pub(crate) mod sample;
pub mod tables;
pub mod write;

pub use analysis::{analyze, level_for_fraction, Analysis, CountCheck, Sampled, Topology};
pub use mc::MeshCount;
pub use mesher::{MeshCheck, MeshCounts, Mesher, MESH_BYTES_PER_SAMPLE};
pub use sample::{field_range, no_crossing, RANGE_SAMPLES};
pub use write::{create_sink, MeshBytes, MeshFile, MeshFormat, MeshMeta, Unit};

use std::collections::HashMap;
use std::path::PathBuf;

/// The side of the level that is solid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// φ ≤ level.
    Below,
    /// φ ≥ level.
    Above,
}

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

/// A mesh that cannot be made or written as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// The sheet thickness is not a positive finite length.
    #[error(
        "the sheet thickness must be a positive length in the unit of the model's cell (got {got}); e.g. --sheet 0.1"
    )]
    Thickness {
        /// The thickness given.
        got: f64,
    },
    /// The level is NaN or infinite.
    #[error("the level must be a finite number (got {got})")]
    Level {
        /// The level given.
        got: f64,
    },
    /// A volume fraction outside (0, 1).
    #[error("a volume fraction must lie strictly between 0 and 1 (got {got})")]
    Fraction {
        /// The fraction given.
        got: f64,
    },
    /// No field level gives the asked volume fraction.
    #[error("no level gives a volume fraction of {want} (the field's samples give {lowest} to {highest}); choose a fraction in that range or raise --res")]
    Unreachable {
        /// The fraction asked for.
        want: f64,
        /// The fraction at the lowest sample.
        lowest: f64,
        /// The fraction at the highest sample.
        highest: f64,
    },
    /// The bisection closed in on a level where the volume fraction jumps past the target.
    #[error(
        "no level gives a volume fraction of {want}: the fraction jumps from {below:.6} to {above:.6} at level \
         {level:.9}, where the field is too steep (or infinite) for the grid to resolve; choose a fraction \
         outside that gap, or raise --res"
    )]
    FractionGap {
        /// The fraction asked for.
        want: f64,
        /// Where the bisection closed in.
        level: f64,
        /// The fraction just below that level.
        below: f64,
        /// The fraction just above it.
        above: f64,
    },
    /// The field never reaches the level over the domain: there is no surface.
    #[error(
        "the field never reaches level {level} over the domain: its samples range from {lowest:.6} to \
         {highest:.6}, so there is no surface at that level; choose a level in that range (relative to the \
         model's own level) or check `phi`. The range is the samples': a surface thinner than the grid \
         can fall between them, so a level just outside it may still be crossed at a higher --res"
    )]
    NoCrossing {
        /// The level asked for.
        level: f64,
        /// The lowest sample.
        lowest: f64,
        /// The highest sample.
        highest: f64,
    },
    /// The output path's extension names no mesh format.
    #[error("cannot tell the mesh format of `{}`: use the extension .stl, .ply, .obj or .glb", .path.display())]
    UnknownFormat {
        /// The path given.
        path: PathBuf,
    },
    /// More vertices than a format's indices can address.
    #[error("the mesh has {count} vertices, more than {format} indices can address ({limit}): use STL, fewer cells or a lower --res")]
    TooManyVertices {
        /// The format's name.
        format: &'static str,
        /// Vertices in the mesh.
        count: u64,
        /// The most the format's indices address.
        limit: u64,
    },
    /// A mesh over the memory limit, refused when its exact size was counted (after sampling,
    /// before any vertex or triangle was allocated).
    #[error(transparent)]
    Budget(#[from] crate::budget::BudgetError),
    /// Memory for a mesh could not be had although the plan allowed it (other programs hold it).
    #[error(
        "could not allocate {} for {what}: less memory is free than the limit allows; lower --res or --cells, \
         or lower --max-memory to what is free", crate::budget::human(*.bytes)
    )]
    Allocation {
        /// What the memory was for.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
    /// A tile given to a part's PLY without keys, or too large for its `tile` row.
    #[error("a part's PLY needs every vertex's key and tiles of fewer than 2³² vertices: mesh the part with keys on and a smaller --tile-mib")]
    PartTile,
    /// A domain whose vertex keys a part cannot store exactly.
    #[error("a domain of {shape:?} cubes has vertex keys past 2⁵³, which a part's PLY cannot hold exactly: use fewer cells or a lower --res")]
    PartKeys {
        /// The domain's cubes per axis.
        shape: [u64; 3],
    },
    /// A part written to a file that is not a PLY.
    #[error("a part of a mesh is written as PLY with its vertices' keys, and `{}` is not a .ply: give -o a path like parts/3.ply, then `mesh-join` the parts into .stl, .ply, .obj or .glb", .path.display())]
    PartFormat {
        /// The path given.
        path: PathBuf,
    },
    /// A part's file that cannot be joined.
    #[error("`{}`: {why}", .path.display())]
    Part {
        /// The part's file.
        path: PathBuf,
        /// What is wrong and what to do.
        why: String,
    },
    /// Parts that do not make one whole mesh.
    #[error("cannot join these parts: {why}")]
    PartSet {
        /// What is wrong and what to do.
        why: String,
    },
    /// The field source does not cover the samples the mesh needs.
    #[error("the field source samples {got:?} but a mesh of this non-periodic field needs {want:?} (one extra sample per axis): build the source over Mesher::source_domain()")]
    SourceDomain {
        /// The samples needed per axis.
        want: [u64; 3],
        /// The samples the source covers.
        got: [u64; 3],
    },
}

/// A vertex's owner key: the lattice point `(i, j, k)` in `[0, shape]³` whose cell owns it, and
/// the slot `s` (0, 1, 2: the edge along x, y, z from that point; 3: the sample itself, a cap
/// corner). `key = ((i·(ny+1) + j)·(nz+1) + k)·4 + s` with `(nx, ny, nz)` the domain's shape.
/// Two vertices with one key are one vertex; keys taken modulo the shape weld across the
/// periodic boundary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key(pub u64);

impl Key {
    /// The key of slot `s` at point `p` for a domain of `shape` samples.
    #[inline]
    pub fn new(p: [u64; 3], s: u64, shape: [u64; 3]) -> Self {
        Key((((p[0] * (shape[1] + 1)) + p[1]) * (shape[2] + 1) + p[2]) * 4 + s)
    }

    /// The point and slot of this key.
    pub fn split(self, shape: [u64; 3]) -> ([u64; 3], u64) {
        let s = self.0 % 4;
        let mut q = self.0 / 4;
        let k = q % (shape[2] + 1);
        q /= shape[2] + 1;
        let j = q % (shape[1] + 1);
        let i = q / (shape[1] + 1);
        ([i, j, k], s)
    }

    /// The key with its point taken modulo the shape: one key per vertex of the mesh with
    /// opposite faces of the domain identified.
    pub fn periodic(self, shape: [u64; 3]) -> Self {
        let (p, s) = self.split(shape);
        Key::new([p[0] % shape[0], p[1] % shape[1], p[2] % shape[2]], s, shape)
    }

    /// Whether the vertex is a cap corner (a sample on the domain boundary) rather than on an edge.
    pub fn is_corner(self) -> bool {
        self.0 % 4 == 3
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

/// The signed volume of the tetrahedron of a triangle and the origin.
pub fn signed_volume(p: [[f64; 3]; 3]) -> f64 {
    let c = cross(p[1], p[2]);
    (p[0][0] * c[0] + p[0][1] * c[1] + p[0][2] * c[2]) / 6.0
}

#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
