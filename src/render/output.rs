//! The finished [`Image`]: 8-bit sRGB pixels in memory, and its PNG or JPEG ([`ImageFormat`]).

use std::io::Write;
use std::path::Path;

use super::error::RenderError;
use crate::output::AtomicFile;

/// A rendered image: 8-bit sRGB RGBA, rows from the top, straight (not premultiplied) alpha.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// width × height × 4 bytes.
    pub rgba: Vec<u8>,
    /// Every pixel is opaque (the background was a colour): the PNG is then RGB.
    pub opaque: bool,
}

impl Image {
    /// The pixel at (`x`, `y`) from the top left.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = 4 * (y as usize * self.width as usize + x as usize);
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]]
    }

    /// Encodes the image as PNG into `w` (RGB when opaque, else RGBA), with fast compression:
    /// the encoder otherwise costs more than the render.
    ///
    /// # Errors
    /// The encoder's error, e.g. when `w` fails.
    pub fn write_png(&self, w: impl Write) -> Result<(), image::ImageError> {
        use image::codecs::png::{CompressionType, FilterType, PngEncoder};
        use image::{ExtendedColorType, ImageEncoder};
        let encoder = PngEncoder::new_with_quality(w, CompressionType::Fast, FilterType::Adaptive);
        if self.opaque {
            let rgb: Vec<u8> = self.rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
            encoder.write_image(&rgb, self.width, self.height, ExtendedColorType::Rgb8)
        } else {
            encoder.write_image(&self.rgba, self.width, self.height, ExtendedColorType::Rgba8)
        }
    }

    /// Encodes the image as baseline JPEG (quality 92) into `w`. JPEG has no alpha channel:
    /// the colours are written as they are, so give it an opaque image.
    ///
    /// # Errors
    /// The encoder's error, e.g. when `w` fails.
    pub fn write_jpeg(&self, w: impl Write) -> Result<(), image::ImageError> {
        use image::codecs::jpeg::JpegEncoder;
        use image::{ExtendedColorType, ImageEncoder};
        let rgb: Vec<u8> = self.rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        JpegEncoder::new_with_quality(w, 92).write_image(&rgb, self.width, self.height, ExtendedColorType::Rgb8)
    }

    /// Writes the PNG to `path`; the file appears only when complete, so a failed run leaves
    /// none.
    ///
    /// # Errors
    /// As [`save`](Self::save).
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        self.save_as(path, ImageFormat::Png)
    }

    /// Writes the image to `path` in the format its extension names (see [`ImageFormat`]);
    /// the file appears only when complete, so a failed run leaves none.
    ///
    /// # Errors
    /// [`RenderError::UnknownFormat`] for an extension that names no image format,
    /// [`RenderError::NoAlpha`] for a transparent image in a JPEG, [`RenderError::Output`]
    /// when the file cannot be created or written, [`RenderError::Encode`] when encoding fails.
    pub fn save(&self, path: &Path) -> Result<(), RenderError> {
        let format = ImageFormat::from_path(path)?;
        if format == ImageFormat::Jpeg && !self.opaque {
            return Err(RenderError::NoAlpha {
                path: path.to_path_buf(),
            });
        }
        format.check_size(path, self.width, self.height)?;
        self.save_as(path, format)
    }

    fn save_as(&self, path: &Path, format: ImageFormat) -> Result<(), RenderError> {
        let mut file = AtomicFile::create(path)?;
        let encoded = match format {
            ImageFormat::Png => self.write_png(file.writer()),
            ImageFormat::Jpeg => self.write_jpeg(file.writer()),
        };
        encoded.map_err(|e| match e {
            image::ImageError::IoError(io) => RenderError::Output(file.write_error(io)),
            other => RenderError::Encode {
                format: format.name(),
                path: path.display().to_string(),
                message: other.to_string().split_whitespace().collect::<Vec<_>>().join(" "),
            },
        })?;
        file.commit()?;
        Ok(())
    }
}

/// The longest side of a JPEG, in pixels: its header stores each side in 16 bits.
pub const JPEG_MAX_SIDE: u32 = 65_535;

/// The image formats a render is written in, each named by its extensions (case-insensitive).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG (`.png`): lossless, RGB or RGBA.
    Png,
    /// Baseline JPEG (`.jpg`, `.jpeg`): lossy, RGB, no transparency.
    Jpeg,
}

impl ImageFormat {
    /// The extensions, as listed to users.
    pub const LIST: &'static str = ".png, .jpg, .jpeg";

