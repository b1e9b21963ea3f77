// wgsl/render_lattice.wgsl: a perfect lattice ray cast at the cost of its pixels. One
// triangle covers the target; each pixel's ray walks the cells of the lattice it crosses
// (3D DDA over the cell grid, in fractional coordinates, clipped to the walk's box) and tests
// only the basis spheres and bonds that reach into each cell (src/render/walk.rs lists them,
// as offsets to the cell that holds each). It stops at the first cell whose far side lies
// beyond the nearest hit (at every sample of the pixel), so its cost grows with the cells a
// ray crosses before it hits, not with the number of atoms.
//
// Antialiasing: each sample sees its own nearest hit. The central ray also tests every
// sphere and bond it meets widened and narrowed by how far apart the pixel's sample rays can
// be, notes where it passes close to the traced surface or meets it edge on, bounds how far
// the depth of each surface it meets can move over the samples, and tests a ball round each
// end of a bond (where it meets its atom). Where no outline comes that close in front of the
// hit and nothing else it meets can come in front of the hit at another sample (most
// pixels), the hit covers every sample. Elsewhere each sample's ray walks on its own, each
// sphere or bond is shaded once per pixel (as the impostors shade), and the fragment writes
// the mean of the samples' colours to those that hit.

struct Walk {
    // View space to the scene's (centre-relative) world space.
    to_world: mat4x4<f32>,
    // Rows of the inverse cell matrix: fractional = to_frac · (p − frame.origin).
    to_frac: array<vec4<f32>, 3>,
    // The walk's box of cells, [lo, hi).
    lo: vec4<i32>,
    hi: vec4<i32>,
    // The cells whose every item belongs to the lattice, [inner_lo, inner_hi), unless they
    // lie in [near_cut_lo, near_cut_hi), which holds every cell an item of a cut cell reaches.
    inner_lo: vec4<i32>,
    inner_hi: vec4<i32>,
    near_cut_lo: vec4<i32>,
    near_cut_hi: vec4<i32>,
    // The cells cut away, [cut_lo, cut_hi).
    cut_lo: vec4<i32>,
    cut_hi: vec4<i32>,
    // The cells the traced surface is drawn in, [surface_lo, surface_hi).
    surface_lo: vec4<i32>,
    surface_hi: vec4<i32>,
    // The traced surface: x its level, y the bound L on |∇φ| (world units), z how close to
    // the level a step ends (world distance).
    trace: vec4<f32>,
    // Linear RGB of its + side and its − side.
    plus: vec4<f32>,
    minus: vec4<f32>,
    // x: sphere items that reach into a cell; y: bond entries; z: the most cells one ray
    // visits; w: the traced surface's terms (0: none).
    counts: vec4<u32>,
    // x: how far apart sample rays can be, per unit of distance (perspective) or outright
    // (orthographic); y: 1 where spheres may meet each other or the traced surface (only
    // then can a sphere come in front of another hit at another sample), else 0.
    spread: vec4<f32>,
}

// A sphere that reaches into a cell: its centre relative to the cell's corner and its
// radius, and (offset from the cell to the cell holding it, basis site).
struct WalkSphere {
    centre: vec4<f32>,
    at: vec4<i32>,
}

@group(0) @binding(5) var<uniform> walk: Walk;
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

@group(0) @binding(6) var<uniform> spheres: array<WalkSphere, MAX_WALK_SPHERES>;
@group(0) @binding(7) var<uniform> walk_bonds: array<WalkBond, MAX_WALK_BONDS>;
// The traced surface's terms A cos(k·u + p) (u relative to a cell's corner, world units):
// k.xyz and A in k.w, p in p.x.
struct TraceTerm {
    k: vec4<f32>,
    p: vec4<f32>,
}
@group(0) @binding(8) var<uniform> trace_terms: array<TraceTerm, MAX_TRACED_TERMS>;

