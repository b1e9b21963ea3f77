//! The bind group layouts and render pipelines, made once per [`Variant`] and cached by the
//! renderer.

use std::num::NonZeroU64;

use super::shaders::{self, Stage, Variant};
use super::uniforms;
use crate::gpu::{Engine, GpuError};

/// Colour format of the geometry targets: 8-bit, holding sRGB-encoded values the shaders
/// encode once per fragment. An sRGB target would encode every sample in the rasteriser,
/// which a software rasteriser pays for (BENCHMARKS.md); MSAA then averages encoded values,
/// as most renderers do.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Colour format of the post pass's output: 8-bit sRGB, the bytes a PNG holds.
pub const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Depth format: 32-bit float, which the post pass reads.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Bytes of one mesh vertex: position and normal.
pub const VERTEX_BYTES: u64 = 24;

/// The layouts every variant shares.
pub struct Layouts {
    pub geometry: wgpu::BindGroupLayout,
    geometry_pipeline: wgpu::PipelineLayout,
    /// The lattice walk's one group: the frame, basis and bonds, its uniform and tables.
    pub walk: wgpu::BindGroupLayout,
    walk_pipeline: wgpu::PipelineLayout,
    /// Post pass, [single-sample depth, multisampled depth].
    pub post: [wgpu::BindGroupLayout; 2],
    post_pipeline: [wgpu::PipelineLayout; 2],
}

fn uniform(binding: u32, dynamic: bool, size: usize, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: dynamic,
            min_binding_size: NonZeroU64::new(size as u64),
        },
        count: None,
    }
}

fn storage(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        // The impostors read the basis per vertex, the lattice walk per fragment.
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Layouts {
    pub fn new(device: &wgpu::Device) -> Layouts {
        let both = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let geometry = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cand-gpu render geometry bind group layout"),
            entries: &[
                uniform(0, false, std::mem::size_of::<uniforms::Frame>(), both),
                uniform(1, true, std::mem::size_of::<uniforms::Block>(), both),
                storage(2),
                storage(3),
                uniform(4, true, std::mem::size_of::<uniforms::Mesh>(), both),
            ],
        });
        let geometry_pipeline = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("cand-gpu render geometry pipeline layout"),
            bind_group_layouts: &[Some(&geometry)],
            immediate_size: 0,
        });
        // The lattice walk's own group: the frame, the basis and its bonds (as the geometry
        // group has them), then its uniform and tables. One group without dynamic offsets:
        // lavapipe (Mesa 22.3) crashes reading a second group's uniforms after dynamic ones.
        let walk = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cand-gpu render lattice walk bind group layout"),
            entries: &[
                uniform(0, false, std::mem::size_of::<uniforms::Frame>(), both),
                storage(2),
                storage(3),
                uniform(5, false, std::mem::size_of::<uniforms::Walk>(), both),
                uniform(
                    6,
                    false,
                    std::mem::size_of::<uniforms::WalkSphere>() * super::walk::MAX_WALK_ENTRIES,
                    both,
                ),
                uniform(
                    7,
                    false,
                    std::mem::size_of::<uniforms::WalkBond>() * super::walk::MAX_WALK_BONDS,
                    both,
                ),
                uniform(
                    8,
                    false,
                    std::mem::size_of::<uniforms::TraceTerm>() * super::scene::MAX_TRACED_TERMS,
                    both,
                ),
            ],
        });
        let walk_pipeline = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("cand-gpu render lattice walk pipeline layout"),
            bind_group_layouts: &[Some(&walk)],
            immediate_size: 0,
        });
        let post_layout = |multisampled: bool| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(if multisampled {
                    "cand-gpu render post bind group layout (multisampled depth)"
                } else {
                    "cand-gpu render post bind group layout"
                }),
                entries: &[
                    uniform(
                        0,
                        false,
                        std::mem::size_of::<uniforms::Post>(),
                        wgpu::ShaderStages::FRAGMENT,
                    ),
                    wgpu::BindGroupLayoutEntry {
                        binding: 1,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Texture {
                            sample_type: wgpu::TextureSampleType::Float { filterable: false },
                            view_dimension: wgpu::TextureViewDimension::D2,
                            multisampled: false,
                        },
                        count: None,
                    },
                    wgpu::BindGroupLayoutEntry {
                        binding: 2,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Texture {
                            sample_type: wgpu::TextureSampleType::Float { filterable: false },
                            view_dimension: wgpu::TextureViewDimension::D2,
                            multisampled,
                        },
                        count: None,
                    },
                ],
            })
        };
        let post = [post_layout(false), post_layout(true)];
        let post_pipeline = [0, 1].map(|i| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("cand-gpu render post pipeline layout"),
                bind_group_layouts: &[Some(&post[i])],
                immediate_size: 0,
            })
        });
        Layouts {
            geometry,
            geometry_pipeline,
            walk,
            walk_pipeline,
            post,
            post_pipeline,
        }
    }
}

