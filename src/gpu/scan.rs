//! A reusable exclusive prefix sum of `u32` on the device (`wgsl/scan.wgsl`), encoded into
//! the caller's command encoder so that counting, scanning and reading the total can share
//! one submission.
//!
//! Blocks of [`BLOCK`] values are scanned in a workgroup each; their totals form the next
//! level, scanned the same way, until one block is left, whose total is the grand total.
//! Then each level's scanned totals are added back to the level below.

use std::sync::Mutex;

use wgpu::util::DeviceExt;

use super::engine::{lock, Inner};
use super::error::GpuError;

/// Values scanned by one workgroup (`WG · ITEMS` in the kernel).
pub const BLOCK: u32 = 1024;

const SOURCE: &str = include_str!("../../wgsl/scan.wgsl");

/// The compiled scan and its grow-only level buffers.
pub struct Scanner {
    scan: wgpu::ComputePipeline,
    add: wgpu::ComputePipeline,
    levels: Mutex<Vec<wgpu::Buffer>>,
}

/// Workgroups for `blocks` blocks as a grid within the per-dimension limit.
pub(crate) fn grid(blocks: u32, max_dim: u32) -> [u32; 2] {
    let x = blocks.clamp(1, max_dim);
    [x, blocks.div_ceil(x).max(1)]
}

impl Scanner {
    /// Compiles the two kernels.
    ///
    /// # Errors
    /// [`GpuError::Codegen`] when naga rejects the source, device errors.
    pub(crate) fn new(inner: &Inner) -> Result<Self, GpuError> {
        let storage = wgpu::BufferBindingType::Storage { read_only: false };
        let mut p = inner.compute_pipelines(
            "the prefix-sum kernels",
            SOURCE,
            &[wgpu::BufferBindingType::Uniform, storage, storage],
            &["scan_blocks", "add_sums"],
        )?;
        let (add, scan) = (p.pop().expect("two pipelines"), p.pop().expect("two pipelines"));
        Ok(Scanner {
            scan,
            add,
            levels: Mutex::new(Vec::new()),
        })
    }

    /// Encodes the exclusive scan of `data[..n]` in place. Returns the buffer whose first
    /// `u32` will hold the grand total once the encoder has run. Call inside an error scope.
    pub(crate) fn encode(
        &self,
        inner: &Inner,
        encoder: &mut wgpu::CommandEncoder,
        data: &wgpu::Buffer,
        n: u32,
    ) -> wgpu::Buffer {
        let device = &inner.device;
        let max_dim = inner.limits.max_compute_workgroups_per_dimension;
        // Level sizes: n, ⌈n / BLOCK⌉, … down to one block; the last entry holds the total.
        let mut sizes = vec![n.max(1)];
        loop {
            let next = sizes[sizes.len() - 1].div_ceil(BLOCK);
            sizes.push(next);
            if next == 1 {
                break;
            }
        }
        let mut levels = lock(&self.levels);
        while levels.len() + 1 < sizes.len() {
            levels.push(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu scan level"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }));
        }
        for (l, &size) in sizes[1..].iter().enumerate() {
            let bytes = (size as u64 * 4).next_multiple_of(16);
            if levels[l].size() < bytes {
                levels[l] = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cand-gpu scan level"),
                    size: bytes,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
            }
        }
        let buffer_of = |l: usize| if l == 0 { data.clone() } else { levels[l - 1].clone() };
        let steps: Vec<(wgpu::BindGroup, [u32; 2])> = (0..sizes.len() - 1)
            .map(|l| {
                let blocks = sizes[l].div_ceil(BLOCK);
                let g = grid(blocks, max_dim);
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("cand-gpu scan level size"),
                    contents: bytemuck::cast_slice(&[sizes[l], g[0], 0, 0]),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("cand-gpu scan bind group"),
                    layout: &self.scan.get_bind_group_layout(0),
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: uniform.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: buffer_of(l).as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: buffer_of(l + 1).as_entire_binding(),
                        },
                    ],
                });
                (bind, g)
            })
            .collect();
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu scan pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.scan);
        for (bind, g) in &steps {
            pass.set_bind_group(0, bind, &[]);
            pass.dispatch_workgroups(g[0], g[1], 1);
        }
        pass.set_pipeline(&self.add);
        // Down again: the top level is one block, already exclusive; the others take its sums.
        for (bind, g) in steps.iter().rev().skip(1) {
            pass.set_bind_group(0, bind, &[]);
            pass.dispatch_workgroups(g[0], g[1], 1);
        }
        drop(pass);
        buffer_of(sizes.len() - 1)
    }
}
