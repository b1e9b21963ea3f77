//! The CPU reference marching cubes over one slab of samples: classify, scan, emit.
//!
//! The GPU port mirrors these passes' order and numbering. The CPU works a row of lattice
//! points (plane i, row j, all k) at a time, in the manner of Flying Edges, as bit words of
//! 64 points: what it keeps per point is one inside bit and four crossing bits, and runs of
//! points or cubes where nothing crosses are skipped a word at a time.
//!
//! 1. **inside bits**: bit k of a row's word w says that point 64 w + k is inside; the
//!    samples that are ±∞ or NaN are counted in the same pass.
//! 2. **classify**: per row and word, a point's slots that hold a vertex as four words
//!    ([`X_EDGE`], [`Y_EDGE`], [`Z_EDGE`]: the edge from the point along that axis crosses
//!    the level, the XOR of two rows' inside bits or of a row and itself one point on;
//!    [`CORNER_VERTEX`]: a sample on the domain boundary that is inside, when capping). A
//!    cube's *case* has bit `c` set when corner `c` is inside; the cubes of a word whose eight
//!    corners are not all alike (and, when capping, those on the boundary) are found by a few
//!    ANDs and ORs of the four rows around them, and only those are visited: the triangle
//!    count is [`TRI_COUNT`] plus the caps of its faces on the boundary.
//! 3. **scan**: per plane of x, the count of *in-plane* vertices (y, z, corner slots) and of
//!    x-edge vertices, and per plane of cubes the triangle count, prefix-summed. Vertices are
//!    ordered by the key (plane i, group, j, k, slot) with group 0 = the in-plane slots of
//!    plane i and group 1 = its x-edges. So a slab's vertices are one contiguous run of the
//!    global order, and the next slab begins with the in-plane vertices of the plane the two
//!    share: each vertex is made once, by the slab owning its edge, and numbered the same
//!    however the domain is cut into slabs.
//! 4. **emit vertices**: per row, the set bits of its words in order; the position by linear
//!    interpolation along the edge (kept [`EDGE_MARGIN`] from either sample, so that vertices
//!    on distinct edges never coincide and no triangle degenerates when a sample lies exactly
//!    on the level); the normal from the analytic gradient at that position, from per-axis
//!    tables of the terms when the field is one cosine sum ([`Gradient::cosine_sum`]). Each
//!    word keeps the index of its first in-plane and first x vertex.
//! 5. **emit triangles**: per cube in (i, j, k) order, its [`TRI_EDGES`], then the caps of its
//!    boundary faces in face order; a cube edge maps to the vertex of the edge's owning point
//!    ([`EDGE_LOW`](super::mc_tables::EDGE_LOW)) and axis, the word's first index plus the vertices of the points below
//!    it in the word (a population count).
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
//!   [`EDGE_LOW`](super::mc_tables::EDGE_LOW) corner.
//! * The vertex order (plane, group, j, k, slot): two counts per point (in-plane slots, the
//!   x edge), one exclusive scan over the (plane, group, j, k) order; triangles counted per
//!   cube ([`TRI_COUNT`] plus caps) and scanned in (i, j, k) order. The same numbers then
//!   come out of both backends.
//! * Positions from integer indices, `((idx + t) / res) · cell` with t clamped to
//!   `[EDGE_MARGIN, 1 − EDGE_MARGIN]`, so that shared samples give shared vertices.
//! * Slabs across x that share their boundary plane (carried over, not re-sampled), and the
//!   far face of a periodic field read as sample 0.

use super::mc_normals::{SepGradient, Tabled};
use super::mc_tables::{square_case, CAP_COUNT, CAP_TRIS, CORNER, TRI_COUNT, TRI_EDGES};
use crate::budget::BudgetError;
use crate::model::PeriodicSurface;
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

    /// `Some((φ, sign))` when the gradient is `sign · ∇φ` of the cosine sum φ: marching cubes
    /// then takes the normals from per-axis tables of its terms, which give what
    /// [`at`](Self::at) gives to rounding without a sine per term and vertex. `None` (the
    /// default): [`at`](Self::at) per vertex.
    fn cosine_sum(&self) -> Option<(&PeriodicSurface, f64)> {
        None
    }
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

/// Per-slab working memory, reused from slab to slab: per row of lattice points (plane, j)
/// and per 64-point word of it, the inside bits and the index of the word's first vertex of
/// each kind (16 bytes per 64 points).
#[derive(Debug, Default)]
pub struct Scratch {
    inside: Vec<u64>,
    first: Vec<[u32; 2]>,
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
    let (counts, _) = classify(slab, p, scratch)?;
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
    let g = Rows::new(p);
    let planes = slab.planes;
    let (counts, non_finite) = classify(slab, p, scratch)?;
    out.non_finite = non_finite;

    // 3. scan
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
    let Scratch { inside, first } = scratch;

