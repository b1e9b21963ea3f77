//! The headless renderer on whatever adapter wgpu finds (Mesa lavapipe in CI, where
//! `CAND_REQUIRE_GPU=1` makes a missing adapter a failure).
//!
//! The oracle is `render::reference::ray_cast`, a CPU ray caster in f64 with the same camera,
//! sample positions, lighting and colours (no depth cue on either side). The bound: a
//! per-pixel RMS difference of at most 2 of 255 levels over the image, and 99% of pixels
//! within 8 levels on every channel (outline pixels differ by antialiasing: the GPU shades a
//! pixel once, at its centre or first covered sample, the reference at each sample).
//!
//! Every image is also written to `target/render-tests/` for a look.

mod common;

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::Instant;

use cand_gpu::atoms::bonds::neighbours;
use cand_gpu::atoms::Crystal;
use cand_gpu::gpu::{Engine, EngineOptions, GpuError, KernelForm};
use cand_gpu::render::{
    self, reference, Antialias, Background, Camera, Color, DepthCue, Image, Lattice, LatticeDraw, MeshItem, Polylines,
    Projection, RenderError, RenderSettings, RenderTarget, Renderer, Scene, Style, SurfaceMesh, View,
};

// ---------------------------------------------------------------------------------------------
// The shared renderer, or a loud skip.

fn renderer() -> Option<MutexGuard<'static, Renderer>> {
    static RENDERER: OnceLock<Option<Mutex<Renderer>>> = OnceLock::new();
    RENDERER
        .get_or_init(|| {
            let engine = open_engine()?;
            Some(Mutex::new(
                Renderer::new(&engine).expect("the renderer's pipelines compile"),
            ))
        })
        .as_ref()
        .map(|m| m.lock().unwrap_or_else(|e| e.into_inner()))
}

fn open_engine() -> Option<Engine> {
    let required = std::env::var("CAND_REQUIRE_GPU").is_ok_and(|v| v == "1");
    match Engine::new(&EngineOptions::from_env()) {
        Ok(e) => Some(e),
        Err(e @ (GpuError::NoAdapter | GpuError::AdapterNotFound { .. })) if !required => {
            eprintln!("\n!!!!!!!! SKIPPING RENDER TEST: {e}\n!!!!!!!! set CAND_REQUIRE_GPU=1 to make this a failure\n");
            None
        }
        Err(e) => panic!("CAND_REQUIRE_GPU=1 (or a device error) and no usable GPU: {e}"),
    }
}

macro_rules! renderer_or_skip {
    () => {
        match renderer() {
            Some(r) => r,
            None => return,
        }
    };
}

fn save(image: &Image, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.png"));
    image.save_png(&path).unwrap();
    path
}

// ---------------------------------------------------------------------------------------------
// Scenes.

/// CsCl: Cs at the corner, Cl at the centre.
fn cscl() -> Crystal {
    let mut c = Crystal::orthorhombic([4.12; 3]);
    c.push("Cs", [0.0; 3]);
    c.push("Cl", [0.5; 3]);
    c
}

