//! The CPU reference marching cubes over one slab of samples: classify, scan, emit.
//!
//! The GPU port mirrors these passes, their order and their numbering:
//!
//! 1. **classify** (one pass per lattice point and per cube): a point's *mask* says which of
//!    its slots hold a vertex ([`X_EDGE`], [`Y_EDGE`], [`Z_EDGE`]: the edge from the point
//!    along that axis crosses the level; [`CORNER_VERTEX`]: a sample on the domain boundary
//!    that is inside, when capping). A cube's *case* has bit `c` set when corner `c` is
//!    inside; its triangle count is [`TRI_COUNT`] plus the caps of its faces on the boundary.
//! 2. **scan**: per plane of x, the count of *in-plane* vertices (y, z, corner slots) and of
//!    x-edge vertices, and per plane of cubes the triangle count, prefix-summed. Vertices are
//!    ordered by the key (plane i, group, j, k, slot) with group 0 = the in-plane slots of
//!    plane i and group 1 = its x-edges. So a slab's vertices are one contiguous run of the
//!    global order, and the next slab begins with the in-plane vertices of the plane the two
//!    share: each vertex is made once, by the slab owning its edge, and numbered the same
//!    however the domain is cut into slabs.
//! 3. **emit vertices**: the position by linear interpolation along the edge (kept
//!    [`EDGE_MARGIN`] from either sample, so that vertices on distinct edges never coincide and
//!    no triangle degenerates when a sample lies exactly on the level); the normal from the
//!    analytic gradient at that position.
//! 4. **emit triangles**: per cube in (i, j, k) order, its [`TRI_EDGES`], then the caps of its
//!    boundary faces in face order; a cube edge maps to the vertex of the edge's owning point
//!    ([`EDGE_LOW`]) and axis.
//!
//! Inside means φ ≤ level ([`Side::Below`]) or φ ≥ level ([`Side::Above`]); NaN is outside.
//!
//! # What the GPU port mirrors
//!
//! * The tables of [`super::mc_tables`] as they are (upload [`TRI_COUNT`], [`TRI_EDGES`],
//!   [`CAP_COUNT`], [`CAP_TRIS`]), with the same corner, edge and face numbering.
//! * The inside test as one sign test (`sign·v ≤ sign·level`, NaN outside), on f32 samples.
//! * Edge ownership: lattice point (i, j, k) owns the edges from it along +x, +y, +z and,
//!   when capping, its own sample; a cube edge `e` belongs to the point at its
//!   [`EDGE_LOW`] corner.
//! * The vertex order (plane, group, j, k, slot): two counts per point (in-plane slots, the
//!   x edge), one exclusive scan over the (plane, group, j, k) order; triangles counted per
//!   cube ([`TRI_COUNT`] plus caps) and scanned in (i, j, k) order. The same numbers then
//!   come out of both backends.
//! * Positions from integer indices, `((idx + t) / res) · cell` with t clamped to
//!   `[EDGE_MARGIN, 1 − EDGE_MARGIN]`, so that shared samples give shared vertices.
//! * Slabs across x that share their boundary plane (carried over, not re-sampled), and the
//!   far face of a periodic field read as sample 0.

use super::mc_tables::{corner_offset, square_case, CAP_COUNT, CAP_TRIS, CORNER, EDGE_LOW, TRI_COUNT, TRI_EDGES};
use crate::budget::BudgetError;
use rayon::prelude::*;
use std::path::PathBuf;

/// Mask bit: the edge from the point along x crosses the level.
pub const X_EDGE: u8 = 1;
/// Mask bit: the edge along y crosses.
pub const Y_EDGE: u8 = 2;
/// Mask bit: the edge along z crosses.
pub const Z_EDGE: u8 = 4;
/// Mask bit: the point is an inside sample on the domain boundary (a cap corner).
pub const CORNER_VERTEX: u8 = 8;

/// The least distance of an edge vertex from either sample, as a fraction of the edge. Far
/// below the discretisation error, far above f32 rounding at any grid this engine samples.
pub const EDGE_MARGIN: f64 = 1e-3;

/// The gradient of the field at a point in cell units, pointing out of the solid: vertex normals.
pub trait Gradient: Sync {
    /// The gradient at `r` (cell units), with respect to `r`.
    fn at(&self, r: [f64; 3]) -> [f64; 3];
}

/// What one extraction needs to know besides the samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// The domain's shape in samples; the mesh spans lattice points `[0, shape]` on every axis.
    pub shape: [u64; 3],
    /// Samples per cell edge.
    pub res: [u32; 3],
    /// Physical cell lengths: positions are cell units × `cell`.
    pub cell: [f64; 3],
    /// The level meshed.
    pub level: f64,
    /// Which side of the level is inside.
    pub side: Side,
    /// Close the solid with caps on the domain boundary.
    pub caps: bool,
    /// Record owner keys.
    pub keys: bool,
}

/// Planes `x0 .. x0 + planes` of lattice points, each `(shape[1] + 1) × (shape[2] + 1)`
/// values in C order (z fastest).
#[derive(Clone, Copy, Debug)]
pub struct Slab<'a> {
    /// The samples, plane after plane.
    pub values: &'a [f32],
    /// The global x index of the first plane.
    pub x0: u64,
    /// Planes held: one more than the cubes along x.
    pub planes: usize,
}

