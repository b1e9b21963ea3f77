//! Embedding cand-gpu in a wgpu application.
//!
//! The application owns the instance, the device, the queue and the command encoder. It hands
//! the device to [`Engine::from_device`], asks cand-gpu to record the sampling of a gyroid and
//! its marching cubes into the application's own encoder, and draws the mesh that stays on
//! the device with its own render pipeline and its own WGSL (two-sided Blinn–Phong under a
//! headlight), through the indirect draw arguments cand-gpu wrote: nothing comes back to the
//! host before the picture is read back. One submission does it all.
//!
//! ```text
//! cargo run --release --example embed -- gyroid.png
//! ```

use std::error::Error;

use cand_gpu::gpu::{DeviceMesh, DeviceMeshCounts, Engine, GpuMarcher, MeshCapacity};
use cand_gpu::mesh::{MeshKind, MeshOptions, Mesher};
use cand_gpu::render::{Camera, Color, Image, Lighting, Projection, Style};
use cand_gpu::{Domain, Model};

/// Samples per cell edge of the gyroid.
pub const RES: u32 = 32;

/// The background, sRGB.
pub const BACKGROUND: Color = Color([1.0, 1.0, 1.0]);

/// The headlight: from the eye, towards the scene.
pub const LIGHTING: Lighting = Lighting {
    direction: [0.0, 0.0, 1.0],
    ambient: 0.2,
    diffuse: 0.8,
    specular: 0.25,
    shininess: 32.0,
};

/// What the application draws: the gyroid's level 0 over one cell.
pub fn model_and_domain() -> Result<(Model, Domain), Box<dyn Error>> {
    let gyroid = Model::preset("G").ok_or("the gyroid preset is missing")?;
    Ok((gyroid, Domain::cube(1, RES)?))
}

/// Colours and lighting, as a [`Style`] (what a reference render of the same scene takes).
pub fn style() -> Style {
    Style {
        lighting: LIGHTING,
        depth_cue: cand_gpu::render::DepthCue::None,
        ..Style::default()
    }
}

/// The view: orthographic, along (−1, −0.7, −0.5), framing the cell.
pub fn camera(model: &Model, width: u32, height: u32) -> Result<Camera, Box<dyn Error>> {
    let c = model.cell;
    let corners: Vec<[f64; 3]> = (0..8)
        .map(|n| [0, 1, 2].map(|a| if n >> a & 1 == 1 { c[a] } else { 0.0 }))
        .collect();
    let aspect = width as f64 / height as f64;
    Ok(Camera::frame(
        &corners,
        0.0,
        [-1.0, -0.7, -0.5],
        [0.0, 0.0, 1.0],
        Projection::Orthographic,
        aspect,
        0.04,
    )?)
}

/// The picture and what the mesh held.
pub struct Embedded {
    /// The picture, read back from the application's texture.
    pub image: Image,
    /// The mesh's counts, read back after the picture.
    pub counts: DeviceMeshCounts,
}

/// The application's shader: positions to clip space, two-sided Blinn–Phong (the + side of the
/// surface red, the − side yellow), the face normal from screen-space derivatives.
const SHADER: &str = r#"
struct Frame {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    plus: vec4<f32>,
    minus: vec4<f32>,
    light: vec4<f32>,
    terms: vec4<f32>,  // ambient, diffuse, specular, shininess
}

@group(0) @binding(0) var<uniform> frame: Frame;

struct Varying {
    @builtin(position) clip: vec4<f32>,
    @location(0) at: vec3<f32>,
    @location(1) normal: vec3<f32>,
}

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> Varying {
    let v = frame.view * vec4<f32>(position, 1.0);
    return Varying(frame.proj * v, v.xyz, (frame.view * vec4<f32>(normal, 0.0)).xyz);
}

@fragment
fn fs(in: Varying) -> @location(0) vec4<f32> {
    let eye = vec3<f32>(0.0, 0.0, 1.0);
    var face = normalize(cross(dpdx(in.at), dpdy(in.at)));
    if (dot(face, eye) < 0.0) {
        face = -face;
    }
    var n = face;
    if (length(in.normal) > 0.0) {
        n = normalize(in.normal);
    }
    var base = frame.plus.rgb;
    if (dot(n, face) < 0.0) {
        base = frame.minus.rgb;
        n = -n;
    }
    let l = frame.light.xyz;
    let diffuse = max(dot(n, l), 0.0);
    var specular = 0.0;
    if (diffuse > 0.0) {
        specular = pow(max(dot(n, normalize(l + eye)), 0.0), frame.terms.w);
    }
    return vec4<f32>(base * (frame.terms.x + frame.terms.y * diffuse) + frame.terms.z * specular, 1.0);
}
"#;

