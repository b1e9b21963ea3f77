// wgsl/render_lattice.wgsl: a perfect lattice ray cast at the cost of its pixels. One
// triangle covers the target; each pixel's ray walks the cells of the lattice it crosses
// (3D DDA over the cell grid, in fractional coordinates, clipped to the walk's box) and tests
// only the basis spheres and bonds that reach into each cell (src/render/walk.rs lists them,
// as offsets to the cell that holds each). It stops at the first cell whose far side lies
// beyond the nearest hit, so its cost grows with the cells a ray crosses before it hits, not
// with the number of atoms.
//
// Antialiasing: the central ray also tests every sphere and bond it meets widened and
// narrowed by how far apart the pixel's sample rays can be. Where no outline comes that close
// in front of the hit (most pixels), the hit covers every sample. On a sphere's outline each
// sample is tested against the hit and the sphere in front whose outline it grazes, and the
// samples that see neither walk once more, from the first of them; on a bond's outline every
// sample walks. The fragment writes the mean of the samples' colours to those that hit.

struct Walk {
    // View space to the scene's (centre-relative) world space.
    to_world: mat4x4<f32>,
    // Rows of the inverse cell matrix: fractional = to_frac · (p − frame.origin).
    to_frac: array<vec4<f32>, 3>,
    // The walk's box of cells, [lo, hi).
    lo: vec4<i32>,
    hi: vec4<i32>,
    // The cells whose every item belongs to the lattice, [inner_lo, inner_hi).
    inner_lo: vec4<i32>,
    inner_hi: vec4<i32>,
    // x: sphere items that reach into a cell; y: bond entries; z: the most cells one ray
    // visits.
    counts: vec4<u32>,
    // x: how far apart sample rays can be, per unit of distance (perspective) or outright
    // (orthographic).
    spread: vec4<f32>,
}

// A sphere that reaches into a cell: its centre relative to the cell's corner and its
// radius, and (offset from the cell to the cell holding it, basis site).
struct WalkSphere {
    centre: vec4<f32>,
    at: vec4<i32>,
}

@group(1) @binding(0) var<uniform> walk: Walk;
// A bond that reaches into a cell: the part of it outside the spheres of its atoms (the rest
// is hidden in them), from `a` to `b` relative to the cell's corner, its radius (a.w) and the
// fraction of the part where the colours change (b.w); the offset from the cell to the cell
// holding the bond (at.xyz), the basis bond (at.w), and the offset to its far atom's cell.
struct WalkBond {
    a: vec4<f32>,
    b: vec4<f32>,
    at: vec4<i32>,
    far: vec4<i32>,
}

@group(1) @binding(1) var<uniform> spheres: array<WalkSphere, MAX_WALK_SPHERES>;
@group(1) @binding(2) var<uniform> walk_bonds: array<WalkBond, MAX_WALK_BONDS>;

const NONE: f32 = 3.0e38;

struct WalkVary {
    @builtin(position) pos: vec4<f32>,
}

