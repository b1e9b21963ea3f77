// wgsl/mc_hw.wgsl: the hardware-GPU form of marching cubes, appended to wgsl/mc.wgsl (whose
// struct Mc, bindings 0–2 and 7–9, `classify` and helpers it uses unchanged, so positions
// come out of the same arithmetic, bit for bit). src/gpu/mc/hardware.rs runs it:
//
// * `classify` (wgsl/mc.wgsl): one inside bit per lattice point;
// * `hw_count`: one invocation per lattice point: its vertex slots and, where it starts a
//   cube, the cube's case and triangle count, written in four sections of `hcounts` (below);
// * an exclusive scan of `hcounts` (wgsl/scan.wgsl) gives every point its vertex offsets,
//   every cube its triangle offset and every active point its place in the compacted list;
// * `hw_compact` writes the active points (a vertex or a triangle) in point order;
// * `hw_args` turns the totals into the indirect dispatch of `hw_emit` (and, for a mesh kept
//   on the device, its draw arguments and overflow flag);
// * `hw_emit`: one invocation per active point writes its vertices and its cube's triangles.
//
// Sections of `hcounts` (P = ny1 · nz1 points a plane, N = planes · P), each in the order the
// CPU reference numbers them: [0, 2N) vertex counts by (plane, group, j, k) with group 0 the
// in-plane slots (y, z edge, corner) and group 1 the x edge; [2N, 3N) triangle counts by cube
// origin; [3N, 4N) active flags; [4N] a zero, so that the scanned value there is the total.

struct Hw {
    mode: u32,        // 0: vertices and triangles read back; 1: volume; 2: a mesh kept on the device
    vertex_cap: u32,  // mode 2: vertices the vertex buffer holds
    tri_cap: u32,     // mode 2: triangles the index buffer holds
    max_dim: u32,     // workgroups per dimension the device allows
    plane: u32,       // P
    points: u32,      // N
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(10) var<uniform> hw: Hw;
@group(0) @binding(11) var<storage, read_write> hcounts: array<u32>;
// Per point: its vertex slots (bits 0–3: x, y, z edge, corner) and its cube's case (bits 4–11).
@group(0) @binding(12) var<storage, read_write> info: array<u32>;
// The active points, compacted.
@group(0) @binding(13) var<storage, read_write> live_points: array<u32>;
// The indirect dispatch of `hw_emit` (x, y, z workgroups), then in mode 2 the draw arguments
// (wgpu::util::DrawIndexedIndirectArgs) and the counts: see src/gpu/mc/device.rs.
@group(0) @binding(14) var<storage, read_write> args: array<u32>;
// Mode 0: one vec4 per vertex, (position bits, owner) as wgsl/mc.wgsl writes it. Mode 2: two
// per vertex, (position bits, owner) and (normal bits, 0), normals written by a later pass.
@group(0) @binding(15) var<storage, read_write> hverts: array<vec4<u32>>;
// Mode 0: four u32 per triangle (three vertices, 0); mode 2: three (an index buffer).
@group(0) @binding(16) var<storage, read_write> htris: array<u32>;
// Mode 1: the signed volume of each active point's cube, by its place in `live_points`.
@group(0) @binding(17) var<storage, read_write> hparts: array<f32>;

fn hw_item(gid: vec3<u32>, groups_x: u32) -> u32 {
    return gid.x + gid.y * groups_x * WG;
}

fn inside_at(i: u32, j: u32, k: u32) -> u32 {
    return (inside_bits[(i * mc.ny1 + j) * mc.words + k / 32u] >> (k % 32u)) & 1u;
}

@compute @workgroup_size(WG)
fn hw_count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let q = hw_item(gid, mc.wg_x);
    if (q == 0u) {
        hcounts[4u * hw.points] = 0u;
    }
    if (q >= hw.points) {
        return;
    }
    let i = q / hw.plane;
    let jk = q % hw.plane;
    let j = jk / mc.nz1;
    let k = jk % mc.nz1;
    let hx = i + 1u < mc.planes;
    let hy = j + 1u < mc.ny1;
    let hz = k + 1u < mc.nz1;
    let a = inside_at(i, j, k);
    var mask = 0u;
    if (hx && (a ^ inside_at(i + 1u, j, k)) != 0u) {
        mask |= 1u;
    }
    if (hy && (a ^ inside_at(i, j + 1u, k)) != 0u) {
        mask |= 2u;
    }
    if (hz && (a ^ inside_at(i, j, k + 1u)) != 0u) {
        mask |= 4u;
    }
    if (mc.caps != 0u && a != 0u) {
        let gx = mc.x0 + i;
        if (gx == 0u || gx == mc.shape0 || j == 0u || j + 1u == mc.ny1 || k == 0u || k + 1u == mc.nz1) {
            mask |= 8u;
        }
    }
    var c = 0u;
    var nt = 0u;
    if (hx && hy && hz) {
        // Corner c = dx + 2 dy + 4 dz, as cube_case numbers them.
        for (var n = 0u; n < 8u; n++) {
            c |= inside_at(i + (n & 1u), j + ((n >> 1u) & 1u), k + ((n >> 2u) & 1u)) << n;
        }
        nt = cube_triangles(i, j, k, c);
    }
    info[q] = mask | (c << 4u);
    hcounts[2u * i * hw.plane + jk] = countOneBits(mask & 14u);
    hcounts[(2u * i + 1u) * hw.plane + jk] = mask & 1u;
    hcounts[2u * hw.points + q] = nt;
    hcounts[3u * hw.points + q] = select(0u, 1u, mask != 0u || nt != 0u);
}

