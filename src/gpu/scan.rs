//! A reusable exclusive prefix sum of `u32` on the device (`wgsl/scan.wgsl`), encoded into
//! the caller's command encoder so that counting, scanning and reading the total can share
//! one submission.
//!
//! Blocks of [`BLOCK`] values are scanned in a workgroup each; their totals form the next
//! level, scanned the same way, until one block is left, whose total is the grand total.
//! Then each level's scanned totals are added back to the level below.

use std::sync::Mutex;

use super::engine::{lock, Inner};
use super::error::GpuError;
use super::kernels;
use super::pool::Grow;

/// Lanes per workgroup (the kernel's `WG`).
pub const WG: u32 = 256;

/// Values per lane (the kernel's `ITEMS`).
pub const ITEMS: u32 = 4;

/// Values scanned by one workgroup (`WG · ITEMS`, the kernel's `BLOCK`).
pub const BLOCK: u32 = WG * ITEMS;

const SOURCE: &str = include_str!("../../wgsl/scan.wgsl");

/// The kernels' source: `wgsl/scan.wgsl` after the constants it shares with Rust.
pub(crate) fn shader_source() -> String {
    kernels::source(
        &format!("const ITEMS: u32 = {ITEMS}u;\nconst BLOCK: u32 = {BLOCK}u;\n\n{SOURCE}"),
        WG,
    )
}

/// The uniform of one level (WGSL `struct Level`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Level {
    /// Values in the level.
    pub(crate) n: u32,
    /// Workgroups along x of the dispatch grid.
    pub(crate) wg_x: u32,
    /// Padding to 16 bytes.
    pub(crate) _pad0: u32,
    /// Padding to 16 bytes.
    pub(crate) _pad1: u32,
}

/// The compiled scan and its grow-only level buffers.
pub struct Scanner {
    scan: wgpu::ComputePipeline,
    add: wgpu::ComputePipeline,
    levels: Mutex<Vec<Grow>>,
}

impl Scanner {
    /// Compiles the two kernels.
    ///
    /// # Errors
    /// [`GpuError::Codegen`] when naga rejects the source, device errors.
    pub(crate) fn new(inner: &Inner) -> Result<Self, GpuError> {
        let storage = wgpu::BufferBindingType::Storage { read_only: false };
        let mut p = kernels::compile_shared(
            inner,
            "the prefix-sum kernels",
            &shader_source(),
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
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] for more blocks than one dispatch can hold.
    pub(crate) fn encode(
        &self,
        inner: &Inner,
        encoder: &mut wgpu::CommandEncoder,
        data: &wgpu::Buffer,
        n: u32,
    ) -> Result<wgpu::Buffer, GpuError> {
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
        levels.resize_with(sizes.len() - 1, Grow::default);
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let mut buffers = vec![data.clone()];
        for (level, &size) in levels.iter_mut().zip(&sizes[1..]) {
            buffers.push(level.get(device, "cand-gpu scan level", usage, size as u64 * 4));
        }
        let steps = (0..sizes.len() - 1)
            .map(|l| {
                let g = kernels::grid(sizes[l].div_ceil(BLOCK) as u64, 1, max_dim)?;
                let uniform = kernels::uniform(
                    inner,
                    "cand-gpu scan level size",
                    bytemuck::bytes_of(&Level {
                        n: sizes[l],
                        wg_x: g[0],
                        ..Level::default()
                    }),
                );
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("cand-gpu scan bind group"),
                    layout: &self.scan.get_bind_group_layout(0),
                    entries: &[
                        kernels::entry(0, &uniform, None),
                        kernels::entry(1, &buffers[l], None),
                        kernels::entry(2, &buffers[l + 1], None),
                    ],
                });
                Ok((bind, g))
            })
            .collect::<Result<Vec<_>, GpuError>>()?;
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
        Ok(buffers[sizes.len() - 1].clone())
    }
}
