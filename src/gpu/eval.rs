//! [`GpuEvaluator`]: a model's field sampled on the device, tile by tile, streamed to host
//! memory or kept on the device as a [`GpuField`].
//!
//! Per tile the host computes the row coefficients and the z table (`tables.rs`) and one
//! uniform entry per dispatch; the kernel combines them with two multiply-adds per sample and
//! |kz| group. Tiles too big for one binding are split ([`super::plan::stream_tiles`]) and
//! double-buffered: while the host copies tile n out of its mapped buffer, the device
//! computes tile n + 1 into the other one. Buffers grow and are reused across calls.

use super::codegen::{self, Program};
use super::engine::{lock, Engine, Inner};
use super::error::GpuError;
use super::field::{scatter, GpuField};
use super::layout::Dispatch;
use super::plan::{self, TileLayout, DISPATCH_STRIDE};
use super::pool::Scratch;
use super::readback::read_mapped;
use super::tables;
use crate::grid::{Domain, Tile};
use crate::model::{Expr, PeriodicSurface};

/// Where a tile's samples go.
enum Target<'a> {
    /// Scratch output slot 0 or 1, to be read back.
    Slot(usize),
    /// A window of a device field starting at this byte offset.
    Field(&'a wgpu::Buffer, u64),
}

/// A submitted tile waiting to be read back.
struct InFlight {
    slot: usize,
    tile: Tile,
    bytes: u64,
    pitch: usize,
    submission: wgpu::SubmissionIndex,
}

/// A model's field ready to be sampled on the GPU over one domain.
///
/// # Numerics
/// The device computes in f32 from tables computed in f64 and rounded once (phases come from
/// integer sample indices, so no error accumulates across a domain). The tests hold, at every
/// sample, |gpu − cpu| ≤ 1e-5 · M with M = [`Expr::magnitude`]`(surfaces, extent)` and
/// `extent` the domain's size in cell units. Where M is infinite — a division, a negative
/// power — that bound says nothing; the tests then propagate f32 rounding through the tree at
/// each sample (relative error 1e-5 at the surfaces, 1e-6 per operation, first order) and hold
/// the GPU to that, skipping samples where a denominator is within its own error of zero.
/// A positive power x^n multiplies the relative error by up to n, so for large n the bound
/// 1e-5 · M holds only while n · 1e-7 ≪ 1e-5.
pub struct GpuEvaluator {
    engine: Engine,
    domain: Domain,
    program: Program,
    pipeline: wgpu::ComputePipeline,
    params: wgpu::Buffer,
}

impl std::fmt::Debug for GpuEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuEvaluator")
            .field("engine", &self.engine)
            .field("domain", &self.domain)
            .field("slots", &self.program.slots)
            .finish_non_exhaustive()
    }
}

impl Engine {
    /// Prepares `expr` over `surfaces` for sampling `domain` on this device. The kernel is
    /// compiled once per model *structure* and cached; the numbers go to a uniform buffer.
    ///
    /// # Errors
    /// [`GpuError::Model`] for a convolution or a malformed expression, [`GpuError::Codegen`]
    /// if the generated WGSL does not validate, device errors as [`GpuError`] values.
    pub fn evaluator(
        &self,
        expr: &Expr,
        surfaces: &[PeriodicSurface],
        domain: Domain,
    ) -> Result<GpuEvaluator, GpuError> {
        GpuEvaluator::new(self.clone(), expr, surfaces, domain)
    }
}

impl GpuEvaluator {
    pub(crate) fn new(
        engine: Engine,
        expr: &Expr,
        surfaces: &[PeriodicSurface],
        domain: Domain,
    ) -> Result<Self, GpuError> {
        let inner = &engine.inner;
        let program = codegen::generate(expr, surfaces, &inner.config)?;
        // After `generate`, which checks the surfaces named: coordinates run over the
        // domain's cells (cell units).
        let extent = domain.cells.iter().copied().max().unwrap_or(1) as f64;
        codegen::check_range(expr, surfaces, extent)?;
        let pipeline = inner.pipeline(&program.source)?;
        let mut numbers = program.params.clone();
        numbers.resize(numbers.len().max(1).next_multiple_of(4), 0.0);
        let params = inner.scoped("uploading the model's numbers", numbers.len() as u64 * 4, || {
            let b = inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu model numbers"),
                size: numbers.len() as u64 * 4,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            inner.queue.write_buffer(&b, 0, bytemuck::cast_slice(&numbers));
            b
        })?;
        Ok(GpuEvaluator {
            engine,
            domain,
            program,
            pipeline,
            params,
        })
    }

