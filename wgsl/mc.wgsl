// wgsl/mc.wgsl: marching cubes over one slab of lattice points, the passes of src/mesh/mc.rs
// (see its module docs): `count` (per row of points: in-plane vertices, x-edge vertices and
// the triangles of the row's cubes), then an exclusive scan of those counts (wgsl/scan.wgsl),
// then `emit_vertices` and `emit_triangles`, which recount within their row and write at the
// scanned offsets. The host (src/gpu/mc.rs) uploads the tables of src/mesh/tables.rs.

struct Mc {
    planes: u32,   // lattice planes in the slab (cubes along x + 1)
    ny1: u32,      // lattice points along y: shape y + 1
    nz1: u32,      // lattice points along z: shape z + 1
    wg_x: u32,     // workgroups along x of the dispatch grid
    sy: u32,       // field samples along y per plane
    pitch: u32,    // field values per (plane, y) row
    wrap: u32,     // 1: lattice point shape along y and z is sample 0 (a periodic field)
    caps: u32,     // 1: close the solid on the domain boundary
    x0: u32,       // global x of the slab's first plane
    shape0: u32,   // the domain's shape along x
    n_v: u32,      // vertex counts in `counts` (2 · planes · ny1); triangle counts follow
    rows: u32,     // rows this dispatch walks
    res: vec3<f32>,
    level: f32,
    cell: vec3<f32>,
    sign: f32,     // 1: inside is φ ≤ level; −1: φ ≥ level
}

// Offsets into `tables` (src/gpu/mc.rs writes them in this order).
const TRI_COUNT: u32 = 0u;       // 256 counts
const TRI_EDGES: u32 = 256u;     // 256 · 5 triangles, three edge items per u32 (8 bits each)
const CAP_COUNT: u32 = 1536u;    // 6 faces · 16 square cases
const CAP_TRIS: u32 = 1632u;     // 6 · 16 · 3 triangles, packed as TRI_EDGES
const FACE_CORNERS: u32 = 1920u; // 6 faces, four corners per u32 (8 bits each)
const EDGE_LOW: u32 = 1926u;     // 12 edges
const CORNER_ITEM: u32 = 12u;    // a cap item at or above this is a corner
const MARGIN: f32 = 1e-3;        // mesh::mc::EDGE_MARGIN
const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> mc: Mc;
@group(0) @binding(1) var<storage, read> tables: array<u32>;
@group(0) @binding(2) var<storage, read> field: array<f32>;
@group(0) @binding(3) var<storage, read_write> counts: array<u32>;
// Per lattice point and slot (x, y, z edge, corner): the vertex there, where one is.
@group(0) @binding(4) var<storage, read_write> slots: array<u32>;
@group(0) @binding(5) var<storage, read_write> positions: array<f32>;
// Per vertex: ((point · 4 + slot) << 1) | inside(point), for keys and normals on the host.
@group(0) @binding(6) var<storage, read_write> owners: array<u32>;
@group(0) @binding(7) var<storage, read_write> triangles: array<u32>;

var<workgroup> acc: array<atomic<u32>, 3>;
var<workgroup> scan0: array<u32, WG>;
var<workgroup> scan1: array<u32, WG>;

fn value(i: u32, j: u32, k: u32) -> f32 {
    var jj = j;
    var kk = k;
    if (mc.wrap != 0u) {
        if (jj + 1u == mc.ny1) {
            jj = 0u;
        }
        if (kk + 1u == mc.nz1) {
            kk = 0u;
        }
    }
    return field[(i * mc.sy + jj) * mc.pitch + kk];
}

// One sign test, as the CPU reference: NaN compares false, so it is outside.
fn inside(i: u32, j: u32, k: u32) -> u32 {
    return select(0u, 1u, mc.sign * value(i, j, k) <= mc.sign * mc.level);
}

// Slot bits: 1 x edge, 2 y edge, 4 z edge, 8 cap corner (mesh::mc::X_EDGE …).
fn mask(i: u32, j: u32, k: u32) -> u32 {
    let a = inside(i, j, k);
    var m = 0u;
    if (i + 1u < mc.planes) {
        m |= a ^ inside(i + 1u, j, k);
    }
    if (j + 1u < mc.ny1) {
        m |= (a ^ inside(i, j + 1u, k)) << 1u;
    }
    if (k + 1u < mc.nz1) {
        m |= (a ^ inside(i, j, k + 1u)) << 2u;
    }
    if (mc.caps != 0u && a != 0u) {
        let gx = mc.x0 + i;
        if (gx == 0u || gx == mc.shape0 || j == 0u || j + 1u == mc.ny1 || k == 0u || k + 1u == mc.nz1) {
            m |= 8u;
        }
    }
    return m;
}

