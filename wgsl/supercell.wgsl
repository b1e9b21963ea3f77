// wgsl/supercell.wgsl: atoms first..first+count of a supercell, each from its index alone, in
// the order of atoms::crystal::Supercell: grouped by kind, then by cell in C order, then by
// site. Positions are the cell's offset i0 a + i1 b + i2 c plus the site's Cartesian position
// (computed in f64 on the host): every term is bounded by the supercell's extent, so the f32
// error is a few units in the last place of that extent, not of the atom count.
//
// The host prepends WG (lanes per workgroup). Mirrors gpu::supercell::{CellParams, KindRange,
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
@group(0) @binding(1) var<storage, read> kinds: array<KindRange>;
@group(0) @binding(2) var<storage, read> basis: array<BasisSite>;
@group(0) @binding(3) var<storage, read_write> atoms: array<RawAtom>;

// The largest f32 below 1: fractions stay in [0, 1) as on the CPU.
const BELOW_ONE: f32 = 0.99999994;

@compute @workgroup_size(WG)
fn supercell(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = gid.x + gid.y * groups.x * WG;
    if (t >= params.count) {
        return;
    }
    let n = params.first + t;
    // The last kind that starts at or before n (kinds without sites start where the next one
    // does), as Supercell::atom's partition point.
    var kind = 0u;
    for (var k = 1u; k < params.reps.w; k++) {
        if (kinds[k].start <= n) {
            kind = k;
        }
    }
    let r = kinds[kind];
    let local = n - r.start;
    let cell = local / r.sites;
    let site = basis[r.first_site + local % r.sites];
    let reps = params.reps.xyz;
    let idx = vec3<u32>(cell / (reps.y * reps.z), cell / reps.z % reps.y, cell % reps.z);
    let fi = vec3<f32>(idx);
    let pos = fi.x * params.a.xyz + fi.y * params.b.xyz + fi.z * params.c.xyz + site.cart.xyz;
    let frac = min((site.frac.xyz + fi) / vec3<f32>(reps), vec3<f32>(BELOW_ONE));
    atoms[t] = RawAtom(vec4<f32>(pos, bitcast<f32>(kind)), vec4<f32>(frac, 0.0));
}