    /// The domain this evaluator samples.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// The engine it runs on.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The generated kernel (WGSL), for diagnostics.
    pub fn kernel_source(&self) -> &str {
        &self.program.source
    }

    /// Evaluates the field over `tile` into `out` (C order within the tile, k fastest), like
    /// [`crate::cpu::Evaluator::eval_tile`]. Any tile of the domain works: one too big for the
    /// device is streamed in pieces.
    ///
    /// # Errors
    /// [`GpuError::OutputSize`] when `out` does not hold `tile.len()` values,
    /// [`GpuError::TileOutside`] for a tile outside the domain, device errors as values.
    pub fn eval_tile(&self, tile: &Tile, out: &mut [f32]) -> Result<(), GpuError> {
        if out.len() as u64 != tile.len() {
            return Err(GpuError::OutputSize {
                want: tile.len(),
                got: out.len(),
            });
        }
        let shape = self.domain.shape();
        if (0..3).any(|a| tile.start[a].checked_add(tile.size[a]).is_none_or(|end| end > shape[a])) {
            return Err(GpuError::TileOutside { tile: *tile, shape });
        }
        if tile.is_empty() {
            return Ok(());
        }
        let inner = &self.engine.inner;
        let pieces = plan::stream_tiles(tile, &self.program.model, &inner.config)?;
        let mut scratch = lock(&inner.scratch);
        let mut pending: Option<InFlight> = None;
        for (n, piece) in pieces.iter().enumerate() {
            let slot = n % 2;
            let (submission, layout) = self.submit(&mut scratch, piece, Target::Slot(slot))?;
            // The device now works on this piece while we copy the previous one out.
            if let Some(p) = pending.take() {
                self.finish(&mut scratch, p, tile, out)?;
            }
            pending = Some(InFlight {
                slot,
                tile: *piece,
                bytes: layout.out_bytes,
                pitch: layout.pitch4 as usize * 4,
                submission,
            });
        }
        if let Some(p) = pending {
            self.finish(&mut scratch, p, tile, out)?;
        }
        Ok(())
    }

    /// The whole domain in C order. For tests and domains that fit in host memory.
    ///
    /// # Errors
    /// As [`GpuEvaluator::eval_tile`], and [`GpuError::OutOfMemory`] when host memory for the
    /// field cannot be had.
    pub fn eval_all(&self) -> Result<Vec<f32>, GpuError> {
        let tile = self.domain.full_tile();
        let n = usize::try_from(tile.len()).map_err(|_| GpuError::OutOfMemory {
            what: "host memory for the field".into(),
            bytes: u64::MAX,
        })?;
        let mut v = Vec::new();
        v.try_reserve_exact(n).map_err(|_| GpuError::OutOfMemory {
            what: "host memory for the field".into(),
            bytes: n as u64 * 4,
        })?;
        v.resize(n, 0.0);
        self.eval_tile(&tile, &mut v)?;
        Ok(v)
    }

