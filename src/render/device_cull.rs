//! The hardware form of culling ([`crate::gpu::KernelForm::Hardware`]): the same layers, blocks
//! and occlusion boxes as the software form ([`super::culling`]), with the decision made on
//! the device. Every layer's pass is recorded up front into one encoder; after each pass the
//! occlusion queries are resolved into a device buffer, and a small kernel
//! (`wgsl/render_cull_args.wgsl`) writes the instance counts of the next layer's indirect
//! draws, zero for the blocks whose boxes showed no sample. Nothing is read back between
//! layers, so a GPU never waits for the host in the middle of a frame.
//!
//! Why indirect draws fed by the queries, rather than a depth pre-pass: a pre-pass still
//! rasterises every atom of the lattice (a million impostors for a few thousand visible
//! ones), while the queries keep the software form's work bound; and the queries' results
//! already live on the device, so consuming them there needs no new kind of test, no
//! fragment-stage storage writes and no early-depth feature. The picture is the same as the
//! software form's, block for block: a block is drawn exactly when its box had a visible
//! sample after the layer before it. Layers past the one whose remaining box is hidden are
//! still recorded (their draws have no instances), since only the host could stop early.

use super::culling::Culling;
use super::error::RenderError;
use super::passes::{PassDraws, DRAW_ARGS_BYTES};
use super::plan::Block;
use super::renderer::Renderer;
use super::uniforms;
use super::upload::GpuScene;
use crate::gpu::{GpuError, KernelForm};

/// The kernel that turns resolved queries into instance counts.
pub const CULL_ARGS: &str = include_str!("../../wgsl/render_cull_args.wgsl");

/// Lanes per workgroup of the kernel (its `@workgroup_size`).
const CULL_ARGS_WG: u32 = 64;

/// [`DevicePlan::query_of`] for a block past the queries' limit: it is drawn when the box of
/// everything not yet drawn is visible (the kernel's `NONE`).
const NONE: u32 = u32::MAX;

/// Bytes of one layer's entry in the kernel's uniform (WGSL `struct Layer`).
const LAYER_BYTES: u64 = 16;

/// One tested layer: its occlusion boxes (drawn in the pass before it) and its blocks.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct LayerPlan {
    /// The uniform of each occlusion box, query `i` for box `i`; box 0 holds every cell not
    /// yet drawn.
    pub(super) queries: Vec<usize>,
    /// The layer's blocks: their uniform and their slot of draw arguments.
    pub(super) blocks: Vec<(usize, u32)>,
    /// The first of the layer's slots (they are consecutive).
    pub(super) slot0: u32,
}

/// Every pass of one tile for the hardware form, as plain data.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct DevicePlan {
    /// Block uniforms: the first layer's blocks, then each tested layer's boxes and blocks
    /// (a block's box and its draw share one), then the lines' block.
    pub(super) uniforms: Vec<uniforms::Block>,
    /// The first layer, drawn outright.
    pub(super) first: Vec<(usize, Block)>,
    /// The tested layers, in order.
    pub(super) layers: Vec<LayerPlan>,
    /// Per slot: `DrawIndirectArgs` of its atoms and of its bonds, with full instance counts.
    pub(super) args: Vec<[u32; 8]>,
    /// Per slot: the query that decides it, or [`NONE`].
    pub(super) query_of: Vec<u32>,
    /// The index of the lines' uniform.
    pub(super) lines: usize,
}

impl DevicePlan {
    /// The passes of `cull`, with the lines' block if the scene has lines.
    pub(super) fn new(cull: &Culling, lines: Option<u32>) -> DevicePlan {
        let mut uniforms = Vec::new();
        let push = |u: &mut Vec<uniforms::Block>, b: Block| {
            u.push(cull.uniform(b));
            u.len() - 1
        };
        let first = cull
            .first_layer()
            .into_iter()
            .map(|b| (push(&mut uniforms, b), b))
            .collect();
        let (mut layers, mut args, mut query_of) = (Vec::new(), Vec::new(), Vec::new());
        for pass in 0.. {
            let (tested, untested) = cull.queries_after(pass);
            if tested.is_empty() {
                break;
            }
            let slot0 = args.len() as u32;
            let mut queries = Vec::with_capacity(tested.len());
            let mut blocks = Vec::with_capacity(tested.len() + untested.len() - 1);
            for (q, &b) in tested.iter().enumerate() {
                let u = push(&mut uniforms, b);
                queries.push(u);
                // Box 0 is the rest of the lattice, tested but never drawn itself.
                if q > 0 {
                    blocks.push((u, b, q as u32));
                }
            }
            for &b in &untested {
                blocks.push((push(&mut uniforms, b), b, NONE));
            }
            let blocks = blocks
                .into_iter()
                .map(|(u, b, q)| {
                    let cells = b.cells();
                    args.push([
                        4,
                        (cells * cull.sites as u64) as u32,
                        0,
                        0,
                        36,
                        (cells * cull.bonds as u64) as u32,
                        0,
                        0,
                    ]);
                    query_of.push(q);
                    (u, args.len() as u32 - 1)
                })
                .collect();
            layers.push(LayerPlan { queries, blocks, slot0 });
        }
        let lines_at = uniforms.len();
        if let Some(balls) = lines {
            uniforms.push(uniforms::line_block(balls));
        }
        DevicePlan {
            uniforms,
            first,
            layers,
            args,
            query_of,
            lines: lines_at,
        }
    }
}

