//! Choosing where a subcommand computes: `--backend auto|gpu|cpu` and `--adapter`.

use super::args::{BackendArg, Common};
use cand_gpu::backend::{Backend, Cpu};
use cand_gpu::gpu::{Engine, EngineOptions, GpuError};
use cand_gpu::stream::TileSource;
use cand_gpu::{Domain, Model};
use std::sync::Arc;

/// The adapter choice the options and the environment ask for.
pub fn engine_options(common: &Common) -> EngineOptions {
    match &common.adapter {
        Some(name) => EngineOptions {
            adapter: Some(name.clone()),
        },
        None => EngineOptions::from_env(),
    }
}

/// The GPU engine, or `None` where `--backend auto` finds no adapter (said in one line).
///
/// # Errors
/// With `--backend gpu`, a missing adapter is an error that names the fix; so is an
/// `--adapter` that names none of the adapters found.
pub fn engine(common: &Common) -> anyhow::Result<Option<Engine>> {
    if common.backend == BackendArg::Cpu {
        return Ok(None);
    }
    match Engine::new(&engine_options(common)) {
        Ok(e) => Ok(Some(e)),
        Err(GpuError::NoAdapter) if common.backend == BackendArg::Auto => {
            if !common.quiet {
                eprintln!("no GPU adapter found: computing on the CPU (for Mesa's lavapipe on Debian: apt-get install mesa-vulkan-drivers)");
            }
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

/// Work (samples of a grid, or atoms of a supercell) below which `--backend auto` computes on
/// the CPU without looking for a GPU at all. Starting a device costs 0.1–0.7 s (lavapipe
/// here; drivers of hardware GPUs are in the same range), while the CPU samples a 256³ grid,
/// 2²⁴ samples, in about 0.02 s (BENCHMARKS.md): below this size no GPU can win the time
/// its own start costs.
pub const AUTO_GPU_MIN_WORK: u64 = 1 << 24;

/// The engine that computes `model` (lowered) for a job of `work` samples or atoms, where
/// `--backend` asks for the GPU. `gpu` always starts it. `auto` computes on the CPU, without
/// starting a device, for a job under [`AUTO_GPU_MIN_WORK`], and where the adapter found is a
/// software one such as lavapipe, which runs on the same cores as the CPU path and measures
/// slower than it (BENCHMARKS.md); the adapters are enumerated for that, not opened. Where the
/// GPU would refuse the model (its kernel limits, f32's range: what `check` notes), `auto`
/// computes on the CPU and says so; `gpu` lets the GPU's refusal stand.
pub fn compute_engine(common: &Common, model: &Model, work: u64) -> anyhow::Result<Option<Engine>> {
    if common.backend == BackendArg::Auto {
        if work < AUTO_GPU_MIN_WORK {
            if common.verbose {
                eprintln!("computing on the CPU: {work} samples or atoms are too few to repay starting a GPU (`--backend gpu` starts one anyway)");
            }
            return Ok(None);
        }
        match cand_gpu::gpu::probe(&engine_options(common)) {
            Ok(info) if info.device_type == cand_gpu::wgpu::DeviceType::Cpu => return Ok(None),
            Ok(_) => {}
            Err(GpuError::NoAdapter) => {
                if !common.quiet {
                    eprintln!("no GPU adapter found: computing on the CPU (for Mesa's lavapipe on Debian: apt-get install mesa-vulkan-drivers)");
                }
                return Ok(None);
            }
            Err(e) => return Err(e.into()),
        }
        if let Err(e) = cand_gpu::gpu::check_portable(&model.field(), &model.surfaces) {
            if !common.quiet {
                eprintln!("computing on the CPU: {e}");
            }
            return Ok(None);
        }
    }
    engine(common)
}

/// The backend `--backend` picks for a job of `work` samples or atoms of `model` (lowered),
/// by the rule of [`compute_engine`]: the GPU engine, or the CPU reference.
pub fn backend(common: &Common, model: &Model, work: u64) -> anyhow::Result<Arc<dyn Backend>> {
    Ok(match compute_engine(common, model, work)? {
        Some(engine) => Arc::new(engine),
        None => Arc::new(Cpu),
    })
}

/// The sampler `--backend` picks for `model` over `domain`, and the name of what runs it.
pub fn evaluator(common: &Common, model: &Model, domain: Domain) -> anyhow::Result<(Box<dyn TileSource>, String)> {
    // Convolutions become cosine sums first, so that every backend samples cosine sums only.
    let model = &cand_gpu::spectral::lower(model)?;
    let backend = backend(common, model, domain.len())?;
    Ok((
        backend.sampler(&model.field(), &model.surfaces, domain)?,
        backend.name(),
    ))
}
