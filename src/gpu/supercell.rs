//! [`GpuSupercell`]: the atoms of a [`Supercell`] computed on the device from their indices
//! (`wgsl/supercell.wgsl`), in batches that stream to the atom writers while the device
//! computes the next batch.
//!
//! # Numerics
//! Positions are f32, computed as the cell offset i₀a + i₁b + i₂c plus the site's Cartesian
//! position (rounded once from f64). Each of the few roundings is bounded by the partial sums,
//! so for every atom and axis x
//!
//! |pos_gpu − pos_cpu| ≤ 2⁻²¹ · (Σₐ (iₐ + 1) · |cₐ,ₓ|)
//!
//! (8 units of f32 rounding of the atom's cell extent along x; about 1.1·10⁻⁴ Å at 230 Å, the
//! far corner of 80³ cells of 2.87 Å), and |frac_gpu − frac_cpu| ≤ 2⁻²¹. Written with 6
//! decimals, GPU files can therefore differ from CPU ones in the last digits; atom order,
//! kinds and count are identical.
//!
//! # Kernel forms
//! The engine's [`KernelForm`] picks the entry point of `wgsl/supercell.wgsl`. The software
//! form (CPU adapters) gives each lane [`RUN`] consecutive atoms, stepped like an odometer
//! from one split index, because a CPU adapter runs the lanes one after another and integer
//! division has no vector form there. The hardware form (GPUs) gives each lane one vec4 word
//! of the output: consecutive lanes store consecutive words, so the stores of a workgroup
//! coalesce, and each lane splits its atom's index itself. Both evaluate the same expressions
//! on the same integers, so their atoms are the same bits.
//!
//! # Embedding
//! [`GpuSupercell::record`] records the kernel into the caller's encoder and leaves the atoms
//! in an instance buffer ([`DeviceAtoms`], layout documented there); the streams that the
//! atom writers read ([`GpuSupercell::stream`]) record the same dispatches into their own
//! encoders, two batches in flight.

use bytemuck::{Pod, Zeroable};

use super::engine::Engine;
use super::error::GpuError;
use super::kernels::{self, Kernel};
use super::plan::KernelForm;
use super::readback::read_mapped;
use crate::crystal::{Atom, Supercell};
use crate::crystal::{AtomBatches, AtomRanges};

/// The supercell kernel.
pub const SUPERCELL: &str = include_str!("../../wgsl/supercell.wgsl");

/// Atoms per batch unless the device's binding limit is smaller: 8 MiB of output, enough to
/// keep the writers' threads busy on many blocks at once.
pub const DEFAULT_BATCH: u64 = 1 << 18;

/// Atoms per lane: each lane splits one index and steps through the next ones.
pub const RUN: u32 = 16;

/// The kernel's source for bases of up to `nkind` kinds and `nsite` sites.
pub(crate) fn kernel_source(workgroup: u32, nkind: u32, nsite: u32) -> String {
    kernels::source(
        &format!(
            "const RUN: u32 = {RUN}u;\nconst NKIND: u32 = {nkind}u;\nconst NSITE: u32 = {nsite}u;\n\
             const BELOW_ONE: f32 = {BELOW_ONE:?};\n{SUPERCELL}"
        ),
        workgroup,
    )
}

/// Room for `n` entries in a kernel's uniform arrays: a power of two, so that few variants
/// are compiled.
pub(crate) fn room(n: usize) -> u32 {
    (n.max(4) as u32).next_power_of_two()
}

/// The uniform of the kernel (WGSL `struct CellParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CellParams {
    /// Cell vector a, Å (w unused).
    pub a: [f32; 4],
    /// Cell vector b, Å.
    pub b: [f32; 4],
    /// Cell vector c, Å.
    pub c: [f32; 4],
    /// n₁, n₂, n₃ and the number of kinds.
    pub reps: [u32; 4],
    /// First atom of the batch.
    pub first: u32,
    /// Atoms in the batch.
    pub count: u32,
    /// Padding to a multiple of 16 bytes.
    pub _pad: [u32; 2],
}

