//! The hardware-GPU form of marching cubes (`wgsl/mc_hw.wgsl` after `wgsl/mc.wgsl`), for
//! adapters whose lanes run side by side ([`KernelForm::Hardware`](crate::gpu::KernelForm)).
//!
//! The software form walks one row of lattice points per invocation, which suits lavapipe
//! (lanes run one after another, so a row's words are cheap to walk) and starves a GPU (a
//! slab has a few thousand rows). Here every pass spreads over points:
//!
//! 1. `classify` (the software form's pass): one inside bit per lattice point;
//! 2. `hw_count`, one invocation per lattice point: its vertex slots, and where it starts a
//!    cube the cube's case and triangle count (walls and caps);
//! 3. an exclusive scan ([`super::Scanner`]) of those counts, laid out in the CPU reference's
//!    order, gives every vertex its index and every cube its first triangle;
//! 4. `hw_compact` lists the active points (with a vertex or a triangle), and `hw_args` turns
//!    their total into an indirect dispatch, so no count is read back to launch the last pass;
//! 5. `hw_emit`, one invocation per active point: its vertices, then its cube's triangles,
//!    whose vertex indices come from the scanned counts of the owning points.
//!
//! The vertices, their order, the triangles and the positions are the software form's, bit
//! for bit: both forms run the same `edge_point` and position arithmetic on the same samples.
//! Keys and normals of a mesh read back come from the vertices' owners on the host, as in the
//! software form. In volume mode each active cube's signed volume is summed in f32 on the
//! device and the cubes' volumes in f64 on the host (the software form sums a row of cubes in
//! f32): the two agree to f32 rounding of the terms, which the tests hold to 1e-6 of the
//! slab's volume scale.

use super::{finish_host, reserve_mesh, unpack, Buffers, GpuMarcher, Mc, WG};
use crate::budget::BudgetError;
use crate::cpu::mc::{Gradient, MeshCount, Params, TileMesh};
use crate::cpu::mc::{MeshError, Side};
use crate::gpu::engine::Inner;
use crate::gpu::error::GpuError;
use crate::gpu::kernels::{self, Kernel};
use crate::gpu::pool::Grow;
use crate::gpu::readback::read_mapped;

/// The hardware passes, appended to `wgsl/mc.wgsl`.
pub(super) const HW_SOURCE: &str = include_str!("../../../wgsl/mc_hw.wgsl");

/// The modes of `hw_emit` (WGSL `Hw::mode`).
pub(super) const MODE_READBACK: u32 = 0;
/// Signed volumes instead of triangles.
pub(super) const MODE_VOLUME: u32 = 1;
/// A mesh kept on the device: vertices with normals, an index buffer, draw arguments.
pub(super) const MODE_DEVICE: u32 = 2;

/// The hardware passes' own uniform (WGSL `struct Hw`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Hw {
    pub(crate) mode: u32,
    pub(crate) vertex_cap: u32,
    pub(crate) tri_cap: u32,
    pub(crate) max_dim: u32,
    pub(crate) plane: u32,
    pub(crate) points: u32,
    pub(crate) _pad0: u32,
    pub(crate) _pad1: u32,
}

/// The hardware form's source: `wgsl/mc.wgsl` then `wgsl/mc_hw.wgsl`.
pub(crate) fn shader_source() -> String {
    super::assemble(HW_SOURCE)
}

/// The compiled hardware passes, each with the layout of the bindings it uses (derived from
/// the shader: a pass binds at most eight storage buffers, WebGPU's default limit).
pub(super) struct Kernels {
    pub(super) classify: Kernel,
    pub(super) count: Kernel,
    pub(super) compact: Kernel,
    pub(super) args: Kernel,
    pub(super) emit: Kernel,
}

impl Kernels {
    /// Compiles the passes (once per engine, in its pipeline cache).
    pub(super) fn new(inner: &Inner) -> Result<Kernels, GpuError> {
        let source = shader_source();
        let k = |entry| kernels::compile(inner, "hardware marching-cubes", &source, entry);
        Ok(Kernels {
            classify: k("classify")?,
            count: k("hw_count")?,
            compact: k("hw_compact")?,
            args: k("hw_args")?,
            emit: k("hw_emit")?,
        })
    }
}

