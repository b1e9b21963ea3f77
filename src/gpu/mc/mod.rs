//! Marching cubes on the device (`wgsl/mc.wgsl`, `wgsl/mc_hw.wgsl`): the passes, tables,
//! edge ownership and vertex order of the CPU reference [`crate::mesh::mc`], so that for the
//! same samples both give the same triangles with the same vertex indices.
//!
//! Per slab of lattice planes: the field is sampled into a device buffer by a
//! [`GpuEvaluator`] (or uploaded, for fields computed on the host such as a sheet's distance),
//! classified, counted and scanned ([`super::scan`]); the totals come back to size the output
//! buffers, the indexed mesh is emitted and read back. The field never leaves the device. The
//! engine's [`KernelForm`] picks the shape of the passes:
//!
//! * **software** (CPU adapters, whose lanes run one after another): `classify` packs one
//!   inside bit per lattice point, `count` totals each row's vertices and triangles from whole
//!   words of those bits, `emit_vertices` / `emit_triangles` walk a row each;
//! * **hardware** (GPUs, [`hardware`]): one invocation per lattice point counts, a scan in the
//!   CPU's order numbers, the active points are compacted, and one invocation per active
//!   point emits, launched by an indirect dispatch.
//!
//! Both forms give the same mesh, positions bit for bit (the tests hold them so on lavapipe).
//! Vertex normals of a mesh read back are computed on the host from the caller's
//! [`crate::cpu::mc::Gradient`], by the same code as the CPU path: the gradient is a host
//! object. [`GpuMarcher::record_mesh`] ([`device`]) records the hardware passes into the
//! caller's encoder and keeps the mesh on the device, normals computed there from the
//! expression's analytic gradient.

use std::sync::Mutex;

use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::engine::{lock, Engine, Inner};
use super::error::GpuError;
use super::kernels;
use super::plan::KernelForm;
use super::pool::Grow;
use super::readback::read_mapped;
use super::scan::Scanner;
use super::GpuEvaluator;
use crate::budget::BudgetError;
use crate::cpu::mc::MeshCount;
use crate::cpu::mc::{corner_normal, edge_normal, Gradient, Params, TileMesh};
use crate::cpu::mc::{Key, MeshError, Side};
use crate::cpu::mc_tables::{
    CAP_COUNT, CAP_TRIS, CORNER, EDGE_LOW, FACE_CORNERS, MAX_CAP_TRIS, MAX_TRIS, TRI_COUNT, TRI_EDGES,
};

/// Reserves room for exactly `n` more items in `v`: a failure is an error, never an abort.
fn reserve<T>(v: &mut Vec<T>, n: usize, what: &'static str) -> Result<(), MeshError> {
    v.try_reserve_exact(n).map_err(|_| MeshError::Allocation {
        what,
        bytes: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
    })
}

pub(crate) mod device;
pub(crate) mod hardware;

pub use device::{DeviceMesh, DeviceMeshCounts, HostMesh, MeshCapacity};

const SOURCE: &str = include_str!("../../../wgsl/mc.wgsl");

/// Bytes of device memory per lattice point of a slab: four vertex slots of 4 bytes.
const SLOT_BYTES: u64 = 16;

/// Invocations per workgroup (prepended to the kernel as `WG`).
const WG: u32 = 64;

/// Word offsets of the tables in the uniform [`table_words`] fills, in its order (prepended to
/// the kernel under the same names).
pub(crate) const TRI_COUNT_AT: usize = 0;
pub(crate) const TRI_EDGES_AT: usize = TRI_COUNT_AT + 256;
pub(crate) const CAP_COUNT_AT: usize = TRI_EDGES_AT + 256 * MAX_TRIS;
pub(crate) const CAP_TRIS_AT: usize = CAP_COUNT_AT + 6 * 16;
pub(crate) const FACE_CORNERS_AT: usize = CAP_TRIS_AT + 6 * 16 * MAX_CAP_TRIS;
pub(crate) const EDGE_LOW_AT: usize = FACE_CORNERS_AT + 6;
/// Words of tables.
pub(crate) const TABLE_WORDS: usize = EDGE_LOW_AT + 12;
/// The vec4s of the kernel's uniform array of tables.
const TABLE_VEC4: usize = TABLE_WORDS.div_ceil(4);

