//! One interface to the stages that compute: [`Backend`]. The CPU reference ([`Cpu`]) and the
//! GPU engine ([`crate::gpu::Engine`]) implement it with the same parameter structs and the
//! same semantics, so that the drivers above them ([`crate::mesh::Mesher`],
//! [`crate::mesh::Sampled`], [`crate::atoms::build::crystal`], the CLI) hold one
//! `&dyn Backend`, chosen once, instead of joining the two paths stage by stage.
//!
//! | stage | parameters | CPU reference | GPU engine |
//! | --- | --- | --- | --- |
//! | sampling into host memory | `Expr`, surfaces, [`Domain`] | [`crate::cpu::Evaluator`] | [`crate::gpu::GpuEvaluator`] |
//! | meshing a slab | [`MeshField`], [`Params`] | [`crate::cpu::mc`] | [`crate::gpu::GpuMarcher`] |
//! | a solid's volume | lattice planes, [`Params`] | [`crate::cpu::mc::volume_of`] | [`crate::gpu::GpuMarcher::volume`] |
//! | foci | `Model`, [`FociField`], res | [`crate::cpu::foci::foci`] | [`crate::gpu::GpuFoci`] |
//! | supercell batches | [`Supercell`] | [`Supercell::atom`] | [`crate::gpu::GpuSupercell`] |
//!
//! Loci (intersections and modulation curves) have no device kernel; every backend finds them
//! with the CPU reference, as [`crate::atoms::build`] does.
//!
//! Sampling into a device buffer, and every stage recorded into an application's command
//! encoder, are forms of the GPU engine alone (see [`crate::gpu`]): a CPU backend has no
//! device to leave its results on.

mod cpu;
mod gpu;
mod planes;

pub use crate::cpu::Cpu;
pub(crate) use planes::Planes;

use crate::budget::BudgetError;
use crate::cpu::foci::Focus;
use crate::cpu::mc::{Gradient, MeshCount, Params, TileMesh};
use crate::crystal::AtomRanges;
use crate::crystal::Supercell;
use crate::grid::Domain;
use crate::model::{Expr, FociField, Model, PeriodicSurface};
use crate::stream::TileSource;
use crate::Error;

/// Where the stages compute. Object safe: drivers take a `&dyn Backend`.
pub trait Backend: Send + Sync {
    /// What computes, for messages: `the CPU`, or the adapter's name.
    fn name(&self) -> String;

    /// The GPU engine behind this backend, if there is one: for what only a device does
    /// (rendering, recording into an application's encoder).
    fn engine(&self) -> Option<&crate::gpu::Engine> {
        None
    }

    /// A source of tiles of `expr` over `surfaces`, sampled over `domain` into host memory.
    ///
    /// # Errors
    /// Expressions this backend cannot sample (a convolution not yet lowered, limits), and
    /// device errors.
    fn sampler(&self, expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain) -> Result<Box<dyn TileSource>, Error>;

    /// A marcher of the slabs of `field`: marching cubes over lattice planes, the vertices in
    /// key order and the triangles in cube order that [`crate::cpu::mc`] defines. `params`
    /// is every slab's; `max_samples` bounds the samples a slab holds in host memory (a
    /// marcher whose field stays on a device may take thicker slabs, as its bindings allow).
    ///
    /// # Errors
    /// As [`sampler`](Self::sampler), and device errors.
    fn marcher<'a>(
        &'a self,
        field: MeshField<'a>,
        params: Params,
        max_samples: u64,
    ) -> Result<Box<dyn SlabMarcher + 'a>, Error>;

    /// The signed volume of the solid `params` describes over lattice planes
    /// `0 ..= params.shape[0]` held in `values` (the sum of [`crate::cpu::mc::signed_volume`]
    /// over the triangles of its mesh). `check` is told the exact counts before a mesh is made
    /// in host memory, as [`SlabMarcher::mesh`]'s is; a backend that sums where the triangles
    /// are made keeps none and has nothing to check.
    ///
    /// # Errors
    /// Device errors, the check's error, a mesh too big for memory.
    fn volume(
        &self,
        values: &[f32],
        params: &Params,
        check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<f64, Error>;

    /// The foci (the extrema of `field`, ρ = ∇²φ or φ) of `model` over one cell, searched on
    /// `res` samples per cell edge and refined to f64.
    ///
    /// # Errors
    /// [`Error::Foci`] when the search cannot run (a constant field, non-finite samples, no
    /// isolated extremum), and device errors.
    fn foci(&self, model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, Error>;

    /// Where the atoms of `cell` are computed: batches from this backend, or
    /// [`Atoms::FromIndices`] when the writers should compute each atom from its index
    /// ([`Supercell::atom`], in their formatting threads: the CPU reference).
    ///
    /// # Errors
    /// Device errors other than a supercell past the device kernel's limits (which is
    /// [`Atoms::FromIndices`] with the reason).
    fn supercell<'a>(&'a self, cell: &'a Supercell<'a>) -> Result<Atoms<'a>, Error>;
}

/// The field a [`Backend::marcher`] meshes.
#[derive(Clone, Copy)]
pub enum MeshField<'a> {
    /// The model's field, sampled by the backend itself (on a device it stays there).
    /// `domain`'s shape is the mesh's for a periodic field (`wrap`: lattice point `shape` is
    /// sample 0), one more sample along every axis otherwise.
    Model {
        /// The field's expression, lowered (no convolution).
        expr: &'a Expr,
        /// The surfaces it names.
        surfaces: &'a [PeriodicSurface],
        /// The samples' domain.
        domain: Domain,
        /// Periodic over `domain`.
        wrap: bool,
    },
    /// A field computed on the host (a sheet's distance, a field read from a file), read plane
    /// by plane from `source` (wrapped onto sample 0 when `wrap`).
    Host {
        /// The samples.
        source: &'a dyn TileSource,
        /// Periodic over the source's domain.
        wrap: bool,
    },
}

/// Marching cubes over the slabs of one field (see [`Backend::marcher`]), slab after slab
/// along x.
pub trait SlabMarcher {
    /// Planes of cubes in one slab: the most [`mesh`](Self::mesh) takes at once.
    fn cubes_per_slab(&self) -> u64;

    /// Meshes the cubes of planes `x0 .. x1` into `out` (replacing its contents). `check` is
    /// told the exact counts of the classify pass before the mesh is allocated (on a device,
    /// possibly in parts that add up to the slab); an error from it ends the slab.
    /// `gradient` gives vertex normals, if any. Slabs that follow on (the next `x0` is this
    /// `x1`) share their boundary plane, which a marcher may carry over instead of sampling
    /// it again.
    ///
    /// # Errors
    /// Sampling and device errors, the check's error, a mesh too big for memory.
    fn mesh(
        &mut self,
        x0: u64,
        x1: u64,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
        check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<(), Error>;
}

/// Where a supercell's atoms come from (see [`Backend::supercell`]).
pub enum Atoms<'a> {
    /// Batches computed by the backend, for any range of atoms.
    Batches(Box<dyn AtomRanges + 'a>),
    /// The writers compute each atom from its index; `why`, when the backend has a device
    /// but the supercell is past its kernel's limits.
    FromIndices {
        /// Why a device backend left the atoms to the CPU.
        why: Option<String>,
    },
}

/// Planes of a slab: `x1 − x0` cubes need one more plane of samples.
fn slab_planes(x0: u64, x1: u64) -> usize {
    (x1 - x0 + 1) as usize
}