/// Per-slab working memory, reused from slab to slab.
#[derive(Debug, Default)]
pub struct Scratch {
    inside: Vec<u8>,
    mask: Vec<u8>,
    case: Vec<u8>,
    ix: Vec<u32>,
    iyz: Vec<u32>,
}

/// The mesh of one slab: vertices in key order, triangles as indices into them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TileMesh {
    /// Vertex positions, cell units × `cell`.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals (empty without a gradient).
    pub normals: Vec<[f32; 3]>,
    /// Owner keys (empty unless asked for).
    pub keys: Vec<u64>,
    /// Triangles as indices into this slab's vertices.
    pub triangles: Vec<[u32; 3]>,
    /// Leading vertices owned by the previous slab (the in-plane vertices of plane `x0`).
    pub shared: usize,
    /// Lattice points of the slab whose sample is ±∞ or NaN (both backends count them; the
    /// mesher refuses a slab that has any).
    pub non_finite: u64,
}

#[derive(Clone, Copy, Debug, Default)]
struct PlaneCount {
    in_plane: u32,
    x_edges: u32,
    tris: u32,
}

/// What a mesh holds: its vertices and triangles, counted from the case table before any of
/// them is made (see [`count`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshCount {
    /// Vertices (edge crossings and cap corners).
    pub vertices: u64,
    /// Triangles (walls and caps).
    pub triangles: u64,
}

impl MeshCount {
    /// Both counts summed, saturating.
    pub fn plus(self, other: MeshCount) -> MeshCount {
        MeshCount {
            vertices: self.vertices.saturating_add(other.vertices),
            triangles: self.triangles.saturating_add(other.triangles),
        }
    }

    /// The larger of each count.
    pub fn max(self, other: MeshCount) -> MeshCount {
        MeshCount {
            vertices: self.vertices.max(other.vertices),
            triangles: self.triangles.max(other.triangles),
        }
    }
}

/// The exact size of the mesh [`extract`] makes of `slab`, from the classify pass alone: no
/// vertex or triangle is made. `scratch` is filled as [`extract`] fills it.
///
/// # Errors
/// [`MeshError::Allocation`] when the scratch cannot be had.
pub fn count(slab: &Slab, p: &Params, scratch: &mut Scratch) -> Result<MeshCount, MeshError> {
    let counts = classify(slab, p, scratch)?;
    Ok(total(&counts))
}

fn total(counts: &[PlaneCount]) -> MeshCount {
    counts.iter().fold(MeshCount::default(), |m, c| {
        m.plus(MeshCount {
            vertices: c.in_plane as u64 + c.x_edges as u64,
            triangles: c.tris as u64,
        })
    })
}

/// The sum of [`signed_volume`] over the triangles of `mesh`, in f64: the volume
/// of the solid a capped mesh bounds.
pub fn volume_of(mesh: &TileMesh) -> f64 {
    let at = |i: u32| mesh.positions[i as usize].map(f64::from);
    mesh.triangles.iter().map(|t| signed_volume(t.map(at))).sum()
}

/// Meshes `slab` into `out` (replacing its contents).
///
/// # Errors
/// [`MeshError::TooManyVertices`] when one slab has more than 2³² − 1 vertices,
/// [`MeshError::Allocation`] when memory for the mesh cannot be had.
pub fn extract(
    slab: &Slab,
    p: &Params,
    gradient: Option<&dyn Gradient>,
    scratch: &mut Scratch,
    out: &mut TileMesh,
) -> Result<(), MeshError> {
    extract_checked(slab, p, gradient, scratch, out, &mut |_| Ok(()))
}