/// The kernels' source: `wgsl/mc.wgsl` after the constants it shares with Rust.
pub(crate) fn shader_source() -> String {
    assemble("")
}

/// `wgsl/mc.wgsl` then `tail`, after the constants they share with Rust.
fn assemble(tail: &str) -> String {
    let consts = format!(
        "const TRI_COUNT: u32 = {TRI_COUNT_AT}u;\n\
         const TRI_EDGES: u32 = {TRI_EDGES_AT}u;\n\
         const CAP_COUNT: u32 = {CAP_COUNT_AT}u;\n\
         const CAP_TRIS: u32 = {CAP_TRIS_AT}u;\n\
         const FACE_CORNERS: u32 = {FACE_CORNERS_AT}u;\n\
         const EDGE_LOW: u32 = {EDGE_LOW_AT}u;\n\
         const TABLE_VEC4: u32 = {TABLE_VEC4}u;\n\
         const CORNER_ITEM: u32 = {CORNER}u;\n\
         const MARGIN: f32 = {:?};\n\n",
        crate::cpu::mc::EDGE_MARGIN as f32
    );
    kernels::source(&(consts + SOURCE + tail), WG)
}

/// Where a slab's samples come from.
#[derive(Clone, Copy)]
pub enum SlabField<'a> {
    /// Lattice planes in host memory, `(ny + 1) · (nz + 1)` values each, as
    /// [`crate::cpu::mc::Slab`] holds them.
    Host(&'a [f32]),
    /// Sampled on the device. `wrap`: the field is periodic over the evaluator's domain, whose
    /// shape is the mesh's, and lattice point `shape` is sample 0; otherwise the evaluator's
    /// domain reaches one sample past the mesh's shape on every axis.
    Device {
        /// The field's evaluator.
        evaluator: &'a GpuEvaluator,
        /// Periodic field, wrapped onto sample 0.
        wrap: bool,
    },
}

/// The passes' uniform (WGSL `struct Mc`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Mc {
    pub(crate) planes: u32,
    pub(crate) ny1: u32,
    pub(crate) nz1: u32,
    pub(crate) wg_x: u32,
    pub(crate) sy: u32,
    pub(crate) pitch4: u32,
    pub(crate) wrap: u32,
    pub(crate) caps: u32,
    pub(crate) x0: u32,
    pub(crate) shape0: u32,
    pub(crate) n_v: u32,
    pub(crate) items: u32,
    pub(crate) words: u32,
    pub(crate) volume: u32,
    pub(crate) _pad1: u32,
    pub(crate) _pad2: u32,
    pub(crate) res: [f32; 3],
    pub(crate) level: f32,
    pub(crate) cell: [f32; 3],
    pub(crate) sign: f32,
}

/// Grow-only device buffers, reused from slab to slab.
#[derive(Default)]
struct Buffers {
    field: Grow,
    bits: Grow,
    padded: Vec<f32>,
    plane0: Grow,
    counts: Grow,
    slots: Grow,
    vertices: Grow,
    triangles: Grow,
    partials: Grow,
    staging: Grow,
    totals: Grow,
    non_finite: Grow,
    hw: hardware::HwBuffers,
}

/// Records one compute pass of dispatches: (pipeline, its bind group, workgroup grid).
fn record(e: &mut wgpu::CommandEncoder, steps: &[(&wgpu::ComputePipeline, &wgpu::BindGroup, [u32; 2])]) {
    let mut pass = e.begin_compute_pass(&Default::default());
    for (pipeline, group, g) in steps {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, *group, &[]);
        pass.dispatch_workgroups(g[0], g[1], 1);
    }
}

/// Marching cubes on one engine: the compiled passes, the uploaded tables and the buffers.
pub struct GpuMarcher {
    engine: Engine,
    classify: wgpu::ComputePipeline,
    count: wgpu::ComputePipeline,
    vertices: wgpu::ComputePipeline,
    triangles: wgpu::ComputePipeline,
    tables: wgpu::Buffer,
    scanner: Scanner,
    buffers: Mutex<Buffers>,
    /// The hardware-GPU form's kernels, when the engine's [`KernelForm`] is
    /// [`KernelForm::Hardware`].
    hardware: Option<hardware::Kernels>,
}