// The `id` of a hit on the traced surface (see `Hit`).
const SURFACE_ID: i32 = -2147483647;
// What a hit on the traced surface's + and − sides is (see `Hit`).
const SURFACE_PLUS: f32 = 1.0e30;
const SURFACE_MINUS: f32 = -1.0e30;
// Below this cosine between the ray and the surface's normal, a hit is an outline.
const GRAZING: f32 = 0.35;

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
// site k ≥ 0, −1 − (2·bond + half) for a half of a basis bond, SURFACE_PLUS or
// SURFACE_MINUS) and, for a sphere, its world centre and radius (for a bond its start and
// −radius, with its end and the fraction where its colours change in `end`; 0 for the
// traced surface). With `fat`: `edge` is the nearest distance at which an outline passes
// within the sample spread of the ray, or at which something other than the hit may lie at
// another sample (NONE if none); the hit's own depth lies in [low, high] at every sample
// that meets what it hit (low = high = t without `fat`); `id` tells the hit from the same
// sphere or bond tested again in another cell (the cell holding it and its site, or
// −1 − its bond). `t0`: where the ray entered the walk's box.
struct Hit {
    t: f32,
    n: vec3<f32>,
    what: f32,
    sphere: vec4<f32>,
    end: vec4<f32>,
    edge: f32,
    low: f32,
    high: f32,
    id: vec4<i32>,
    t0: f32,
}

fn no_hit() -> Hit {
    let none = vec4<f32>(0.0);
    return Hit(NONE, vec3<f32>(0.0), 0.0, none, none, NONE, NONE, NONE, vec4<i32>(0, 0, 0, SURFACE_ID), 0.0);
}

// A hit at distance t on `id` whose depth lies within ±e over the samples: the nearest so
// far, unless it is the same, becomes something that may lie in front at another sample.
fn nearer(h0: Hit, t: f32, e: f32, id: vec4<i32>) -> Hit {
    var h = h0;
    if (any(id != h.id)) {
        h.edge = min(h.edge, h.low);
    }
    h.id = id;
    h.t = t;
    h.low = t - e;
    h.high = t + e;
    return h;
}

// How far the depth of a round section of radius r, met by a ray that misses its centre by
// m, moves for rays up to sp aside: t = b − √(r² − m²) changes by at most
// sp·(m + sp)/√(r² − (m + sp)²). Rays that can leave the section (an outline, which the
// widened and narrowed tests catch) give 0.
fn round_spread(m: f32, r: f32, sp: f32) -> f32 {
    let mm = m + sp;
    if (mm >= r) {
        return 0.0;
    }
    return sp * mm / sqrt(r * r - mm * mm);
}

// A hit at t whose depth moves by `e` over the samples, on a primitive of radius r: a spread
// over r is as good as an outline, at t − r (x), and the hit then counts with no spread (y),
// so that the central walk need not go on past it.
fn spread_or_outline(t: f32, e: f32, r: f32) -> vec2<f32> {
    return select(vec2<f32>(NONE, e), vec2<f32>(t - r, 0.0), e > r);
}

fn spread_at(t: f32) -> f32 {
    if (is_perspective()) {
        return walk.spread.x * max(t, 0.0);
    }
    return walk.spread.x;
}

// Whether the atoms of cell `q` are drawn: in the lattice and not cut away.
fn in_lattice(q: vec3<i32>) -> bool {
    let cut = all(q >= walk.cut_lo.xyz) && all(q < walk.cut_hi.xyz);
    return all(q >= vec3<i32>(0)) && all(q < vec3<i32>(frame.reps.xyz)) && !cut;
}

fn in_box(q: vec3<i32>, lo: vec4<i32>, hi: vec4<i32>) -> bool {
    return all(q >= lo.xyz) && all(q < hi.xyz);
}