    /// The format named by `path`'s extension.
    ///
    /// # Errors
    /// [`RenderError::UnknownFormat`], listing the known extensions.
    pub fn from_path(path: &Path) -> Result<Self, RenderError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(ImageFormat::Png),
            Some("jpg" | "jpeg") => Ok(ImageFormat::Jpeg),
            _ => Err(RenderError::UnknownFormat {
                path: path.to_path_buf(),
            }),
        }
    }

    /// Refuses an image of `width` × `height` pixels that the format cannot hold: JPEG's
    /// sides are at most [`JPEG_MAX_SIDE`] pixels. Called where the format is chosen, before
    /// any work.
    ///
    /// # Errors
    /// [`RenderError::TooLargeForJpeg`], naming the limit and suggesting a .png.
    pub fn check_size(self, path: &Path, width: u32, height: u32) -> Result<(), RenderError> {
        if self == ImageFormat::Jpeg && width.max(height) > JPEG_MAX_SIDE {
            return Err(RenderError::TooLargeForJpeg {
                path: path.to_path_buf(),
                width,
                height,
            });
        }
        Ok(())
    }

    /// The format's name: "PNG" or "JPEG".
    pub fn name(self) -> &'static str {
        match self {
            ImageFormat::Png => "PNG",
            ImageFormat::Jpeg => "JPEG",
        }
    }

    /// Whether the format keeps an alpha channel (a transparent background).
    pub fn has_alpha(self) -> bool {
        self == ImageFormat::Png
    }
}

/// Bytes per row of a texture copy of `width` RGBA8 pixels, padded to wgpu's 256-byte
/// alignment: the one place the renderer pads rows.
pub fn padded_row_bytes(width: u32) -> u32 {
    (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// Copies `h` padded rows of `w` pixels from `src` into `image` at (`x`, `y`).
pub fn unpad_into(image: &mut Image, src: &[u8], x: u32, y: u32, w: u32, h: u32) {
    let pitch = padded_row_bytes(w) as usize;
    let row = 4 * w as usize;
    for r in 0..h as usize {
        let dst = 4 * ((y as usize + r) * image.width as usize + x as usize);
        image.rgba[dst..dst + row].copy_from_slice(&src[r * pitch..r * pitch + row]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_256_bytes_and_unpadded_in_place() {
        assert_eq!(padded_row_bytes(1), 256);
        assert_eq!(padded_row_bytes(64), 256);
        assert_eq!(padded_row_bytes(65), 512);
        let mut img = Image {
            width: 3,
            height: 2,
            rgba: vec![0; 24],
            opaque: true,
        };
        let mut src = vec![9u8; 2 * 256];
        src[..8].copy_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
        unpad_into(&mut img, &src[..], 1, 0, 2, 2);
        assert_eq!(img.pixel(1, 0), [1, 2, 3, 4]);
        assert_eq!(img.pixel(2, 0), [5, 6, 7, 8]);
        assert_eq!(img.pixel(0, 0), [0; 4]);
        assert_eq!(img.pixel(1, 1), [9; 4]);
    }

    #[test]
    fn png_round_trips_and_failed_writes_leave_no_file() {
        let img = Image {
            width: 2,
            height: 1,
            rgba: vec![255, 0, 0, 255, 0, 0, 255, 255],
            opaque: true,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        img.save_png(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let missing = dir.path().join("no").join("a.png");
        let e = img.save_png(&missing).unwrap_err().to_string();
        assert!(e.contains("create the directory first"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn jpeg_is_a_real_jpeg_and_formats_come_from_extensions() {
        let img = Image {
            width: 16,
            height: 8,
            rgba: (0..16 * 8).flat_map(|i| [i as u8, 255 - i as u8, 40, 255]).collect(),
            opaque: true,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.JPG");
        img.save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..3], [0xFF, 0xD8, 0xFF], "JPEG magic");
        let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg).unwrap();
        assert_eq!((decoded.width(), decoded.height()), (16, 8));
        assert_eq!(ImageFormat::from_path(Path::new("x.jpeg")).unwrap(), ImageFormat::Jpeg);
        assert_eq!(ImageFormat::from_path(Path::new("x.Png")).unwrap(), ImageFormat::Png);
        let e = img.save(&dir.path().join("a.gif")).unwrap_err().to_string();
        assert!(e.contains("use one of .png, .jpg, .jpeg"), "{e}");
        let clear = Image { opaque: false, ..img };
        let e = clear.save(&dir.path().join("b.jpg")).unwrap_err().to_string();
        assert!(e.contains("no transparency"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
