// wgsl/mc.wgsl: marching cubes over one slab of lattice points, the passes of src/mesh/mc.rs
// (see its module docs) on bit sets:
//
// * `classify`: each sample once (four per load), to one inside bit per lattice point, 32
//   points of a row per word;
// * `count`: per row of points, its in-plane vertices (y, z edges, cap corners), its x-edge
//   vertices and the triangles of the row of cubes it starts, all from whole words (edge
//   crossings are XORs of neighbouring rows' words; uniform cubes are skipped 32 at a time);
// * an exclusive scan of those counts (wgsl/scan.wgsl) gives every row its offsets;
// * `emit_vertices` and `emit_triangles` recount within their row and write at the offsets.
//
// One invocation walks one row, so no pass needs a barrier. The host (src/gpu/mc.rs) uploads
// the tables of src/mesh/tables.rs.

struct Mc {
    planes: u32,   // lattice planes in the slab (cubes along x + 1)
    ny1: u32,      // lattice points along y: shape y + 1
    nz1: u32,      // lattice points along z: shape z + 1
    wg_x: u32,     // workgroups along x of the dispatch grid
    sy: u32,       // field rows per plane
    pitch4: u32,   // vec4s per field row
    wrap: u32,     // 1: lattice point shape along y and z is sample 0 (a periodic field)
    caps: u32,     // 1: close the solid on the domain boundary
    x0: u32,       // global x of the slab's first plane
    shape0: u32,   // the domain's shape along x
    n_v: u32,      // vertex counts in `counts` (2 · planes · ny1); triangle counts follow
    items: u32,    // invocations this dispatch needs
    words: u32,    // bit words per row: ⌈nz1 / 32⌉
    volume: u32,   // 1: `emit_triangles` sums each cube row's signed volume instead of writing
    _pad1: u32,
    _pad2: u32,
    res: vec3<f32>,
    level: f32,
    cell: vec3<f32>,
    sign: f32,     // 1: inside is φ ≤ level; −1: φ ≥ level
}

// Prepended by src/gpu/mc.rs from src/mesh/tables.rs and src/mesh/mc.rs, so the two sides
// cannot drift: WG (lanes per workgroup); the word offsets of the tables it uploads into
// `tables`, in this order: TRI_COUNT (256 counts), TRI_EDGES (256 · 5 triangles, three edge
// items per u32, 8 bits each), CAP_COUNT (6 faces · 16 square cases), CAP_TRIS (6 · 16 · 3
// triangles, packed as TRI_EDGES), FACE_CORNERS (6 faces, four corners per u32, 8 bits each),
// EDGE_LOW (12 edges); TABLE_VEC4 (the vec4s they fill); CORNER_ITEM (a cap item at or above
// it is a corner); MARGIN (mesh::mc::EDGE_MARGIN).

fn table(n: u32) -> u32 {
    return tables[n >> 2u][n & 3u];
}

@group(0) @binding(0) var<uniform> mc: Mc;
// Uniform, not storage: CPU adapters pay each storage load lane by lane.
@group(0) @binding(1) var<uniform> tables: array<vec4<u32>, TABLE_VEC4>;
@group(0) @binding(2) var<storage, read> field: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> counts: array<u32>;
// Per lattice point and slot (x, y, z edge, corner): the vertex there, where one is.
@group(0) @binding(4) var<storage, read_write> slots: array<u32>;
// Per vertex: the position's f32 bits, and in w ((point · 4 + slot) << 1) | inside(point), for
// keys and normals on the host. Integers, so that no bit pattern passes through a float (which
// may flush); one store per vertex: on CPU adapters each store is paid lane by lane.
@group(0) @binding(5) var<storage, read_write> vertices: array<vec4<u32>>;
// Per triangle: its three vertices (w unused), one store each.
@group(0) @binding(6) var<storage, read_write> triangles: array<vec4<u32>>;
@group(0) @binding(7) var<storage, read_write> inside_bits: array<u32>;
// Per row of cubes, in volume mode: the signed volume of its triangles (mesh::signed_volume).
@group(0) @binding(8) var<storage, read_write> partials: array<f32>;
// Lattice points whose sample is ±∞ or NaN, counted by `classify` from the samples' bits
// (WGSL may assume finite floats, bits it cannot): the host refuses such a field.
@group(0) @binding(9) var<storage, read_write> non_finite: atomic<u32>;

fn item(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * mc.wg_x * WG;
}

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
    return field[(i * mc.sy + jj) * mc.pitch4 + kk / 4u][kk % 4u];
}

