//! Planning, apart from execution: how a model and a tile become buffers and dispatches.
//!
//! Everything here is plain data computed from the device's limits ([`KernelConfig`]), so it is
//! unit-tested without a GPU. The executor ([`super::GpuEvaluator`]) only follows these plans.
//!
//! The kernel (`wgsl/eval.wgsl`) gives each lane `blocks` vec4s of one row (4 consecutive z
//! samples each) and walks `rows_per_workgroup` rows. Per row it reads the row's complex
//! coefficients (one per distinct |kz| of each surface) from a *uniform* window, and combines
//! them with the per-lane e^{i kz z} values it loaded once before the row loop. Uniform buffers
//! are the fast read path on every device, lavapipe included (its storage-buffer loads run one
//! lane at a time), but a uniform binding holds at most 64 KiB, so the rows of a tile are cut
//! into windows, one dispatch each.

use crate::grid::{Domain, Tile, TilePlan};
use crate::model::PeriodicSurface;

use super::error::GpuError;

/// Bytes per entry of the per-dispatch uniform array (the largest offset alignment WebGPU allows).
pub const DISPATCH_STRIDE: u64 = 256;

/// Streamed tiles stay below this many bytes of output: small enough that the host's copy of
/// one piece overlaps the device's work on the next for most of a big tile, large enough that
/// the per-piece cost (tables, dispatches, one map) stays small.
pub const STREAM_TILE_CAP: u64 = 32 << 20;

/// Row coefficients of one tile stay below this many bytes (the host computes them, and
/// uniform offsets into them are u32).
pub const COEF_CAP: u64 = 256 << 20;

/// The device facts that shape kernels and dispatches.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct KernelConfig {
    /// Lanes per workgroup: the SIMD width on CPU adapters (where bigger workgroups are run as
    /// coroutines and cost more), 64 on GPUs.
    pub workgroup: u32,
    /// vec4 blocks per lane along z: on CPU adapters each row coefficient read then serves
    /// 16 samples instead of 4.
    pub blocks: u32,
    /// vec4 entries in one uniform window (at most 64 KiB).
    pub window_vec4: u32,
    /// `min_uniform_buffer_offset_alignment`.
    pub uniform_align: u32,
    /// `min_storage_buffer_offset_alignment`.
    pub storage_align: u32,
    /// `max_storage_buffer_binding_size`.
    pub max_binding: u64,
    /// `max_buffer_size`.
    pub max_buffer: u64,
    /// `max_compute_workgroups_per_dimension`.
    pub max_groups_per_dim: u32,
    /// Threads of a CPU adapter (0 on GPUs): sets how many rows one workgroup walks.
    pub cpu_threads: u32,
    /// The shape of the marching-cubes, supercell and culling kernels (see [`KernelForm`]).
    pub form: KernelForm,
}

/// The shape of the kernels whose best form differs between CPU adapters and GPUs. Both forms
/// compute the same output, bit for bit; they differ only in how work is spread over lanes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum KernelForm {
    /// Shaped for CPU adapters such as lavapipe, which run the lanes of a workgroup one after
    /// another: one invocation walks a whole row or run of items in serial.
    #[default]
    Software,
    /// Shaped for hardware GPUs: one invocation per item across a workgroup, prefix sums and
    /// compaction on the device, coalesced stores, no host round trip between passes.
    Hardware,
}

impl KernelForm {
    /// The form for an adapter of this type: [`Software`](Self::Software) on CPU adapters,
    /// [`Hardware`](Self::Hardware) on every other, unless `CAND_KERNEL_FORM` (`software` or
    /// `hardware`) forces one.
    pub fn for_adapter(device_type: wgpu::DeviceType) -> KernelForm {
        match std::env::var("CAND_KERNEL_FORM").ok().as_deref().map(str::trim) {
            Some("software") => KernelForm::Software,
            Some("hardware") => KernelForm::Hardware,
            _ if device_type == wgpu::DeviceType::Cpu => KernelForm::Software,
            _ => KernelForm::Hardware,
        }
    }

