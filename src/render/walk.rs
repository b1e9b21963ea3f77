//! The lattice walk (`wgsl/render_lattice.wgsl`): a perfect lattice ray cast at the cost of
//! its pixels. This module plans it for one camera: which basis spheres and bonds reach into
//! a cell (as offsets from the cell to the cell holding each), the box of cells a ray walks,
//! and the uniform.
//!
//! A sphere of radius r round fractional position f reaches along axis a at most r·|g_a|
//! (g_a the reciprocal vector) from f: a cell c holds it when the cell holding the atom,
//! c + o, has o_a in (−f_a − h_a, 1 − f_a + h_a) on every axis. A bond reaches as far as the
//! box round its two ends.

use glam::{DMat4, DVec3};

use super::error::RenderError;
use super::geom::{frac_to_cart, reciprocal};
use super::renderer::{RenderSettings, Renderer};
use super::scene::MAX_TRACED_TERMS;
use super::uniforms;
use super::upload::{GpuScene, LatticeInfo};
use super::view::Camera;
use crate::model::PeriodicSurface;

/// The most spheres one cell may test (they sit in a uniform array of this length); a lattice
/// whose atoms reach further (radii of many cells) is drawn instanced.
pub const MAX_WALK_ENTRIES: usize = 1024;

/// The most bonds one cell may test.
pub const MAX_WALK_BONDS: usize = 512;

/// The most spheres, and the most bonds, baked into the walk's code as constants; more are
/// read from the uniform arrays.
pub const MAX_BAKED: usize = 64;

/// Baked walk pipelines kept per renderer.
const BAKED_KEPT: usize = 4;

/// The most sphere-tracing steps a ray takes through one cell of a traced surface.
pub const TRACE_STEPS: u32 = 256;

/// How far from a pixel's centre its sample rays lie, pixels: the standard 4× pattern lies
/// within 0.4, and the rest allows for rays off the axis of a perspective view (the shader
/// scales it by the distance).
const SPREAD_PIXELS: f64 = 0.5;

/// The walk of one lattice for one camera.
pub(super) struct WalkPlan {
    pub(super) uniform: uniforms::Walk,
    /// The spheres that reach into a cell.
    pub(super) spheres: Vec<uniforms::WalkSphere>,
    /// The bonds that reach into a cell.
    pub(super) bonds: Vec<uniforms::WalkBond>,
    /// The traced surface's terms (none without one).
    pub(super) terms: Vec<uniforms::TraceTerm>,
}

/// The traced surface of `lattice` for the walk: its terms with world wave vectors (k =
/// 2π Σ (h_i/λ) g_i over the reciprocal vectors g_i), the uniform's `trace` (level, the bound
/// L on |∇φ| of [`gradient_bound`](super::geom::gradient_bound), the stopping distance) and
/// its cells; nothing without one.
fn traced(lattice: &LatticeInfo, recip: &[DVec3; 3]) -> Traced {
    let Some(t) = &lattice.surface else {
        return Traced {
            terms: Vec::new(),
            bound: 1.0,
            trace: [0.0, 1.0, 1.0, 0.0],
            cells: ([0; 3], [0; 3]),
        };
    };
    let mut ak = Vec::new();
    let terms: Vec<_> = t
        .surface
        .terms
        .iter()
        .filter(|w| w.a != 0.0)
        .map(|w| {
            let k = super::geom::wave_vector(w, recip);
            ak.push(w.a * k);
            uniforms::TraceTerm {
                k: [k.x as f32, k.y as f32, k.z as f32, w.a as f32],
                p: [w.p as f32, 0.0, 0.0, 0.0],
            }
        })
        .collect();
    // Steps end this close to the surface: far below a pixel at any size a cell is drawn.
    let volume = 1.0 / recip[0].dot(recip[1].cross(recip[2])).abs();
    let stop = 1e-4 * volume.cbrt();
    let bound = super::geom::gradient_bound(&ak).max(f64::MIN_POSITIVE);
    Traced {
        terms,
        bound,
        trace: [t.surface.level as f32, bound as f32, stop as f32, 0.0],
        cells: (t.cells.lo.map(|x| x as i32), t.cells.hi.map(|x| x as i32)),
    }
}

