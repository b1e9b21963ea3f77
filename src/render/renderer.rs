//! [`Renderer`]: pipelines made once, scenes uploaded once, images rendered from any camera.

use std::time::Instant;

use super::error::RenderError;
use glam::{DMat4, DVec3};

use super::geom::{frac_to_cart, normalize, reciprocal, v};
use super::output::{padded_row_bytes, unpad_into, Image};
use super::pipelines::{Layouts, Pipelines, COLOR_FORMAT, DEPTH_FORMAT, OUTPUT_FORMAT};
use super::plan::{self, Block, Face, Tile};
use super::scene::Scene;
use super::shaders::Variant;
use super::style::{Background, Color, DepthCue};
use super::timings::{ProgressFn, Reporter, Timings};
use super::uniforms;
use super::upload::{GpuScene, LatticeInfo};
use super::view::Camera;
use crate::gpu::readback::read_mapped;
use crate::gpu::{Engine, GpuError};

/// How edges are antialiased.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Antialias {
    /// 4× MSAA where the backend can write sample masks (Vulkan, Metal, DX12), else 2×2
    /// supersampling (OpenGL).
    #[default]
    Auto,
    /// 4× MSAA: triangle edges by coverage, sphere and cylinder outlines by testing each
    /// sample's ray in the impostor shader (as `Auto`: supersampling on OpenGL).
    Msaa4,
    /// Rendering at 2× width and height and averaging 2×2 pixels (4× the fragment work).
    Supersample2,
    /// One sample per pixel.
    Off,
}

/// What an image should be: size, background, antialiasing, tiling and culling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// What lies behind the scene.
    pub background: Background,
    /// How edges are smoothed.
    pub antialias: Antialias,
    /// The largest render target edge, pixels; `None` uses [`plan::DEFAULT_TILE`] (or the
    /// device's `max_texture_dimension_2d`, if smaller). Larger images render tile by tile.
    pub tile: Option<u32>,
    /// Skip lattice cells that occlusion queries show to be hidden (the picture is the
    /// same; off draws every atom).
    pub cull: bool,
}

impl RenderSettings {
    /// A `width` × `height` image on white, 4× MSAA, culled.
    pub fn new(width: u32, height: u32) -> Self {
        RenderSettings {
            width,
            height,
            background: Background::Color(Color([1.0, 1.0, 1.0])),
            antialias: Antialias::Auto,
            tile: None,
            cull: true,
        }
    }
}

/// The largest radius of the occlusion neighbourhood, output pixels; also the guard band
/// around tiles.
pub const AO_MAX_PIXELS: u32 = 16;
/// The most instances in one draw call.
pub const MAX_INSTANCES_PER_DRAW: u64 = 1 << 22;
/// The most occlusion queries in one pass (wgpu's limit on a query set).
pub const MAX_QUERIES: u32 = 4096;

/// The offscreen renderer: no window, no display server.
///
/// Make one per device ([`Renderer::new`] compiles the pipelines), upload each scene once
/// ([`Renderer::upload`]), then render it from any number of cameras ([`Renderer::render`]);
/// render targets and buffers are kept between calls of the same size.
///
/// ```no_run
/// use cand_gpu::gpu::{Engine, EngineOptions};
/// use cand_gpu::render::{Projection, RenderSettings, Renderer, Scene, SurfaceMesh, MeshItem, View};
/// let engine = Engine::new(&EngineOptions::from_env())?;
/// let mut renderer = Renderer::new(&engine)?;
/// let scene = Scene { meshes: vec![MeshItem::new(SurfaceMesh::sphere([0.0; 3], 1.0, 32))], ..Scene::default() };
/// let gpu_scene = renderer.upload(&scene)?;
/// let camera = scene.camera(&View::parse("111")?, Projection::Perspective { fov_y: 30.0 }, 640, 480)?;
/// let (image, timings) = renderer.render(&gpu_scene, &camera, &RenderSettings::new(640, 480))?;
/// image.save_png(std::path::Path::new("sphere.png"))?;
/// println!("{timings}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Renderer {
    engine: Engine,
    layouts: Layouts,
    pipelines: Vec<Pipelines>,
    conservative_depth: bool,
    targets: Option<Targets>,
    blocks: Option<wgpu::Buffer>,
    block_stride: u64,
    queries: Queries,
    post: wgpu::Buffer,
    progress: Option<ProgressFn>,
}

