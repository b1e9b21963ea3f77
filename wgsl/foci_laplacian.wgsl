// wgsl/foci_laplacian.wgsl: the 7-point Laplacian of a periodic field sampled n per cell
// edge, wrapping at the cell boundary (§6), for fields that are not cosine sums. The same
// stencil and order of sums as atoms::foci::periodic_laplacian.
//
// The host prepends WG (lanes per workgroup). Mirrors gpu::foci::SearchParams.

struct SearchParams {
    n: u32,
    pitch: u32,
    capacity: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: SearchParams;
@group(0) @binding(1) var<storage, read> phi: array<f32>;
@group(0) @binding(2) var<storage, read_write> rho: array<f32>;

fn at(i: u32, j: u32, k: u32) -> f32 {
    return phi[(i * params.n + j) * params.pitch + k];
}

@compute @workgroup_size(WG)
fn laplacian(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let n = params.n;
    let id = gid.x + gid.y * groups.x * WG;
    if (id >= n * n * n) {
        return;
    }
    let i = id / (n * n);
    let j = id / n % n;
    let k = id % n;
    let c = at(i, j, k);
    let s = at((i + 1u) % n, j, k) + at((i + n - 1u) % n, j, k) + at(i, (j + 1u) % n, k)
        + at(i, (j + n - 1u) % n, k) + at(i, j, (k + 1u) % n) + at(i, j, (k + n - 1u) % n);
    // Spacing 1/n in cell units: divide by h² = 1/n².
    rho[(i * n + j) * params.pitch + k] = (s - 6.0 * c) * f32(n * n);
}
