//! Meshing a model slab by slab into a [`MeshSink`]: sample, extract, hand over, repeat.

use super::mc::{self, Gradient, MeshCount, TileMesh};
use super::sample::{check_source, is_periodic, Normals, SheetSource};
use super::{Mesh, MeshError, MeshInfo, MeshKind, MeshOptions, MeshSink, MeshTile, Side};
use crate::backend::{Backend, Cpu, MeshField, Planes};
use crate::grid::Domain;
use crate::model::Model;
use crate::stream::TileSource;
use crate::Error;
use std::ops::Range;
use std::sync::{mpsc, Arc};

pub use crate::budget::MESH_BYTES_PER_SAMPLE;

/// What a mesher's check ([`Mesher::with_check`]) is told before the mesh of a slab is
/// allocated: exact counts from the case table, for this slab and for the run so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshCounts {
    /// The slab about to be made (on the GPU, the parts of it counted so far).
    pub slab: MeshCount,
    /// The largest slab of the run, this one included: the slab buffers passed between the
    /// mesher and the writer keep the capacity of the largest they held.
    pub largest: MeshCount,
    /// Every slab so far, this one included (vertices shared by two slabs counted twice): what
    /// a sink that keeps the whole mesh holds.
    pub total: MeshCount,
}

/// A check of a mesh's exact size against a limit (see [`Mesher::with_check`]).
pub type MeshCheck = Box<dyn Fn(&MeshCounts) -> Result<(), crate::budget::BudgetError> + Send + Sync>;

/// A model's mesh over a domain, ready to be streamed into sinks.
pub struct Mesher {
    domain: Domain,
    cell: [f64; 3],
    options: MeshOptions,
    wrap: bool,
    /// A field computed on the host (a sheet's distance, or one given by
    /// [`with_source`](Mesher::with_source)); `None`: the model's own field, which the backend
    /// samples where it meshes.
    host: Option<Box<dyn TileSource>>,
    normals: Normals,
    model: Model,
    backend: Arc<dyn Backend>,
    check: Option<MeshCheck>,
    /// The planes of cubes meshed: all of them, or a part's.
    planes: Range<u64>,
}

impl Mesher {
    /// Plans the mesh of `model` over `domain`, on the CPU reference backend until
    /// [`on`](Self::on) says otherwise. Convolutions are first lowered to cosine sums ([`crate::spectral::lower`]).
    ///
    /// # Errors
    /// [`MeshError::Thickness`] for a sheet thickness that is not positive and finite,
    /// [`MeshError::Level`] for a level that is not finite, and what lowering rejects.
    pub fn new(model: &Model, domain: Domain, options: MeshOptions) -> Result<Self, Error> {
        if !options.level.is_finite() {
            return Err(MeshError::Level { got: options.level }.into());
        }
        if let MeshKind::Sheet(t) = options.kind {
            if !(t.is_finite() && t > 0.0) {
                return Err(MeshError::Thickness { got: t }.into());
            }
        }
        let model = &crate::spectral::lower(model)?;
        let wrap = is_periodic(model);
        let sampled = if wrap { domain } else { extended(domain)? };
        let (host, normals): (Option<Box<dyn TileSource>>, Normals) = match options.kind {
            MeshKind::Sheet(t) => {
                let source = SheetSource::new(model, sampled, options.level, t)?;
                (Some(Box::new(source)), Normals::new(model, 1.0, Some(options.level)))
            }
            MeshKind::Surface | MeshKind::Solid(Side::Below) => (None, Normals::new(model, 1.0, None)),
            MeshKind::Solid(Side::Above) => (None, Normals::new(model, -1.0, None)),
        };
        // What the samplers refuse is refused here, before any output exists.
        if host.is_none() {
            Cpu.sampler(&model.field(), &model.surfaces, sampled)?;
        }
        Ok(Mesher {
            domain,
            cell: model.cell,
            options,
            wrap,
            host,
            normals,
            model: model.clone(),
            backend: Arc::new(Cpu),
            check: None,
            planes: 0..domain.shape()[0],
        })
    }

    /// Samples and meshes on `backend` ([`Backend::marcher`]). On a GPU engine the field of
    /// a surface or solid is evaluated on the device and never comes to the host; a sheet's
    /// distance field, or a source given by [`with_source`](Self::with_source), is sampled on
    /// the host and uploaded. Every backend makes the mesh the CPU reference makes: the same
    /// vertices in the same order, positions within 1e-5 cell units, the same triangles.
    ///
    /// # Errors
    /// Expressions the backend cannot sample (found by preparing its sampler once), device
    /// errors.
    pub fn on(mut self, backend: Arc<dyn Backend>) -> Result<Self, Error> {
        if self.host.is_none() {
            backend.sampler(&self.model.field(), &self.model.surfaces, self.source_domain())?;
        }
        self.backend = backend;
        Ok(self)
    }

