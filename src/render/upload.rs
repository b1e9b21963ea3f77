//! [`GpuScene`]: a [`Scene`] on the device: the basis, its bonds, the meshes and the lines'
//! points and segments, each uploaded once and drawn from any camera. Nothing grows with the
//! number of atoms.

use super::error::RenderError;
use glam::DVec3;

use super::geom::{frac_to_cart, reciprocal, v};
use super::renderer::MAX_INSTANCES_PER_DRAW;
use super::scene::{MeshItem, Scene};
use super::style::{DepthCue, Lighting};
use super::uniforms;
use crate::gpu::Engine;

/// The lattice as the renderer needs it.
#[derive(Clone, Debug)]
pub(crate) struct LatticeInfo {
    pub reps: [u32; 3],
    pub cell: [[f64; 3]; 3],
    pub origin: DVec3,
    pub sites: u32,
    pub bonds: u32,
    /// The fractional box (relative to a cell's corner) that holds everything one cell
    /// draws: its atoms with their radii and its bonds.
    pub extent_lo: DVec3,
    pub extent_hi: DVec3,
    /// Each basis site's fractional position and drawn radius, for the lattice walk.
    pub basis: Vec<(DVec3, f64)>,
    /// Each basis bond's ends, for the lattice walk.
    pub bond_ends: Vec<BondEnds>,
    /// The cells cut away.
    pub cut: Option<super::scene::CellBox>,
    /// The surface traced through the lattice's cells.
    pub surface: Option<super::scene::TracedSurface>,
    /// Linear RGB of the + and − sides of surfaces.
    pub sides: [[f32; 3]; 2],
}

impl LatticeInfo {
    pub fn atoms(&self) -> u64 {
        self.sites as u64 * self.reps.iter().map(|&r| r as u64).product::<u64>()
    }
}

/// A basis bond as the lattice walk needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BondEnds {
    /// Fractional position of its near atom, and of its far atom (shifted into its cell).
    pub a: DVec3,
    pub b: DVec3,
    /// The shift to the far atom's cell.
    pub shift: [i32; 3],
    pub radius: f64,
    /// The drawn radii of its two atoms.
    pub atom_radii: [f64; 2],
}

/// The scene's polylines on the device: a ball per point (drawn by the atoms' pipeline) and a
/// cylinder per segment (the bonds'), with a frame of one cell at the scene's centre.
pub(crate) struct GpuLines {
    /// The frame uniform: the camera's, with the lattice replaced by one cell at the centre.
    pub frame: wgpu::Buffer,
    pub balls: wgpu::Buffer,
    pub segments: wgpu::Buffer,
    pub ball_count: u32,
    pub segment_count: u32,
}

/// A mesh on the device.
pub(crate) struct GpuMesh {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    /// Its slot in the mesh uniform buffer.
    pub slot: u32,
    pub item: MeshItem,
}

/// A scene uploaded to the device by [`Renderer::upload`](super::Renderer::upload).
pub struct GpuScene {
    pub(crate) frame: wgpu::Buffer,
    pub(crate) sites: wgpu::Buffer,
    pub(crate) bonds: wgpu::Buffer,
    pub(crate) mesh_params: wgpu::Buffer,
    /// The mesh uniforms as uploaded; the renderer sets each copy order per view.
    pub(crate) mesh_uniforms: Vec<uniforms::Mesh>,
    pub(crate) meshes: Vec<GpuMesh>,
    pub(crate) lines: Option<GpuLines>,
    pub(crate) lattice: Option<LatticeInfo>,
    /// Positions go to the device relative to this point, where f32 is most precise.
    pub(crate) centre: DVec3,
    pub(crate) lighting: Lighting,
    pub(crate) depth_cue: DepthCue,
    pub(crate) mesh_stride: u64,
}

impl GpuScene {
    /// Atoms in the scene.
    pub fn atoms(&self) -> u64 {
        self.lattice.as_ref().map_or(0, |l| l.atoms())
    }