/// What the walk's uniform and tables hold of a traced surface.
struct Traced {
    terms: Vec<uniforms::TraceTerm>,
    /// The bound L on |∇φ| (world units).
    bound: f64,
    /// Level, bound on |∇φ|, stopping distance.
    trace: [f32; 4],
    /// Its cells, [lo, hi).
    cells: ([i32; 3], [i32; 3]),
}

/// The offsets o (from a cell to the cell holding an item) of an item whose fractional box,
/// relative to its own cell, is [lo, hi]: those with o + lo < 1 and o + hi > 0 on every axis.
fn offsets(lo: DVec3, hi: DVec3) -> impl Iterator<Item = [i32; 3]> {
    let first = [0, 1, 2].map(|k| (-hi[k]).floor() as i32 + 1);
    let last = [0, 1, 2].map(|k| (1.0 - lo[k]).ceil() as i32 - 1);
    (first[0]..=last[0])
        .flat_map(move |x| (first[1]..=last[1]).flat_map(move |y| (first[2]..=last[2]).map(move |z| [x, y, z])))
}

/// Whether two of the spheres that reach into a cell meet, or one may meet the traced surface
/// (it may where |φ − level| at the centre is at most L·r, L = `bound` the bound on |∇φ|).
/// Spheres that meet do so in some cell, which lists both. Apart, two spheres keep their order
/// along all of a pixel's rays, so only then need the walk bound how far their depths move
/// over the samples. Centres are relative to a cell's corner; `recip` takes them to
/// fractional coordinates, where the surface is given.
fn spheres_meet(
    spheres: &[uniforms::WalkSphere],
    surface: Option<&PeriodicSurface>,
    recip: &[DVec3; 3],
    bound: f64,
) -> bool {
    let centre = |e: &uniforms::WalkSphere| DVec3::from_array([0, 1, 2].map(|k| e.centre[k] as f64));
    let near_surface = |c: DVec3, r: f64| surface.is_some_and(|s| s.eval(recip.map(|g| g.dot(c))).abs() <= bound * r);
    spheres.iter().enumerate().any(|(i, a)| {
        let (ca, ra) = (centre(a), a.centre[3] as f64);
        near_surface(ca, ra)
            || spheres[i + 1..]
                .iter()
                .any(|b| (centre(b) - ca).length() < ra + b.centre[3] as f64)
    })
}

