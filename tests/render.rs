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
    self, reference, Antialias, Background, Camera, Color, DepthCue, Image, Lattice, MeshItem, Polylines, Projection,
    RenderError, RenderSettings, Renderer, Scene, Style, SurfaceMesh, View,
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

fn assert_matches_reference(r: &mut Renderer, scene: &Scene, camera: &Camera, settings: &RenderSettings, name: &str) {
    let gpu_scene = r.upload(scene).unwrap();
    let (gpu, _) = r.render(&gpu_scene, camera, settings).unwrap();
    // The reference takes the antialiasing the device gave (MSAA becomes supersampling on GL).
    let cpu = reference::ray_cast(
        scene,
        camera,
        &RenderSettings {
            antialias: r.antialias(settings.antialias),
            ..*settings
        },
    );
    save(&gpu, &format!("{name}_gpu"));
    save(&cpu, &format!("{name}_cpu"));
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
        "{name}: GPU and CPU differ: rms {:.3} (bound 2), {:.2}% of pixels over 8 levels (bound 1%), max {}; first at {:?}",
        d.rms,
        100.0 * d.over8,
        d.max,
        d.first
    );
    assert!(distinct_colors(&gpu) > 50, "{name}: the image is nearly blank");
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
        let (culled, t) = r.render(&gpu_scene, &camera, &RenderSettings::new(240, 160)).unwrap();
        let all = RenderSettings {
            cull: false,
            ..RenderSettings::new(240, 160)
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
        let dir = loop {
            let d = [0; 3].map(|_| rng.int(-4, 4));
            if d != [0; 3] {
                break d;
            }
        };
        let view_text = format!("{} {} {}", dir[0], dir[1], dir[2]);
        let projection = if rng.int(0, 1) == 0 {
            Projection::Orthographic
        } else {
            Projection::Perspective {
                fov_y: rng.range(20.0, 50.0),
            }
        };
        let (w, h) = (rng.int(120, 260) as u32, rng.int(90, 200) as u32);
        let camera = scene
            .camera(&View::parse(&view_text).unwrap(), projection, w, h)
            .unwrap();
        let what =
            format!("case {case} (CAND_TEST_SEED={s}): {cells}³ cells, view {view_text}, {projection:?}, {w}×{h}");
        let mut images = Vec::new();
        for r in forms.iter_mut() {
            let gpu_scene = r.upload(&scene).unwrap();
            images.push(r.render(&gpu_scene, &camera, &RenderSettings::new(w, h)).unwrap());
        }
        let [(soft, ts), (hard, th)] = [images.remove(0), images.remove(0)];
        let gpu_scene = forms[1].upload(&scene).unwrap();
        let all = RenderSettings {
            cull: false,
            ..RenderSettings::new(w, h)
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