/// [`extract`], with `check` told the slab's exact [`MeshCount`] after the classify pass and
/// before any vertex or triangle is allocated: an error from it ends the extraction with
/// nothing allocated for the mesh (the way a memory limit refuses a mesh that does not fit).
///
/// # Errors
/// As [`extract`], and [`MeshError::Budget`] from `check`.
pub fn extract_checked(
    slab: &Slab,
    p: &Params,
    gradient: Option<&dyn Gradient>,
    scratch: &mut Scratch,
    out: &mut TileMesh,
    check: &mut dyn FnMut(MeshCount) -> Result<(), BudgetError>,
) -> Result<(), MeshError> {
    let (ny, nz) = ((p.shape[1] + 1) as usize, (p.shape[2] + 1) as usize);
    let plane = ny * nz;
    let planes = slab.planes;
    out.non_finite = super::count_non_finite(slab.values);
    let counts = classify(slab, p, scratch)?;

    // 2. scan
    let mut vbase = Vec::with_capacity(planes + 1);
    let mut tbase = Vec::with_capacity(planes + 1);
    let (mut v, mut t) = (0u64, 0u64);
    for c in &counts {
        vbase.push(v);
        tbase.push(t);
        v += c.in_plane as u64 + c.x_edges as u64;
        t += c.tris as u64;
    }
    if v > u32::MAX as u64 {
        return Err(MeshError::TooManyVertices {
            format: "one slab",
            count: v,
            limit: u32::MAX as u64,
        });
    }
    check(MeshCount {
        vertices: v,
        triangles: t,
    })?;
    out.shared = if slab.x0 == 0 { 0 } else { counts[0].in_plane as usize };
    grow(&mut out.positions, v as usize, [0.0; 3], "the vertices of a mesh")?;
    let normals = if gradient.is_some() { v as usize } else { 0 };
    grow(&mut out.normals, normals, [0.0; 3], "the vertex normals of a mesh")?;
    let keys = if p.keys { v as usize } else { 0 };
    grow(&mut out.keys, keys, 0, "the vertex keys of a mesh")?;
    grow(&mut out.triangles, t as usize, [0; 3], "the triangles of a mesh")?;
    let Scratch {
        inside,
        mask,
        case,
        ix,
        iyz,
    } = scratch;
    let inside: &[u8] = inside;

    // 3. emit vertices
    let lens: Vec<usize> = counts.iter().map(|c| (c.in_plane + c.x_edges) as usize).collect();
    let pos = split(&mut out.positions, &lens);
    let nrm = split(
        &mut out.normals,
        &lens
            .iter()
            .map(|&l| if gradient.is_some() { l } else { 0 })
            .collect::<Vec<_>>(),
    );
    let keys = split(
        &mut out.keys,
        &lens.iter().map(|&l| if p.keys { l } else { 0 }).collect::<Vec<_>>(),
    );
    let mask: &[u8] = mask;
    pos.into_par_iter()
        .zip(nrm)
        .zip(keys)
        .zip(ix.par_chunks_mut(plane).zip(iyz.par_chunks_mut(plane)))
        .enumerate()
        .for_each(|(i, (((pos, nrm), keys), (ix, iyz)))| {
            let out = PlaneOut {
                pos,
                nrm,
                keys,
                ix,
                iyz,
            };
            let ctx = Ctx {
                values: slab.values,
                inside,
                mask,
                p,
                ny,
                nz,
            };
            ctx.emit_vertices(
                i,
                slab.x0 + i as u64,
                vbase[i] as u32,
                counts[i].in_plane as usize,
                gradient,
                out,
            );
        });

    // 4. emit triangles
    let tlens: Vec<usize> = counts.iter().map(|c| c.tris as usize).collect();
    let tris = split(&mut out.triangles, &tlens);
    let (ix, iyz): (&[u32], &[u32]) = (ix, iyz);
    let case: &[u8] = case;
    tris.into_par_iter().enumerate().for_each(|(i, tris)| {
        if i + 1 < planes {
            emit_triangles(i, slab.x0 + i as u64, ny, nz, p, case, mask, ix, iyz, tris);
        }
    });
    Ok(())
}

/// Resizes `v` to `n` items, reserving exactly what it lacks first: a failure is an error,
/// never an abort.
fn grow<T: Clone>(v: &mut Vec<T>, n: usize, fill: T, what: &'static str) -> Result<(), MeshError> {
    if n > v.capacity() {
        v.try_reserve_exact(n - v.len()).map_err(|_| MeshError::Allocation {
            what,
            bytes: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
        })?;
    }
    v.resize(n, fill);
    Ok(())
}

/// Passes 1 (inside bits) and 2 (classify) over a slab: the scratch's inside bits, masks and
/// cases, and the counts of each plane.
fn classify(slab: &Slab, p: &Params, scratch: &mut Scratch) -> Result<Vec<PlaneCount>, MeshError> {
    let (ny, nz) = ((p.shape[1] + 1) as usize, (p.shape[2] + 1) as usize);
    let plane = ny * nz;
    let planes = slab.planes;
    assert_eq!(slab.values.len(), planes * plane, "a slab holds whole planes");
    let Scratch {
        inside,
        mask,
        case,
        ix,
        iyz,
    } = scratch;
    let n = planes * plane;
    let what = "the working memory of a mesh slab";
    grow(inside, n, 0, what)?;
    grow(mask, n, 0, what)?;
    grow(case, planes * (ny - 1) * (nz - 1), 0, what)?;
    grow(ix, n, 0, what)?;
    grow(iyz, n, 0, what)?;

    // Inside as one sign test: −v ≤ −level for the upper side; NaN compares false.
    let sign = if p.side == Side::Below { 1.0f32 } else { -1.0 };
    let lv = sign * p.level as f32;
    slab.values
        .par_chunks(plane)
        .zip(inside.par_chunks_mut(plane))
        .for_each(|(v, b)| b.iter_mut().zip(v).for_each(|(b, &v)| *b = (sign * v <= lv) as u8));

    // 1. classify
    let inside: &[u8] = inside;
    Ok(mask
        .par_chunks_mut(plane)
        .zip(case.par_chunks_mut((ny - 1) * (nz - 1)))
        .enumerate()
        .map(|(i, (m, c))| classify_plane(inside, i, planes, slab.x0 + i as u64, ny, nz, p, m, c))
        .collect())
}

/// Cuts `v` into consecutive pieces of the given lengths.
fn split<'a, T>(mut v: &'a mut [T], lens: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(lens.len());
    for &n in lens {
        let (a, b) = std::mem::take(&mut v).split_at_mut(n);
        out.push(a);
        v = b;
    }
    out
}

/// The faces of cube `(gx, j, k)` that lie on the domain boundary, as a bit set over faces.
#[inline]
fn boundary_faces(gx: u64, j: usize, k: usize, ny: usize, nz: usize, shape0: u64) -> u8 {
    (gx == 0) as u8
        | ((gx + 1 == shape0) as u8) << 1
        | ((j == 0) as u8) << 2
        | ((j + 2 == ny) as u8) << 3
        | ((k == 0) as u8) << 4
        | ((k + 2 == nz) as u8) << 5
}