/// The plan for `lattice` seen by `camera` at `settings`' size with supersampling `ss`;
/// `None` when a cell would test more than [`MAX_WALK_ENTRIES`] spheres or bonds, or the
/// cell is degenerate.
pub(super) fn plan(
    lattice: &LatticeInfo,
    centre: DVec3,
    camera: &Camera,
    settings: &RenderSettings,
    ss: u32,
) -> Option<WalkPlan> {
    let recip = reciprocal(&lattice.cell)?;
    let reach = DVec3::from_array(recip.map(|g| g.length()));
    let [_, hy] = camera.half_extent(settings.width as f64 / settings.height as f64);
    let spread = SPREAD_PIXELS * 2.0 * hy / (settings.height * ss) as f64;
    // Boxes grown a little, so that rounding never drops a cell an item touches.
    let pad = DVec3::splat(1e-6);
    // The range of offsets over every item, for the walk's box and its interior.
    let (mut o_lo, mut o_hi) = ([i32::MAX; 3], [i32::MIN; 3]);
    let mut seen = |o: [i32; 3]| {
        for k in 0..3 {
            o_lo[k] = o_lo[k].min(o[k]);
            o_hi[k] = o_hi[k].max(o[k]);
        }
    };
    let mut spheres = Vec::new();
    for (i, &(f, r)) in lattice.basis.iter().enumerate() {
        for o in offsets(f - r * reach - pad, f + r * reach + pad) {
            seen(o);
            let c = frac_to_cart(&lattice.cell, (f + DVec3::from_array(o.map(f64::from))).to_array());
            spheres.push(uniforms::WalkSphere {
                centre: [c.x as f32, c.y as f32, c.z as f32, r as f32],
                at: [o[0], o[1], o[2], i as i32],
            });
            if spheres.len() > MAX_WALK_ENTRIES {
                return None;
            }
        }
    }
    let mut bonds = Vec::new();
    for (i, e) in lattice.bond_ends.iter().enumerate() {
        let (a, b, shift, r, [ra, rb]) = (e.a, e.b, e.shift, e.radius, e.atom_radii);
        // Only the part outside both atoms shows: the rest, caps included, lies inside a
        // sphere that is drawn (a bond is drawn only with both its atoms).
        let (pa, pb) = (
            frac_to_cart(&lattice.cell, a.to_array()),
            frac_to_cart(&lattice.cell, b.to_array()),
        );
        let length = (pb - pa).length();
        let hidden = |rs: f64| if rs > r { (rs * rs - r * r).sqrt() } else { 0.0 };
        let (sa, sb) = (hidden(ra), hidden(rb));
        if length <= 0.0 || sa + sb >= length {
            continue;
        }
        let e = (pb - pa) / length;
        let (qa, qb) = (pa + e * sa, pb - e * sb);
        let split = ((0.5 * length - sa) / (length - sa - sb)).clamp(0.0, 1.0);
        let to_frac = |p: DVec3| DVec3::from_array(recip.map(|g| g.dot(p)));
        let (fa, fb) = (to_frac(qa), to_frac(qb));
        for o in offsets(fa.min(fb) - r * reach - pad, fa.max(fb) + r * reach + pad) {
            let far = [0, 1, 2].map(|k| o[k] + shift[k]);
            seen(o);
            seen(far);
            let step = frac_to_cart(&lattice.cell, o.map(f64::from));
            let (ca, cb) = (qa + step, qb + step);
            bonds.push(uniforms::WalkBond {
                a: [ca.x as f32, ca.y as f32, ca.z as f32, r as f32],
                b: [cb.x as f32, cb.y as f32, cb.z as f32, split as f32],
                at: [o[0], o[1], o[2], i as i32],
                far: [far[0], far[1], far[2], 0],
            });
            if bonds.len() > MAX_WALK_BONDS {
                return None;
            }
        }
    }
    if spheres.is_empty() && bonds.is_empty() {
        return None;
    }
    // A cell c is walked when some item it holds belongs to a cell q = c + o of the lattice,
    // and every item it holds does when c + o lies in the lattice for every o.
    let reps = lattice.reps.map(|r| r as i32);
    let lo = [0, 1, 2].map(|k| -o_hi[k]);
    let hi = [0, 1, 2].map(|k| reps[k] - o_lo[k]);
    let inner_lo = [0, 1, 2].map(|k| -o_lo[k]);
    let inner_hi = [0, 1, 2].map(|k| reps[k] - o_hi[k]);
    let steps: i64 = (0..3).map(|k| (hi[k] - lo[k]) as i64).sum::<i64>() + 3;
    // The cut, and the cells whose items may belong to it.
    let (cut_lo, cut_hi) = lattice
        .cut
        .map_or(([0; 3], [0; 3]), |c| (c.lo.map(|x| x as i32), c.hi.map(|x| x as i32)));
    let near_cut_lo = [0, 1, 2].map(|k| cut_lo[k] - o_hi[k]);
    let near_cut_hi = [0, 1, 2].map(|k| cut_hi[k] - o_lo[k]);
    let Traced {
        terms,
        bound,
        trace,
        cells: surface,
    } = traced(lattice, &recip);
    let meet = spheres_meet(&spheres, lattice.surface.as_ref().map(|t| &t.surface), &recip, bound);
    let to_world = DMat4::from_cols_array_2d(&camera.view_matrix(centre.to_array())).inverse();
    let v4 = |d: DVec3| d.as_vec3().extend(0.0).to_array();
    let i4 = |a: [i32; 3]| [a[0], a[1], a[2], 0];
    let c4 = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
    Some(WalkPlan {
        uniform: uniforms::Walk {
            to_world: to_world.as_mat4().to_cols_array_2d(),
            to_frac: recip.map(v4),
            lo: i4(lo),
            hi: i4(hi),
            inner_lo: i4(inner_lo),
            inner_hi: i4(inner_hi),
            near_cut_lo: i4(near_cut_lo),
            near_cut_hi: i4(near_cut_hi),
            cut_lo: i4(cut_lo),
            cut_hi: i4(cut_hi),
            surface_lo: i4(surface.0),
            surface_hi: i4(surface.1),
            trace,
            plus: c4(lattice.sides[0]),
            minus: c4(lattice.sides[1]),
            counts: [
                spheres.len() as u32,
                bonds.len() as u32,
                steps.min(u32::MAX as i64) as u32,
                terms.len() as u32,
            ],
            spread: [spread as f32, if meet { 1.0 } else { 0.0 }, 0.0, 0.0],
        },
        terms,
        spheres,
        bonds,
    })
}