/// The compiled kernel and its layout, made on first use.
pub(super) struct CullArgs {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl CullArgs {
    fn new(engine: &crate::gpu::Engine) -> Result<CullArgs, GpuError> {
        crate::gpu::shaders::validate("wgsl/render_cull_args.wgsl", CULL_ARGS)?;
        let device = engine.device();
        engine
            .inner
            .scoped("compiling the culling kernel", CULL_ARGS.len() as u64, || {
                let buffer = |binding, ty, dynamic| wgpu::BindGroupLayoutEntry {
                    binding,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty,
                        has_dynamic_offset: dynamic,
                        min_binding_size: None,
                    },
                    count: None,
                };
                let read = wgpu::BufferBindingType::Storage { read_only: true };
                let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some("cand-gpu render culling kernel layout"),
                    entries: &[
                        buffer(0, wgpu::BufferBindingType::Uniform, true),
                        buffer(1, read, false),
                        buffer(2, read, false),
                        buffer(3, wgpu::BufferBindingType::Storage { read_only: false }, false),
                    ],
                });
                let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("cand-gpu render culling kernel pipeline layout"),
                    bind_group_layouts: &[Some(&layout)],
                    immediate_size: 0,
                });
                let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("wgsl/render_cull_args.wgsl"),
                    source: wgpu::ShaderSource::Wgsl(CULL_ARGS.into()),
                });
                let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("cand-gpu render culling kernel"),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some("cull_args"),
                    compilation_options: Default::default(),
                    cache: None,
                });
                CullArgs { pipeline, layout }
            })
    }
}

impl Renderer {
    /// Whether this renderer culls on the device: the engine's kernels are in the hardware
    /// form. Every adapter the engine takes runs compute shaders, and with them indirect
    /// draws (OpenGL ES 3.1 and desktop OpenGL 4.3 have both); where OpenGL lacks query
    /// buffers, the driver resolves the queries with a wait of its own, still without a
    /// read-back to the host.
    pub(super) fn culls_on_device(&self) -> bool {
        self.engine.kernel_config().form == KernelForm::Hardware
    }