/// Where a kind's atoms and sites start (WGSL `struct KindRange`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct KindRange {
    /// Index of the kind's first atom.
    pub start: u32,
    /// Sites of the kind in the basis.
    pub sites: u32,
    /// Index of its first site in the basis array.
    pub first_site: u32,
    /// Padding to 16 bytes.
    pub _pad: u32,
}

/// A basis site (WGSL `struct BasisSite`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BasisSite {
    /// Cartesian position in the cell, Å (w unused).
    pub cart: [f32; 4],
    /// Fractional position in [0, 1) (w unused).
    pub frac: [f32; 4],
}

/// One atom as the kernel writes it (WGSL `struct RawAtom`): the kind's bits in `pos[3]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RawAtom {
    /// Cartesian position, Å; the kind's bits in `pos[3]`.
    pub pos: [f32; 4],
    /// Fractional position within the supercell (w unused).
    pub frac: [f32; 4],
}

/// The supercell kernels of one engine, compiled once per size of basis (rounded up to a power
/// of two, in the engine's pipeline cache) and reused.
pub struct GpuSupercell {
    engine: Engine,
}

impl std::fmt::Debug for GpuSupercell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSupercell")
            .field("engine", &self.engine)
            .finish_non_exhaustive()
    }
}

impl GpuSupercell {
    /// Compiles the kernel for small bases on `engine` (bigger ones compile on first use).
    ///
    /// # Errors
    /// [`GpuError::Codegen`] if it does not validate, device errors as values.
    pub fn new(engine: &Engine) -> Result<GpuSupercell, GpuError> {
        let s = GpuSupercell { engine: engine.clone() };
        s.kernel(room(0), room(0), engine.inner.config.form)?;
        Ok(s)
    }

    /// The kernel in `form` for bases with room for `nkind` kinds and `nsite` sites, compiled
    /// once per engine.
    fn kernel(&self, nkind: u32, nsite: u32, form: KernelForm) -> Result<Kernel, GpuError> {
        let inner = &self.engine.inner;
        let source = kernel_source(inner.config.workgroup, nkind, nsite);
        kernels::compile(inner, "supercell", &source, entry(form))
    }

    /// Whether the kernel can compute `cell`: its atom indices fit in u32 and its basis in a
    /// uniform binding.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] saying which limit it passes (the CPU path has neither).
    pub fn fits(&self, cell: &Supercell) -> Result<(), GpuError> {
        let len = cell.len();
        if len > u32::MAX as u64 {
            return Err(GpuError::TooLarge {
                what: format!("a supercell of {len} atoms computed on the device"),
                bytes: len * std::mem::size_of::<RawAtom>() as u64,
                limit: u32::MAX as u64,
                kind: "index range (atoms)",
            });
        }
        let sites = cell.crystal.sites.len();
        let uniform_bytes = room(sites) as u64 * std::mem::size_of::<BasisSite>() as u64;
        let limit = self.engine.inner.limits.max_uniform_buffer_binding_size;
        if uniform_bytes > limit {
            return Err(GpuError::TooLarge {
                what: format!("a basis of {sites} sites on the device"),
                bytes: uniform_bytes,
                limit,
                kind: "uniform binding",
            });
        }
        Ok(())
    }

