//! The CPU reference as a [`Backend`]: f64 sampling rounded to f32, marching cubes, the foci
//! search and the supercell's closed form, all on the host.

use super::{slab_planes, Atoms, Backend, MeshField, SlabMarcher};
use crate::atoms::foci::Focus;
use crate::atoms::report::BuildError;
use crate::atoms::Supercell;
use crate::budget::BudgetError;
use crate::grid::Domain;
use crate::mesh::mc::{self, Gradient, MeshCount, Params, Scratch, Slab, TileMesh};
use crate::mesh::sample::Planes;
use crate::model::{Expr, FociField, Model, PeriodicSurface};
use crate::stream::TileSource;
use crate::Error;

/// The CPU reference backend: every stage on the host, in f64 where it samples.
#[derive(Clone, Copy, Debug, Default)]
pub struct Cpu;

impl Backend for Cpu {
    fn name(&self) -> String {
        "the CPU".into()
    }

    fn sampler(&self, expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain) -> Result<Box<dyn TileSource>, Error> {
        Ok(Box::new(crate::cpu::Evaluator::new(expr, surfaces, domain)?))
    }

    fn marcher<'a>(
        &'a self,
        field: MeshField<'a>,
        params: Params,
        max_samples: u64,
    ) -> Result<Box<dyn SlabMarcher + 'a>, Error> {
        let (source, wrap) = HostPlanes::source(self, field)?;
        let plane = plane_len(params.shape) as u64;
        let step = (max_samples / plane).saturating_sub(1).clamp(1, params.shape[0].max(1));
        Ok(Box::new(CpuMarcher {
            planes: HostPlanes::new(source, wrap),
            params,
            step,
            scratch: Scratch::default(),
        }))
    }

    fn volume(
        &self,
        values: &[f32],
        params: &Params,
        check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<f64, Error> {
        let slab = Slab {
            values,
            x0: 0,
            planes: params.shape[0] as usize + 1,
        };
        let mut tm = TileMesh::default();
        let p = Params { keys: false, ..*params };
        mc::extract_checked(&slab, &p, None, &mut Scratch::default(), &mut tm, check)?;
        Ok(mc::volume_of(&tm))
    }

    fn foci(&self, model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, BuildError> {
        Ok(crate::atoms::foci::foci(model, field, res)?)
    }

    fn supercell<'a>(&'a self, _cell: &'a Supercell<'a>) -> Result<Atoms<'a>, Error> {
        Ok(Atoms::FromIndices { why: None })
    }
}

/// The values of one lattice plane: `(ny + 1) · (nz + 1)`.
pub(super) fn plane_len(shape: [u64; 3]) -> usize {
    ((shape[1] + 1) * (shape[2] + 1)) as usize
}

/// A field's lattice planes in host memory, slab after slab: the plane two slabs share is
/// carried over, not sampled again.
pub(super) struct HostPlanes<'a> {
    source: Source<'a>,
    wrap: bool,
    /// The last slab's samples, and the x of its last plane.
    pub values: Vec<f32>,
    last: Option<u64>,
    tmp: Vec<f32>,
}

/// A sampler the marcher made (the model's field) or one it was lent.
pub(super) enum Source<'a> {
    Owned(Box<dyn TileSource>),
    Lent(&'a dyn TileSource),
}

impl<'a> HostPlanes<'a> {
    /// The host source of `field`: the CPU evaluator of a model's field, or the field given.
    pub fn source(cpu: &Cpu, field: MeshField<'a>) -> Result<(Source<'a>, bool), Error> {
        Ok(match field {
            MeshField::Model {
                expr,
                surfaces,
                domain,
                wrap,
            } => (Source::Owned(cpu.sampler(expr, surfaces, domain)?), wrap),
            MeshField::Host { source, wrap } => (Source::Lent(source), wrap),
        })
    }

    pub fn new(source: Source<'a>, wrap: bool) -> Self {
        HostPlanes {
            source,
            wrap,
            values: Vec::new(),
            last: None,
            tmp: Vec::new(),
        }
    }

    /// Fills [`values`](Self::values) with lattice planes `x0 ..= x1` of a mesh of `shape`.
    pub fn fill(&mut self, x0: u64, x1: u64, shape: [u64; 3]) -> Result<(), Error> {
        let plane = plane_len(shape);
        let planes = slab_planes(x0, x1);
        let carried = usize::from(self.last == Some(x0) && self.values.len() >= plane);
        if carried == 1 {
            let last = self.values.len() - plane;
            self.values.copy_within(last.., 0);
        }
        self.values.resize(planes * plane, 0.0);
        let source: &dyn TileSource = match &self.source {
            Source::Owned(s) => s.as_ref(),
            Source::Lent(s) => *s,
        };
        let result = Planes {
            source,
            shape,
            wrap: self.wrap,
        }
        .fill(
            x0 + carried as u64,
            planes - carried,
            &mut self.values[carried * plane..],
            &mut self.tmp,
        );
        self.last = result.is_ok().then_some(x1);
        result
    }
}

struct CpuMarcher<'a> {
    planes: HostPlanes<'a>,
    params: Params,
    step: u64,
    scratch: Scratch,
}

impl SlabMarcher for CpuMarcher<'_> {
    fn cubes_per_slab(&self) -> u64 {
        self.step
    }

    fn mesh(
        &mut self,
        x0: u64,
        x1: u64,
        gradient: Option<&dyn Gradient>,
        out: &mut TileMesh,
        check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<(), Error> {
        self.planes.fill(x0, x1, self.params.shape)?;
        let slab = Slab {
            values: &self.planes.values,
            x0,
            planes: slab_planes(x0, x1),
        };
        mc::extract_checked(&slab, &self.params, gradient, &mut self.scratch, out, check)?;
        Ok(())
    }
}
