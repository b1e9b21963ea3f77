//! The CPU reference: a ray caster in f64 with the renderer's camera, sample positions,
//! lighting and colours, for small scenes (it tests every primitive in a pixel's screen bin).
//! The depth cue is left out, so compare it with a GPU render whose style has
//! [`DepthCue::None`](super::DepthCue::None).

use glam::DVec3;

use super::geom::{frac_to_cart, normalize, reciprocal, v};
use super::output::Image;
use super::renderer::{Antialias, RenderSettings};
use super::scene::{MeshItem, Scene};
use super::style::{Background, Color, Lighting};
use super::view::Camera;

/// Something a ray can hit, in view space.
enum Prim {
    Sphere {
        c: DVec3,
        r: f64,
        color: DVec3,
    },
    Cylinder {
        a: DVec3,
        b: DVec3,
        r: f64,
        color_a: DVec3,
        color_b: DVec3,
    },
    Triangle {
        p: [DVec3; 3],
        n: [DVec3; 3],
        mesh: usize,
    },
}

/// What a mesh needs at a hit.
struct MeshInfo {
    plus: DVec3,
    minus: DVec3,
    opacity: f64,
    /// View → clip-box fractional coordinates, when clipped: (rows, the box origin in view space).
    clip: Option<([DVec3; 3], DVec3)>,
}