impl std::fmt::Debug for GpuMarcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuMarcher")
            .field("engine", &self.engine)
            .finish_non_exhaustive()
    }
}

/// The tables of [`crate::mesh::tables`] in the order `wgsl/mc.wgsl` reads them.
pub(crate) fn table_words() -> Vec<u32> {
    let pack = |t: &[u8; 3]| t[0] as u32 | (t[1] as u32) << 8 | (t[2] as u32) << 16;
    let mut w: Vec<u32> = TRI_COUNT.iter().map(|&c| c as u32).collect();
    debug_assert_eq!(w.len(), TRI_EDGES_AT);
    w.extend(TRI_EDGES.iter().flat_map(|ts| ts.iter().map(pack)));
    debug_assert_eq!(w.len(), CAP_COUNT_AT);
    w.extend(CAP_COUNT.iter().flatten().map(|&c| c as u32));
    debug_assert_eq!(w.len(), CAP_TRIS_AT);
    w.extend(CAP_TRIS.iter().flatten().flat_map(|ts| ts.iter().map(pack)));
    debug_assert_eq!(w.len(), FACE_CORNERS_AT);
    w.extend(
        FACE_CORNERS
            .iter()
            .map(|c| c.iter().enumerate().map(|(m, &c)| (c as u32) << (8 * m)).sum::<u32>()),
    );
    debug_assert_eq!(w.len(), EDGE_LOW_AT);
    w.extend(EDGE_LOW.iter().map(|&e| e as u32));
    debug_assert_eq!(w.len(), TABLE_WORDS);
    w.resize(TABLE_VEC4 * 4, 0);
    w
}

impl Drop for GpuMarcher {
    /// The buffers stay with the engine for the next marcher (see `Inner::park`).
    fn drop(&mut self) {
        let buffers = std::mem::take(self.buffers.get_mut().unwrap_or_else(|e| e.into_inner()));
        self.engine.inner.park(buffers);
    }
}