impl Renderer {
    /// The lattice walk's bind group for `scene` seen by `camera`, or `None` where the
    /// lattice is drawn as instances (no lattice, [`LatticeDraw::Instanced`](super::LatticeDraw::Instanced), or a basis that
    /// reaches too far for the walk).
    pub(super) fn walk_bind(
        &mut self,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        p: usize,
    ) -> Result<Option<(wgpu::BindGroup, wgpu::RenderPipeline)>, RenderError> {
        let variant = self.pipelines[p].variant;
        // A traced surface has no mesh for the instances to draw: its lattice is always walked.
        let walked = |l: &&LatticeInfo| settings.lattice.walks(l.surface.is_some());
        let Some(lattice) = scene.lattice.as_ref().filter(walked) else {
            return Ok(None);
        };
        let Some(plan) = plan(lattice, scene.centre, camera, settings, variant.ss) else {
            if lattice.surface.is_some() {
                return Err(RenderError::Lattice(format!(
                    "its atoms reach over more cells than the lattice walk holds ({MAX_WALK_ENTRIES} spheres or \
                     {MAX_WALK_BONDS} bonds per cell), and only the walk draws a traced surface; draw the surface \
                     as a mesh"
                )));
            }
            return Ok(None);
        };
        let pipeline = self.walk_pipeline(p, &plan)?;
        let device = self.engine.device();
        let bind = self.engine.inner.scoped("planning the lattice walk", 0, || {
            use wgpu::util::DeviceExt;
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu render lattice walk uniforms"),
                contents: bytemuck::bytes_of(&plan.uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            // The uniform arrays have a fixed length.
            let mut spheres = plan.spheres.clone();
            spheres.resize(MAX_WALK_ENTRIES, uniforms::WalkSphere::default());
            let spheres = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu render lattice walk spheres"),
                contents: bytemuck::cast_slice(&spheres),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let mut bonds = plan.bonds.clone();
            bonds.resize(MAX_WALK_BONDS, uniforms::WalkBond::default());
            let bonds = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu render lattice walk bonds"),
                contents: bytemuck::cast_slice(&bonds),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let mut terms = plan.terms.clone();
            terms.resize(MAX_TRACED_TERMS, uniforms::TraceTerm::default());
            let terms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu render traced surface terms"),
                contents: bytemuck::cast_slice(&terms),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu render lattice walk bind group"),
                layout: &self.layouts.walk,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: scene.frame.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: scene.sites.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: scene.bonds.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: uniform.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: spheres.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 7,
                        resource: bonds.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 8,
                        resource: terms.as_entire_binding(),
                    },
                ],
            })
        })?;
        Ok(Some((bind, pipeline)))
    }

    /// The walk's pipeline for `plan`: with its spheres and bonds baked in when there are at
    /// most [`MAX_BAKED`] of each (compiled once per basis and variant, the last few kept),
    /// else the loop form of the variant.
    fn walk_pipeline(&mut self, p: usize, plan: &WalkPlan) -> Result<wgpu::RenderPipeline, RenderError> {
        let variant = self.pipelines[p].variant;
        if plan.spheres.len() > MAX_BAKED || plan.bonds.len() > MAX_BAKED {
            return Ok(self.pipelines[p].lattice.clone());
        }
        let key = [
            bytemuck::cast_slice::<_, u8>(&plan.spheres),
            bytemuck::cast_slice(&plan.bonds),
            bytemuck::cast_slice(&plan.terms),
        ]
        .concat();
        if let Some((_, _, pipeline)) = self.baked.iter().find(|(v, k, _)| *v == variant && *k == key) {
            return Ok(pipeline.clone());
        }
        let source = super::shaders::baked_lattice(&variant, &plan.spheres, &plan.bonds, &plan.terms);
        let module = super::pipelines::module(&self.engine, "wgsl/render_lattice.wgsl (baked)", source, variant)?;
        let pipeline = super::pipelines::lattice_pipeline(&self.engine, &self.layouts, variant, &module)?;
        if self.baked.len() >= BAKED_KEPT {
            self.baked.remove(0);
        }
        self.baked.push((variant, key, pipeline.clone()));
        Ok(pipeline)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::Projection;

    fn lattice(reps: [u32; 3], basis: Vec<(DVec3, f64)>) -> LatticeInfo {
        let cell = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]];
        LatticeInfo {
            reps,
            cell,
            origin: DVec3::ZERO,
            sites: basis.len() as u32,
            bonds: 0,
            extent_lo: DVec3::ZERO,
            extent_hi: DVec3::ONE,
            basis,
            bond_ends: Vec::new(),
            cut: None,
            surface: None,
            sides: [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
        }
    }

    fn camera() -> Camera {
        let points = [[0.0; 3], [8.0; 3]];
        Camera::frame(
            &points,
            0.5,
            [0.0, 0.0, -1.0],
            [0.0, 1.0, 0.0],
            Projection::Orthographic,
            1.0,
            0.04,
        )
        .unwrap()
    }

    #[test]
    fn a_corner_atom_reaches_the_eight_cells_round_it_and_a_centre_atom_its_own() {
        // Radius 0.5 in a cell of 2: a quarter of the cell, far below the next cells.
        let l = lattice([4; 3], vec![(DVec3::ZERO, 0.5), (DVec3::splat(0.5), 0.5)]);
        let p = plan(&l, DVec3::ZERO, &camera(), &RenderSettings::new(64, 64), 1).unwrap();
        let close = &p.spheres[..];
        let corner: Vec<_> = close.iter().filter(|e| e.at[3] == 0).collect();
        let centre: Vec<_> = close.iter().filter(|e| e.at[3] == 1).collect();
        assert_eq!(centre.len(), 1);
        assert_eq!(centre[0].at, [0, 0, 0, 1]);
        assert_eq!(centre[0].centre, [1.0, 1.0, 1.0, 0.5]);
        assert_eq!(corner.len(), 8);
        assert!(corner.iter().all(|e| (0..3).all(|k| e.at[k] == 0 || e.at[k] == 1)));
        // Each centre is relative to the walked cell: the corner atom of the cell at +x.
        let x = corner.iter().find(|e| e.at[..3] == [1, 0, 0]).unwrap();
        assert_eq!(x.centre, [2.0, 0.0, 0.0, 0.5]);
        assert_eq!(p.uniform.counts[..2], [9, 0]);
        // The corner atoms of the cells past the last reach back into the lattice's box.
        assert_eq!(p.uniform.lo, [-1, -1, -1, 0]);
        assert_eq!(p.uniform.hi, [4, 4, 4, 0]);
        assert_eq!(p.uniform.inner_lo, [0, 0, 0, 0]);
        assert_eq!(p.uniform.inner_hi, [3, 3, 3, 0]);
    }

    #[test]
    fn radii_of_many_cells_fall_back_to_instances() {
        let l = lattice([2; 3], vec![(DVec3::ZERO, 40.0)]);
        assert!(plan(&l, DVec3::ZERO, &camera(), &RenderSettings::new(64, 64), 1).is_none());
    }

    #[test]
    fn the_inverse_view_maps_the_view_axis_to_the_camera_direction() {
        let c = camera();
        let p = plan(
            &lattice([1; 3], vec![(DVec3::ZERO, 0.5)]),
            DVec3::ZERO,
            &c,
            &RenderSettings::new(8, 8),
            1,
        );
        let m = glam::Mat4::from_cols_array_2d(&p.unwrap().uniform.to_world);
        let d = m.transform_vector3(glam::Vec3::NEG_Z).as_dvec3();
        assert!((d - DVec3::from_array(c.forward)).length() < 1e-6);
    }
}
