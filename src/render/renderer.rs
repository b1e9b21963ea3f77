//! [`Renderer`]: pipelines made once, scenes uploaded once, images rendered from any camera.
//!
//! This module holds the renderer, its settings, targets and tiling; the passes of a tile are
//! in [`super::passes`], the culling of a lattice in [`super::culling`], and the per-view
//! uniforms in [`super::uniforms`].

use std::time::Instant;

use super::error::RenderError;
use super::output::{padded_row_bytes, Image};
use super::pipelines::{Layouts, Pipelines, COLOR_FORMAT, DEPTH_FORMAT, OUTPUT_FORMAT};
use super::plan;
use super::scene::Scene;
use super::shaders::Variant;
use super::style::{Background, Color, DepthCue};
use super::timings::{ProgressFn, Reporter, Timings};
use super::uniforms;
use super::upload::GpuScene;
use super::view::Camera;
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

/// How a [`Lattice`](super::Lattice) is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LatticeDraw {
    /// The lattice walk wherever it can draw the lattice (as [`LatticeDraw::Walk`]).
    #[default]
    Auto,
    /// The lattice walk: a ray per pixel walks the cells it crosses and tests only the basis
    /// that reaches into them, so the cost follows the pixels, not the atoms. A basis that
    /// reaches over more cells than the walk holds ([`MAX_WALK_ENTRIES`](super::MAX_WALK_ENTRIES)
    /// spheres per cell: radii of many cells) is drawn as instances instead.
    Walk,
    /// Instanced impostors, a quad per atom and a box per bond, with occlusion culling (a
    /// lattice with a traced surface is walked all the same: the instances cannot draw it).
    Instanced,
}

impl LatticeDraw {
    /// Whether a lattice, with a `traced` surface or not, is walked (unless its basis reaches
    /// over more cells than the walk holds).
    pub(crate) fn walks(self, traced: bool) -> bool {
        traced || self != LatticeDraw::Instanced
    }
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
    /// same; off draws every atom). Instanced drawing only.
    pub cull: bool,
    /// How the lattice is drawn.
    pub lattice: LatticeDraw,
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
            lattice: LatticeDraw::Auto,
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
    pub(super) engine: Engine,
    pub(super) layouts: Layouts,
    pub(super) pipelines: Vec<Pipelines>,
    pub(super) conservative_depth: bool,
    pub(super) targets: Option<Targets>,
    pub(super) blocks: Option<wgpu::Buffer>,
    pub(super) block_stride: u64,
    pub(super) queries: Queries,
    pub(super) post: wgpu::Buffer,
    pub(super) progress: Option<ProgressFn>,
    /// The kernel of the hardware form of culling, compiled on first use.
    pub(super) cull_args: Option<super::device_cull::CullArgs>,
    /// Post passes into callers' formats, made on first use.
    pub(super) post_pipelines: Vec<(Variant, wgpu::TextureFormat, wgpu::RenderPipeline)>,
    /// The caller's target while [`Renderer::render_to`] draws.
    pub(super) output: Option<Output>,
    /// The lattice walk's bind group and pipeline while a render that walks its lattice draws.
    pub(super) walk: Option<(wgpu::BindGroup, wgpu::RenderPipeline)>,
    /// Walk pipelines with a basis baked in: (variant, the bytes of its spheres and bonds,
    /// pipeline), the last few.
    pub(super) baked: Vec<(Variant, Vec<u8>, wgpu::RenderPipeline)>,
}

/// A caller's texture for [`Renderer::render_to`]: where the image goes, in which format, and
/// the depth buffer to draw with.
#[derive(Clone, Copy, Debug)]
pub struct RenderTarget<'a> {
    /// The view to draw into: of a 2D texture of the settings' width × height, one sample,
    /// with `RENDER_ATTACHMENT` usage. Every pixel is written.
    pub view: &'a wgpu::TextureView,
    /// The view's format (a colour format that can be rendered to). sRGB formats
    /// (`Rgba8UnormSrgb`, `Bgra8UnormSrgb`) get the bytes [`Renderer::render`]'s image holds;
    /// linear unorm formats (`Rgba8Unorm`, `Bgra8Unorm`, `Rgb10a2Unorm`, …) get the same
    /// sRGB-encoded values, as a display shows them; float formats (`Rgba16Float`, …) get
    /// linear light. Alpha is straight (not premultiplied), 1 on an opaque background.
    pub format: wgpu::TextureFormat,
    /// A depth buffer of the caller's to draw with, instead of the renderer's own: after the
    /// call it holds the scene's depth (cleared to 1, then `Less` tests; the camera's
    /// projection, so the caller can draw more into the same frame). It must be
    /// [`Renderer::DEPTH_FORMAT`], of the size and sample count [`Renderer::depth_target`]
    /// gives for the settings, with `RENDER_ATTACHMENT | TEXTURE_BINDING` usage.
    pub depth: Option<&'a wgpu::TextureView>,
}

