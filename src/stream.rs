//! Streaming a field from an evaluator into a sink, tile by tile, so memory stays bounded by
//! the tile. The next tile is computed while the last one is written.

use crate::field::FieldSink;
use crate::grid::{Domain, Tile, TilePlan};
use crate::Error;
use std::sync::mpsc;

/// Anything that samples a field tile by tile: the CPU reference and the GPU engine.
pub trait TileSource: Sync {
    /// The domain being sampled.
    fn domain(&self) -> Domain;
    /// Samples `tile` into `out` (C order, `tile.len()` values).
    ///
    /// # Errors
    /// When the tile cannot be evaluated (a device error, a wrong output size).
    fn eval_tile(&self, tile: &Tile, out: &mut [f32]) -> Result<(), Error>;
}

impl TileSource for crate::cpu::Evaluator {
    fn domain(&self) -> Domain {
        crate::cpu::Evaluator::domain(self)
    }

    fn eval_tile(&self, tile: &Tile, out: &mut [f32]) -> Result<(), Error> {
        crate::cpu::Evaluator::eval_tile(self, tile, out).map_err(Error::from)
    }
}

impl TileSource for crate::gpu::GpuEvaluator {
    fn domain(&self) -> Domain {
        crate::gpu::GpuEvaluator::domain(self)
    }

    fn eval_tile(&self, tile: &Tile, out: &mut [f32]) -> Result<(), Error> {
        crate::gpu::GpuEvaluator::eval_tile(self, tile, out).map_err(Error::from)
    }
}

/// Samples the whole domain of `source` into `sink` in tiles of at most `max_samples`
/// samples, cut the way the sink wants them. `progress(done, total)` is called after each
/// tile is written. The sink is finished (its file renamed into place) only on success.
///
/// # Errors
/// The first evaluation or write error; the sink is then dropped and its file removed.
pub fn stream(
    source: &dyn TileSource,
    sink: Box<dyn FieldSink>,
    max_samples: u64,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(), Error> {
    let plan = TilePlan::new(source.domain(), max_samples, sink.slab_axis());
    stream_tiles(source, sink, &plan.tiles, progress)
}

/// Samples `tiles` of the domain of `source` into `sink`, as [`stream`] does for a whole plan:
/// for a sink that writes part of a field ([`crate::field::zarr`]), which takes just the
/// tiles it expects.
///
/// # Errors
/// As [`stream`].
pub fn stream_tiles(
    source: &dyn TileSource,
    mut sink: Box<dyn FieldSink>,
    tiles: &[Tile],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(), Error> {
    let total: u64 = tiles.iter().map(Tile::len).sum();
    let (to_writer, from_eval) = mpsc::sync_channel::<(Tile, Vec<f32>)>(1);
    let (to_eval, spare) = mpsc::channel::<Vec<f32>>();
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || -> Result<(Box<dyn FieldSink>, u64), Error> {
            // Non-finite samples are counted on the host, where both backends' samples arrive,
            // here beside the write so that the count overlaps the next tile's evaluation;
            // after the first, tiles are still counted but no longer written.
            let mut non_finite = 0u64;
            for (tile, values) in from_eval {
                non_finite += count_non_finite(&values);
                if non_finite == 0 {
                    sink.write_tile(&tile, &values)?;
                }
                // The evaluator may be gone after an error; a lost buffer is fine then.
                let _ = to_eval.send(values);
            }
            Ok((sink, non_finite))
        });
        let mut done = 0;
        let mut eval_result = Ok(());
        for tile in tiles {
            let mut buf = spare.try_recv().unwrap_or_default();
            buf.resize(tile.len() as usize, 0.0);
            if let Err(e) = source.eval_tile(tile, &mut buf) {
                eval_result = Err(e);
                break;
            }
            if to_writer.send((*tile, buf)).is_err() {
                break; // the writer failed; its error is reported below
            }
            done += tile.len();
            progress(done.min(total), total);
        }
        drop(to_writer);
        let (sink, non_finite) = writer
            .join()
            .map_err(|_| Error::Internal("the writer thread panicked".into()))??;
        eval_result?;
        if non_finite > 0 {
            // The sink is dropped unfinished: its temporary file goes with it.
            return Err(Error::NonFinite {
                count: non_finite,
                total,
            });
        }
        sink.finish()?;
        Ok(())
    })
}

pub use crate::cpu::count_non_finite;

#[cfg(test)]
mod tests {
    use super::count_non_finite;

    #[test]
    fn non_finite_samples_are_counted_by_their_bits() {
        // Every class of f32 (zeros, subnormals, normals, ±∞, quiet and signalling NaNs)
        // from pseudo-random bit patterns, across chunk boundaries.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut values: Vec<f32> = (0..(1 << 20) + 4099)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                f32::from_bits(x as u32)
            })
            .collect();
        values.extend([
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -0.0,
            f32::MIN_POSITIVE / 2.0,
            f32::MAX,
        ]);
        let expected = values.iter().filter(|v| !v.is_finite()).count() as u64;
        assert!(expected > 3, "the patterns hold non-finite values");
        assert_eq!(count_non_finite(&values), expected);
        assert_eq!(count_non_finite(&[]), 0);
    }
}