impl GpuMarcher {
    /// Compiles the passes and uploads the case tables.
    ///
    /// # Errors
    /// Device errors as values.
    pub fn new(engine: &Engine) -> Result<Self, GpuError> {
        let inner = &engine.inner;
        let scanner = Scanner::new(inner)?;
        let storage = |read_only| wgpu::BufferBindingType::Storage { read_only };
        let mut bindings = vec![
            wgpu::BufferBindingType::Uniform,
            wgpu::BufferBindingType::Uniform,
            storage(true),
        ];
        bindings.extend([storage(false); 7]);
        let mut p = kernels::compile_shared(
            inner,
            "the marching-cubes kernels",
            &shader_source(),
            &bindings,
            &["classify", "count", "emit_vertices", "emit_triangles"],
        )?;
        let mut next = || p.remove(0);
        let (classify, count, vertices, triangles) = (next(), next(), next(), next());
        let tables = inner.scoped("uploading the marching-cubes tables", 8192, || {
            inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu marching-cubes tables"),
                contents: bytemuck::cast_slice(&table_words()),
                usage: wgpu::BufferUsages::UNIFORM,
            })
        })?;
        Ok(GpuMarcher {
            engine: engine.clone(),
            classify,
            count,
            vertices,
            triangles,
            tables,
            hardware: match engine.kernel_config().form {
                KernelForm::Hardware => Some(hardware::Kernels::new(inner)?),
                KernelForm::Software => None,
            },
            scanner,
            buffers: Mutex::new(inner.unpark::<Buffers>()),
        })
    }

    /// The engine it runs on.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The most lattice planes one slab of a domain of `shape` samples may hold on this device
    /// (at least 2; see [`extract`](Self::extract) for what happens when even 2 do not fit).
    pub fn max_planes(&self, shape: [u64; 3]) -> u64 {
        let cfg = &self.engine.inner.config;
        let plane = (shape[1] + 1) * (shape[2] + 1);
        // The hardware form's counts take as much as the slots, and one word more.
        let binding = match self.hardware {
            Some(_) => cfg.max_binding.saturating_sub(16),
            None => cfg.max_binding,
        };
        let by_slots = binding / (plane * SLOT_BYTES).max(1);
        let by_field = cfg.max_binding / (plane * 4 + 64).max(1);
        by_slots.min(by_field).clamp(2, shape[0] + 1)
    }

    /// Meshes lattice planes `x0 .. x0 + planes` into `out` exactly as
    /// [`crate::cpu::mc::extract`] does for the same samples: the same vertices in the same
    /// order (positions within 1e-5 cell units, computed in f32), the same triangles.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the slab's buffers exceed the device's limits (fewer planes
    /// per slab, or a smaller cross-section, then), [`GpuError::Model`] for a slab that does
    /// not match the field, device errors as values.
    pub fn extract(
        &self,
        field: SlabField,
        x0: u64,
        planes: usize,
        p: &Params,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
    ) -> Result<(), GpuError> {
        self.extract_checked(field, x0, planes, p, gradient, out, &mut |_| Ok(()))
    }

    /// [`extract`](Self::extract), with `check` told the exact [`MeshCount`] from the totals
    /// read back after the scan, before the output buffers (device and host) are allocated; a
    /// slab meshed in halves is told each half's count in turn. An error from `check` ends the
    /// extraction with nothing allocated for the mesh.
    ///
    /// # Errors
    /// As [`extract`](Self::extract), and [`GpuError::Mesh`] with the error of `check`.
    #[allow(clippy::too_many_arguments)]
    pub fn extract_checked(
        &self,
        field: SlabField,
        x0: u64,
        planes: usize,
        p: &Params,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
        check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<(), GpuError> {
        if self.extract_once(field, x0, planes, p, gradient, out, None, Some(&mut *check))? {
            return Ok(());
        }
        // The mesh of the slab is too big for one binding: mesh its halves, which share the
        // middle plane, and join them as the CPU would have made them in one.
        let (h, first, second) = self.halves(field, planes, p)?;
        self.extract_checked(first, x0, h + 1, p, gradient, out, check)?;
        let mut rest = TileMesh::default();
        self.extract_checked(second, x0 + h as u64, planes - h, p, gradient, &mut rest, check)?;
        let offset = (out.positions.len() - rest.shared) as u32;
        out.positions.extend_from_slice(&rest.positions[rest.shared..]);
        if gradient.is_some() {
            out.normals.extend_from_slice(&rest.normals[rest.shared..]);
        }
        if p.keys {
            out.keys.extend_from_slice(&rest.keys[rest.shared..]);
        }
        out.triangles
            .extend(rest.triangles.iter().map(|t| t.map(|v| v + offset)));
        out.non_finite += rest.non_finite;
        Ok(())
    }

    /// The sum of [`crate::mesh::signed_volume`] over the triangles of the mesh of lattice
    /// planes `x0 .. x0 + planes`, computed where the triangles are made: no triangle leaves
    /// the device. Summed over the slabs of a capped solid it is the solid's volume (a slab
    /// alone is not capped at its inner faces).
    ///
    /// # Errors
    /// As [`extract`](Self::extract).
    pub fn volume(&self, field: SlabField, x0: u64, planes: usize, p: &Params) -> Result<f64, GpuError> {
        let mut v = 0.0;
        let mut unused = TileMesh::default();
        if self.extract_once(field, x0, planes, p, None, &mut unused, Some(&mut v), None)? {
            return Ok(v);
        }
        let (h, first, second) = self.halves(field, planes, p)?;
        Ok(self.volume(first, x0, h + 1, p)? + self.volume(second, x0 + h as u64, planes - h, p)?)
    }

    /// A slab cut in two that share its middle plane: the cubes in the first, and both fields.
    fn halves<'a>(
        &self,
        field: SlabField<'a>,
        planes: usize,
        p: &Params,
    ) -> Result<(usize, SlabField<'a>, SlabField<'a>), GpuError> {
        let cubes = planes - 1;
        let plane = ((p.shape[1] + 1) * (p.shape[2] + 1)) as usize;
        if cubes < 2 {
            return Err(GpuError::model(format!(
                "the mesh of one layer of cubes ({plane} lattice points) does not fit one device binding of {} bytes: \
                 lower --res, mesh fewer cells across y and z, or use --backend cpu",
                self.engine.inner.config.max_binding
            )));
        }
        let h = cubes / 2;
        let part = |from: usize, n: usize| match field {
            SlabField::Host(v) => SlabField::Host(&v[from * plane..(from + n) * plane]),
            device => device,
        };
        Ok((h, part(0, h + 1), part(h, planes - h)))
    }

    /// [`extract`](Self::extract) in one go; `false` when the slab's mesh does not fit one
    /// binding (then `check` is not called).
    #[allow(clippy::too_many_arguments)]
    fn extract_once(
        &self,
        field: SlabField,
        x0: u64,
        planes: usize,
        p: &Params,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
        volume: Option<&mut f64>,
        check: Option<&mut dyn FnMut(MeshCount) -> Result<(), BudgetError>>,
    ) -> Result<bool, GpuError> {
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let shape = p.shape;
        let (ny1, nz1) = (shape[1] + 1, shape[2] + 1);
        let points = planes as u64 * ny1 * nz1;
        let slot_bytes = points * SLOT_BYTES;
        if planes < 2 || x0 + planes as u64 > shape[0] + 1 {
            return Err(GpuError::model(format!(
                "internal: a slab of {planes} planes from {x0} does not lie in a domain of {} planes (please report it)",
                shape[0] + 1
            )));
        }
        if slot_bytes > inner.config.max_binding {
            return Err(GpuError::TooLarge {
                what: format!("a marching-cubes slab of {planes} planes of {ny1}×{nz1} lattice points"),
                bytes: slot_bytes,
                limit: inner.config.max_binding,
                kind: "binding",
            });
        }
        let mut b = lock(&self.buffers);
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let what = format!("marching cubes over planes {x0}..{} of {shape:?}", x0 + planes as u64);

        // 1. The samples.
        let (sy, pitch4, wrap, field_buf) = match field {
            SlabField::Host(values) => {
                if values.len() as u64 != points {
                    return Err(GpuError::model(format!(
                        "a slab of {planes} planes needs {points} samples, got {} (please report it)",
                        values.len()
                    )));
                }
                // Rows padded to whole vec4s, as the kernel reads them.
                let pitch4 = nz1.div_ceil(4);
                let mut padded = std::mem::take(&mut b.padded);
                padded.clear();
                padded.resize((planes as u64 * ny1 * pitch4 * 4) as usize, 0.0);
                padded
                    .par_chunks_mut(pitch4 as usize * 4)
                    .zip(values.par_chunks(nz1 as usize))
                    .for_each(|(d, s)| d[..s.len()].copy_from_slice(s));
                let bytes = padded.len() as u64 * 4;
                let buf = inner.scoped(&what, bytes, || {
                    let buf = b.field.get(device, "cand-gpu mesh field", storage, bytes);
                    inner.queue.write_buffer(&buf, 0, bytemuck::cast_slice(&padded));
                    buf
                })?;
                b.padded = padded;
                (ny1, pitch4, false, buf)
            }
            SlabField::Device { evaluator, wrap } => {
                let d = evaluator.domain().shape();
                let want = if wrap { shape } else { shape.map(|n| n + 1) };
                if (0..3).any(|a| d[a] < want[a]) || (wrap && d != shape) {
                    return Err(GpuError::model(format!(
                        "the evaluator samples {d:?} but this mesh needs {want:?} (please report it)"
                    )));
                }
                let pitch4 = d[2].div_ceil(4);
                let layer = d[1] * pitch4 * 16;
                let buf = inner.scoped(&what, planes as u64 * layer, || {
                    b.field
                        .get(device, "cand-gpu mesh field", storage, planes as u64 * layer)
                })?;
                // Lattice plane shape[0] of a periodic field is sample plane 0.
                let wraps = wrap && x0 + planes as u64 == shape[0] + 1;
                let direct = planes as u64 - wraps as u64;
                evaluator.submit_planes(x0, direct, &buf)?;
                if wraps {
                    let plane0 = inner.scoped(&what, layer, || {
                        b.plane0.get(device, "cand-gpu mesh plane 0", storage, layer)
                    })?;
                    evaluator.submit_planes(0, 1, &plane0)?;
                    inner.scoped(&what, layer, || {
                        let mut e = device.create_command_encoder(&Default::default());
                        e.copy_buffer_to_buffer(&plane0, 0, &buf, direct * layer, layer);
                        inner.queue.submit([e.finish()]);
                    })?;
                }
                (d[1], pitch4, wrap, buf)
            }
        };

        if let Some(hw) = &self.hardware {
            let slab = hardware::Slab {
                x0,
                planes,
                sy,
                pitch4,
                wrap,
                field: &field_buf,
                what: &what,
            };
            return self.extract_hw(hw, &mut b, &slab, p, gradient, out, volume, check);
        }

        // 2. Count and scan.
        let n_v = 2 * planes as u64 * ny1;
        let n_all = n_v + planes as u64 * ny1;
        let max_dim = inner.limits.max_compute_workgroups_per_dimension;
        let words = nz1.div_ceil(32);
        let launch = |items: u64| kernels::grid(items, WG, max_dim);
        let uniform = |items: u64, g: [u32; 2], volume: bool| {
            let u = Mc {
                planes: planes as u32,
                ny1: ny1 as u32,
                nz1: nz1 as u32,
                wg_x: g[0],
                sy: sy as u32,
                pitch4: pitch4 as u32,
                wrap: wrap as u32,
                caps: p.caps as u32,
                x0: x0 as u32,
                shape0: shape[0] as u32,
                n_v: n_v as u32,
                items: items as u32,
                words: words as u32,
                volume: volume as u32,
                _pad1: 0,
                _pad2: 0,
                res: p.res.map(|r| r as f32),
                level: p.level as f32,
                cell: p.cell.map(|c| c as f32),
                sign: if p.side == Side::Below { 1.0 } else { -1.0 },
            };
            kernels::uniform(inner, "cand-gpu marching-cubes slab", bytemuck::bytes_of(&u))
        };
        let bind = |pipeline: &wgpu::ComputePipeline, u: &wgpu::Buffer, buffers: [&wgpu::Buffer; 8]| {
            let mut entries = vec![kernels::entry(0, u, None), kernels::entry(1, &self.tables, None)];
            entries.extend(
                buffers
                    .iter()
                    .enumerate()
                    .map(|(n, buf)| kernels::entry(n as u32 + 2, buf, None)),
            );
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu marching-cubes bind group"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            })
        };
        let map_read = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let (gc, g) = (launch(planes as u64 * ny1 * words)?, launch(planes as u64 * ny1)?);
        let (counts, slots, bits, totals, non_finite, submission) =
            inner.scoped(&what, slot_bytes + n_all * 4, || {
                let counts = b.counts.get(device, "cand-gpu mesh counts", storage, n_all * 4);
                let bits = b.bits.get(
                    device,
                    "cand-gpu mesh inside bits",
                    storage,
                    planes as u64 * ny1 * words * 4,
                );
                let slots = b.slots.get(device, "cand-gpu mesh vertex slots", storage, slot_bytes);
                // Bound but unused by `count`: placeholders until the totals are known.
                let vertices = b.vertices.get(device, "cand-gpu mesh vertices", storage, 16);
                let triangles = b.triangles.get(device, "cand-gpu mesh triangles", storage, 16);
                let partials = b.partials.get(device, "cand-gpu mesh volumes", storage, 16);
                let totals = b.totals.get(device, "cand-gpu mesh totals", map_read, 16);
                let non_finite = b.non_finite.get(device, "cand-gpu mesh non-finite count", storage, 4);
                inner.queue.write_buffer(&non_finite, 0, &[0u8; 4]);
                let buffers = [
                    &field_buf,
                    &counts,
                    &slots,
                    &vertices,
                    &triangles,
                    &bits,
                    &partials,
                    &non_finite,
                ];
                let uc = uniform(planes as u64 * ny1 * words, gc, false);
                let u = uniform(planes as u64 * ny1, g, false);
                let group_c = bind(&self.classify, &uc, buffers);
                let group = bind(&self.count, &u, buffers);
                let mut e = device.create_command_encoder(&Default::default());
                record(&mut e, &[(&self.classify, &group_c, gc), (&self.count, &group, g)]);
                let total = self.scanner.encode(inner, &mut e, &counts, n_all as u32)?;
                // The in-plane vertices of plane 0 (shared with the previous slab), all vertices,
                // and vertices plus triangles.
                e.copy_buffer_to_buffer(&counts, ny1 * 4, &totals, 0, 4);
                e.copy_buffer_to_buffer(&counts, n_v * 4, &totals, 4, 4);
                e.copy_buffer_to_buffer(&total, 0, &totals, 8, 4);
                e.copy_buffer_to_buffer(&non_finite, 0, &totals, 12, 4);
                Ok::<_, GpuError>((
                    counts,
                    slots,
                    bits,
                    totals,
                    non_finite,
                    inner.queue.submit([e.finish()]),
                ))
            })??;
        let [shared, nv, all, bad] = read_mapped(inner, &totals, 16, submission, &what, |bytes| {
            let w: &[u32] = bytemuck::cast_slice(bytes);
            [w[0], w[1], w[2], w[3]]
        })?;
        out.non_finite = bad as u64;
        let (nv, nt) = (nv as u64, (all - nv) as u64);

        // 3. Emit, then read back.
        // In volume mode the triangles are summed where they are made, per row of cubes.
        let cube_rows = (planes as u64 - 1) * (ny1 - 1);
        let vert_bytes = nv * 16;
        let tri_bytes = if volume.is_some() { 0 } else { nt * 16 };
        let o_tri = if volume.is_some() {
            0
        } else {
            vert_bytes.next_multiple_of(16)
        };
        let part_bytes = if volume.is_some() { cube_rows * 4 } else { 0 };
        let staged = o_tri + tri_bytes + part_bytes;
        let cfg = &inner.config;
        if vert_bytes.max(tri_bytes) > cfg.max_binding || staged > cfg.max_buffer {
            return Ok(false);
        }
        if let Some(check) = check {
            check(MeshCount {
                vertices: nv,
                triangles: nt,
            })
            .map_err(MeshError::from)?;
        }
        let (gv, gt) = (launch(planes as u64 * ny1)?, launch(cube_rows)?);
        let (staging, submission) = inner.scoped(&what, staged * 2, || {
            let vertices = b.vertices.get(device, "cand-gpu mesh vertices", storage, vert_bytes);
            let triangles = b.triangles.get(device, "cand-gpu mesh triangles", storage, tri_bytes);
            let partials = b.partials.get(device, "cand-gpu mesh volumes", storage, part_bytes);
            let staging = b.staging.get(device, "cand-gpu mesh readback", map_read, staged);
            let buffers = [
                &field_buf,
                &counts,
                &slots,
                &vertices,
                &triangles,
                &bits,
                &partials,
                &non_finite,
            ];
            let uv = uniform(planes as u64 * ny1, gv, false);
            let ut = uniform(cube_rows, gt, volume.is_some());
            let group_v = bind(&self.vertices, &uv, buffers);
            let group_t = bind(&self.triangles, &ut, buffers);
            let mut e = device.create_command_encoder(&Default::default());
            record(
                &mut e,
                &[(&self.vertices, &group_v, gv), (&self.triangles, &group_t, gt)],
            );
            if volume.is_some() {
                if part_bytes > 0 {
                    e.copy_buffer_to_buffer(&partials, 0, &staging, 0, part_bytes);
                }
            } else if vert_bytes > 0 {
                e.copy_buffer_to_buffer(&vertices, 0, &staging, 0, vert_bytes);
            }
            if tri_bytes > 0 {
                e.copy_buffer_to_buffer(&triangles, 0, &staging, o_tri, tri_bytes);
            }
            (staging, inner.queue.submit([e.finish()]))
        })?;
        if let Some(v) = volume {
            *v = read_mapped(inner, &staging, staged.max(16), submission, &what, |bytes| {
                let parts: &[f32] = bytemuck::cast_slice(&bytes[..part_bytes as usize]);
                parts.iter().map(|&x| x as f64).sum::<f64>()
            })?;
            return Ok(true);
        }
        let owners = reserve_mesh(out, nv as usize, nt as usize, p, gradient)?;
        let mut owners = owners;
        read_mapped(inner, &staging, staged.max(16), submission, &what, |bytes| {
            unpack(bytes, vert_bytes, o_tri, tri_bytes, out, &mut owners)
        })?;
        drop(b);
        finish_host(out, &owners, x0, shared, p, gradient);
        Ok(true)
    }
}