    /// The atoms of `cell` in order, `batch` at a time (0: [`DEFAULT_BATCH`]; capped by the
    /// device's binding size), two batches in flight.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] where the kernel cannot compute `cell` ([`fits`](Self::fits)),
    /// device errors as values.
    pub fn stream<'a>(&'a self, cell: &'a Supercell<'a>, batch: u64) -> Result<GpuAtoms<'a>, GpuError> {
        self.stream_range(cell, 0..cell.len(), batch)
    }

    /// As [`stream`](Self::stream), for the atoms `atoms` of `cell` only. Each atom is
    /// computed from its index alone, so they are the same atoms, bit for bit, as in the
    /// stream of the whole supercell.
    ///
    /// # Errors
    /// As [`stream`](Self::stream); [`GpuError::Model`] for a range past the supercell's end.
    pub fn stream_range<'a>(
        &'a self,
        cell: &'a Supercell<'a>,
        atoms: std::ops::Range<u64>,
        batch: u64,
    ) -> Result<GpuAtoms<'a>, GpuError> {
        let inner = &self.engine.inner;
        let prepared = self.prepare(cell, &atoms)?;
        let record = RawAtom::BYTES;
        let cap = (inner.config.max_binding / record).max(1);
        let batch = if batch == 0 { DEFAULT_BATCH } else { batch }
            .min(cap)
            .min((atoms.end - atoms.start).max(1));
        let bytes = batch * record;
        let slots = inner.scoped("preparing a supercell on the device", 2 * bytes, || {
            [0, 1].map(|_| {
                let uniform =
                    kernels::uniform(inner, "cand-gpu supercell params", bytemuck::bytes_of(&prepared.params));
                let (out, staging) = kernels::readable(inner, "cand-gpu supercell atoms", bytes);
                let bind = self.bind(&prepared, &uniform, &out, 0, None);
                Slot {
                    uniform,
                    out,
                    staging,
                    bind,
                }
            })
        })?;
        Ok(GpuAtoms {
            owner: self,
            kinds: cell.crystal.kinds.len(),
            prepared,
            end: atoms.end,
            batch,
            next: atoms.start,
            slots,
            in_flight: std::collections::VecDeque::new(),
            host: Vec::new(),
        })
    }

    /// Records the computation of the atoms `atoms` of `cell` into `encoder`, into a new
    /// device buffer, and returns it: nothing is submitted, waited for or read back. The
    /// atoms are those of [`stream_range`](Self::stream_range), bit for bit, once the caller
    /// has submitted `encoder`; see [`DeviceAtoms`] for the buffer's layout, which a vertex
    /// shader reads as one instance per atom.
    ///
    /// The basis and the per-dispatch parameters go into new buffers made with their
    /// contents, not through the queue, so several recordings may share one encoder.
    ///
    /// # Errors
    /// As [`stream_range`](Self::stream_range); [`GpuError::TooLarge`] when the atoms exceed
    /// one buffer (`max_buffer_size`); ranges of more than `max_storage_buffer_binding_size`
    /// bytes are computed in several dispatches into the one buffer.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        cell: &Supercell,
        atoms: std::ops::Range<u64>,
    ) -> Result<DeviceAtoms, GpuError> {
        use wgpu::util::DeviceExt;
        let inner = &self.engine.inner;
        let prepared = self.prepare(cell, &atoms)?;
        let count = atoms.end - atoms.start;
        let bytes = count * RawAtom::BYTES;
        if bytes > inner.config.max_buffer {
            return Err(GpuError::TooLarge {
                what: format!("atoms {}..{} of a supercell kept on the device", atoms.start, atoms.end),
                bytes,
                limit: inner.config.max_buffer,
                kind: "buffer",
            });
        }
        let window = window_atoms(inner.config.max_binding, inner.config.storage_align);
        let what = format!("recording atoms {}..{} of a supercell", atoms.start, atoms.end);
        let buffer = inner.scoped(&what, bytes, || {
            inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu supercell atoms (instances)"),
                size: bytes.max(RawAtom::BYTES),
                usage: DeviceAtoms::USAGE,
                mapped_at_creation: false,
            })
        })?;
        let mut first = atoms.start;
        while first < atoms.end {
            let n = window.min(atoms.end - first);
            let params = CellParams {
                first: first as u32,
                count: n as u32,
                ..prepared.params
            };
            let offset = (first - atoms.start) * RawAtom::BYTES;
            inner
                .scoped(&what, n * RawAtom::BYTES, || {
                    let uniform = inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("cand-gpu supercell params"),
                        contents: bytemuck::bytes_of(&params),
                        usage: wgpu::BufferUsages::UNIFORM,
                    });
                    let bind = self.bind(&prepared, &uniform, &buffer, offset, Some(n * RawAtom::BYTES));
                    (uniform, bind)
                })
                .and_then(|(_uniform, bind)| self.encode(encoder, &prepared, &bind, n))?;
            first += n;
        }
        Ok(DeviceAtoms {
            buffer,
            first: atoms.start,
            count,
        })
    }

    /// Checks `cell` and the range `atoms`, and puts the basis on the device with the kernel
    /// for its size and the engine's form.
    fn prepare(&self, cell: &Supercell, atoms: &std::ops::Range<u64>) -> Result<Prepared, GpuError> {
        use wgpu::util::DeviceExt;
        let inner = &self.engine.inner;
        self.fits(cell)?;
        if atoms.start > atoms.end || atoms.end > cell.len() {
            return Err(GpuError::model(format!(
                "internal: atoms {}..{} of a supercell of {} (please report it)",
                atoms.start,
                atoms.end,
                cell.len()
            )));
        }
        let crystal = cell.crystal;
        let (mut kinds, mut basis) = (Vec::new(), Vec::new());
        for k in 0..crystal.kinds.len().max(1) {
            let sites = cell.sites_of(k);
            kinds.push(KindRange {
                start: cell.first_of(k) as u32,
                sites: sites.len() as u32,
                first_site: basis.len() as u32,
                _pad: 0,
            });
            for f in sites {
                let c = crystal.to_cartesian(*f);
                basis.push(BasisSite {
                    cart: [c[0] as f32, c[1] as f32, c[2] as f32, 0.0],
                    frac: [below_one(f[0]), below_one(f[1]), below_one(f[2]), 0.0],
                });
            }
        }
        // The basis sits in uniform arrays (see wgsl/supercell.wgsl), padded to their room.
        let (used_kinds, nkind, nsite) = (kinds.len(), room(kinds.len()), room(basis.len()));
        kinds.resize(nkind as usize, KindRange::default());
        basis.resize(nsite as usize, BasisSite::default());
        let form = inner.config.form;
        let kernel = self.kernel(nkind, nsite, form)?;
        let row = |r: [f64; 3]| [r[0] as f32, r[1] as f32, r[2] as f32, 0.0];
        let params = CellParams {
            a: row(crystal.cell[0]),
            b: row(crystal.cell[1]),
            c: row(crystal.cell[2]),
            reps: [cell.reps[0], cell.reps[1], cell.reps[2], used_kinds as u32],
            first: 0,
            count: 0,
            _pad: [0; 2],
        };
        let bytes =
            (kinds.len() * std::mem::size_of::<KindRange>() + basis.len() * std::mem::size_of::<BasisSite>()) as u64;
        let (kinds, basis) = inner.scoped("putting a supercell's basis on the device", bytes, || {
            let init = |label, contents: &[u8]| {
                inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage: wgpu::BufferUsages::UNIFORM,
                })
            };
            (
                init("cand-gpu supercell kinds", bytemuck::cast_slice(&kinds)),
                init("cand-gpu supercell basis", bytemuck::cast_slice(&basis)),
            )
        })?;
        Ok(Prepared {
            kernel,
            params,
            kinds,
            basis,
            form,
        })
    }

    /// The bind group of one dispatch: `size` bytes of `out` from `offset` (all of it: `None`).
    fn bind(
        &self,
        p: &Prepared,
        uniform: &wgpu::Buffer,
        out: &wgpu::Buffer,
        offset: u64,
        size: Option<u64>,
    ) -> wgpu::BindGroup {
        self.engine.inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cand-gpu supercell bind group"),
            layout: &p.kernel.layout,
            entries: &[
                kernels::entry(0, uniform, None),
                kernels::entry(1, &p.kinds, None),
                kernels::entry(2, &p.basis, None),
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: out,
                        offset,
                        size: size.and_then(wgpu::BufferSize::new),
                    }),
                },
            ],
        })
    }

    /// Records the dispatch of `count` atoms bound by `bind` (its uniform already holds them):
    /// the one recording step under both [`record`](Self::record) and the streams.
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        p: &Prepared,
        bind: &wgpu::BindGroup,
        count: u64,
    ) -> Result<(), GpuError> {
        if count == 0 {
            return Ok(());
        }
        let inner = &self.engine.inner;
        let groups = kernels::grid(
            threads(p.form, count),
            inner.config.workgroup,
            inner.config.max_groups_per_dim,
        )?;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu supercell pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&p.kernel.pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], 1);
        Ok(())
    }

    /// Submits atoms `first..first + count` into `slot`.
    fn submit(&self, p: &Prepared, slot: &Slot, params: &CellParams) -> Result<wgpu::SubmissionIndex, GpuError> {
        let inner = &self.engine.inner;
        let bytes = params.count as u64 * RawAtom::BYTES;
        let what = format!("atoms {}..{} of a supercell", params.first, params.first + params.count);
        inner.scoped(&what, bytes, || {
            inner.queue.write_buffer(&slot.uniform, 0, bytemuck::bytes_of(params));
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu supercell encoder"),
            });
            self.encode(&mut encoder, p, &slot.bind, params.count as u64)?;
            if let Some(staging) = &slot.staging {
                encoder.copy_buffer_to_buffer(&slot.out, 0, staging, 0, bytes);
            }
            Ok(inner.queue.submit([encoder.finish()]))
        })?
    }
}