    /// Every geometry pass of a tile in the hardware form, in one submission: returns the
    /// passes recorded and the atoms drawn, counted when `count` asks for it (one read-back
    /// after the last pass, not one per layer), else those the passes may draw.
    pub(super) fn geometry_on_device(
        &mut self,
        p: usize,
        scene: &GpuScene,
        cull: &Culling,
        background: wgpu::Color,
        count: bool,
    ) -> Result<(u32, u64), RenderError> {
        use wgpu::util::DeviceExt;
        if self.cull_args.is_none() {
            self.cull_args = Some(CullArgs::new(&self.engine)?);
        }
        let plan = DevicePlan::new(cull, scene.lines.as_ref().map(|l| l.ball_count));
        let blocks = self.block_buffer(plan.uniforms.len())?;
        let stride = self.block_stride as usize;
        let mut bytes = vec![0u8; stride * plan.uniforms.len().max(1)];
        for (i, u) in plan.uniforms.iter().enumerate() {
            bytes[i * stride..][..std::mem::size_of::<uniforms::Block>()].copy_from_slice(bytemuck::bytes_of(u));
        }
        let bind = self.bind_group(scene, &blocks);
        let line_bind = scene
            .lines
            .as_ref()
            .map(|l| self.bind_group_of(&l.frame, &blocks, &l.balls, &l.segments, scene));
        let kernel = self.cull_args.as_ref().expect("compiled above");
        let inner = &self.engine.inner;
        let align = (inner.limits.min_uniform_buffer_offset_alignment as u64).max(LAYER_BYTES);
        let what = format!(
            "drawing {} layers of a lattice with culling on the device",
            plan.layers.len() + 1
        );
        let args_bytes = (plan.args.len().max(1) * 32) as u64;
        let (args, staging, submission) = inner.scoped(&what, bytes.len() as u64 + args_bytes, || {
            inner.queue.write_buffer(&blocks, 0, &bytes);
            let init = |label, contents: &[u8], usage| {
                inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
            };
            let mut layer_bytes = vec![0u8; (align * plan.layers.len().max(1) as u64) as usize];
            for (k, l) in plan.layers.iter().enumerate() {
                let entry = [l.slot0, l.blocks.len() as u32, 0, 0];
                layer_bytes[k * align as usize..][..LAYER_BYTES as usize].copy_from_slice(bytemuck::bytes_of(&entry));
            }
            let layer_params = init(
                "cand-gpu render culling layers",
                &layer_bytes,
                wgpu::BufferUsages::UNIFORM,
            );
            let mut slots: Vec<u32> = plan.args.iter().flatten().copied().collect();
            let mut query_of = plan.query_of.clone();
            // Buffers of at least one record, for a lattice whose layers have no blocks.
            slots.resize(slots.len().max(8), 0);
            query_of.resize(query_of.len().max(1), NONE);
            let args = init(
                "cand-gpu render culling draw arguments",
                bytemuck::cast_slice(&slots),
                wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            );
            let query_of = init(
                "cand-gpu render culling queries per block",
                bytemuck::cast_slice(&query_of),
                wgpu::BufferUsages::STORAGE,
            );
            let kernel_bind = inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu render culling kernel bind group"),
                layout: &kernel.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &layer_params,
                            offset: 0,
                            size: wgpu::BufferSize::new(LAYER_BYTES),
                        }),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: self.queries.resolve.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: query_of.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: args.as_entire_binding(),
                    },
                ],
            });
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu render geometry (culling on the device)"),
            });
            for k in 0..=plan.layers.len() {
                let queries = plan.layers.get(k).map_or(&[][..], |l| &l.queries[..]);
                let d = if k == 0 {
                    PassDraws {
                        first: true,
                        direct: &plan.first,
                        indirect: &[],
                        queries,
                        lines: plan.lines,
                    }
                } else {
                    PassDraws {
                        first: false,
                        direct: &[],
                        indirect: &plan.layers[k - 1].blocks,
                        queries,
                        lines: plan.lines,
                    }
                };
                self.record_geometry(
                    &mut encoder,
                    p,
                    scene,
                    cull,
                    (&bind, line_bind.as_ref()),
                    &d,
                    background,
                    Some(&args),
                );
                let Some(layer) = plan.layers.get(k) else {
                    continue;
                };
                encoder.resolve_query_set(&self.queries.set, 0..queries.len() as u32, &self.queries.resolve, 0);
                if layer.blocks.is_empty() {
                    continue;
                }
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("cand-gpu render culling kernel pass"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&kernel.pipeline);
                pass.set_bind_group(0, &kernel_bind, &[(k as u64 * align) as u32]);
                pass.dispatch_workgroups((layer.blocks.len() as u32).div_ceil(CULL_ARGS_WG), 1, 1);
            }
            let staging = count.then(|| {
                let staging = inner.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cand-gpu render culling draw arguments readback"),
                    size: args.size(),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                encoder.copy_buffer_to_buffer(&args, 0, &staging, 0, args.size());
                staging
            });
            (args, staging, inner.queue.submit([encoder.finish()]))
        })?;
        let passes = plan.layers.len() as u32 + 1;
        let first: u64 = plan.first.iter().map(|(_, b)| b.cells() * cull.sites as u64).sum();
        let Some(staging) = staging else {
            // Not counted: every atom the passes may draw.
            let scheduled: u64 = plan.args.iter().map(|a| a[1] as u64).sum();
            return Ok((passes, first + scheduled));
        };
        let drawn = crate::gpu::readback::read_mapped(
            inner,
            &staging,
            args.size(),
            submission,
            "reading the culling's draw arguments",
            |b| {
                let words: Vec<u32> = bytemuck::pod_collect_to_vec(b);
                // The atoms' instance count of each slot the plan has.
                words
                    .chunks_exact(8)
                    .take(plan.args.len())
                    .map(|a| a[1] as u64)
                    .sum::<u64>()
            },
        )?;
        debug_assert_eq!(DRAW_ARGS_BYTES * 2, 32);
        Ok((passes, first + drawn))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_validates() {
        crate::gpu::shaders::validate("wgsl/render_cull_args.wgsl", CULL_ARGS).unwrap();
    }
}