    /// Both forms, for tests that hold them equal.
    pub const ALL: [KernelForm; 2] = [KernelForm::Software, KernelForm::Hardware];
}

impl KernelConfig {
    /// The configuration for a device with these limits.
    pub fn new(limits: &wgpu::Limits, info: &wgpu::AdapterInfo) -> Self {
        let cpu = info.device_type == wgpu::DeviceType::Cpu;
        let max_lanes = limits
            .max_compute_invocations_per_workgroup
            .min(limits.max_compute_workgroup_size_x)
            .max(1);
        let workgroup = if cpu {
            // The SIMD width (8 for lavapipe at 256 bits); guard odd reports.
            let simd = info.subgroup_max_size;
            if (4..=64).contains(&simd) && simd.is_power_of_two() {
                simd
            } else {
                8
            }
        } else {
            64
        }
        .min(max_lanes);
        let threads = if cpu {
            std::thread::available_parallelism().map_or(2, |n| n.get() as u32)
        } else {
            0
        };
        KernelConfig {
            workgroup,
            blocks: if cpu { 4 } else { 1 },
            window_vec4: (limits.max_uniform_buffer_binding_size.min(65536) as u32 / 256) * 16,
            uniform_align: limits.min_uniform_buffer_offset_alignment.max(4),
            storage_align: limits.min_storage_buffer_offset_alignment.max(4),
            max_binding: limits.max_storage_buffer_binding_size,
            max_buffer: limits.max_buffer_size,
            max_groups_per_dim: limits.max_compute_workgroups_per_dimension.max(1),
            cpu_threads: threads,
            form: KernelForm::for_adapter(info.device_type),
        }
    }

    /// vec4s of one row that one workgroup covers.
    pub fn vec4_per_workgroup(&self) -> u32 {
        self.workgroup * self.blocks
    }

    /// Bytes of one uniform window.
    pub fn window_bytes(&self) -> u64 {
        self.window_vec4 as u64 * 16
    }

    /// Most bytes one streamed tile's output may take.
    pub fn stream_cap(&self) -> u64 {
        self.max_binding.min(self.max_buffer).min(STREAM_TILE_CAP)
    }
}

pub use crate::cpu::eval::SepTerm;

/// A surface referred to by the expression, with its terms grouped by |kz| as the CPU does.
#[derive(Clone, Debug, PartialEq)]
pub struct SlotPlan {
    /// Index of the surface in the model's list.
    pub surface: usize,
    /// The surface's terms, every one (zero amplitudes included).
    pub terms: Vec<SepTerm>,
    /// Distinct |kz| values, in order of first appearance.
    pub kz: Vec<f64>,
    /// The surface's level C.
    pub level: f64,
    /// Index of this slot's first group among all groups of the model.
    pub group_base: usize,
}

impl SlotPlan {
    /// Groups the terms of `s` by |kz|. Unlike the CPU, terms of zero amplitude are kept: they
    /// add exactly zero, and keeping them keeps the group count (which the kernel is compiled
    /// for) independent of the amplitudes.
    pub fn new(surface: usize, s: &PeriodicSurface, group_base: usize) -> Self {
        let (terms, kz) = crate::cpu::eval::group_by_kz(&s.terms);
        SlotPlan {
            surface,
            terms,
            kz,
            level: s.level,
            group_base,
        }
    }
}

/// The surfaces an expression uses, each with its groups laid out in one list.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelPlan {
    /// The surfaces in the order the kernel numbers them.
    pub slots: Vec<SlotPlan>,
    /// Groups over all slots.
    pub groups: usize,
}

impl ModelPlan {
    /// Plans the surfaces `slots` (indices into `surfaces`), in that order.
    pub fn new(slots: &[usize], surfaces: &[PeriodicSurface]) -> Self {
        let mut base = 0;
        let slots = slots
            .iter()
            .map(|&s| {
                let p = SlotPlan::new(s, &surfaces[s], base);
                base += p.kz.len();
                p
            })
            .collect();
        ModelPlan { slots, groups: base }
    }