/// Threads of a dispatch of `count` atoms: the software form's lanes step through runs of
/// [`RUN`] atoms (the grid keeps its size per atom, as it always had), the hardware form's
/// write one vec4 each, two per atom.
fn threads(form: KernelForm, count: u64) -> u64 {
    match form {
        KernelForm::Software => count,
        KernelForm::Hardware => 2 * count,
    }
}

/// Atoms of one dispatch of [`GpuSupercell::record`]: as many as one binding holds, at a
/// byte offset the device can bind.
fn window_atoms(max_binding: u64, storage_align: u32) -> u64 {
    let align = storage_align.max(1) as u64;
    let step = align / super::plan::gcd(RawAtom::BYTES, align);
    ((max_binding / RawAtom::BYTES) / step * step).clamp(step, u32::MAX as u64 / 2 / step * step)
}

/// The entry point of the supercell kernel in `form`.
pub(crate) fn entry(form: KernelForm) -> &'static str {
    match form {
        KernelForm::Software => "supercell",
        KernelForm::Hardware => "supercell_words",
    }
}

/// The basis of one supercell on the device, with its kernel.
struct Prepared {
    kernel: Kernel,
    params: CellParams,
    kinds: wgpu::Buffer,
    basis: wgpu::Buffer,
    form: KernelForm,
}