// Bits of lattice points k < n within word w.
fn below(w: u32, n: u32) -> u32 {
    let k0 = w * 32u;
    if (n >= k0 + 32u) {
        return 0xffffffffu;
    }
    if (n <= k0) {
        return 0u;
    }
    return (1u << (n - k0)) - 1u;
}

@compute @workgroup_size(WG)
fn classify(@builtin(global_invocation_id) gid: vec3<u32>) {
    let id = item(gid);
    if (id >= mc.items) {
        return;
    }
    let w = id % mc.words;
    let row = id / mc.words;
    let i = row / mc.ny1;
    var j = row % mc.ny1;
    if (mc.wrap != 0u && j + 1u == mc.ny1) {
        j = 0u;
    }
    let base = (i * mc.sy + j) * mc.pitch4;
    let last = mc.nz1 - 1u;
    var bits = 0u;
    for (var q = 0u; q < 8u; q++) {
        let k = w * 32u + 4u * q;
        if (k >= mc.nz1) {
            break;
        }
        var v = vec4<f32>(0.0);
        if (k / 4u < mc.pitch4) {
            v = field[base + k / 4u];
        }
        // The far lattice point of a periodic row is its sample 0.
        if (mc.wrap != 0u && last >= k && last < k + 4u) {
            v[last - k] = field[base].x;
        }
        let bad = (bitcast<vec4<u32>>(v) & vec4<u32>(0x7fffffffu)) >= vec4<u32>(0x7f800000u);
        let lanes = select(vec4<u32>(0u), vec4<u32>(1u), bad & (vec4<u32>(k) + vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(mc.nz1)));
        let nf = lanes.x + lanes.y + lanes.z + lanes.w;
        if (nf > 0u) {
            atomicAdd(&non_finite, nf);
        }
        // One sign test, as the CPU reference: NaN compares false, so it is outside.
        let ins = select(vec4<u32>(0u), vec4<u32>(1u), mc.sign * v <= vec4<f32>(mc.sign * mc.level));
        bits |= (ins.x | (ins.y << 1u) | (ins.z << 2u) | (ins.w << 3u)) << (4u * q);
    }
    inside_bits[id] = bits & below(w, mc.nz1);
}

fn word(i: u32, j: u32, w: u32) -> u32 {
    return inside_bits[(i * mc.ny1 + j) * mc.words + w];
}

// Word w of rows (i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1), indexed by dx + 2 dy as
// corners are; zero for rows past the slab (hx, hy false) and past the last word. Passes walk
// a row's words in order and carry each quad into the next step, loading four words a step.
fn quad(i: u32, j: u32, w: u32, hx: bool, hy: bool) -> vec4<u32> {
    var q = vec4<u32>(0u);
    if (w >= mc.words) {
        return q;
    }
    q.x = word(i, j, w);
    if (hx) {
        q.y = word(i + 1u, j, w);
    }
    if (hy) {
        q.z = word(i, j + 1u, w);
    }
    if (hx && hy) {
        q.w = word(i + 1u, j + 1u, w);
    }
    return q;
}

// Bit k of the set is bit k + 1 of `a` (carried in from bit 0 of the next word).
fn up(a: u32, next: u32) -> u32 {
    return (a >> 1u) | ((next & 1u) << 31u);
}

// Slot words of row (i, j), word w (`q` its quad, `n` the next word's): x, y, z edges
// crossing and cap corners.
struct Slots {
    x: u32,
    y: u32,
    z: u32,
    c: u32,
}

fn slot_words(i: u32, j: u32, w: u32, q: vec4<u32>, n: vec4<u32>, hx: bool, hy: bool) -> Slots {
    let a = q.x;
    var s: Slots;
    s.x = select(0u, a ^ q.y, hx);
    s.y = select(0u, a ^ q.z, hy);
    s.z = (a ^ up(a, n.x)) & below(w, mc.nz1 - 1u);
    s.c = 0u;
    if (mc.caps != 0u) {
        let gx = mc.x0 + i;
        if (gx == 0u || gx == mc.shape0 || j == 0u || j + 1u == mc.ny1) {
            s.c = a;
        } else {
            let ends = below(w, 1u) | (below(w, mc.nz1) & ~below(w, mc.nz1 - 1u));
            s.c = a & ends;
        }
    }
    return s;
}