/// The hardware form's own grow-only buffers.
#[derive(Default)]
pub(super) struct HwBuffers {
    counts: Grow,
    info: Grow,
    active: Grow,
    args: Grow,
}

/// One slab's samples on the device, as [`GpuMarcher::extract`] prepared them.
pub(super) struct Slab<'a> {
    pub(super) x0: u64,
    pub(super) planes: usize,
    /// Field rows per plane and vec4s per row.
    pub(super) sy: u64,
    pub(super) pitch4: u64,
    /// Lattice point `shape` along y and z is sample 0.
    pub(super) wrap: bool,
    pub(super) field: &'a wgpu::Buffer,
    pub(super) what: &'a str,
}

/// Bytes of the `args` buffer: the indirect dispatch, the draw arguments and the counts.
pub(super) const ARGS_BYTES: u64 = 16 * 4;

/// A bind group of `kernel` from (binding, buffer) pairs: exactly the bindings it uses.
pub(super) fn bind(inner: &Inner, kernel: &Kernel, entries: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
    let entries: Vec<_> = entries.iter().map(|&(n, b)| kernels::entry(n, b, None)).collect();
    inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("cand-gpu hardware marching-cubes bind group"),
        layout: &kernel.layout,
        entries: &entries,
    })
}

/// What the counting passes leave on the device for `hw_emit`.
pub(super) struct Counted {
    pub(super) mc_points: wgpu::Buffer,
    pub(super) hw: wgpu::Buffer,
    pub(super) counts: wgpu::Buffer,
    pub(super) info: wgpu::Buffer,
    pub(super) active: wgpu::Buffer,
    pub(super) args: wgpu::Buffer,
    pub(super) bits: wgpu::Buffer,
    pub(super) non_finite: wgpu::Buffer,
    /// Points in the slab.
    pub(super) points: u64,
}