/// Atoms of a supercell left on the device by [`GpuSupercell::record`].
///
/// # Layout
/// `buffer` holds `count` records of [`RawAtom::BYTES`] (32) bytes, atom `first + i` at byte
/// `32 · i`, in the order of [`Supercell`] (by kind, then cell in C order, then site):
///
/// | bytes  | WGSL / vertex format | content                                       |
/// |--------|----------------------|-----------------------------------------------|
/// | 0..12  | `vec3<f32>`, `Float32x3` | Cartesian position, Å                      |
/// | 12..16 | `u32` (bits of `pos.w`), `Uint32` | the kind (index into the crystal's kinds) |
/// | 16..28 | `vec3<f32>`, `Float32x3` | fractional position within the supercell, in [0, 1) |
/// | 28..32 | —                    | zero                                          |
///
/// In WGSL it is `array<RawAtom>` with `struct RawAtom { pos: vec4<f32>, frac: vec4<f32> }`
/// (the kind is `bitcast<u32>(pos.w)`); as an instance buffer, use
/// [`vertex_layout`](Self::vertex_layout). Its usages are [`DeviceAtoms::USAGE`].
#[derive(Clone, Debug)]
pub struct DeviceAtoms {
    /// The records, [`DeviceAtoms::USAGE`].
    pub buffer: wgpu::Buffer,
    /// Index in the supercell of the first atom.
    pub first: u64,
    /// Atoms in the buffer.
    pub count: u64,
}

