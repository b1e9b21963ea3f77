//! Meshes kept on the device, for applications that draw them: [`GpuMarcher::record_mesh`]
//! records marching cubes over a [`GpuField`] into the caller's command encoder and returns
//! a [`DeviceMesh`], vertex and index buffers an application binds as they are, and an
//! indirect buffer that draws them without a readback.
//!
//! The passes are the hardware form's ([`super::hardware`]) whatever the adapter: without a
//! readback there is no count to size a software-form output by, and the hardware form
//! writes each vertex and triangle where the scan puts it, guarded by the capacity. The
//! vertices, their order and the triangles are those [`GpuMarcher::extract`] makes of the
//! same samples over the whole domain in one slab; positions are bit for bit the same.
//!
//! Normals are computed on the device from the analytic gradient of the expression the
//! caller names (the field's own): its points kernel ([`crate::gpu::points`]) evaluates ∇φ
//! at each vertex, in f32, where the host's [`crate::cpu::mc::Gradient`] works in f64. Both
//! take the same point and the same rule; they differ by the points kernel's bound on the
//! gradient divided by |∇φ|, which is f32 noise except near critical points of φ (|∇φ| → 0),
//! where a normal is ill-defined on either side. A sheet's normals (the gradient of its
//! distance field) are not offered here: mesh a sheet with [`GpuMarcher::extract`].

use super::hardware::{self, Hw, Kernels, Slab, MODE_DEVICE};
use super::{GpuMarcher, Params, WG};
use crate::cpu::mc::Side;
use crate::cpu::mc_tables::{MAX_CAP_TRIS, MAX_TRIS};
use crate::gpu::engine::{lock, Engine, Inner};
use crate::gpu::error::GpuError;
use crate::gpu::kernels::{self, Kernel};
use crate::gpu::points::{self, Batch, MAX_COORD};
use crate::gpu::readback::read_mapped;
use crate::gpu::GpuField;
use crate::model::{Expr, PeriodicSurface};

const NORMALS_SOURCE: &str = include_str!("../../../wgsl/mc_normals.wgsl");

/// The normals passes' source: `wgsl/mc_normals.wgsl` after `WG`.
pub(crate) fn normals_source() -> String {
    kernels::source(NORMALS_SOURCE, WG)
}

/// The normals passes' uniform (WGSL `struct Nrm`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Nrm {
    pub(crate) cap: u32,
    pub(crate) ny1: u32,
    pub(crate) nz1: u32,
    pub(crate) x0: u32,
    pub(crate) shape: [u32; 3],
    pub(crate) wrap: u32,
    pub(crate) res: [f32; 3],
    pub(crate) sign: f32,
    pub(crate) cell: [f32; 3],
    pub(crate) _pad: f32,
}

/// How many vertices and triangles the buffers of a [`DeviceMesh`] hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshCapacity {
    /// Vertices (the vertex buffer holds this many, rounded up to a multiple of 4).
    pub vertices: u32,
    /// Triangles (the index buffer holds three times this many indices).
    pub triangles: u32,
}

impl MeshCapacity {
    /// A capacity that no field can overflow over a domain of `shape` samples: every lattice
    /// point's four vertex slots (three edges and a cap corner), and per cube the most wall
    /// triangles of a case ([`MAX_TRIS`]) plus, with `caps`, the most cap triangles of three
    /// faces. It is several times what a surface needs (about 1.5 vertices and 3 triangles per
    /// cube the surface crosses): choose less and read [`DeviceMesh::read_counts`] when memory
    /// matters. Saturates at `u32::MAX`.
    pub fn bound(shape: [u64; 3], caps: bool) -> MeshCapacity {
        let points = shape.iter().map(|&n| n + 1).product::<u64>();
        let cubes = shape.iter().product::<u64>();
        let per_cube = MAX_TRIS as u64 + if caps { 3 * MAX_CAP_TRIS as u64 } else { 0 };
        let clamp = |n: u64| n.min(u32::MAX as u64) as u32;
        MeshCapacity {
            vertices: clamp(4 * points),
            triangles: clamp(per_cube * cubes),
        }
    }
}

