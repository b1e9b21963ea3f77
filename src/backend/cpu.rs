//! The CPU reference as a [`Backend`]: f64 sampling rounded to f32, marching cubes, the foci
//! search and the supercell's closed form, all on the host.

use super::planes::{host_cubes, HostPlanes};
use super::{slab_planes, Atoms, Backend, MeshField, SlabMarcher};
use crate::budget::BudgetError;
use crate::cpu::foci::Focus;
use crate::cpu::mc::{self, Gradient, MeshCount, Params, Scratch, Slab, TileMesh};
use crate::cpu::Cpu;
use crate::crystal::Supercell;
use crate::grid::Domain;
use crate::model::{Expr, FociField, Model, PeriodicSurface};
use crate::stream::TileSource;
use crate::Error;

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
        let step = host_cubes(params.shape, max_samples);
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

    fn foci(&self, model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, Error> {
        Ok(crate::cpu::foci::foci(model, field, res)?)
    }

    fn supercell<'a>(&'a self, _cell: &'a Supercell<'a>) -> Result<Atoms<'a>, Error> {
        Ok(Atoms::FromIndices { why: None })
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
