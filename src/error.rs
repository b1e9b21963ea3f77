//! The library's error type: every failure a caller can act on.

/// An error from any stage of the engine.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Load(#[from] crate::model::LoadError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Domain(#[from] crate::grid::DomainError),
    #[error(transparent)]
    Eval(#[from] crate::cpu::EvalError),
    #[error(transparent)]
    Field(#[from] crate::field::FieldError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error(transparent)]
    Spectral(#[from] crate::spectral::SpectralError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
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
    /// A bug in cand-gpu itself.
    #[error("internal error: {0} (please report it)")]
    Internal(String),
}