    /// [`on`](Self::on) the GPU `engine`.
    ///
    /// # Errors
    /// As [`on`](Self::on).
    pub fn on_gpu(self, engine: &crate::gpu::Engine) -> Result<Self, Error> {
        self.on(Arc::new(engine.clone()))
    }

    /// Checks every slab's exact mesh size before it is allocated: after the slab is sampled and
    /// classified, `check` is told the [`MeshCounts`]; an error from it ends the run (the sink
    /// is not finished, so a file sink leaves nothing behind).
    pub fn with_check(mut self, check: MeshCheck) -> Self {
        self.check = Some(check);
        self
    }

    /// The backend that samples and meshes.
    pub fn backend(&self) -> &dyn Backend {
        self.backend.as_ref()
    }

    /// The domain a replacement source must sample (see [`with_source`](Self::with_source)):
    /// the mesh's own for a periodic field, one more cell along each axis otherwise (the mesh
    /// needs lattice point `shape`, which only a periodic field can wrap onto sample 0).
    pub fn source_domain(&self) -> Domain {
        if self.wrap {
            self.domain
        } else {
            extended(self.domain).unwrap_or(self.domain)
        }
    }

    /// Samples the field from `source` instead, on the host (a field read from a file, say),
    /// whatever the backend: it must give the field the mesh is taken of, `model.field()` for
    /// surfaces and solids, the sheet's distance for sheets.
    ///
    /// # Errors
    /// [`MeshError::SourceDomain`] when its domain does not cover [`source_domain`](Self::source_domain).
    pub fn with_source(mut self, source: Box<dyn TileSource>) -> Result<Self, Error> {
        check_source(source.as_ref(), self.domain.shape(), self.wrap)?;
        self.host = Some(source);
        Ok(self)
    }

    /// Meshes only the cubes of x-planes `planes` (a part of the job, see
    /// [`crate::parts`]): the mesh of those cubes exactly as the whole run makes it, the same
    /// vertices in the same order, its boundary vertices on plane `planes.start` included (the
    /// first tile shares none), caps only where the domain itself ends.
    ///
    /// # Errors
    /// [`Error::Internal`] for planes that are empty or past the domain's.
    pub fn with_planes(mut self, planes: Range<u64>) -> Result<Self, Error> {
        let n = self.domain.shape()[0];
        if planes.start >= planes.end || planes.end > n {
            return Err(Error::Internal(format!(
                "planes {}..{} of a domain of {n} planes of cubes",
                planes.start, planes.end
            )));
        }
        self.planes = planes;
        Ok(self)
    }

    /// The planes of cubes meshed (all of the domain's unless [`with_planes`](Self::with_planes)).
    pub fn planes(&self) -> Range<u64> {
        self.planes.clone()
    }

    /// The domain meshed.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// The options meshed with.
    pub fn options(&self) -> &MeshOptions {
        &self.options
    }

    /// What marching cubes is told, for [`mc::extract`] on samples from [`sample`](Self::sample).
    pub fn params(&self) -> mc::Params {
        let (level, side, caps) = match self.options.kind {
            MeshKind::Surface => (self.options.level, Side::Below, false),
            MeshKind::Solid(side) => (self.options.level, side, true),
            MeshKind::Sheet(_) => (0.0, Side::Below, true),
        };
        mc::Params {
            shape: self.domain.shape(),
            res: self.domain.res,
            cell: self.cell,
            level,
            side,
            caps,
            keys: self.options.keys,
        }
    }

    /// The vertex-normal field, when normals are asked for.
    pub fn gradient(&self) -> Option<&dyn Gradient> {
        self.options.normals.then_some(&self.normals as &dyn Gradient)
    }

    /// The samples of lattice planes `x .. x + planes` (each `(ny + 1) · (nz + 1)` values).
    ///
    /// # Errors
    /// When the source fails.
    pub fn sample(&self, x: u64, planes: usize) -> Result<Vec<f32>, Error> {
        let shape = self.domain.shape();
        let mut out = vec![0.0; planes * plane_len(shape)];
        let sampler;
        let source = match &self.host {
            Some(s) => s.as_ref(),
            None => {
                sampler = self
                    .backend
                    .sampler(&self.model.field(), &self.model.surfaces, self.source_domain())?;
                sampler.as_ref()
            }
        };
        Planes {
            source,
            shape,
            wrap: self.wrap,
        }
        .fill(x, planes, &mut out, &mut Vec::new())?;
        Ok(out)
    }

