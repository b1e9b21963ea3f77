// wgsl/foci_extrema.wgsl: the seeds of foci (§5). A sample that is >= (<=) all 26 periodic
// neighbours and > (<) at least one is a maximum (minimum), the rule of
// atoms::foci::candidates. A sample that is not finite is never one: it is counted apart, so
// the host refuses the grid (atoms::foci::finite) without extracting candidates. Candidates
// are compacted with an atomic counter; the counter keeps
// counting past the buffer's capacity, so the host sees an overflow and searches again with a
// bigger buffer instead of losing candidates.
//
// The host (src/gpu/foci.rs) prepends WG (lanes per workgroup), KIND_MAX and KIND_MIN.
// Mirrors gpu::foci::{SearchParams, RawCandidate}.

struct SearchParams {
    // Samples per cell edge.
    n: u32,
    // f32 values per (i, j) row of the field (its padded z size).
    pitch: u32,
    // Candidates the buffer holds.
    capacity: u32,
    _pad: u32,
}

struct Candidate {
    index: u32,
    // 0: maximum, 1: minimum.
    kind: u32,
    // The sample, then +x, -x, +y, -y, +z, -z neighbours.
    stencil: array<f32, 7>,
}

struct Found {
    count: atomic<u32>,
    // Samples that are ±∞ or NaN.
    non_finite: atomic<u32>,
    items: array<Candidate>,
}

@group(0) @binding(0) var<uniform> params: SearchParams;
@group(0) @binding(1) var<storage, read> field: array<f32>;
@group(0) @binding(2) var<storage, read_write> found: Found;

fn at(i: u32, j: u32, k: u32) -> f32 {
    return field[(i * params.n + j) * params.pitch + k];
}

@compute @workgroup_size(WG)
fn extrema(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let n = params.n;
    let id = gid.x + gid.y * groups.x * WG;
    if (id >= n * n * n) {
        return;
    }
    let i = id / (n * n);
    let j = id / n % n;
    let k = id % n;
    let c = at(i, j, k);
    // A non-finite sample (±∞ or NaN, by its bits: WGSL may assume finite floats) is counted
    // apart, as the mc kernel counts them, so the host can refuse the grid.
    if ((bitcast<u32>(c) & 0x7fffffffu) >= 0x7f800000u) {
        atomicAdd(&found.non_finite, 1u);
        return;
    }
    var ge = true;
    var le = true;
    var gt = false;
    var lt = false;
    // Offsets n - 1, 0, 1 wrap around the cell as on the CPU.
    for (var a = 0u; a < 3u; a++) {
        let ii = (i + n - 1u + a) % n;
        for (var b = 0u; b < 3u; b++) {
            let jj = (j + n - 1u + b) % n;
            for (var e = 0u; e < 3u; e++) {
                if (a == 1u && b == 1u && e == 1u) {
                    continue;
                }
                let v = at(ii, jj, (k + n - 1u + e) % n);
                ge = ge && c >= v;
                le = le && c <= v;
                gt = gt || c > v;
                lt = lt || c < v;
            }
        }
    }
    let is_max = ge && gt;
    if (!is_max && !(le && lt)) {
        return;
    }
    let kind = select(KIND_MIN, KIND_MAX, is_max);
    let slot = atomicAdd(&found.count, 1u);
    if (slot >= params.capacity) {
        return;
    }
    found.items[slot].index = id;
    found.items[slot].kind = kind;
    found.items[slot].stencil = array<f32, 7>(
        c,
        at((i + 1u) % n, j, k),
        at((i + n - 1u) % n, j, k),
        at(i, (j + 1u) % n, k),
        at(i, (j + n - 1u) % n, k),
        at(i, j, (k + 1u) % n),
        at(i, j, (k + n - 1u) % n),
    );
}
