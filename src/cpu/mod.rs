//! Reference algorithms in f64: the oracle the GPU path is tested against, and the fallback
//! where no adapter exists.

pub mod eval;
pub mod foci;
pub mod isolation;
pub(crate) mod linalg;
pub mod mc;
mod mc_normals;
#[cfg(test)]
mod mc_reference;
pub mod mc_tables;
pub mod points;

pub use eval::{EvalError, Evaluator, Sample};

/// The CPU reference as a [`crate::backend::Backend`]: every stage on the host, in f64 where
/// it samples (the implementation is `backend/cpu.rs`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Cpu;

/// The samples of `values` that are ±∞ or NaN.
pub fn count_non_finite(values: &[f32]) -> u64 {
    // All exponent bits set: ±∞ or NaN. A bit test summed in u32 over chunks vectorises; a
    // filtered count of `is_finite` runs a sample at a time.
    const EXPONENT: u32 = 0x7f80_0000;
    values
        .chunks(1 << 20)
        .map(|c| {
            c.iter()
                .map(|v| u32::from(v.to_bits() & EXPONENT == EXPONENT))
                .sum::<u32>() as u64
        })
        .sum()
}