    pub(crate) fn new(engine: &Engine, scene: &Scene) -> Result<GpuScene, RenderError> {
        scene.check()?;
        let device = engine.device();
        let style = &scene.style;
        let hull = scene.hull();
        let centre = if hull.is_empty() {
            DVec3::ZERO
        } else {
            let lo = hull.iter().fold(DVec3::INFINITY, |m, &p| m.min(v(p)));
            let hi = hull.iter().fold(DVec3::NEG_INFINITY, |m, &p| m.max(v(p)));
            (lo + hi) / 2.0
        };
        let mut site_data = Vec::new();
        let mut bond_data = Vec::new();
        let (mut basis, mut bond_ends) = (Vec::new(), Vec::new());
        let lattice = match &scene.lattice {
            Some(l) if l.atoms() > 0 => {
                let c = &l.crystal;
                let recip = reciprocal(&c.cell).ok_or_else(|| RenderError::Lattice("degenerate cell".into()))?;
                let reach = DVec3::from_array(recip.map(|g| g.length()));
                let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
                let mut grow = |f: [f64; 3], r: f64| {
                    lo = lo.min(v(f) - r * reach);
                    hi = hi.max(v(f) + r * reach);
                };
                for s in &c.sites {
                    let kind = &c.kinds[s.kind];
                    let r = style.radius(kind);
                    grow(s.frac, r);
                    basis.push((v(s.frac), r));
                    site_data.push(uniforms::Site {
                        pos: frac_to_cart(&c.cell, s.frac).as_vec3().to_array(),
                        radius: r as f32,
                        color: linear4(style.color(kind).linear()),
                    });
                }
                for b in &l.bonds {
                    let (si, sj) = (&c.sites[b.i], &c.sites[b.j]);
                    let fj = [0, 1, 2].map(|a| sj.frac[a] + b.shift[a] as f64);
                    grow(si.frac, style.bond_radius);
                    grow(fj, style.bond_radius);
                    let radius = |s: &crate::crystal::Site| style.radius(&c.kinds[s.kind]);
                    bond_ends.push(BondEnds {
                        a: v(si.frac),
                        b: v(fj),
                        shift: b.shift,
                        radius: style.bond_radius,
                        atom_radii: [radius(si), radius(sj)],
                    });
                    let color =
                        |kind: usize| linear4(style.bond_color.unwrap_or_else(|| style.color(&c.kinds[kind])).linear());
                    bond_data.push(uniforms::Bond {
                        a: frac_to_cart(&c.cell, si.frac).as_vec3().to_array(),
                        radius: style.bond_radius as f32,
                        b: frac_to_cart(&c.cell, fj).as_vec3().to_array(),
                        _pad: 0.0,
                        color_a: color(si.kind),
                        color_b: color(sj.kind),
                        shift: [b.shift[0], b.shift[1], b.shift[2], 0],
                    });
                }
                Some(LatticeInfo {
                    reps: l.reps,
                    cell: c.cell,
                    origin: v(l.origin),
                    sites: c.sites.len() as u32,
                    bonds: l.bonds.len() as u32,
                    extent_lo: lo,
                    extent_hi: hi,
                    basis: std::mem::take(&mut basis),
                    bond_ends: std::mem::take(&mut bond_ends),
                    cut: l.cut,
                    surface: l.surface.clone(),
                    sides: [style.plus_side.linear(), style.minus_side.linear()],
                })
            }
            _ => None,
        };
        let (mut ball_data, mut segment_data) = (Vec::new(), Vec::new());
        for l in &scene.lines {
            let color = linear4(l.color.linear());
            let at = |p: [f64; 3]| (v(p) - centre).as_vec3().to_array();
            for p in l.balls() {
                ball_data.push(uniforms::Site {
                    pos: at(p),
                    radius: l.radius as f32,
                    color,
                });
            }
            for (a, b) in l.segments() {
                segment_data.push(uniforms::Bond {
                    a: at(a),
                    radius: l.radius as f32,
                    b: at(b),
                    _pad: 0.0,
                    color_a: color,
                    color_b: color,
                    shift: [0; 4],
                });
            }
        }
        let limits = engine.limits();
        let binding = limits.max_storage_buffer_binding_size;
        for (what, count) in [("points", ball_data.len()), ("segments", segment_data.len())] {
            if count as u64 > MAX_INSTANCES_PER_DRAW {
                return Err(RenderError::Lines {
                    index: 0,
                    why: format!(
                        "together they have {count} {what}, over the {MAX_INSTANCES_PER_DRAW} one draw holds; \
                         sample them more coarsely or draw fewer"
                    ),
                });
            }
        }
        for (what, bytes) in [
            ("the lattice's basis", std::mem::size_of_val(&site_data[..]) as u64),
            ("the lattice's bonds", std::mem::size_of_val(&bond_data[..]) as u64),
            ("the lines' points", std::mem::size_of_val(&ball_data[..]) as u64),
            ("the lines' segments", std::mem::size_of_val(&segment_data[..]) as u64),
        ] {
            if bytes > binding {
                return Err(crate::gpu::GpuError::TooLarge {
                    what: what.to_string(),
                    bytes,
                    limit: binding,
                    kind: "binding",
                }
                .into());
            }
        }
        // Storage bindings cannot be empty (a polyline of one point has a ball and no segment).
        let segment_count = segment_data.len() as u32;
        if segment_data.is_empty() {
            segment_data.push(uniforms::Bond::default());
        }
        if site_data.is_empty() {
            site_data.push(uniforms::Site::default());
        }
        if bond_data.is_empty() {
            bond_data.push(uniforms::Bond::default());
        }
        let mesh_stride = (std::mem::size_of::<uniforms::Mesh>() as u64)
            .next_multiple_of(limits.min_uniform_buffer_offset_alignment as u64);
        let inner = &engine.inner;
        let buffers = inner.scoped("uploading the scene", 0, || {
            use wgpu::util::DeviceExt;
            let storage = |label, bytes: &[u8]| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytes,
                    usage: wgpu::BufferUsages::STORAGE,
                })
            };
            let sites = storage("cand-gpu render basis sites", bytemuck::cast_slice(&site_data));
            let bonds = storage("cand-gpu render basis bonds", bytemuck::cast_slice(&bond_data));
            let frame = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu render frame uniforms"),
                size: std::mem::size_of::<uniforms::Frame>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut params = vec![0u8; (mesh_stride * scene.meshes.len().max(1) as u64) as usize];
            let mut uniforms_out = vec![uniforms::Mesh::default(); scene.meshes.len()];
            let mut meshes = Vec::new();
            for (slot, item) in scene.meshes.iter().enumerate() {
                if item.mesh.indices.is_empty() || item.copies() == 0 {
                    continue;
                }
                let u = mesh_uniform(item, centre, style);
                uniforms_out[slot] = u;
                let at = slot * mesh_stride as usize;
                params[at..at + std::mem::size_of::<uniforms::Mesh>()].copy_from_slice(bytemuck::bytes_of(&u));
                let vertices: Vec<[f32; 6]> = item
                    .mesh
                    .positions
                    .iter()
                    .zip(&item.mesh.normals)
                    .map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]])
                    .collect();
                meshes.push(GpuMesh {
                    vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("cand-gpu render mesh vertices"),
                        contents: bytemuck::cast_slice(&vertices),
                        usage: wgpu::BufferUsages::VERTEX,
                    }),
                    indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("cand-gpu render mesh indices"),
                        contents: bytemuck::cast_slice(&item.mesh.indices),
                        // Transparent meshes are re-sorted back to front for every view.
                        usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
                    }),
                    index_count: item.mesh.indices.len() as u32,
                    slot: slot as u32,
                    item: item.clone(),
                });
            }
            let mesh_params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("cand-gpu render mesh uniforms"),
                contents: &params,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
            let lines = (!ball_data.is_empty()).then(|| GpuLines {
                frame: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cand-gpu render line frame uniforms"),
                    size: std::mem::size_of::<uniforms::Frame>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                balls: storage("cand-gpu render line points", bytemuck::cast_slice(&ball_data)),
                segments: storage("cand-gpu render line segments", bytemuck::cast_slice(&segment_data)),
                ball_count: ball_data.len() as u32,
                segment_count,
            });
            (frame, sites, bonds, mesh_params, uniforms_out, meshes, lines)
        })?;
        let (frame, sites, bonds, mesh_params, mesh_uniforms, meshes, lines) = buffers;
        Ok(GpuScene {
            frame,
            sites,
            bonds,
            mesh_params,
            mesh_uniforms,
            meshes,
            lines,
            lattice,
            centre,
            lighting: style.lighting,
            depth_cue: style.depth_cue,
            mesh_stride,
        })
    }
}

fn linear4(c: [f32; 3]) -> [f32; 4] {
    [c[0], c[1], c[2], 1.0]
}

fn mesh_uniform(item: &MeshItem, centre: DVec3, style: &super::style::Style) -> uniforms::Mesh {
    let clip = item
        .clip
        .and_then(|b| Some((reciprocal(&b.edges)?, v(b.origin) - v(item.origin))));
    let o = (v(item.origin) - centre).as_vec3();
    let plus = style.plus_side.linear();
    uniforms::Mesh {
        origin: o.extend(0.0).to_array(),
        cell: item.cell.map(|v| [v[0] as f32, v[1] as f32, v[2] as f32, 0.0]),
        repeat: [item.repeat[0], item.repeat[1], item.repeat[2], 0],
        clip: clip
            .map_or([DVec3::ZERO; 3], |c| c.0)
            .map(|g| g.as_vec3().extend(0.0).to_array()),
        clip_origin: clip.map_or([0.0; 4], |c| c.1.as_vec3().extend(0.0).to_array()),
        plus: [plus[0], plus[1], plus[2], item.opacity],
        minus: linear4(style.minus_side.linear()),
        flags: [u32::from(clip.is_some()), 0, 0, 0],
    }
}