#[allow(clippy::too_many_arguments)]
fn classify_plane(
    inside: &[u8],
    i: usize,
    planes: usize,
    gx: u64,
    ny: usize,
    nz: usize,
    p: &Params,
    mask: &mut [u8],
    case: &mut [u8],
) -> PlaneCount {
    let plane = ny * nz;
    let cur = &inside[i * plane..(i + 1) * plane];
    let next = (i + 1 < planes).then(|| &inside[(i + 1) * plane..(i + 2) * plane]);
    let bx = gx == 0 || gx == p.shape[0];
    let mut count = PlaneCount::default();
    // Inside bits are 0 or 1, so an edge crosses where the XOR of its ends is 1. Each term is
    // a pass over a row without branches, which the compiler vectorises.
    for j in 0..ny {
        let row = &cur[j * nz..(j + 1) * nz];
        let m = &mut mask[j * nz..(j + 1) * nz];
        match next {
            Some(n) => m
                .iter_mut()
                .zip(row)
                .zip(&n[j * nz..(j + 1) * nz])
                .for_each(|((m, &a), &b)| *m = a ^ b),
            None => m.fill(0),
        }
        if j + 1 < ny {
            let down = &cur[(j + 1) * nz..(j + 2) * nz];
            m.iter_mut()
                .zip(row)
                .zip(down)
                .for_each(|((m, &a), &b)| *m |= (a ^ b) << 1);
        }
        m[..nz - 1]
            .iter_mut()
            .zip(row.windows(2))
            .for_each(|(m, w)| *m |= (w[0] ^ w[1]) << 2);
        if p.caps {
            // Cap corners: inside samples on the domain boundary.
            let whole_row = bx || j == 0 || j + 1 == ny;
            for (k, (m, &a)) in m.iter_mut().zip(row).enumerate() {
                if a != 0 && (whole_row || k == 0 || k + 1 == nz) {
                    *m |= CORNER_VERTEX;
                }
            }
        }
        let (mut x, mut yzc) = (0u32, 0u32);
        for &b in m.iter() {
            x += (b & 1) as u32;
            yzc += (b >> 1 & 1) as u32 + (b >> 2 & 1) as u32 + (b >> 3 & 1) as u32;
        }
        count.x_edges += x;
        count.in_plane += yzc;
    }
    let Some(next) = next else {
        return count;
    };
    let cz = nz - 1;
    let mut quad = vec![0u8; nz];
    for j in 0..ny - 1 {
        let (r00, r01) = (&cur[j * nz..(j + 1) * nz], &cur[(j + 1) * nz..(j + 2) * nz]);
        let (r10, r11) = (&next[j * nz..(j + 1) * nz], &next[(j + 1) * nz..(j + 2) * nz]);
        // Corner c = dx + 2 dy + 4 dz: the four corners at one z, then the four at z + 1.
        for k in 0..nz {
            quad[k] = r00[k] | r10[k] << 1 | r01[k] << 2 | r11[k] << 3;
        }
        let row = &mut case[j * cz..(j + 1) * cz];
        row.iter_mut()
            .zip(quad.windows(2))
            .for_each(|(c, q)| *c = q[0] | q[1] << 4);
        count.tris += row.iter().map(|&c| TRI_COUNT[c as usize] as u32).sum::<u32>();
        if p.caps {
            for (k, &cs) in row.iter().enumerate() {
                let faces = boundary_faces(gx, j, k, ny, nz, p.shape[0]);
                if faces != 0 {
                    for f in 0..6 {
                        if faces >> f & 1 == 1 {
                            count.tris += CAP_COUNT[f][square_case(cs, f)] as u32;
                        }
                    }
                }
            }
        }
    }
    count
}

struct PlaneOut<'a> {
    pos: &'a mut [[f32; 3]],
    nrm: &'a mut [[f32; 3]],
    keys: &'a mut [u64],
    ix: &'a mut [u32],
    iyz: &'a mut [u32],
}

struct Ctx<'a> {
    values: &'a [f32],
    inside: &'a [u8],
    mask: &'a [u8],
    p: &'a Params,
    ny: usize,
    nz: usize,
}

