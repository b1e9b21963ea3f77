//! Reference algorithms in f64: the oracle the GPU path is tested against, and the fallback
//! where no adapter exists.

pub mod eval;
pub mod points;

pub use eval::{EvalError, Evaluator, Sample};
