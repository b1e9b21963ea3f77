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