// The first crossing of the traced surface along u0 + t·d for t in [ta, tb] (u relative to
// the cell's corner; the ray entered the walk's box `t0` from its origin), by sphere
// tracing: each step |φ|/L cannot pass a crossing. x: the crossing, NONE for none (a ray
// that grazes the surface and runs out of steps counts as a miss); y: the least step before
// it, a bound from below on how close the ray came to the surface.
fn trace_cell(u0: vec3<f32>, d: vec3<f32>, ta: f32, tb: f32, t0: f32) -> vec2<f32> {
    // Within an eighth of a pixel (and `trace.z`) of the surface is close enough.
    let close = max(walk.trace.z, 0.25 * spread_at(t0 + ta));
    var t = ta;
    var nearest = NONE;
    for (var n = 0u; n < TRACE_STEPS; n = n + 1u) {
        let f = traced_phi(u0 + t * d);
        var step = abs(f) / walk.trace.y;
        if (step < close) {
            // Close: a crossing only where φ changes sign within the next two steps of
            // `close` (a ray that grazes the surface without crossing it goes on past).
            let g = traced_phi(u0 + (t + 2.0 * close) * d);
            if (f * g <= 0.0) {
                // A crossing past the segment belongs to the next cell (or lies outside the
                // surface's cells).
                let crossing = t + 2.0 * close * f / (f - g);
                return vec2<f32>(select(NONE, crossing, crossing <= tb), 0.0);
            }
            step = 2.0 * close;
        }
        nearest = min(nearest, abs(f) / walk.trace.y);
        t = t + step;
        if (t > tb) {
            return vec2<f32>(NONE, nearest);
        }
    }
    return vec2<f32>(NONE, nearest);
}

// Which sphere a walk hit nearest, by item and cell (−1: none); its normal and centre are
// made once, after the walk.
struct Found {
    best: i32,
    best_cell: vec3<i32>,
}

// What the sphere tests carry from one to the next, passed and returned by value.
struct State {
    hit: Hit,
    found: Found,
}

// Tests item `i` of the walk's spheres, centre `c` (relative to the corner of `cell`, whose
// offset from the ray's origin is `oc0`) and radius `c.w`, held by the cell at offset
// `at.xyz`, of basis site `at.w`; `inner`: every item of the cell belongs to the lattice.
// Returns `st` updated.
fn test_sphere(
    cell: vec3<i32>,
    oc0: vec3<f32>,
    d: vec3<f32>,
    sp: f32,
    fat: bool,
    inner: bool,
    c: vec4<f32>,
    at: vec4<i32>,
    i: i32,
    st: State,
) -> State {
    var s = st;
    if (!inner && !in_lattice(cell + at.xyz)) {
        return s;
    }
    let oc = oc0 - c.xyz;
    let b = dot(oc, d);
    let miss = dot(oc, oc) - b * b;
    let r = c.w;
    if (miss <= r * r) {
        let t = -b - sqrt(r * r - miss);
        if (t > 0.0) {
            let meets = fat && walk.spread.y > 0.0;
            let round = select(0.0, round_spread(sqrt(max(miss, 0.0)), r, sp), meets);
            let spread = spread_or_outline(t, round, r);
            let e = spread.y;
            s.hit.edge = min(s.hit.edge, spread.x);
            let id = vec4<i32>(cell + at.xyz, at.w);
            if (t < s.hit.t) {
                s.hit = nearer(s.hit, t, e, id);
                s.hit.what = 0.0;
                s.found.best = i;
                s.found.best_cell = cell;
            } else if (any(id != s.hit.id)) {
                s.hit.edge = min(s.hit.edge, t - e);
            }
        }
    }
    if (fat) {
        let outer = r + sp;
        let inner_r = max(r - sp, 0.0);
        if (miss <= outer * outer && miss > inner_r * inner_r) {
            s.hit.edge = min(s.hit.edge, -b - outer);
        }
    }
    return s;
}

//@TEST_SPHERES

