// wgsl/render_atoms.wgsl: atoms as ray-cast sphere impostors. Instance n of a draw is item
// n % dims.w (a basis site) of cell n / dims.w of the block, so no per-atom buffer exists;
// each is a quad in front of its sphere covering its outline, and each pixel intersects its
// ray with the sphere.

struct AtomVary {
    @builtin(position) pos: vec4<f32>,
    @location(0) @interpolate(flat) centre: vec3<f32>,
    @location(1) @interpolate(flat) radius: f32,
    @location(2) @interpolate(flat) color: vec3<f32>,
    // How far apart, at the sphere, the rays of neighbouring samples can be (conservative).
    @location(3) @interpolate(flat) spread: f32,
}

@vertex
fn vs_atom(@builtin(vertex_index) v: u32, @builtin(instance_index) n: u32) -> AtomVary {
    var out: AtomVary;
    let per_cell = block.dims.w;
    let q = block_cell(n / per_cell);
    if (is_cut(vec3<i32>(q))) {
        out.pos = nowhere();
        return out;
    }
    let cell = vec3<f32>(q);
    let site = sites[n % per_cell];
    let world = lattice_point(cell) + site.pos;
    let c = (frame.view * vec4<f32>(world, 1.0)).xyz;
    let r = site.radius;
    out.centre = c;
    out.radius = r;
    out.color = site.color.rgb;
    // Scene units per pixel: constant for orthographic, growing with distance for
    // perspective (largest on the axis, so this bounds the off-axis spacing too).
    var pixel = 2.0 * frame.lens.y / frame.viewport.y;
    if (is_perspective()) {
        pixel = pixel * (length(c) + r);
    }
    // The standard 4× pattern lies within 0.4 pixels of the centre.
    out.spread = 0.4 * pixel;
    let corner = vec2<f32>(f32(v & 1u) * 2.0 - 1.0, f32(v >> 1u) * 2.0 - 1.0);
    var p: vec3<f32>;
    if (is_perspective()) {
        let dist = length(c);
        if (dist <= r * 1.001 || -c.z < frame.depth.x) {
            out.pos = nowhere();
            return out;
        }
        // The plane tangent to the sphere at its nearest point, cut by the cone of rays that
        // touch the sphere: every ray that hits the sphere crosses this square first, so the
        // quad's depth never exceeds the sphere's.
        let dir = c / dist;
        let front = dist - r;
        let half = front * r / sqrt(dist * dist - r * r) * 1.01;
        var helper = vec3<f32>(0.0, 1.0, 0.0);
        if (abs(dir.y) > 0.9) {
            helper = vec3<f32>(1.0, 0.0, 0.0);
        }
        let u = normalize(cross(helper, dir));
        let w = cross(dir, u);
        p = dir * front + (u * corner.x + w * corner.y) * half;
    } else {
        p = c + vec3<f32>(corner * r * 1.01, r);
    }
    out.pos = frame.proj * vec4<f32>(p, 1.0);
    return out;
}

//@EARLY_DEPTH
@fragment
fn fs_atom(in: AtomVary) -> ImpostorOut {
    var ray = view_ray(in.pos.xy);
    let oc = ray.o - in.centre;
    let b = dot(oc, ray.d);
    // Squared distance from the sphere's centre to the pixel's central ray.
    let miss = dot(oc, oc) - b * b;
    let r = in.radius;
    var mask = 1u;
    var t = -1.0;
    if (SAMPLES > 1u) {
        // Most fragments are well inside or well outside the outline: their samples all hit
        // or all miss, and only pixels on the outline test each sample's ray.
        let inner = max(r - in.spread, 0.0);
        let outer = r + in.spread;
        if (miss > outer * outer) {
            discard;
        }
        if (miss <= inner * inner) {
            mask = (1u << SAMPLES) - 1u;
        } else {
            mask = 0u;
            let corner = floor(in.pos.xy);
            for (var s = 0u; s < SAMPLES; s = s + 1u) {
                let rs = view_ray(corner + sample_offset(s));
                let ts = hit_sphere(rs, in.centre, r);
                if (ts > 0.0) {
                    mask = mask | (1u << s);
                    if (t <= 0.0 && miss > r * r) {
                        ray = rs;
                        t = ts;
                    }
                }
            }
            if (mask == 0u) {
                discard;
            }
        }
    }
    if (t <= 0.0) {
        if (miss > r * r) {
            discard;
        }
        t = -b - sqrt(r * r - miss);
    }
    let p = ray.o + t * ray.d;
    let n = (p - in.centre) / r;
    var out: ImpostorOut;
    out.color = vec4<f32>(srgb_encode(shade(in.color, n, -ray.d)), 1.0);
    out.depth = depth_of(p);
    //@MASK out.mask = mask;
    return out;
}
