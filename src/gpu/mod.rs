//! The GPU engine on wgpu (WGSL compute): the same fields as [`crate::cpu`], sampled on the
//! device.
//!
//! * [`Engine`] holds a device (its own, picked by [`EngineOptions`], or the application's via
//!   [`Engine::from_device`]), the pipeline cache and grow-only scratch buffers.
//! * `codegen` turns an [`crate::Expr`] into WGSL: `fn phi` spliced into `wgsl/eval.wgsl`.
//!   The source depends only on the model's structure, so models that differ only in numbers
//!   share one compiled pipeline.
//! * [`GpuEvaluator`] samples a [`crate::Domain`] by the separable method (no cosine per
//!   sample): the host computes per-tile tables in f64 (`tables.rs`), the kernel does two
//!   multiply-adds per sample and distinct |kz|. Results stream to host memory tile by tile
//!   ([`GpuEvaluator::eval_tile`]) or stay on the device ([`GpuEvaluator::eval_to_device`]).
//! * [`GpuPoints`] evaluates a field, or a field and its gradient, at arbitrary points
//!   ([`points`]).
//!
//! # Numerics
//! f32 on the device. At every sample |gpu − cpu| ≤ 1e-5 · M, where
//! M = [`crate::Expr::magnitude`]`(surfaces, extent)` and `extent` is the domain's largest size
//! in cell units; see [`GpuEvaluator`] for operations (division, negative powers) where M is
//! infinite and the tests use a propagated bound instead.
//!
//! # Performance
//! The kernel reads per-row numbers from uniform buffers and writes four samples per store
//! (`phi` works on a `vec4<f32>` of consecutive z samples). On Mesa's lavapipe, storage-buffer
//! accesses run one lane at a time, and that store cost is most of a sample's cost, so there
//! the CPU path ([`crate::cpu`]) is faster than this engine (BENCHMARKS.md, "What the module
//! docs rest on"). Domains whose z size is a multiple of 128 (lavapipe) or 256 (GPUs) use
//! every lane; others leave the last lanes of each row idle. Planning (code generation, naga
//! validation, pipeline compilation) happens once per model structure.
//!
//! ```no_run
//! use cand_gpu::gpu::{Engine, EngineOptions};
//! use cand_gpu::{Domain, Expr};
//! let engine = Engine::new(&EngineOptions::from_env())?;
//! let gyroid = cand_gpu::model::presets::find("G").unwrap().0.surface(1);
//! let ev = engine.evaluator(&Expr::Surface(0), &[gyroid], Domain::cube(1, 64)?)?;
//! let field: Vec<f32> = ev.eval_all()?;
//! assert_eq!(field.len(), 64 * 64 * 64);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub(crate) mod codegen;
mod engine;
mod error;
mod eval;
mod field;
pub mod foci;
mod kernels;
mod layout;
mod mc;
pub(crate) mod plan;
pub mod points;
mod pool;
pub(crate) mod readback;
mod scan;
#[cfg(test)]
pub(crate) mod shader_tests;
pub(crate) mod shaders;
pub mod supercell;
mod tables;

pub use codegen::{check_portable, check_range};
pub use engine::{adapters_report, probe, quiet_loader, Engine, EngineOptions};
pub use error::GpuError;
pub use eval::GpuEvaluator;
pub use field::GpuField;
pub use foci::{DeviceCandidates, GpuFoci, GpuFociError};
pub use mc::{DeviceMesh, DeviceMeshCounts, GpuMarcher, HostMesh, MeshCapacity, SlabField};
pub use plan::{KernelConfig, KernelForm};
pub use points::GpuPoints;
pub use supercell::{DeviceAtoms, GpuAtoms, GpuRanges, GpuSupercell};