/// Renders `scene` as the GPU renderer would, without the depth cue: `settings` gives the
/// size, background, antialiasing and how the lattice is drawn. With 4× MSAA each primitive
/// is shaded once per pixel (at the centre, or the first sample it covers when it misses the
/// centre; triangles at the centre, extrapolated) and that colour goes to the samples it
/// covers, nearest first: by each sample's own depth for triangles, the traced surface and
/// the atoms and bonds of a lattice walk, by the one depth of the shaded point for impostors.
/// Supersampling shades every sample; without antialiasing the centre alone. Lighting is in
/// linear light; blending and averaging act on sRGB-encoded values, as on the device.
pub fn ray_cast(scene: &Scene, camera: &Camera, settings: &RenderSettings) -> Image {
    let (w, h) = (settings.width, settings.height);
    let (prims, meshes, lattice_prims) = primitives(scene, camera);
    let walked = scene
        .lattice
        .as_ref()
        .is_some_and(|l| settings.lattice.walks(l.surface.is_some()));
    let bins = Bins::new(&prims, camera, w, h);
    let ctx = Context {
        prims: &prims,
        walked: if walked { lattice_prims } else { 0 },
        traced: Traced::new(scene, camera),
        meshes: &meshes,
        camera,
        aspect: w as f64 / h as f64,
        lighting: scene.style.lighting,
        light: normalize(v(scene.style.lighting.direction.map(f64::from))).unwrap_or(DVec3::Z),
        background: match settings.background {
            Background::Color(Color([r, g, b])) => [r as f64, g as f64, b as f64, 1.0],
            Background::Transparent => [0.0; 4],
        },
    };
    const MSAA: [[f64; 2]; 4] = [[0.375, 0.125], [0.875, 0.375], [0.125, 0.625], [0.625, 0.875]];
    const GRID: [[f64; 2]; 4] = [[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]];
    let mut rgba = vec![0u8; w as usize * h as usize * 4];
    for py in 0..h {
        for px in 0..w {
            let at = |o: [f64; 2]| {
                [
                    2.0 * (px as f64 + o[0]) / w as f64 - 1.0,
                    1.0 - 2.0 * (py as f64 + o[1]) / h as f64,
                ]
            };
            let candidates = bins.at(px, py);
            let mut acc = match settings.antialias {
                Antialias::Auto | Antialias::Msaa4 => ctx.pixel(candidates, &MSAA.map(at), at([0.5, 0.5])),
                Antialias::Off => ctx.pixel(candidates, &[at([0.5, 0.5])], at([0.5, 0.5])),
                Antialias::Supersample2 => {
                    let mut sum = [0.0; 4];
                    for o in GRID {
                        let c = ctx.pixel(candidates, &[at(o)], at(o));
                        for k in 0..4 {
                            sum[k] += c[k] / 4.0;
                        }
                    }
                    sum
                }
            };
            if matches!(settings.background, Background::Transparent) && acc[3] > 0.0 {
                for k in 0..3 {
                    acc[k] /= acc[3];
                }
            }
            let i = 4 * (py as usize * w as usize + px as usize);
            for k in 0..4 {
                rgba[i + k] = (acc[k].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
        }
    }
    Image {
        width: w,
        height: h,
        rgba,
        opaque: !matches!(settings.background, Background::Transparent),
    }
}

struct Context<'a> {
    prims: &'a [Prim],
    /// The first `walked` primitives are the lattice's, drawn by the walk.
    walked: usize,
    traced: Option<Traced>,
    meshes: &'a [MeshInfo],
    camera: &'a Camera,
    aspect: f64,
    lighting: Lighting,
    light: DVec3,
    background: [f64; 4],
}

/// A primitive's fragment at one sample: view depth, sRGB-encoded colour, opacity.
struct Frag {
    depth: f64,
    color: DVec3,
    alpha: f64,
}

impl Context<'_> {
    /// The resolved linear RGBA of a pixel whose samples lie at `samples` and whose
    /// fragments are shaded at `centre` (normalised device coordinates).
    fn pixel(&self, candidates: &[usize], samples: &[[f64; 2]], centre: [f64; 2]) -> [f64; 4] {
        let ray = |s: [f64; 2]| {
            let (o, d) = self.camera.view_ray(s, self.aspect);
            (v(o), v(d))
        };
        let rays: Vec<(DVec3, DVec3)> = samples.iter().map(|&s| ray(s)).collect();
        let centre_ray = ray(centre);
        let mut per_sample: Vec<Vec<Frag>> = (0..samples.len()).map(|_| Vec::new()).collect();
        for &i in candidates {
            let prim = &self.prims[i];
            let hits: Vec<Option<f64>> = rays.iter().map(|&(o, d)| coverage(prim, o, d)).collect();
            if hits.iter().all(Option::is_none) {
                continue;
            }
            let shaded = match prim {
                // Impostors shade the centre's hit, or the first covered sample's; their one
                // depth goes to every sample they cover. The walk shades them so too, but
                // each sample keeps its own depth.
                Prim::Sphere { .. } | Prim::Cylinder { .. } => {
                    let (o, d) = match coverage(prim, centre_ray.0, centre_ray.1) {
                        Some(_) => centre_ray,
                        None => rays[hits.iter().position(Option::is_some).unwrap_or(0)],
                    };
                    let own = i < self.walked;
                    self.shade(prim, o, d)
                        .map(|(t, c, a)| ((!own).then(|| depth_along(o, d, t)), c, a))
                }
                // Triangles shade at the centre, extrapolated, and keep per-sample depths.
                Prim::Triangle { .. } => self
                    .shade(prim, centre_ray.0, centre_ray.1)
                    .map(|(_, c, a)| (None, c, a)),
            };
            let Some((depth, color, alpha)) = shaded else { continue };
            let color = color.map(srgb_encode);
            for (s, hit) in hits.iter().enumerate() {
                if let Some(t) = hit {
                    let (o, d) = rays[s];
                    per_sample[s].push(Frag {
                        depth: depth.unwrap_or_else(|| depth_along(o, d, *t)),
                        color,
                        alpha,
                    });
                }
            }
        }
        if let Some(tr) = &self.traced {
            // The traced surface: each sample's own crossing, shaded there (the walk shades
            // the crossing of the pixel's central ray where no outline is near).
            for (s, &(o, d)) in rays.iter().enumerate() {
                if let Some((t, color)) = tr.hit(o, d, self) {
                    per_sample[s].push(Frag {
                        depth: depth_along(o, d, t),
                        color: color.map(srgb_encode),
                        alpha: 1.0,
                    });
                }
            }
        }
        let mut acc = [0.0; 4];
        for mut frags in per_sample {
            frags.sort_by(|a, b| a.depth.total_cmp(&b.depth));
            // The nearest opaque fragment, with transparent ones in front blended over it.
            let opaque = frags.iter().position(|f| f.alpha >= 1.0);
            let mut c = match opaque {
                Some(i) => [frags[i].color[0], frags[i].color[1], frags[i].color[2], 1.0],
                None => self.background,
            };
            for f in frags[..opaque.unwrap_or(frags.len())].iter().rev() {
                let a = f.alpha;
                c = [0, 1, 2, 3].map(|k| {
                    if k < 3 {
                        f.color[k] * a + c[k] * (1.0 - a)
                    } else {
                        a + c[3] * (1.0 - a)
                    }
                });
            }
            for k in 0..4 {
                acc[k] += c[k] / samples.len() as f64;
            }
        }
        acc
    }

    /// The colour of `prim` for the ray (o, d): (t, linear colour, opacity), or `None` where
    /// the GPU would discard the fragment (a miss for impostors, the clip box for meshes).
    fn shade(&self, prim: &Prim, o: DVec3, d: DVec3) -> Option<(f64, DVec3, f64)> {
        let (l, light) = (&self.lighting, self.light);
        let to_eye = -d;
        match prim {
            Prim::Sphere { c, r, color } => {
                let t = coverage(prim, o, d)?;
                let n = (o + d * t - *c) * (1.0 / r);
                Some((t, shade(*color, n, to_eye, l, light), 1.0))
            }
            Prim::Cylinder {
                a,
                b,
                r,
                color_a,
                color_b,
            } => {
                let (t, n, s) = hit_cylinder(o, d, *a, *b, *r)?;
                let base = if s < 0.5 { *color_a } else { *color_b };
                Some((t, shade(base, n, to_eye, l, light), 1.0))
            }
            Prim::Triangle { p, n, mesh } => {
                let (t, u, v) = hit_plane(o, d, p)?;
                let info = &self.meshes[*mesh];
                let hit = o + d * t;
                if let Some((rows, origin)) = &info.clip {
                    let rel = hit - *origin;
                    if rows.iter().any(|g| !(0.0..=1.0).contains(&(*g).dot(rel))) {
                        return None;
                    }
                }
                let eye = if self.camera.is_perspective() {
                    normalize(-hit).unwrap_or(DVec3::Z)
                } else {
                    DVec3::Z
                };
                let mut face = normalize((p[1] - p[0]).cross(p[2] - p[0]))?;
                if face.dot(eye) < 0.0 {
                    face = -face;
                }
                let interp = n[0] * (1.0 - u - v) + n[1] * u + n[2] * v;
                let nn = normalize(interp).unwrap_or(face);
                let plus = nn.dot(face) >= 0.0;
                let (base, sn) = if plus { (info.plus, nn) } else { (info.minus, -nn) };
                Some((t, shade(base, sn, eye, l, light), info.opacity))
            }
        }
    }
}

