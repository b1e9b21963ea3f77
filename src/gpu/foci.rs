//! [`GpuFoci`]: the foci search (§5) on the device. ρ = ∇²φ of a cosine sum is itself a
//! cosine sum and is sampled by the [`super::GpuEvaluator`]; any other field is sampled as φ
//! and differentiated by a periodic finite-difference kernel (`wgsl/foci_laplacian.wgsl`).
//! An extrema kernel (`wgsl/foci_extrema.wgsl`) then compacts the samples that beat their 26
//! periodic neighbours into a small buffer. Only those candidates come back; refinement,
//! merging and classes are [`crate::atoms::foci::refine`], shared with the CPU path.
//!
//! # Numerics
//! The grid is f32, the CPU's f64. Candidates can differ only at near-ties, where a sample
//! and a neighbour are within the grid's error of each other (1e-5 · M for sampled fields,
//! times 12 n² for a finite-difference ρ); Newton refinement from either seed reaches the
//! same focus. On the same grid the kernel and [`crate::atoms::foci::candidates`] agree
//! exactly, ties included.
//!
//! # Embedding
//! [`GpuFoci::record_laplacian`] and [`GpuFoci::record_candidates`] record the kernels into
//! the caller's encoder and leave the candidates in a device buffer ([`DeviceCandidates`],
//! layout documented there); [`GpuFoci::laplacian`] and [`GpuFoci::candidates`] are the same
//! recordings, submitted and read back.

use bytemuck::{Pod, Zeroable};

use super::engine::Engine;
use super::error::GpuError;
use super::field::GpuField;
use super::kernels::{self, Kernel};
use super::readback::read_mapped;
use crate::cpu::foci::{self, Candidate, FociError, Focus, Kind, Search};
use crate::grid::Domain;
use crate::model::{Expr, FociField, Model};

/// The extrema kernel.
pub const EXTREMA: &str = include_str!("../../wgsl/foci_extrema.wgsl");
/// The periodic finite-difference Laplacian kernel.
pub const LAPLACIAN: &str = include_str!("../../wgsl/foci_laplacian.wgsl");

/// [`RawCandidate::kind`] of a maximum (the kernel's `KIND_MAX`).
pub const KIND_MAX: u32 = 0;
/// [`RawCandidate::kind`] of a minimum (the kernel's `KIND_MIN`).
pub const KIND_MIN: u32 = 1;

/// The extrema kernel's source for workgroups of `workgroup` lanes, after the constants it
/// shares with Rust.
pub(crate) fn extrema_source(workgroup: u32) -> String {
    kernels::source(
        &format!("const KIND_MAX: u32 = {KIND_MAX}u;\nconst KIND_MIN: u32 = {KIND_MIN}u;\n\n{EXTREMA}"),
        workgroup,
    )
}

/// The Laplacian kernel's source for workgroups of `workgroup` lanes.
pub(crate) fn laplacian_source(workgroup: u32) -> String {
    kernels::source(LAPLACIAN, workgroup)
}

/// The uniform of both kernels (WGSL `struct SearchParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct SearchParams {
    /// Samples per cell edge.
    pub n: u32,
    /// f32 values per (i, j) row of the field.
    pub pitch: u32,
    /// Candidates the output buffer holds.
    pub capacity: u32,
    /// Padding to 16 bytes.
    pub _pad: u32,
}

/// One candidate as the kernel writes it (WGSL `struct Candidate`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RawCandidate {
    /// Index of the sample in C order.
    pub index: u32,
    /// [`KIND_MAX`] or [`KIND_MIN`].
    pub kind: u32,
    /// The sample and its +x, −x, +y, −y, +z, −z neighbours.
    pub stencil: [f32; 7],
}

/// Bytes of the counters in front of the candidates: candidates, then non-finite samples.
pub(crate) const COUNT_BYTES: u64 = 8;

impl RawCandidate {
    /// Bytes of one record.
    pub const BYTES: u64 = std::mem::size_of::<RawCandidate>() as u64;
}

/// The candidates of one extrema search left on the device by [`GpuFoci::record_candidates`].
///
/// # Layout
/// `buffer` starts with two `u32` counters: the candidates found, then the samples that are
/// ±∞ or NaN. Then come `capacity` records of [`RawCandidate::BYTES`] (36) bytes, each
/// [`RawCandidate`] (`index: u32`, `kind: u32` ([`KIND_MAX`] or [`KIND_MIN`]), `stencil:
/// [f32; 7]`), of which the first `min(count, capacity)` are written, in no set order. A count
/// over `capacity` means candidates were dropped: search again with room for that many.
#[derive(Clone, Debug)]
pub struct DeviceCandidates {
    /// The counters and records, [`DeviceCandidates::USAGE`].
    pub buffer: wgpu::Buffer,
    /// Records the buffer holds.
    pub capacity: u32,
}