/// The pipelines of one variant.
pub struct Pipelines {
    pub variant: Variant,
    pub atoms: wgpu::RenderPipeline,
    pub bonds: wgpu::RenderPipeline,
    pub cull: wgpu::RenderPipeline,
    pub lattice: wgpu::RenderPipeline,
    pub mesh_opaque: wgpu::RenderPipeline,
    pub mesh_blend: wgpu::RenderPipeline,
    pub post: wgpu::RenderPipeline,
}

impl Pipelines {
    /// Compiles every stage of `variant`.
    ///
    /// # Errors
    /// [`GpuError::Codegen`] if a shader fails naga's validation (a bug: the test suite
    /// validates every variant), device errors as [`GpuError`] values.
    pub fn new(engine: &Engine, layouts: &Layouts, variant: Variant) -> Result<Pipelines, GpuError> {
        let device = engine.device();
        let module = |stage: Stage| module(engine, stage.file(), shaders::source(stage, &variant), variant);
        let [atoms_m, bonds_m, cull_m, lattice_m, mesh_m, post_m] = Stage::ALL.map(module);
        let (atoms_m, bonds_m, cull_m, lattice_m, mesh_m, post_m) =
            (atoms_m?, bonds_m?, cull_m?, lattice_m?, mesh_m?, post_m?);
        let color = |blend: Option<wgpu::BlendState>, write_mask| {
            [Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend,
                write_mask,
            })]
        };
        let depth = |write: bool| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(write),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            })
        };
        let multisample = wgpu::MultisampleState {
            count: variant.samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        let primitive = |topology, cull_mode| wgpu::PrimitiveState {
            topology,
            strip_index_format: None,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode,
            unclipped_depth: false,
            polygon_mode: wgpu::PolygonMode::Fill,
            conservative: false,
        };
        let geometry = |layout: &wgpu::PipelineLayout,
                        label: &'static str,
                        module: &wgpu::ShaderModule,
                        vs: &'static str,
                        fs: &'static str,
                        buffers: &[Option<wgpu::VertexBufferLayout>],
                        prim: wgpu::PrimitiveState,
                        depth_state: Option<wgpu::DepthStencilState>,
                        targets: &[Option<wgpu::ColorTargetState>]| {
            engine.inner.scoped(label, 0, || {
                device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some(label),
                    layout: Some(layout),
                    vertex: wgpu::VertexState {
                        module,
                        entry_point: Some(vs),
                        compilation_options: Default::default(),
                        buffers,
                    },
                    primitive: prim,
                    depth_stencil: depth_state,
                    multisample,
                    fragment: Some(wgpu::FragmentState {
                        module,
                        entry_point: Some(fs),
                        compilation_options: Default::default(),
                        targets,
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            })
        };
        let all = wgpu::ColorWrites::ALL;
        let atoms = geometry(
            &layouts.geometry_pipeline,
            "cand-gpu render atoms pipeline",
            &atoms_m,
            "vs_atom",
            "fs_atom",
            &[],
            primitive(wgpu::PrimitiveTopology::TriangleStrip, None),
            depth(true),
            &color(None, all),
        )?;
        let bonds = geometry(
            &layouts.geometry_pipeline,
            "cand-gpu render bonds pipeline",
            &bonds_m,
            "vs_bond",
            "fs_bond",
            &[],
            primitive(wgpu::PrimitiveTopology::TriangleList, Some(wgpu::Face::Back)),
            depth(true),
            &color(None, all),
        )?;
        let cull = geometry(
            &layouts.geometry_pipeline,
            "cand-gpu render occlusion box pipeline",
            &cull_m,
            "vs_box",
            "fs_box",
            &[],
            primitive(wgpu::PrimitiveTopology::TriangleList, None),
            depth(false),
            &color(None, wgpu::ColorWrites::empty()),
        )?;
        let lattice = lattice_pipeline(engine, layouts, variant, &lattice_m)?;
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: VERTEX_BYTES,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
        })];
        let tris = primitive(wgpu::PrimitiveTopology::TriangleList, None);
        let mesh_opaque = geometry(
            &layouts.geometry_pipeline,
            "cand-gpu render mesh pipeline",
            &mesh_m,
            "vs_mesh",
            "fs_mesh",
            &vertex_layout,
            tris,
            depth(true),
            &color(None, all),
        )?;
        let mesh_blend = geometry(
            &layouts.geometry_pipeline,
            "cand-gpu render transparent mesh pipeline",
            &mesh_m,
            "vs_mesh",
            "fs_mesh",
            &vertex_layout,
            tris,
            depth(false),
            &color(Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING), all),
        )?;
        let post = post_pipeline(engine, layouts, variant, OUTPUT_FORMAT, Some(post_m))?;
        Ok(Pipelines {
            variant,
            atoms,
            bonds,
            cull,
            lattice,
            mesh_opaque,
            mesh_blend,
            post,
        })
    }
}