// Corner c = dx + 2 dy + 4 dz.
fn cube_case(i: u32, j: u32, k: u32) -> u32 {
    var c = 0u;
    for (var n = 0u; n < 8u; n++) {
        c |= inside(i + (n & 1u), j + ((n >> 1u) & 1u), k + ((n >> 2u) & 1u)) << n;
    }
    return c;
}

fn boundary_faces(i: u32, j: u32, k: u32) -> u32 {
    let gx = mc.x0 + i;
    return select(0u, 1u, gx == 0u) | select(0u, 2u, gx + 1u == mc.shape0) | select(0u, 4u, j == 0u)
        | select(0u, 8u, j + 2u == mc.ny1) | select(0u, 16u, k == 0u) | select(0u, 32u, k + 2u == mc.nz1);
}

fn square_case(c: u32, f: u32) -> u32 {
    let cs = tables[FACE_CORNERS + f];
    var sq = 0u;
    for (var m = 0u; m < 4u; m++) {
        sq |= ((c >> ((cs >> (8u * m)) & 255u)) & 1u) << m;
    }
    return sq;
}

fn cube_triangles(i: u32, j: u32, k: u32, c: u32) -> u32 {
    var n = tables[TRI_COUNT + c];
    if (mc.caps != 0u) {
        let faces = boundary_faces(i, j, k);
        for (var f = 0u; f < 6u; f++) {
            if (((faces >> f) & 1u) != 0u) {
                n += tables[CAP_COUNT + f * 16u + square_case(c, f)];
            }
        }
    }
    return n;
}

fn row_of(wid: vec3<u32>) -> u32 {
    return wid.x + wid.y * mc.wg_x;
}

@compute @workgroup_size(WG)
fn count(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let row = row_of(wid);
    if (row >= mc.rows) {
        return;
    }
    let i = row / mc.ny1;
    let j = row % mc.ny1;
    if (lane < 3u) {
        atomicStore(&acc[lane], 0u);
    }
    workgroupBarrier();
    let cubes = i + 1u < mc.planes && j + 1u < mc.ny1;
    var n0 = 0u;
    var n1 = 0u;
    var nt = 0u;
    for (var k = lane; k < mc.nz1; k += WG) {
        let m = mask(i, j, k);
        n0 += countOneBits(m & 14u);
        n1 += m & 1u;
        if (cubes && k + 1u < mc.nz1) {
            let c = cube_case(i, j, k);
            // All inside or all outside, away from the boundary: nothing to count.
            if ((c != 0u && c != 255u) || mc.caps != 0u) {
                nt += cube_triangles(i, j, k, c);
            }
        }
    }
    atomicAdd(&acc[0], n0);
    atomicAdd(&acc[1], n1);
    atomicAdd(&acc[2], nt);
    workgroupBarrier();
    if (lane == 0u) {
        counts[(2u * i) * mc.ny1 + j] = atomicLoad(&acc[0]);
        counts[(2u * i + 1u) * mc.ny1 + j] = atomicLoad(&acc[1]);
        counts[mc.n_v + i * mc.ny1 + j] = atomicLoad(&acc[2]);
    }
}

// Inclusive scans of scan0 and scan1 over the workgroup's lanes (Hillis–Steele).
fn scan_lanes(lane: u32) {
    workgroupBarrier();
    for (var off = 1u; off < WG; off <<= 1u) {
        var a = 0u;
        var b = 0u;
        if (lane >= off) {
            a = scan0[lane - off];
            b = scan1[lane - off];
        }
        workgroupBarrier();
        scan0[lane] += a;
        scan1[lane] += b;
        workgroupBarrier();
    }
}

fn point(i: u32, j: u32, k: u32) -> u32 {
    return (i * mc.ny1 + j) * mc.nz1 + k;
}

fn put(v: u32, q: u32, slot: u32, r: vec3<f32>, a: u32) {
    let p = r / mc.res * mc.cell;
    positions[3u * v] = p.x;
    positions[3u * v + 1u] = p.y;
    positions[3u * v + 2u] = p.z;
    owners[v] = ((q * 4u + slot) << 1u) | a;
    slots[q * 4u + slot] = v;
}

// The lattice point in sample units, with t of the way along `axis` to the next point where
// the field crosses the level (kept MARGIN from either end; 0.5 where t is not finite).
fn edge_point(i: u32, j: u32, k: u32, axis: u32) -> vec3<f32> {
    var d = vec3<u32>(0u, 0u, 0u);
    d[axis] = 1u;
    let va = value(i, j, k);
    let vb = value(i + d.x, j + d.y, k + d.z);
    var t = (mc.level - va) / (vb - va);
    if (abs(t) <= 3.0e38) {
        t = clamp(t, MARGIN, 1.0 - MARGIN);
    } else {
        t = 0.5;
    }
    var r = vec3<f32>(f32(mc.x0 + i), f32(j), f32(k));
    r[axis] += t;
    return r;
}