// Tests a bond of the walk (see `WalkBond`) against the ray (o, d) in `cell`, whose corner is
// `corner`; `fat` also tests the outline within the sample spread `sp`. Returns `h0` updated.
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
    h0: Hit,
) -> Hit {
    var hit = h0;
    if (!inner && (!in_lattice(cell + at.xyz) || !in_lattice(cell + far))) {
        return hit;
    }
    let ray = Ray(o, d);
    let pa = corner + a.xyz;
    let pb = corner + b.xyz;
    let r = a.w;
    if (fat) {
        // Where the bond meets its atoms: a ball round each end holds the rim.
        for (var end = 0; end < 2; end = end + 1) {
            let oc = o - select(pa, pb, end == 1);
            let q = dot(oc, d);
            let miss = dot(oc, oc) - q * q;
            if (miss <= (r + sp) * (r + sp)) {
                hit.edge = min(hit.edge, -q - (r + sp));
            }
        }
        let wide = hit_cylinder(ray, pa, pb, r + sp);
        if (wide.t <= 0.0) {
            return hit;
        }
        if (hit_cylinder(ray, pa, pb, max(r - sp, 0.0)).t <= 0.0) {
            hit.edge = min(hit.edge, wide.t);
        }
    }
    let h = hit_cylinder(ray, pa, pb, r);
    if (h.t <= 0.0) {
        return hit;
    }
    // The depth's spread over the samples (see `round_spread`), in the section across the
    // axis: there the ray runs sin θ per unit, misses the axis by m, and a sample ray sp aside
    // starts up to sp·|cos θ|/sin θ further along.
    var e = 0.0;
    if (fat) {
        let axis = normalize(pb - pa);
        let cos_t = abs(dot(d, axis));
        let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
        let across = dot(h.n, d - dot(d, axis) * axis) / max(sin_t, 1e-6);
        let m = r * sqrt(max(1.0 - across * across, 0.0));
        let sin_m = max(sin_t, 1e-6);
        let spread = spread_or_outline(h.t, (sp * cos_t / sin_m + round_spread(m, r, sp)) / sin_m, r);
        e = spread.y;
        hit.edge = min(hit.edge, spread.x);
    }
    let id = vec4<i32>(cell + at.xyz, -1 - at.w);
    if (h.t >= hit.t) {
        if (any(id != hit.id)) {
            hit.edge = min(hit.edge, h.t - e);
        }
    } else {
        let half = select(1u, 0u, h.s < b.w);
        hit = nearer(hit, h.t, e, id);
        hit.n = h.n;
        hit.what = -1.0 - f32(2u * u32(at.w) + half);
        // A bond is known by its start (w < 0), so that a pixel shades it once.
        hit.sphere = vec4<f32>(pa, -r);
        hit.end = vec4<f32>(pb, b.w);
    }
    return hit;
}

//@TEST_BONDS

// Whether the walk may meet bonds (false where none are baked in: the fragment shader then
// carries no code for them).
//@HAS_BONDS

//@TRACED