    // 4. emit vertices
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
    let sep = gradient
        .and_then(|g| g.cosine_sum())
        .map(|(s, sign)| SepGradient::new(s, sign, p.res, slab.x0, planes, g.ny, g.nz));
    // Lattice coordinates in cell units, as positions divide them: idx / res.
    let coords = |a: usize, from: u64, n: usize| -> Vec<f64> {
        (from..from + n as u64).map(|x| x as f64 / p.res[a] as f64).collect()
    };
    let ctx = Ctx {
        values: slab.values,
        inside,
        planes,
        p,
        g,
        x0: slab.x0,
        coords: [coords(0, slab.x0, planes), coords(1, 0, g.ny), coords(2, 0, g.nz)],
        inv_cell: p.cell.map(|c| 1.0 / c),
        gradient,
        sep: sep.as_ref(),
    };
    pos.into_par_iter()
        .zip(nrm)
        .zip(keys)
        .zip(first.par_chunks_mut(g.ny * g.words))
        .enumerate()
        .for_each(|(i, (((pos, nrm), keys), first))| {
            let out = PlaneOut { pos, nrm, keys, first };
            ctx.emit_vertices(i, vbase[i] as u32, counts[i].in_plane as usize, out);
        });

    // 5. emit triangles
    let tlens: Vec<usize> = counts.iter().map(|c| c.tris as usize).collect();
    let tris = split(&mut out.triangles, &tlens);
    let first: &[[u32; 2]] = first;
    tris.into_par_iter().enumerate().for_each(|(i, tris)| {
        if i + 1 < planes {
            ctx.emit_triangles(i, first, tris);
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

/// The rows of a slab: `ny` rows of `nz` lattice points a plane, `words` bit words a row.
#[derive(Clone, Copy, Debug)]
struct Rows {
    ny: usize,
    nz: usize,
    words: usize,
}

impl Rows {
    fn new(p: &Params) -> Self {
        let (ny, nz) = ((p.shape[1] + 1) as usize, (p.shape[2] + 1) as usize);
        Rows {
            ny,
            nz,
            words: nz.div_ceil(64),
        }
    }

    /// The first word of row `j` of plane `i`.
    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        (i * self.ny + j) * self.words
    }
}

/// The bits of word `w` of a row that stand for points below `n`.
#[inline]
fn below(w: usize, n: usize) -> u64 {
    let lo = w * 64;
    if n >= lo + 64 {
        !0
    } else if n <= lo {
        0
    } else {
        (1u64 << (n - lo)) - 1
    }
}

/// The bits of word `w` that stand for points 0 and `n − 1`.
#[inline]
fn ends(w: usize, n: usize) -> u64 {
    let one = |k: usize| if k / 64 == w { 1u64 << (k % 64) } else { 0 };
    one(0) | one(n - 1)
}

/// Word `w` of `row` moved down one point: its bit b is point 64 w + b + 1.
#[inline]
fn next_point(row: &[u64], w: usize) -> u64 {
    row[w] >> 1 | row.get(w + 1).map_or(0, |&h| h << 63)
}

/// Passes 1 (inside bits) and 2 (classify) over a slab: the scratch's inside and crossing
/// bits, the counts of each plane and the samples that are ±∞ or NaN.
fn classify(slab: &Slab, p: &Params, scratch: &mut Scratch) -> Result<(Vec<PlaneCount>, u64), MeshError> {
    let g = Rows::new(p);
    let plane = g.ny * g.nz;
    let planes = slab.planes;
    assert_eq!(slab.values.len(), planes * plane, "a slab holds whole planes");
    let Scratch { inside, first } = scratch;
    let n = planes * g.ny * g.words;
    let what = "the working memory of a mesh slab";
    grow(inside, n, 0, what)?;
    grow(first, n, [0; 2], what)?;

    // 1. inside bits, as one sign test: −v ≤ −level for the upper side; NaN compares false.
    let sign = if p.side == Side::Below { 1.0f32 } else { -1.0 };
    let lv = sign * p.level as f32;
    let non_finite = slab
        .values
        .par_chunks(plane)
        .zip(inside.par_chunks_mut(g.ny * g.words))
        .map(|(v, b)| {
            let mut nf = 0u64;
            for (v, b) in v.chunks(g.nz).zip(b.chunks_mut(g.words)) {
                for (v, b) in v.chunks(64).zip(b.iter_mut()) {
                    let (bits, n) = word_bits(v, sign, lv);
                    *b = bits;
                    nf += n as u64;
                }
            }
            nf
        })
        .sum();

    // 2. classify
    let inside: &[u64] = inside;
    let counts = (0..planes)
        .into_par_iter()
        .map(|i| classify_plane(inside, i, planes, slab.x0 + i as u64, g, p))
        .collect();
    Ok((counts, non_finite))
}

/// Bit k: whether `sign · v[k] ≤ lv` (NaN is not), for at most 64 values; and how many of
/// them are ±∞ or NaN.
#[inline]
fn word_bits(v: &[f32], sign: f32, lv: f32) -> (u64, u32) {
    #[cfg(target_arch = "x86_64")]
    if let Ok(v) = <&[f32; 64]>::try_from(v) {
        return word_bits_sse2(v, sign, lv);
    }
    word_bits_scalar(v, sign, lv)
}

/// [`word_bits`] a value at a time: the definition.
fn word_bits_scalar(v: &[f32], sign: f32, lv: f32) -> (u64, u32) {
    // All exponent bits set: ±∞ or NaN.
    const EXPONENT: u32 = 0x7f80_0000;
    let (mut bits, mut nf) = (0u64, 0u32);
    for (k, &x) in v.iter().enumerate() {
        bits |= ((sign * x <= lv) as u64) << k;
        nf += (x.to_bits() & EXPONENT == EXPONENT) as u32;
    }
    (bits, nf)
}

/// [`word_bits`] four values at a time: the same product, the same ordered comparison (false
/// for NaN), the same exponent test.
#[cfg(target_arch = "x86_64")]
#[inline]
fn word_bits_sse2(v: &[f32; 64], sign: f32, lv: f32) -> (u64, u32) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of x86-64, and every load reads four values within `v`.
    unsafe {
        let (s, l) = (_mm_set1_ps(sign), _mm_set1_ps(lv));
        let e = _mm_set1_epi32(0x7f80_0000);
        let (mut bits, mut nf) = (0u64, 0u32);
        for q in 0..16 {
            let x = _mm_loadu_ps(v.as_ptr().add(4 * q));
            bits |= (_mm_movemask_ps(_mm_cmple_ps(_mm_mul_ps(s, x), l)) as u64) << (4 * q);
            let f = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(
                _mm_and_si128(_mm_castps_si128(x), e),
                e,
            )));
            if f != 0 {
                nf += f.count_ones();
            }
        }
        (bits, nf)
    }
}

