//! The passes of one tile: the geometry passes (opaque meshes, then the atoms and bonds of the
//! blocks culling keeps, with occlusion queries for the next layer), the final pass
//! (transparent meshes), the post pass (depth cue, resolve) and the read-back.

use std::time::Instant;

use super::culling::Culling;
use super::error::RenderError;
use super::geom::v;
use super::output::{padded_row_bytes, unpad_into, Image};
use super::plan::{Block, Tile};
use super::renderer::{RenderSettings, Renderer, AO_MAX_PIXELS};
use super::style::{Background, Color, DepthCue};
use super::timings::{Reporter, Timings};
use super::uniforms::{self, frame_uniform, write_mesh_uniforms};
use super::upload::GpuScene;
use super::view::Camera;
use crate::gpu::readback::read_mapped;

impl Renderer {
    /// Draws one tile and reads it back into `image`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn render_tile(
        &mut self,
        p: usize,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        tile: &Tile,
        image: &mut Image,
        t: &mut Timings,
    ) -> Result<(), RenderError> {
        self.draw_tile(p, scene, camera, settings, tile, t)?;
        let start = Instant::now();
        self.read_tile(tile, image)?;
        t.add("readback", start.elapsed());
        Ok(())
    }

    /// Draws one tile into the renderer's output texture, or into the caller's target while
    /// [`Renderer::render_to`] has set one.
    pub(super) fn draw_tile(
        &mut self,
        p: usize,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        tile: &Tile,
        t: &mut Timings,
    ) -> Result<(), RenderError> {
        let start = Instant::now();
        let variant = self.pipelines[p].variant;
        self.targets(tile.rw, tile.rh, variant)?;
        let ss = variant.ss;
        let frame = frame_uniform(scene, camera, settings, tile, ss);
        let queue = self.engine.queue();
        queue.write_buffer(&scene.frame, 0, bytemuck::bytes_of(&frame));
        if let Some(l) = &scene.lines {
            let lines = uniforms::line_frame(&frame, l.ball_count, l.segment_count);
            queue.write_buffer(&l.frame, 0, bytemuck::bytes_of(&lines));
        }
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
        // A lattice the walk draws (planned in `Renderer::begin`) needs no culling.
        let instanced = scene.lattice.as_ref().filter(|_| self.walk.is_none());
        let cull = Culling::new(instanced, camera, settings.cull);
        t.add("plan", start.elapsed());

        // Geometry passes: the outer layer, then every deeper layer's visible blocks, until
        // the box of what is left is hidden; decided on the device in the hardware form.
        let start = Instant::now();
        if cull.layers() > 1 && self.culls_on_device() {
            // Counting the atoms drawn takes one read-back: only where the image comes back too.
            let count = self.output.is_none();
            let (passes, drawn) = self.geometry_on_device(p, scene, &cull, background, count)?;
            t.cull_rounds += passes - 1;
            t.atoms_drawn += drawn;
        } else {
            self.geometry_on_host(p, scene, &cull, background, t)?;
        }
        self.final_pass(p, scene, camera)?;
        // Waiting here keeps the draw's time in "draw" when there was no final pass to wait for.
        self.engine.inner.wait("drawing", None)?;
        t.add("draw", start.elapsed());

        let start = Instant::now();
        self.post_pass(p, scene, camera, settings, tile, ss)?;
        t.add("post", start.elapsed());
        Ok(())
    }

    /// The software form of culling: one submission per layer, and a read-back of its
    /// queries that decides the next layer's blocks.
    fn geometry_on_host(
        &mut self,
        p: usize,
        scene: &GpuScene,
        cull: &Culling,
        background: wgpu::Color,
        t: &mut Timings,
    ) -> Result<(), RenderError> {
        let mut draws = cull.first_layer();
        let mut pass = 0;
        let mut first = true;
        let mut sink = self.progress.take();
        let mut report = Reporter::new(sink.as_mut(), "draw layers");
        let layers = cull.layers() as u64;
        let outcome = loop {
            let (queries, untested) = cull.queries_after(pass);
            t.atoms_drawn += draws.iter().map(|b| b.cells() * cull.sites as u64).sum::<u64>();
            let results = match self.geometry_pass(p, scene, cull, &draws, &queries, first, background) {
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
        outcome
    }

    /// One geometry pass: opaque meshes and the lines (first pass only), the atoms and bonds of
    /// `draws`, then occlusion boxes for `queries`; returns the samples that passed per query.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn geometry_pass(
        &mut self,
        p: usize,
        scene: &GpuScene,
        cull: &Culling,
        draws: &[Block],
        queries: &[Block],
        first: bool,
        background: wgpu::Color,
    ) -> Result<Vec<u64>, RenderError> {
        let items = draws.len() + queries.len();
        // The lines are drawn once, in the first pass, with their own frame and a block of
        // their own after the items'.
        let lines = scene.lines.as_ref().filter(|_| first);
        let mut uniforms_out: Vec<uniforms::Block> = draws.iter().chain(queries).map(|&b| cull.uniform(b)).collect();
        if let Some(l) = lines {
            uniforms_out.push(uniforms::line_block(l.ball_count));
        }
        let blocks = self.block_buffer(uniforms_out.len())?;
        let stride = self.block_stride as usize;
        let mut bytes = vec![0u8; stride * uniforms_out.len().max(1)];
        for (i, u) in uniforms_out.iter().enumerate() {
            bytes[i * stride..i * stride + std::mem::size_of::<uniforms::Block>()]
                .copy_from_slice(bytemuck::bytes_of(u));
        }
        let bind = self.bind_group(scene, &blocks);
        let line_bind = lines.map(|l| self.bind_group_of(&l.frame, &blocks, &l.balls, &l.segments, scene));
        let direct: Vec<(usize, Block)> = draws.iter().copied().enumerate().collect();
        let tested: Vec<usize> = (draws.len()..items).collect();
        let plan = PassDraws {
            first,
            direct: &direct,
            indirect: &[],
            queries: &tested,
            lines: items,
        };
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
            self.record_geometry(
                &mut encoder,
                p,
                scene,
                cull,
                (&bind, line_bind.as_ref()),
                &plan,
                background,
                None,
            );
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

    /// Records one geometry render pass: opaque meshes and the lines (first pass only, which
    /// also clears the targets), the atoms and bonds of the blocks `d` draws, outright or from
    /// the arguments in `args` (two `DrawIndirectArgs` per slot: atoms, then bonds), then the
    /// occlusion boxes of `d.queries`, query `i` for box `i`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn record_geometry(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        p: usize,
        scene: &GpuScene,
        cull: &Culling,
        (bind, line_bind): (&wgpu::BindGroup, Option<&wgpu::BindGroup>),
        d: &PassDraws,
        background: wgpu::Color,
        args: Option<&wgpu::Buffer>,
    ) {
        let pipes = &self.pipelines[p];
        let targets = self.targets.as_ref().expect("targets are allocated before a pass");
        let stride = self.block_stride as usize;
        let nq = d.queries.len() as u32;
        let first = d.first;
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
                view: self.depth_view(),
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
                draw_mesh(&mut rp, bind, scene, m);
            }
        }
        let offset = |i: usize| (i * stride) as u32;
        let mesh0 = 0u32;
        if let (Some((walk, pipeline)), true) = (&self.walk, first) {
            rp.set_pipeline(pipeline);
            rp.set_bind_group(0, walk, &[]);
            rp.draw(0..3, 0..1);
        }
        if let (Some(l), Some(lb), true) = (&scene.lines, line_bind, first) {
            let at = offset(d.lines);
            rp.set_pipeline(&pipes.atoms);
            rp.set_bind_group(0, lb, &[at, mesh0]);
            rp.draw(0..4, 0..l.ball_count);
            if l.segment_count > 0 {
                rp.set_pipeline(&pipes.bonds);
                rp.set_bind_group(0, lb, &[at, mesh0]);
                rp.draw(0..36, 0..l.segment_count);
            }
        }
        // Atoms, then bonds: (pipeline, vertices per instance, items per cell, which of the
        // slot's two argument records).
        for (pipeline, vertices, per_cell, which) in
            [(&pipes.atoms, 4, cull.sites, 0), (&pipes.bonds, 36, cull.bonds, 1)]
        {
            if per_cell == 0 {
                continue;
            }
            rp.set_pipeline(pipeline);
            for &(u, b) in d.direct {
                rp.set_bind_group(0, bind, &[offset(u), mesh0]);
                rp.draw(0..vertices, 0..(b.cells() * per_cell as u64) as u32);
            }
            if let Some(args) = args {
                for &(u, slot) in d.indirect {
                    rp.set_bind_group(0, bind, &[offset(u), mesh0]);
                    rp.draw_indirect(args, (2 * slot as u64 + which) * DRAW_ARGS_BYTES);
                }
            }
        }
        if nq > 0 {
            rp.set_pipeline(&pipes.cull);
            for (q, &u) in d.queries.iter().enumerate() {
                rp.set_bind_group(0, bind, &[offset(u), mesh0]);
                rp.begin_occlusion_query(q as u32);
                rp.draw(0..36, 0..1);
                rp.end_occlusion_query();
            }
        }
    }

    /// Transparent meshes, sorted back to front, and the MSAA resolve.
    pub(super) fn final_pass(&mut self, p: usize, scene: &GpuScene, camera: &Camera) -> Result<(), RenderError> {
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
                        view: self.depth_view(),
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

    pub(super) fn post_pass(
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
                        resource: wgpu::BindingResource::TextureView(self.depth_view()),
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
                        view: self.output.as_ref().map_or(&targets.output_view, |o| &o.view),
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
                rp.set_pipeline(self.output.as_ref().map_or(&pipes.post, |o| &o.pipeline));
                rp.set_bind_group(0, &bind, &[]);
                rp.draw(0..3, 0..1);
            }
            inner.queue.submit([encoder.finish()])
        })?;
        inner.wait("the post pass", Some(submission))?;
        Ok(())
    }

    pub(super) fn read_tile(&mut self, tile: &Tile, image: &mut Image) -> Result<(), RenderError> {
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

/// Bytes of one `DrawIndirectArgs` (vertex count, instance count, first vertex, first
/// instance).
pub(super) const DRAW_ARGS_BYTES: u64 = 16;

/// What one geometry pass draws, by index into the pass's block uniforms.
pub(super) struct PassDraws<'a> {
    /// Opaque meshes and lines go in the first pass, which also clears the targets.
    pub(super) first: bool,
    /// Blocks drawn outright: the index of their uniform, and their cells.
    pub(super) direct: &'a [(usize, Block)],
    /// Blocks drawn from arguments the device wrote: the index of their uniform and their
    /// slot in the arguments buffer.
    pub(super) indirect: &'a [(usize, u32)],
    /// Occlusion boxes, one query each: the index of their uniform.
    pub(super) queries: &'a [usize],
    /// The index of the lines' uniform (drawn in the first pass).
    pub(super) lines: usize,
}

fn draw_mesh(rp: &mut wgpu::RenderPass<'_>, bind: &wgpu::BindGroup, scene: &GpuScene, m: &super::upload::GpuMesh) {
    rp.set_bind_group(0, bind, &[0, (m.slot as u64 * scene.mesh_stride) as u32]);
    rp.set_vertex_buffer(0, m.vertices.slice(..));
    rp.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
    rp.draw_indexed(0..m.index_count, 0, 0..m.item.copies() as u32);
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
