//! Shadow maps: depth of the scene from each light, one array layer per
//! view (six cube faces for a point light, one orthographic view per
//! directional light).

use super::scene_geometry::{SceneGeometry, Vertex, VERTEX_ATTRIBUTES};
use crate::gpu::{
    set_viewport, Context, GpuResult, GraphicsPipeline, GraphicsPipelineDesc, Image, ImageDesc,
    Sampler,
};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use glam::Mat4;
use std::sync::Arc;

pub const SHADOW_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

pub struct ShadowMapPass {
    ctx: Arc<Context>,
    pipeline: GraphicsPipeline,
    pub depth: Image,
    pub sampler: Sampler,
}

impl ShadowMapPass {
    pub const NAME: &'static str = "shadow maps";

    pub fn create(ctx: &Arc<Context>, resolution: u32, layers: u32) -> GpuResult<ShadowMapPass> {
        let pipeline = GraphicsPipeline::new(
            ctx,
            &GraphicsPipelineDesc {
                name: Self::NAME,
                vertex_spirv: shaders::SHADOW_VERT,
                fragment_spirv: None,
                vertex_stride: std::mem::size_of::<Vertex>() as u32,
                attributes: &VERTEX_ATTRIBUTES[..1],
                color_formats: &[],
                depth_format: SHADOW_FORMAT,
                depth_bias: Some((1.0, 2.0)),
                set_layouts: &[],
                push_constant_bytes: 64,
                push_constant_stages: vk::ShaderStageFlags::VERTEX,
            },
        )?;
        // Two layers at least, so the sampled view is always a 2D array.
        let depth = Image::new(
            ctx,
            ImageDesc {
                name: "shadow map depth",
                width: resolution,
                height: resolution,
                format: SHADOW_FORMAT,
                usage: vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
                layers: layers.max(2),
            },
        )?;
        let sampler = Sampler::new(
            ctx,
            "shadow map compare sampler",
            &vk::SamplerCreateInfo::default()
                .mag_filter(vk::Filter::LINEAR)
                .min_filter(vk::Filter::LINEAR)
                .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .compare_enable(true)
                .compare_op(vk::CompareOp::LESS_OR_EQUAL)
                .max_lod(0.0),
        )?;
        Ok(ShadowMapPass {
            ctx: ctx.clone(),
            pipeline,
            depth,
            sampler,
        })
    }

    pub fn layers(&self) -> u32 {
        self.depth.layers
    }

    /// Renders `views` (world -> clip, one per layer). The map's layout
    /// transitions come from [`Pass::io`] (readers sample it in
    /// DEPTH_READ_ONLY_OPTIMAL).
    fn cmd_draw(&self, cmd: vk::CommandBuffer, geometry: &SceneGeometry, views: &[Mat4]) {
        let d = &self.ctx.device;
        let extent = self.depth.extent;
        for layer in 0..self.depth.layers as usize {
            let depth_attachment = crate::gpu::cleared_depth_attachment(
                self.depth.layer_views[layer],
                vk::AttachmentStoreOp::STORE,
            );
            let info = vk::RenderingInfo::default()
                .render_area(vk::Rect2D {
                    offset: vk::Offset2D::default(),
                    extent,
                })
                .layer_count(1)
                .depth_attachment(&depth_attachment);
            unsafe {
                d.cmd_begin_rendering(cmd, &info);
                // Unused layers are only cleared.
                if let Some(view) = views.get(layer) {
                    set_viewport(d, cmd, extent);
                    d.cmd_bind_pipeline(
                        cmd,
                        vk::PipelineBindPoint::GRAPHICS,
                        self.pipeline.pipeline,
                    );
                    d.cmd_push_constants(
                        cmd,
                        self.pipeline.layout,
                        vk::ShaderStageFlags::VERTEX,
                        0,
                        bytemuck::bytes_of(view),
                    );
                    geometry.bind(cmd);
                    geometry.draw_object(cmd);
                    geometry.draw_ground(cmd);
                }
                d.cmd_end_rendering(cmd);
            }
        }
    }
}

/// Declares a read of the shadow maps by a compute pass that samples them
/// (in the layout their descriptors name).
pub fn declare_sampled(io: &mut PassIo, depth: &Image) {
    io.image_read(
        depth,
        Access::ComputeSampled,
        vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
    );
}

/// What the shadow pass draws this frame.
pub struct ShadowArgs<'a> {
    pub geometry: &'a SceneGeometry,
    /// World -> clip of each layer.
    pub views: &'a [Mat4],
}

impl Pass<ShadowArgs<'_>> for ShadowMapPass {
    fn name(&self, _: &ShadowArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, _: &ShadowArgs<'_>, io: &mut PassIo) {
        io.image(
            &self.depth,
            Access::DepthAttachment,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            Contents::Discard,
        );
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &ShadowArgs<'_>, _: &mut Scopes<'_>) {
        self.cmd_draw(cmd, args.geometry, args.views);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    // The layer's view-projection matrix, pushed as it is.
    vec![crate::gpu::PushConstantBlock::raw::<glam::Mat4>(
        &["shadow.vert"],
        vec![("view_proj", 0, std::mem::size_of::<glam::Mat4>())],
    )]
}