@compute @workgroup_size(WG)
fn hw_compact(@builtin(global_invocation_id) gid: vec3<u32>) {
    let q = hw_item(gid, mc.wg_x);
    if (q >= hw.points) {
        return;
    }
    let a0 = 3u * hw.points;
    let at = hcounts[a0 + q];
    if (hcounts[a0 + q + 1u] != at) {
        live_points[at - hcounts[a0]] = q;
    }
}

@compute @workgroup_size(1)
fn hw_args() {
    let n = hw.points;
    let vertices = hcounts[2u * n];
    let triangles = hcounts[3u * n] - vertices;
    let live = hcounts[4u * n] - hcounts[3u * n];
    let groups = max((live + WG - 1u) / WG, 1u);
    let x = min(groups, hw.max_dim);
    args[0] = x;
    args[1] = (groups + x - 1u) / x;
    args[2] = 1u;
    if (hw.mode == 2u) {
        let fits = vertices <= hw.vertex_cap && triangles <= hw.tri_cap;
        // Draw nothing rather than a part of the mesh when it does not fit.
        args[4] = select(0u, 3u * triangles, fits);
        args[5] = 1u;
        args[6] = 0u;
        args[7] = 0u;
        args[8] = 0u;
        args[9] = vertices;
        args[10] = triangles;
        args[11] = select(1u, 0u, fits);
        args[12] = atomicLoad(&non_finite);
    }
}

// The vertex of lattice point (i, j, k)'s slot: in-plane slots follow the point's in-plane
// offset in slot order (y, z, corner), the x edge has its own.
fn hw_vertex_of(i: u32, j: u32, k: u32, slot: u32) -> u32 {
    let jk = j * mc.nz1 + k;
    if (slot == 0u) {
        return hcounts[(2u * i + 1u) * hw.plane + jk];
    }
    let m = info[i * hw.plane + jk];
    var v = hcounts[2u * i * hw.plane + jk];
    if (slot >= 2u) {
        v += (m >> 1u) & 1u;
    }
    if (slot == 3u) {
        v += (m >> 2u) & 1u;
    }
    return v;
}

// Cube (i, j, k)'s edge or corner `it`: the owning point and its slot.
fn hw_owner(i: u32, j: u32, k: u32, it: u32) -> vec4<u32> {
    var c = 0u;
    var slot = 3u;
    if (it >= CORNER_ITEM) {
        c = it - CORNER_ITEM;
    } else {
        c = table(EDGE_LOW + it);
        slot = it / 4u;
    }
    return vec4<u32>(i + (c & 1u), j + ((c >> 1u) & 1u), k + ((c >> 2u) & 1u), slot);
}

// A vertex's position, as `put` in wgsl/mc.wgsl computes it.
fn hw_position(i: u32, j: u32, k: u32, slot: u32) -> vec3<f32> {
    var r = vec3<f32>(f32(mc.x0 + i), f32(j), f32(k));
    if (slot < 3u) {
        r = edge_point(i, j, k, slot);
    }
    return r / mc.res * mc.cell;
}

