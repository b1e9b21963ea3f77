//! [`GpuField`]: a field kept on the device, filled by
//! [`GpuEvaluator::eval_to_field`](super::GpuEvaluator::eval_to_field) and read back on demand.

use rayon::prelude::*;

use super::engine::{lock, Engine};
use super::error::GpuError;
use super::readback::read_mapped;
use crate::grid::{Domain, Tile};

/// A field kept on the device: the samples of a whole domain in one buffer, in C order with
/// each (i, j) row padded to [`GpuField::row_pitch`] values (a multiple of 4).
pub struct GpuField {
    pub(super) engine: Engine,
    pub(super) buffer: wgpu::Buffer,
    pub(super) domain: Domain,
}

impl std::fmt::Debug for GpuField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuField")
            .field("domain", &self.domain)
            .field("row_pitch", &self.row_pitch())
            .field("bytes", &self.buffer.size())
            .finish_non_exhaustive()
    }
}

impl GpuField {
    /// An unfilled field for `domain` (see
    /// [`GpuEvaluator::eval_to_field`](super::GpuEvaluator::eval_to_field)).
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when it exceeds the device's buffer size, device errors.
    pub fn new(engine: &Engine, domain: Domain) -> Result<GpuField, GpuError> {
        let inner = &engine.inner;
        let s = domain.shape();
        let bytes = s[0] * s[1] * s[2].div_ceil(4) * 16;
        if bytes > inner.config.max_buffer {
            return Err(GpuError::TooLarge {
                what: format!("a field of {}×{}×{} samples kept on the device", s[0], s[1], s[2]),
                bytes,
                limit: inner.config.max_buffer,
                kind: "buffer",
            });
        }
        let buffer = inner.scoped("allocating a field on the device", bytes, || {
            inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu field"),
                size: bytes.max(16),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        Ok(GpuField {
            engine: engine.clone(),
            buffer,
            domain,
        })
    }

    /// The buffer: `f32` samples, sample (i, j, k) at `(i · ny + j) · row_pitch + k`.
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    /// The domain the field samples.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// Values per (i, j) row in the buffer: the domain's z size rounded up to a multiple of 4.
    pub fn row_pitch(&self) -> u64 {
        self.domain.shape()[2].div_ceil(4) * 4
    }

    pub(super) fn layer_bytes(&self) -> u64 {
        self.domain.shape()[1] * self.row_pitch() * 4
    }

    /// Reads the field back, dense in C order (padding dropped).
    ///
    /// # Errors
    /// Device errors as values; [`GpuError::OutOfMemory`] for host memory.
    pub fn read(&self) -> Result<Vec<f32>, GpuError> {
        let inner = &self.engine.inner;
        let s = self.domain.shape();
        let n = usize::try_from(self.domain.len()).map_err(|_| GpuError::OutOfMemory {
            what: "host memory for the field".into(),
            bytes: u64::MAX,
        })?;
        let mut out = Vec::new();
        out.try_reserve_exact(n).map_err(|_| GpuError::OutOfMemory {
            what: "host memory for the field".into(),
            bytes: n as u64 * 4,
        })?;
        out.resize(n, 0.0);
        let layer = self.layer_bytes();
        let per_chunk = (inner.config.stream_cap() / layer.max(1)).max(1);
        let full = self.domain.full_tile();
        let mut scratch = lock(&inner.scratch);
        let mut x = 0;
        while x < s[0] {
            let nx = per_chunk.min(s[0] - x);
            let bytes = nx * layer;
            let what = format!("reading back layers {x}..{} of a device field", x + nx);
            let staging = inner.scoped(&what, bytes, || {
                let staging = scratch.staging[0].get(
                    &inner.device,
                    "cand-gpu readback staging",
                    wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    bytes,
                );
                let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("cand-gpu field readback"),
                });
                encoder.copy_buffer_to_buffer(&self.buffer, x * layer, &staging, 0, bytes);
                (staging.clone(), inner.queue.submit([encoder.finish()]))
            })?;
            let piece = Tile {
                start: [x, 0, 0],
                size: [nx, s[1], s[2]],
            };
            read_mapped(inner, &staging.0, bytes, staging.1, &what, |b| {
                let src: &[f32] = bytemuck::try_cast_slice(b).map_err(|e| GpuError::Readback {
                    what: what.clone(),
                    bytes,
                    message: format!("mapped memory is not f32-aligned: {e}"),
                })?;
                scatter(src, self.row_pitch() as usize, &piece, &full, &mut out);
                Ok::<(), GpuError>(())
            })??;
            x += nx;
        }
        Ok(out)
    }
}

/// Copies the rows of `piece` (from `src`, `pitch` values per row) into their place in `dst`,
/// which holds the values of `tile` in C order. Layers are copied in parallel.
pub(super) fn scatter(src: &[f32], pitch: usize, piece: &Tile, tile: &Tile, dst: &mut [f32]) {
    let [_, dy, dz] = tile.size.map(|n| n as usize);
    let o = [0, 1, 2].map(|a| (piece.start[a] - tile.start[a]) as usize);
    let [sx, sy, sz] = piece.size.map(|n| n as usize);
    let layer = dy * dz;
    let region = &mut dst[o[0] * layer..(o[0] + sx) * layer];
    let min_layers = (1 << 16) / layer.max(1) + 1;
    region
        .par_chunks_mut(layer)
        .with_min_len(min_layers)
        .enumerate()
        .for_each(|(i, d)| {
            for j in 0..sy {
                let s = &src[(i * sy + j) * pitch..][..sz];
                d[(o[1] + j) * dz + o[2]..][..sz].copy_from_slice(s);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scatter_places_pieces_and_drops_padding() {
        let tile = Tile {
            start: [1, 2, 3],
            size: [2, 3, 5],
        };
        let mut dst = vec![f32::NAN; 30];
        // Pieces: a split in y and in z, each with rows padded to 8 values.
        let pieces = [
            Tile {
                start: [1, 2, 3],
                size: [2, 2, 5],
            },
            Tile {
                start: [1, 4, 3],
                size: [2, 1, 3],
            },
            Tile {
                start: [1, 4, 6],
                size: [2, 1, 2],
            },
        ];
        for p in &pieces {
            let mut src = Vec::new();
            for i in 0..p.size[0] {
                for j in 0..p.size[1] {
                    for k in 0..8 {
                        let g = [p.start[0] + i, p.start[1] + j, p.start[2] + k];
                        src.push(if k < p.size[2] {
                            (g[0] * 100 + g[1] * 10 + g[2]) as f32
                        } else {
                            -1.0
                        });
                    }
                }
            }
            scatter(&src, 8, p, &tile, &mut dst);
        }
        for i in 0..2 {
            for j in 0..3 {
                for k in 0..5 {
                    let want = ((1 + i) * 100 + (2 + j) * 10 + 3 + k) as f32;
                    assert_eq!(dst[tile.local_offset(i, j, k)], want);
                }
            }
        }
    }
}