/// Samples, meshes and draws the gyroid on `device` in one encoder, and reads the picture
/// back: a `width` × `height` RGBA image.
///
/// # Errors
/// cand-gpu's errors, and a failed readback.
pub fn run(device: &wgpu::Device, queue: &wgpu::Queue, width: u32, height: u32) -> Result<Embedded, Box<dyn Error>> {
    // cand-gpu on the application's device.
    let engine = Engine::from_device(device.clone(), queue.clone());
    let (model, domain) = model_and_domain()?;
    let mesher = Mesher::new(&model, domain, MeshOptions::new(MeshKind::Surface))?;
    let params = mesher.params();
    let expr = model.field();
    let evaluator = engine.evaluator(&expr, &model.surfaces, mesher.source_domain())?;
    let marcher = GpuMarcher::new(&engine)?;

    // The application's own pipeline and target.
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let depth_format = wgpu::TextureFormat::Depth32Float;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("embed shader"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("embed pipeline"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(DeviceMesh::vertex_layout())],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: depth_format,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        multiview_mask: None,
        cache: None,
    });
    let camera = camera(&model, width, height)?;
    let style = style();
    let lin = |c: Color| {
        let l = c.linear();
        [l[0], l[1], l[2], 1.0]
    };
    let m4 = |m: [[f64; 4]; 4]| m.map(|c| c.map(|x| x as f32));
    let light = LIGHTING.direction;
    let len = (light.iter().map(|x| x * x).sum::<f32>()).sqrt();
    let mut frame: Vec<f32> = Vec::new();
    frame.extend(m4(camera.view_matrix([0.0; 3])).iter().flatten());
    frame.extend(
        m4(camera.projection_matrix(width as f64 / height as f64))
            .iter()
            .flatten(),
    );
    frame.extend(lin(style.plus_side));
    frame.extend(lin(style.minus_side));
    frame.extend([light[0] / len, light[1] / len, light[2] / len, 0.0]);
    frame.extend([
        LIGHTING.ambient,
        LIGHTING.diffuse,
        LIGHTING.specular,
        LIGHTING.shininess,
    ]);
    let uniform = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("embed frame"),
        size: (frame.len() * 4) as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&uniform, 0, bytemuck::cast_slice(&frame));
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("embed bind group"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        }],
    });
    let extent = wgpu::Extent3d {
        width,
        height,
        depth_or_array_layers: 1,
    };
    let texture = |label, format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let target = texture(
        "embed target",
        format,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    );
    let depth = texture("embed depth", depth_format, wgpu::TextureUsages::RENDER_ATTACHMENT);
    let pitch = (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("embed readback"),
        size: pitch as u64 * height as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });

    // One encoder: cand-gpu's compute passes, then the application's render pass.
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("embed encoder"),
    });
    let field = evaluator.record_to_device(&mut encoder)?;
    let capacity = MeshCapacity::bound(params.shape, params.caps);
    let mesh = marcher.record_mesh(&mut encoder, &field, &params, capacity, Some((&expr, &model.surfaces)))?;
    {
        let bg = lin(BACKGROUND);
        let target_view = target.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("embed pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        pass.set_index_buffer(mesh.indices.slice(..), DeviceMesh::INDEX_FORMAT);
        pass.draw_indexed_indirect(&mesh.indirect, DeviceMesh::DRAW_OFFSET);
    }
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &target,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(pitch),
                rows_per_image: Some(height),
            },
        },
        extent,
    );
    queue.submit([encoder.finish()]);

    // The picture.
    let (tx, rx) = std::sync::mpsc::channel();
    readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv()??;
    let mut rgba = Vec::with_capacity((width * height * 4) as usize);
    {
        let data = readback.slice(..).get_mapped_range()?;
        for row in data.chunks(pitch as usize) {
            rgba.extend_from_slice(&row[..(width * 4) as usize]);
        }
    }
    readback.unmap();
    let counts = mesh.read_counts()?;
    if counts.overflow {
        return Err(format!("the mesh ({counts:?}) did not fit {capacity:?}").into());
    }
    Ok(Embedded {
        image: Image {
            width,
            height,
            rgba,
            opaque: true,
        },
        counts,
    })
}

/// Opens a device of its own, draws the gyroid, saves the PNG (the first argument, or
/// `embed.png`).
#[allow(dead_code)]
fn main() -> Result<(), Box<dyn Error>> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("embed device"),
        required_limits: adapter.limits(),
        ..Default::default()
    }))?;
    let out = run(&device, &queue, 640, 480)?;
    let path = std::env::args().nth(1).unwrap_or_else(|| "embed.png".into());
    out.image.save_png(std::path::Path::new(&path))?;
    println!(
        "{}: {} vertices, {} triangles drawn on {}",
        path,
        out.counts.vertices,
        out.counts.triangles,
        adapter.get_info().name
    );
    Ok(())
}