/// A lattice's traced surface in world space, for sphere tracing in f64.
struct Traced {
    /// (A, k, p) of each term: A cos(k·(x − origin) + p).
    terms: Vec<(f64, DVec3, f64)>,
    level: f64,
    /// The bound on |∇φ| (see `geom::gradient_bound`).
    bound: f64,
    origin: DVec3,
    /// Rows of the inverse cell matrix, and the box of cells drawn.
    recip: [DVec3; 3],
    lo: DVec3,
    hi: DVec3,
    /// View → world: the eye and the camera's axes.
    eye: DVec3,
    axes: [DVec3; 3],
    plus: DVec3,
    minus: DVec3,
}

impl Traced {
    fn new(scene: &Scene, camera: &Camera) -> Option<Traced> {
        let l = scene.lattice.as_ref()?;
        let t = l.surface.as_ref()?;
        let recip = reciprocal(&l.crystal.cell)?;
        let terms: Vec<(f64, DVec3, f64)> = t
            .surface
            .terms
            .iter()
            .filter(|w| w.a != 0.0)
            .map(|w| {
                let k = super::geom::wave_vector(w, &recip);
                (w.a, k, w.p)
            })
            .collect();
        let bound = super::geom::gradient_bound(&terms.iter().map(|&(a, k, _)| a * k).collect::<Vec<_>>());
        Some(Traced {
            bound: bound.max(f64::MIN_POSITIVE),
            terms,
            level: t.surface.level,
            origin: v(l.origin),
            recip,
            lo: DVec3::from_array(t.cells.lo.map(f64::from)),
            hi: DVec3::from_array(t.cells.hi.map(f64::from)),
            eye: v(camera.eye),
            axes: [v(camera.right()), v(camera.up), -v(camera.forward)],
            plus: linear(scene.style.plus_side),
            minus: linear(scene.style.minus_side),
        })
    }

    fn world(&self, p: DVec3) -> DVec3 {
        self.axes[0] * p.x + self.axes[1] * p.y + self.axes[2] * p.z
    }

    fn phi(&self, x: DVec3) -> f64 {
        let u = x - self.origin;
        self.terms.iter().map(|(a, k, p)| a * (k.dot(u) + p).cos()).sum::<f64>() - self.level
    }