/// The lattice walk of `variant` from `module` (the loop form of [`Stage::Lattice`], or a basis
/// baked in by [`shaders::baked_lattice`]).
///
/// # Errors
/// Device errors as [`GpuError`] values.
pub fn lattice_pipeline(
    engine: &Engine,
    layouts: &Layouts,
    variant: Variant,
    module: &wgpu::ShaderModule,
) -> Result<wgpu::RenderPipeline, GpuError> {
    let device = engine.device();
    let label = "cand-gpu render lattice walk pipeline";
    engine.inner.scoped(label, 0, || {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(&layouts.walk_pipeline),
            vertex: wgpu::VertexState {
                module,
                entry_point: Some("vs_walk"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: variant.samples,
                mask: !0,
                alpha_to_coverage_enabled: false,
            },
            fragment: Some(wgpu::FragmentState {
                module,
                entry_point: Some("fs_walk"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    })
}

/// A shader module of the renderer's from `source`, validated by naga first.
///
/// # Errors
/// [`GpuError::Codegen`] if naga refuses it (a bug: the tests validate every form).
pub fn module(engine: &Engine, file: &str, source: String, variant: Variant) -> Result<wgpu::ShaderModule, GpuError> {
    crate::gpu::shaders::validate(file, &source_for_naga(&source, variant))?;
    Ok(engine.device().create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(file),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    }))
}

/// The post pass of `variant` into a target of `format`; `module` is its shader for the
/// renderer's own output (compiled from [`shaders::source_for_output`] when `None`).
///
/// # Errors
/// [`GpuError::Codegen`] for a shader naga refuses, device errors (a format that cannot be
/// rendered to) as [`GpuError`] values.
pub fn post_pipeline(
    engine: &Engine,
    layouts: &Layouts,
    variant: Variant,
    format: wgpu::TextureFormat,
    module: Option<wgpu::ShaderModule>,
) -> Result<wgpu::RenderPipeline, GpuError> {
    let device = engine.device();
    let module = match module {
        Some(m) => m,
        None => {
            let source = shaders::source_for_output(Stage::Post, &variant, shaders::encodes_srgb(format));
            crate::gpu::shaders::validate(Stage::Post.file(), &source)?;
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(Stage::Post.file()),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        }
    };
    let ms = usize::from(variant.samples > 1);
    let output = [Some(wgpu::ColorTargetState {
        format,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    })];
    engine.inner.scoped("cand-gpu render post pipeline", 0, || {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("cand-gpu render post pipeline"),
            layout: Some(&layouts.post_pipeline[ms]),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_full"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_post"),
                compilation_options: Default::default(),
                targets: &output,
            }),
            multiview_mask: None,
            cache: None,
        })
    })
}

/// naga's default capabilities leave out `early_depth_test`; the device has the feature when
/// the variant asks for it, so validate as if without the attribute.
fn source_for_naga(source: &str, variant: Variant) -> std::borrow::Cow<'_, str> {
    if variant.conservative_depth {
        source.replace("@early_depth_test(greater_equal)", "").into()
    } else {
        source.into()
    }
}