@vertex
fn vs_walk(@builtin(vertex_index) v: u32) -> WalkVary {
    var out: WalkVary;
    let x = f32((v << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(v & 2u) * 2.0 - 1.0;
    out.pos = vec4<f32>(x, y, 0.5, 1.0);
    return out;
}

// The nearest hit of a ray (world space): distance, world normal, what it hit (a basis
// site k ≥ 0, or −1 − (2·bond + half) for a half of a basis bond) and, for a sphere, its
// world centre and radius (w = 0 for a bond). With `fat`: `edge`, the nearest distance at
// which an outline passes within the sample spread of the ray (NONE if none); `front`, the
// sphere nearest in front whose outline the ray grazes but misses (w = 0 if none), with what
// it is and how far; `bond_edge`, whether a bond's outline is among them. `t0`: where the
// ray entered the walk's box.
struct Hit {
    t: f32,
    n: vec3<f32>,
    what: f32,
    sphere: vec4<f32>,
    edge: f32,
    front: vec4<f32>,
    front_what: f32,
    front_t: f32,
    bond_edge: bool,
    t0: f32,
}

fn no_hit() -> Hit {
    return Hit(NONE, vec3<f32>(0.0), 0.0, vec4<f32>(0.0), NONE, vec4<f32>(0.0), 0.0, NONE, false, 0.0);
}

fn spread_at(t: f32) -> f32 {
    if (is_perspective()) {
        return walk.spread.x * max(t, 0.0);
    }
    return walk.spread.x;
}

fn in_lattice(q: vec3<i32>) -> bool {
    return all(q >= vec3<i32>(0)) && all(q < vec3<i32>(frame.reps.xyz));
}

// Which spheres a walk found: the nearest hit and the nearest grazed outline in front, by
// item and cell (−1: none); their normals and centres are made once, after the walk.
struct Found {
    best: i32,
    best_cell: vec3<i32>,
    front: i32,
    front_cell: vec3<i32>,
}

// Tests item `i` of the walk's spheres, centre `c` (relative to the corner of `cell`, whose
// offset from the ray's origin is `oc0`) and radius `c.w`, held by the cell at offset
// `at.xyz`; `inner`: every item of the cell belongs to the lattice.
fn test_sphere(
    cell: vec3<i32>,
    oc0: vec3<f32>,
    d: vec3<f32>,
    sp: f32,
    fat: bool,
    inner: bool,
    c: vec4<f32>,
    at: vec3<i32>,
    i: i32,
    hit: ptr<function, Hit>,
    found: ptr<function, Found>,
) {
    if (!inner && !in_lattice(cell + at)) {
        return;
    }
    let oc = oc0 - c.xyz;
    let b = dot(oc, d);
    let miss = dot(oc, oc) - b * b;
    let r = c.w;
    if (miss <= r * r) {
        let t = -b - sqrt(r * r - miss);
        if (t > 0.0 && t < (*hit).t) {
            (*hit).t = t;
            (*hit).what = 0.0;
            (*found).best = i;
            (*found).best_cell = cell;
        }
    }
    if (fat) {
        let outer = r + sp;
        let inner_r = max(r - sp, 0.0);
        if (miss <= outer * outer && miss > inner_r * inner_r) {
            let near = -b - outer;
            (*hit).edge = min((*hit).edge, near);
            if (miss > r * r && near < (*hit).front_t) {
                (*hit).front_t = near;
                (*found).front = i;
                (*found).front_cell = cell;
            }
        }
    }
}

//@TEST_SPHERES

// Tests item `k` of the walk's bonds (see `WalkBond`) against the ray (o, d) in `cell`, whose
// corner is `corner`; `fat` also tests the outline within the sample spread `sp`.
fn test_bond(
    cell: vec3<i32>,
    corner: vec3<f32>,
    o: vec3<f32>,
    d: vec3<f32>,
    sp: f32,
    fat: bool,
    inner: bool,
    a: vec4<f32>,
    b: vec4<f32>,
    at: vec4<i32>,
    far: vec3<i32>,
    hit: ptr<function, Hit>,
) {
    if (!inner && (!in_lattice(cell + at.xyz) || !in_lattice(cell + far))) {
        return;
    }
    let ray = Ray(o, d);
    let pa = corner + a.xyz;
    let pb = corner + b.xyz;
    let r = a.w;
    if (fat) {
        let wide = hit_cylinder(ray, pa, pb, r + sp);
        if (wide.t <= 0.0) {
            return;
        }
        if (hit_cylinder(ray, pa, pb, max(r - sp, 0.0)).t <= 0.0) {
            (*hit).edge = min((*hit).edge, wide.t);
            (*hit).bond_edge = true;
        }
    }
    let h = hit_cylinder(ray, pa, pb, r);
    if (h.t > 0.0 && h.t < (*hit).t) {
        let half = select(1u, 0u, h.s < b.w);
        (*hit).t = h.t;
        (*hit).n = h.n;
        (*hit).what = -1.0 - f32(2u * u32(at.w) + half);
        (*hit).sphere = vec4<f32>(0.0);
    }
}

//@TEST_BONDS

// The linear colour of what a hit found: a basis site's, or one half of a basis bond's.
fn base_color(k: f32) -> vec3<f32> {
    if (k >= 0.0) {
        return sites[u32(k)].color.rgb;
    }
    let m = u32(-1.0 - k);
    let bond = bonds[m / 2u];
    return select(bond.color_b.rgb, bond.color_a.rgb, (m & 1u) == 0u);
}

// Walks the view-space ray `rv` through the lattice's cells, nearest first.
fn walk_ray(rv: Ray, fat: bool) -> Hit {
    var hit = no_hit();
    let o = (walk.to_world * vec4<f32>(rv.o, 1.0)).xyz;
    let d = (walk.to_world * vec4<f32>(rv.d, 0.0)).xyz;
    let rel = o - frame.origin.xyz;
    let fo = vec3<f32>(dot(walk.to_frac[0].xyz, rel), dot(walk.to_frac[1].xyz, rel), dot(walk.to_frac[2].xyz, rel));
    var fd = vec3<f32>(dot(walk.to_frac[0].xyz, d), dot(walk.to_frac[1].xyz, d), dot(walk.to_frac[2].xyz, d));
    // No axis exactly parallel: a tiny slope keeps every division finite.
    fd = select(fd, select(vec3<f32>(-1e-20), vec3<f32>(1e-20), fd >= vec3<f32>(0.0)), abs(fd) < vec3<f32>(1e-20));
    let inv = 1.0 / fd;
    let lo = vec3<f32>(walk.lo.xyz);
    let hi = vec3<f32>(walk.hi.xyz);
    let ta = (lo - fo) * inv;
    let tb = (hi - fo) * inv;
    let near = min(ta, tb);
    let far = max(ta, tb);
    let t_in = max(max(near.x, near.y), max(near.z, 0.0));
    let t_out = min(far.x, min(far.y, far.z));
    if (t_in >= t_out) {
        return hit;
    }
    // From here on distances count from where the ray enters the box: from the eye, the
    // squared distances of the sphere tests would cancel in f32 for a large lattice.
    let entry = o + d * t_in;
    let first = fo + fd * t_in;
    let span = t_out - t_in;
    let up = fd >= vec3<f32>(0.0);
    let step = select(vec3<i32>(-1), vec3<i32>(1), up);
    var cell = clamp(vec3<i32>(floor(first)), walk.lo.xyz, walk.hi.xyz - vec3<i32>(1));
    var next = (vec3<f32>(cell) + select(vec3<f32>(0.0), vec3<f32>(1.0), up) - first) * inv;
    let delta = abs(inv);
    // The nearest hit and the nearest grazed outline in front, by item and cell; their
    // normals and centres are made once, after the walk.
    var found = Found(-1, cell, -1, cell);
    for (var n = 0u; n < walk.counts.z; n = n + 1u) {
        let exit = min(next.x, min(next.y, next.z));
        let corner = lattice_point(vec3<f32>(cell));
        let inner = all(cell >= walk.inner_lo.xyz) && all(cell < walk.inner_hi.xyz);
        let oc0 = entry - corner;
        // The spread at the cell's far side bounds it over the cell.
        let sp = spread_at(t_in + exit);
        test_spheres(cell, oc0, d, sp, fat, inner, &hit, &found);
        test_bonds(cell, corner, entry, d, sp, fat, inner, &hit);
        if (hit.t <= exit || exit >= span) {
            break;
        }
        if (next.x <= next.y && next.x <= next.z) {
            cell.x = cell.x + step.x;
            next.x = next.x + delta.x;
        } else if (next.y <= next.z) {
            cell.y = cell.y + step.y;
            next.y = next.y + delta.y;
        } else {
            cell.z = cell.z + step.z;
            next.z = next.z + delta.z;
        }
        if (any(cell < walk.lo.xyz) || any(cell >= walk.hi.xyz)) {
            break;
        }
    }
    // A bond hit after the sphere marks itself with what < 0 (and sphere.w = 0).
    if (found.best >= 0 && hit.what >= 0.0) {
        let e = spheres[u32(found.best)];
        let c = lattice_point(vec3<f32>(found.best_cell)) + e.centre.xyz;
        hit.n = (entry + hit.t * d - c) / e.centre.w;
        hit.what = f32(e.at.w);
        hit.sphere = vec4<f32>(c, e.centre.w);
    }
    if (found.front >= 0) {
        let e = spheres[u32(found.front)];
        hit.front = vec4<f32>(lattice_point(vec3<f32>(found.front_cell)) + e.centre.xyz, e.centre.w);
        hit.front_what = f32(e.at.w);
    }
    hit.t = hit.t + t_in;
    hit.edge = hit.edge + t_in;
    hit.front_t = hit.front_t + t_in;
    hit.t0 = t_in;
    return hit;
}

// The encoded colour of base colour `what` with world normal `n`, seen along the view-space
// ray `rv`.
fn color_of(rv: Ray, what: f32, n: vec3<f32>) -> vec3<f32> {
    let nv = normalize((frame.view * vec4<f32>(n, 0.0)).xyz);
    return srgb_encode(shade(base_color(what), nv, -rv.d));
}

// Distance along the view-space ray `rv` to the world sphere `s` (centre, radius), or NONE;
// measured from `t0` along the ray, where it is close to the sphere, for f32's sake.
fn hit_world_sphere(rv: Ray, s: vec4<f32>, t0: f32) -> f32 {
    let o = (walk.to_world * vec4<f32>(rv.o, 1.0)).xyz;
    let d = (walk.to_world * vec4<f32>(rv.d, 0.0)).xyz;
    let t = hit_sphere(Ray(o + d * t0 - s.xyz, d), vec3<f32>(0.0), s.w);
    return select(NONE, t0 + t, s.w > 0.0 && t > 0.0);
}

// The world normal of sphere `s` where the view-space ray `rv` meets it at `t`.
fn sphere_normal(rv: Ray, s: vec4<f32>, t: f32, t0: f32) -> vec3<f32> {
    let o = (walk.to_world * vec4<f32>(rv.o, 1.0)).xyz;
    let d = (walk.to_world * vec4<f32>(rv.d, 0.0)).xyz;
    return (o + d * t0 - s.xyz + d * (t - t0)) / s.w;
}

@fragment
fn fs_walk(in: WalkVary) -> ImpostorOut {
    let centre = view_ray(in.pos.xy);
    var out: ImpostorOut;
    var mask = (1u << SAMPLES) - 1u;
    let h = walk_ray(centre, SAMPLES > 1u);
    if (h.edge > h.t || SAMPLES == 1u) {
        // Every sample sees the central hit.
        if (h.t >= NONE) {
            discard;
        }
        out.color = vec4<f32>(color_of(centre, h.what, h.n), 1.0);
        out.depth = depth_of(centre.o + h.t * centre.d);
        //@MASK out.mask = mask;
        return out;
    }
    let corner = floor(in.pos.xy);
    var sum = vec3<f32>(0.0);
    var depth = 1.0;
    mask = 0u;
    if (h.bond_edge || (h.t < NONE && h.sphere.w <= 0.0)) {
        // A bond's outline: each sample's ray walks on its own.
        for (var s = 0u; s < SAMPLES; s = s + 1u) {
            let rs = view_ray(corner + sample_offset(s));
            let hs = walk_ray(rs, false);
            if (hs.t < NONE) {
                mask = mask | (1u << s);
                sum = sum + color_of(rs, hs.what, hs.n);
                depth = min(depth, depth_of(rs.o + hs.t * rs.d));
            }
        }
    } else {
        // A sphere's outline: the sphere in front the central ray grazes, then the hit, each
        // shaded once (the hit at the centre, the other at the first sample it covers); the
        // samples that see neither take what the first of them finds behind.
        let front = select(vec4<f32>(0.0), h.front, h.front_t < h.t);
        var front_color = vec3<f32>(-1.0);
        var rest = 0u;
        for (var s = 0u; s < SAMPLES; s = s + 1u) {
            let rs = view_ray(corner + sample_offset(s));
            let tf = hit_world_sphere(rs, front, h.t0);
            if (tf < NONE) {
                if (front_color.x < 0.0) {
                    front_color = color_of(rs, h.front_what, sphere_normal(rs, front, tf, h.t0));
                }
                mask = mask | (1u << s);
                sum = sum + front_color;
                depth = min(depth, depth_of(rs.o + tf * rs.d));
                continue;
            }
            let ts = hit_world_sphere(rs, h.sphere, h.t0);
            if (ts < NONE) {
                mask = mask | (1u << s);
                sum = sum + color_of(centre, h.what, h.n);
                depth = min(depth, depth_of(rs.o + ts * rs.d));
                continue;
            }
            rest = rest | (1u << s);
        }
        if (rest != 0u) {
            let first = firstTrailingBit(rest);
            let rb = view_ray(corner + sample_offset(first));
            let b = walk_ray(rb, false);
            if (b.t < NONE) {
                let behind = color_of(rb, b.what, b.n);
                for (var s = first; s < SAMPLES; s = s + 1u) {
                    if ((rest & (1u << s)) == 0u) {
                        continue;
                    }
                    let rs = view_ray(corner + sample_offset(s));
                    var tb = b.t;
                    if (s != first) {
                        tb = hit_world_sphere(rs, b.sphere, b.t0);
                    }
                    if (tb < NONE) {
                        mask = mask | (1u << s);
                        sum = sum + behind;
                        depth = min(depth, depth_of(rs.o + tb * rs.d));
                    }
                }
            }
        }
    }
    if (mask == 0u) {
        discard;
    }
    out.color = vec4<f32>(sum / f32(countOneBits(mask)), 1.0);
    out.depth = depth;
    //@MASK out.mask = mask;
    return out;
}
