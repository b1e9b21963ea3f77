//! The GPU engine as a [`Backend`]: the model's field sampled on the device and meshed there,
//! the foci search's grid and candidates on the device, supercells from atom indices there.

use super::planes::{host_cubes, plane_len, HostPlanes, Source};
use super::{slab_planes, Atoms, Backend, MeshField, SlabMarcher};
use crate::budget::BudgetError;
use crate::cpu::foci::Focus;
use crate::cpu::mc::{Gradient, MeshCount, Params, TileMesh};
use crate::crystal::Supercell;
use crate::crystal::{AtomBatches, AtomRanges};
use crate::gpu::{Engine, GpuError, GpuEvaluator, GpuFoci, GpuMarcher, GpuSupercell, SlabField};
use crate::grid::Domain;
use crate::model::{Expr, FociField, Model, PeriodicSurface};
use crate::stream::TileSource;
use crate::Error;

impl Backend for Engine {
    fn name(&self) -> String {
        self.adapter_info().name.clone()
    }

    fn engine(&self) -> Option<&Engine> {
        Some(self)
    }

    fn sampler(&self, expr: &Expr, surfaces: &[PeriodicSurface], domain: Domain) -> Result<Box<dyn TileSource>, Error> {
        Ok(Box::new(self.evaluator(expr, surfaces, domain)?))
    }

    fn marcher<'a>(
        &'a self,
        field: MeshField<'a>,
        params: Params,
        max_samples: u64,
    ) -> Result<Box<dyn SlabMarcher + 'a>, Error> {
        let marcher = GpuMarcher::new(self)?;
        let shape = params.shape;
        let device = marcher.max_planes(shape).saturating_sub(1).clamp(1, shape[0].max(1));
        let host = host_cubes(shape, max_samples);
        let input = match field {
            // Sampled on the device, host memory holds only the slab's mesh.
            MeshField::Model {
                expr,
                surfaces,
                domain,
                wrap,
            } => Input::Device {
                evaluator: self.evaluator(expr, surfaces, domain)?,
                wrap,
            },
            // Uploaded samples are held on the host too, within the budget.
            MeshField::Host { source, wrap } => Input::Host(HostPlanes::new(Source::Lent(source), wrap)),
        };
        let step = match input {
            Input::Device { .. } => device,
            Input::Host(_) => device.min(host),
        };
        Ok(Box::new(DeviceMarcher {
            marcher,
            input,
            params,
            step,
        }))
    }

    fn volume(
        &self,
        values: &[f32],
        params: &Params,
        _check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
    ) -> Result<f64, Error> {
        // No triangle leaves the device, so there is no mesh to check.
        let marcher = GpuMarcher::new(self)?;
        let p = Params { keys: false, ..*params };
        let shape = p.shape;
        let plane = plane_len(shape);
        let step = marcher.max_planes(shape).saturating_sub(1).max(1);
        let mut volume = 0.0;
        for x0 in (0..shape[0]).step_by(step as usize) {
            let planes = slab_planes(x0, (x0 + step).min(shape[0]));
            let slab = &values[x0 as usize * plane..(x0 as usize + planes) * plane];
            volume += marcher.volume(SlabField::Host(slab), x0, planes, &p)?;
        }
        Ok(volume)
    }

    fn foci(&self, model: &Model, field: &FociField, res: u32) -> Result<Vec<Focus>, Error> {
        Ok(GpuFoci::new(self)?.foci(model, field, res)?)
    }

    fn supercell<'a>(&'a self, cell: &'a Supercell<'a>) -> Result<Atoms<'a>, Error> {
        let kernel = GpuSupercell::new(self)?;
        match kernel.fits(cell) {
            Ok(()) => Ok(Atoms::Batches(Box::new(DeviceAtoms { kernel, cell }))),
            // A basis or an atom count beyond the kernel's limits (its uniform arrays, u32
            // indices) is replicated by the CPU path, which has none.
            Err(e @ GpuError::TooLarge { .. }) => Ok(Atoms::FromIndices {
                why: Some(e.to_string()),
            }),
            Err(e) => Err(e.into()),
        }
    }
}

enum Input<'a> {
    Device { evaluator: GpuEvaluator, wrap: bool },
    Host(HostPlanes<'a>),
}

struct DeviceMarcher<'a> {
    marcher: GpuMarcher,
    input: Input<'a>,
    params: Params,
    step: u64,
}

impl SlabMarcher for DeviceMarcher<'_> {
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
        let planes = slab_planes(x0, x1);
        let field = match &mut self.input {
            Input::Device { evaluator, wrap } => SlabField::Device { evaluator, wrap: *wrap },
            Input::Host(host) => {
                host.fill(x0, x1, self.params.shape)?;
                SlabField::Host(&host.values)
            }
        };
        self.marcher
            .extract_checked(field, x0, planes, &self.params, gradient, out, check)?;
        Ok(())
    }
}

/// Any range of a supercell's atoms from the device kernel, which it owns.
struct DeviceAtoms<'a> {
    kernel: GpuSupercell,
    cell: &'a Supercell<'a>,
}

impl AtomRanges for DeviceAtoms<'_> {
    fn range(&mut self, atoms: std::ops::Range<u64>) -> std::io::Result<Box<dyn AtomBatches + '_>> {
        let stream = self
            .kernel
            .stream_range(self.cell, atoms, 0)
            .map_err(std::io::Error::other)?;
        Ok(Box::new(stream))
    }
}