    /// Records the sampling of the whole domain into `encoder`, which the caller owns, and
    /// returns the field it will hold once the caller has submitted the encoder: nothing is
    /// submitted, waited for or read back. Each call's tables live in buffers of its own
    /// (created with their contents, not written through the queue), so any number of
    /// recordings may share an encoder or be submitted in any order. Validation errors of
    /// the recorded passes surface where the caller finishes and submits the encoder.
    ///
    /// ```no_run
    /// use cand_gpu::gpu::{Engine, EngineOptions};
    /// use cand_gpu::{Domain, Expr};
    /// let engine = Engine::new(&EngineOptions::from_env())?;
    /// let gyroid = cand_gpu::model::presets::find("G").unwrap().0.surface(1);
    /// let ev = engine.evaluator(&Expr::Surface(0), &[gyroid], Domain::cube(1, 64)?)?;
    /// let mut encoder = engine.device().create_command_encoder(&Default::default());
    /// let field = ev.record_to_device(&mut encoder)?;
    /// // … record more work that reads `field.buffer()` …
    /// engine.queue().submit([encoder.finish()]);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the field does not fit one device buffer, device errors
    /// (creating the buffers) as values.
    pub fn record_to_device(&self, encoder: &mut wgpu::CommandEncoder) -> Result<GpuField, GpuError> {
        let field = GpuField::new(&self.engine, self.domain)?;
        self.record_to_field(encoder, &field)?;
        Ok(field)
    }

    /// Records the sampling of the whole domain into an existing field (reusing its buffer),
    /// as [`record_to_device`](Self::record_to_device) does.
    ///
    /// # Errors
    /// [`GpuError::Model`] when the field is for another domain or engine; as
    /// [`record_to_device`](Self::record_to_device) otherwise.
    pub fn record_to_field(&self, encoder: &mut wgpu::CommandEncoder, field: &GpuField) -> Result<(), GpuError> {
        if field.domain != self.domain || field.engine.inner.device != self.engine.inner.device {
            return Err(GpuError::model(format!(
                "the field is for {} on another or the same device, the evaluator for {}: use a field made for this evaluator",
                field.domain, self.domain
            )));
        }
        let inner = &self.engine.inner;
        let (slabs, _) = plan::device_slabs(&self.domain, &self.program.model, &inner.config)?;
        let layer = field.layer_bytes();
        let mut scratch = lock(&inner.scratch);
        inner.scoped("recording the sampling of a field", field.buffer.size(), || {
            for slab in &slabs {
                self.encode(encoder, &mut scratch, slab, &field.buffer, slab.start[0] * layer, true)?;
            }
            Ok(())
        })?
    }

    /// Evaluates the whole domain into a new [`GpuField`] that stays on the device, for later
    /// stages: [`record_to_device`](Self::record_to_device), submitted and waited for.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the field does not fit one device buffer, device errors as
    /// values.
    pub fn eval_to_device(&self) -> Result<GpuField, GpuError> {
        let field = GpuField::new(&self.engine, self.domain)?;
        self.eval_to_field(&field)?;
        Ok(field)
    }

