//! The mathematics of the paper: periodic surfaces (Eq. 1, 3), presets (Tables 1–2,
//! Eqs. 8–10), the operations of §3.2 as an expression tree, its parser and model files.
//! Nothing here touches a GPU.

pub mod diagnostic;
pub mod elements;
pub mod exact_presets;
pub mod expr;
pub mod file;
pub mod limits;
pub mod parse;
pub mod presets;
pub mod surface;
pub mod tiling;

pub use diagnostic::{Diagnostic, ModelError};
pub use expr::{Binary, Expr, Extremum};
pub use file::{AtomsSpec, FociField, LoadError, Model};
pub use surface::{PeriodicSurface, Term};
