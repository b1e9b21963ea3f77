//! [`RenderError`]: every way rendering can fail, as a value that says what, where and the fix.

use crate::gpu::GpuError;
use crate::output::OutputError;

/// A failure of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The image has no pixels.
    #[error("the image size {width}×{height} has no pixels: give a width and a height of at least 1, e.g. 1920x1080")]
    EmptyImage {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },

    /// The image is larger than the renderer can hold in memory at once.
    #[error(
        "the image size {width}×{height} ({pixels} pixels) is over the limit of {limit} pixels \
         (the finished image is held in memory to encode it); render a smaller image"
    )]
    ImageTooLarge {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// width × height.
        pixels: u64,
        /// The most pixels an image may have.
        limit: u64,
    },

    /// A tile size was asked for that the device cannot render.
    #[error(
        "tiles of {tile} pixels are not possible on this device (its max_texture_dimension_2d is {limit}, \
         and a tile needs at least {min} pixels); choose a tile size between {min} and {limit}"
    )]
    TileSize {
        /// The tile edge asked for.
        tile: u32,
        /// The device's `max_texture_dimension_2d`.
        limit: u32,
        /// The smallest tile edge the renderer uses.
        min: u32,
    },

    /// A view direction that cannot be read.
    #[error("cannot read the view direction `{text}`: {why}; give three indices such as 111, 001, 1-10 or \"-1 1 0\"")]
    View {
        /// The text given.
        text: String,
        /// What is wrong with it.
        why: String,
    },

    /// A camera that cannot be built.
    #[error("cannot place the camera: {0}")]
    Camera(String),

    /// Nothing to draw, so nothing to frame.
    #[error("the scene is empty (no atoms and no mesh triangles): there is nothing to frame")]
    EmptyScene,

    /// A mesh whose arrays do not fit together.
    #[error("mesh {index} is malformed: {why}")]
    Mesh {
        /// Position of the mesh in the scene.
        index: usize,
        /// What is wrong.
        why: String,
    },

    /// Polylines that cannot be drawn.
    #[error("polylines {index} cannot be drawn: {why}")]
    Lines {
        /// Position of the polylines in the scene.
        index: usize,
        /// What is wrong.
        why: String,
    },

    /// A file of polylines that cannot be read.
    #[error("cannot read polylines from `{}`: {why}", path.display())]
    LinesFile {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, and where in the file.
        why: String,
    },

    /// A lattice that cannot be drawn.
    #[error("the lattice cannot be drawn: {0}")]
    Lattice(String),

    /// Bonds that cannot be drawn: a bad cutoff, or too many for the device.
    #[error("cannot draw bonds: {0}")]
    Bonds(String),

    /// The default scene's model or its atoms could not be built.
    #[error("cannot build the default scene: {0}")]
    Scene(String),

    /// A caller's target that the renderer cannot draw into ([`super::Renderer::render_to`]).
    #[error("cannot draw into the given texture: {0}")]
    Target(String),

    /// A device failure.
    #[error(transparent)]
    Gpu(#[from] GpuError),

    /// The image encoder failed.
    #[error("cannot encode the {format} for `{path}`: {message} (write a .png, or give a smaller --size)")]
    Encode {
        /// The format: "PNG" or "JPEG".
        format: &'static str,
        /// The file being written.
        path: String,
        /// The encoder's message.
        message: String,
    },

    /// The output's extension names no image format.
    #[error("cannot tell the image format of `{}` from its extension: use one of {}", .path.display(), crate::render::ImageFormat::LIST)]
    UnknownFormat {
        /// The output asked for.
        path: std::path::PathBuf,
    },

    /// A transparent background asked of a format without an alpha channel.
    #[error("`{}` is a JPEG, which has no transparency: write a .png for --background transparent, or give a colour", .path.display())]
    NoAlpha {
        /// The output asked for.
        path: std::path::PathBuf,
    },

    /// An image too large for JPEG, whose sides are at most [`JPEG_MAX_SIDE`] pixels.
    ///
    /// [`JPEG_MAX_SIDE`]: crate::render::JPEG_MAX_SIDE
    #[error(
        "`{}` is a JPEG, whose sides are at most {} px, and --size {width}x{height} is larger: \
         write a .png, or give a smaller --size",
        .path.display(),
        crate::render::JPEG_MAX_SIDE
    )]
    TooLargeForJpeg {
        /// The output asked for.
        path: std::path::PathBuf,
        /// The image's width in pixels.
        width: u32,
        /// The image's height in pixels.
        height: u32,
    },

    /// The file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}
