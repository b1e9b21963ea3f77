//! [`GpuError`]: every way the GPU engine can fail, as a value.

use std::path::PathBuf;

/// A failure of the GPU engine. Each message says what failed, where, and what to do.
#[derive(Debug, Clone, thiserror::Error)]
pub enum GpuError {
    /// No adapter that can run compute shaders was found.
    #[error(
        "no GPU adapter found (wgpu saw none with compute support). Install a Vulkan driver; \
         for a software one on Debian: apt-get install mesa-vulkan-drivers \
         (check with `vulkaninfo --summary`), or use the CPU backend"
    )]
    NoAdapter,

    /// `--adapter` / `CAND_ADAPTER` named an adapter that is not there.
    #[error("no adapter name contains {wanted:?}; adapters found: {}", list_or_none(.available))]
    AdapterNotFound {
        /// The requested name substring.
        wanted: String,
        /// Names of the adapters that were found.
        available: Vec<String>,
    },

    /// The adapter refused to open a device.
    #[error("adapter {adapter:?} could not open a device: {message}")]
    RequestDevice {
        /// The adapter's name.
        adapter: String,
        /// wgpu's reason.
        message: String,
    },

    /// The expression cannot be sampled pointwise (a convolution, a bad surface index…).
    #[error("{0}")]
    Model(String),

    /// The generated WGSL did not validate: a bug in cand-gpu's code generator.
    #[error(
        "generated WGSL for {what} failed validation: {message}\nthe source is saved in {}; \
         please report it with that file",
        path.as_ref().map_or_else(|| "(could not be saved)".to_string(), |p| p.display().to_string())
    )]
    Codegen {
        /// Which kernel.
        what: String,
        /// naga's diagnostic.
        message: String,
        /// Where the generated source was saved for the report.
        path: Option<PathBuf>,
    },

    /// A buffer would exceed what the device allows.
    #[error(
        "{what} needs {bytes} bytes but the device allows at most {limit} bytes per {kind}; \
         use fewer samples per cell (--res), fewer cells, or evaluate tile by tile"
    )]
    TooLarge {
        /// What the buffer is for.
        what: String,
        /// Size that was needed.
        bytes: u64,
        /// The device's limit.
        limit: u64,
        /// Which limit ("buffer", "binding").
        kind: &'static str,
    },

    /// A mesh refused by its exact size (a memory limit), or host memory for it not had.
    #[error(transparent)]
    Mesh(#[from] crate::cpu::mc::MeshError),

    /// The device ran out of memory.
    #[error(
        "the GPU ran out of memory during {what} ({bytes} bytes requested); \
         use a smaller domain or close other GPU applications"
    )]
    OutOfMemory {
        /// The operation.
        what: String,
        /// The size that failed.
        bytes: u64,
    },

    /// wgpu reported a validation or internal error: a bug in cand-gpu or the driver.
    #[error("GPU error during {what} ({bytes} bytes): {message} (please report it)")]
    Device {
        /// The operation.
        what: String,
        /// The size of the work that failed.
        bytes: u64,
        /// wgpu's message.
        message: String,
    },

    /// The device was lost (driver reset, GPU removed, destroyed).
    #[error(
        "the GPU device was lost during {what}: {reason}; create a new Engine \
         (if it repeats, update the driver or use --backend cpu)"
    )]
    DeviceLost {
        /// The operation.
        what: String,
        /// The driver's reason.
        reason: String,
    },

    /// Waiting for the device took too long.
    #[error(
        "the GPU did not finish {what} within {seconds} s; the device may be hung or far too \
         slow for this size: use a smaller domain"
    )]
    Timeout {
        /// The operation.
        what: String,
        /// How long we waited.
        seconds: u64,
    },

    /// Mapping a buffer for reading failed.
    #[error("reading {bytes} bytes back from the GPU failed during {what}: {message}")]
    Readback {
        /// The operation.
        what: String,
        /// Bytes that were to be read.
        bytes: u64,
        /// wgpu's message.
        message: String,
    },

    /// The caller's output slice does not match the tile.
    #[error("the output holds {got} values but the tile has {want} samples")]
    OutputSize {
        /// Samples in the tile.
        want: u64,
        /// Length of the slice given.
        got: usize,
    },

    /// The tile does not lie inside the evaluator's domain.
    #[error("tile {tile:?} does not lie inside the domain of {shape:?} samples")]
    TileOutside {
        /// The tile as given.
        tile: crate::grid::Tile,
        /// Samples of the domain.
        shape: [u64; 3],
    },
}

fn list_or_none(names: &[String]) -> String {
    if names.is_empty() {
        "none".to_string()
    } else {
        names.join(", ")
    }
}

impl GpuError {
    /// A model error with a message.
    pub(crate) fn model(msg: impl Into<String>) -> Self {
        GpuError::Model(msg.into())
    }
}