impl DeviceAtoms {
    /// The buffer's usages: an instance buffer, a storage buffer, and a copy source.
    pub const USAGE: wgpu::BufferUsages = wgpu::BufferUsages::VERTEX
        .union(wgpu::BufferUsages::STORAGE)
        .union(wgpu::BufferUsages::COPY_SRC);

    /// Vertex attributes of one instance: location 0 the position (`Float32x3`), 1 the kind
    /// (`Uint32`), 2 the fraction (`Float32x3`).
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 3] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Uint32, 2 => Float32x3];

    /// The buffer as an instance buffer (one step per atom), with [`ATTRIBUTES`](Self::ATTRIBUTES).
    pub fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: RawAtom::BYTES,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &Self::ATTRIBUTES,
        }
    }

    /// The atoms as the CPU path holds them, from the bytes of `buffer` (for instance copied
    /// back by the caller).
    ///
    /// # Errors
    /// [`GpuError::Model`] for a byte count that is not whole records, or a kind outside the
    /// crystal's `kinds` kinds.
    pub fn decode(bytes: &[u8], kinds: usize) -> Result<Vec<Atom>, GpuError> {
        let mut out = Vec::new();
        decode_into(bytes, kinds, &mut out)?;
        Ok(out)
    }
}

/// Decodes records into `out` (cleared first), checking their kinds.
fn decode_into(bytes: &[u8], kinds: usize, out: &mut Vec<Atom>) -> Result<(), GpuError> {
    let record = RawAtom::BYTES as usize;
    if bytes.len() % record != 0 {
        return Err(GpuError::model(format!(
            "{} bytes are not whole atom records of {record} bytes",
            bytes.len()
        )));
    }
    out.clear();
    out.extend(bytes.chunks_exact(record).map(|r| {
        let a: RawAtom = bytemuck::pod_read_unaligned(r);
        Atom {
            kind: a.pos[3].to_bits() as usize,
            frac: [0, 1, 2].map(|i| f64::from(a.frac[i])),
            pos: [0, 1, 2].map(|i| f64::from(a.pos[i])),
        }
    }));
    if let Some(bad) = out.iter().find(|a| a.kind >= kinds.max(1)) {
        return Err(GpuError::model(format!(
            "internal: the device returned an atom of kind {} for a crystal of {kinds} kinds (please report it)",
            bad.kind
        )));
    }
    Ok(())
}

impl RawAtom {
    /// Bytes of one record.
    pub const BYTES: u64 = std::mem::size_of::<RawAtom>() as u64;
}

/// `x` in [0, 1) as an f32 still below 1 (rounding to nearest could give 1).
fn below_one(x: f64) -> f32 {
    (x as f32).min(BELOW_ONE)
}

/// The largest f32 below 1 (the kernel's `BELOW_ONE`): fractions stay in [0, 1).
const BELOW_ONE: f32 = 1.0 - f32::EPSILON / 2.0;

/// One of the two output buffers with its bind group.
struct Slot {
    uniform: wgpu::Buffer,
    out: wgpu::Buffer,
    staging: Option<wgpu::Buffer>,
    bind: wgpu::BindGroup,
}

/// A batch on the device: its slot, first atom, atom count and submission.
struct InFlight {
    slot: usize,
    count: u64,
    submission: wgpu::SubmissionIndex,
}