/// The caller's target during [`Renderer::render_to`].
pub(super) struct Output {
    pub(super) view: wgpu::TextureView,
    pub(super) pipeline: wgpu::RenderPipeline,
    pub(super) depth: Option<wgpu::TextureView>,
}

/// Checks a caller's target and depth buffer against what [`Renderer::render_to`] draws:
/// `depth` is the depth buffer's size and sample count.
fn check_target(
    target: RenderTarget<'_>,
    settings: &RenderSettings,
    depth: ([u32; 2], u32),
) -> Result<(), RenderError> {
    let f = target.format;
    if f.has_depth_aspect()
        || f.has_stencil_aspect()
        || !matches!(f.sample_type(None, None), Some(wgpu::TextureSampleType::Float { .. }))
    {
        return Err(RenderError::Target(format!(
            "the format {f:?} is not a colour format of float or normalised values; use Rgba8UnormSrgb, \
             Bgra8UnormSrgb, Rgba8Unorm, Rgba16Float or another such format"
        )));
    }
    let texture = target.view.texture();
    let size = [texture.width(), texture.height()];
    if size != [settings.width, settings.height] || texture.sample_count() != 1 {
        return Err(RenderError::Target(format!(
            "the colour texture is {}×{} with {} samples; the image is {}×{} with 1 sample",
            size[0],
            size[1],
            texture.sample_count(),
            settings.width,
            settings.height
        )));
    }
    if !texture.usage().contains(wgpu::TextureUsages::RENDER_ATTACHMENT) {
        return Err(RenderError::Target(
            "the colour texture lacks RENDER_ATTACHMENT usage".to_string(),
        ));
    }
    let Some(d) = target.depth else {
        return Ok(());
    };
    let texture = d.texture();
    let (want, samples) = depth;
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
    let size = [texture.width(), texture.height()];
    if texture.format() != DEPTH_FORMAT
        || size != want
        || texture.sample_count() != samples
        || !texture.usage().contains(usage)
    {
        return Err(RenderError::Target(format!(
            "the depth texture is {:?}, {}×{}, {} samples, {:?}; these settings need {DEPTH_FORMAT:?}, \
             {}×{}, {samples} samples, RENDER_ATTACHMENT | TEXTURE_BINDING (see Renderer::depth_target)",
            texture.format(),
            size[0],
            size[1],
            texture.sample_count(),
            texture.usage(),
            want[0],
            want[1]
        )));
    }
    Ok(())
}

/// Render targets for one tile size.
pub(super) struct Targets {
    pub(super) key: (u32, u32, Variant),
    pub(super) msaa: Option<wgpu::TextureView>,
    pub(super) color: wgpu::TextureView,
    pub(super) depth: wgpu::TextureView,
    pub(super) output: wgpu::Texture,
    pub(super) output_view: wgpu::TextureView,
    pub(super) readback: wgpu::Buffer,
}

pub(super) struct Queries {
    pub(super) set: wgpu::QuerySet,
    pub(super) resolve: wgpu::Buffer,
    pub(super) staging: wgpu::Buffer,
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
                        // Storage too: the hardware form of culling reads the results there.
                        usage: wgpu::BufferUsages::QUERY_RESOLVE
                            | wgpu::BufferUsages::COPY_SRC
                            | wgpu::BufferUsages::STORAGE,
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
            cull_args: None,
            post_pipelines: Vec::new(),
            output: None,
            walk: None,
            baked: Vec::new(),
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