/// The inside bits of the four rows of points around a row of cubes, corner `c = dx + 2 dy`
/// of each cube at `c` (the corners at z + 1 are the same rows, one point on).
struct CubeRow<'a>([&'a [u64]; 4]);

impl<'a> CubeRow<'a> {
    fn new(inside: &'a [u64], i: usize, j: usize, g: Rows) -> Self {
        let row = |i: usize, j: usize| &inside[g.at(i, j)..][..g.words];
        CubeRow([row(i, j), row(i + 1, j), row(i, j + 1), row(i + 1, j + 1)])
    }

    /// Word `w` of each corner's bits: bit b of item c is corner c of cube 64 w + b.
    #[inline]
    fn corners(&self, w: usize) -> [u64; 8] {
        let r = &self.0;
        [
            r[0][w],
            r[1][w],
            r[2][w],
            r[3][w],
            next_point(r[0], w),
            next_point(r[1], w),
            next_point(r[2], w),
            next_point(r[3], w),
        ]
    }
}

/// The cubes of a word whose corners are not all alike (some of the `cubes` of the row).
#[inline]
fn mixed(c: &[u64; 8], w: usize, cubes: usize) -> u64 {
    let any = c.iter().fold(0, |a, &x| a | x);
    let all = c.iter().fold(!0, |a, &x| a & x);
    any & !all & below(w, cubes)
}

/// The case of cube b of a word: bit c set when corner c is inside.
#[inline]
fn case_of(c: &[u64; 8], b: usize) -> u8 {
    let mut cs = 0;
    for (n, &x) in c.iter().enumerate() {
        cs |= ((x >> b & 1) as u8) << n;
    }
    cs
}

/// The cubes of word `w` of row `j` of cubes in plane `gx` that have a face on the domain
/// boundary (they make caps, whatever their case).
#[inline]
fn boundary_cubes(gx: u64, j: usize, w: usize, g: Rows, shape0: u64) -> u64 {
    if gx == 0 || gx + 1 == shape0 || j == 0 || j + 2 == g.ny {
        below(w, g.nz - 1)
    } else {
        ends(w, g.nz - 1)
    }
}

/// Pass 2 over plane `i` of the slab: the crossing and cap-corner bits of its rows, per word
/// [x, y, z, corner], and its counts of in-plane and x vertices and of triangles.
fn classify_plane(inside: &[u64], i: usize, planes: usize, gx: u64, g: Rows, p: &Params) -> PlaneCount {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("popcnt") {
        // SAFETY: the CPU has POPCNT, as just checked.
        return unsafe { classify_plane_popcnt(inside, i, planes, gx, g, p) };
    }
    classify_plane_in(inside, i, planes, gx, g, p)
}

/// [`classify_plane`] compiled for POPCNT: population counts of bit words are much of
/// passes 2 and 5, and without the instruction each takes a dozen. The result is the same.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt")]
fn classify_plane_popcnt(inside: &[u64], i: usize, planes: usize, gx: u64, g: Rows, p: &Params) -> PlaneCount {
    classify_plane_in(inside, i, planes, gx, g, p)
}