/// The atoms of a supercell from the device, batch by batch ([`AtomBatches`] for the
/// writers): while the caller formats one batch, the device computes the next.
pub struct GpuAtoms<'a> {
    owner: &'a GpuSupercell,
    prepared: Prepared,
    /// One past the last atom streamed.
    end: u64,
    batch: u64,
    next: u64,
    slots: [Slot; 2],
    in_flight: std::collections::VecDeque<InFlight>,
    /// Kinds of the crystal: a device answer outside them is an error, not a panic later.
    kinds: usize,
    host: Vec<Atom>,
}

impl GpuAtoms<'_> {
    /// Atoms per batch.
    pub fn batch(&self) -> u64 {
        self.batch
    }

    /// Submits the next batch into a free slot, if atoms remain.
    fn submit_next(&mut self) -> Result<(), GpuError> {
        if self.next >= self.end {
            return Ok(());
        }
        let slot = match self.in_flight.back() {
            Some(p) => 1 - p.slot,
            None => 0,
        };
        let count = self.batch.min(self.end - self.next);
        let params = CellParams {
            first: self.next as u32,
            count: count as u32,
            ..self.prepared.params
        };
        let submission = self.owner.submit(&self.prepared, &self.slots[slot], &params)?;
        self.in_flight.push_back(InFlight {
            slot,
            count,
            submission,
        });
        self.next += count;
        Ok(())
    }

    /// The next batch, or `None` after the last.
    ///
    /// # Errors
    /// Device errors as values.
    pub fn next_atoms(&mut self) -> Result<Option<&[Atom]>, GpuError> {
        if self.in_flight.is_empty() {
            self.submit_next()?;
        }
        // Keep the device one batch ahead of the caller.
        if self.in_flight.len() < 2 {
            self.submit_next()?;
        }
        let Some(p) = self.in_flight.pop_front() else {
            return Ok(None);
        };
        let inner = &self.owner.engine.inner;
        let slot = &self.slots[p.slot];
        let buffer = slot.staging.as_ref().unwrap_or(&slot.out);
        let bytes = p.count * std::mem::size_of::<RawAtom>() as u64;
        let (host, kinds) = (&mut self.host, self.kinds);
        read_mapped(
            inner,
            buffer,
            bytes,
            p.submission,
            "reading back supercell atoms",
            |b| decode_into(b, kinds, host),
        )??;
        Ok(Some(&self.host))
    }
}

impl AtomBatches for GpuAtoms<'_> {
    fn next_batch(&mut self) -> std::io::Result<Option<&[Atom]>> {
        self.next_atoms().map_err(std::io::Error::other)
    }
}

/// The atoms of any range of one supercell from the device ([`AtomRanges`] for the writer of
/// a part): [`GpuSupercell::ranges`].
#[derive(Debug)]
pub struct GpuRanges<'a> {
    kernel: &'a GpuSupercell,
    cell: &'a Supercell<'a>,
    batch: u64,
}

impl GpuSupercell {
    /// The atoms of any range of `cell`, each range streamed as by
    /// [`stream_range`](Self::stream_range) with `batch`.
    pub fn ranges<'a>(&'a self, cell: &'a Supercell<'a>, batch: u64) -> GpuRanges<'a> {
        GpuRanges {
            kernel: self,
            cell,
            batch,
        }
    }
}

impl AtomRanges for GpuRanges<'_> {
    fn range(&mut self, atoms: std::ops::Range<u64>) -> std::io::Result<Box<dyn AtomBatches + '_>> {
        let stream = self
            .kernel
            .stream_range(self.cell, atoms, self.batch)
            .map_err(std::io::Error::other)?;
        Ok(Box::new(stream))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_stay_below_one() {
        assert!(below_one(1.0 - 1e-12) < 1.0);
        assert_eq!(below_one(0.25), 0.25);
    }
}