/// Host memory for a mesh of `nv` vertices and `nt` triangles, reserved before it is read back
/// (a failure is an error); returns the vector for the vertices' owners.
pub(super) fn reserve_mesh(
    out: &mut TileMesh,
    nv: usize,
    nt: usize,
    p: &Params,
    gradient: Option<&dyn Gradient>,
) -> Result<Vec<u32>, GpuError> {
    let mut owners = Vec::new();
    reserve(&mut owners, nv, "the vertex owners of a mesh")?;
    out.positions.clear();
    reserve(&mut out.positions, nv, "the vertices of a mesh")?;
    out.triangles.clear();
    reserve(&mut out.triangles, nt, "the triangles of a mesh")?;
    out.keys.clear();
    reserve(&mut out.keys, if p.keys { nv } else { 0 }, "the vertex keys of a mesh")?;
    out.normals.clear();
    let normals = if gradient.is_some() { nv } else { 0 };
    reserve(&mut out.normals, normals, "the vertex normals of a mesh")?;
    Ok(owners)
}

/// Copies read-back vertices (position bits, owner) and triangles (three indices and a pad)
/// into `out` and `owners`.
pub(super) fn unpack(
    bytes: &[u8],
    vert_bytes: u64,
    o_tri: u64,
    tri_bytes: u64,
    out: &mut TileMesh,
    owners: &mut Vec<u32>,
) {
    let verts: &[[u32; 4]] = bytemuck::cast_slice(&bytes[..vert_bytes as usize]);
    out.positions
        .par_extend(verts.par_iter().map(|v| [v[0], v[1], v[2]].map(f32::from_bits)));
    owners.par_extend(verts.par_iter().map(|v| v[3]));
    let tris: &[[u32; 4]] = bytemuck::cast_slice(&bytes[o_tri as usize..(o_tri + tri_bytes) as usize]);
    out.triangles.par_extend(tris.par_iter().map(|t| [t[0], t[1], t[2]]));
}

