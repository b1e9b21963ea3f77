//! Spectral algebra on periodic surfaces: convolution as an operation on cosine sums, and the
//! Fourier fit of sampled fields.
//!
//! A periodic surface is a cosine sum Σ A cos(2π h·r/λ + p) − C (Eq. 1), so it *is* its
//! Fourier series. This module keeps every later stage, CPU and GPU, working on cosine sums
//! only:
//!
//! - [`as_cosine_sum`] recognises expressions that are linear combinations of surfaces (sums,
//!   differences, scalar multiples, negation, `modulate`, constants) as one cosine sum.
//! - [`Spectrum`] is a cosine sum of a cell-periodic field with its equal frequencies merged;
//!   [`Spectrum::convolve`] convolves two of them exactly.
//! - [`lower`] rewrites every `conv(a, b)` of a [`Model`](crate::Model) into a new surface
//!   (`conv#1`, `conv#2`, …), exactly where an operand is a cosine sum and by FFT
//!   ([`crate::fft`]) where neither is, so the lowered model has no convolution and the
//!   evaluators sample it unchanged.
//! - [`fit()`] finds the K dominant Fourier terms of a sampled periodic field.

mod algebra;
pub mod fft;
mod fit;
mod lower;

pub use algebra::{as_cosine_sum, Spectrum, PERIODIC_TOLERANCE};
pub use fit::{fit, Fit, FitError};
pub use lower::{lower, lower_with, sampling_resolution, LowerOptions};

use super::fft::FftError;
use crate::cpu::EvalError;

/// Why a convolution cannot be lowered to a cosine sum.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpectralError {
    /// A term of a cosine-sum operand does not repeat over one cell.
    #[error(
        "conv(…) integrates over one periodic cell, but its operand `{operand}` does not repeat over the cell: \
         term {term} has h/λ = ({}, {}, {}), not whole numbers{}",
        .ratio[0], .ratio[1], .ratio[2], periodic_fix(*.factor)
    )]
    NotCellPeriodic {
        /// The operand, in model-file syntax.
        operand: String,
        /// The offending term's index within its cosine sum (from 0).
        term: usize,
        /// Its h/λ, the frequency in cycles per cell.
        ratio: [f64; 3],
        /// The smallest whole n ≤ 64 that makes every h/λ of the operand whole, if any.
        factor: Option<u32>,
    },
    /// An operand depends on the coordinates, so it is not periodic at all.
    #[error(
        "conv(…) needs periodic operands, but `{operand}` uses the coordinates x, y or z and so does not repeat \
         over the cell: take x, y and z out of conv's operands (grade the result afterwards instead)"
    )]
    UsesCoordinates {
        /// The operand, in model-file syntax.
        operand: String,
    },
    /// Convolving two sampled fields left more significant Fourier terms than are kept.
    #[error(
        "conv({a}, {b}) of two fields that are not sums of surfaces has {count} Fourier terms above {tolerance:e} \
         of the largest, more than the {cap} kept: write one operand as a sum of surfaces (the result then has \
         exactly that operand's terms), or smooth the operands (min, max and abs make long spectra)"
    )]
    TooManyTerms {
        /// The first operand, in model-file syntax.
        a: String,
        /// The second operand.
        b: String,
        /// Terms above the tolerance.
        count: usize,
        /// The most terms kept.
        cap: usize,
        /// The relative tolerance.
        tolerance: f64,
    },
    /// An operand has frequencies too high to sample in memory.
    #[error(
        "conv(…) would sample `{operand}` at {}×{}×{} points per cell to resolve its frequencies, more than the \
         {max} allowed: write both operands of conv as sums of surfaces, so that no sampling is needed",
        .res[0], .res[1], .res[2]
    )]
    TooFine {
        /// The operand, in model-file syntax.
        operand: String,
        /// The samples per cell edge it would need.
        res: [usize; 3],
        /// The most samples allowed in one grid.
        max: usize,
    },
    /// Sampling an operand failed.
    #[error("cannot sample the operand `{operand}` of conv(…): {source}")]
    Sample {
        /// The operand, in model-file syntax.
        operand: String,
        /// What went wrong.
        source: EvalError,
    },
    /// The model's tree (built in code, not loaded) is beyond the limits of model files,
    /// which the recursive walks of lowering rely on.
    #[error("cannot lower the model: {0}; build smaller trees (model files are refused beyond these limits)")]
    Limits(String),
    /// The FFT could not run.
    #[error(transparent)]
    Fft(#[from] FftError),
    /// A fit that cannot be made.
    #[error(transparent)]
    Fit(#[from] FitError),
}

fn periodic_fix(factor: Option<u32>) -> String {
    format!("; {}", crate::model::PeriodicSurface::repeat_fix(factor))
}