impl DeviceCandidates {
    /// The buffer's usages (at least): a storage buffer, a copy source and destination.
    pub const USAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
        .union(wgpu::BufferUsages::COPY_SRC)
        .union(wgpu::BufferUsages::COPY_DST);

    /// Bytes of the counters and records.
    pub fn bytes(&self) -> u64 {
        COUNT_BYTES + self.capacity as u64 * RawCandidate::BYTES
    }

    /// The candidates in the first bytes of a buffer of this layout (sorted by index), or
    /// how many there were when they exceeded the capacity; and the count of non-finite
    /// samples.
    pub fn decode(b: &[u8]) -> (Result<Vec<Candidate>, u64>, u64) {
        let word = |i: usize| {
            b.get(4 * i..4 * i + 4)
                .map_or(0, |w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
        };
        let (count, non_finite) = (word(0) as u64, word(1) as u64);
        let record = RawCandidate::BYTES as usize;
        let room = (b.len().saturating_sub(COUNT_BYTES as usize) / record) as u64;
        if count > room {
            return (Err(count), non_finite);
        }
        let records = &b[COUNT_BYTES as usize..][..count as usize * record];
        let mut found: Vec<Candidate> = records
            .chunks_exact(record)
            .map(|r| {
                let c: RawCandidate = bytemuck::pod_read_unaligned(r);
                Candidate {
                    index: c.index as usize,
                    kind: if c.kind == KIND_MAX { Kind::Max } else { Kind::Min },
                    stencil: c.stencil.map(f64::from),
                }
            })
            .collect();
        found.sort_by_key(|c| c.index);
        (Ok(found), non_finite)
    }
}

/// Why a device search failed: the model cannot be searched, or the device failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum GpuFociError {
    /// The model cannot be searched (the same refusals as the CPU path).
    #[error(transparent)]
    Search(#[from] FociError),
    /// The device failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// The foci kernels compiled for one engine; reuse it for many searches.
pub struct GpuFoci {
    engine: Engine,
    extrema: Kernel,
    laplacian: Kernel,
}

impl std::fmt::Debug for GpuFoci {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuFoci")
            .field("engine", &self.engine)
            .finish_non_exhaustive()
    }
}

impl GpuFoci {
    /// Compiles the extrema and Laplacian kernels on `engine`.
    ///
    /// # Errors
    /// [`GpuError::Codegen`] if a kernel does not validate, device errors as values.
    pub fn new(engine: &Engine) -> Result<GpuFoci, GpuError> {
        let inner = &engine.inner;
        let wg = inner.config.workgroup;
        let extrema = kernels::compile(inner, "foci extrema", &extrema_source(wg), "extrema")?;
        let laplacian = kernels::compile(inner, "foci laplacian", &laplacian_source(wg), "laplacian")?;
        Ok(GpuFoci {
            engine: engine.clone(),
            extrema,
            laplacian,
        })
    }

    /// The foci of `model`'s field over one cell, searched on `res` samples per edge: the
    /// same sites as [`crate::atoms::foci::foci`] (see the module's numerics).
    ///
    /// # Errors
    /// [`GpuFociError::Search`] when the field cannot be searched (as on the CPU),
    /// [`GpuFociError::Gpu`] for device failures and grids too big for one binding.
    pub fn foci(&self, model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, GpuFociError> {
        let search = foci::search(model, field, res)?;
        let grid = self.sample(&search, res)?;
        let (found, non_finite) = self.candidates(&grid)?;
        foci::finite(non_finite, res as usize)?;
        let fine = foci::refine(&search, &found, res as usize).map_err(|e| e.for_field(field))?;
        if let Some(coarse) = foci::convergence_res(&search, res) {
            let grid = self.sample(&search, coarse)?;
            let (other, non_finite) = self.candidates(&grid)?;
            foci::finite(non_finite, coarse as usize).map_err(|e| foci::coarse_grid(e, coarse))?;
            let other = foci::refine(&search, &other, coarse as usize)?;
            foci::converged(&search, (res, fine.len()), (coarse, other.len()))?;
        }
        Ok(fine)
    }

    /// The grid whose extrema seed the foci of `search`, left on the device: the cosine sum,
    /// or φ (and its periodic Laplacian) for other fields.
    ///
    /// # Errors
    /// Device errors, fields too big for the device.
    pub fn sample(&self, search: &Search, res: u32) -> Result<GpuField, GpuError> {
        let domain =
            Domain::cube(1, res).map_err(|e| GpuError::model(format!("a foci grid of {res} samples per edge: {e}")))?;
        match search {
            Search::Analytic(s) => self
                .engine
                .evaluator(&Expr::Surface(0), std::slice::from_ref(s), domain)?
                .eval_to_device(),
            Search::Sampled {
                expr,
                surfaces,
                laplacian,
            } => {
                let phi = self.engine.evaluator(expr, surfaces, domain)?.eval_to_device()?;
                if !laplacian {
                    return Ok(phi);
                }
                let rho = GpuField::new(&self.engine, domain)?;
                self.laplacian(&phi, &rho)?;
                Ok(rho)
            }
        }
    }

    /// Writes the periodic 7-point Laplacian of `phi` into `rho` (same cubic domain), as
    /// [`crate::atoms::foci::periodic_laplacian`] does on the CPU.
    ///
    /// # Errors
    /// [`GpuError::Model`] for fields that are not one cube of the same size, device errors.
    pub fn laplacian(&self, phi: &GpuField, rho: &GpuField) -> Result<(), GpuError> {
        let n = self.cube(phi)?;
        let what = format!("the periodic Laplacian of a {n}³ grid");
        let inner = &self.engine.inner;
        let submission = inner.scoped(&what, phi.buffer().size(), || {
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu foci laplacian encoder"),
            });
            self.record_laplacian(&mut encoder, phi, rho)?;
            Ok::<_, GpuError>(inner.queue.submit([encoder.finish()]))
        })??;
        inner.wait(&what, Some(submission))
    }