    /// vec4 entries of row coefficients per row: two groups (re, im, re, im) per vec4.
    pub fn coef_vec4_per_row(&self) -> u32 {
        self.groups.div_ceil(2) as u32
    }
}

/// One dispatch: a window of rows whose coefficients sit in one uniform window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DispatchPlan {
    /// First row of the window (tile-local row index i·ny + j).
    pub row0: u32,
    /// One past the last row of the window.
    pub row_end: u32,
    /// Rows each workgroup walks.
    pub rows_per_workgroup: u32,
    /// Workgroups along z per row block.
    pub k_blocks: u32,
    /// Workgroups dispatched along x and y (x·y ≥ the workgroups needed).
    pub groups: [u32; 2],
    /// Byte offset of the window in the coefficient buffer.
    pub coef_offset: u64,
}

/// A tile as the kernel sees it: rows of vec4s, padded to whole vec4s along z.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TileLayout {
    /// The tile, in the domain's sample indices.
    pub tile: Tile,
    /// Rows: size x · size y.
    pub rows: u32,
    /// vec4s per row in the output: ⌈size z / 4⌉.
    pub pitch4: u32,
    /// vec4 entries per group in the e^{i kz z} table: `pitch4` rounded up to whole workgroups,
    /// so the last workgroup's loads stay in bounds.
    pub ez_stride: u32,
    /// The dispatches, one per window of rows, in order.
    pub dispatches: Vec<DispatchPlan>,
    /// Bytes of output (`rows · pitch4 · 16`).
    pub out_bytes: u64,
    /// Bytes of the coefficient buffer, including the tail the last window binds.
    pub coef_bytes: u64,
    /// Bytes of the e^{i kz z} table.
    pub ez_bytes: u64,
}

/// Rows per uniform window for `vec4_per_row` coefficient vec4s per row, such that window
/// offsets are aligned.
pub fn rows_per_window(cfg: &KernelConfig, vec4_per_row: u32) -> Result<u32, GpuError> {
    if vec4_per_row == 0 {
        return Ok(u32::MAX);
    }
    let bytes_per_row = vec4_per_row as u64 * 16;
    let step = cfg.uniform_align as u64 / gcd(bytes_per_row, cfg.uniform_align as u64);
    let rows = (cfg.window_vec4 as u64 / vec4_per_row as u64) / step * step;
    if rows == 0 {
        return Err(GpuError::model(format!(
            "the model has {} distinct z frequencies over its surfaces; the GPU kernel holds at most {} \
             (one uniform window per row): use fewer or simpler surfaces, or the CPU backend",
            vec4_per_row * 2,
            cfg.window_vec4 as u64 / step * 2
        )));
    }
    Ok(rows.min(u32::MAX as u64) as u32)
}

pub(crate) fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

