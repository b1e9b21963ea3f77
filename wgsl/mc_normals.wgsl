// wgsl/mc_normals.wgsl: vertex normals of a mesh kept on the device (src/gpu/mc/device.rs),
// from the analytic gradient, as src/mesh/mc.rs computes them on the host:
//
// * `normals_gather`: each vertex's point in cell units (the lattice point of its owner, its
//   own coordinate along its edge), four to a lane in the layout of wgsl/points.wgsl;
// * the points kernel (src/gpu/points.rs) evaluates φ and ∇φ there;
// * `normals_finish`: the unit normal sign · (∇φ ⊘ cell) / |…| (the edge's own direction, out of
//   its inside end, where that is zero), or for a cap corner the outward normal of the
//   boundary planes it lies on; written after the vertex's position.
//
// WG is prepended by src/gpu/mc/device.rs.

struct Nrm {
    cap: u32,          // vertices the vertex buffer holds (a multiple of 4)
    ny1: u32,          // lattice points along y
    nz1: u32,          // lattice points along z
    x0: u32,           // global x of the mesh's first plane
    shape: vec3<u32>,  // the domain's shape in samples
    wrap: u32,         // 1: wrap points into the cell (the field repeats with it)
    res: vec3<f32>,    // samples per cell edge
    sign: f32,         // 1: the inside is φ ≤ level; −1: φ ≥ level
    cell: vec3<f32>,   // the cell's lengths
    _pad: f32,
}

@group(0) @binding(0) var<uniform> nrm: Nrm;
// Two vec4 per vertex: (position bits, owner), (normal bits, 0); see wgsl/mc_hw.wgsl.
@group(0) @binding(1) var<storage, read_write> verts: array<vec4<u32>>;
// The mesh's arguments and counts: word 9 holds its vertices.
@group(0) @binding(2) var<storage, read> counts: array<u32>;
// Three vec4 per lane: the x, y and z of its four points.
@group(0) @binding(3) var<storage, read_write> points: array<vec4<f32>>;
// Four vec4 per lane: φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z at its four points.
@group(0) @binding(4) var<storage, read> values: array<vec4<f32>>;

fn made() -> u32 {
    return min(counts[9], nrm.cap);
}

// The owner's lattice point and slot, and whether its sample is inside.
fn owner_of(o: u32) -> vec4<u32> {
    let q = o >> 3u;
    let plane = nrm.ny1 * nrm.nz1;
    return vec4<u32>(nrm.x0 + q / plane, (q / nrm.nz1) % nrm.ny1, q % nrm.nz1, ((o >> 1u) & 3u) | ((o & 1u) << 2u));
}

@compute @workgroup_size(WG)
fn normals_gather(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let lane = gid.x + gid.y * groups.x * WG;
    if (4u * lane >= nrm.cap) {
        return;
    }
    var x = vec4<f32>(0.0);
    var y = vec4<f32>(0.0);
    var z = vec4<f32>(0.0);
    for (var c = 0u; c < 4u; c++) {
        let v = 4u * lane + c;
        if (v >= made()) {
            break;
        }
        let w = verts[2u * v];
        let o = owner_of(w.w);
        let slot = o.w & 3u;
        var r = vec3<f32>(o.xyz) / nrm.res;
        if (slot < 3u) {
            r[slot] = bitcast<f32>(w[slot]) / nrm.cell[slot];
        }
        if (nrm.wrap != 0u) {
            r = r - floor(r);
        }
        x[c] = r.x;
        y[c] = r.y;
        z[c] = r.z;
    }
    points[3u * lane] = x;
    points[3u * lane + 1u] = y;
    points[3u * lane + 2u] = z;
}

@compute @workgroup_size(WG)
fn normals_finish(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let v = gid.x + gid.y * groups.x * WG;
    if (v >= made()) {
        return;
    }
    let o = owner_of(verts[2u * v].w);
    let slot = o.w & 3u;
    var n = vec3<f32>(0.0);
    if (slot == 3u) {
        for (var a = 0u; a < 3u; a++) {
            if (o[a] == 0u) {
                n[a] = -1.0;
            } else if (o[a] == nrm.shape[a]) {
                n[a] = 1.0;
            }
        }
        n = n / max(length(n), 1.0);
    } else {
        let lane = v / 4u;
        let c = v % 4u;
        let g = vec3<f32>(values[4u * lane + 1u][c], values[4u * lane + 2u][c], values[4u * lane + 3u][c]);
        let d = nrm.sign * g / nrm.cell;
        let len = length(d);
        // Finite and positive, by its bits (WGSL may assume floats finite).
        let bits = bitcast<u32>(len);
        if (bits != 0u && bits < 0x7f800000u) {
            n = d / len;
        } else {
            n[slot] = select(-1.0, 1.0, (o.w >> 2u) != 0u);
        }
    }
    verts[2u * v + 1u] = vec4<u32>(bitcast<vec3<u32>>(n), 0u);
}
