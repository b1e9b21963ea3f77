// wgsl/render_common.wgsl: what the geometry passes share (atoms, bonds, occlusion boxes,
// meshes). Spliced after the constants src/render/shaders.rs generates (SAMPLES).
// The structs mirror src/render/uniforms.rs; a test there checks the layout.

struct Frame {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    viewport: vec4<f32>,
    lens: vec4<f32>,
    depth: vec4<f32>,
    light: vec4<f32>,
    material: vec4<f32>,
    cell: array<vec4<f32>, 3>,
    origin: vec4<f32>,
    reps: vec4<u32>,
    counts: vec4<u32>,
    // The lattice's cells cut away, [cut_lo, cut_hi).
    cut_lo: vec4<i32>,
    cut_hi: vec4<i32>,
}

struct Block {
    lo: vec4<u32>,
    dims: vec4<u32>,
    box_lo: vec4<f32>,
    box_hi: vec4<f32>,
}

struct Site {
    pos: vec3<f32>,
    radius: f32,
    color: vec4<f32>,
}

struct BondItem {
    a: vec3<f32>,
    radius: f32,
    b: vec3<f32>,
    pad: f32,
    color_a: vec4<f32>,
    color_b: vec4<f32>,
    shift: vec4<i32>,
}

struct MeshParams {
    origin: vec4<f32>,
    cell: array<vec4<f32>, 3>,
    repeat: vec4<u32>,
    clip: array<vec4<f32>, 3>,
    clip_origin: vec4<f32>,
    plus: vec4<f32>,
    minus: vec4<f32>,
    flags: vec4<u32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> block: Block;
@group(0) @binding(2) var<storage, read> sites: array<Site>;
@group(0) @binding(3) var<storage, read> bonds: array<BondItem>;
@group(0) @binding(4) var<uniform> mesh: MeshParams;

// The standard sample positions (Vulkan, D3D) within a pixel, for 1 and 4 samples: the
// impostors test their ray at each and write the coverage as the sample mask, so sphere
// and cylinder outlines are antialiased like triangle edges.
fn sample_offset(s: u32) -> vec2<f32> {
    if (SAMPLES == 1u) {
        return vec2<f32>(0.5, 0.5);
    }
    switch s {
        case 0u: { return vec2<f32>(0.375, 0.125); }
        case 1u: { return vec2<f32>(0.875, 0.375); }
        case 2u: { return vec2<f32>(0.125, 0.625); }
        default: { return vec2<f32>(0.625, 0.875); }
    }
}

fn is_perspective() -> bool {
    return frame.lens.z > 0.5;
}

struct Ray {
    o: vec3<f32>,
    d: vec3<f32>,
}

// The view-space ray through a point of the tile's framebuffer (pixels, y down), exactly as
// Camera::view_ray on the host.
fn view_ray(fb: vec2<f32>) -> Ray {
    let full = fb + frame.viewport.zw;
    let ndc = vec2<f32>(2.0 * full.x / frame.viewport.x - 1.0, 1.0 - 2.0 * full.y / frame.viewport.y);
    let h = ndc * frame.lens.xy;
    if (is_perspective()) {
        return Ray(vec3<f32>(0.0), normalize(vec3<f32>(h, -1.0)));
    }
    return Ray(vec3<f32>(h, 0.0), vec3<f32>(0.0, 0.0, -1.0));
}

// Depth in [0, 1] of a view-space point, as the projection matrix gives it.
fn depth_of(p: vec3<f32>) -> f32 {
    let d = -p.z;
    let n = frame.depth.x;
    let f = frame.depth.y;
    if (is_perspective()) {
        return f * (d - n) / (d * (f - n));
    }
    return (d - n) / (f - n);
}

// Blinn–Phong with a white light fixed to the camera; `base` and the result are linear RGB.
fn shade(base: vec3<f32>, n: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    let l = frame.light.xyz;
    let diffuse = max(dot(n, l), 0.0);
    let h = normalize(l + to_eye);
    var specular = 0.0;
    if (diffuse > 0.0) {
        specular = pow(max(dot(n, h), 0.0), frame.material.w);
    }
    return base * (frame.material.x + frame.material.y * diffuse) + vec3<f32>(frame.material.z * specular);
}

// The sRGB transfer function, encoding: the geometry targets hold encoded values.
fn srgb_encode(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    return select(1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - 0.055, x * 12.92, x <= vec3<f32>(0.0031308));
}

// Cell `c` (0-based, in the block's order) of the current block: C order over the block,
// each flagged axis counted from its high end so that nearer cells come first.
fn block_cell(c: u32) -> vec3<u32> {
    let d = block.dims.xyz;
    var idx = vec3<u32>(c / (d.y * d.z), (c / d.z) % d.y, c % d.z);
    let flip = block.lo.w;
    if ((flip & 1u) != 0u) {
        idx.x = d.x - 1u - idx.x;
    }
    if ((flip & 2u) != 0u) {
        idx.y = d.y - 1u - idx.y;
    }
    if ((flip & 4u) != 0u) {
        idx.z = d.z - 1u - idx.z;
    }
    return block.lo.xyz + idx;
}

// Whether cell `q` of the lattice is cut away.
fn is_cut(q: vec3<i32>) -> bool {
    return all(q >= frame.cut_lo.xyz) && all(q < frame.cut_hi.xyz);
}

// The world position (relative to the scene centre) of fractional cell coordinates `f`.
fn lattice_point(f: vec3<f32>) -> vec3<f32> {
    return frame.origin.xyz + f.x * frame.cell[0].xyz + f.y * frame.cell[1].xyz + f.z * frame.cell[2].xyz;
}

// A vertex that draws nothing (all three of a triangle's corners at one point).
fn nowhere() -> vec4<f32> {
    return vec4<f32>(2.0, 2.0, 2.0, 1.0);
}

// Corner `v` (0..36) of a unit cube as 12 triangles wound counter-clockwise seen from
// outside (in a right-handed frame).
fn cube_corner(v: u32) -> vec3<f32> {
    var corners = array<u32, 36>(0u, 4u, 2u, 2u, 4u, 6u, 1u, 3u, 5u, 3u, 7u, 5u, 0u, 1u, 4u, 1u, 5u, 4u,
                                 2u, 6u, 3u, 3u, 6u, 7u, 0u, 2u, 1u, 1u, 2u, 3u, 4u, 5u, 6u, 5u, 7u, 6u);
    let c = corners[v];
    return vec3<f32>(f32(c & 1u), f32((c >> 1u) & 1u), f32((c >> 2u) & 1u));
}

// What an impostor fragment writes: colour, its own depth, and with MSAA which samples it
// covers (src/render/shaders.rs splices the mask in only then: single-sample variants run
// where the backend cannot write sample masks).
struct ImpostorOut {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
    //@MASK @builtin(sample_mask) mask: u32,
}

// Distance along the ray (unit direction) to the sphere's near side, or -1.
fn hit_sphere(ray: Ray, c: vec3<f32>, r: f32) -> f32 {
    let oc = ray.o - c;
    let b = dot(oc, ray.d);
    let k = dot(oc, oc) - r * r;
    let disc = b * b - k;
    if (disc < 0.0) {
        return -1.0;
    }
    return -b - sqrt(disc);
}

struct CylinderHit {
    t: f32,
    n: vec3<f32>,
    s: f32,
}

// The nearest hit of `ray` on the cylinder from a to b of radius r with flat caps; t < 0 for
// none. `s` is the fraction along the axis.
fn hit_cylinder(ray: Ray, a: vec3<f32>, b: vec3<f32>, r: f32) -> CylinderHit {
    var best = CylinderHit(-1.0, vec3<f32>(0.0), 0.0);
    let axis = b - a;
    let len = length(axis);
    let e = axis / len;
    let oc = ray.o - a;
    let de = dot(ray.d, e);
    let oe = dot(oc, e);
    let dp = ray.d - de * e;
    let op = oc - oe * e;
    let qa = dot(dp, dp);
    let qb = dot(op, dp);
    let qc = dot(op, op) - r * r;
    let disc = qb * qb - qa * qc;
    if (qa > 1e-12 && disc >= 0.0) {
        let t = (-qb - sqrt(disc)) / qa;
        let s = oe + t * de;
        if (t > 0.0 && s >= 0.0 && s <= len) {
            best = CylinderHit(t, (op + t * dp) / r, s / len);
        }
    }
    if (abs(de) > 1e-12) {
        for (var end = 0; end < 2; end = end + 1) {
            let at = select(0.0, len, end == 1);
            let t = (at - oe) / de;
            let p = oc + t * ray.d - at * e;
            if (t > 0.0 && dot(p, p) <= r * r && (best.t < 0.0 || t < best.t)) {
                best = CylinderHit(t, select(-e, e, end == 1), f32(end));
            }
        }
    }
    return best;
}