    /// Records the periodic Laplacian of `phi` into `rho` into `encoder`: nothing is
    /// submitted, waited for or read back. [`laplacian`](Self::laplacian) is this, submitted
    /// and waited for.
    ///
    /// # Errors
    /// As [`laplacian`](Self::laplacian), but for device failures, which show when the
    /// caller submits.
    pub fn record_laplacian(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        phi: &GpuField,
        rho: &GpuField,
    ) -> Result<(), GpuError> {
        use wgpu::util::DeviceExt;
        let n = self.cube(phi)?;
        if rho.domain().shape() != phi.domain().shape() {
            return Err(GpuError::model("the Laplacian's output must sample the same grid as φ"));
        }
        let inner = &self.engine.inner;
        let params = SearchParams {
            n,
            pitch: phi.row_pitch() as u32,
            capacity: 0,
            _pad: 0,
        };
        let groups = kernels::grid(
            (n as u64).pow(3),
            inner.config.workgroup,
            inner.config.max_groups_per_dim,
        )?;
        let what = format!("recording the periodic Laplacian of a {n}³ grid");
        let bind = inner.scoped(&what, 0, || {
            let uniform = inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu foci params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu foci laplacian bind group"),
                layout: &self.laplacian.layout,
                entries: &[
                    kernels::entry(0, &uniform, None),
                    kernels::entry(1, phi.buffer(), None),
                    kernels::entry(2, rho.buffer(), None),
                ],
            })
        })?;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("cand-gpu foci laplacian pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.laplacian.pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], 1);
        Ok(())
    }

    /// The candidates of a cubic device grid (one periodic cell), in index order, and how many
    /// of its samples are ±∞ or NaN: the same rule, wrap and stencils as
    /// [`crate::atoms::foci::candidates`]. The buffer starts at a size that holds the usual
    /// handful; when more are found the search runs again with room for exactly that many,
    /// so none is ever dropped. A grid with non-finite samples is not searched again: its
    /// candidates are incomplete, and [`crate::atoms::foci::finite`] refuses it.
    ///
    /// # Errors
    /// [`GpuError::Model`] for a grid that is not a cube, [`GpuError::TooLarge`] when the
    /// grid or the candidates exceed one binding, device errors as values.
    pub fn candidates(&self, grid: &GpuField) -> Result<(Vec<Candidate>, u64), GpuError> {
        let n = self.cube(grid)?;
        let cells = (n as u64).pow(3);
        let mut capacity = (cells / 64).clamp(256, 1 << 16);
        loop {
            match self.try_candidates(grid, n, capacity)? {
                (_, non_finite) if non_finite > 0 => return Ok((Vec::new(), non_finite)),
                (Ok(found), _) => return Ok((found, 0)),
                // The counter says how many there are: room for all of them next time.
                (Err(count), _) => capacity = count,
            }
        }
    }

    /// One search with room for `capacity` candidates: them, or how many there were; and the
    /// count of non-finite samples.
    fn try_candidates(
        &self,
        grid: &GpuField,
        n: u32,
        capacity: u64,
    ) -> Result<(Result<Vec<Candidate>, u64>, u64), GpuError> {
        let inner = &self.engine.inner;
        let what = format!("searching a {n}³ grid for extrema");
        let capacity = u32::try_from(capacity).map_err(|_| GpuError::TooLarge {
            what: format!("{capacity} foci candidates"),
            bytes: capacity * RawCandidate::BYTES,
            limit: inner.config.max_binding,
            kind: "binding",
        })?;
        let mut encoder = inner.scoped(&what, 0, || {
            inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu foci extrema encoder"),
            })
        })?;
        let found = self.record_candidates(&mut encoder, grid, capacity)?;
        let bytes = found.bytes();
        let (buffer, submission) = inner.scoped(&what, bytes, || {
            // On CPU adapters the kernel's buffer is mapped itself; else a staging copy.
            let staging = (!inner.mappable).then(|| {
                let staging = inner.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cand-gpu foci candidates readback"),
                    size: found.buffer.size(),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                encoder.copy_buffer_to_buffer(&found.buffer, 0, &staging, 0, found.buffer.size());
                staging
            });
            (
                staging.unwrap_or_else(|| found.buffer.clone()),
                inner.queue.submit([encoder.finish()]),
            )
        })?;
        read_mapped(inner, &buffer, bytes, submission, &what, DeviceCandidates::decode)
    }

    /// Records the extrema search of a cubic device grid into `encoder`, into a new buffer
    /// with room for `capacity` candidates, and returns it: nothing is submitted, waited for
    /// or read back. After the caller submits, the buffer holds what
    /// [`candidates`](Self::candidates) reads (layout in [`DeviceCandidates`]): when its
    /// count exceeds `capacity`, search again with room for that many.
    ///
    /// # Errors
    /// [`GpuError::Model`] for a grid that is not a cube, [`GpuError::TooLarge`] when the grid
    /// or the candidates exceed one binding.
    pub fn record_candidates(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        grid: &GpuField,
        capacity: u32,
    ) -> Result<DeviceCandidates, GpuError> {
        use wgpu::util::DeviceExt;
        let n = self.cube(grid)?;
        let inner = &self.engine.inner;
        let bytes = COUNT_BYTES + capacity as u64 * RawCandidate::BYTES;
        if bytes > inner.config.max_binding {
            return Err(GpuError::TooLarge {
                what: format!("{capacity} foci candidates"),
                bytes,
                limit: inner.config.max_binding,
                kind: "binding",
            });
        }
        let params = SearchParams {
            n,
            pitch: grid.row_pitch() as u32,
            capacity,
            _pad: 0,
        };
        let groups = kernels::grid(
            (n as u64).pow(3),
            inner.config.workgroup,
            inner.config.max_groups_per_dim,
        )?;
        let what = format!("recording the extrema search of a {n}³ grid");
        let (buffer, bind) = inner.scoped(&what, bytes, || {
            let uniform = inner.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu foci params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            // Mappable as well on CPU adapters, where the blocking search maps it directly.
            let map = if inner.mappable {
                wgpu::BufferUsages::MAP_READ
            } else {
                wgpu::BufferUsages::empty()
            };
            let buffer = inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu foci candidates"),
                // Room for one record at least: the binding of `Found` is never smaller than
                // its first candidate, even with a capacity of 0.
                size: (COUNT_BYTES + capacity.max(1) as u64 * RawCandidate::BYTES)
                    .next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
                usage: DeviceCandidates::USAGE | map,
                mapped_at_creation: false,
            });
            let bind = inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu foci extrema bind group"),
                layout: &self.extrema.layout,
                entries: &[
                    kernels::entry(0, &uniform, None),
                    kernels::entry(1, grid.buffer(), None),
                    kernels::entry(2, &buffer, None),
                ],
            });
            (buffer, bind)
        })?;
        encoder.clear_buffer(&buffer, 0, Some(COUNT_BYTES));
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("cand-gpu foci extrema pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.extrema.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(groups[0], groups[1], 1);
        }
        Ok(DeviceCandidates { buffer, capacity })
    }

    /// The edge of a cubic grid that one binding holds.
    fn cube(&self, field: &GpuField) -> Result<u32, GpuError> {
        let s = field.domain().shape();
        if s[0] != s[1] || s[1] != s[2] || s[0] < 3 {
            return Err(GpuError::model(format!(
                "foci are searched on a cube of at least 3 samples per edge, not {}×{}×{}",
                s[0], s[1], s[2]
            )));
        }
        let limit = self.engine.inner.config.max_binding;
        if field.buffer().size() > limit {
            return Err(GpuError::TooLarge {
                what: format!("a foci grid of {}³ samples", s[0]),
                bytes: field.buffer().size(),
                limit,
                kind: "binding",
            });
        }
        Ok(s[0] as u32)
    }
}
