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
    mut sink: Box<dyn FieldSink>,
    max_samples: u64,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(), Error> {
    let plan = TilePlan::new(source.domain(), max_samples, sink.slab_axis());
    let total = plan.domain.len();
    let (to_writer, from_eval) = mpsc::sync_channel::<(Tile, Vec<f32>)>(1);
    let (to_eval, spare) = mpsc::channel::<Vec<f32>>();
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || -> Result<Box<dyn FieldSink>, Error> {
            for (tile, values) in from_eval {
                sink.write_tile(&tile, &values)?;
                // The evaluator may be gone after an error; a lost buffer is fine then.
                let _ = to_eval.send(values);
            }
            Ok(sink)
        });
        let mut done = 0;
        let mut eval_result = Ok(());
        // Non-finite samples are counted on the host, where both backends' samples arrive;
        // after the first, tiles are still sampled (to count them all) but no longer written.
        let mut non_finite = 0u64;
        for tile in &plan.tiles {
            let mut buf = spare.try_recv().unwrap_or_default();
            buf.resize(tile.len() as usize, 0.0);
            if let Err(e) = source.eval_tile(tile, &mut buf) {
                eval_result = Err(e);
                break;
            }
            non_finite += count_non_finite(&buf);
            if non_finite == 0 && to_writer.send((*tile, buf)).is_err() {
                break; // the writer failed; its error is reported below
            }
            done += tile.len();
            progress(done.min(total), total);
        }
        drop(to_writer);
        let sink = writer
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

/// The samples of `values` that are ±∞ or NaN.
pub fn count_non_finite(values: &[f32]) -> u64 {
    values.iter().filter(|v| !v.is_finite()).count() as u64
}