/// What the indirect buffer of a [`DeviceMesh`] says about the mesh once its encoder has run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeviceMeshCounts {
    /// Vertices of the mesh (written where they fit the capacity).
    pub vertices: u32,
    /// Triangles of the mesh.
    pub triangles: u32,
    /// The mesh did not fit the capacity: the draw arguments draw nothing, and the buffers
    /// hold only the part that fit. Mesh again with at least `vertices` and `triangles`.
    pub overflow: bool,
    /// Lattice points whose sample is ±∞ or NaN (the host's meshers refuse such a field).
    pub non_finite: u32,
}

/// A mesh kept on the device: buffers an application draws directly.
///
/// # Layout
/// * [`vertices`](Self::vertices) (`VERTEX | STORAGE | COPY_SRC | COPY_DST`):
///   [`VERTEX_STRIDE`](Self::VERTEX_STRIDE) = 32 bytes per vertex: the position as
///   `Float32x3` at offset 0 ([`POSITION_OFFSET`](Self::POSITION_OFFSET), physical units:
///   cell units × the cell's lengths), the vertex's owner as `Uint32` at 12 (`((point · 4 +
///   slot) << 1) | inside`, with point (i · (ny + 1) + j) · (nz + 1) + k over the lattice and
///   slot 0, 1, 2 for the x, y, z edge from it, 3 for a cap corner), the unit normal as
///   `Float32x3` at 16 ([`NORMAL_OFFSET`](Self::NORMAL_OFFSET); zero when none was asked
///   for), 4 bytes of padding. [`vertex_layout`](Self::vertex_layout) gives this as a
///   `wgpu::VertexBufferLayout` with the position at shader location 0 and the normal at 1.
/// * [`indices`](Self::indices) (`INDEX | STORAGE | COPY_SRC | COPY_DST`): three `Uint32`
///   per triangle, counter-clockwise seen from outside the solid (φ ≤ level below).
/// * [`indirect`](Self::indirect) (`INDIRECT | STORAGE | COPY_SRC | COPY_DST`), `u32` words:
///   0–2 the dispatch of the last pass, 4–8 a `wgpu::util::DrawIndexedIndirectArgs` at byte
///   [`DRAW_OFFSET`](Self::DRAW_OFFSET) (index count 3 · triangles, one instance; zero
///   indices when the mesh overflowed), 9 the vertices, 10 the triangles, 11 the overflow
///   flag (1: the mesh did not fit), 12 the non-finite samples: [`DeviceMeshCounts`] at byte
///   [`COUNTS_OFFSET`](Self::COUNTS_OFFSET).
///
/// Draw it with `pass.draw_indexed_indirect(&mesh.indirect, DeviceMesh::DRAW_OFFSET)`.
pub struct DeviceMesh {
    engine: Engine,
    /// The vertex buffer.
    pub vertices: wgpu::Buffer,
    /// The index buffer.
    pub indices: wgpu::Buffer,
    /// Draw arguments and counts.
    pub indirect: wgpu::Buffer,
    /// What the buffers hold at most.
    pub capacity: MeshCapacity,
    /// Whether normals were computed.
    pub normals: bool,
}

impl std::fmt::Debug for DeviceMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeviceMesh")
            .field("capacity", &self.capacity)
            .field("normals", &self.normals)
            .finish_non_exhaustive()
    }
}

/// A mesh read back from the device ([`DeviceMesh::read`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HostMesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals (zeros when none were computed).
    pub normals: Vec<[f32; 3]>,
    /// Vertex owners (see [`DeviceMesh`]'s layout).
    pub owners: Vec<u32>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
}

