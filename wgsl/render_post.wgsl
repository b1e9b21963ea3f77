// wgsl/render_post.wgsl: the post pass over one tile. Averages supersamples (when rendered
// at SS× the size), un-premultiplies for a transparent background, decodes the sRGB values
// the geometry targets hold, and applies the depth cue: screen-space ambient occlusion from the depth buffer alone. Each pixel looks at
// AO_SAMPLES depths within `radius` scene units on screen; neighbours nearer the camera (up
// to a few radii, beyond which they count as unrelated foreground) darken it. Gaps between
// atoms, the rims where spheres meet and deeper layers go dark, so a large lattice reads
// as 3D. Spliced after the constants src/render/shaders.rs generates (SS, DEPTH_TEXTURE,
// ENCODE_OUTPUT).

struct Post {
    viewport: vec4<f32>,
    lens: vec4<f32>,
    depth: vec4<f32>,
    cue: vec4<f32>,
    background: vec4<f32>,
    flags: vec4<u32>,
}

@group(0) @binding(0) var<uniform> post: Post;
@group(0) @binding(1) var color_tex: texture_2d<f32>;
@group(0) @binding(2) var depth_tex: DEPTH_TEXTURE;

const AO_SAMPLES: u32 = 12u;

@vertex
fn vs_full(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((v << 1u) & 2u), f32(v & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

// Distance along the view direction of a stored depth.
fn linear_depth(z: f32) -> f32 {
    let n = post.depth.x;
    let f = post.depth.y;
    if (post.lens.z > 0.5) {
        return n * f / (f - z * (f - n));
    }
    return n + z * (f - n);
}

fn load_depth(p: vec2<i32>) -> f32 {
    return textureLoad(depth_tex, p, 0).r;
}

// The occlusion factor at `centre`, whose depth is `d0` along the view.
fn occlusion(centre: vec2<i32>, d0: f32) -> f32 {
    let radius = post.cue.x;
    // Render pixels per scene unit at this depth.
    var scale = post.viewport.y / (2.0 * post.lens.y);
    if (post.lens.z > 0.5) {
        scale = scale / d0;
    }
    let px = clamp(radius * scale, 1.0, f32(post.flags.y));
    let size = vec2<i32>(textureDimensions(depth_tex));
    // Neighbours are clamped to the whole image (not the tile), so tiles match one large render.
    let lo = -vec2<i32>(post.viewport.zw);
    let hi = vec2<i32>(post.viewport.xy) - vec2<i32>(1) + lo;
    var occ = 0.0;
    for (var k = 0u; k < AO_SAMPLES; k = k + 1u) {
        // A Vogel spiral: evenly spread over the disc.
        let r = sqrt((f32(k) + 0.5) / f32(AO_SAMPLES)) * px;
        let a = f32(k) * 2.399963;
        let q = clamp(centre + vec2<i32>(round(r * vec2<f32>(cos(a), sin(a)))), max(lo, vec2<i32>(0)), min(hi, size - vec2<i32>(1)));
        let zq = load_depth(q);
        if (zq < 1.0) {
            let diff = d0 - linear_depth(zq);
            occ = occ + clamp(diff / radius, 0.0, 1.0) * (1.0 - smoothstep(2.0 * radius, 4.0 * radius, diff));
        }
    }
    return 1.0 - post.cue.y * min(1.0, 2.0 * occ / f32(AO_SAMPLES));
}

// How far towards the background depth fog takes a pixel at depth `d0`: 0 at the scene's
// nearest point, `cue.z` at its farthest.
fn fog(d0: f32) -> f32 {
    let t = clamp((d0 - post.depth.z) / max(post.depth.w - post.depth.z, 1e-6), 0.0, 1.0);
    return post.cue.z * t;
}

fn srgb_decode(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3<f32>(2.4)), c / 12.92, c <= vec3<f32>(0.04045));
}

// The value written to the output: linear for sRGB and float targets (the hardware, or the
// application, encodes it), sRGB-encoded for linear 8- to 16-bit unorm targets, which hold
// what a display shows. ENCODE_OUTPUT is generated per target format by
// src/render/shaders.rs.
fn output_color(c: vec4<f32>) -> vec4<f32> {
    if (ENCODE_OUTPUT) {
        let x = clamp(c.rgb, vec3<f32>(0.0), vec3<f32>(1.0));
        let e = select(1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - 0.055, x * 12.92, x <= vec3<f32>(0.0031308));
        return vec4<f32>(e, c.a);
    }
    return c;
}

@fragment
fn fs_post(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(pos.xy);
    var c = vec4<f32>(0.0);
    for (var j = 0; j < i32(SS); j = j + 1) {
        for (var i = 0; i < i32(SS); i = i + 1) {
            c = c + textureLoad(color_tex, p * i32(SS) + vec2<i32>(i, j), 0);
        }
    }
    c = c / f32(SS * SS);
    if (post.background.w < 0.5 && c.a > 0.0) {
        c = vec4<f32>(c.rgb / c.a, c.a);
    }
    c = vec4<f32>(srgb_decode(c.rgb), c.a);
    let centre = p * i32(SS) + vec2<i32>(i32(SS) / 2);
    let z0 = load_depth(centre);
    if (post.flags.x != 0u && z0 < 1.0) {
        let d0 = linear_depth(z0);
        let f = fog(d0);
        let lit = c.rgb * occlusion(centre, d0);
        if (post.background.w > 0.5) {
            c = vec4<f32>(mix(lit, post.background.rgb, f), c.a);
        } else {
            c = vec4<f32>(lit, c.a * (1.0 - f));
        }
    }
    return output_color(c);
}