impl Ctx<'_> {
    #[allow(clippy::too_many_arguments)]
    fn emit_vertices(
        &self,
        i: usize,
        gx: u64,
        base: u32,
        in_plane: usize,
        gradient: Option<&dyn Gradient>,
        out: PlaneOut,
    ) {
        let (ny, nz) = (self.ny, self.nz);
        let plane = ny * nz;
        let p = self.p;
        let strides = [plane, nz, 1];
        let (mut c0, mut c1) = (0usize, in_plane);
        let mut put = |slot: usize, at: usize, q: usize, idx: [u64; 3]| {
            let (r, normal) = if slot == 3 {
                self.corner(idx)
            } else {
                self.edge_vertex(q, idx, slot, strides[slot], gradient)
            };
            out.pos[at] = [0, 1, 2].map(|a| (r[a] * p.cell[a]) as f32);
            if !out.nrm.is_empty() {
                out.nrm[at] = normal;
            }
            if !out.keys.is_empty() {
                out.keys[at] = Key::new(idx, slot as u64, p.shape).0;
            }
        };
        for j in 0..ny {
            let row = &self.mask[i * plane + j * nz..i * plane + (j + 1) * nz];
            for (c, chunk) in row.chunks(8).enumerate() {
                // Most points hold no vertex: skip eight at a time.
                if chunk.len() == 8 && u64::from_ne_bytes(chunk.try_into().expect("eight bytes")) == 0 {
                    continue;
                }
                for (o, &m) in chunk.iter().enumerate() {
                    if m == 0 {
                        continue;
                    }
                    let k = c * 8 + o;
                    let l = j * nz + k;
                    let q = i * plane + l;
                    let idx = [gx, j as u64, k as u64];
                    out.iyz[l] = base + c0 as u32;
                    for (bit, slot) in [(Y_EDGE, 1), (Z_EDGE, 2), (CORNER_VERTEX, 3)] {
                        if m & bit != 0 {
                            put(slot, c0, q, idx);
                            c0 += 1;
                        }
                    }
                    if m & X_EDGE != 0 {
                        out.ix[l] = base + c1 as u32;
                        put(0, c1, q, idx);
                        c1 += 1;
                    }
                }
            }
        }
        debug_assert_eq!(c0, in_plane);
        debug_assert_eq!(c1, out.pos.len());
    }

    /// The vertex on the edge from sample `q` (lattice point `idx`) along `axis`: its position
    /// in cell units and its unit normal.
    fn edge_vertex(
        &self,
        q: usize,
        idx: [u64; 3],
        axis: usize,
        stride: usize,
        gradient: Option<&dyn Gradient>,
    ) -> ([f64; 3], [f32; 3]) {
        let p = self.p;
        let (va, vb) = (self.values[q] as f64, self.values[q + stride] as f64);
        let t = (p.level - va) / (vb - va);
        let t = if t.is_finite() {
            t.clamp(EDGE_MARGIN, 1.0 - EDGE_MARGIN)
        } else {
            0.5
        };
        let mut r = [0, 1, 2].map(|a| idx[a] as f64 / p.res[a] as f64);
        r[axis] = (idx[axis] as f64 + t) / p.res[axis] as f64;
        let Some(g) = gradient else {
            return (r, [0.0; 3]);
        };
        (r, edge_normal(g, r, p.cell, axis, self.inside[q] != 0))
    }

    /// A cap corner: the sample itself, its normal the outward normal of the boundary planes
    /// it lies on.
    fn corner(&self, idx: [u64; 3]) -> ([f64; 3], [f32; 3]) {
        let p = self.p;
        let r = [0, 1, 2].map(|a| idx[a] as f64 / p.res[a] as f64);
        (r, corner_normal(idx, p.shape))
    }
}

/// The unit normal of an edge vertex at `r` (cell units) on an edge along `axis`: the physical
/// gradient (∂φ/∂(r·cell) = ∂φ/∂r / cell), normalised. At a critical point of the field it is
/// the edge's own direction, out of the inside end (`inside`: the edge's low sample is inside).
pub(crate) fn edge_normal(g: &dyn Gradient, r: [f64; 3], cell: [f64; 3], axis: usize, inside: bool) -> [f32; 3] {
    let g = g.at(r);
    let n = [0, 1, 2].map(|a| g[a] / cell[a]);
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        n.map(|x| (x / len) as f32)
    } else {
        let mut d = [0.0f32; 3];
        d[axis] = if inside { 1.0 } else { -1.0 };
        d
    }
}

/// The normal of a cap corner (lattice point `idx` on the boundary of a domain of `shape`):
/// the outward normal of the boundary planes it lies on.
pub(crate) fn corner_normal(idx: [u64; 3], shape: [u64; 3]) -> [f32; 3] {
    let n: [f64; 3] = [0, 1, 2].map(|a| {
        if idx[a] == 0 {
            -1.0
        } else if idx[a] == shape[a] {
            1.0
        } else {
            0.0
        }
    });
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1.0);
    n.map(|x| (x / len) as f32)
}

#[allow(clippy::too_many_arguments)]
fn emit_triangles(
    i: usize,
    gx: u64,
    ny: usize,
    nz: usize,
    p: &Params,
    case: &[u8],
    mask: &[u8],
    ix: &[u32],
    iyz: &[u32],
    tris: &mut [[u32; 3]],
) {
    let plane = ny * nz;
    let cz = nz - 1;
    let flat = |c: usize| {
        let o = corner_offset(c);
        o[0] * plane + o[1] * nz + o[2]
    };
    let corner_flat: [usize; 8] = std::array::from_fn(flat);
    let vertex = |q: usize, item: u8| -> u32 {
        if item >= CORNER {
            let qq = q + corner_flat[(item - CORNER) as usize];
            let m = mask[qq];
            iyz[qq] + (m >> 1 & 1) as u32 + (m >> 2 & 1) as u32
        } else {
            let qq = q + corner_flat[EDGE_LOW[item as usize] as usize];
            match item / 4 {
                0 => ix[qq],
                1 => iyz[qq],
                _ => iyz[qq] + (mask[qq] >> 1 & 1) as u32,
            }
        }
    };
    let mut n = 0;
    for j in 0..ny - 1 {
        let row = &case[(i * (ny - 1) + j) * cz..(i * (ny - 1) + j + 1) * cz];
        for (c, chunk) in row.chunks(8).enumerate() {
            // Away from caps, most cubes are all inside or all outside: skip eight at a time.
            if !p.caps && chunk.len() == 8 {
                let w = u64::from_ne_bytes(chunk.try_into().expect("eight bytes"));
                if w == 0 || w == u64::MAX {
                    continue;
                }
            }
            for (o, &cs) in chunk.iter().enumerate() {
                let k = c * 8 + o;
                let faces = if p.caps {
                    boundary_faces(gx, j, k, ny, nz, p.shape[0])
                } else {
                    0
                };
                let count = TRI_COUNT[cs as usize] as usize;
                if count == 0 && faces == 0 {
                    continue;
                }
                let q = i * plane + j * nz + k;
                for t in &TRI_EDGES[cs as usize][..count] {
                    tris[n] = t.map(|e| vertex(q, e));
                    n += 1;
                }
                if faces != 0 {
                    for f in 0..6 {
                        if faces >> f & 1 == 1 {
                            let sq = square_case(cs, f);
                            for t in &CAP_TRIS[f][sq][..CAP_COUNT[f][sq] as usize] {
                                tris[n] = t.map(|e| vertex(q, e));
                                n += 1;
                            }
                        }
                    }
                }
            }
        }
    }
    debug_assert_eq!(n, tris.len());
}

