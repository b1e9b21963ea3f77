#![warn(missing_docs)]
//! cand-gpu: the periodic surface model of computer-aided nano design, on the GPU.
//!
//! A [`Model`] (periodic surfaces and the operations of the paper's §3.2, usually read from
//! a TOML model file) is sampled over a [`Domain`] by the CPU reference engine ([`cpu`])
//! and streamed into field files ([`field`]) tile by tile ([`stream`]).
//!
//! ```
//! use cand_gpu::{cpu::Evaluator, Domain, Model};
//! let model = Model::from_toml("[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n", "inline").unwrap();
//! let domain = Domain::cube(1, 8).unwrap();
//! let field: Vec<f64> = Evaluator::new(&model.field(), &model.surfaces, domain).unwrap().eval_all();
//! assert_eq!(field.len(), 512);
//! assert!(field[0].abs() < 1e-12); // the gyroid passes through the origin
//! ```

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