/// Render targets for one tile size.
struct Targets {
    key: (u32, u32, Variant),
    msaa: Option<wgpu::TextureView>,
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

struct Queries {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    staging: wgpu::Buffer,
}

/// One draw (or query) in a pass: the block of cells and its uniform.
struct Item {
    block: Block,
    uniform: uniforms::Block,
}

impl Renderer {
    /// Compiles the pipelines for 4× MSAA on `engine`'s device (other antialiasing modes
    /// compile on first use).
    ///
    /// # Errors
    /// Device errors as [`RenderError::Gpu`].
    pub fn new(engine: &Engine) -> Result<Renderer, RenderError> {
        let device = engine.device();
        let layouts = Layouts::new(device);
        let block_stride = (std::mem::size_of::<uniforms::Block>() as u64)
            .next_multiple_of(engine.limits().min_uniform_buffer_offset_alignment as u64);
        let query_bytes = MAX_QUERIES as u64 * 8;
        let (queries, post) = engine
            .inner
            .scoped("creating the renderer's buffers", query_bytes, || {
                let queries = Queries {
                    set: device.create_query_set(&wgpu::QuerySetDescriptor {
                        label: Some("cand-gpu render occlusion queries"),
                        ty: wgpu::QueryType::Occlusion,
                        count: MAX_QUERIES,
                    }),
                    resolve: device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("cand-gpu render occlusion results"),
                        size: query_bytes,
                        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                        mapped_at_creation: false,
                    }),
                    staging: device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("cand-gpu render occlusion readback"),
                        size: query_bytes,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }),
                };
                let post = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("cand-gpu render post uniforms"),
                    size: std::mem::size_of::<uniforms::Post>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                (queries, post)
            })?;
        let mut r = Renderer {
            engine: engine.clone(),
            layouts,
            pipelines: Vec::new(),
            conservative_depth: device.features().contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST),
            targets: None,
            blocks: None,
            block_stride,
            queries,
            post,
            progress: None,
        };
        r.pipelines_for(r.variant(Antialias::Auto))?;
        Ok(r)
    }

    /// Calls `f` with progress of stages that run for over a second.
    pub fn set_progress(&mut self, f: impl FnMut(&super::Progress) + Send + 'static) {
        self.progress = Some(Box::new(f));
    }

    /// The engine this renderer draws with.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Uploads `scene` (its basis, bonds and meshes; nothing per atom).
    ///
    /// # Errors
    /// [`RenderError::Mesh`] or [`RenderError::Lattice`] for a malformed scene, device
    /// errors as [`RenderError::Gpu`].
    pub fn upload(&self, scene: &Scene) -> Result<GpuScene, RenderError> {
        GpuScene::new(&self.engine, scene)
    }

    /// The antialiasing `requested` gets on this device: [`Antialias::Msaa4`],
    /// [`Antialias::Supersample2`] or [`Antialias::Off`].
    pub fn antialias(&self, requested: Antialias) -> Antialias {
        match self.variant(requested) {
            Variant { samples: 4, .. } => Antialias::Msaa4,
            Variant { ss: 2, .. } => Antialias::Supersample2,
            _ => Antialias::Off,
        }
    }

    fn variant(&self, aa: Antialias) -> Variant {
        // Impostor outlines need the fragment's sample mask, which wgpu's GL backend
        // mistranslates (naga 30 writes a uint to gl_SampleMask); there MSAA becomes
        // supersampling.
        let msaa = self.engine.adapter_info().backend != wgpu::Backend::Gl;
        let (samples, ss) = match aa {
            Antialias::Auto | Antialias::Msaa4 if msaa => (4, 1),
            Antialias::Auto | Antialias::Msaa4 | Antialias::Supersample2 => (1, 2),
            Antialias::Off => (1, 1),
        };
        Variant {
            samples,
            ss,
            conservative_depth: self.conservative_depth,
        }
    }

    fn pipelines_for(&mut self, variant: Variant) -> Result<usize, RenderError> {
        if let Some(i) = self.pipelines.iter().position(|p| p.variant == variant) {
            return Ok(i);
        }
        self.pipelines
            .push(Pipelines::new(&self.engine, &self.layouts, variant)?);
        Ok(self.pipelines.len() - 1)
    }

    /// Renders `scene` as `camera` sees it.
    ///
    /// # Errors
    /// [`RenderError::EmptyImage`] for a zero size, [`RenderError::ImageTooLarge`] over
    /// [`plan::MAX_PIXELS`], [`RenderError::TileSize`] for a tile the device cannot render,
    /// device errors as [`RenderError::Gpu`].
    pub fn render(
        &mut self,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<(Image, Timings), RenderError> {
        let mut t = Timings {
            adapter: self.engine.adapter_info().name.clone(),
            ..Timings::default()
        };
        t.atoms_total = scene.atoms();
        let variant = self.variant(settings.antialias);
        let p = t.time("pipelines", || self.pipelines_for(variant))?;
        let start = Instant::now();
        let guard = if matches!(scene.depth_cue, DepthCue::Ssao { .. }) {
            AO_MAX_PIXELS
        } else {
            0
        };
        let limit = self.engine.limits().max_texture_dimension_2d;
        let tiles = plan::tiles(settings.width, settings.height, limit, settings.tile, variant.ss, guard)?;
        let mut image = Image {
            width: settings.width,
            height: settings.height,
            rgba: vec![0; settings.width as usize * settings.height as usize * 4],
            opaque: !matches!(settings.background, Background::Transparent),
        };
        t.add("plan", start.elapsed());
        let mut sink = self.progress.take();
        let mut report = Reporter::new(sink.as_mut(), "render tiles");
        let n = tiles.tiles.len() as u64;
        let mut result = Ok(());
        for (i, tile) in tiles.tiles.iter().enumerate() {
            result = self.render_tile(p, scene, camera, settings, tile, &mut image, &mut t);
            if result.is_err() {
                break;
            }
            report.tick(i as u64 + 1, n);
        }
        report.finish(n);
        self.progress = sink;
        result?;
        t.tiles = n as u32;
        Ok((image, t))
    }

    fn targets(&mut self, w: u32, h: u32, variant: Variant) -> Result<(), GpuError> {
        if self.targets.as_ref().is_some_and(|t| t.key == (w, h, variant)) {
            return Ok(());
        }
        self.targets = None;
        let device = self.engine.device();
        let (rw, rh) = (w * variant.ss, h * variant.ss);
        let bytes = rw as u64 * rh as u64 * (4 + 4) * variant.samples as u64;
        let view = |t: &wgpu::Texture, label| {
            t.create_view(&wgpu::TextureViewDescriptor {
                label: Some(label),
                ..Default::default()
            })
        };
        let targets = self.engine.inner.scoped("allocating render targets", bytes, || {
            let texture = |label, width, height, samples, format, usage| {
                device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: samples,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
            };
            let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
            let sampled = attach | wgpu::TextureUsages::TEXTURE_BINDING;
            let msaa = (variant.samples > 1).then(|| {
                let t = texture(
                    "cand-gpu render colour (multisampled)",
                    rw,
                    rh,
                    variant.samples,
                    COLOR_FORMAT,
                    attach,
                );
                view(&t, "cand-gpu render colour view (multisampled)")
            });
            let color = texture("cand-gpu render colour", rw, rh, 1, COLOR_FORMAT, sampled);
            let color = view(&color, "cand-gpu render colour view");
            let depth = texture("cand-gpu render depth", rw, rh, variant.samples, DEPTH_FORMAT, sampled);
            let depth = view(&depth, "cand-gpu render depth view");
            let output_usage = attach | wgpu::TextureUsages::COPY_SRC;
            let output = texture("cand-gpu render output", w, h, 1, OUTPUT_FORMAT, output_usage);
            let output_view = view(&output, "cand-gpu render output view");
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu render framebuffer readback"),
                size: padded_row_bytes(w) as u64 * h as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            Targets {
                key: (w, h, variant),
                msaa,
                color,
                depth,
                output,
                output_view,
                readback,
            }
        })?;
        self.targets = Some(targets);
        Ok(())
    }

    /// The block uniform buffer, grown to hold `n` entries.
    fn block_buffer(&mut self, n: usize) -> Result<wgpu::Buffer, GpuError> {
        let need = self.block_stride * n.max(1) as u64;
        if let Some(b) = self.blocks.as_ref().filter(|b| b.size() >= need) {
            return Ok(b.clone());
        }
        let size = need.next_power_of_two().max(self.block_stride * 64);
        let device = self.engine.device();
        let b = self.engine.inner.scoped("allocating draw uniforms", size, || {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu render block uniforms"),
                size,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        self.blocks = Some(b.clone());
        Ok(b)
    }

    fn bind_group(&self, scene: &GpuScene, blocks: &wgpu::Buffer) -> wgpu::BindGroup {
        fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        fn sized(binding: u32, buffer: &wgpu::Buffer, size: usize) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(size as u64),
                }),
            }
        }
        self.engine.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cand-gpu render geometry bind group"),
            layout: &self.layouts.geometry,
            entries: &[
                whole(0, &scene.frame),
                sized(1, blocks, std::mem::size_of::<uniforms::Block>()),
                whole(2, &scene.sites),
                whole(3, &scene.bonds),
                sized(4, &scene.mesh_params, std::mem::size_of::<uniforms::Mesh>()),
            ],
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn render_tile(
        &mut self,
        p: usize,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        tile: &Tile,
        image: &mut Image,
        t: &mut Timings,
    ) -> Result<(), RenderError> {
        let start = Instant::now();
        let variant = self.pipelines[p].variant;
        self.targets(tile.rw, tile.rh, variant)?;
        let ss = variant.ss;
        let frame = frame_uniform(scene, camera, settings, tile, ss);
        let queue = self.engine.queue();
        queue.write_buffer(&scene.frame, 0, bytemuck::bytes_of(&frame));
        write_mesh_uniforms(queue, scene, camera, false);
        // The geometry targets hold sRGB-encoded values (see COLOR_FORMAT).
        let background = match settings.background {
            Background::Color(Color([r, g, b])) => wgpu::Color {
                r: r as f64,
                g: g as f64,
                b: b as f64,
                a: 1.0,
            },
            Background::Transparent => wgpu::Color::TRANSPARENT,
        };
        let cull = Culling::new(scene.lattice.as_ref(), camera, settings.cull);
        t.add("plan", start.elapsed());

        // Geometry passes: the outer layer, then every deeper layer's visible blocks, until
        // the box of what is left is hidden.
        let start = Instant::now();
        let mut draws = cull.first_layer();
        let mut pass = 0;
        let mut first = true;
        let mut sink = self.progress.take();
        let mut report = Reporter::new(sink.as_mut(), "draw layers");
        let layers = cull.layers() as u64;
        let outcome = loop {
            let (queries, untested) = cull.queries_after(pass);
            t.atoms_drawn += draws.iter().map(|b| b.cells() * cull.sites as u64).sum::<u64>();
            let results = match self.geometry_pass(p, scene, &cull, &draws, &queries, first, background) {
                Ok(r) => r,
                Err(e) => break Err(e),
            };
            first = false;
            report.tick(pass as u64 + 1, layers);
            if queries.is_empty() {
                break Ok(());
            }
            t.cull_rounds += 1;
            // Query 0 is the box of every cell not yet drawn.
            if results[0] == 0 {
                break Ok(());
            }
            draws = queries[1..]
                .iter()
                .zip(&results[1..])
                .filter(|(_, &r)| r > 0)
                .map(|(b, _)| *b)
                .collect();
            draws.extend(untested);
            pass += 1;
        };
        report.finish(layers);
        self.progress = sink;
        outcome?;
        self.final_pass(p, scene, camera)?;
        // Waiting here keeps the draw's time in "draw" when there was no final pass to wait for.
        self.engine.inner.wait("drawing", None)?;
        t.add("draw", start.elapsed());

        let start = Instant::now();
        self.post_pass(p, scene, camera, settings, tile, ss)?;
        t.add("post", start.elapsed());

        let start = Instant::now();
        self.read_tile(tile, image)?;
        t.add("readback", start.elapsed());
        Ok(())
    }

    /// One geometry pass: opaque meshes (first pass only), the atoms and bonds of `draws`,
    /// then occlusion boxes for `queries`; returns the samples that passed per query.
    #[allow(clippy::too_many_arguments)]
    fn geometry_pass(
        &mut self,
        p: usize,
        scene: &GpuScene,
        cull: &Culling,
        draws: &[Block],
        queries: &[Block],
        first: bool,
        background: wgpu::Color,
    ) -> Result<Vec<u64>, RenderError> {
        let items: Vec<Item> = draws
            .iter()
            .map(|&b| Item {
                block: b,
                uniform: cull.uniform(b),
            })
            .chain(queries.iter().map(|&b| Item {
                block: b,
                uniform: cull.uniform(b),
            }))
            .collect();
        let blocks = self.block_buffer(items.len())?;
        let stride = self.block_stride as usize;
        let mut bytes = vec![0u8; stride * items.len().max(1)];
        for (i, it) in items.iter().enumerate() {
            bytes[i * stride..i * stride + std::mem::size_of::<uniforms::Block>()]
                .copy_from_slice(bytemuck::bytes_of(&it.uniform));
        }
        let bind = self.bind_group(scene, &blocks);
        let pipes = &self.pipelines[p];
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        let inner = &self.engine.inner;
        let nq = queries.len() as u32;
        let what = format!(
            "drawing {} blocks of cells and {} occlusion boxes",
            draws.len(),
            queries.len()
        );
        let submission = inner.scoped(&what, bytes.len() as u64, || {
            inner.queue.write_buffer(&blocks, 0, &bytes);
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu render geometry"),
            });
            {
                let mut rp = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("cand-gpu render geometry pass"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: targets.msaa.as_ref().unwrap_or(&targets.color),
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: if first {
                                wgpu::LoadOp::Clear(background)
                            } else {
                                wgpu::LoadOp::Load
                            },
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &targets.depth,
                        depth_ops: Some(wgpu::Operations {
                            load: if first {
                                wgpu::LoadOp::Clear(1.0)
                            } else {
                                wgpu::LoadOp::Load
                            },
                            store: wgpu::StoreOp::Store,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: (nq > 0).then_some(&self.queries.set),
                    multiview_mask: None,
                });
                if first {
                    rp.set_pipeline(&pipes.mesh_opaque);
                    for m in scene.meshes.iter().filter(|m| m.item.opacity >= 1.0) {
                        draw_mesh(&mut rp, &bind, scene, m);
                    }
                }
                let offset = |i: usize| (i * stride) as u32;
                let mesh0 = 0u32;
                if cull.sites > 0 {
                    rp.set_pipeline(&pipes.atoms);
                    for (i, it) in items[..draws.len()].iter().enumerate() {
                        rp.set_bind_group(0, &bind, &[offset(i), mesh0]);
                        rp.draw(0..4, 0..(it.block.cells() * cull.sites as u64) as u32);
                    }
                }
                if cull.bonds > 0 {
                    rp.set_pipeline(&pipes.bonds);
                    for (i, it) in items[..draws.len()].iter().enumerate() {
                        rp.set_bind_group(0, &bind, &[offset(i), mesh0]);
                        rp.draw(0..36, 0..(it.block.cells() * cull.bonds as u64) as u32);
                    }
                }
                if nq > 0 {
                    rp.set_pipeline(&pipes.cull);
                    for q in 0..queries.len() {
                        rp.set_bind_group(0, &bind, &[offset(draws.len() + q), mesh0]);
                        rp.begin_occlusion_query(q as u32);
                        rp.draw(0..36, 0..1);
                        rp.end_occlusion_query();
                    }
                }
            }
            if nq > 0 {
                encoder.resolve_query_set(&self.queries.set, 0..nq, &self.queries.resolve, 0);
                encoder.copy_buffer_to_buffer(&self.queries.resolve, 0, &self.queries.staging, 0, nq as u64 * 8);
            }
            inner.queue.submit([encoder.finish()])
        })?;
        if nq == 0 {
            return Ok(Vec::new());
        }
        let results = read_mapped(
            inner,
            &self.queries.staging,
            nq as u64 * 8,
            submission,
            "reading occlusion queries",
            bytemuck::pod_collect_to_vec::<u8, u64>,
        )?;
        Ok(results)
    }

    /// Transparent meshes, sorted back to front, and the MSAA resolve.
    fn final_pass(&mut self, p: usize, scene: &GpuScene, camera: &Camera) -> Result<(), RenderError> {
        let blend: Vec<_> = scene.meshes.iter().filter(|m| m.item.opacity < 1.0).collect();
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        if blend.is_empty() && targets.msaa.is_none() {
            return Ok(());
        }
        let blocks = self.block_buffer(1)?;
        let bind = self.bind_group(scene, &blocks);
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        let inner = &self.engine.inner;
        let pipes = &self.pipelines[p];
        let submission = inner.scoped("drawing transparent meshes", 0, || {
            write_mesh_uniforms(&inner.queue, scene, camera, true);
            for m in &blend {
                let sorted = sorted_indices(&m.item, camera);
                inner.queue.write_buffer(&m.indices, 0, bytemuck::cast_slice(&sorted));
            }
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu render final"),
            });
            {
                let (view, resolve) = match &targets.msaa {
                    Some(m) => (m, Some(&targets.color)),
                    None => (&targets.color, None),
                };
                let mut rp = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("cand-gpu render transparent pass"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: resolve,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Load,
                            store: if resolve.is_some() {
                                wgpu::StoreOp::Discard
                            } else {
                                wgpu::StoreOp::Store
                            },
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &targets.depth,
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
                if !blend.is_empty() {
                    rp.set_pipeline(&pipes.mesh_blend);
                    for m in &blend {
                        draw_mesh(&mut rp, &bind, scene, m);
                    }
                }
            }
            inner.queue.submit([encoder.finish()])
        })?;
        inner.wait("drawing transparent meshes", Some(submission))?;
        Ok(())
    }

    fn post_pass(
        &mut self,
        p: usize,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        tile: &Tile,
        ss: u32,
    ) -> Result<(), RenderError> {
        let aspect = settings.width as f64 / settings.height as f64;
        let [hx, hy] = camera.half_extent(aspect);
        let (ao, radius, strength, fog) = match scene.depth_cue {
            DepthCue::Ssao { radius, strength, fog } => (1, radius, strength, fog),
            DepthCue::None => (0, 1.0, 0.0, 0.0),
        };
        // Fog runs over the depths the scene occupies (the camera's planes have slack).
        let (first, last) = camera.scene_depths();
        let background = match settings.background {
            Background::Color(c) => {
                let l = c.linear();
                [l[0], l[1], l[2], 1.0]
            }
            Background::Transparent => [0.0; 4],
        };
        let u = uniforms::Post {
            viewport: [
                (settings.width * ss) as f32,
                (settings.height * ss) as f32,
                (tile.rx * ss as i64) as f32,
                (tile.ry * ss as i64) as f32,
            ],
            lens: [
                hx as f32,
                hy as f32,
                if camera.is_perspective() { 1.0 } else { 0.0 },
                ss as f32,
            ],
            depth: [camera.near as f32, camera.far as f32, first as f32, last as f32],
            cue: [radius, strength, fog, 0.0],
            background,
            flags: [ao, AO_MAX_PIXELS * ss, 0, 0],
        };
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        let ms = usize::from(self.pipelines[p].variant.samples > 1);
        let inner = &self.engine.inner;
        let pipes = &self.pipelines[p];
        let submission = inner.scoped("the post pass", 0, || {
            inner.queue.write_buffer(&self.post, 0, bytemuck::bytes_of(&u));
            let bind = inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu render post bind group"),
                layout: &self.layouts.post[ms],
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: self.post.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&targets.color),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&targets.depth),
                    },
                ],
            });
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu render post"),
            });
            {
                let mut rp = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("cand-gpu render post pass"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &targets.output_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                rp.set_pipeline(&pipes.post);
                rp.set_bind_group(0, &bind, &[]);
                rp.draw(0..3, 0..1);
            }
            inner.queue.submit([encoder.finish()])
        })?;
        inner.wait("the post pass", Some(submission))?;
        Ok(())
    }

    fn read_tile(&mut self, tile: &Tile, image: &mut Image) -> Result<(), RenderError> {
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        let inner = &self.engine.inner;
        let pitch = padded_row_bytes(tile.w);
        let bytes = pitch as u64 * tile.h as u64;
        let what = format!("reading back a {}×{} tile", tile.w, tile.h);
        let submission = inner.scoped(&what, bytes, || {
            let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cand-gpu render readback"),
            });
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &targets.output,
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: (tile.x as i64 - tile.rx) as u32,
                        y: (tile.y as i64 - tile.ry) as u32,
                        z: 0,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &targets.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(pitch),
                        rows_per_image: Some(tile.h),
                    },
                },
                wgpu::Extent3d {
                    width: tile.w,
                    height: tile.h,
                    depth_or_array_layers: 1,
                },
            );
            inner.queue.submit([encoder.finish()])
        })?;
        read_mapped(inner, &targets.readback, bytes, submission, &what, |src| {
            unpad_into(image, src, tile.x, tile.y, tile.w, tile.h)
        })?;
        Ok(())
    }
}