    /// Evaluates the whole domain into an existing field (reusing its buffer):
    /// [`record_to_field`](Self::record_to_field), submitted and waited for.
    ///
    /// # Errors
    /// [`GpuError::Model`] when the field is for another domain or engine; as
    /// [`GpuEvaluator::eval_to_device`] otherwise.
    pub fn eval_to_field(&self, field: &GpuField) -> Result<(), GpuError> {
        let inner = &self.engine.inner;
        let what = "evaluating a field on the device";
        let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("cand-gpu eval encoder"),
        });
        self.record_to_field(&mut encoder, field)?;
        let submission = inner.scoped(what, field.buffer.size(), || inner.queue.submit([encoder.finish()]))?;
        inner.wait(what, Some(submission))
    }

    /// Submits the samples of planes `x .. x + n` (all of y and z) into `buffer` from byte 0,
    /// laid out as a [`GpuField`]'s layers; the returned submission writes the last of them.
    /// Planes too many for one binding go in pieces that start at bindable offsets.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when even the smallest piece does not fit a binding; device
    /// errors as values.
    pub(crate) fn submit_planes(
        &self,
        x: u64,
        n: u64,
        buffer: &wgpu::Buffer,
    ) -> Result<wgpu::SubmissionIndex, GpuError> {
        let inner = &self.engine.inner;
        let cfg = &inner.config;
        let shape = self.domain.shape();
        let layer = shape[1] * shape[2].div_ceil(4) * 16;
        let align = cfg.storage_align as u64;
        let step = align / plan::gcd(layer, align);
        let piece = |x: u64, n: u64| Tile {
            start: [x, 0, 0],
            size: [n, shape[1], shape[2]],
        };
        let mut thick = n.max(1);
        loop {
            let fits = (0..n)
                .step_by(thick as usize)
                .map(|s| TileLayout::new(piece(x + s, thick.min(n - s)), &self.program.model, cfg))
                .try_fold(true, |ok, l| {
                    Ok::<_, GpuError>(ok && l?.check(cfg, cfg.max_binding).is_ok())
                })?;
            if fits {
                break;
            }
            if thick <= step {
                TileLayout::new(piece(x, step.min(n)), &self.program.model, cfg)?.check(cfg, cfg.max_binding)?;
                return Err(GpuError::model("no slab of planes fits this device (please report it)"));
            }
            thick = (thick / 2).div_ceil(step) * step;
        }
        let mut scratch = lock(&inner.scratch);
        let mut last = None;
        for s in (0..n).step_by(thick as usize) {
            let tile = piece(x + s, thick.min(n - s));
            last = Some(self.submit(&mut scratch, &tile, Target::Field(buffer, s * layer))?.0);
        }
        last.ok_or_else(|| GpuError::model("no planes to sample (please report it)"))
    }

    /// Computes the tables of `tile`, uploads them and submits the dispatches.
    fn submit(
        &self,
        s: &mut Scratch,
        tile: &Tile,
        target: Target,
    ) -> Result<(wgpu::SubmissionIndex, TileLayout), GpuError> {
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let what = format!(
            "evaluating a tile of {}×{}×{} samples",
            tile.size[0], tile.size[1], tile.size[2]
        );
        let bytes = TileLayout::new(*tile, &self.program.model, &inner.config)?.out_bytes;
        inner.scoped(&what, bytes, || {
            let (out, offset, staging) = match target {
                Target::Slot(n) => {
                    // COPY_DST lets tests poison the buffer (Engine::poison_scratch).
                    let usage = wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_DST
                        | if inner.mappable {
                            wgpu::BufferUsages::MAP_READ
                        } else {
                            wgpu::BufferUsages::COPY_SRC
                        };
                    let out = s.out[n].get(device, "cand-gpu tile samples", usage, bytes);
                    let staging = (!inner.mappable).then(|| {
                        s.staging[n].get(
                            device,
                            "cand-gpu readback staging",
                            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                            bytes,
                        )
                    });
                    (out, 0, staging)
                }
                Target::Field(buffer, offset) => (buffer.clone(), offset, None),
            };
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu eval encoder"),
            });
            let layout = self.encode(&mut encoder, s, tile, &out, offset, false)?;
            if let Some(staging) = &staging {
                encoder.copy_buffer_to_buffer(&out, 0, staging, 0, layout.out_bytes);
            }
            Ok((inner.queue.submit([encoder.finish()]), layout))
        })?
    }

    /// Computes the tables of `tile` and records its dispatches into `encoder`, writing the
    /// samples into `out` from byte `offset`. With `own` the tables go into new buffers
    /// created with their contents, so the encoder may be submitted whenever its owner likes;
    /// otherwise into the engine's scratch through the queue (submit before the next call).
    /// Call inside an error scope.
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        s: &mut Scratch,
        tile: &Tile,
        out: &wgpu::Buffer,
        offset: u64,
        own: bool,
    ) -> Result<TileLayout, GpuError> {
        let inner: &Inner = &self.engine.inner;
        let cfg = &inner.config;
        let layout = TileLayout::new(*tile, &self.program.model, cfg)?;
        layout.check(cfg, cfg.max_binding)?;
        tables::coefficients(&self.program.model, &self.domain, &layout, &mut s.host_coef);
        tables::z_table(&self.program.model, &self.domain, &layout, &mut s.host_ez);
        s.host_dispatch.clear();
        for d in &layout.dispatches {
            let entry = Dispatch::new(d, &layout, &self.domain);
            s.host_dispatch.extend_from_slice(bytemuck::bytes_of(&entry));
            s.host_dispatch
                .resize(s.host_dispatch.len().next_multiple_of(DISPATCH_STRIDE as usize), 0);
        }
        let device = &inner.device;
        let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let coef_bytes: &[u8] = bytemuck::cast_slice(&s.host_coef);
        let ez_bytes: &[u8] = bytemuck::cast_slice(&s.host_ez);
        let (dispatch, coef, ez) = if own {
            (
                filled(device, "cand-gpu dispatch uniforms", uniform, &s.host_dispatch, 0),
                filled(
                    device,
                    "cand-gpu row coefficients",
                    uniform,
                    coef_bytes,
                    layout.coef_bytes,
                ),
                filled(device, "cand-gpu z table", storage, ez_bytes, layout.ez_bytes),
            )
        } else {
            let dispatch = s.dispatch.get(
                device,
                "cand-gpu dispatch uniforms",
                uniform,
                s.host_dispatch.len() as u64,
            );
            let coef = s
                .coef
                .get(device, "cand-gpu row coefficients", uniform, layout.coef_bytes);
            let ez = s.ez.get(device, "cand-gpu z table", storage, layout.ez_bytes);
            inner.queue.write_buffer(&dispatch, 0, &s.host_dispatch);
            inner.queue.write_buffer(&coef, 0, coef_bytes);
            inner.queue.write_buffer(&ez, 0, ez_bytes);
            (dispatch, coef, ez)
        };
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cand-gpu eval bind group"),
            layout: &inner.bind_layout,
            entries: &[
                entry(0, &dispatch, 0, std::mem::size_of::<Dispatch>() as u64),
                entry(1, &coef, 0, cfg.window_bytes()),
                entry(2, &self.params, 0, self.params.size()),
                entry(3, &ez, 0, layout.ez_bytes),
                entry(4, out, offset, layout.out_bytes),
            ],
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu eval pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        for (n, d) in layout.dispatches.iter().enumerate() {
            pass.set_bind_group(0, &bind, &[(n as u64 * DISPATCH_STRIDE) as u32, d.coef_offset as u32]);
            pass.dispatch_workgroups(d.groups[0], d.groups[1], 1);
        }
        drop(pass);
        Ok(layout)
    }

    /// Reads a submitted piece back into its place in `out` (the values of `tile`).
    fn finish(&self, s: &mut Scratch, p: InFlight, tile: &Tile, out: &mut [f32]) -> Result<(), GpuError> {
        let inner = &self.engine.inner;
        let buffer = if inner.mappable {
            s.out[p.slot].buffer.clone()
        } else {
            s.staging[p.slot].buffer.clone()
        };
        let Some(buffer) = buffer else {
            return Err(GpuError::model(
                "internal: a tile was read back before it was computed (please report it)",
            ));
        };
        let what = format!(
            "reading back a tile of {}×{}×{} samples",
            p.tile.size[0], p.tile.size[1], p.tile.size[2]
        );
        read_mapped(inner, &buffer, p.bytes, p.submission, &what, |bytes| {
            let src: &[f32] = bytemuck::try_cast_slice(bytes).map_err(|e| GpuError::Readback {
                what: what.clone(),
                bytes: p.bytes,
                message: format!("mapped memory is not f32-aligned: {e}"),
            })?;
            scatter(src, p.pitch, &p.tile, tile, out);
            Ok(())
        })?
    }
}

fn entry(binding: u32, buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer,
            offset,
            size: wgpu::BufferSize::new(size),
        }),
    }
}

/// A new buffer of at least `size` bytes (and of `contents`' length, at least 32, a multiple of
/// 4) holding `contents`, zeros after them: created with them, so no queue write is involved.
fn filled(device: &wgpu::Device, label: &str, usage: wgpu::BufferUsages, contents: &[u8], size: u64) -> wgpu::Buffer {
    use wgpu::util::DeviceExt;
    let size = size
        .max(contents.len() as u64)
        .max(32)
        .next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
    let mut bytes = Vec::with_capacity(size as usize);
    bytes.extend_from_slice(contents);
    bytes.resize(size as usize, 0);
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: &bytes,
        usage,
    })
}