    pub(super) fn variant(&self, aa: Antialias) -> Variant {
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

    pub(super) fn pipelines_for(&mut self, variant: Variant) -> Result<usize, RenderError> {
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
        let (mut t, p, tiles, start) = self.begin(scene, camera, settings, settings.tile)?;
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
        self.walk = None;
        result?;
        t.tiles = n as u32;
        Ok((image, t))
    }

    /// What every render starts with: the timings, the pipelines of the antialiasing asked
    /// for (their index), the tiles (of at most `tile` pixels a side), and for a lattice the
    /// walk drawing it (planned once for the camera, kept in `self.walk` for every tile); the
    /// instant the planning began, for the "plan" stage.
    fn begin(
        &mut self,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        tile: Option<u32>,
    ) -> Result<(Timings, usize, plan::TilePlan, Instant), RenderError> {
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
        let tiles = plan::tiles(settings.width, settings.height, limit, tile, variant.ss, guard)?;
        // A lattice the walk draws needs no culling: it costs the pixels, not the atoms.
        self.walk = self.walk_bind(scene, camera, settings, p)?;
        t.lattice_walk = self.walk.is_some();
        Ok((t, p, tiles, start))
    }

    /// The format of a caller's depth buffer for [`Renderer::render_to`].
    pub const DEPTH_FORMAT: wgpu::TextureFormat = DEPTH_FORMAT;

    /// The size (width, height) and sample count of a caller's depth buffer for
    /// [`Renderer::render_to`] with `settings`: the image's size times the supersampling
    /// factor, and the MSAA samples of the antialiasing this device gives.
    pub fn depth_target(&self, settings: &RenderSettings) -> ([u32; 2], u32) {
        let v = self.variant(settings.antialias);
        ([settings.width * v.ss, settings.height * v.ss], v.samples)
    }

    /// Renders `scene` as `camera` sees it into the caller's texture `target` instead of an
    /// [`Image`]: nothing is read back (but the software form of culling reads its queries,
    /// see [`crate::render`]), and the image is the one [`render`](Self::render) returns.
    /// The work is submitted to the engine's queue, so the caller's later submissions see the
    /// finished image. The image is drawn as one tile, so it must fit the device's largest
    /// texture; [`Timings::atoms_drawn`] counts the atoms of the blocks scheduled when the
    /// device decides the culling.
    ///
    /// # Errors
    /// [`RenderError::Target`] for a target (or depth buffer) of the wrong size, sample count,
    /// usage or format, or an image larger than one tile; otherwise as
    /// [`render`](Self::render).
    pub fn render_to(
        &mut self,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        target: RenderTarget<'_>,
    ) -> Result<Timings, RenderError> {
        let (mut t, p, tiles, start) = self.begin(scene, camera, settings, None)?;
        let variant = self.pipelines[p].variant;
        let limit = self.engine.limits().max_texture_dimension_2d;
        let [tile] = tiles.tiles[..] else {
            return Err(RenderError::Target(format!(
                "a {}×{} image takes {} tiles on this device (largest texture {limit}); draw at most {}×{} \
                 into a texture, or use Renderer::render",
                settings.width,
                settings.height,
                tiles.tiles.len(),
                limit / variant.ss,
                limit / variant.ss
            )));
        };
        check_target(target, settings, self.depth_target(settings))?;
        let pipeline = self.post_pipeline(variant, target.format)?;
        t.add("plan", start.elapsed());
        self.output = Some(Output {
            view: target.view.clone(),
            pipeline,
            depth: target.depth.cloned(),
        });
        let result = self.draw_tile(p, scene, camera, settings, &tile, &mut t);
        self.output = None;
        self.walk = None;
        result?;
        t.tiles = 1;
        Ok(t)
    }

    /// The post pass of `variant` into `format`, made once.
    fn post_pipeline(
        &mut self,
        variant: Variant,
        format: wgpu::TextureFormat,
    ) -> Result<wgpu::RenderPipeline, RenderError> {
        if let Some((_, _, p)) = self
            .post_pipelines
            .iter()
            .find(|(v, f, _)| *v == variant && *f == format)
        {
            return Ok(p.clone());
        }
        let p = super::pipelines::post_pipeline(&self.engine, &self.layouts, variant, format, None)?;
        self.post_pipelines.push((variant, format, p.clone()));
        Ok(p)
    }

    pub(super) fn targets(&mut self, w: u32, h: u32, variant: Variant) -> Result<(), GpuError> {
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

    /// The depth buffer the passes draw into: the caller's during [`Renderer::render_to`]
    /// when it gave one, else the renderer's own.
    pub(super) fn depth_view(&self) -> &wgpu::TextureView {
        match self.output.as_ref().and_then(|o| o.depth.as_ref()) {
            Some(d) => d,
            None => {
                &self
                    .targets
                    .as_ref()
                    .expect("targets are allocated before a pass")
                    .depth
            }
        }
    }

    /// The block uniform buffer, grown to hold `n` entries.
    pub(super) fn block_buffer(&mut self, n: usize) -> Result<wgpu::Buffer, GpuError> {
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

    pub(super) fn bind_group(&self, scene: &GpuScene, blocks: &wgpu::Buffer) -> wgpu::BindGroup {
        self.bind_group_of(&scene.frame, blocks, &scene.sites, &scene.bonds, scene)
    }

    /// The geometry bind group of a frame, its sites and its bonds (the lattice's, or the
    /// lines' balls and segments), with the scene's mesh uniforms.
    pub(super) fn bind_group_of(
        &self,
        frame: &wgpu::Buffer,
        blocks: &wgpu::Buffer,
        sites: &wgpu::Buffer,
        bonds: &wgpu::Buffer,
        scene: &GpuScene,
    ) -> wgpu::BindGroup {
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
                whole(0, frame),
                sized(1, blocks, std::mem::size_of::<uniforms::Block>()),
                whole(2, sites),
                whole(3, bonds),
                sized(4, &scene.mesh_params, std::mem::size_of::<uniforms::Mesh>()),
            ],
        })
    }
}