impl DeviceMesh {
    /// Bytes per vertex.
    pub const VERTEX_STRIDE: u64 = 32;
    /// Byte offset of the position (`Float32x3`) in a vertex.
    pub const POSITION_OFFSET: u64 = 0;
    /// Byte offset of the owner (`Uint32`) in a vertex.
    pub const OWNER_OFFSET: u64 = 12;
    /// Byte offset of the normal (`Float32x3`) in a vertex.
    pub const NORMAL_OFFSET: u64 = 16;
    /// The index format.
    pub const INDEX_FORMAT: wgpu::IndexFormat = wgpu::IndexFormat::Uint32;
    /// Byte offset of the `DrawIndexedIndirectArgs` in [`indirect`](Self::indirect).
    pub const DRAW_OFFSET: u64 = 16;
    /// Byte offset of the counts (vertices, triangles, overflow, non-finite; `u32` each).
    pub const COUNTS_OFFSET: u64 = 36;
    /// The position at shader location 0, the normal at location 1.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 2] = [
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: Self::POSITION_OFFSET,
            shader_location: 0,
        },
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: Self::NORMAL_OFFSET,
            shader_location: 1,
        },
    ];

    /// The vertex buffer's layout for a render pipeline: [`ATTRIBUTES`](Self::ATTRIBUTES)
    /// with stride [`VERTEX_STRIDE`](Self::VERTEX_STRIDE), per vertex.
    pub fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: Self::VERTEX_STRIDE,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }

    /// Reads the counts back (a blocking helper: submits a copy and waits for it, and so for
    /// the work that made the mesh, which must have been submitted).
    ///
    /// # Errors
    /// Device errors as values.
    pub fn read_counts(&self) -> Result<DeviceMeshCounts, GpuError> {
        let w = self.read_words(
            &self.indirect,
            Self::COUNTS_OFFSET,
            16,
            "reading a device mesh's counts",
        )?;
        Ok(DeviceMeshCounts {
            vertices: w[0],
            triangles: w[1],
            overflow: w[2] != 0,
            non_finite: w[3],
        })
    }

    /// Reads the mesh back (a blocking helper for tests and writers; an application that
    /// draws the mesh needs none of it).
    ///
    /// # Errors
    /// [`GpuError::Model`] when the mesh overflowed its capacity, device errors as values.
    pub fn read(&self) -> Result<HostMesh, GpuError> {
        let c = self.read_counts()?;
        if c.overflow {
            return Err(GpuError::model(format!(
                "the mesh has {} vertices and {} triangles, more than its capacity of {} and {}: mesh again with a larger MeshCapacity",
                c.vertices, c.triangles, self.capacity.vertices, self.capacity.triangles
            )));
        }
        let what = "reading a device mesh back";
        let verts = self.read_words(&self.vertices, 0, c.vertices as u64 * Self::VERTEX_STRIDE, what)?;
        let tris = self.read_words(&self.indices, 0, c.triangles as u64 * 12, what)?;
        let f = |w: &[u32]| [w[0], w[1], w[2]].map(f32::from_bits);
        Ok(HostMesh {
            positions: verts.chunks_exact(8).map(|v| f(&v[0..3])).collect(),
            normals: verts.chunks_exact(8).map(|v| f(&v[4..7])).collect(),
            owners: verts.chunks_exact(8).map(|v| v[3]).collect(),
            triangles: tris.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        })
    }

    fn read_words(&self, buffer: &wgpu::Buffer, offset: u64, bytes: u64, what: &str) -> Result<Vec<u32>, GpuError> {
        let inner = &self.engine.inner;
        let size = bytes.max(4).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let (staging, submission) = inner.scoped(what, size, || {
            let staging = inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu device mesh readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut e = inner.device.create_command_encoder(&Default::default());
            if bytes > 0 {
                e.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
            }
            (staging, inner.queue.submit([e.finish()]))
        })?;
        read_mapped(inner, &staging, size, submission, what, |b| {
            bytemuck::cast_slice::<u8, u32>(b)[..(bytes / 4) as usize].to_vec()
        })
    }
}

/// The normals passes and the points kernel of one expression.
struct NormalKernels {
    gather: Kernel,
    finish: Kernel,
    points: wgpu::ComputePipeline,
    program: points::PointsProgram,
}