    fn gradient(&self, x: DVec3) -> DVec3 {
        let u = x - self.origin;
        self.terms
            .iter()
            .map(|(a, k, p)| *k * (-a * (k.dot(u) + p).sin()))
            .sum()
    }

    /// The first crossing along the view-space ray (o, d) inside the box of cells, with its
    /// linear colour: sphere tracing to 10⁻⁹ of the bound's length scale.
    fn hit(&self, o: DVec3, d: DVec3, ctx: &Context) -> Option<(f64, DVec3)> {
        let (wo, wd) = (self.eye + self.world(o), self.world(d));
        let (fo, fd) = (
            DVec3::from_array(self.recip.map(|g| g.dot(wo - self.origin))),
            DVec3::from_array(self.recip.map(|g| g.dot(wd))),
        );
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            if fd[a].abs() < 1e-300 {
                if fo[a] < self.lo[a] || fo[a] > self.hi[a] {
                    return None;
                }
                continue;
            }
            let (ta, tb) = ((self.lo[a] - fo[a]) / fd[a], (self.hi[a] - fo[a]) / fd[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        let mut t = t0;
        let stop = 1e-9 / self.bound * self.terms.len().max(1) as f64;
        for _ in 0..1_000_000 {
            if t > t1 {
                return None;
            }
            let step = self.phi(wo + wd * t).abs() / self.bound;
            if step < stop {
                let g = self.gradient(wo + wd * t);
                let plus = g.dot(wd) < 0.0;
                let n = normalize(if plus { g } else { -g })?;
                let nv = DVec3::new(n.dot(self.axes[0]), n.dot(self.axes[1]), n.dot(self.axes[2]));
                let base = if plus { self.plus } else { self.minus };
                return Some((t, shade(base, nv, -d, &ctx.lighting, ctx.light)));
            }
            t += step;
        }
        None
    }
}

/// The sRGB transfer function, encoding, without rounding.
fn srgb_encode(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The view depth (distance along −z) of the point at `t` on the ray.
fn depth_along(o: DVec3, d: DVec3, t: f64) -> f64 {
    -(o[2] + t * d[2])
}

/// Whether the ray (o, d) covers `prim`: the distance to the hit.
fn coverage(prim: &Prim, o: DVec3, d: DVec3) -> Option<f64> {
    match prim {
        Prim::Sphere { c, r, .. } => {
            let oc = o - *c;
            let b = oc.dot(d);
            let disc = b * b - (oc.dot(oc) - r * r);
            let t = -b - disc.max(0.0).sqrt();
            (disc >= 0.0 && t > 0.0).then_some(t)
        }
        Prim::Cylinder { a, b, r, .. } => hit_cylinder(o, d, *a, *b, *r).map(|h| h.0),
        Prim::Triangle { p, .. } => hit_triangle(o, d, p).map(|h| h.0),
    }
}

fn linear(c: super::style::Color) -> DVec3 {
    v(c.linear().map(f64::from))
}

/// Every atom, bond, line ball and segment, and triangle of `scene` in view space, and how
/// many of them (the first) are the lattice's.
fn primitives(scene: &Scene, camera: &Camera) -> (Vec<Prim>, Vec<MeshInfo>, usize) {
    let style = &scene.style;
    let mut prims = Vec::new();
    let (right, up, forward) = (v(camera.right()), v(camera.up), v(camera.forward));
    let view_dir = |n: DVec3| DVec3::new(n.dot(right), n.dot(up), -n.dot(forward));
    let to_view = |p: DVec3| v(camera.to_view(p.to_array()));
    if let Some(l) = &scene.lattice {
        let c = &l.crystal;
        for i in 0..l.reps[0] {
            for j in 0..l.reps[1] {
                for k in 0..l.reps[2] {
                    let base = v(l.origin) + frac_to_cart(&c.cell, [i as f64, j as f64, k as f64]);
                    let q = [i as i64, j as i64, k as i64];
                    if !l.holds(q) {
                        continue;
                    }
                    for s in &c.sites {
                        let kind = &c.kinds[s.kind];
                        prims.push(Prim::Sphere {
                            c: to_view(base + frac_to_cart(&c.cell, s.frac)),
                            r: style.radius(kind),
                            color: linear(style.color(kind)),
                        });
                    }
                    for b in &l.bonds {
                        let far = [
                            i as i64 + b.shift[0] as i64,
                            j as i64 + b.shift[1] as i64,
                            k as i64 + b.shift[2] as i64,
                        ];
                        if !l.holds(far) {
                            continue;
                        }
                        let (si, sj) = (&c.sites[b.i], &c.sites[b.j]);
                        let fj = [0, 1, 2].map(|a| sj.frac[a] + b.shift[a] as f64);
                        let color =
                            |kind: usize| linear(style.bond_color.unwrap_or_else(|| style.color(&c.kinds[kind])));
                        prims.push(Prim::Cylinder {
                            a: to_view(base + frac_to_cart(&c.cell, si.frac)),
                            b: to_view(base + frac_to_cart(&c.cell, fj)),
                            r: style.bond_radius,
                            color_a: color(si.kind),
                            color_b: color(sj.kind),
                        });
                    }
                }
            }
        }
    }
    let lattice_prims = prims.len();
    // The lines' tubes, as the renderer draws them: a ball at every point, a cylinder along
    // every segment.
    for l in &scene.lines {
        let color = linear(l.color);
        for p in l.balls() {
            prims.push(Prim::Sphere {
                c: to_view(v(p)),
                r: l.radius,
                color,
            });
        }
        for (a, b) in l.segments() {
            prims.push(Prim::Cylinder {
                a: to_view(v(a)),
                b: to_view(v(b)),
                r: l.radius,
                color_a: color,
                color_b: color,
            });
        }
    }
    let mut meshes = Vec::new();
    for (index, item) in scene.meshes.iter().enumerate() {
        meshes.push(mesh_info(item, scene, camera));
        let m = &item.mesh;
        for i in 0..item.repeat[0] {
            for j in 0..item.repeat[1] {
                for k in 0..item.repeat[2] {
                    let shift = v(item.origin) + frac_to_cart(&item.cell, [i as f64, j as f64, k as f64]);
                    for t in m.indices.chunks_exact(3) {
                        let p = [0, 1, 2].map(|q| to_view(v(m.positions[t[q] as usize].map(f64::from)) + shift));
                        let n = [0, 1, 2].map(|q| view_dir(v(m.normals[t[q] as usize].map(f64::from))));
                        prims.push(Prim::Triangle { p, n, mesh: index });
                    }
                }
            }
        }
    }
    (prims, meshes, lattice_prims)
}

fn mesh_info(item: &MeshItem, scene: &Scene, camera: &Camera) -> MeshInfo {
    // World → view is a rotation R plus a shift, so g·(world − origin) = (R g)·(view − R origin).
    let clip = item.clip.and_then(|b| {
        let rows = reciprocal(&b.edges)?;
        let (r, u, f) = (v(camera.right()), v(camera.up), v(camera.forward));
        Some((
            rows.map(|g| DVec3::new(g.dot(r), g.dot(u), -g.dot(f))),
            v(camera.to_view(b.origin)),
        ))
    });
    MeshInfo {
        plus: linear(scene.style.plus_side),
        minus: linear(scene.style.minus_side),
        opacity: item.opacity as f64,
        clip,
    }
}

fn shade(base: DVec3, n: DVec3, to_eye: DVec3, l: &Lighting, light: DVec3) -> DVec3 {
    let diffuse = n.dot(light).max(0.0);
    let h = normalize(light + to_eye).unwrap_or(light);
    let specular = if diffuse > 0.0 {
        n.dot(h).max(0.0).powf(l.shininess as f64)
    } else {
        0.0
    };
    let k = l.ambient as f64 + l.diffuse as f64 * diffuse;
    base.map(|b| b * k + l.specular as f64 * specular)
}

/// The cylinder from a to b of radius r with flat caps, as `hit_cylinder` in
/// `wgsl/render_bonds.wgsl`: (t, normal, fraction along the axis).
fn hit_cylinder(o: DVec3, d: DVec3, a: DVec3, b: DVec3, r: f64) -> Option<(f64, DVec3, f64)> {
    let axis = b - a;
    let len = axis.length();
    let e = axis * (1.0 / len);
    let oc = o - a;
    let (de, oe) = (d.dot(e), oc.dot(e));
    let dp = d - e * de;
    let op = oc - e * oe;
    let (qa, qb, qc) = (dp.dot(dp), op.dot(dp), op.dot(op) - r * r);
    let disc = qb * qb - qa * qc;
    let mut best: Option<(f64, DVec3, f64)> = None;
    if qa > 1e-12 && disc >= 0.0 {
        let t = (-qb - disc.sqrt()) / qa;
        let s = oe + t * de;
        if t > 0.0 && (0.0..=len).contains(&s) {
            best = Some((t, (op + dp * t) * (1.0 / r), s / len));
        }
    }
    if de.abs() > 1e-12 {
        for (end, at) in [(0.0, 0.0), (1.0, len)] {
            let t = (at - oe) / de;
            let q = oc + d * t - e * at;
            if t > 0.0 && q.dot(q) <= r * r && best.is_none_or(|b| t < b.0) {
                best = Some((t, if end == 1.0 { e } else { -e }, end));
            }
        }
    }
    best
}

/// Where the ray meets the triangle's plane: (t, u, v) with the point at
/// (1 − u − v)·p0 + u·p1 + v·p2, inside the triangle or not (as a GPU interpolates at a pixel
/// centre the triangle only partly covers).
fn hit_plane(o: DVec3, d: DVec3, p: &[DVec3; 3]) -> Option<(f64, f64, f64)> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-14 {
        return None;
    }
    let tv = o - p[0];
    let qv = tv.cross(e1);
    let t = e2.dot(qv) / det;
    (t > 0.0).then_some((t, tv.dot(pv) / det, d.dot(qv) / det))
}

/// Möller–Trumbore: (t, u, v) with the hit at (1 − u − v)·p0 + u·p1 + v·p2.
fn hit_triangle(o: DVec3, d: DVec3, p: &[DVec3; 3]) -> Option<(f64, f64, f64)> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-14 {
        return None;
    }
    let tv = o - p[0];
    let u = tv.dot(pv) / det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) / det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) / det;
    (t > 0.0).then_some((t, u, v))
}