@compute @workgroup_size(WG)
fn emit_vertices(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let row = row_of(wid);
    if (row >= mc.rows) {
        return;
    }
    let i = row / mc.ny1;
    let j = row % mc.ny1;
    // Exclusive offsets of this row's in-plane slots and of its x edges.
    var base0 = counts[(2u * i) * mc.ny1 + j];
    var base1 = counts[(2u * i + 1u) * mc.ny1 + j];
    let chunks = (mc.nz1 + WG - 1u) / WG;
    for (var c = 0u; c < chunks; c++) {
        let k = c * WG + lane;
        var m = 0u;
        if (k < mc.nz1) {
            m = mask(i, j, k);
        }
        let a0 = countOneBits(m & 14u);
        let a1 = m & 1u;
        scan0[lane] = a0;
        scan1[lane] = a1;
        scan_lanes(lane);
        var v0 = base0 + scan0[lane] - a0;
        let v1 = base1 + scan1[lane] - a1;
        base0 += scan0[WG - 1u];
        base1 += scan1[WG - 1u];
        workgroupBarrier();
        if (m != 0u) {
            let q = point(i, j, k);
            let a = inside(i, j, k);
            // In-plane slots in key order: y edge, z edge, corner; then the x edge.
            if ((m & 2u) != 0u) {
                put(v0, q, 1u, edge_point(i, j, k, 1u), a);
                v0 += 1u;
            }
            if ((m & 4u) != 0u) {
                put(v0, q, 2u, edge_point(i, j, k, 2u), a);
                v0 += 1u;
            }
            if ((m & 8u) != 0u) {
                put(v0, q, 3u, vec3<f32>(f32(mc.x0 + i), f32(j), f32(k)), a);
            }
            if ((m & 1u) != 0u) {
                put(v1, q, 0u, edge_point(i, j, k, 0u), a);
            }
        }
    }
}

// The vertex of cube (i, j, k)'s edge or corner `item`: the slot of the owning point.
fn vertex(i: u32, j: u32, k: u32, item: u32) -> u32 {
    var c = 0u;
    var slot = 3u;
    if (item >= CORNER_ITEM) {
        c = item - CORNER_ITEM;
    } else {
        c = tables[EDGE_LOW + item];
        slot = item / 4u;
    }
    return slots[point(i + (c & 1u), j + ((c >> 1u) & 1u), k + ((c >> 2u) & 1u)) * 4u + slot];
}

fn put_triangle(t: u32, i: u32, j: u32, k: u32, packed: u32) {
    triangles[3u * t] = vertex(i, j, k, packed & 255u);
    triangles[3u * t + 1u] = vertex(i, j, k, (packed >> 8u) & 255u);
    triangles[3u * t + 2u] = vertex(i, j, k, (packed >> 16u) & 255u);
}

@compute @workgroup_size(WG)
fn emit_triangles(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let row = row_of(wid);
    if (row >= mc.rows) {
        return;
    }
    // Rows of cubes: planes − 1 by ny1 − 1.
    let i = row / (mc.ny1 - 1u);
    let j = row % (mc.ny1 - 1u);
    var base = counts[mc.n_v + i * mc.ny1 + j] - counts[mc.n_v];
    let chunks = (mc.nz1 - 1u + WG - 1u) / WG;
    for (var ch = 0u; ch < chunks; ch++) {
        let k = ch * WG + lane;
        var c = 0u;
        var n = 0u;
        if (k + 1u < mc.nz1) {
            c = cube_case(i, j, k);
            if ((c != 0u && c != 255u) || mc.caps != 0u) {
                n = cube_triangles(i, j, k, c);
            }
        }
        scan0[lane] = n;
        scan1[lane] = 0u;
        scan_lanes(lane);
        var t = base + scan0[lane] - n;
        base += scan0[WG - 1u];
        workgroupBarrier();
        if (n != 0u) {
            let count = tables[TRI_COUNT + c];
            for (var e = 0u; e < count; e++) {
                put_triangle(t, i, j, k, tables[TRI_EDGES + c * 5u + e]);
                t += 1u;
            }
            if (mc.caps != 0u) {
                let faces = boundary_faces(i, j, k);
                for (var f = 0u; f < 6u; f++) {
                    if (((faces >> f) & 1u) != 0u) {
                        let sq = f * 16u + square_case(c, f);
                        for (var e = 0u; e < tables[CAP_COUNT + sq]; e++) {
                            put_triangle(t, i, j, k, tables[CAP_TRIS + sq * 3u + e]);
                            t += 1u;
                        }
                    }
                }
            }
        }
    }
}