/// Keys and normals on the host, from each vertex's owner ((point · 4 + slot) << 1 | inside,
/// the point counted from the slab's first plane); `shared`: the in-plane vertices of the
/// slab's first plane.
pub(super) fn finish_host(
    out: &mut TileMesh,
    owners: &[u32],
    x0: u64,
    shared: u32,
    p: &Params,
    gradient: Option<&dyn Gradient>,
) {
    let shape = p.shape;
    let (ny1, nz1) = (shape[1] + 1, shape[2] + 1);
    out.shared = if x0 == 0 { 0 } else { shared as usize };
    let owner = |o: u32| {
        let q = (o >> 3) as u64;
        let idx = [x0 + q / (ny1 * nz1), q / nz1 % ny1, q % nz1];
        (idx, ((o >> 1) & 3) as usize, o & 1 == 1)
    };
    if p.keys {
        out.keys.par_extend(owners.par_iter().map(|&o| {
            let (idx, slot, _) = owner(o);
            Key::new(idx, slot as u64, shape).0
        }));
    }
    if let Some(g) = gradient {
        out.normals
            .par_extend(owners.par_iter().zip(&out.positions).map(|(&o, pos)| {
                let (idx, slot, inside) = owner(o);
                if slot == 3 {
                    return corner_normal(idx, shape);
                }
                let mut r = [0, 1, 2].map(|a| idx[a] as f64 / p.res[a] as f64);
                r[slot] = pos[slot] as f64 / p.cell[slot];
                edge_normal(g, r, p.cell, slot, inside)
            }));
    }
}
