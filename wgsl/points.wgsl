// wgsl/points.wgsl: a field, or a field and its gradient, at arbitrary points, four per lane.
//
// src/gpu/points.rs prepends the constants WG (lanes per workgroup), NSLOT (surfaces the
// expression uses, at least 1), NPARAM and NPARAM4 (numbers, and vec4s of them), then
// wgsl/common.wgsl, and splices in at PHI the generated `fn load_params` with `fn phi` (values,
// from src/gpu/codegen.rs) or `fn phi_d` (values and gradients, forward mode), and at BODY the
// lane's surface sums and its store. Mirrors gpu::points::Batch.
//
// Surfaces are summed term by term, s = -C + Σ A cos(2π (f·r + q)), with f = h/λ in turns per
// cell and q the phase in turns (reduced on the host): the argument is reduced to a quarter
// turn before any multiplication by 2π, and cos and sin are polynomials there, so the result
// does not depend on the device's own cos (WGSL only promises 2^-11 for it).

struct Batch {
    // Points in this batch; lanes past count / 4 return.
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// A value and its gradient, four points at a time.
struct Dual {
    v: vec4<f32>,
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
}

@group(0) @binding(0) var<uniform> batch: Batch;
// The model's numbers: surface levels, then the expression's constants in tree order.
@group(0) @binding(1) var<uniform> params: array<vec4<f32>, NPARAM4>;
// Slot n's terms: x = the first, y = how many.
@group(0) @binding(2) var<uniform> ranges: array<vec4<u32>, NSLOT>;
// Two vec4s per term: (fx, fy, fz, q), (A, 0, 0, 0).
@group(0) @binding(3) var<storage, read> terms: array<vec4<f32>>;
// Three vec4s per lane: the x, y and z of its four points.
@group(0) @binding(4) var<storage, read> points: array<vec4<f32>>;
// Per lane one vec4 (φ), or four (φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z) with the gradient.
@group(0) @binding(5) var<storage, read_write> values: array<vec4<f32>>;

const TAU: f32 = 6.2831853071795864;

// cos(2π t) and sin(2π t): t less its nearest quarter turn k/4 leaves |r| <= 1/8, where
// Taylor polynomials of degree 8 and 9 are within 3e-8 of cos and sin; the quadrant k mod 4
// then swaps and negates them.
struct CosSin {
    c: vec4<f32>,
    s: vec4<f32>,
}

fn cos_sin_turns(t: vec4<f32>) -> CosSin {
    let q = round(4.0 * t);
    let a = TAU * (t - 0.25 * q);
    let a2 = a * a;
    let c = 1.0 + a2 * (-0.5 + a2 * (0.041666668 + a2 * (-0.0013888889 + a2 * 0.000024801587)));
    let s = a * (1.0 + a2 * (-0.16666667 + a2 * (0.0083333333 + a2 * (-0.00019841270 + a2 * 0.0000027557319))));
    let k = q - 4.0 * floor(0.25 * q);
    let k1 = k == vec4<f32>(1.0);
    let k2 = k == vec4<f32>(2.0);
    let k3 = k == vec4<f32>(3.0);
    return CosSin(
        select(select(select(c, -s, k1), -c, k2), s, k3),
        select(select(select(s, c, k1), -s, k2), -c, k3),
    );
}

// -level + Σ A cos(2π (f·r + q)) over terms first..first+count.
fn surface(first: u32, count: u32, level: f32, x: vec4<f32>, y: vec4<f32>, z: vec4<f32>) -> vec4<f32> {
    var acc = vec4<f32>(-level);
    for (var t = first; t < first + count; t++) {
        let f = terms[2u * t];
        let a = terms[2u * t + 1u].x;
        acc += a * cos_sin_turns(f.x * x + f.y * y + f.z * z + f.w).c;
    }
    return acc;
}

// The same sum and its gradient, -2π A sin(2π (f·r + q)) f per term.
fn surface_d(first: u32, count: u32, level: f32, x: vec4<f32>, y: vec4<f32>, z: vec4<f32>) -> Dual {
    var d = Dual(vec4<f32>(-level), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    for (var t = first; t < first + count; t++) {
        let f = terms[2u * t];
        let a = terms[2u * t + 1u].x;
        let cs = cos_sin_turns(f.x * x + f.y * y + f.z * z + f.w);
        d.v += a * cs.c;
        let w = (-TAU * a) * cs.s;
        d.x += w * f.x;
        d.y += w * f.y;
        d.z += w * f.z;
    }
    return d;
}

// Forward-mode rules, each that of model::Expr::eval_grad for its operation.
fn d_const(v: vec4<f32>) -> Dual {
    return Dual(v, vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
}
// Value v, gradient k ∇a.
fn d_chain(v: vec4<f32>, a: Dual, k: vec4<f32>) -> Dual {
    return Dual(v, k * a.x, k * a.y, k * a.z);
}
// Per lane: a where c, else b.
fn d_pick(c: vec4<bool>, a: Dual, b: Dual) -> Dual {
    return Dual(select(b.v, a.v, c), select(b.x, a.x, c), select(b.y, a.y, c), select(b.z, a.z, c));
}
fn d_neg(a: Dual) -> Dual {
    return Dual(-a.v, -a.x, -a.y, -a.z);
}
fn d_sign(v: vec4<f32>) -> vec4<f32> {
    return select(vec4<f32>(1.0), vec4<f32>(-1.0), v < vec4<f32>(0.0));
}
fn d_abs(a: Dual) -> Dual {
    return d_chain(abs(a.v), a, d_sign(a.v));
}
fn d_add(a: Dual, b: Dual) -> Dual {
    return Dual(a.v + b.v, a.x + b.x, a.y + b.y, a.z + b.z);
}
fn d_sub(a: Dual, b: Dual) -> Dual {
    return Dual(a.v - b.v, a.x - b.x, a.y - b.y, a.z - b.z);
}
fn d_mul(a: Dual, b: Dual) -> Dual {
    return Dual(a.v * b.v, a.x * b.v + a.v * b.x, a.y * b.v + a.v * b.y, a.z * b.v + a.v * b.z);
}
fn d_div(a: Dual, b: Dual) -> Dual {
    let ka = div_ieee(vec4<f32>(1.0), b.v);
    let kb = div_ieee(-a.v, b.v * b.v);
    return Dual(div_ieee(a.v, b.v), a.x * ka + b.x * kb, a.y * ka + b.y * kb, a.z * ka + b.z * kb);
}
fn d_union_min(a: Dual, b: Dual) -> Dual {
    var r = d_pick(a.v <= b.v, a, b);
    r.v = min_nan(a.v, b.v);
    return r;
}
fn d_union_max(a: Dual, b: Dual) -> Dual {
    var r = d_pick(a.v >= b.v, a, b);
    r.v = max_nan(a.v, b.v);
    return r;
}
fn d_difference_min(a: Dual, b: Dual) -> Dual {
    var r = d_pick(a.v >= -b.v, a, d_neg(b));
    r.v = max_nan(a.v, -b.v);
    return r;
}
fn d_difference_max(a: Dual, b: Dual) -> Dual {
    var r = d_pick(a.v <= -b.v, a, d_neg(b));
    r.v = min_nan(a.v, -b.v);
    return r;
}
fn d_sheet(a: Dual, b: Dual) -> Dual {
    let k = d_sign(a.v);
    return Dual(abs(a.v) - b.v, k * a.x - b.x, k * a.y - b.y, k * a.z - b.z);
}
// min and max of several: the argument whose value wins, value included, as eval_grad.
fn d_min_of(best: Dual, c: Dual) -> Dual {
    return d_pick(c.v < best.v, c, best);
}
fn d_max_of(best: Dual, c: Dual) -> Dual {
    return d_pick(c.v > best.v, c, best);
}
// (a - b)², gradient 2 (a - b) ∇a: one level of an intersection.
fn d_square_less(a: Dual, b: vec4<f32>) -> Dual {
    let d = a.v - b;
    return d_chain(d * d, a, 2.0 * d);
}
fn d_modulate(a: Dual, b: Dual, m: vec4<f32>) -> Dual {
    let k = 1.0 / m;
    return Dual(a.v + b.v / m, a.x + b.x * k, a.y + b.y * k, a.z + b.z * k);
}

//@PHI

@compute @workgroup_size(WG)
fn points_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let lane = gid.x + gid.y * groups.x * WG;
    if (4u * lane >= batch.count) {
        return;
    }
    let x = points[3u * lane];
    let y = points[3u * lane + 1u];
    let z = points[3u * lane + 2u];
    let p = load_params();
    //@BODY
}