/// The side of the level that is solid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// φ ≤ level.
    Below,
    /// φ ≥ level.
    Above,
}

/// A vertex's owner key: the lattice point `(i, j, k)` in `[0, shape]³` whose cell owns it, and
/// the slot `s` (0, 1, 2: the edge along x, y, z from that point; 3: the sample itself, a cap
/// corner). `key = ((i·(ny+1) + j)·(nz+1) + k)·4 + s` with `(nx, ny, nz)` the domain's shape.
/// Two vertices with one key are one vertex; keys taken modulo the shape weld across the
/// periodic boundary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key(pub u64);

impl Key {
    /// The key of slot `s` at point `p` for a domain of `shape` samples.
    #[inline]
    pub fn new(p: [u64; 3], s: u64, shape: [u64; 3]) -> Self {
        Key((((p[0] * (shape[1] + 1)) + p[1]) * (shape[2] + 1) + p[2]) * 4 + s)
    }

    /// The point and slot of this key.
    pub fn split(self, shape: [u64; 3]) -> ([u64; 3], u64) {
        let s = self.0 % 4;
        let mut q = self.0 / 4;
        let k = q % (shape[2] + 1);
        q /= shape[2] + 1;
        let j = q % (shape[1] + 1);
        let i = q / (shape[1] + 1);
        ([i, j, k], s)
    }

    /// The key with its point taken modulo the shape: one key per vertex of the mesh with
    /// opposite faces of the domain identified.
    pub fn periodic(self, shape: [u64; 3]) -> Self {
        let (p, s) = self.split(shape);
        Key::new([p[0] % shape[0], p[1] % shape[1], p[2] % shape[2]], s, shape)
    }

    /// Whether the vertex is a cap corner (a sample on the domain boundary) rather than on an edge.
    pub fn is_corner(self) -> bool {
        self.0 % 4 == 3
    }
}