fn draw_mesh(rp: &mut wgpu::RenderPass<'_>, bind: &wgpu::BindGroup, scene: &GpuScene, m: &super::upload::GpuMesh) {
    rp.set_bind_group(0, bind, &[0, (m.slot as u64 * scene.mesh_stride) as u32]);
    rp.set_vertex_buffer(0, m.vertices.slice(..));
    rp.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
    rp.draw_indexed(0..m.index_count, 0, 0..m.item.copies() as u32);
}

/// Sets each mesh's copy order for this view: near copies first for opaque meshes (fewer
/// shaded fragments), far first for transparent ones (correct blending).
fn write_mesh_uniforms(queue: &wgpu::Queue, scene: &GpuScene, camera: &Camera, transparent: bool) {
    if scene.mesh_uniforms.is_empty() {
        return;
    }
    let stride = scene.mesh_stride as usize;
    let mut bytes = vec![0u8; stride * scene.mesh_uniforms.len()];
    for (i, u) in scene.mesh_uniforms.iter().enumerate() {
        let mut u = *u;
        let cell = u.cell.map(|c| glam::Vec4::from_array(c).truncate().as_dvec3());
        // Copies along +cell[a] come nearer the camera when the camera looks against it.
        u.repeat[3] = (0..3)
            .filter(|&a| (cell[a].dot(v(camera.forward)) < 0.0) != transparent)
            .map(|a| 1 << a)
            .sum();
        bytes[i * stride..i * stride + std::mem::size_of::<uniforms::Mesh>()].copy_from_slice(bytemuck::bytes_of(&u));
    }
    queue.write_buffer(&scene.mesh_params, 0, &bytes);
}

