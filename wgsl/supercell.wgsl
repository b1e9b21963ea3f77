// wgsl/supercell.wgsl: atoms first..first+count of a supercell, each from its index alone, in
// the order of atoms::crystal::Supercell: grouped by kind, then by cell in C order, then by
// site. Positions are the cell's offset i0 a + i1 b + i2 c plus the site's Cartesian position
// (computed in f64 on the host): every term is bounded by the supercell's extent, so the f32
// error is a few units in the last place of that extent, not of the atom count.
//
// Two entry points compute the same atoms, bit for bit (the same expressions on the same
// integers), and differ in how they spread them over lanes (gpu::KernelForm):
// * `supercell` (software form, CPU adapters): RUN consecutive atoms per lane, stepped like an
//   odometer from one split index;
// * `supercell_words` (hardware form, GPUs): one vec4 word per lane, so consecutive lanes
//   store consecutive words and each store instruction of a workgroup writes one contiguous
//   span; every lane splits its atom's index itself.
//
// The host prepends WG (lanes per workgroup), RUN (atoms per lane), NKIND and NSITE (room in
// the uniform arrays of kinds and sites). Mirrors gpu::supercell::{CellParams, KindRange,
// BasisSite, RawAtom}.

struct CellParams {
    // Rows of the crystal's cell, Å (w unused).
    a: vec4<f32>,
    b: vec4<f32>,
    c: vec4<f32>,
    // Repetitions along a, b, c; w: the number of kinds.
    reps: vec4<u32>,
    first: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

struct KindRange {
    // Index of the kind's first atom in the supercell.
    start: u32,
    // Sites of the kind in the basis.
    sites: u32,
    // Index of its first site in `basis`.
    first_site: u32,
    _pad: u32,
}

struct BasisSite {
    // Cartesian position in the cell, Å (w unused).
    cart: vec4<f32>,
    // Fractional position in [0, 1) (w unused).
    frac: vec4<f32>,
}

struct RawAtom {
    // Cartesian position, Å; w: the kind, as bits.
    pos: vec4<f32>,
    // Fractional position within the supercell, in [0, 1) (w unused).
    frac: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: CellParams;
// Uniform rather than storage: on CPU adapters each storage access runs lane by lane, and the
// basis is read once per atom. NKIND and NSITE come from the host.
@group(0) @binding(1) var<uniform> kinds: array<KindRange, NKIND>;
@group(0) @binding(2) var<uniform> basis: array<BasisSite, NSITE>;
// RawAtom n at vec4s 2n (pos) and 2n + 1 (frac): two vector stores per atom.
@group(0) @binding(3) var<storage, read_write> atoms: array<vec4<f32>>;

// BELOW_ONE, the largest f32 below 1, is prepended by src/gpu/supercell.rs with RUN, NKIND
// and NSITE: fractions stay in [0, 1) as on the CPU.

// The last kind that starts at or before atom n (kinds without sites start where the next one
// does), as Supercell::atom's partition point.
fn kind_of(n: u32) -> u32 {
    var kind = 0u;
    for (var k = 1u; k < params.reps.w; k++) {
        if (kinds[k].start <= n) {
            kind = k;
        }
    }
    return kind;
}

@compute @workgroup_size(WG)
fn supercell(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    // Each lane writes a run of RUN consecutive atoms: it splits its first index once and
    // then steps site, cell and kind like an odometer. Integer division has no vector form
    // on CPU adapters, and the split costs more than the positions.
    let t0 = (gid.x + gid.y * groups.x * WG) * RUN;
    if (t0 >= params.count) {
        return;
    }
    let end = min(t0 + RUN, params.count);
    let n = params.first + t0;
    let nk = params.reps.w;
    var kind = kind_of(n);
    var r = kinds[kind];
    let local = n - r.start;
    let cell = local / r.sites;
    var site = local % r.sites;
    let reps = params.reps.xyz;
    var idx = vec3<u32>(cell / (reps.y * reps.z), cell / reps.z % reps.y, cell % reps.z);
    for (var t = t0; t < end; t++) {
        let b = basis[r.first_site + site];
        let fi = vec3<f32>(idx);
        let pos = fi.x * params.a.xyz + fi.y * params.b.xyz + fi.z * params.c.xyz + b.cart.xyz;
        let frac = min((b.frac.xyz + fi) / vec3<f32>(reps), vec3<f32>(BELOW_ONE));
        atoms[2u * t] = vec4<f32>(pos, bitcast<f32>(kind));
        atoms[2u * t + 1u] = vec4<f32>(frac, 0.0);
        site++;
        if (site < r.sites) {
            continue;
        }
        site = 0u;
        idx.z++;
        if (idx.z < reps.z) {
            continue;
        }
        idx.z = 0u;
        idx.y++;
        if (idx.y < reps.y) {
            continue;
        }
        idx.y = 0u;
        idx.x++;
        if (idx.x < reps.x) {
            continue;
        }
        // The kind's atoms are done: on to the next kind that has sites.
        idx.x = 0u;
        kind++;
        while (kind + 1u < nk && kinds[kind].sites == 0u) {
            kind++;
        }
        r = kinds[min(kind, nk - 1u)];
    }
}

// The hardware form: lane w writes vec4 w of the batch, the position (even w) or the fraction
// (odd w) of atom w / 2, from that atom's index alone. The expressions are those of
// `supercell`, so the words are the same bits.
@compute @workgroup_size(WG)
fn supercell_words(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = gid.x + gid.y * groups.x * WG;
    let t = w >> 1u;
    if (t >= params.count) {
        return;
    }
    let n = params.first + t;
    let kind = kind_of(n);
    let r = kinds[kind];
    let local = n - r.start;
    let cell = local / r.sites;
    let site = local % r.sites;
    let reps = params.reps.xyz;
    let idx = vec3<u32>(cell / (reps.y * reps.z), cell / reps.z % reps.y, cell % reps.z);
    let b = basis[r.first_site + site];
    let fi = vec3<f32>(idx);
    if ((w & 1u) == 0u) {
        let pos = fi.x * params.a.xyz + fi.y * params.b.xyz + fi.z * params.c.xyz + b.cart.xyz;
        atoms[w] = vec4<f32>(pos, bitcast<f32>(kind));
    } else {
        let frac = min((b.frac.xyz + fi) / vec3<f32>(reps), vec3<f32>(BELOW_ONE));
        atoms[w] = vec4<f32>(frac, 0.0);
    }
}