#[inline(always)]
fn classify_plane_in(inside: &[u64], i: usize, planes: usize, gx: u64, g: Rows, p: &Params) -> PlaneCount {
    let (ny, nz, nw) = (g.ny, g.nz, g.words);
    let last = i + 1 == planes;
    let mut count = PlaneCount::default();
    let mut e = vec![[0u64; 4]; nw];
    for j in 0..ny {
        edge_row(inside, g, p, planes, gx, i, j, &mut e);
        for &[x, y, z, c] in &e {
            count.x_edges += x.count_ones();
            count.in_plane += y.count_ones() + z.count_ones() + c.count_ones();
        }
    }
    if last {
        return count;
    }
    for j in 0..ny - 1 {
        let cubes = CubeRow::new(inside, i, j, g);
        for w in 0..nw {
            let c = cubes.corners(w);
            let mut active = mixed(&c, w, nz - 1);
            if p.caps {
                active |= boundary_cubes(gx, j, w, g, p.shape[0]);
            }
            while active != 0 {
                let b = active.trailing_zeros() as usize;
                active &= active - 1;
                let cs = case_of(&c, b);
                count.tris += TRI_COUNT[cs as usize] as u32;
                if p.caps {
                    let faces = boundary_faces(gx, j, w * 64 + b, ny, nz, p.shape[0]);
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

/// The crossing and cap-corner bits `[x, y, z, corner]` of the words of row `j` of plane `i`
/// (global plane `gx`) of a slab of `planes` planes, from the inside bits: an edge crosses
/// where the inside bits of its ends differ, the x edges of the slab's last plane belong to
/// the next slab, and a cap corner is an inside sample on the domain boundary.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn edge_row(inside: &[u64], g: Rows, p: &Params, planes: usize, gx: u64, i: usize, j: usize, out: &mut [[u64; 4]]) {
    let (nw, at) = (g.words, g.at(i, j));
    let a = &inside[at..][..nw];
    let out = &mut out[..nw];
    let none = [0u64; 0];
    let x = if i + 1 < planes {
        &inside[at + g.ny * nw..][..nw]
    } else {
        &none[..]
    };
    let y = if j + 1 < g.ny {
        &inside[at + nw..][..nw]
    } else {
        &none[..]
    };
    let caps = match (p.caps, gx == 0 || gx == p.shape[0] || j == 0 || j + 1 == g.ny) {
        (false, _) => 0,
        (true, true) => 1,
        (true, false) => 2,
    };
    for w in 0..nw {
        let aw = a[w];
        let c = match caps {
            0 => 0,
            1 => aw,
            _ => aw & ends(w, g.nz),
        };
        out[w] = [
            x.get(w).map_or(0, |&n| aw ^ n),
            y.get(w).map_or(0, |&n| aw ^ n),
            (aw ^ next_point(a, w)) & below(w, g.nz - 1),
            c,
        ];
    }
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

/// One plane's share of the mesh and of the vertex index words.
struct PlaneOut<'a> {
    pos: &'a mut [[f32; 3]],
    nrm: &'a mut [[f32; 3]],
    keys: &'a mut [u64],
    first: &'a mut [[u32; 2]],
}

struct Ctx<'a> {
    values: &'a [f32],
    inside: &'a [u64],
    /// Planes in the slab.
    planes: usize,
    p: &'a Params,
    g: Rows,
    x0: u64,
    /// idx / res per plane of the slab, per row and per point of a row.
    coords: [Vec<f64>; 3],
    inv_cell: [f64; 3],
    gradient: Option<&'a dyn Gradient>,
    sep: Option<&'a SepGradient>,
}

/// Per task of pass 4: the terms' coefficients of the row and the rotations of a vertex.
struct Work {
    row: Vec<(f64, f64)>,
    rot: Vec<(f64, f64)>,
    /// The edge fractions of a row's vertices, in order.
    t: Vec<f64>,
    /// The row's edge vertices per axis, whose normals come from the tables.
    tabled: [Vec<Tabled>; 3],
}

impl Ctx<'_> {
    /// Pass 4 over plane `i`: its in-plane vertices row by row in point order (y, z, corner
    /// slots), then its x vertices, numbered from `base`; and per word of a row the index of
    /// its first vertex of each kind, for pass 5. A row's edge fractions are found first, in a
    /// loop of loads and divisions alone, so that the samples' cache misses overlap.
    fn emit_vertices(&self, i: usize, base: u32, in_plane: usize, mut out: PlaneOut) {
        let Rows { ny, nz, words: nw } = self.g;
        let plane = ny * nz;
        let mut work = Work {
            row: Vec::new(),
            rot: self.sep.map_or(Vec::new(), |s| s.rotations()),
            t: Vec::new(),
            tabled: Default::default(),
        };
        // Normals from the tables are made per row and axis after the row's positions.
        let tabled = self.sep.filter(|_| !out.nrm.is_empty());
        let (mut c0, mut c1) = (0usize, in_plane);
        let (mut e, mut next) = (vec![[0u64; 4]; nw], vec![[0u64; 4]; nw]);
        self.edge_words(i, 0, &mut next);
        for j in 0..ny {
            std::mem::swap(&mut e, &mut next);
            if j + 1 < ny {
                self.edge_words(i, j + 1, &mut next);
            }
            let e = &e[..];
            let inside = &self.inside[self.g.at(i, j)..][..nw];
            if e.iter().all(|w| *w == [0; 4]) {
                for w in 0..nw {
                    out.first[j * nw + w] = [base + c0 as u32, base + c1 as u32];
                }
                continue;
            }
            let q0 = i * plane + j * nz;
            // The samples the next row's vertices read, asked for now: pass 4 reads a few
            // samples a row, too sparse for the hardware to see coming.
            if j + 1 < ny {
                for (w, &[x, y, z, _]) in next.iter().enumerate() {
                    let mut m = x | y | z;
                    while m != 0 {
                        let q = q0 + nz + w * 64 + m.trailing_zeros() as usize;
                        m &= m - 1;
                        prefetch(self.values, q);
                        prefetch(self.values, q + plane);
                    }
                }
            }
            work.t.clear();
            row_vertices(e, |k, slot| {
                if slot < 3 {
                    work.t.push(self.crossing(q0 + k, slot));
                }
            });
            work.tabled.iter_mut().for_each(Vec::clear);
            let mut n = 0;
            let mut word = usize::MAX;
            row_vertices(e, |k, slot| {
                if k / 64 != word {
                    // The words up to this vertex's begin with the counts so far.
                    for w in word.wrapping_add(1)..=k / 64 {
                        out.first[j * nw + w] = [base + c0 as u32, base + c1 as u32];
                    }
                    word = k / 64;
                }
                let t = if slot < 3 {
                    n += 1;
                    work.t[n - 1]
                } else {
                    0.0
                };
                let at = Point {
                    ijk: [i, j, k],
                    inside: inside[k / 64] >> (k % 64) & 1 != 0,
                };
                let c = if slot == 0 { &mut c1 } else { &mut c0 };
                if tabled.is_some() && slot < 3 {
                    work.tabled[slot].push(Tabled {
                        n: *c,
                        k,
                        t,
                        inside: at.inside,
                    });
                }
                self.put(slot, *c, &at, t, tabled.is_none(), &mut out);
                *c += 1;
            });
            for w in word.wrapping_add(1)..nw {
                out.first[j * nw + w] = [base + c0 as u32, base + c1 as u32];
            }
            if let Some(s) = tabled {
                s.row(i, j, &mut work.row);
                let inv_cell = self.inv_cell;
                s.normals::<0>(&work.row, &work.tabled[0], inv_cell, &mut work.rot, out.nrm);
                s.normals::<1>(&work.row, &work.tabled[1], inv_cell, &mut work.rot, out.nrm);
                s.normals::<2>(&work.row, &work.tabled[2], inv_cell, &mut work.rot, out.nrm);
            }
        }
        debug_assert_eq!(c0, in_plane);
        debug_assert_eq!(c1, out.pos.len());
    }

    /// The crossing and cap-corner bits of the words of row `j` of plane `i` ([`edge_row`]).
    #[inline(always)]
    fn edge_words(&self, i: usize, j: usize, out: &mut [[u64; 4]]) {
        edge_row(self.inside, self.g, self.p, self.planes, self.x0 + i as u64, i, j, out);
    }

    /// The fraction of the way along the edge from sample `q` along `axis` where it crosses
    /// the level, kept [`EDGE_MARGIN`] from either end (0.5 where it is not finite).
    #[inline]
    fn crossing(&self, q: usize, axis: usize) -> f64 {
        let stride = [self.g.ny * self.g.nz, self.g.nz, 1][axis];
        let (va, vb) = (self.values[q] as f64, self.values[q + stride] as f64);
        let t = (self.p.level - va) / (vb - va);
        if t.is_finite() {
            t.clamp(EDGE_MARGIN, 1.0 - EDGE_MARGIN)
        } else {
            0.5
        }
    }

    /// The vertex in `slot` of point `at`, a fraction `t` along its edge, as the `n`-th of its
    /// plane; its normal too unless `edge_normals` is false (those of edge vertices are then
    /// made from the tables after the row).
    #[inline]
    fn put(&self, slot: usize, n: usize, at: &Point, t: f64, edge_normals: bool, out: &mut PlaneOut) {
        let p = self.p;
        let [i, j, k] = at.ijk;
        let idx = [self.x0 + i as u64, j as u64, k as u64];
        let mut r = [self.coords[0][i], self.coords[1][j], self.coords[2][k]];
        let normal = if slot == 3 {
            // A cap corner: the sample itself, its normal the outward normal of the boundary
            // planes it lies on.
            corner_normal(idx, p.shape)
        } else {
            r[slot] = (idx[slot] as f64 + t) / p.res[slot] as f64;
            match self.gradient {
                Some(g) if edge_normals && !out.nrm.is_empty() => edge_normal(g, r, p.cell, slot, at.inside),
                _ => [0.0; 3],
            }
        };
        out.pos[n] = [0, 1, 2].map(|a| (r[a] * p.cell[a]) as f32);
        if !out.nrm.is_empty() && (edge_normals || slot == 3) {
            out.nrm[n] = normal;
        }
        if !out.keys.is_empty() {
            out.keys[n] = Key::new(idx, slot as u64, p.shape).0;
        }
    }

    /// Pass 5 over the cubes of plane `i`: per cube in (j, k) order its [`TRI_EDGES`], then
    /// the caps of its boundary faces in face order. The vertex of each crossing edge is found
    /// once per cube: the vertex of its owning point's slot, the first index of the point's word
    /// plus the vertices of the points below it in the word.
    fn emit_triangles(&self, i: usize, first: &[[u32; 2]], tris: &mut [[u32; 3]]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU has POPCNT, as just checked.
            return unsafe { self.emit_triangles_popcnt(i, first, tris) };
        }
        self.emit_triangles_in(i, first, tris)
    }

    /// [`emit_triangles`](Self::emit_triangles) compiled for POPCNT (see
    /// [`classify_plane_popcnt`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "popcnt")]
    fn emit_triangles_popcnt(&self, i: usize, first: &[[u32; 2]], tris: &mut [[u32; 3]]) {
        self.emit_triangles_in(i, first, tris)
    }

    #[inline(always)]
    fn emit_triangles_in(&self, i: usize, first: &[[u32; 2]], tris: &mut [[u32; 3]]) {
        let g = self.g;
        let (ny, nz, nw) = (g.ny, g.nz, g.words);
        let p = self.p;
        let gx = self.x0 + i as u64;
        let mut n = 0;
        // The crossing bits of rows j and j + 1 of planes i and i + 1 (corners c = dx + 2 dy).
        let mut e: [Vec<[u64; 4]>; 4] = std::array::from_fn(|_| vec![[0u64; 4]; nw]);
        self.edge_words(i, 0, &mut e[2]);
        self.edge_words(i + 1, 0, &mut e[3]);
        for j in 0..ny - 1 {
            let [e0, e1, e2, e3] = &mut e;
            std::mem::swap(e0, e2);
            std::mem::swap(e1, e3);
            self.edge_words(i, j + 1, e2);
            self.edge_words(i + 1, j + 1, e3);
            let cubes = CubeRow::new(self.inside, i, j, g);
            // The crossing bits and first indices of the rows of corners c = dx + 2 dy.
            let at = [g.at(i, j), g.at(i + 1, j), g.at(i, j + 1), g.at(i + 1, j + 1)];
            let rows: [RowWords; 4] = std::array::from_fn(|r| (&e[r][..], &first[at[r]..][..nw]));
            for w in 0..nw {
                let c = cubes.corners(w);
                let mut active = mixed(&c, w, nz - 1);
                if p.caps {
                    active |= boundary_cubes(gx, j, w, g, p.shape[0]);
                }
                while active != 0 {
                    let b = active.trailing_zeros() as usize;
                    active &= active - 1;
                    let k = w * 64 + b;
                    let cs = case_of(&c, b);
                    let vertex = |corner: usize, slot: usize| vertex_at(&rows[corner & 3], k + (corner >> 2), slot);
                    let ids = cube_vertices(&rows, k);
                    for t in &TRI_EDGES[cs as usize][..TRI_COUNT[cs as usize] as usize] {
                        tris[n] = [ids[t[0] as usize], ids[t[1] as usize], ids[t[2] as usize]];
                        n += 1;
                    }
                    if p.caps {
                        let item = |e: u8| {
                            if e >= CORNER {
                                vertex((e - CORNER) as usize, 3)
                            } else {
                                ids[e as usize]
                            }
                        };
                        let faces = boundary_faces(gx, j, k, ny, nz, p.shape[0]);
                        for f in 0..6 {
                            if faces >> f & 1 == 1 {
                                let sq = square_case(cs, f);
                                for t in &CAP_TRIS[f][sq][..CAP_COUNT[f][sq] as usize] {
                                    tris[n] = [item(t[0]), item(t[1]), item(t[2])];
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
}

/// A row's crossing and cap-corner words and the first vertex indices of its words.
type RowWords<'a> = (&'a [[u64; 4]], &'a [[u32; 2]]);

/// The vertex in `slot` of point `k` of a row, given the row's crossing bits and first indices.
#[inline(always)]
fn vertex_at((edges, first): &RowWords, k: usize, slot: usize) -> u32 {
    let (w, b) = (k / 64, k % 64);
    let ([x, y, z, c], [f0, f1]) = (edges[w], first[w]);
    let low = (1u64 << b) - 1;
    if slot == 0 {
        return f1 + (x & low).count_ones();
    }
    let mut v = f0 + (y & low).count_ones() + (z & low).count_ones() + (c & low).count_ones();
    if slot >= 2 {
        v += (y >> b & 1) as u32;
    }
    if slot == 3 {
        v += (z >> b & 1) as u32;
    }
    v
}

/// The vertex of each edge of cube `k` of a row of cubes (meaningful for the edges that
/// cross), given the crossing bits and first indices of the rows of corners `c = dx + 2 dy`.
/// Edge `e = 4·axis + r` starts at the corner [`EDGE_LOW`](super::mc_tables::EDGE_LOW)`[e]`: x edges at corners 0, 2, 4,
/// 6 (rows 0 and 2, at k and k + 1), y edges at 0, 1, 4, 5 (rows 0 and 1), z edges at 0 to 3
/// (every row, at k). A point's rank in its row at k + 1 is its rank at k plus the vertices
/// of point k, so every edge comes from the four rows' ranks at k.
#[inline(always)]
fn cube_vertices(rows: &[RowWords; 4], k: usize) -> [u32; 12] {
    let (w, b) = (k / 64, k % 64);
    let low = (1u64 << b) - 1;
    // Per row: the index of point k's first in-plane vertex and of its x vertex, and the
    // point's slots that hold one.
    let rank = |r: usize| {
        let ([x, y, z, c], [f0, f1]) = (rows[r].0[w], rows[r].1[w]);
        let at = f0 + (y & low).count_ones() + (z & low).count_ones() + (c & low).count_ones();
        let bit = |m: u64| (m >> b & 1) as u32;
        (at, f1 + (x & low).count_ones(), [bit(x), bit(y), bit(z), bit(c)])
    };
    let r = [rank(0), rank(1), rank(2), rank(3)];
    let in_plane = |r: &(u32, u32, [u32; 4])| r.2[1] + r.2[2] + r.2[3];
    [
        r[0].1,
        r[2].1,
        r[0].1 + r[0].2[0],
        r[2].1 + r[2].2[0],
        r[0].0,
        r[1].0,
        r[0].0 + in_plane(&r[0]),
        r[1].0 + in_plane(&r[1]),
        r[0].0 + r[0].2[1],
        r[1].0 + r[1].2[1],
        r[2].0 + r[2].2[1],
        r[3].0 + r[3].2[1],
    ]
}

/// Asks for the cache line of `v[q]`, if there is one.
#[inline(always)]
fn prefetch(v: &[f32], q: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = v.get(q) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch reads nothing the program sees, and the address is within `v`.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((x as *const f32).cast()) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (v, q);
}

/// A lattice point holding a vertex: its plane in the slab, row and point in the row, and
/// whether it is inside.
struct Point {
    ijk: [usize; 3],
    inside: bool,
}

/// `f(k, slot)` for each vertex of a row in the order of pass 4, word by word: the in-plane
/// vertices of the word's points in point order (y, z, corner slots), then its x vertices.
#[inline(always)]
fn row_vertices(e: &[[u64; 4]], mut f: impl FnMut(usize, usize)) {
    for (w, &[x, y, z, c]) in e.iter().enumerate() {
        let mut m = y | z | c;
        while m != 0 {
            let b = m.trailing_zeros() as usize;
            m &= m - 1;
            for (bits, slot) in [(y, 1), (z, 2), (c, 3)] {
                if bits >> b & 1 != 0 {
                    f(w * 64 + b, slot);
                }
            }
        }
        let mut m = x;
        while m != 0 {
            let b = m.trailing_zeros() as usize;
            m &= m - 1;
            f(w * 64 + b, 0);
        }
    }
}

/// The unit normal of an edge vertex at `r` (cell units) on an edge along `axis`: the physical
/// gradient (∂φ/∂(r·cell) = ∂φ/∂r / cell), normalised. At a critical point of the field it is
/// the edge's own direction, out of the inside end (`inside`: the edge's low sample is inside).
pub(crate) fn edge_normal(g: &dyn Gradient, r: [f64; 3], cell: [f64; 3], axis: usize, inside: bool) -> [f32; 3] {
    unit_normal(g.at(r), cell, axis, inside)
}

/// [`edge_normal`] of the gradient `g` (with respect to cell units).
pub(crate) fn unit_normal(g: [f64; 3], cell: [f64; 3], axis: usize, inside: bool) -> [f32; 3] {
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

    /// The gradient of a random cosine sum, offered as one (`separable`) or only pointwise.
    struct Waves(PeriodicSurface, f64, bool);

    impl Gradient for Waves {
        fn at(&self, r: [f64; 3]) -> [f64; 3] {
            self.0.gradient(r).map(|g| self.1 * g)
        }
        fn cosine_sum(&self) -> Option<(&PeriodicSurface, f64)> {
            self.2.then_some((&self.0, self.1))
        }
    }

    /// The first index where `a` and `b` differ.
    fn first_difference<T: PartialEq>(a: &[T], b: &[T]) -> Option<usize> {
        (0..a.len().max(b.len())).find(|&n| a.get(n) != b.get(n))
    }

    /// The row-wise passes make the first path's mesh ([`super::super::mc_reference`]) on
    /// random fields: the same vertices (keys, positions bit for bit) in the same order, the
    /// same triangles, shared prefix and non-finite count; normals bit for bit from a pointwise
    /// gradient and to rounding from a cosine sum's tables. Rows longer than a word, samples
    /// on the level, ±∞ and NaN, both sides, caps, and slabs anywhere in the domain.
    #[test]
    fn the_row_passes_make_the_reference_mesh_on_random_fields() {
        use crate::model::Term;
        let mut seed = 5u64;
        let mut scratch = Scratch::default();
        let mut old = super::super::mc_reference::Scratch::default();
        for case in 0..400 {
            let long = |seed: &mut u64| {
                if below(seed, 4) == 0 {
                    60 + below(seed, 90)
                } else {
                    1 + below(seed, 9)
                }
            };
            let shape = [1 + below(&mut seed, 6), long(&mut seed), long(&mut seed)];
            let (ny, nz) = ((shape[1] + 1) as usize, (shape[2] + 1) as usize);
            let terms = (0..1 + below(&mut seed, 6))
                .map(|_| {
                    let h = [0, 1, 2].map(|_| below(&mut seed, 7) as f64 - 3.0);
                    let a = below(&mut seed, 9) as f64 / 4.0 - 1.0;
                    Term::new(
                        a,
                        h,
                        below(&mut seed, 13) as f64 / 2.0,
                        1.0 + below(&mut seed, 2) as f64,
                    )
                })
                .collect();
            let waves = PeriodicSurface::new(terms);
            // Smooth values, or a few levels (many samples on the level), with some ±∞ and NaN.
            let rough = below(&mut seed, 3) == 0;
            let special = below(&mut seed, 4) == 0;
            let all: Vec<f32> = (0..shape[0] + 1)
                .flat_map(|i| (0..ny).flat_map(move |j| (0..nz).map(move |k| [i, j as u64, k as u64])))
                .map(|idx| {
                    let r = [0, 1, 2].map(|a| idx[a] as f64 / shape[a] as f64);
                    let mut v = if rough {
                        below(&mut seed, 3) as f32 - 1.0
                    } else {
                        waves.eval(r) as f32
                    };
                    if special && below(&mut seed, 50) == 0 {
                        v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][below(&mut seed, 3) as usize];
                    }
                    v
                })
                .collect();
            let p = Params {
                shape,
                res: [0, 1, 2].map(|a| shape[a] as u32),
                cell: [1.0, 1.5, 0.75],
                level: if rough {
                    0.0
                } else {
                    below(&mut seed, 9) as f64 / 10.0 - 0.4
                },
                side: if below(&mut seed, 2) == 0 {
                    Side::Below
                } else {
                    Side::Above
                },
                caps: below(&mut seed, 2) == 0,
                keys: below(&mut seed, 4) != 0,
            };
            let x0 = below(&mut seed, shape[0]);
            let planes = 2 + below(&mut seed, shape[0] - x0) as usize;
            let plane = ny * nz;
            let slab = Slab {
                values: &all[x0 as usize * plane..(x0 as usize + planes) * plane],
                x0,
                planes,
            };
            let sign = if p.side == Side::Below { 1.0 } else { -1.0 };
            let separable = below(&mut seed, 2) == 0;
            let g = Waves(waves, sign, separable);
            let gradient = (below(&mut seed, 4) != 0).then_some(&g as &dyn Gradient);
            let (mut got, mut want) = (TileMesh::default(), TileMesh::default());
            extract(&slab, &p, gradient, &mut scratch, &mut got).unwrap();
            super::super::mc_reference::extract(&slab, &p, gradient, &mut old, &mut want).unwrap();
            let what = format!("case {case}: {shape:?} x0 {x0} planes {planes} {p:?} separable {separable}");
            let bits = |v: &[[f32; 3]]| v.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(first_difference(&got.keys, &want.keys), None, "{what}: keys");
            let (pa, pb) = (bits(&got.positions), bits(&want.positions));
            assert_eq!(first_difference(&pa, &pb), None, "{what}: positions");
            assert_eq!(
                first_difference(&got.triangles, &want.triangles),
                None,
                "{what}: triangles"
            );
            assert_eq!((got.shared, got.non_finite), (want.shared, want.non_finite), "{what}");
            assert_eq!(got.normals.len(), want.normals.len(), "{what}");
            for (n, (a, b)) in got.normals.iter().zip(&want.normals).enumerate() {
                let d = (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max);
                let tol = if separable { 1e-6 } else { 0.0 };
                assert!(d <= tol, "{what}: normal {n}: {a:?}, {b:?}");
            }
            let counted = count(&slab, &p, &mut scratch).unwrap();
            assert_eq!(counted.vertices, got.positions.len() as u64, "{what}");
            assert_eq!(counted.triangles, got.triangles.len() as u64, "{what}");
        }
    }

    /// The bit words of the inside test agree with the test a value at a time, on the level,
    /// at ±0, ±∞ and NaN.
    #[test]
    fn inside_words_are_the_sign_test() {
        let mut seed = 3u64;
        let pool = [
            0.0f32,
            -0.0,
            0.25,
            -0.25,
            1.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e-30,
        ];
        for _ in 0..200 {
            let v: Vec<f32> = (0..64)
                .map(|_| pool[below(&mut seed, pool.len() as u64) as usize])
                .collect();
            for (sign, level) in [(1.0f32, 0.0f32), (-1.0, 0.25), (1.0, 0.25), (-1.0, -0.0)] {
                let lv = sign * level;
                assert_eq!(word_bits(&v, sign, lv), word_bits_scalar(&v, sign, lv));
                assert_eq!(word_bits(&v[..37], sign, lv), word_bits_scalar(&v[..37], sign, lv));
            }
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