fn hw_put(v: u32, q: u32, slot: u32, i: u32, j: u32, k: u32, a: u32) {
    let p = hw_position(i, j, k, slot);
    let w = vec4<u32>(bitcast<vec3<u32>>(p), ((q * 4u + slot) << 1u) | a);
    if (hw.mode == 2u) {
        if (v < hw.vertex_cap) {
            hverts[2u * v] = w;
            hverts[2u * v + 1u] = vec4<u32>(0u);
        }
    } else {
        hverts[v] = w;
    }
}

// Writes triangle t, or in volume mode returns its signed volume (mesh::signed_volume, written
// relative to its first vertex as wgsl/mc.wgsl does).
fn hw_triangle(t: u32, i: u32, j: u32, k: u32, packed: u32) -> f32 {
    let oa = hw_owner(i, j, k, packed & 255u);
    let ob = hw_owner(i, j, k, (packed >> 8u) & 255u);
    let oc = hw_owner(i, j, k, (packed >> 16u) & 255u);
    if (hw.mode == 1u) {
        let pa = hw_position(oa.x, oa.y, oa.z, oa.w);
        let pb = hw_position(ob.x, ob.y, ob.z, ob.w) - pa;
        let pc = hw_position(oc.x, oc.y, oc.z, oc.w) - pa;
        return dot(pa, cross(pb, pc)) / 6.0;
    }
    let a = hw_vertex_of(oa.x, oa.y, oa.z, oa.w);
    let b = hw_vertex_of(ob.x, ob.y, ob.z, ob.w);
    let c = hw_vertex_of(oc.x, oc.y, oc.z, oc.w);
    if (hw.mode == 2u) {
        if (t < hw.tri_cap) {
            htris[3u * t] = a;
            htris[3u * t + 1u] = b;
            htris[3u * t + 2u] = c;
        }
    } else {
        htris[4u * t] = a;
        htris[4u * t + 1u] = b;
        htris[4u * t + 2u] = c;
        htris[4u * t + 3u] = 0u;
    }
    return 0.0;
}

@compute @workgroup_size(WG)
fn hw_emit(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let n = hw_item(gid, groups.x);
    let a0 = 3u * hw.points;
    if (n >= hcounts[4u * hw.points] - hcounts[a0]) {
        return;
    }
    let q = live_points[n];
    let i = q / hw.plane;
    let jk = q % hw.plane;
    let j = jk / mc.nz1;
    let k = jk % mc.nz1;
    let m = info[q];
    let ins = inside_at(i, j, k);
    if (hw.mode != 1u) {
        var v0 = hcounts[2u * i * hw.plane + jk];
        if ((m & 2u) != 0u) {
            hw_put(v0, q, 1u, i, j, k, ins);
            v0 += 1u;
        }
        if ((m & 4u) != 0u) {
            hw_put(v0, q, 2u, i, j, k, ins);
            v0 += 1u;
        }
        if ((m & 8u) != 0u) {
            hw_put(v0, q, 3u, i, j, k, ins);
        }
        if ((m & 1u) != 0u) {
            hw_put(hcounts[(2u * i + 1u) * hw.plane + jk], q, 0u, i, j, k, ins);
        }
    }
    let c = (m >> 4u) & 255u;
    var t = hcounts[2u * hw.points + q] - hcounts[2u * hw.points];
    var volume = 0.0;
    if (i + 1u < mc.planes && j + 1u < mc.ny1 && k + 1u < mc.nz1) {
        let count = table(TRI_COUNT + c);
        for (var e = 0u; e < count; e++) {
            volume += hw_triangle(t, i, j, k, table(TRI_EDGES + c * 5u + e));
            t += 1u;
        }
        if (mc.caps != 0u) {
            let faces = boundary_faces(i, j, k);
            for (var f = 0u; f < 6u; f++) {
                if (((faces >> f) & 1u) != 0u) {
                    let sq = f * 16u + square_case(c, f);
                    for (var e = 0u; e < table(CAP_COUNT + sq); e++) {
                        volume += hw_triangle(t, i, j, k, table(CAP_TRIS + sq * 3u + e));
                        t += 1u;
                    }
                }
            }
        }
    }
    if (hw.mode == 1u) {
        hparts[n] = volume;
    }
}
