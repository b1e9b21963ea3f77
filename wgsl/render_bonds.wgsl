// wgsl/render_bonds.wgsl: bonds as ray-cast cylinder impostors with flat caps, replicated
// like the atoms (instance → cell, basis bond). Each is drawn as the front faces of its
// bounding box; each pixel intersects its ray with the cylinder. Each half takes the colour
// of the atom at its end.

struct BondVary {
    @builtin(position) pos: vec4<f32>,
    @location(0) @interpolate(flat) a: vec3<f32>,
    @location(1) @interpolate(flat) b: vec3<f32>,
    @location(2) @interpolate(flat) radius: f32,
    @location(3) @interpolate(flat) color_a: vec3<f32>,
    @location(4) @interpolate(flat) color_b: vec3<f32>,
}

@vertex
fn vs_bond(@builtin(vertex_index) v: u32, @builtin(instance_index) n: u32) -> BondVary {
    var out: BondVary;
    let per_cell = frame.counts.x;
    let cell = block_cell(n / per_cell);
    let bond = bonds[n % per_cell];
    // A bond whose far atom lies outside the lattice is not drawn.
    let far = vec3<i32>(cell) + bond.shift.xyz;
    if (any(far < vec3<i32>(0)) || any(far >= vec3<i32>(frame.reps.xyz)) || is_cut(far) || is_cut(vec3<i32>(cell))) {
        out.pos = nowhere();
        return out;
    }
    let base = lattice_point(vec3<f32>(cell));
    let a = (frame.view * vec4<f32>(base + bond.a, 1.0)).xyz;
    let b = (frame.view * vec4<f32>(base + bond.b, 1.0)).xyz;
    out.a = a;
    out.b = b;
    out.radius = bond.radius;
    out.color_a = bond.color_a.rgb;
    out.color_b = bond.color_b.rgb;
    let len = length(b - a);
    if (len <= 0.0) {
        out.pos = nowhere();
        return out;
    }
    let e = (b - a) / len;
    var helper = vec3<f32>(0.0, 1.0, 0.0);
    if (abs(e.y) > 0.9) {
        helper = vec3<f32>(1.0, 0.0, 0.0);
    }
    // (e, u, w) is right-handed, so the cube's winding stays counter-clockwise outside.
    let u = normalize(cross(e, helper));
    let w = cross(e, u);
    let q = cube_corner(v);
    let r = bond.radius * 1.01;
    let p = a + e * (q.x * len) + u * ((q.y * 2.0 - 1.0) * r) + w * ((q.z * 2.0 - 1.0) * r);
    out.pos = frame.proj * vec4<f32>(p, 1.0);
    return out;
}

//@EARLY_DEPTH
@fragment
fn fs_bond(in: BondVary) -> ImpostorOut {
    let corner = floor(in.pos.xy);
    var ray = view_ray(in.pos.xy);
    var hit = hit_cylinder(ray, in.a, in.b, in.radius);
    var mask = 0u;
    for (var s = 0u; s < SAMPLES; s = s + 1u) {
        let rs = view_ray(corner + sample_offset(s));
        let hs = hit_cylinder(rs, in.a, in.b, in.radius);
        if (hs.t > 0.0) {
            mask = mask | (1u << s);
            if (hit.t <= 0.0) {
                ray = rs;
                hit = hs;
            }
        }
    }
    if (mask == 0u || hit.t <= 0.0) {
        discard;
    }
    let p = ray.o + hit.t * ray.d;
    let base = select(in.color_b, in.color_a, hit.s < 0.5);
    var out: ImpostorOut;
    out.color = vec4<f32>(srgb_encode(shade(base, hit.n, -ray.d)), 1.0);
    out.depth = depth_of(p);
    //@MASK out.mask = mask;
    return out;
}