impl TileLayout {
    /// Lays out `tile` for a model with `model.groups` groups.
    pub fn new(tile: Tile, model: &ModelPlan, cfg: &KernelConfig) -> Result<Self, GpuError> {
        let rows64 = tile.size[0] * tile.size[1];
        let pitch4_64 = tile.size[2].div_ceil(4);
        let out_bytes = rows64 * pitch4_64 * 16;
        if rows64 > u32::MAX as u64 || pitch4_64 * rows64 > u32::MAX as u64 {
            return Err(GpuError::TooLarge {
                what: format!("tile {tile:?}"),
                bytes: out_bytes,
                limit: cfg.max_binding,
                kind: "binding",
            });
        }
        let (rows, pitch4) = (rows64 as u32, pitch4_64 as u32);
        let per_wg = cfg.vec4_per_workgroup();
        let ez_stride = pitch4.div_ceil(per_wg) * per_wg;
        let k_blocks = pitch4.div_ceil(per_wg).max(1);
        let g2 = model.coef_vec4_per_row();
        let window_rows = rows_per_window(cfg, g2)?;
        let mut dispatches = Vec::new();
        let mut row0 = 0u32;
        while row0 < rows {
            let row_end = row0.saturating_add(window_rows).min(rows);
            let n = row_end - row0;
            let rows_per_workgroup = rows_per_workgroup(cfg, n, k_blocks);
            let total = k_blocks as u64 * n.div_ceil(rows_per_workgroup) as u64;
            let gx = total.min(cfg.max_groups_per_dim as u64);
            let gy = total.div_ceil(gx);
            if gy > cfg.max_groups_per_dim as u64 {
                return Err(GpuError::TooLarge {
                    what: format!("tile {tile:?}"),
                    bytes: out_bytes,
                    limit: cfg.max_binding,
                    kind: "binding",
                });
            }
            dispatches.push(DispatchPlan {
                row0,
                row_end,
                rows_per_workgroup,
                k_blocks,
                groups: [gx as u32, gy as u32],
                coef_offset: row0 as u64 * g2 as u64 * 16,
            });
            row0 = row_end;
        }
        let coef_bytes = rows64 * g2 as u64 * 16 + cfg.window_bytes();
        let ez_bytes = (model.groups.max(1) as u64 * ez_stride as u64 * 32).max(32);
        Ok(TileLayout {
            tile,
            rows,
            pitch4,
            ez_stride,
            dispatches,
            out_bytes,
            coef_bytes,
            ez_bytes,
        })
    }

    /// Whether every buffer of this tile fits the device, and the first one that does not.
    pub fn check(&self, cfg: &KernelConfig, out_limit: u64) -> Result<(), GpuError> {
        let checks = [
            ("the tile's samples", self.out_bytes, out_limit, "binding"),
            // Dynamic offsets are u32, and the host computes these: keep them modest.
            (
                "the tile's row coefficients",
                self.coef_bytes,
                cfg.max_buffer.min(COEF_CAP),
                "buffer",
            ),
            (
                "the tile's z tables",
                self.ez_bytes,
                cfg.max_binding.min(cfg.max_buffer),
                "binding",
            ),
        ];
        for (what, bytes, limit, kind) in checks {
            if bytes > limit {
                return Err(GpuError::TooLarge {
                    what: format!("{what} ({:?})", self.tile.size),
                    bytes,
                    limit,
                    kind,
                });
            }
        }
        Ok(())
    }
}

/// Samples one workgroup computes on a CPU adapter.
const CPU_SAMPLES_PER_WORKGROUP: u32 = 65536;

/// Rows one workgroup walks. On GPUs one row per lane-block keeps thousands of workgroups in
/// flight. On CPU adapters each workgroup costs a task switch and its lanes' z-table loads
/// (storage loads, one lane at a time on lavapipe), so it walks enough rows for about 64k
/// samples, while leaving at least four workgroups per thread.
fn rows_per_workgroup(cfg: &KernelConfig, rows: u32, k_blocks: u32) -> u32 {
    if cfg.cpu_threads == 0 {
        return 1;
    }
    let target = (CPU_SAMPLES_PER_WORKGROUP / (cfg.vec4_per_workgroup() * 4)).max(1);
    let spread = (rows as u64 * k_blocks as u64 / (4 * cfg.cpu_threads as u64)).max(1);
    target.min(spread.min(u32::MAX as u64) as u32).max(1)
}