/// The triangles of `item` sorted by depth, farthest first, for blending.
fn sorted_indices(item: &super::scene::MeshItem, camera: &Camera) -> Vec<u32> {
    let m = &item.mesh;
    let f = v(camera.forward);
    let mut keyed: Vec<(f64, [u32; 3])> = m
        .indices
        .chunks_exact(3)
        .map(|t| {
            let c = [0, 1, 2].map(|a| t.iter().map(|&i| m.positions[i as usize][a] as f64).sum::<f64>() / 3.0);
            (-(v(c) + v(item.origin)).dot(f), [t[0], t[1], t[2]])
        })
        .collect();
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0));
    keyed.into_iter().flat_map(|(_, t)| t).collect()
}

fn frame_uniform(
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    tile: &Tile,
    ss: u32,
) -> uniforms::Frame {
    let aspect = settings.width as f64 / settings.height as f64;
    let (w, h) = (settings.width as f64, settings.height as f64);
    // The tile's part of the full view, as a scale and shift of clip-space x and y.
    let (x0, x1) = (tile.rx as f64, tile.rx as f64 + tile.rw as f64);
    let (y0, y1) = (tile.ry as f64, tile.ry as f64 + tile.rh as f64);
    let (nx0, nx1) = (2.0 * x0 / w - 1.0, 2.0 * x1 / w - 1.0);
    let (ny0, ny1) = (1.0 - 2.0 * y0 / h, 1.0 - 2.0 * y1 / h);
    let (sx, sy) = (2.0 / (nx1 - nx0), 2.0 / (ny0 - ny1));
    let (cx, cy) = ((nx0 + nx1) / 2.0, (ny0 + ny1) / 2.0);
    let window = DMat4::from_cols_array_2d(&[
        [sx, 0.0, 0.0, 0.0],
        [0.0, sy, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [-sx * cx, -sy * cy, 0.0, 1.0],
    ]);
    let proj = window * DMat4::from_cols_array_2d(&camera.projection_matrix(aspect));
    let [hx, hy] = camera.half_extent(aspect);
    let l = &scene.lighting;
    let light = normalize(v(l.direction.map(f64::from))).unwrap_or(DVec3::Z);
    let (cell, origin, reps, bonds) = match &scene.lattice {
        Some(lat) => (
            lat.cell.map(v),
            lat.origin - scene.centre,
            [lat.reps[0], lat.reps[1], lat.reps[2], lat.sites],
            lat.bonds,
        ),
        None => ([DVec3::ZERO; 3], DVec3::ZERO, [0; 4], 0),
    };
    let v4 = |v: DVec3| v.as_vec3().extend(0.0).to_array();
    uniforms::Frame {
        view: DMat4::from_cols_array_2d(&camera.view_matrix(scene.centre.to_array()))
            .as_mat4()
            .to_cols_array_2d(),
        proj: proj.as_mat4().to_cols_array_2d(),
        viewport: [
            (w * ss as f64) as f32,
            (h * ss as f64) as f32,
            (tile.rx * ss as i64) as f32,
            (tile.ry * ss as i64) as f32,
        ],
        lens: [
            hx as f32,
            hy as f32,
            if camera.is_perspective() { 1.0 } else { 0.0 },
            0.0,
        ],
        depth: [camera.near as f32, camera.far as f32, 0.0, 0.0],
        light: v4(light),
        material: [l.ambient, l.diffuse, l.specular, l.shininess],
        cell: cell.map(v4),
        origin: v4(origin),
        reps,
        counts: [bonds, 0, 0, 0],
    }
}

/// Which cells to draw, in which order, for one camera.
struct Culling {
    reps: [u32; 3],
    faces: [Face; 3],
    /// Layer boundaries; empty when not culling (every cell in one layer).
    schedule: Vec<u32>,
    sites: u32,
    bonds: u32,
    cell: [[f64; 3]; 3],
    origin: DVec3,
    recip: [DVec3; 3],
    extent_lo: DVec3,
    extent_hi: DVec3,
    camera: Camera,
    edge: u32,
    max_cells: u64,
}

impl Culling {
    fn new(lattice: Option<&LatticeInfo>, camera: &Camera, enabled: bool) -> Culling {
        let Some(l) = lattice else {
            return Culling {
                reps: [0; 3],
                faces: [Face::Neither; 3],
                schedule: Vec::new(),
                sites: 0,
                bonds: 0,
                cell: [[0.0; 3]; 3],
                origin: DVec3::ZERO,
                recip: [DVec3::ZERO; 3],
                extent_lo: DVec3::ZERO,
                extent_hi: DVec3::ZERO,
                camera: *camera,
                edge: 1,
                max_cells: 1,
            };
        };
        let recip = reciprocal(&l.cell).unwrap_or([DVec3::ZERO; 3]);
        let faces = [0, 1, 2].map(|a| faces_seen(camera, &recip[a], l.origin, l.reps[a]));
        let cull = enabled && faces.iter().any(|&f| f != Face::Neither);
        let per_cell = l.sites.max(l.bonds).max(1) as u64;
        Culling {
            reps: l.reps,
            faces,
            schedule: if cull {
                plan::schedule(l.reps, faces)
            } else {
                Vec::new()
            },
            sites: l.sites,
            bonds: l.bonds,
            cell: l.cell,
            origin: l.origin,
            recip,
            extent_lo: l.extent_lo,
            extent_hi: l.extent_hi,
            camera: *camera,
            edge: plan::block_edge(l.reps),
            max_cells: (MAX_INSTANCES_PER_DRAW / per_cell).max(1),
        }
    }

    /// Layers in the schedule (1 without culling).
    fn layers(&self) -> usize {
        self.schedule.len().saturating_sub(1).max(1)
    }

    /// The blocks drawn without a test: the outer layer, or everything.
    fn first_layer(&self) -> Vec<Block> {
        if self.sites == 0 && self.bonds == 0 {
            return Vec::new();
        }
        let blocks = if self.schedule.len() < 2 {
            vec![Block::all(self.reps)]
        } else {
            plan::layer(self.reps, self.faces, self.schedule[0], self.schedule[1])
        };
        self.order(blocks.iter().flat_map(|b| b.split(u32::MAX, self.max_cells)).collect())
    }

    /// The occlusion boxes to test after pass `pass`: the box of every cell not yet drawn,
    /// then the blocks of the next layer, at most [`MAX_QUERIES`] in all; and the blocks
    /// past that many, to draw untested (which is always correct).
    fn queries_after(&self, pass: usize) -> (Vec<Block>, Vec<Block>) {
        if self.schedule.len() < pass + 3 {
            return (Vec::new(), Vec::new());
        }
        let rest = plan::inner(self.reps, self.faces, self.schedule[pass + 1]);
        if rest.is_empty() {
            return (Vec::new(), Vec::new());
        }
        let next = plan::layer(self.reps, self.faces, self.schedule[pass + 1], self.schedule[pass + 2]);
        let mut tested = vec![rest];
        tested.extend(self.order(next.iter().flat_map(|b| b.split(self.edge, self.max_cells)).collect()));
        let untested = tested.split_off(tested.len().min(MAX_QUERIES as usize));
        (tested, untested)
    }

    /// `blocks` sorted front to back.
    fn order(&self, mut blocks: Vec<Block>) -> Vec<Block> {
        let key = |b: &Block| {
            let c = [0, 1, 2].map(|a| (b.lo[a] + b.hi[a]) as f64 / 2.0);
            (self.origin + frac_to_cart(&self.cell, c) - v(self.camera.eye)).dot(v(self.camera.forward))
        };
        blocks.sort_by(|a, b| key(a).total_cmp(&key(b)));
        blocks
    }

    /// The uniform of block `b`: cells, their order (nearer first) and the box holding what
    /// they draw.
    fn uniform(&self, b: Block) -> uniforms::Block {
        let mut flip = 0;
        for a in 0..3 {
            let high = if self.camera.is_perspective() {
                let eye = self.recip[a].dot(v(self.camera.eye) - self.origin);
                eye > (b.lo[a] + b.hi[a]) as f64 / 2.0
            } else {
                self.recip[a].dot(v(self.camera.forward)) < 0.0
            };
            if high {
                flip |= 1 << a;
            }
        }
        let d = b.dims();
        let lo = [0, 1, 2].map(|a| (b.lo[a] as f64 + self.extent_lo[a]) as f32);
        let hi = [0, 1, 2].map(|a| ((b.hi[a] as f64 - 1.0) + self.extent_hi[a]) as f32);
        uniforms::Block {
            lo: [b.lo[0], b.lo[1], b.lo[2], flip],
            dims: [d[0], d[1], d[2], self.sites],
            box_lo: [lo[0], lo[1], lo[2], 0.0],
            box_hi: [hi[0], hi[1], hi[2], 0.0],
        }
    }
}

/// The face of lattice axis `a` (reciprocal row `g`, `n` cells) that `camera` sees.
fn faces_seen(camera: &Camera, g: &DVec3, origin: DVec3, n: u32) -> Face {
    if camera.is_perspective() {
        let f = g.dot(v(camera.eye) - origin);
        if f < 0.0 {
            Face::Min
        } else if f > n as f64 {
            Face::Max
        } else {
            Face::Neither
        }
    } else {
        let s = -g.dot(v(camera.forward));
        let scale = g.length();
        if s > 1e-9 * scale {
            Face::Max
        } else if s < -1e-9 * scale {
            Face::Min
        } else {
            Face::Neither
        }
    }
}