// The linear colour of what a hit found: a basis site's, or one half of a basis bond's.
fn base_color(k: f32) -> vec3<f32> {
    if (k >= SURFACE_PLUS) {
        return walk.plus.rgb;
    }
    if (k <= SURFACE_MINUS) {
        return walk.minus.rgb;
    }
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
    // The nearest sphere hit, by item and cell; its normal and centre are made once, after
    // the walk.
    var found = Found(-1, cell);
    var enter = 0.0;
    for (var n = 0u; n < walk.counts.z; n = n + 1u) {
        let exit = min(next.x, min(next.y, next.z));
        let corner = lattice_point(vec3<f32>(cell));
        let inner = in_box(cell, walk.inner_lo, walk.inner_hi) && !in_box(cell, walk.near_cut_lo, walk.near_cut_hi);
        let oc0 = entry - corner;
        // The spread at the cell's far side bounds it over the cell.
        let sp = spread_at(t_in + exit);
        let tested = test_spheres(cell, oc0, d, sp, fat, inner, State(hit, found));
        hit = test_bonds(cell, corner, entry, d, sp, fat, inner, tested.hit);
        found = tested.found;
        if (walk.counts.w > 0u && in_box(cell, walk.surface_lo, walk.surface_hi)) {
            // Up to where the hit may lie at another sample: a crossing there may show in front.
            let traced = trace_cell(oc0, d, max(enter, 0.0), min(min(exit, span), hit.high), t_in);
            let ts = traced.x;
            // Outlines of the surface: a ray that passed within the spread, or meets the
            // surface nearly edge on, is an outline.
            if (fat && traced.y < sp) {
                hit.edge = min(hit.edge, max(enter, 0.0));
            }
            if (ts < NONE) {
                let g = traced_grad(oc0 + ts * d);
                let cos_n = dot(g, d) / max(length(g), 1e-30);
                // Over the samples the crossing moves by up to sp·tan of the angle between
                // the ray and the normal (it matters only where spheres meet the surface:
                // apart, they keep their order); nearly edge on, it is an outline.
                var e = 0.0;
                if (fat && abs(cos_n) < GRAZING) {
                    hit.edge = min(hit.edge, ts);
                } else if (fat && walk.spread.y > 0.0) {
                    e = sp * sqrt(1.0 - cos_n * cos_n) / abs(cos_n);
                }
                if (ts >= hit.t) {
                    // Behind the hit, but it may lie in front at another sample.
                    hit.edge = min(hit.edge, ts - e);
                } else {
                    // The side that faces the ray.
                    let plus = cos_n < 0.0;
                    hit = nearer(hit, ts, e, vec4<i32>(0, 0, 0, SURFACE_ID));
                    hit.n = select(-g, g, plus) / max(length(g), 1e-30);
                    hit.what = select(SURFACE_MINUS, SURFACE_PLUS, plus);
                    hit.sphere = vec4<f32>(0.0);
                    found.best = -1;
                }
            }
        }
        enter = exit;
        // Past the cell, nothing can lie in front of the hit, at any sample.
        if (hit.high <= exit || exit >= span) {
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
    // A bond or the surface hit after the sphere has set `what` < 0 or reset `found.best`.
    if (found.best >= 0 && hit.what >= 0.0) {
        let e = spheres[u32(found.best)];
        let c = lattice_point(vec3<f32>(found.best_cell)) + e.centre.xyz;
        hit.n = (entry + hit.t * d - c) / e.centre.w;
        hit.what = f32(e.at.w);
        hit.sphere = vec4<f32>(c, e.centre.w);
    }
    hit.t = hit.t + t_in;
    hit.edge = hit.edge + t_in;
    hit.low = hit.low + t_in;
    hit.high = hit.high + t_in;
    hit.t0 = t_in;
    return hit;
}

// What a hit is known by, so that a pixel shades each sphere or bond once: a sphere by its
// centre and radius, a bond by its midpoint and −radius (bonds can share their start: a
// thick bond from a small atom starts at the atom's centre); w = 0 for the traced surface.
fn key_of(h: Hit) -> vec4<f32> {
    return select(h.sphere, vec4<f32>(0.5 * (h.sphere.xyz + h.end.xyz), h.sphere.w), h.sphere.w < 0.0);
}

// The encoded colour of base colour `what` with world normal `n`, seen along the view-space
// ray `rv`.
fn color_of(rv: Ray, what: f32, n: vec3<f32>) -> vec3<f32> {
    let nv = normalize((frame.view * vec4<f32>(n, 0.0)).xyz);
    return srgb_encode(shade(base_color(what), nv, -rv.d));
}

@fragment
fn fs_walk(in: WalkVary) -> ImpostorOut {
    let centre = view_ray(in.pos.xy);
    var out: ImpostorOut;
    var mask = (1u << SAMPLES) - 1u;
    let h = walk_ray(centre, SAMPLES > 1u);
    if (h.edge > h.high || SAMPLES == 1u) {
        // Every sample sees the central hit.
        if (h.t >= NONE) {
            discard;
        }
        out.color = vec4<f32>(color_of(centre, h.what, h.n), 1.0);
        out.depth = depth_of(centre.o + h.t * centre.d);
        //@MASK out.mask = mask;
        return out;
    }
    // An outline: each sample's ray walks on its own. Each sphere is shaded once, as the
    // impostors shade: at the centre when the central ray meets it, else at the first sample
    // that does.
    let corner = floor(in.pos.xy);
    var sum = vec3<f32>(0.0);
    var depth = 1.0;
    mask = 0u;
    // The central ray in world space from where it entered the walk's box, for f32's sake.
    let cd = (walk.to_world * vec4<f32>(centre.d, 0.0)).xyz;
    let centre_w = Ray((walk.to_world * vec4<f32>(centre.o, 1.0)).xyz + cd * h.t0, cd);
    var keys: array<vec4<f32>, SAMPLES>;
    var colors: array<vec3<f32>, SAMPLES>;
    var known = 0u;
    if (h.t < NONE && h.sphere.w != 0.0) {
        keys[0] = key_of(h);
        colors[0] = color_of(centre, h.what, h.n);
        known = 1u;
    }
    for (var s = 0u; s < SAMPLES; s = s + 1u) {
        let rs = view_ray(corner + sample_offset(s));
        let hs = walk_ray(rs, false);
        if (hs.t >= NONE) {
            continue;
        }
        var c = vec3<f32>(-1.0);
        let key = key_of(hs);
        if (key.w != 0.0) {
            for (var k = 0u; k < known; k = k + 1u) {
                let same = keys[k].w == key.w && distance(keys[k].xyz, key.xyz) < 1e-3 * abs(key.w);
                if (same) {
                    c = colors[k];
                }
            }
        }
        if (c.x < 0.0) {
            c = color_of(rs, hs.what, hs.n);
            // A sphere or bond the central ray meets too (behind the central hit) is shaded
            // there; a bond as the impostors draw it, from atom to atom (the parts hidden in
            // its atoms follow from its length and where its colours change).
            if (hs.sphere.w > 0.0 && h.t < NONE) {
                let oc = centre_w.o - hs.sphere.xyz;
                let tc = hit_sphere(Ray(oc, centre_w.d), vec3<f32>(0.0), hs.sphere.w);
                if (tc > 0.0) {
                    c = color_of(centre, hs.what, (oc + tc * centre_w.d) / hs.sphere.w);
                }
            } else if (HAS_BONDS && hs.sphere.w < 0.0 && h.t < NONE) {
                let m = u32(-1.0 - hs.what) & ~1u;
                let bond = bonds[m / 2u];
                let full = length(bond.b - bond.a);
                let shown = distance(hs.end.xyz, hs.sphere.xyz);
                let e = (hs.end.xyz - hs.sphere.xyz) / shown;
                let a = hs.sphere.xyz - e * (0.5 * full - hs.end.w * shown);
                let hc = hit_cylinder(centre_w, a, a + e * full, -hs.sphere.w);
                if (hc.t > 0.0) {
                    c = color_of(centre, -1.0 - f32(m + select(1u, 0u, hc.s < 0.5)), hc.n);
                }
            }
            if (key.w != 0.0 && known < SAMPLES) {
                keys[known] = key;
                colors[known] = c;
                known = known + 1u;
            }
        }
        // One depth for every covered sample: the first one's, so that sample 0, which the
        // depth cue reads, has its own wherever it is covered.
        if (mask == 0u) {
            depth = depth_of(rs.o + hs.t * rs.d);
        }
        mask = mask | (1u << s);
        sum = sum + c;
    }
    if (mask == 0u) {
        discard;
    }
    out.color = vec4<f32>(sum / f32(countOneBits(mask)), 1.0);
    out.depth = depth;
    //@MASK out.mask = mask;
    return out;
}
