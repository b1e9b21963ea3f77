#![warn(missing_docs)]
//! cand-gpu: the periodic surface model of computer-aided nano design, on the GPU.
//!
//! A [`Model`] (periodic surfaces and the operations of the paper's §3.2, usually read from
//! a TOML model file) is sampled over a [`Domain`], meshed, turned into atoms at its foci or
//! loci, replicated into supercells and rendered. Every stage that computes runs on a
//! [`backend::Backend`]: the CPU reference ([`cpu::Cpu`], f64) or the GPU engine
//! ([`gpu::Engine`], WGSL on wgpu), which give the same results (bit for bit where the stage
//! is combinatorial, within f32's share of the field where it samples).
//!
//! # The command line's flow
//!
//! `cand-gpu mesh model.toml --res 64 -o g.stl` runs, in order:
//!
//! 1. [`Model::load`] reads and checks the file (every mistake with its place), and
//!    [`spectral::lower`] turns convolutions into cosine sums.
//! 2. [`estimate::mesh`] plans the job's memory and disk, and [`budget::Budget::check`] holds
//!    the plan to the limits (`--max-memory`, the cgroup's, the free disk) before anything is
//!    allocated or written.
//! 3. The `--backend` rule picks one backend for the whole job (a small job stays on the CPU
//!    without starting a device).
//! 4. [`mesh::Mesher::on`] takes it; [`mesh::Mesher::run`] samples and meshes slab after slab
//!    (on a GPU the field never leaves the device), counting each slab exactly before it is
//!    allocated, and hands the slabs to a [`mesh::MeshSink`] on a writer thread.
//! 5. The sink writes under a temporary name and renames on success
//!    ([`output::AtomicFile`]); an error or a signal leaves nothing behind.
//!
//! `eval`, `atoms` and `render` follow the same steps with [`stream::stream`] into a
//! [`field`] sink, [`atoms::build::crystal_on`] and the supercell writers of [`atoms::write`],
//! and [`render::Renderer`].
//!
//! # The library's flow
//!
//! ```
//! use cand_gpu::backend::{Backend, Cpu};
//! use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher};
//! use cand_gpu::{Domain, Model};
//! use std::sync::Arc;
//! let model = Model::from_toml("[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n", "inline").unwrap();
//! // Any backend: `Arc::new(cand_gpu::gpu::Engine::new(&Default::default())?)` for a GPU.
//! let backend: Arc<dyn Backend> = Arc::new(Cpu);
//! let domain = Domain::cube(1, 16).unwrap();
//! let mut field = vec![0.0f32; domain.len() as usize];
//! let whole = cand_gpu::Tile { start: [0; 3], size: domain.shape() };
//! backend.sampler(&model.field(), &model.surfaces, domain).unwrap().eval_tile(&whole, &mut field).unwrap();
//! assert!(field[0].abs() < 1e-6); // the gyroid passes through the origin
//! let mesher = Mesher::new(&model, domain, MeshOptions::new(MeshKind::Surface)).unwrap();
//! let mesh = mesher.on(backend).unwrap().mesh().unwrap();
//! assert!(!mesh.triangles.is_empty());
//! ```
//!
//! # Embedding in a wgpu application
//!
//! An application that owns its instance, device and queue hands them to
//! [`gpu::Engine::from_device`]. Every GPU stage then has a form that records into the
//! application's `wgpu::CommandEncoder` and returns device buffers, with nothing submitted,
//! waited for or read back; the blocking forms are those recordings submitted and read.
//!
//! - [`gpu::GpuEvaluator::record_to_device`]: the field, as a [`gpu::GpuField`];
//! - [`gpu::GpuMarcher::record_mesh`]: its mesh as a [`gpu::DeviceMesh`], vertex and index
//!   buffers with `VERTEX | INDEX | STORAGE` usage (layout in its docs) and an indirect draw
//!   buffer, so the application draws it without a read-back;
//! - [`gpu::GpuSupercell::record`]: atom positions as an instance buffer
//!   ([`gpu::DeviceAtoms`]); [`gpu::GpuFoci::record_candidates`]: a foci search's candidates;
//! - [`render::Renderer::render_to`]: the renderer's picture in the application's texture.
//!
//! `examples/embed.rs` samples and meshes a gyroid into buffers in its own encoder and draws
//! them with its own pipeline (a test holds its picture against the CPU ray caster).

pub mod atoms;
pub mod backend;
pub mod budget;
pub mod cpu;
pub mod crystal;
pub mod error;
pub mod estimate;
pub mod exact;
pub use spectral::fft;
pub mod field;
pub mod gpu;
pub mod grid;
pub mod mesh;
pub mod model;
pub mod output;
pub mod parts;
pub mod render;
pub mod spectral;
pub mod stream;
pub mod tiling;

pub use error::Error;
pub use grid::{Domain, Tile, TilePlan};
pub use model::{Expr, Model, PeriodicSurface, Term};
pub use wgpu;