/// The points kernel's bindings (as [`points`] lays them out).
const POINT_BINDINGS: [wgpu::BufferBindingType; 6] = [
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Storage { read_only: true },
    wgpu::BufferBindingType::Storage { read_only: true },
    wgpu::BufferBindingType::Storage { read_only: false },
];

impl GpuMarcher {
    /// Records marching cubes over the whole of `field` into `encoder`, which the caller owns
    /// and submits, and returns the mesh it will hold: nothing is submitted, waited for or
    /// read back. `p` says what is meshed as for [`extract`](Self::extract) (`p.keys` is not
    /// used: every vertex carries its owner). The field is periodic (lattice point `shape` is
    /// sample 0) when its domain's shape is `p.shape`; otherwise it must reach one sample past
    /// `p.shape` on every axis. With `normals` = the field's expression and surfaces, unit
    /// normals are computed on the device from its analytic gradient (see the module docs).
    /// A mesh past `capacity` is flagged in its counts and drawn as nothing, never as a part.
    ///
    /// Each call creates the buffers it returns and the scratch it needs, so recordings may
    /// share an encoder. Validation errors of the recorded passes surface where the caller
    /// finishes and submits the encoder.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when the lattice (16 bytes a point), the capacity's buffers or
    /// the dispatches exceed the device's limits, [`GpuError::Model`] for a field that does
    /// not cover `p.shape` or an expression the points kernel refuses, device errors as
    /// values.
    pub fn record_mesh(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        field: &GpuField,
        p: &Params,
        capacity: MeshCapacity,
        normals: Option<(&Expr, &[PeriodicSurface])>,
    ) -> Result<DeviceMesh, GpuError> {
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let cfg = &inner.config;
        let shape = p.shape;
        let d = field.domain().shape();
        let wrap = d == shape;
        if !wrap && (0..3).any(|a| d[a] < shape[a] + 1) {
            return Err(GpuError::model(format!(
                "the field samples {d:?}, but a mesh of {shape:?} needs {shape:?} (a periodic field) or {:?} samples: \
                 sample the mesh's domain, or one sample more on every axis",
                shape.map(|n| n + 1)
            )));
        }
        let cap_v = (capacity.vertices as u64).next_multiple_of(4).max(4);
        let cap_t = (capacity.triangles as u64).max(1);
        for (what, bytes) in [
            ("the vertex buffer of a device mesh", cap_v * DeviceMesh::VERTEX_STRIDE),
            ("the index buffer of a device mesh", cap_t * 12),
            ("the gradients of a device mesh's vertices", cap_v * 16),
        ] {
            if bytes > cfg.max_binding {
                return Err(GpuError::TooLarge {
                    what: what.into(),
                    bytes,
                    limit: cfg.max_binding,
                    kind: "binding",
                });
            }
        }
        let compiled;
        let kernels = match &self.hardware {
            Some(k) => k,
            None => {
                compiled = Kernels::new(inner)?;
                &compiled
            }
        };
        let extent = field.domain().cells.iter().copied().max().unwrap_or(1) as f64;
        let normal_kernels = normals.map(|(e, s)| self.normal_kernels(e, s, extent)).transpose()?;
        let planes = shape[0] as usize + 1;
        let layer = d[1] * d[2].div_ceil(4) * 16;
        let what = format!("recording the mesh of {shape:?}");
        let mut b = lock(&self.buffers);
        inner.scoped(&what, cap_v * 32 + cap_t * 12, || {
            let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
            let buffer = |label, usage, bytes: u64| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: bytes.max(32).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
                    usage,
                    mapped_at_creation: false,
                })
            };
            // Lattice plane shape[0] of a periodic field is sample plane 0: the slab holds it
            // after the others.
            let slab_field = if wrap {
                let f = buffer("cand-gpu device mesh field", storage, planes as u64 * layer);
                encoder.copy_buffer_to_buffer(field.buffer(), 0, &f, 0, shape[0] * layer);
                encoder.copy_buffer_to_buffer(field.buffer(), 0, &f, shape[0] * layer, layer);
                f
            } else {
                field.buffer().clone()
            };
            let s = Slab {
                x0: 0,
                planes,
                sy: d[1],
                pitch4: d[2].div_ceil(4),
                wrap,
                field: &slab_field,
                what: &what,
            };
            let hw = Hw {
                mode: MODE_DEVICE,
                vertex_cap: cap_v as u32,
                tri_cap: cap_t as u32,
                ..Hw::default()
            };
            let c = self.record_counts(kernels, &mut b, encoder, &s, p, hw, true)?;
            let vertices = buffer(
                "cand-gpu device mesh vertices",
                storage | wgpu::BufferUsages::VERTEX,
                cap_v * DeviceMesh::VERTEX_STRIDE,
            );
            let indices = buffer(
                "cand-gpu device mesh indices",
                storage | wgpu::BufferUsages::INDEX,
                cap_t * 12,
            );
            let unused = buffer("cand-gpu device mesh volumes (unused)", storage, 32);
            self.record_emit(kernels, encoder, &slab_field, &c, &vertices, &indices, &unused);
            if let (Some(nk), Some((expr, surfaces))) = (&normal_kernels, normals) {
                let nrm = Nrm {
                    cap: cap_v as u32,
                    ny1: (shape[1] + 1) as u32,
                    nz1: (shape[2] + 1) as u32,
                    x0: 0,
                    shape: shape.map(|n| n as u32),
                    wrap: points::periodic_with_cell(expr, surfaces) as u32,
                    res: p.res.map(|r| r as f32),
                    sign: if p.side == Side::Below { 1.0 } else { -1.0 },
                    cell: p.cell.map(|c| c as f32),
                    _pad: 0.0,
                };
                self.record_normals(nk, encoder, &nrm, surfaces, &vertices, &c.args)?;
            }
            Ok(DeviceMesh {
                engine: self.engine.clone(),
                vertices,
                indices,
                indirect: c.args,
                capacity: MeshCapacity {
                    vertices: cap_v as u32,
                    triangles: cap_t as u32,
                },
                normals: normals.is_some(),
            })
        })?
    }

    /// The normals passes, and the points kernel of `expr` (its gradient form), compiled once
    /// per engine.
    /// `extent`: the domain's largest size in cells, which bounds the vertices' coordinates.
    fn normal_kernels(
        &self,
        expr: &Expr,
        surfaces: &[PeriodicSurface],
        extent: f64,
    ) -> Result<NormalKernels, GpuError> {
        let inner: &Inner = &self.engine.inner;
        // As the points kernel's own rule: wrapped into the cell where the field repeats with
        // it, else refused past MAX_COORD cells.
        let wrap = points::periodic_with_cell(expr, surfaces);
        if !wrap && extent > MAX_COORD {
            return Err(GpuError::model(format!(
                "a domain {extent} cells wide: the device's normals keep too few digits of a point past {MAX_COORD} \
                 cells for a field that does not repeat with the cell; mesh without normals or on the CPU"
            )));
        }
        crate::gpu::codegen::check_range(expr, surfaces, if wrap { 1.0 } else { extent })?;
        let program = points::generate(expr, surfaces, &inner.config, true)?;
        let pipeline = kernels::compile_shared(
            inner,
            "the points kernel",
            &program.source,
            &POINT_BINDINGS,
            &["points_main"],
        )?
        .pop()
        .ok_or_else(|| GpuError::model("the points kernel was not compiled"))?;
        let source = normals_source();
        Ok(NormalKernels {
            gather: kernels::compile(inner, "device-mesh normals", &source, "normals_gather")?,
            finish: kernels::compile(inner, "device-mesh normals", &source, "normals_finish")?,
            points: pipeline,
            program,
        })
    }

    /// Records the normals passes: gather the vertices' points, evaluate ∇φ there, write the
    /// unit normals after the positions.
    fn record_normals(
        &self,
        nk: &NormalKernels,
        e: &mut wgpu::CommandEncoder,
        nrm: &Nrm,
        surfaces: &[PeriodicSurface],
        vertices: &wgpu::Buffer,
        args: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        use wgpu::util::DeviceExt;
        let inner: &Inner = &self.engine.inner;
        let device = &inner.device;
        let cfg = &inner.config;
        let init = |label, usage, bytes: &[u8]| {
            let mut v = bytes.to_vec();
            v.resize(v.len().max(16).next_multiple_of(16), 0);
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &v,
                usage,
            })
        };
        let program = &nk.program;
        // Terms of each slot and the slots' ranges, as the points kernel reads them.
        let mut terms: Vec<[f32; 4]> = Vec::new();
        let mut ranges: Vec<[u32; 4]> = Vec::new();
        for &s in &program.slots {
            let first = terms.len() / 2;
            for t in surfaces[s].terms.iter().filter(|t| t.a != 0.0) {
                let f = t.h.map(|h| h / t.lambda);
                let q = (t.p / std::f64::consts::TAU).rem_euclid(1.0);
                terms.push([f[0] as f32, f[1] as f32, f[2] as f32, q as f32]);
                terms.push([t.a as f32, 0.0, 0.0, 0.0]);
            }
            ranges.push([first as u32, (terms.len() / 2 - first) as u32, 0, 0]);
        }
        if ranges.is_empty() {
            ranges.push([0; 4]);
        }
        if terms.is_empty() {
            terms.push([0.0; 4]);
        }
        let lanes = nrm.cap as u64 / 4;
        let uniform = wgpu::BufferUsages::UNIFORM;
        let storage = wgpu::BufferUsages::STORAGE;
        let batch = Batch {
            count: nrm.cap,
            _pad: [0; 3],
        };
        let u_batch = init("cand-gpu normals batch", uniform, bytemuck::bytes_of(&batch));
        let u_params = init(
            "cand-gpu normals params",
            uniform,
            bytemuck::cast_slice(&program.params),
        );
        let u_ranges = init("cand-gpu normals ranges", uniform, bytemuck::cast_slice(&ranges));
        let terms = init("cand-gpu normals terms", storage, bytemuck::cast_slice(&terms));
        let u_nrm = init("cand-gpu normals", uniform, bytemuck::bytes_of(nrm));
        let mk = |label, bytes: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(64),
                usage: storage,
                mapped_at_creation: false,
            })
        };
        let pts = mk("cand-gpu normals points", lanes * 48);
        let values = mk("cand-gpu normals gradients", lanes * 64);
        let g_gather = hardware::bind(inner, &nk.gather, &[(0, &u_nrm), (1, vertices), (2, args), (3, &pts)]);
        let g_finish = hardware::bind(
            inner,
            &nk.finish,
            &[(0, &u_nrm), (1, vertices), (2, args), (4, &values)],
        );
        let g_points = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cand-gpu normals points bind group"),
            layout: &nk.points.get_bind_group_layout(0),
            entries: &[
                kernels::entry(0, &u_batch, None),
                kernels::entry(1, &u_params, None),
                kernels::entry(2, &u_ranges, None),
                kernels::entry(3, &terms, None),
                kernels::entry(4, &pts, None),
                kernels::entry(5, &values, None),
            ],
        });
        let max_dim = inner.limits.max_compute_workgroups_per_dimension;
        let g_lanes = kernels::grid(lanes, WG, max_dim)?;
        let g_lanes_points = kernels::grid(lanes, cfg.workgroup, cfg.max_groups_per_dim)?;
        let g_verts = kernels::grid(nrm.cap as u64, WG, max_dim)?;
        let mut pass = e.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu device mesh normals pass"),
            timestamp_writes: None,
        });
        for (pipeline, group, g) in [
            (&nk.gather.pipeline, &g_gather, g_lanes),
            (&nk.points, &g_points, g_lanes_points),
            (&nk.finish.pipeline, &g_finish, g_verts),
        ] {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(g[0], g[1], 1);
        }
        Ok(())
    }
}