/// Primitives by screen bin of [`BIN`]×[`BIN`] pixels.
struct Bins {
    cols: u32,
    bins: Vec<Vec<usize>>,
}

const BIN: u32 = 8;

impl Bins {
    fn new(prims: &[Prim], camera: &Camera, w: u32, h: u32) -> Bins {
        let (cols, rows) = (w.div_ceil(BIN), h.div_ceil(BIN));
        let mut bins = vec![Vec::new(); (cols * rows) as usize];
        let aspect = w as f64 / h as f64;
        let [hx, hy] = camera.half_extent(aspect);
        for (i, p) in prims.iter().enumerate() {
            // A bounding box in view space, projected corner by corner.
            let (lo, hi) = match p {
                Prim::Sphere { c, r, .. } => (*c - *r, *c + *r),
                Prim::Cylinder { a, b, r, .. } => (a.min(*b) - *r, a.max(*b) + *r),
                Prim::Triangle { p, .. } => (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2])),
            };
            let mut rect = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            let mut everywhere = false;
            for c in 0..8 {
                let q = [0, 1, 2].map(|k| if c >> k & 1 == 0 { lo[k] } else { hi[k] });
                let ndc = if camera.is_perspective() {
                    if -q[2] <= 1e-9 {
                        everywhere = true;
                        break;
                    }
                    [q[0] / (hx * -q[2]), q[1] / (hy * -q[2])]
                } else {
                    [q[0] / hx, q[1] / hy]
                };
                let (x, y) = ((ndc[0] + 1.0) / 2.0 * w as f64, (1.0 - ndc[1]) / 2.0 * h as f64);
                rect = [rect[0].min(x), rect[1].min(y), rect[2].max(x), rect[3].max(y)];
            }
            if everywhere {
                rect = [0.0, 0.0, w as f64, h as f64];
            }
            let bx0 = ((rect[0] - 1.0).max(0.0) as u32 / BIN).min(cols - 1);
            let by0 = ((rect[1] - 1.0).max(0.0) as u32 / BIN).min(rows - 1);
            if rect[2] < -1.0 || rect[3] < -1.0 || rect[0] > w as f64 + 1.0 || rect[1] > h as f64 + 1.0 {
                continue;
            }
            let bx1 = ((rect[2] + 1.0).max(0.0) as u32 / BIN).min(cols - 1);
            let by1 = ((rect[3] + 1.0).max(0.0) as u32 / BIN).min(rows - 1);
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    bins[(by * cols + bx) as usize].push(i);
                }
            }
        }
        Bins { cols, bins }
    }

    fn at(&self, x: u32, y: u32) -> &[usize] {
        &self.bins[((y / BIN) * self.cols + x / BIN) as usize]
    }
}