/// Splits `tile` into sub-tiles (in the coordinates of the domain) that each fit the device,
/// for streaming. Sub-tiles come in C order of their starts, slabs across x first.
pub fn stream_tiles(tile: &Tile, model: &ModelPlan, cfg: &KernelConfig) -> Result<Vec<Tile>, GpuError> {
    let cap = cfg.stream_cap();
    let whole = TileLayout::new(*tile, model, cfg)?;
    if whole.check(cfg, cap).is_ok() {
        return Ok(vec![*tile]);
    }
    // The tile's box as a domain of one sample per cell, so TilePlan can split it.
    let shape = tile.size.map(|n| n.min(u32::MAX as u64) as u32);
    let boxed = Domain {
        cells: shape,
        res: [1; 3],
    };
    // Start from the output cap and shrink until padding and tables fit too.
    let mut budget = cap / 4;
    loop {
        let plan = TilePlan::new(boxed, budget.max(1), 0);
        let mut tiles = Vec::with_capacity(plan.tiles.len());
        let mut fits = true;
        for t in &plan.tiles {
            let sub = Tile {
                start: [0, 1, 2].map(|a| tile.start[a] + t.start[a]),
                size: t.size,
            };
            let layout = TileLayout::new(sub, model, cfg)?;
            if layout.check(cfg, cap).is_err() {
                fits = false;
                break;
            }
            tiles.push(sub);
        }
        if fits {
            return Ok(tiles);
        }
        if budget <= 1 {
            // Even one sample does not fit: report the first limit that fails.
            let layout = TileLayout::new(
                Tile {
                    start: tile.start,
                    size: [1, 1, 1],
                },
                model,
                cfg,
            )?;
            layout.check(cfg, cap)?;
            return Err(GpuError::model("no tile size fits this device (please report it)"));
        }
        budget -= budget / 8 + 1;
    }
}

/// Slabs across x of the whole domain for a field kept on the device: every slab holds whole
/// layers, starts at a byte offset the device can bind, and fits one binding.
pub fn device_slabs(domain: &Domain, model: &ModelPlan, cfg: &KernelConfig) -> Result<(Vec<Tile>, u64), GpuError> {
    let shape = domain.shape();
    let pitch4 = shape[2].div_ceil(4);
    let layer = shape[1] * pitch4 * 16;
    let total = shape[0] * layer;
    if total > cfg.max_buffer {
        return Err(GpuError::TooLarge {
            what: format!(
                "a field of {}×{}×{} samples kept on the device",
                shape[0], shape[1], shape[2]
            ),
            bytes: total,
            limit: cfg.max_buffer,
            kind: "buffer",
        });
    }
    let align = cfg.storage_align as u64;
    let step = align / gcd(layer, align);
    let mut thick = (cfg.max_binding / layer) / step * step;
    if thick == 0 {
        return Err(GpuError::TooLarge {
            what: format!(
                "one x-layer ({}×{} samples) of a field kept on the device",
                shape[1], shape[2]
            ),
            bytes: layer * step,
            limit: cfg.max_binding,
            kind: "binding",
        });
    }
    loop {
        let mut tiles = Vec::new();
        let mut fits = true;
        let mut x = 0;
        while x < shape[0] {
            let n = thick.min(shape[0] - x);
            let t = Tile {
                start: [x, 0, 0],
                size: [n, shape[1], shape[2]],
            };
            if TileLayout::new(t, model, cfg)?.check(cfg, cfg.max_binding).is_err() {
                fits = false;
                break;
            }
            tiles.push(t);
            x += n;
        }
        if fits {
            return Ok((tiles, total));
        }
        if thick <= step {
            TileLayout::new(
                Tile {
                    start: [0; 3],
                    size: [step.min(shape[0]), shape[1], shape[2]],
                },
                model,
                cfg,
            )?
            .check(cfg, cfg.max_binding)?;
            return Err(GpuError::model("no slab fits this device (please report it)"));
        }
        thick = (thick / 2).div_ceil(step) * step;
    }
}