/// A mesh that cannot be made or written as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// The sheet thickness is not a positive finite length.
    #[error(
        "the sheet thickness must be a positive length in the unit of the model's cell (got {got}); e.g. --sheet 0.1"
    )]
    Thickness {
        /// The thickness given.
        got: f64,
    },
    /// The level is NaN or infinite.
    #[error("the level must be a finite number (got {got})")]
    Level {
        /// The level given.
        got: f64,
    },
    /// A volume fraction outside (0, 1).
    #[error("a volume fraction must lie strictly between 0 and 1 (got {got})")]
    Fraction {
        /// The fraction given.
        got: f64,
    },
    /// No field level gives the asked volume fraction.
    #[error("no level gives a volume fraction of {want} (the field's samples give {lowest} to {highest}); choose a fraction in that range or raise --res")]
    Unreachable {
        /// The fraction asked for.
        want: f64,
        /// The fraction at the lowest sample.
        lowest: f64,
        /// The fraction at the highest sample.
        highest: f64,
    },
    /// The bisection closed in on a level where the volume fraction jumps past the target.
    #[error(
        "no level gives a volume fraction of {want}: the fraction jumps from {below:.6} to {above:.6} at level \
         {level:.9}, where the field is too steep (or infinite) for the grid to resolve; choose a fraction \
         outside that gap, or raise --res"
    )]
    FractionGap {
        /// The fraction asked for.
        want: f64,
        /// Where the bisection closed in.
        level: f64,
        /// The fraction just below that level.
        below: f64,
        /// The fraction just above it.
        above: f64,
    },
    /// The field never reaches the level over the domain: there is no surface.
    #[error(
        "the field never reaches level {level} over the domain: its samples range from {lowest:.6} to \
         {highest:.6}, so there is no surface at that level; choose a level in that range (relative to the \
         model's own level) or check `phi`. The range is the samples': a surface thinner than the grid \
         can fall between them, so a level just outside it may still be crossed at a higher --res"
    )]
    NoCrossing {
        /// The level asked for.
        level: f64,
        /// The lowest sample.
        lowest: f64,
        /// The highest sample.
        highest: f64,
    },
    /// The output path's extension names no mesh format.
    #[error("cannot tell the mesh format of `{}`: use the extension .stl, .ply, .obj or .glb", .path.display())]
    UnknownFormat {
        /// The path given.
        path: PathBuf,
    },
    /// More vertices than a format's indices can address.
    #[error("the mesh has {count} vertices, more than {format} indices can address ({limit}): use STL, fewer cells or a lower --res")]
    TooManyVertices {
        /// The format's name.
        format: &'static str,
        /// Vertices in the mesh.
        count: u64,
        /// The most the format's indices address.
        limit: u64,
    },
    /// A mesh over the memory limit, refused when its exact size was counted (after sampling,
    /// before any vertex or triangle was allocated).
    #[error(transparent)]
    Budget(#[from] crate::budget::BudgetError),
    /// Memory for a mesh could not be had although the plan allowed it (other programs hold it).
    #[error(
        "could not allocate {} for {what}: less memory is free than the limit allows; lower --res or --cells, \
         or lower --max-memory to what is free", crate::budget::human(*.bytes)
    )]
    Allocation {
        /// What the memory was for.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
    /// A tile given to a part's PLY without keys, or too large for its `tile` row.
    #[error("a part's PLY needs every vertex's key and tiles of fewer than 2³² vertices: mesh the part with keys on and a smaller --tile-mib")]
    PartTile,
    /// A domain whose vertex keys a part cannot store exactly.
    #[error("a domain of {shape:?} cubes has vertex keys past 2⁵³, which a part's PLY cannot hold exactly: use fewer cells or a lower --res")]
    PartKeys {
        /// The domain's cubes per axis.
        shape: [u64; 3],
    },
    /// A part written to a file that is not a PLY.
    #[error("a part of a mesh is written as PLY with its vertices' keys, and `{}` is not a .ply: give -o a path like parts/3.ply, then `mesh-join` the parts into .stl, .ply, .obj or .glb", .path.display())]
    PartFormat {
        /// The path given.
        path: PathBuf,
    },
    /// A part's file that cannot be joined.
    #[error("`{}`: {why}", .path.display())]
    Part {
        /// The part's file.
        path: PathBuf,
        /// What is wrong and what to do.
        why: String,
    },
    /// Parts that do not make one whole mesh.
    #[error("cannot join these parts: {why}")]
    PartSet {
        /// What is wrong and what to do.
        why: String,
    },
    /// The field source does not cover the samples the mesh needs.
    #[error("the field source samples {got:?} but a mesh of this non-periodic field needs {want:?} (one extra sample per axis): build the source over Mesher::source_domain()")]
    SourceDomain {
        /// The samples needed per axis.
        want: [u64; 3],
        /// The samples the source covers.
        got: [u64; 3],
    },
}

/// The signed volume of the tetrahedron of a triangle and the origin.
pub fn signed_volume(p: [[f64; 3]; 3]) -> f64 {
    let c = cross(p[1], p[2]);
    (p[0][0] * c[0] + p[0][1] * c[1] + p[0][2] * c[2]) / 6.0
}