// Cubes of the word that may make triangles: not uniform, or (capping) on the boundary.
fn live_cubes(i: u32, j: u32, w: u32, q: vec4<u32>, n: vec4<u32>) -> u32 {
    let every = q.x & q.y & q.z & q.w;
    let some = q.x | q.y | q.z | q.w;
    let full = every & up(every, n.x & n.y & n.z & n.w);
    let empty = ~(some | up(some, n.x | n.y | n.z | n.w));
    let cubes = below(w, mc.nz1 - 1u);
    var live = cubes & ~(full | empty);
    if (mc.caps != 0u) {
        let gx = mc.x0 + i;
        if (gx == 0u || gx + 1u == mc.shape0 || j == 0u || j + 2u == mc.ny1) {
            live = cubes;
        } else {
            live |= cubes & (below(w, 1u) | ~below(w, mc.nz1 - 2u));
        }
    }
    return live;
}

// Corner c = dx + 2 dy + 4 dz of cube b of the word.
fn cube_case(q: vec4<u32>, n: vec4<u32>, b: u32) -> u32 {
    let lo = (q >> vec4<u32>(b)) & vec4<u32>(1u);
    var hi = n & vec4<u32>(1u);
    if (b < 31u) {
        hi = (q >> vec4<u32>(b + 1u)) & vec4<u32>(1u);
    }
    return lo.x | (lo.y << 1u) | (lo.z << 2u) | (lo.w << 3u) | (hi.x << 4u) | (hi.y << 5u) | (hi.z << 6u)
        | (hi.w << 7u);
}

fn boundary_faces(i: u32, j: u32, k: u32) -> u32 {
    let gx = mc.x0 + i;
    return select(0u, 1u, gx == 0u) | select(0u, 2u, gx + 1u == mc.shape0) | select(0u, 4u, j == 0u)
        | select(0u, 8u, j + 2u == mc.ny1) | select(0u, 16u, k == 0u) | select(0u, 32u, k + 2u == mc.nz1);
}

fn square_case(c: u32, f: u32) -> u32 {
    let cs = table(FACE_CORNERS + f);
    var sq = 0u;
    for (var m = 0u; m < 4u; m++) {
        sq |= ((c >> ((cs >> (8u * m)) & 255u)) & 1u) << m;
    }
    return sq;
}

fn cube_triangles(i: u32, j: u32, k: u32, c: u32) -> u32 {
    var n = table(TRI_COUNT + c);
    if (mc.caps != 0u) {
        let faces = boundary_faces(i, j, k);
        for (var f = 0u; f < 6u; f++) {
            if (((faces >> f) & 1u) != 0u) {
                n += table(CAP_COUNT + f * 16u + square_case(c, f));
            }
        }
    }
    return n;
}

@compute @workgroup_size(WG)
fn count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = item(gid);
    if (row >= mc.items) {
        return;
    }
    let i = row / mc.ny1;
    let j = row % mc.ny1;
    let hx = i + 1u < mc.planes;
    let hy = j + 1u < mc.ny1;
    var n0 = 0u;
    var n1 = 0u;
    var nt = 0u;
    var q = quad(i, j, 0u, hx, hy);
    for (var w = 0u; w < mc.words; w++) {
        let n = quad(i, j, w + 1u, hx, hy);
        let s = slot_words(i, j, w, q, n, hx, hy);
        n0 += countOneBits(s.y) + countOneBits(s.z) + countOneBits(s.c);
        n1 += countOneBits(s.x);
        if (hx && hy) {
            var live = live_cubes(i, j, w, q, n);
            while (live != 0u) {
                let b = firstTrailingBit(live);
                live &= live - 1u;
                nt += cube_triangles(i, j, w * 32u + b, cube_case(q, n, b));
            }
        }
        q = n;
    }
    counts[(2u * i) * mc.ny1 + j] = n0;
    counts[(2u * i + 1u) * mc.ny1 + j] = n1;
    counts[mc.n_v + i * mc.ny1 + j] = nt;
}

fn point(i: u32, j: u32, k: u32) -> u32 {
    return (i * mc.ny1 + j) * mc.nz1 + k;
}