    /// Meshes the domain (or its [`planes`](Self::planes)) into `sink`, slab after slab;
    /// `progress(done, total)` counts planes of cubes. The sink is finished only on success.
    ///
    /// # Errors
    /// The first sampling, extraction or sink error.
    pub fn run(&self, sink: &mut dyn MeshSink, progress: &mut dyn FnMut(u64, u64)) -> Result<(), Error> {
        let shape = self.domain.shape();
        let plane = plane_len(shape);
        let params = self.params();
        let gradient = self.gradient();
        let expr = self.model.field();
        let field = match &self.host {
            Some(source) => MeshField::Host {
                source: source.as_ref(),
                wrap: self.wrap,
            },
            None => MeshField::Model {
                expr: &expr,
                surfaces: &self.model.surfaces,
                domain: self.source_domain(),
                wrap: self.wrap,
            },
        };
        let mut marcher = self.backend.marcher(field, params, self.options.tile_samples)?;
        let step = marcher.cubes_per_slab().max(1);
        sink.begin(&MeshInfo {
            domain: self.domain,
            cell: self.cell,
            kind: self.options.kind,
            level: self.options.level,
            planes: self.planes.clone(),
        })?;
        let (to_writer, from_mesher) = mpsc::sync_channel::<(u64, TileMesh)>(1);
        let (to_mesher, spare) = mpsc::channel::<TileMesh>();
        std::thread::scope(|scope| {
            let sink = &mut *sink;
            let writer = scope.spawn(move || -> Result<(), Error> {
                for (first, tm) in from_mesher {
                    sink.write_tile(&MeshTile {
                        first,
                        shared: tm.shared,
                        positions: &tm.positions,
                        normals: &tm.normals,
                        keys: &tm.keys,
                        triangles: &tm.triangles,
                    })?;
                    // The mesher may be gone after an error; a lost buffer is fine then.
                    let _ = to_mesher.send(tm);
                }
                Ok(())
            });
            let mut result = Ok(());
            let mut first = 0u64;
            let (mut largest, mut total) = (MeshCount::default(), MeshCount::default());
            let Range { start: p0, end: p1 } = self.planes;
            for x0 in (p0..p1).step_by(step as usize) {
                let x1 = (x0 + step).min(p1);
                let planes = (x1 - x0 + 1) as usize;
                let mut tm = spare.try_recv().unwrap_or_default();
                let mut counted = MeshCount::default();
                let mut check = |part: MeshCount| match &self.check {
                    None => Ok(()),
                    Some(check) => {
                        // The GPU may count a slab in parts: they add up to the slab.
                        counted = counted.plus(part);
                        check(&MeshCounts {
                            slab: counted,
                            largest: largest.max(counted),
                            total: total.plus(counted),
                        })
                    }
                };
                let meshed = marcher.mesh(x0, x1, gradient, &mut tm, &mut check);
                if let Err(e) = meshed {
                    result = Err(e);
                    break;
                }
                let made = MeshCount {
                    vertices: tm.positions.len() as u64,
                    triangles: tm.triangles.len() as u64,
                };
                largest = largest.max(made);
                total = total.plus(made);
                // Both backends count the slab's non-finite samples; a pole is no surface.
                if tm.non_finite > 0 {
                    let (count, total) = (tm.non_finite, planes as u64 * plane as u64);
                    result = Err(if x0 == 0 && x1 == shape[0] {
                        Error::NonFinite { count, total }
                    } else {
                        Error::NonFiniteSlab {
                            count,
                            total,
                            first: x0,
                            last: x1,
                            planes: shape[0],
                        }
                    });
                    break;
                }
                // A part's first slab shares its boundary plane with no earlier tile of this
                // run: its vertices there are the part's own (a join welds them by key).
                if x0 == p0 {
                    tm.shared = 0;
                }
                let added = (tm.positions.len() - tm.shared) as u64;
                let start = first - tm.shared as u64;
                first += added;
                if to_writer.send((start, tm)).is_err() {
                    break; // the writer failed; its error is reported below
                }
                progress(x1 - p0, p1 - p0);
            }
            drop(to_writer);
            writer
                .join()
                .map_err(|_| Error::Internal("the mesh writer thread panicked".into()))??;
            result
        })?;
        sink.finish()
    }

    /// The whole mesh in memory.
    ///
    /// # Errors
    /// As [`run`](Self::run), and [`MeshError::TooManyVertices`] past 2³² − 1 vertices.
    pub fn mesh(&self) -> Result<Mesh, Error> {
        let mut mesh = Mesh::default();
        self.run(&mut mesh, &mut |_, _| {})?;
        Ok(mesh)
    }
}

/// Values in one plane of lattice points.
fn plane_len(shape: [u64; 3]) -> usize {
    ((shape[1] + 1) * (shape[2] + 1)) as usize
}

/// The domain with one more cell along each axis: it holds lattice point `shape`.
fn extended(d: Domain) -> Result<Domain, Error> {
    Ok(Domain::new(d.cells.map(|c| c.saturating_add(1)), d.res)?)
}
