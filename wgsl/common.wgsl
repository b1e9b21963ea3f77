// wgsl/common.wgsl: helpers shared by the kernels. Spliced after the generated constants.

// a / b with IEEE 754 results where b is ±0 (±∞, or NaN for 0 / 0 and NaN / 0), as the CPU
// path's f64 gives: WGSL promises nothing there, and some devices give 0. The host then
// counts every non-finite sample (`Error::NonFinite`), on either backend. The special values
// are built from bits and a runtime value: a constant ∞ or NaN is a shader-creation error.
var<private> pole_seed: u32 = 0u;
fn div_ieee(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    let ua = bitcast<vec4<u32>>(a);
    let sign = (ua ^ bitcast<vec4<u32>>(b)) & vec4<u32>(0x80000000u);
    let inf = bitcast<vec4<f32>>(vec4<u32>(0x7f800000u | pole_seed) | sign);
    let nan = bitcast<vec4<f32>>(vec4<u32>(0x7fc00000u | pole_seed));
    let a_zero_or_nan = (ua & vec4<u32>(0x7fffffffu)) == vec4<u32>(0u)
        | (ua & vec4<u32>(0x7fffffffu)) > vec4<u32>(0x7f800000u);
    let special = select(inf, nan, a_zero_or_nan);
    return select(a / b, special, b == vec4<f32>(0.0));
}

// a + b and a · b with the IEEE 754 results wherever an operand is ±∞ or NaN, decided on the
// bits: WGSL lets a compiler assume no operand is ever ∞ or NaN, and LLVM (lavapipe) then folds
// t − t to 0 where t = A / x is ∞, while the CPU's f64 gives NaN and refuses the field.
fn special4(a: vec4<f32>) -> vec4<bool> {
    return (bitcast<vec4<u32>>(a) & vec4<u32>(0x7f800000u)) == vec4<u32>(0x7f800000u);
}
fn add_ieee(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    let sa = special4(a);
    let sb = special4(b);
    let opposite = sa & sb & (((bitcast<vec4<u32>>(a) ^ bitcast<vec4<u32>>(b)) & vec4<u32>(0x80000000u)) != vec4<u32>(0u));
    let nan = bitcast<vec4<f32>>(vec4<u32>(0x7fc00000u | pole_seed));
    // One infinite operand gives itself; NaN in, or ∞ − ∞, gives NaN.
    let special = select(select(b, a, sa), nan, is_nan4(a) | is_nan4(b) | opposite);
    return select(a + b, special, sa | sb);
}
fn mul_ieee(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    let ua = bitcast<vec4<u32>>(a);
    let ub = bitcast<vec4<u32>>(b);
    let sa = special4(a);
    let sb = special4(b);
    let zero_a = (ua & vec4<u32>(0x7fffffffu)) == vec4<u32>(0u);
    let zero_b = (ub & vec4<u32>(0x7fffffffu)) == vec4<u32>(0u);
    let sign = (ua ^ ub) & vec4<u32>(0x80000000u);
    let inf = bitcast<vec4<f32>>(vec4<u32>(0x7f800000u | pole_seed) | sign);
    let nan = bitcast<vec4<f32>>(vec4<u32>(0x7fc00000u | pole_seed));
    // ∞ · x is ±∞, but NaN for x = 0 or NaN.
    let special = select(inf, nan, is_nan4(a) | is_nan4(b) | (sa & zero_b) | (sb & zero_a));
    return select(a * b, special, sa | sb);
}

// min and max that return NaN where either argument is NaN, as the CPU path does
// (model::expr::min_nan): WGSL's min and max are undefined there, and WGSL may assume
// comparisons see no NaN, so the test is on the bits.
fn is_nan4(a: vec4<f32>) -> vec4<bool> {
    return (bitcast<vec4<u32>>(a) & vec4<u32>(0x7fffffffu)) > vec4<u32>(0x7f800000u);
}
fn min_nan(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return select(select(min(a, b), b, is_nan4(b)), a, is_nan4(a));
}
fn max_nan(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return select(select(max(a, b), b, is_nan4(b)), a, is_nan4(a));
}