#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(shape: [u64; 3], caps: bool) -> Params {
        Params {
            shape,
            res: shape.map(|n| n as u32),
            cell: [1.0; 3],
            level: 0.0,
            side: Side::Below,
            caps,
            keys: true,
        }
    }

    fn run(values: &[f32], x0: u64, planes: usize, p: &Params) -> TileMesh {
        let mut out = TileMesh::default();
        extract(&Slab { values, x0, planes }, p, None, &mut Scratch::default(), &mut out).unwrap();
        out
    }

    #[test]
    fn one_inside_corner_makes_one_outward_triangle() {
        // A 1×1×1 domain of lattice points [0, 1]³, corner (0, 0, 0) at −1, the rest at +3.
        let mut v = [3.0f32; 8];
        v[0] = -1.0;
        let m = run(&v, 0, 2, &params([1; 3], false));
        assert_eq!(m.triangles.len(), 1);
        // Key order: plane 0 in-plane (y, z edges), then its x edge.
        let want = [[0.0, 0.25, 0.0], [0.0, 0.0, 0.25], [0.25, 0.0, 0.0]];
        assert_eq!(m.positions, want);
        let p = m.triangles[0].map(|i| m.positions[i as usize].map(f64::from));
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        assert!(
            n.iter().all(|&c| c > 0.0),
            "normal {n:?} points away from the inside corner"
        );
    }

    /// Vertices come in key order (plane, group, j, k, slot), and a slab's shared prefix is the
    /// previous slab's tail: so slabs concatenate into the one-slab mesh.
    #[test]
    fn slabs_follow_the_key_order_and_share_their_planes() {
        let shape = [6u64, 5, 4];
        let (ny, nz) = (6usize, 5usize);
        let value = |i: usize, j: usize, k: usize| ((i * 7 + j * 3 + k * 5) % 11) as f32 - 5.0;
        let all: Vec<f32> = (0..7)
            .flat_map(|i| (0..ny).flat_map(move |j| (0..nz).map(move |k| value(i, j, k))))
            .collect();
        for caps in [false, true] {
            let p = params(shape, caps);
            let whole = run(&all, 0, 7, &p);
            let order = |key: u64| {
                let (q, s) = crate::mesh::Key(key).split(shape);
                (q[0], (s == 0) as u64, q[1], q[2], s)
            };
            assert!(whole.keys.windows(2).all(|w| order(w[0]) < order(w[1])), "caps {caps}");
            let plane = ny * nz;
            let (a, b) = (run(&all[..4 * plane], 0, 4, &p), run(&all[3 * plane..], 3, 4, &p));
            assert_eq!(a.shared, 0);
            assert_eq!(&a.keys[a.keys.len() - b.shared..], &b.keys[..b.shared]);
            let mut keys = a.keys.clone();
            keys.extend_from_slice(&b.keys[b.shared..]);
            assert_eq!(keys, whole.keys);
            assert_eq!(a.triangles.len() + b.triangles.len(), whole.triangles.len());
        }
    }
    /// A deterministic generator (SplitMix64): an integer below `n`.
    fn below(seed: &mut u64, n: u64) -> u64 {
        *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) % n
    }

    /// The counts of the classify pass are the mesh the mesher makes, on random models of every
    /// kind, over one slab and over many: what the memory checks are told is exact.
    #[test]
    fn counts_are_the_meshers_on_random_models() {
        use crate::mesh::{MeshCounts, MeshKind, MeshOptions, Mesher};
        use std::sync::{Arc, Mutex};
        let mut seed = 11u64;
        for case in 0..32 {
            let terms = 1 + below(&mut seed, 4);
            let mut a = Vec::new();
            let mut h = Vec::new();
            for _ in 0..terms {
                a.push(format!("{}", below(&mut seed, 9) as f64 / 4.0 - 1.0));
                let c = [0, 1, 2].map(|_| below(&mut seed, 7) as i64 - 3);
                h.push(format!("[{}, {}, {}]", c[0], c[1], c[2]));
            }
            let text = format!(
                "[surfaces]\nS = {{ A = [{}], H = [{}] }}\n[model]\nphi = \"S\"\n",
                a.join(", "),
                h.join(", ")
            );
            let model = crate::Model::from_toml(&text, "random").unwrap();
            let kind = match case % 4 {
                0 => MeshKind::Surface,
                1 => MeshKind::Solid(Side::Below),
                2 => MeshKind::Solid(Side::Above),
                _ => MeshKind::Sheet(0.05 + below(&mut seed, 10) as f64 / 50.0),
            };
            let res = [0, 1, 2].map(|_| 3 + below(&mut seed, 12) as u32);
            let cells = [0, 1, 2].map(|_| 1 + below(&mut seed, 2) as u32);
            let domain = crate::Domain::new(cells, res).unwrap();
            let mut options = MeshOptions::new(kind);
            options.level = below(&mut seed, 5) as f64 / 10.0 - 0.2;
            options.normals = false;
            // A few planes a slab, so most models are meshed in several.
            let plane = (domain.shape()[1] + 1) * (domain.shape()[2] + 1);
            options.tile_samples = plane * (2 + below(&mut seed, 4));
            let seen: Arc<Mutex<Vec<MeshCounts>>> = Arc::default();
            let log = seen.clone();
            let mesher = Mesher::new(&model, domain, options)
                .unwrap()
                .with_check(Box::new(move |c| {
                    log.lock().unwrap().push(*c);
                    Ok(())
                }));
            let mesh = mesher.mesh().unwrap();
            let (v, t) = (mesh.positions.len() as u64, mesh.triangles.len() as u64);
            // One slab over the whole domain: exactly the mesh, vertices and triangles.
            let planes = domain.shape()[0] as usize + 1;
            let values = mesher.sample(0, planes).unwrap();
            let slab = Slab {
                values: &values,
                x0: 0,
                planes,
            };
            let whole = count(&slab, &mesher.params(), &mut Scratch::default()).unwrap();
            assert_eq!(
                whole,
                MeshCount {
                    vertices: v,
                    triangles: t
                },
                "{text} {kind:?} {domain}"
            );
            // Slab by slab: the triangles add up, the vertices with the planes they share.
            let seen = seen.lock().unwrap();
            let last = *seen.last().unwrap();
            assert_eq!(last.total.triangles, t, "{text} {kind:?} {domain}");
            assert!(last.total.vertices >= v);
            assert_eq!(seen.iter().map(|c| c.slab.triangles).sum::<u64>(), t);
            assert!(seen.iter().all(|c| c.largest.triangles >= c.slab.triangles));
        }
    }

    /// A check that refuses stops the extraction before the mesh is allocated.
    #[test]
    fn a_refusing_check_allocates_nothing() {
        let mut v = [3.0f32; 8];
        v[0] = -1.0;
        let p = params([1; 3], true);
        let mut out = TileMesh::default();
        let refuse = crate::budget::Budget::new("`test`", "lower --res").memory("triangles", 1, 1 << 40);
        let limits = crate::budget::Limits::new(Some(1 << 20), None, &[]);
        let mut told = None;
        let e = extract_checked(
            &Slab {
                values: &v,
                x0: 0,
                planes: 2,
            },
            &p,
            None,
            &mut Scratch::default(),
            &mut out,
            &mut |m| {
                told = Some(m);
                refuse.check(&limits)
            },
        )
        .unwrap_err();
        assert!(matches!(e, MeshError::Budget(_)), "{e}");
        let m = told.unwrap();
        assert_eq!(m.triangles, 1 + 3, "one wall triangle and the caps of three faces");
        assert_eq!(m.vertices, 3 + 1, "three edge crossings and one cap corner");
        assert!(out.positions.capacity() == 0 && out.triangles.capacity() == 0);
    }
}