#[cfg(test)]
impl KernelConfig {
    /// The configuration `new` gives on lavapipe (2 threads), for tests without a device.
    pub(crate) fn lavapipe() -> KernelConfig {
        KernelConfig {
            workgroup: 8,
            blocks: 4,
            window_vec4: 4096,
            uniform_align: 32,
            storage_align: 32,
            max_binding: 128 << 20,
            max_buffer: (1 << 31) - 1,
            max_groups_per_dim: 65535,
            cpu_threads: 2,
            form: KernelForm::Software,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::presets;

    fn gpu() -> KernelConfig {
        KernelConfig {
            workgroup: 64,
            blocks: 1,
            uniform_align: 256,
            storage_align: 256,
            cpu_threads: 0,
            form: KernelForm::Hardware,
            ..KernelConfig::lavapipe()
        }
    }

    fn gyroid() -> ModelPlan {
        ModelPlan::new(&[0], &[presets::find("G").unwrap().0.surface(1)])
    }

    #[test]
    fn gyroid_has_two_z_groups() {
        let m = gyroid();
        assert_eq!(m.groups, 2);
        assert_eq!(m.coef_vec4_per_row(), 1);
    }

    #[test]
    fn dispatches_cover_rows_once_with_aligned_windows() {
        for cfg in [KernelConfig::lavapipe(), gpu()] {
            for size in [[1, 1, 1], [7, 5, 3], [64, 64, 64], [256, 256, 256], [3, 1000, 9]] {
                let t = Tile { start: [0; 3], size };
                let l = TileLayout::new(t, &gyroid(), &cfg).unwrap();
                let mut next = 0;
                for d in &l.dispatches {
                    assert_eq!(d.row0, next);
                    assert!(d.row_end > d.row0);
                    assert_eq!(d.coef_offset % cfg.uniform_align as u64, 0);
                    assert!(d.coef_offset + cfg.window_bytes() <= l.coef_bytes);
                    let wgs = d.k_blocks as u64 * (d.row_end - d.row0).div_ceil(d.rows_per_workgroup) as u64;
                    assert!(d.groups[0] as u64 * d.groups[1] as u64 >= wgs);
                    assert!(d.k_blocks * cfg.vec4_per_workgroup() >= l.pitch4);
                    next = d.row_end;
                }
                assert_eq!(next, l.rows);
                assert!(l.ez_stride >= l.pitch4 && l.ez_stride % cfg.vec4_per_workgroup() == 0);
            }
        }
    }

    #[test]
    fn big_tiles_stream_in_pieces_that_fit() {
        let cfg = KernelConfig::lavapipe();
        let t = Tile {
            start: [0; 3],
            size: [384, 384, 384],
        };
        let tiles = stream_tiles(&t, &gyroid(), &cfg).unwrap();
        assert!(tiles.len() >= 2);
        let samples: u64 = tiles.iter().map(|t| t.len()).sum();
        assert_eq!(samples, 384 * 384 * 384);
        for s in &tiles {
            TileLayout::new(*s, &gyroid(), &cfg)
                .unwrap()
                .check(&cfg, cfg.stream_cap())
                .unwrap();
        }
        // Odd sizes pad z to whole vec4s and still fit.
        let t = Tile {
            start: [5, 0, 1],
            size: [330, 330, 330],
        };
        for s in stream_tiles(&t, &gyroid(), &cfg).unwrap() {
            assert!(TileLayout::new(s, &gyroid(), &cfg).unwrap().out_bytes <= cfg.stream_cap());
        }
    }

    #[test]
    fn device_slabs_are_aligned_and_cover_the_domain() {
        let cfg = gpu();
        let d = Domain::new([3, 2, 1], [101, 77, 130]).unwrap();
        let (slabs, total) = device_slabs(&d, &gyroid(), &cfg).unwrap();
        let s = d.shape();
        let layer = s[1] * s[2].div_ceil(4) * 16;
        assert_eq!(total, s[0] * layer);
        let mut x = 0;
        for t in &slabs {
            assert_eq!(t.start[0], x);
            assert_eq!((t.start[0] * layer) % cfg.storage_align as u64, 0);
            assert!(t.size[0] * layer <= cfg.max_binding);
            x += t.size[0];
        }
        assert_eq!(x, s[0]);
    }

    #[test]
    fn too_many_groups_is_a_clear_error() {
        let cfg = KernelConfig {
            window_vec4: 16,
            uniform_align: 256,
            ..KernelConfig::lavapipe()
        };
        let err = rows_per_window(&cfg, 17).unwrap_err();
        assert!(err.to_string().contains("z frequencies"), "{err}");
    }
}
