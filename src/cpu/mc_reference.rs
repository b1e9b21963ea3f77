//! The marching cubes of the first CPU path, kept as the oracle of the row-wise passes in
//! [`super::mc`]: one mask byte and two u32 vertex indices per lattice point, one case byte
//! per cube, every point visited by every pass. The tests hold [`super::mc::extract`] to it on
//! random fields, bit for bit.

// The first path's code as it was, with its lints: `MeshError` is the crate's one mesh error.
#![allow(clippy::result_large_err)]

use super::mc::{
    corner_normal, edge_normal, Gradient, Key, MeshError, Params, Side, Slab, TileMesh, CORNER_VERTEX, EDGE_MARGIN,
    X_EDGE, Y_EDGE, Z_EDGE,
};
use super::mc_tables::{corner_offset, square_case, CAP_COUNT, CAP_TRIS, CORNER, EDGE_LOW, TRI_COUNT, TRI_EDGES};
use rayon::prelude::*;

/// Per-slab working memory of the first path.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    inside: Vec<u8>,
    mask: Vec<u8>,
    case: Vec<u8>,
    ix: Vec<u32>,
    iyz: Vec<u32>,
}

#[derive(Clone, Copy, Debug, Default)]
struct PlaneCount {
    in_plane: u32,
    x_edges: u32,
    tris: u32,
}

/// The first path's mesh of `slab`, as [`super::mc::extract`] makes it.
pub(crate) fn extract(
    slab: &Slab,
    p: &Params,
    gradient: Option<&dyn Gradient>,
    scratch: &mut Scratch,
    out: &mut TileMesh,
) -> Result<(), MeshError> {
    let (ny, nz) = ((p.shape[1] + 1) as usize, (p.shape[2] + 1) as usize);
    let plane = ny * nz;
    let planes = slab.planes;
    out.non_finite = super::count_non_finite(slab.values);
    let counts = classify(slab, p, scratch)?;

    // 2. scan
    let mut vbase = Vec::with_capacity(planes + 1);
    let (mut v, mut t) = (0u64, 0u64);
    for c in &counts {
        vbase.push(v);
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

/// Resizes `v` to `n` items, reserving exactly what it lacks first.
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
