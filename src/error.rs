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
    /// A bug in cand-gpu itself.
    #[error("internal error: {0} (please report it)")]
    Internal(String),
}
