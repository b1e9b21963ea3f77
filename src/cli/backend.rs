//! Choosing where a subcommand computes: `--backend auto|gpu|cpu` and `--adapter`.

use super::args::{BackendArg, Common};
use cand_gpu::gpu::{Engine, EngineOptions, GpuError, GpuEvaluator};
use cand_gpu::stream::TileSource;
use cand_gpu::{cpu, Domain, Model};

/// A tile source and the name of what runs it.
pub trait Named: TileSource {
    fn name(&self) -> String;
}

impl Named for cpu::Evaluator {
    fn name(&self) -> String {
        "the CPU".into()
    }
}

impl Named for GpuEvaluator {
    fn name(&self) -> String {
        self.engine().adapter_info().name.clone()
    }
}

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

/// The engine that computes `model` (lowered), where `--backend` asks for the GPU: `auto` uses
/// a hardware GPU when there is one; a software adapter such as lavapipe runs on the same
/// cores as the CPU path and measures slower than it (BENCHMARKS.md), so `auto` stays on the
/// CPU there (`gpu` forces it). Where the GPU would refuse the model (its kernel limits, f32's
/// range: what `check` notes), `auto` computes on the CPU and says so; `gpu` lets the GPU's
/// refusal stand.
pub fn compute_engine(common: &Common, model: &Model) -> anyhow::Result<Option<Engine>> {
    let engine = engine(common)?.filter(|e| {
        common.backend == BackendArg::Gpu || e.adapter_info().device_type != cand_gpu::wgpu::DeviceType::Cpu
    });
    if engine.is_some() && common.backend == BackendArg::Auto {
        if let Err(e) = cand_gpu::gpu::codegen::check_portable(&model.field(), &model.surfaces) {
            if !common.quiet {
                eprintln!("computing on the CPU: {e}");
            }
            return Ok(None);
        }
    }
    Ok(engine)
}

/// The evaluator `--backend` asks for (see [`compute_engine`]).
pub fn evaluator(common: &Common, model: &Model, domain: Domain) -> anyhow::Result<Box<dyn Named>> {
    // Convolutions become cosine sums first, so that every backend samples cosine sums only.
    let model = &cand_gpu::spectral::lower(model)?;
    match compute_engine(common, model)? {
        Some(engine) => Ok(Box::new(engine.evaluator(&model.field(), &model.surfaces, domain)?)),
        None => Ok(Box::new(cpu::Evaluator::new(&model.field(), &model.surfaces, domain)?)),
    }
}