/// The P surface (cos X + cos Y + cos Z = 0) over one cell of edge `a`, by marching
/// tetrahedra on n³ cubes, normals from the gradient (towards the + side).
fn p_mesh(a: f64, n: usize) -> SurfaceMesh {
    let k = 2.0 * std::f64::consts::PI / a;
    let phi = |p: [f64; 3]| p.iter().map(|x| (k * x).cos()).sum::<f64>();
    let grad = |p: [f64; 3]| p.map(|x| -k * (k * x).sin());
    const CORNERS: [[usize; 3]; 8] = [
        [0, 0, 0],
        [1, 0, 0],
        [1, 1, 0],
        [0, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [1, 1, 1],
        [0, 1, 1],
    ];
    const TETS: [[usize; 4]; 6] = [
        [0, 5, 1, 6],
        [0, 1, 2, 6],
        [0, 2, 3, 6],
        [0, 3, 7, 6],
        [0, 7, 4, 6],
        [0, 4, 5, 6],
    ];
    let h = a / n as f64;
    let mut m = SurfaceMesh::default();
    let mut emit = |pts: &[[f64; 3]]| {
        for p in pts {
            m.indices.push(m.positions.len() as u32);
            m.positions.push(p.map(|x| x as f32));
            let g = grad(*p);
            let l = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt().max(1e-12);
            m.normals.push(g.map(|x| (x / l) as f32));
        }
    };
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                let pos = CORNERS.map(|c| [(i + c[0]) as f64 * h, (j + c[1]) as f64 * h, (l + c[2]) as f64 * h]);
                let val = pos.map(phi);
                for t in TETS {
                    let (ins, outs): (Vec<usize>, Vec<usize>) = t.iter().copied().partition(|&v| val[v] < 0.0);
                    let cut = |a: usize, b: usize| {
                        let s = val[a] / (val[a] - val[b]);
                        [0, 1, 2].map(|x| pos[a][x] + s * (pos[b][x] - pos[a][x]))
                    };
                    match ins.len() {
                        1 | 3 => {
                            let (one, three) = if ins.len() == 1 {
                                (ins[0], &outs)
                            } else {
                                (outs[0], &ins)
                            };
                            emit(&[cut(one, three[0]), cut(one, three[1]), cut(one, three[2])]);
                        }
                        2 => {
                            let q = [
                                cut(ins[0], outs[0]),
                                cut(ins[0], outs[1]),
                                cut(ins[1], outs[1]),
                                cut(ins[1], outs[0]),
                            ];
                            emit(&[q[0], q[1], q[2], q[0], q[2], q[3]]);
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    m
}

/// A few hundred atoms with bonds, and the P surface in one cell: everything the renderer
/// draws, small enough for the CPU reference.
fn small_scene(cells: u32) -> Scene {
    let crystal = cscl();
    let bonds = neighbours(&crystal, 3.6);
    let cell = crystal.cell;
    let mut lattice = Lattice::new(crystal, [cells; 3]);
    lattice.bonds = bonds;
    let corner = [(cells - 1) as f64 * 4.12; 3];
    Scene {
        lattice: Some(lattice),
        meshes: vec![MeshItem::cell_mesh(p_mesh(4.12, 10), cell, corner)],
        lines: Vec::new(),
        style: Style {
            depth_cue: DepthCue::None,
            bond_radius: 0.2,
            ..Style::default()
        },
    }
}

/// The curve where the P surface of the cell of edge `a` at `corner` meets the cell's face
/// normal to axis `axis` at its low side (a neck), `n` points a turn and closed.
fn p_neck(a: f64, corner: [f64; 3], axis: usize, n: usize) -> Vec<[f64; 3]> {
    let k = 2.0 * std::f64::consts::PI / a;
    (0..=n)
        .map(|i| {
            let t = 2.0 * std::f64::consts::PI * (i % n) as f64 / n as f64;
            let at = |r: f64| [a / 2.0 + r * t.cos(), a / 2.0 + r * t.sin()];
            // cos ku + cos kv + 1 = 0 (the third cosine is 1 on the face): −1 at the centre,
            // positive at half the edge, in every direction.
            let f = |r: f64| {
                let [u, v] = at(r);
                (k * u).cos() + (k * v).cos() + 1.0
            };
            let (mut lo, mut hi) = (0.0, a / 2.0);
            for _ in 0..60 {
                let mid = (lo + hi) / 2.0;
                if f(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let [u, v] = at(lo);
            let mut p = [0.0; 3];
            p[axis] = 0.0;
            p[(axis + 1) % 3] = u;
            p[(axis + 2) % 3] = v;
            [0, 1, 2].map(|c| corner[c] + p[c])
        })
        .collect()
}

/// One cell of the P surface, its two atoms drawn small, and polylines as tubes: the three
/// necks of the surface on the cell's low faces, a path along the cell's body diagonal (which
/// crosses the surface, so part of it is hidden), a polyline with a repeated point and one of
/// a single point (a ball).
fn lines_scene() -> Scene {
    let a = 4.12;
    let crystal = cscl();
    let cell = crystal.cell;
    let mut lines: Vec<Vec<[f64; 3]>> = (0..3).map(|axis| p_neck(a, [0.0; 3], axis, 48)).collect();
    lines.push((0..=8).map(|i| [a * i as f64 / 8.0; 3]).collect());
    let top = [a / 2.0, a / 2.0, a];
    lines.push(vec![top, top, [top[0] + 0.5, top[1], top[2]]]);
    lines.push(vec![[a, 0.0, a]]);
    Scene {
        lattice: Some(Lattice::new(crystal, [1; 3])),
        meshes: vec![MeshItem::cell_mesh(p_mesh(a, 12), cell, [0.0; 3])],
        lines: vec![Polylines::new(lines, 0.06)],
        style: Style {
            depth_cue: DepthCue::None,
            radius_scale: 0.3,
            ..Style::default()
        },
    }
}

// ---------------------------------------------------------------------------------------------
// Comparing images.

struct Diff {
    rms: f64,
    max: u8,
    /// Fraction of pixels with a channel more than 8 levels off.
    over8: f64,
    first: Option<(u32, u32, [u8; 4], [u8; 4])>,
}

fn diff(a: &Image, b: &Image) -> Diff {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (mut sum, mut max, mut over, mut first) = (0.0, 0u8, 0usize, None);
    for y in 0..a.height {
        for x in 0..a.width {
            let (p, q) = (a.pixel(x, y), b.pixel(x, y));
            let d = (0..4).map(|k| p[k].abs_diff(q[k])).max().unwrap();
            for k in 0..4 {
                sum += (p[k] as f64 - q[k] as f64).powi(2);
            }
            max = max.max(d);
            if d > 8 {
                over += 1;
                first.get_or_insert((x, y, p, q));
            }
        }
    }
    let n = (a.width * a.height) as f64;
    Diff {
        rms: (sum / (4.0 * n)).sqrt(),
        max,
        over8: over as f64 / n,
        first,
    }
}

/// Renders `scene` both ways a lattice is drawn (the lattice walk and instances) and holds
/// each against the CPU reference.
fn assert_matches_reference(r: &mut Renderer, scene: &Scene, camera: &Camera, settings: &RenderSettings, name: &str) {
    let gpu_scene = r.upload(scene).unwrap();
    for (draw, path) in [(LatticeDraw::Walk, "walk"), (LatticeDraw::Instanced, "instanced")] {
        let settings = RenderSettings {
            lattice: draw,
            ..*settings
        };
        // The reference takes the antialiasing the device gave (MSAA becomes supersampling on
        // GL), and draws the lattice as asked (its samples' depths follow the path).
        let cpu = reference::ray_cast(
            scene,
            camera,
            &RenderSettings {
                antialias: r.antialias(settings.antialias),
                ..settings
            },
        );
        let (gpu, t) = r.render(&gpu_scene, camera, &settings).unwrap();
        // Only the walk draws a traced surface: such a lattice is walked however asked.
        let walked = scene
            .lattice
            .as_ref()
            .is_some_and(|l| draw == LatticeDraw::Walk || l.surface.is_some());
        assert_eq!(t.lattice_walk, walked, "{name}: which path drew");
        let name = format!("{name}_{path}");
        save(&cpu, &format!("{name}_cpu"));
        save(&gpu, &format!("{name}_gpu"));
        save(&difference(&gpu, &cpu), &format!("{name}_diff"));
        let d = diff(&gpu, &cpu);
        eprintln!(
            "{name}: rms {:.3}, max {}, {:.3}% over 8 levels",
            d.rms,
            d.max,
            100.0 * d.over8
        );
        assert!(
            d.rms <= 2.0 && d.over8 <= 0.01,
            "{name}: GPU and CPU differ: rms {:.3} (bound 2), {:.2}% of pixels over 8 levels (bound 1%), max {}; \
             first at {:?}",
            d.rms,
            100.0 * d.over8,
            d.max,
            d.first
        );
        assert!(distinct_colors(&gpu) > 50, "{name}: the image is nearly blank");
    }
}

/// |a − b| × 8 per channel, on white where equal.
fn difference(a: &Image, b: &Image) -> Image {
    let rgba = a
        .rgba
        .chunks_exact(4)
        .zip(b.rgba.chunks_exact(4))
        .flat_map(|(p, q)| {
            let d = (0..4).map(|k| p[k].abs_diff(q[k])).max().unwrap();
            let v = 255u8.saturating_sub(d.saturating_mul(8));
            [255, v, v, 255]
        })
        .collect();
    Image {
        width: a.width,
        height: a.height,
        rgba,
        opaque: true,
    }
}

fn distinct_colors(img: &Image) -> usize {
    let mut set: Vec<[u8; 4]> = img.rgba.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect();
    set.sort_unstable();
    set.dedup();
    set.len()
}

/// Pixels whose colour is near `target` (sRGB bytes), shaded darker or lighter: the hue
/// direction must match.
fn count_like(img: &Image, target: [u8; 3]) -> usize {
    let t = target.map(|x| x as f64);
    let tn = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    img.rgba
        .chunks_exact(4)
        .filter(|p| {
            let c = [p[0] as f64, p[1] as f64, p[2] as f64];
            let cn = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            cn > 20.0 && (c[0] * t[0] + c[1] * t[1] + c[2] * t[2]) / (cn * tn) > 0.97
        })
        .count()
}

// ---------------------------------------------------------------------------------------------
// GPU against the CPU reference.

#[test]
fn gpu_matches_the_cpu_reference_in_perspective() {
    let mut r = renderer_or_skip!();
    let scene = small_scene(5);
    let settings = RenderSettings::new(320, 180);
    let camera = scene
        .camera(
            &View::parse("4 3 2").unwrap(),
            Projection::Perspective { fov_y: 35.0 },
            320,
            180,
        )
        .unwrap();
    assert_matches_reference(&mut r, &scene, &camera, &settings, "reference_perspective");
}

#[test]
fn gpu_matches_the_cpu_reference_orthographic_on_a_transparent_background() {
    let mut r = renderer_or_skip!();
    let scene = small_scene(4);
    let settings = RenderSettings {
        background: Background::Transparent,
        ..RenderSettings::new(256, 200)
    };
    let camera = scene
        .camera(&View::parse("1 -2 1").unwrap(), Projection::Orthographic, 256, 200)
        .unwrap();
    assert_matches_reference(&mut r, &scene, &camera, &settings, "reference_orthographic");
}

#[test]
fn gpu_matches_the_cpu_reference_without_antialiasing_and_supersampled() {
    let mut r = renderer_or_skip!();
    let scene = small_scene(3);
    for (aa, name) in [
        (Antialias::Off, "reference_no_aa"),
        (Antialias::Supersample2, "reference_ss2"),
    ] {
        let settings = RenderSettings {
            antialias: aa,
            ..RenderSettings::new(200, 150)
        };
        let camera = scene
            .camera(
                &View::parse("110").unwrap(),
                Projection::Perspective { fov_y: 30.0 },
                200,
                150,
            )
            .unwrap();
        assert_matches_reference(&mut r, &scene, &camera, &settings, name);
    }
}

#[test]
fn a_transparent_mesh_blends_like_the_reference() {
    let mut r = renderer_or_skip!();
    let mut scene = small_scene(2);
    scene.meshes[0].opacity = 0.5;
    scene.meshes[0].origin = [0.0; 3];
    let settings = RenderSettings::new(200, 200);
    let camera = scene
        .camera(&View::parse("3 2 1").unwrap(), Projection::Orthographic, 200, 200)
        .unwrap();
    assert_matches_reference(&mut r, &scene, &camera, &settings, "reference_transparent_mesh");
}

/// A random crystal: an oblique cell (angles 60–120°) with one to three sites of random
/// species at random places.
fn oblique_crystal(rng: &mut common::Rng) -> Crystal {
    let a = rng.range(3.0, 5.0);
    let b = [rng.range(-1.5, 1.5), rng.range(3.0, 5.0), 0.0];
    let c = [rng.range(-1.5, 1.5), rng.range(-1.5, 1.5), rng.range(3.0, 5.0)];
    let mut crystal = Crystal::orthorhombic([a, 1.0, 1.0]);
    crystal.cell = [[a, 0.0, 0.0], b, c];
    for _ in 0..rng.int(1, 3) {
        let species = ["Na", "Cl", "Si", "O", "Cs"][rng.int(0, 4) as usize];
        crystal.push(species, [0; 3].map(|_| rng.range(0.0, 0.999)));
    }
    crystal
}

#[test]
fn the_lattice_walk_draws_what_the_instances_draw() {
    let mut r = renderer_or_skip!();
    let s = common::seed();
    let mut rng = common::Rng(s);
    for case in 0..6 {
        let crystal = if case % 3 == 0 {
            cscl()
        } else {
            oblique_crystal(&mut rng)
        };
        let reps = [0; 3].map(|_| rng.int(2, 9) as u32);
        let mut lattice = Lattice::new(crystal.clone(), reps);
        if case % 2 == 1 {
            lattice.bonds = neighbours(&crystal, rng.range(3.0, 4.5));
        }
        let bonded = !lattice.bonds.is_empty();
        let scene = Scene {
            lattice: Some(lattice),
            meshes: Vec::new(),
            lines: Vec::new(),
            style: Style {
                depth_cue: if case % 2 == 0 {
                    Style::default().depth_cue
                } else {
                    DepthCue::None
                },
                bond_radius: rng.range(0.2, 0.45),
                ..Style::default()
            },
        };
        let (view_text, projection, w, h) = random_view(&mut rng);
        let camera = scene
            .camera(&View::parse(&view_text).unwrap(), projection, w, h)
            .unwrap();
        let what = format!(
            "case {case} (CAND_TEST_SEED={s}): {} sites, {} bonds of radius {:.2}, {reps:?} cells, view \
             {view_text}, {projection:?}, {w}×{h}",
            crystal.sites.len(),
            scene.lattice.as_ref().unwrap().bonds.len(),
            scene.style.bond_radius
        );
        eprintln!("{what}");
        // Both paths against the reference (the depth cue aside).
        let mut plain = scene.clone();
        plain.style.depth_cue = DepthCue::None;
        // The walk (what Auto draws) to the reference's usual bound; the instances, whose
        // impostors of spheres that overlap (random sites can nearly coincide) may order
        // differently in f32, and whose 4× coverage of bonds a pixel or two thin differs
        // between f32 and f64, to a looser one.
        let plain_gpu = r.upload(&plain).unwrap();
        for (draw, bound) in [(LatticeDraw::Auto, (2.0, 0.01)), (LatticeDraw::Instanced, (3.0, 0.03))] {
            let settings = RenderSettings {
                lattice: draw,
                ..RenderSettings::new(w, h)
            };
            let cpu = reference::ray_cast(&plain, &camera, &settings);
            let (image, t) = r.render(&plain_gpu, &camera, &settings).unwrap();
            assert_eq!(t.lattice_walk, draw == LatticeDraw::Auto, "{what}: which path drew");
            save(
                &difference(&image, &cpu),
                &format!("walk_{case}_{draw:?}_reference_diff"),
            );
            let d = diff(&image, &cpu);
            eprintln!(
                "{what}, {draw:?}: rms {:.3}, {:.3}% over 8 levels",
                d.rms,
                100.0 * d.over8
            );
            assert!(
                d.rms <= bound.0 && d.over8 <= bound.1,
                "{what}, {draw:?}: against the reference: rms {:.3} (bound {}), {:.2}% over 8 levels (bound {}%), \
                 first at {:?}",
                d.rms,
                bound.0,
                100.0 * d.over8,
                100.0 * bound.1,
                d.first
            );
        }
        // With the depth cue, the walk against the instances (to the instances' bound), for
        // lattices without bonds: where bonds meet atoms the two differ by design under 4×
        // MSAA (each sample's own depth in the walk, the shaded point's for an impostor; each
        // matches its own reference above), and even one sample per pixel picks between a
        // bond and its atom by the depth buffer's precision in perspective.
        if bonded {
            continue;
        }
        let gpu_scene = r.upload(&scene).unwrap();
        let mut images = Vec::new();
        for draw in [LatticeDraw::Walk, LatticeDraw::Instanced] {
            let settings = RenderSettings {
                lattice: draw,
                cull: false,
                ..RenderSettings::new(w, h)
            };
            let (image, t) = r.render(&gpu_scene, &camera, &settings).unwrap();
            assert_eq!(t.lattice_walk, draw == LatticeDraw::Walk, "{what}: which path drew");
            images.push(image);
        }
        save(&images[0], &format!("walk_{case}"));
        save(&difference(&images[0], &images[1]), &format!("walk_{case}_diff"));
        let d = diff(&images[0], &images[1]);
        eprintln!(
            "{what}: walk against instances: rms {:.3}, {:.3}% over 8 levels",
            d.rms,
            100.0 * d.over8
        );
        assert!(distinct_colors(&images[0]) > 20, "{what}: the image is nearly blank");
        assert!(
            d.rms <= 3.0 && d.over8 <= 0.03,
            "{what}: the walk and the instances differ: rms {:.3} (bound 3), {:.2}% over 8 levels (bound 3%), \
             first at {:?}",
            d.rms,
            100.0 * d.over8,
            d.first
        );
    }
}

#[test]
fn a_traced_surface_in_a_cut_lattice_matches_the_reference() {
    let mut r = renderer_or_skip!();
    // The default scene's cut and P surface, then random surfaces through random boxes of
    // random lattices.
    let mut scene = render::default_scene_cut(4, &View::parse(render::DEFAULT_VIEW).unwrap()).unwrap();
    scene.style.depth_cue = DepthCue::None;
    let camera = render::default_camera(&scene, &View::parse(render::DEFAULT_VIEW).unwrap(), 240, 160).unwrap();
    assert_matches_reference(
        &mut r,
        &scene,
        &camera,
        &RenderSettings::new(240, 160),
        "traced_default",
    );
    let s = common::seed();
    let mut rng = common::Rng(s);
    for case in 0..3 {
        let crystal = if case == 0 { cscl() } else { oblique_crystal(&mut rng) };
        let reps = [0; 3].map(|_| rng.int(2, 5) as u32);
        let corner = |rng: &mut common::Rng| {
            let lo = reps.map(|n| rng.int(0, n as i64 - 1) as u32);
            let hi = [0, 1, 2].map(|a| rng.int(lo[a] as i64 + 1, reps[a] as i64) as u32);
            render::CellBox { lo, hi }
        };
        let name = ["P", "D", "G", "I-WP"][rng.int(0, 3) as usize];
        let (preset, n) = cand_gpu::model::presets::find(name).unwrap();
        let mut surface = preset.surface(n);
        surface.level = rng.range(-0.4, 0.4);
        let mut lattice = Lattice::new(crystal, reps);
        lattice.cut = Some(corner(&mut rng));
        lattice.surface = Some(render::TracedSurface {
            surface,
            cells: corner(&mut rng),
        });
        let scene = Scene {
            lattice: Some(lattice),
            meshes: Vec::new(),
            lines: Vec::new(),
            style: Style {
                depth_cue: DepthCue::None,
                ..Style::default()
            },
        };
        let view = ["4 3 2", "-1 2 1", "1 -1 -3"][case];
        let projection = if case == 1 {
            Projection::Orthographic
        } else {
            Projection::Perspective { fov_y: 30.0 }
        };
        let camera = scene.camera(&View::parse(view).unwrap(), projection, 200, 150).unwrap();
        let what = format!("traced_{case}_{}", name.replace('-', ""));
        eprintln!(
            "{what} (CAND_TEST_SEED={s}): {reps:?} cells, view {view}, {:?}",
            scene.lattice
        );
        assert_matches_reference(&mut r, &scene, &camera, &RenderSettings::new(200, 150), &what);
    }
}

#[test]
fn a_basis_that_reaches_over_many_cells_is_drawn_as_instances() {
    let mut r = renderer_or_skip!();
    let mut crystal = Crystal::orthorhombic([0.2; 3]);
    crystal.push("Cs", [0.0; 3]);
    let scene = Scene {
        lattice: Some(Lattice::new(crystal, [3; 3])),
        meshes: Vec::new(),
        lines: Vec::new(),
        style: Style::default(),
    };
    let camera = scene
        .camera(&View::parse("111").unwrap(), Projection::Orthographic, 64, 64)
        .unwrap();
    let gpu_scene = r.upload(&scene).unwrap();
    let (image, t) = r.render(&gpu_scene, &camera, &RenderSettings::new(64, 64)).unwrap();
    // Cs (2.44 Å covalent radius, half of it drawn) over cells of 0.2 Å reaches six cells each
    // way: 13³ cells hold each atom, over the walk's limit.
    assert!(!t.lattice_walk);
    assert!(t.to_string().contains("drawn as instances"), "{t}");
    assert!(distinct_colors(&image) > 20);
}

// ---------------------------------------------------------------------------------------------
// The default scene.

#[test]
fn the_default_scene_shows_both_species_and_the_surface() {
    let mut r = renderer_or_skip!();
    let view = View::parse(render::DEFAULT_VIEW).unwrap();
    for cells in [6, 80] {
        let start = Instant::now();
        let scene = render::default_scene(cells, Some(p_mesh(4.12, 12)), &view).unwrap();
        let gpu_scene = r.upload(&scene).unwrap();
        let camera = render::default_camera(&scene, &view, 320, 180).unwrap();
        let (img, t) = r.render(&gpu_scene, &camera, &RenderSettings::new(320, 180)).unwrap();
        let seconds = start.elapsed().as_secs_f64();
        let path = save(&img, &format!("default_{cells}_cells"));
        // By hue, since fog and occlusion shift the shades: Cs purple, Cl green, and the
        // surface's red and yellow (warm: red well above blue).
        let hue = |f: &dyn Fn(i32, i32, i32) -> bool| {
            img.rgba
                .chunks_exact(4)
                .filter(|p| f(p[0] as i32, p[1] as i32, p[2] as i32))
                .count()
        };
        let cs = hue(&|r, g, b| b > g + 40 && r > g + 15);
        let cl = hue(&|r, g, b| g > r + 40 && g > b + 40);
        let surface = hue(&|r, g, b| r > b + 60 && r > g - 40);
        let greener = hue(&|r, g, b| g > r && g > b);
        eprintln!(
            "default scene, {cells}³ cells at 320×180 in {seconds:.2} s ({}): {cs} Cs-like, {cl} Cl-like, {surface} surface, {greener} green-dominant pixels\n{t}",
            path.display()
        );
        assert_eq!(t.atoms_total, 2 * (cells as u64).pow(3));
        assert!(distinct_colors(&img) > 500, "{cells} cells: the image is nearly blank");
        assert!(cs > 300, "{cells} cells: {cs} Cs-coloured pixels");
        if cells == 6 {
            assert!(cl > 10, "Cl shows between the Cs: {cl} pixels");
            assert!(surface > 20, "the P surface shows: {surface} red or yellow pixels");
        } else {
            // At 80 cells a Cl is a fraction of a pixel here: its green shows mixed in.
            assert!(greener > 0 || cl > 0, "no trace of Cl");
            assert!(
                t.atoms_drawn < t.atoms_total / 4,
                "culling draws {} of {} atoms",
                t.atoms_drawn,
                t.atoms_total
            );
            assert!(seconds < 10.0, "80 cells took {seconds:.1} s");
        }
    }
}

#[test]
fn ten_million_atoms_render_in_bounded_memory() {
    let mut r = renderer_or_skip!();
    let view = View::parse(render::DEFAULT_VIEW).unwrap();
    let scene = render::default_scene(172, None, &view).unwrap();
    let gpu_scene = r.upload(&scene).unwrap();
    let camera = render::default_camera(&scene, &view, 320, 180).unwrap();
    let start = Instant::now();
    let (img, t) = r.render(&gpu_scene, &camera, &RenderSettings::new(320, 180)).unwrap();
    let peak = peak_rss();
    eprintln!(
        "{} atoms at 320×180 in {:.2} s, {} drawn; peak resident memory of the test process {} MB",
        t.atoms_total,
        start.elapsed().as_secs_f64(),
        t.atoms_drawn,
        peak >> 20
    );
    assert!(t.atoms_total > 10_000_000);
    assert!(distinct_colors(&img) > 100);
    assert!(peak < 8 << 30, "peak memory {} MB is over 8 GiB", peak >> 20);
}

/// Peak resident memory of this process, bytes (Linux; 0 elsewhere).
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

#[test]
fn culling_does_not_change_the_picture() {
    let mut r = renderer_or_skip!();
    let view = View::parse("4 3 2").unwrap();
    for (projection, view_text) in [
        (Projection::Perspective { fov_y: 30.0 }, "4 3 2"),
        (Projection::Orthographic, "001"),
        (Projection::Orthographic, "2 1 1"),
    ] {
        let scene = render::default_scene(16, None, &view).unwrap();
        let gpu_scene = r.upload(&scene).unwrap();
        let camera = scene
            .camera(&View::parse(view_text).unwrap(), projection, 240, 160)
            .unwrap();
        let instanced = RenderSettings {
            lattice: LatticeDraw::Instanced,
            ..RenderSettings::new(240, 160)
        };
        let (culled, t) = r.render(&gpu_scene, &camera, &instanced).unwrap();
        let all = RenderSettings {
            cull: false,
            ..instanced
        };
        let (full, _) = r.render(&gpu_scene, &camera, &all).unwrap();
        save(&culled, &format!("cull_{}", view_text.replace(' ', "_")));
        let d = diff(&culled, &full);
        eprintln!(
            "culling {view_text}: {} of {} atoms drawn, {} rounds; rms {:.4}",
            t.atoms_drawn, t.atoms_total, t.cull_rounds, d.rms
        );
        assert!(
            d.rms < 0.5 && d.over8 < 0.001,
            "{view_text}: culling changed the picture: rms {}, first {:?}",
            d.rms,
            d.first
        );
    }
}

/// A random view direction [uvw] (|u|, |v|, |w| ≤ 4, not all 0), projection and image size.
fn random_view(rng: &mut common::Rng) -> (String, Projection, u32, u32) {
    let dir = loop {
        let d = [0; 3].map(|_| rng.int(-4, 4));
        if d != [0; 3] {
            break d;
        }
    };
    let projection = if rng.int(0, 1) == 0 {
        Projection::Orthographic
    } else {
        Projection::Perspective {
            fov_y: rng.range(20.0, 50.0),
        }
    };
    let (w, h) = (rng.int(120, 260) as u32, rng.int(90, 200) as u32);
    (format!("{} {} {}", dir[0], dir[1], dir[2]), projection, w, h)
}

/// The renderer's engine in `form`, whatever the adapter's type.
fn renderer_in(r: &Renderer, form: KernelForm) -> Renderer {
    Renderer::new(&r.engine().with_kernel_form(form)).expect("the renderer's pipelines compile")
}

#[test]
fn both_culling_forms_draw_the_same_blocks_and_picture() {
    let r = renderer_or_skip!();
    let mut forms = KernelForm::ALL.map(|f| renderer_in(&r, f));
    drop(r);
    let s = common::seed();
    let mut rng = common::Rng(s);
    for case in 0..6 {
        let cells = rng.int(5, 18) as u32;
        let mut scene = if case % 2 == 0 {
            small_scene(cells)
        } else {
            render::default_scene(cells, None, &View::parse("111").unwrap()).unwrap()
        };
        if case == 3 {
            scene.lines = lines_scene().lines;
        }
        let (view_text, projection, w, h) = random_view(&mut rng);
        let camera = scene
            .camera(&View::parse(&view_text).unwrap(), projection, w, h)
            .unwrap();
        let what =
            format!("case {case} (CAND_TEST_SEED={s}): {cells}³ cells, view {view_text}, {projection:?}, {w}×{h}");
        let mut images = Vec::new();
        let instanced = RenderSettings {
            lattice: LatticeDraw::Instanced,
            ..RenderSettings::new(w, h)
        };
        for r in forms.iter_mut() {
            let gpu_scene = r.upload(&scene).unwrap();
            images.push(r.render(&gpu_scene, &camera, &instanced).unwrap());
        }
        let [(soft, ts), (hard, th)] = [images.remove(0), images.remove(0)];
        let gpu_scene = forms[1].upload(&scene).unwrap();
        let all = RenderSettings {
            cull: false,
            ..instanced
        };
        let (full, _) = forms[1].render(&gpu_scene, &camera, &all).unwrap();
        eprintln!(
            "{what}: software {} of {} atoms in {} rounds, hardware {} in {} passes",
            ts.atoms_drawn, ts.atoms_total, ts.cull_rounds, th.atoms_drawn, th.cull_rounds
        );
        save(&hard, &format!("cull_forms_{case}"));
        // The forms decide block for block alike: the same atoms drawn, the same picture.
        assert_eq!(th.atoms_drawn, ts.atoms_drawn, "{what}: atoms drawn");
        for (name, other) in [("the software form", &soft), ("no culling", &full)] {
            let d = diff(&hard, other);
            assert!(
                d.rms < 0.5 && d.over8 < 0.001,
                "{what}: the hardware form differs from {name}: rms {}, first {:?}",
                d.rms,
                d.first
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Drawing into the caller's texture.

/// The texels of `texture` (`bpp` bytes each), copied back by the test as an application would.
fn read_texture(engine: &Engine, texture: &wgpu::Texture, bpp: u32, aspect: wgpu::TextureAspect) -> Vec<u8> {
    let (w, h) = (texture.width(), texture.height());
    let pitch = (w * bpp).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let device = engine.device();
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test texture readback"),
        size: pitch as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(pitch),
                rows_per_image: Some(h),
            },
        },
        texture.size(),
    );
    engine.queue().submit([encoder.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("mapped"));
    device.poll(wgpu::PollType::wait_indefinitely()).expect("polled");
    let mapped = buffer.slice(..).get_mapped_range().expect("mapped range");
    let mut out = Vec::with_capacity((w * h * bpp) as usize);
    for row in mapped.chunks_exact(pitch as usize) {
        out.extend_from_slice(&row[..(w * bpp) as usize]);
    }
    drop(mapped);
    buffer.unmap();
    out
}

/// An IEEE half as f32.
fn half(bits: u16) -> f32 {
    let (sign, exp, frac) = ((bits >> 15) as u32, ((bits >> 10) & 31) as i32, (bits & 1023) as f32);
    let v = match exp {
        0 => frac * 2f32.powi(-24),
        31 => f32::INFINITY,
        e => (1.0 + frac / 1024.0) * 2f32.powi(e - 15),
    };
    if sign == 1 {
        -v
    } else {
        v
    }
}

/// The pixels of a caller's texture of `format` as the RGBA8 of an [`Image`].
fn as_rgba8(bytes: &[u8], format: wgpu::TextureFormat) -> Vec<u8> {
    use wgpu::TextureFormat as F;
    match format {
        F::Rgba8UnormSrgb | F::Rgba8Unorm => bytes.to_vec(),
        F::Bgra8UnormSrgb | F::Bgra8Unorm => bytes.chunks_exact(4).flat_map(|p| [p[2], p[1], p[0], p[3]]).collect(),
        // Linear light: encoded here as the sRGB target does.
        F::Rgba16Float => bytes
            .chunks_exact(8)
            .flat_map(|p| {
                let c = [0, 1, 2, 3].map(|k| half(u16::from_le_bytes([p[2 * k], p[2 * k + 1]])));
                [
                    render::linear_to_srgb8(c[0]),
                    render::linear_to_srgb8(c[1]),
                    render::linear_to_srgb8(c[2]),
                    (c[3].clamp(0.0, 1.0) * 255.0).round() as u8,
                ]
            })
            .collect(),
        f => panic!("no conversion for {f:?}"),
    }
}

#[test]
fn drawing_into_a_callers_texture_gives_the_read_back_image() {
    let r = renderer_or_skip!();
    let mut forms = KernelForm::ALL.map(|f| renderer_in(&r, f));
    drop(r);
    let s = common::seed();
    let mut rng = common::Rng(s);
    use wgpu::TextureFormat as F;
    let formats = [
        F::Rgba8UnormSrgb,
        F::Bgra8UnormSrgb,
        F::Rgba8Unorm,
        F::Bgra8Unorm,
        F::Rgba16Float,
    ];
    for case in 0..6 {
        let r = &mut forms[case % 2];
        let cells = rng.int(3, 12) as u32;
        let scene = if case % 3 == 0 {
            small_scene(cells.min(6))
        } else {
            // The default style's depth cue: the post pass reads the depth buffer.
            let mesh = (case % 3 == 1).then(|| p_mesh(4.12, 8));
            render::default_scene(cells, mesh, &View::parse("111").unwrap()).unwrap()
        };
        let (w, h) = (rng.int(64, 220) as u32, rng.int(48, 180) as u32);
        let view = ["111", "4 3 2", "0 0 1", "-1 2 3"][rng.int(0, 3) as usize];
        let camera = scene
            .camera(
                &View::parse(view).unwrap(),
                Projection::Perspective { fov_y: 30.0 },
                w,
                h,
            )
            .unwrap();
        let mut settings = RenderSettings::new(w, h);
        settings.antialias = [Antialias::Auto, Antialias::Off, Antialias::Supersample2][rng.int(0, 2) as usize];
        if rng.int(0, 3) == 0 {
            settings.background = Background::Transparent;
        }
        let format = formats[rng.int(0, formats.len() as i64 - 1) as usize];
        let own_depth = rng.int(0, 1) == 0;
        let what = format!(
            "case {case} (CAND_TEST_SEED={s}): {:?} form, {cells}³ cells, {w}×{h}, {:?} ({} samples), {format:?}, {} depth buffer",
            r.engine().kernel_config().form,
            settings.antialias,
            r.depth_target(&settings).1,
            if own_depth { "the caller's" } else { "the renderer's" }
        );
        let gpu_scene = r.upload(&scene).unwrap();
        let (want, _) = r.render(&gpu_scene, &camera, &settings).unwrap();
        let engine = r.engine().clone();
        let device = engine.device();
        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test target"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let ([dw, dh], samples) = r.depth_target(&settings);
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test depth"),
            size: wgpu::Extent3d {
                width: dw,
                height: dh,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format: Renderer::DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let (color_view, depth_view) = (
            color.create_view(&Default::default()),
            depth.create_view(&Default::default()),
        );
        let target = RenderTarget {
            view: &color_view,
            format,
            depth: own_depth.then_some(&depth_view),
        };
        r.render_to(&gpu_scene, &camera, &settings, target).unwrap();
        let bpp = if format == F::Rgba16Float { 8 } else { 4 };
        let got = Image {
            rgba: as_rgba8(&read_texture(&engine, &color, bpp, wgpu::TextureAspect::All), format),
            ..want.clone()
        };
        save(&got, &format!("target_{case}"));
        let d = diff(&got, &want);
        eprintln!("{what}: rms {:.4}, max {}", d.rms, d.max);
        if format.is_srgb() {
            assert_eq!(
                got.rgba, want.rgba,
                "{what}: the caller's texture differs from the image"
            );
        } else {
            // Encoded by the shader or here instead of by the target: a level at most.
            assert!(d.max <= 1, "{what}: rms {}, max {}, first {:?}", d.rms, d.max, d.first);
        }
        // Transparent meshes leave no depth; the probe needs a single-sample buffer.
        if own_depth && samples == 1 && scene.meshes.iter().all(|m| m.opacity >= 1.0) {
            // What the caller's depth buffer holds: a full-screen triangle just in front of
            // the far plane, depth-tested against it, shows where the scene is.
            let mask = depth_mask(&engine, &depth_view, [dw, dh]);
            let ss = dw / w;
            let bg = |x: u32, y: u32| {
                let p = want.pixel(x, y);
                settings.background == Background::Transparent && p[3] == 0 || p[..3] == [255, 255, 255]
            };
            // A pixel none of whose samples has depth shows the bare background, exactly; and
            // every pixel that shows the scene has a sample with depth.
            // And the background's pixels have a sample without depth (all but a few, which
            // the scene's colours might match).
            let (mut wrong, mut scene_px, mut bg_px, mut bg_near) = (0, 0, 0, 0);
            for y in 0..h {
                for x in 0..w {
                    let far = |k: u32| mask[((y * ss + k / ss) * dw + x * ss + k % ss) as usize] != 0;
                    let all_far = (0..ss * ss).all(far);
                    scene_px += usize::from(!all_far);
                    wrong += usize::from(all_far && !bg(x, y));
                    if bg(x, y) {
                        bg_px += 1;
                        bg_near += usize::from(!(0..ss * ss).any(far));
                    }
                }
            }
            assert!(scene_px > 0, "{what}: the caller's depth buffer holds no scene");
            assert_eq!(
                wrong, 0,
                "{what}: pixels of the scene without depth in the caller's buffer"
            );
            assert!(
                bg_near * 100 <= bg_px,
                "{what}: {bg_near} of {bg_px} background pixels have depth in the caller's buffer"
            );
        }
        // A target of the wrong size is refused before anything is drawn.
        let small = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test target, wrong size"),
            size: wgpu::Extent3d {
                width: w + 1,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let bad = RenderTarget {
            view: &small.create_view(&Default::default()),
            format,
            depth: None,
        };
        let err = r.render_to(&gpu_scene, &camera, &settings, bad).unwrap_err();
        assert!(matches!(err, RenderError::Target(_)), "{what}: {err}");
    }
}

/// Per pixel of `depth` (single-sample): 1 where a triangle at the depth just below 1 passes
/// the `Less` test against it (nothing nearer was drawn there), else 0.
fn depth_mask(engine: &Engine, depth: &wgpu::TextureView, [w, h]: [u32; 2]) -> Vec<u8> {
    let device = engine.device();
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("test depth probe"),
        source: wgpu::ShaderSource::Wgsl(
            "@vertex fn vs(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
                let uv = vec2<f32>(f32((v << 1u) & 2u), f32(v & 2u));
                return vec4<f32>(uv * 2.0 - 1.0, 0.99999994, 1.0);
            }
            @fragment fn fs() -> @location(0) vec4<f32> { return vec4<f32>(1.0); }"
                .into(),
        ),
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("test depth probe"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: Renderer::DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::TextureFormat::R8Unorm.into())],
        }),
        multiview_mask: None,
        cache: None,
    });
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("test depth probe target"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::R8Unorm,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut rp = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("test depth probe"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        rp.set_pipeline(&pipeline);
        rp.draw(0..3, 0..1);
    }
    engine.queue().submit([encoder.finish()]);
    read_texture(engine, &target, 1, wgpu::TextureAspect::All)
}

// ---------------------------------------------------------------------------------------------
// Framing.

#[test]
fn every_view_frames_the_whole_lattice() {
    let scene = render::default_scene(10, None, &View::parse("111").unwrap()).unwrap();
    let lattice = scene.lattice.as_ref().unwrap();
    let pad = scene.max_radius();
    let views = [
        "001", "010", "100", "110", "1-10", "-110", "111", "-1-1-1", "210", "4 3 2", "-1 1 0", "0 0 -1", "1 2 3",
    ];
    for projection in [Projection::Orthographic, Projection::Perspective { fov_y: 30.0 }] {
        for v in views {
            for (w, h) in [(1920, 1080), (300, 900)] {
                let camera = scene.camera(&View::parse(v).unwrap(), projection, w, h).unwrap();
                let aspect = w as f64 / h as f64;
                let mut extreme: f64 = 0.0;
                for c in lattice.corners() {
                    // Each corner, and the points of its atom's sphere along the axes.
                    let offsets = [
                        [0.0; 3],
                        [-pad, 0.0, 0.0],
                        [pad, 0.0, 0.0],
                        [0.0, -pad, 0.0],
                        [0.0, pad, 0.0],
                        [0.0, 0.0, -pad],
                        [0.0, 0.0, pad],
                    ];
                    for o in offsets {
                        let p = [0, 1, 2].map(|a| c[a] + o[a]);
                        let q = camera.project(p, aspect);
                        assert!(
                            q[0].abs() <= 1.0 && q[1].abs() <= 1.0,
                            "{v} {projection:?} {w}×{h}: corner {p:?} at {q:?}"
                        );
                        assert!(q[2] > 0.0 && q[2] < 1.0, "{v}: depth {q:?}");
                        extreme = extreme.max(q[0].abs()).max(q[1].abs());
                    }
                }
                assert!(
                    extreme > 0.85,
                    "{v} {projection:?}: the lattice fills only {extreme:.2} of the image"
                );
            }
        }
    }
}

#[test]
fn rendered_views_leave_a_background_border() {
    let mut r = renderer_or_skip!();
    let scene = render::default_scene(10, None, &View::parse("111").unwrap()).unwrap();
    let gpu_scene = r.upload(&scene).unwrap();
    for v in ["001", "110", "111", "-1 1 0", "4 3 2"] {
        for projection in [Projection::Orthographic, Projection::Perspective { fov_y: 30.0 }] {
            let camera = scene.camera(&View::parse(v).unwrap(), projection, 160, 90).unwrap();
            let (img, _) = r.render(&gpu_scene, &camera, &RenderSettings::new(160, 90)).unwrap();
            let touches = (0..160).any(|x| img.pixel(x, 0) != [255; 4] || img.pixel(x, 89) != [255; 4])
                || (0..90).any(|y| img.pixel(0, y) != [255; 4] || img.pixel(159, y) != [255; 4]);
            assert!(!touches, "{v} {projection:?}: the lattice touches the border");
            let drawn = img.rgba.chunks_exact(4).filter(|p| p[..3] != [255, 255, 255]).count();
            assert!(drawn > 160 * 90 / 5, "{v}: only {drawn} pixels drawn");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Sizes and tiles.

#[test]
fn bad_sizes_give_clear_errors() {
    let mut r = renderer_or_skip!();
    let scene = small_scene(2);
    let gpu_scene = r.upload(&scene).unwrap();
    let camera = scene
        .camera(&View::parse("111").unwrap(), Projection::Orthographic, 100, 100)
        .unwrap();
    for (w, h) in [(0, 100), (100, 0)] {
        let e = r.render(&gpu_scene, &camera, &RenderSettings::new(w, h)).unwrap_err();
        assert!(matches!(e, RenderError::EmptyImage { .. }), "{e}");
        assert!(e.to_string().contains("at least 1"), "{e}");
    }
    let e = r
        .render(&gpu_scene, &camera, &RenderSettings::new(100_000, 100_000))
        .unwrap_err();
    assert!(e.to_string().contains("over the limit"), "{e}");
    let limit = r.engine().limits().max_texture_dimension_2d;
    let e = r
        .render(
            &gpu_scene,
            &camera,
            &RenderSettings {
                tile: Some(limit + 1),
                ..RenderSettings::new(100, 100)
            },
        )
        .unwrap_err();
    assert!(
        e.to_string().contains(&format!("max_texture_dimension_2d is {limit}")),
        "{e}"
    );
    // Wider than the device allows: rendered in tiles.
    let wide = limit + 100;
    let (img, t) = r.render(&gpu_scene, &camera, &RenderSettings::new(wide, 8)).unwrap();
    assert!(
        img.width == wide && img.height == 8 && t.tiles >= 2,
        "{}×{} in {} tiles",
        img.width,
        img.height,
        t.tiles
    );
}

#[test]
fn tiles_match_one_large_render() {
    let mut r = renderer_or_skip!();
    let mut scene = small_scene(4);
    scene.style.depth_cue = Style::default().depth_cue;
    let gpu_scene = r.upload(&scene).unwrap();
    let camera = scene
        .camera(
            &View::parse("4 3 2").unwrap(),
            Projection::Perspective { fov_y: 30.0 },
            300,
            170,
        )
        .unwrap();
    let (whole, _) = r.render(&gpu_scene, &camera, &RenderSettings::new(300, 170)).unwrap();
    let (tiled, t) = r
        .render(
            &gpu_scene,
            &camera,
            &RenderSettings {
                tile: Some(96),
                ..RenderSettings::new(300, 170)
            },
        )
        .unwrap();
    save(&tiled, "tiled");
    assert!(t.tiles > 4, "{} tiles", t.tiles);
    let d = diff(&whole, &tiled);
    assert!(
        d.rms < 0.5 && d.over8 < 0.001,
        "tiles differ: rms {}, first {:?}",
        d.rms,
        d.first
    );
}

#[test]
fn a_surface_shows_its_two_sides_in_red_and_yellow() {
    let mut r = renderer_or_skip!();
    // Fig. 7's P surface over 2×2×2 cells: from outside both sides show, + red and − yellow.
    let cell = [[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 4.0]];
    let item = MeshItem {
        repeat: [2, 2, 2],
        clip: None,
        ..MeshItem::cell_mesh(p_mesh(4.0, 16), cell, [0.0; 3])
    };
    let scene = Scene {
        meshes: vec![item],
        ..Scene::default()
    };
    let gpu_scene = r.upload(&scene).unwrap();
    let camera = scene
        .camera(
            &View::parse("3 2 1").unwrap(),
            Projection::Perspective { fov_y: 30.0 },
            640,
            480,
        )
        .unwrap();
    let (img, _) = r.render(&gpu_scene, &camera, &RenderSettings::new(640, 480)).unwrap();
    save(&img, "surface_two_sided");
    let hue = |f: &dyn Fn(i32, i32, i32) -> bool| {
        img.rgba
            .chunks_exact(4)
            .filter(|p| f(p[0] as i32, p[1] as i32, p[2] as i32))
            .count()
    };
    let red = hue(&|r, g, b| r > g + 80 && r > b + 80);
    let yellow = hue(&|r, g, b| r > b + 80 && g > b + 60 && (r - g).abs() < 80);
    assert!(red > 5000 && yellow > 2000, "{red} red and {yellow} yellow pixels");
    // Flipping every normal swaps the colours.
    let mut flipped = scene.clone();
    for n in &mut flipped.meshes[0].mesh.normals {
        *n = n.map(|x| -x);
    }
    let gpu_flipped = r.upload(&flipped).unwrap();
    let (img2, _) = r.render(&gpu_flipped, &camera, &RenderSettings::new(640, 480)).unwrap();
    let red2 = img2
        .rgba
        .chunks_exact(4)
        .filter(|p| p[0] as i32 > p[1] as i32 + 80 && p[0] as i32 > p[2] as i32 + 80)
        .count();
    assert!(
        red2 < red / 2,
        "with flipped normals the red side turns yellow: {red} → {red2}"
    );
}

#[test]
fn style_overrides_change_colours_and_radii() {
    let mut r = renderer_or_skip!();
    let mut scene = small_scene(3);
    scene.meshes.clear();
    scene.lattice.as_mut().unwrap().bonds.clear();
    scene.style = scene
        .style
        .clone()
        .with_color("Cs", Color::hex(0x2060ff))
        .with_radius("Cl", 1.5);
    let gpu_scene = r.upload(&scene).unwrap();
    let camera = scene
        .camera(&View::parse("001").unwrap(), Projection::Orthographic, 160, 160)
        .unwrap();
    let (img, _) = r.render(&gpu_scene, &camera, &RenderSettings::new(160, 160)).unwrap();
    save(&img, "style_overrides");
    assert!(count_like(&img, [0x20, 0x60, 0xff]) > 100);
    assert_eq!(count_like(&img, [0x57, 0x17, 0x8f]), 0, "Cs keeps its override colour");
}

#[test]
fn lines_draw_as_tubes_like_the_reference() {
    let mut r = renderer_or_skip!();
    let scene = lines_scene();
    let (w, h) = (320, 240);
    for (name, projection) in [
        ("lines_perspective", Projection::Perspective { fov_y: 35.0 }),
        ("lines_ortho", Projection::Orthographic),
    ] {
        let camera = scene
            .camera(&View::parse("-4 -3 2").unwrap(), projection, w, h)
            .unwrap();
        let settings = RenderSettings::new(w, h);
        assert_matches_reference(&mut r, &scene, &camera, &settings, name);
        // The tubes show, in their colour: the necks in front of the surface and through it.
        let gpu_scene = r.upload(&scene).unwrap();
        let with = r.render(&gpu_scene, &camera, &settings).unwrap().0;
        let blue = Polylines::DEFAULT_COLOR.0.map(|c| (c * 255.0).round() as u8);
        let without = {
            let bare = Scene {
                lines: Vec::new(),
                ..scene.clone()
            };
            let g = r.upload(&bare).unwrap();
            r.render(&g, &camera, &settings).unwrap().0
        };
        let (n_with, n_without) = (count_like(&with, blue), count_like(&without, blue));
        eprintln!("{name}: {n_with} pixels like the tubes' colour, {n_without} without them");
        assert!(n_with > 400 && n_without < 20, "{name}: {n_with} and {n_without}");
    }
}

#[test]
fn where_primitives_meet_within_a_pixel_each_sample_sees_its_own_nearest() {
    // Overlapping spheres (Cs and Cl 1.2 Å apart, radii 1.22 and 0.51), and bonds thicker
    // than their atoms (0.6 Å from Cl of 0.51), so that bonds from one atom share their start:
    // intersection curves and bond ends run through most pixels at this size. The walk keeps
    // each sample's own depth there, the instances their impostors' one depth; each is held to
    // the reference's form of it.
    let mut r = renderer_or_skip!();
    let mut crystal = Crystal::orthorhombic([3.6, 3.9, 4.2]);
    crystal.push("Cs", [0.1, 0.2, 0.3]);
    crystal.push("Cl", [0.4, 0.2, 0.3]);
    for bond_radius in [0.0, 0.6] {
        let mut lattice = Lattice::new(crystal.clone(), [4, 3, 3]);
        if bond_radius > 0.0 {
            lattice.bonds = neighbours(&crystal, 3.0);
            assert!(!lattice.bonds.is_empty());
        }
        let scene = Scene {
            lattice: Some(lattice),
            meshes: Vec::new(),
            lines: Vec::new(),
            style: Style {
                depth_cue: DepthCue::None,
                bond_radius,
                ..Style::default()
            },
        };
        for (view, projection) in [
            ("3 -2 4", Projection::Orthographic),
            ("-2 3 -3", Projection::Perspective { fov_y: 35.0 }),
        ] {
            let camera = scene.camera(&View::parse(view).unwrap(), projection, 180, 140).unwrap();
            let name = format!("meeting_{bond_radius}_{}", view.replace(' ', "_"));
            assert_matches_reference(&mut r, &scene, &camera, &RenderSettings::new(180, 140), &name);
        }
    }
}

#[test]
fn bonds_from_a_cutoff_draw_cylinders_like_the_reference() {
    // Fig. 11's crystal (K and Cl on one P surface), bonds where K meets Cl at 2.47 Å, as
    // `cand-gpu render --bonds 2.6` finds them.
    let mut r = renderer_or_skip!();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fig11_tiled_p_crystal.toml");
    let model = cand_gpu::Model::load(&path).unwrap();
    let (crystal, _) = cand_gpu::atoms::build::crystal(&model, 32).unwrap();
    let bonds = render::bonds::lattice_bonds(&crystal, 2.6, 1 << 20).unwrap();
    assert!(!bonds.is_empty());
    // One cell: few atoms in front of the bonds.
    let mut lattice = Lattice::new(crystal, [1; 3]);
    lattice.bonds = bonds.clone();
    let mut scene = Scene {
        lattice: Some(lattice),
        meshes: Vec::new(),
        lines: Vec::new(),
        style: Style {
            // Small atoms, so few hide the bonds behind them.
            depth_cue: DepthCue::None,
            radius_scale: 0.25,
            bond_radius: 0.2,
            ..Style::default()
        },
    };
    let (w, h) = (240, 200);
    let settings = RenderSettings::new(w, h);
    let camera = scene
        .camera(&View::parse("4 3 2").unwrap(), Projection::Orthographic, w, h)
        .unwrap();
    assert_matches_reference(&mut r, &scene, &camera, &settings, "bonds_reference");
    let gpu_scene = r.upload(&scene).unwrap();
    let with = r.render(&gpu_scene, &camera, &settings).unwrap().0;
    scene.lattice.as_mut().unwrap().bonds.clear();
    let gpu_scene = r.upload(&scene).unwrap();
    let without = r.render(&gpu_scene, &camera, &settings).unwrap().0;
    save(&difference(&with, &without), "bonds_vs_none");
    // Where a bond's midpoint lies, the picture changed (unless something in front hides
    // it): three in four or more show.
    let c = scene.lattice.as_ref().unwrap().crystal.clone();
    let (mut inside, mut changed) = (0, 0);
    for b in &bonds {
        // A bond whose far end lies outside the lattice is not drawn.
        let far: [f64; 3] = [0, 1, 2].map(|a| c.sites[b.j].frac[a] + b.shift[a] as f64);
        if far.iter().any(|&m| !(0.0..1.0).contains(&m)) {
            continue;
        }
        let mid: [f64; 3] = [0, 1, 2].map(|a| (c.sites[b.i].frac[a] + far[a]) / 2.0);
        inside += 1;
        let p = camera.project(c.to_cartesian(mid), w as f64 / h as f64);
        let (x, y) = ((p[0] + 1.0) / 2.0 * w as f64, (1.0 - p[1]) / 2.0 * h as f64);
        if with.pixel(x as u32, y as u32) != without.pixel(x as u32, y as u32) {
            changed += 1;
        }
    }
    eprintln!("{changed} of {inside} bond midpoints changed the picture");
    assert!(
        inside > 0 && 4 * changed >= 3 * inside,
        "{changed} of {inside} bond midpoints changed the picture"
    );
}