impl GpuMarcher {
    /// Records passes 1–4 (classify, count, scan, compact, args) for slab `s` into `e`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn record_counts(
        &self,
        k: &Kernels,
        b: &mut Buffers,
        e: &mut wgpu::CommandEncoder,
        s: &Slab,
        p: &Params,
        hw: Hw,
        fresh: bool,
    ) -> Result<Counted, GpuError> {
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let (ny1, nz1) = (p.shape[1] + 1, p.shape[2] + 1);
        let plane = ny1 * nz1;
        let n = s.planes as u64 * plane;
        let words = nz1.div_ceil(32);
        let n_all = 4 * n + 1;
        if n_all * 4 > inner.config.max_binding {
            return Err(GpuError::TooLarge {
                what: format!(
                    "the counts of a marching-cubes slab of {} planes of {ny1}×{nz1} lattice points",
                    s.planes
                ),
                bytes: n_all * 4,
                limit: inner.config.max_binding,
                kind: "binding",
            });
        }
        let max_dim = inner.limits.max_compute_workgroups_per_dimension;
        let launch = |items: u64| kernels::grid(items, WG, max_dim);
        let (gc, gp) = (launch(s.planes as u64 * ny1 * words)?, launch(n)?);
        let mc = |items: u64, g: [u32; 2]| Mc {
            planes: s.planes as u32,
            ny1: ny1 as u32,
            nz1: nz1 as u32,
            wg_x: g[0],
            sy: s.sy as u32,
            pitch4: s.pitch4 as u32,
            wrap: s.wrap as u32,
            caps: p.caps as u32,
            x0: s.x0 as u32,
            shape0: p.shape[0] as u32,
            n_v: (2 * n) as u32,
            items: items as u32,
            words: words as u32,
            volume: 0,
            _pad1: 0,
            _pad2: 0,
            res: p.res.map(|r| r as f32),
            level: p.level as f32,
            cell: p.cell.map(|c| c as f32),
            sign: if p.side == Side::Below { 1.0 } else { -1.0 },
        };
        let hw = Hw {
            max_dim,
            plane: plane as u32,
            points: n as u32,
            ..hw
        };
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        // A mesh kept on the device owns its buffers: a later call must not overwrite them.
        let pick = |g: &mut Grow, label: &'static str, usage, bytes| {
            if fresh {
                Grow::default().get(device, label, usage, bytes)
            } else {
                g.get(device, label, usage, bytes)
            }
        };
        let bits = pick(
            &mut b.bits,
            "cand-gpu mesh inside bits",
            storage,
            s.planes as u64 * ny1 * words * 4,
        );
        let non_finite = pick(&mut b.non_finite, "cand-gpu mesh non-finite count", storage, 4);
        let counts = pick(&mut b.hw.counts, "cand-gpu mesh point counts", storage, n_all * 4);
        let info = pick(&mut b.hw.info, "cand-gpu mesh point cases", storage, n * 4);
        let active = pick(&mut b.hw.active, "cand-gpu mesh active points", storage, n * 4);
        let args = pick(
            &mut b.hw.args,
            "cand-gpu mesh dispatch and draw arguments",
            storage | wgpu::BufferUsages::INDIRECT,
            ARGS_BYTES,
        );
        e.clear_buffer(&non_finite, 0, None);
        let uniform = |label, bytes: &[u8]| {
            use wgpu::util::DeviceExt;
            // Created with its contents, not written through the queue: a recorded encoder may
            // be submitted after later writes.
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            })
        };
        let u_c = uniform(
            "cand-gpu marching-cubes classify",
            bytemuck::bytes_of(&mc(s.planes as u64 * ny1 * words, gc)),
        );
        let u_p = uniform("cand-gpu marching-cubes points", bytemuck::bytes_of(&mc(n, gp)));
        let u_hw = uniform("cand-gpu marching-cubes hardware", bytemuck::bytes_of(&hw));
        let g_classify = bind(
            inner,
            &k.classify,
            &[(0, &u_c), (2, s.field), (7, &bits), (9, &non_finite)],
        );
        let g_count = bind(
            inner,
            &k.count,
            &[
                (0, &u_p),
                (1, &self.tables),
                (7, &bits),
                (10, &u_hw),
                (11, &counts),
                (12, &info),
            ],
        );
        let g_compact = bind(
            inner,
            &k.compact,
            &[(0, &u_p), (10, &u_hw), (11, &counts), (13, &active)],
        );
        let g_args = bind(
            inner,
            &k.args,
            &[(9, &non_finite), (10, &u_hw), (11, &counts), (14, &args)],
        );
        {
            let mut pass = e.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("cand-gpu marching-cubes count pass"),
                timestamp_writes: None,
            });
            for (kernel, group, g) in [(&k.classify, &g_classify, gc), (&k.count, &g_count, gp)] {
                pass.set_pipeline(&kernel.pipeline);
                pass.set_bind_group(0, group, &[]);
                pass.dispatch_workgroups(g[0], g[1], 1);
            }
        }
        self.scanner.encode(inner, e, &counts, n_all as u32)?;
        {
            let mut pass = e.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("cand-gpu marching-cubes compact pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&k.compact.pipeline);
            pass.set_bind_group(0, &g_compact, &[]);
            pass.dispatch_workgroups(gp[0], gp[1], 1);
            pass.set_pipeline(&k.args.pipeline);
            pass.set_bind_group(0, &g_args, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        Ok(Counted {
            mc_points: u_p,
            hw: u_hw,
            counts,
            info,
            active,
            args,
            bits,
            non_finite,
            points: n,
        })
    }

    /// Records pass 5, `hw_emit`, over the active points `c` lists, writing into `verts`,
    /// `tris` and `parts` (whichever the mode of `c` writes).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn record_emit(
        &self,
        k: &Kernels,
        e: &mut wgpu::CommandEncoder,
        field: &wgpu::Buffer,
        c: &Counted,
        verts: &wgpu::Buffer,
        tris: &wgpu::Buffer,
        parts: &wgpu::Buffer,
    ) {
        let inner: &Inner = &self.engine.inner;
        let group = bind(
            inner,
            &k.emit,
            &[
                (0, &c.mc_points),
                (1, &self.tables),
                (2, field),
                (7, &c.bits),
                (10, &c.hw),
                (11, &c.counts),
                (12, &c.info),
                (13, &c.active),
                (15, verts),
                (16, tris),
                (17, parts),
            ],
        );
        let mut pass = e.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu marching-cubes emit pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&k.emit.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups_indirect(&c.args, 0);
    }

    /// [`GpuMarcher::extract`]'s one go in the hardware form: `false` when the slab's mesh
    /// does not fit one binding (then `check` is not called).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn extract_hw(
        &self,
        k: &Kernels,
        b: &mut Buffers,
        s: &Slab,
        p: &Params,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
        volume: Option<&mut f64>,
        check: Option<&mut dyn FnMut(MeshCount) -> Result<(), BudgetError>>,
    ) -> Result<bool, GpuError> {
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let what = s.what;
        let mode = if volume.is_some() { MODE_VOLUME } else { MODE_READBACK };
        let map_read = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let plane = (p.shape[1] + 1) * (p.shape[2] + 1);
        let (c, totals, submission) = inner.scoped(what, s.planes as u64 * plane * 24, || {
            let mut e = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu marching-cubes count encoder"),
            });
            let hw = Hw { mode, ..Hw::default() };
            let c = self.record_counts(k, b, &mut e, s, p, hw, false)?;
            let totals = b.totals.get(device, "cand-gpu mesh totals", map_read, 32);
            let n = c.points;
            // In-plane vertices of plane 0 (shared with the previous slab), all vertices,
            // vertices and triangles, everything (the active points follow), non-finite samples.
            for (slot, at) in [plane, 2 * n, 3 * n, 4 * n].into_iter().enumerate() {
                e.copy_buffer_to_buffer(&c.counts, at * 4, &totals, slot as u64 * 4, 4);
            }
            e.copy_buffer_to_buffer(&c.non_finite, 0, &totals, 16, 4);
            Ok::<_, GpuError>((c, totals, inner.queue.submit([e.finish()])))
        })??;
        let [shared, nv, before_active, all, bad] = read_mapped(inner, &totals, 32, submission, what, |bytes| {
            let w: &[u32] = bytemuck::cast_slice(bytes);
            [w[0], w[1], w[2], w[3], w[4]]
        })?;
        out.non_finite = bad as u64;
        let (nv, nt, live) = (nv as u64, (before_active - nv) as u64, (all - before_active) as u64);

        let vert_bytes = if volume.is_some() { 0 } else { nv * 16 };
        let tri_bytes = if volume.is_some() { 0 } else { nt * 16 };
        let o_tri = vert_bytes.next_multiple_of(16);
        let part_bytes = if volume.is_some() { live * 4 } else { 0 };
        let staged = o_tri + tri_bytes + part_bytes;
        let cfg = &inner.config;
        if vert_bytes.max(tri_bytes).max(part_bytes) > cfg.max_binding || staged > cfg.max_buffer {
            return Ok(false);
        }
        if let Some(check) = check {
            check(MeshCount {
                vertices: nv,
                triangles: nt,
            })
            .map_err(MeshError::from)?;
        }
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let (staging, submission) = inner.scoped(what, staged * 2, || {
            let verts = b.vertices.get(device, "cand-gpu mesh vertices", storage, vert_bytes);
            let tris = b.triangles.get(device, "cand-gpu mesh triangles", storage, tri_bytes);
            let parts = b.partials.get(device, "cand-gpu mesh volumes", storage, part_bytes);
            let staging = b.staging.get(device, "cand-gpu mesh readback", map_read, staged);
            let mut e = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu marching-cubes emit encoder"),
            });
            self.record_emit(k, &mut e, s.field, &c, &verts, &tris, &parts);
            if part_bytes > 0 {
                e.copy_buffer_to_buffer(&parts, 0, &staging, 0, part_bytes);
            }
            if vert_bytes > 0 {
                e.copy_buffer_to_buffer(&verts, 0, &staging, 0, vert_bytes);
            }
            if tri_bytes > 0 {
                e.copy_buffer_to_buffer(&tris, 0, &staging, o_tri, tri_bytes);
            }
            (staging, inner.queue.submit([e.finish()]))
        })?;
        if let Some(v) = volume {
            // Each cube's volume summed in f64, in the order of the active points.
            *v = read_mapped(inner, &staging, staged.max(16), submission, what, |bytes| {
                let parts: &[f32] = bytemuck::cast_slice(&bytes[..part_bytes as usize]);
                parts.iter().map(|&x| x as f64).sum::<f64>()
            })?;
            return Ok(true);
        }
        let mut owners = reserve_mesh(out, nv as usize, nt as usize, p, gradient)?;
        read_mapped(inner, &staging, staged.max(16), submission, what, |bytes| {
            unpack(bytes, vert_bytes, o_tri, tri_bytes, out, &mut owners)
        })?;
        finish_host(out, &owners, s.x0, shared, p, gradient);
        Ok(true)
    }
}
