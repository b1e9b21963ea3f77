//! The library's error type: every failure a caller can act on.

/// An error from any stage of the engine.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A model file could not be read.
    #[error(transparent)]
    Load(#[from] crate::model::LoadError),
    /// A model file has mistakes.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// The domain cannot be sampled.
    #[error(transparent)]
    Domain(#[from] crate::grid::DomainError),
    /// The CPU engine cannot evaluate the model.
    #[error(transparent)]
    Eval(#[from] crate::cpu::EvalError),
    /// A field file could not be read or written.
    #[error(transparent)]
    Field(#[from] crate::field::FieldError),
    /// An output file could not be created or committed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// The GPU engine failed or refused.
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    /// A foci search that cannot run or finds nothing.
    #[error(transparent)]
    Foci(#[from] crate::cpu::foci::FociError),
    /// Meshing failed.
    #[error(transparent)]
    Mesh(#[from] crate::cpu::mc::MeshError),
    /// A surface whose curvature or precise area is not defined.
    #[error(transparent)]
    Curved(#[from] crate::exact::curved::CurvedError),
    /// A convolution could not be lowered.
    #[error(transparent)]
    Spectral(#[from] crate::spectral::SpectralError),
    /// A job over its memory or disk limit.
    #[error(transparent)]
    Budget(#[from] crate::budget::BudgetError),
    /// Samples that are not finite numbers: a pole of the field (a division by zero, a
    /// negative power of zero) or a value beyond f32's range, on a lattice point.
    #[error(
        "{count} of {total} samples are not finite numbers: the field has a pole (a division by zero or a \
         negative power of zero) or overflows f32 on the grid; change `phi` (for example keep a denominator away from zero: `1 / (A^2 + 0.01)`) or the grid"
    )]
    NonFinite {
        /// Samples that are ±∞ or NaN.
        count: u64,
        /// Samples taken.
        total: u64,
    },
    /// Non-finite samples in one slab of a mesh that is made slab by slab: the mesh stops at
    /// the first slab with any, so the rest of the grid is not counted.
    #[error(
        "{count} of the {total} samples in x planes {first}..={last} (of 0..={planes}), the first slab of the \
         mesh with any, are not finite numbers (the mesh stops there; the rest of the grid is not counted): \
         the field has a pole (a division by zero or a negative power of zero) or overflows f32 on the grid; \
         change `phi` (for example keep a denominator away from zero: `1 / (A^2 + 0.01)`) or the grid"
    )]
    NonFiniteSlab {
        /// Samples in the slab that are ±∞ or NaN.
        count: u64,
        /// Samples in the slab.
        total: u64,
        /// The slab's first x plane.
        first: u64,
        /// The slab's last x plane.
        last: u64,
        /// The grid's last x plane.
        planes: u64,
    },
    /// A bug in cand-gpu itself.
    #[error("internal error: {0} (please report it)")]
    Internal(String),
}

impl From<crate::gpu::GpuFociError> for Error {
    fn from(e: crate::gpu::GpuFociError) -> Self {
        match e {
            crate::gpu::GpuFociError::Search(e) => Error::Foci(e),
            crate::gpu::GpuFociError::Gpu(e) => Error::Gpu(e),
        }
    }
}