fn put(v: u32, q: u32, slot: u32, r: vec3<f32>, a: u32) {
    let p = r / mc.res * mc.cell;
    vertices[v] = vec4<u32>(bitcast<vec3<u32>>(p), ((q * 4u + slot) << 1u) | a);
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
fn emit_vertices(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = item(gid);
    if (row >= mc.items) {
        return;
    }
    let i = row / mc.ny1;
    let j = row % mc.ny1;
    // In key order: the row's in-plane slots (y edge, z edge, corner per point), and apart
    // from them its x edges.
    var v0 = counts[(2u * i) * mc.ny1 + j];
    var v1 = counts[(2u * i + 1u) * mc.ny1 + j];
    let hx = i + 1u < mc.planes;
    let hy = j + 1u < mc.ny1;
    var q = quad(i, j, 0u, hx, hy);
    for (var w = 0u; w < mc.words; w++) {
        let n = quad(i, j, w + 1u, hx, hy);
        let s = slot_words(i, j, w, q, n, hx, hy);
        let a = q.x;
        var pending = s.y | s.z | s.c;
        while (pending != 0u) {
            let b = firstTrailingBit(pending);
            pending &= pending - 1u;
            let k = w * 32u + b;
            let pt = point(i, j, k);
            let ins = (a >> b) & 1u;
            if (((s.y >> b) & 1u) != 0u) {
                put(v0, pt, 1u, edge_point(i, j, k, 1u), ins);
                v0 += 1u;
            }
            if (((s.z >> b) & 1u) != 0u) {
                put(v0, pt, 2u, edge_point(i, j, k, 2u), ins);
                v0 += 1u;
            }
            if (((s.c >> b) & 1u) != 0u) {
                put(v0, pt, 3u, vec3<f32>(f32(mc.x0 + i), f32(j), f32(k)), ins);
                v0 += 1u;
            }
        }
        var xs = s.x;
        while (xs != 0u) {
            let b = firstTrailingBit(xs);
            xs &= xs - 1u;
            let k = w * 32u + b;
            put(v1, point(i, j, k), 0u, edge_point(i, j, k, 0u), (a >> b) & 1u);
            v1 += 1u;
        }
        q = n;
    }
}

// The vertex of cube (i, j, k)'s edge or corner `it`: the slot of the owning point.
fn vertex(i: u32, j: u32, k: u32, it: u32) -> u32 {
    var c = 0u;
    var slot = 3u;
    if (it >= CORNER_ITEM) {
        c = it - CORNER_ITEM;
    } else {
        c = table(EDGE_LOW + it);
        slot = it / 4u;
    }
    return slots[point(i + (c & 1u), j + ((c >> 1u) & 1u), k + ((c >> 2u) & 1u)) * 4u + slot];
}

// Writes triangle t, or in volume mode returns its signed volume (and writes nothing).
fn put_triangle(t: u32, i: u32, j: u32, k: u32, packed: u32) -> f32 {
    let a = vertex(i, j, k, packed & 255u);
    let b = vertex(i, j, k, (packed >> 8u) & 255u);
    let c = vertex(i, j, k, (packed >> 16u) & 255u);
    if (mc.volume != 0u) {
        // a · (b × c) / 6 (mesh::signed_volume), written relative to a: the same value, with
        // an f32 error that scales with the term rather than with |a|³.
        let pa = bitcast<vec3<f32>>(vertices[a].xyz);
        let pb = bitcast<vec3<f32>>(vertices[b].xyz) - pa;
        let pc = bitcast<vec3<f32>>(vertices[c].xyz) - pa;
        return dot(pa, cross(pb, pc)) / 6.0;
    }
    triangles[t] = vec4<u32>(a, b, c, 0u);
    return 0.0;
}

@compute @workgroup_size(WG)
fn emit_triangles(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = item(gid);
    if (row >= mc.items) {
        return;
    }
    // Rows of cubes: planes − 1 by ny1 − 1.
    let i = row / (mc.ny1 - 1u);
    let j = row % (mc.ny1 - 1u);
    var t = counts[mc.n_v + i * mc.ny1 + j] - counts[mc.n_v];
    var volume = 0.0;
    var q = quad(i, j, 0u, true, true);
    for (var w = 0u; w < mc.words; w++) {
        let n = quad(i, j, w + 1u, true, true);
        var live = live_cubes(i, j, w, q, n);
        while (live != 0u) {
            let b = firstTrailingBit(live);
            live &= live - 1u;
            let k = w * 32u + b;
            let c = cube_case(q, n, b);
            let count = table(TRI_COUNT + c);
            for (var e = 0u; e < count; e++) {
                volume += put_triangle(t, i, j, k, table(TRI_EDGES + c * 5u + e));
                t += 1u;
            }
            if (mc.caps != 0u) {
                let faces = boundary_faces(i, j, k);
                for (var f = 0u; f < 6u; f++) {
                    if (((faces >> f) & 1u) != 0u) {
                        let sq = f * 16u + square_case(c, f);
                        for (var e = 0u; e < table(CAP_COUNT + sq); e++) {
                            volume += put_triangle(t, i, j, k, table(CAP_TRIS + sq * 3u + e));
                            t += 1u;
                        }
                    }
                }
            }
        }
        q = n;
    }
    if (mc.volume != 0u) {
        partials[row] = volume;
    }
}
