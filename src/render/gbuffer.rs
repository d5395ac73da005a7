//! G-buffer: world position (+ object id), camera-facing normal and albedo
//! per pixel, rasterised from the frame's triangles.

use super::scene_geometry::{SceneGeometry, Vertex, VERTEX_ATTRIBUTES};
use super::uniforms::{ID_GROUND, ID_OBJECT};
use crate::gpu::{
    set_viewport, Buffer, Context, DescriptorSets, DescriptorWriter, GpuResult, GraphicsPipeline,
    GraphicsPipelineDesc, Image, ImageDesc,
};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use glam::Vec3;
use std::sync::Arc;

pub const POSITION_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
pub const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
pub const ALBEDO_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

crate::gpu_struct! {
    struct DrawConstants {
        albedo: [f32; 4],
        id: u32,
        _pad: [u32; 3],
    }
}

pub struct GBuffer {
    pub position: Image,
    pub normal: Image,
    pub albedo: Image,
    pub depth: Image,
}

impl GBuffer {
    fn color_images(&self) -> [&Image; 3] {
        [&self.position, &self.normal, &self.albedo]
    }
}

pub struct GBufferPass {
    ctx: Arc<Context>,
    pipeline: GraphicsPipeline,
    _sets: DescriptorSets,
    set: vk::DescriptorSet,
    pub targets: GBuffer,
}

impl GBufferPass {
    pub const NAME: &'static str = "g-buffer";

    pub fn create(
        ctx: &Arc<Context>,
        uniforms: &Buffer,
        width: u32,
        height: u32,
    ) -> GpuResult<GBufferPass> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let sets = DescriptorSets::new(
            ctx,
            Self::NAME,
            &[(0, vk::DescriptorType::UNIFORM_BUFFER, stages)],
            1,
        )?;
        let set = sets.allocate()?;
        DescriptorWriter::default()
            .buffer(0, vk::DescriptorType::UNIFORM_BUFFER, uniforms)
            .write(ctx, set);
        let pipeline = GraphicsPipeline::new(
            ctx,
            &GraphicsPipelineDesc {
                name: Self::NAME,
                vertex_spirv: shaders::GBUFFER_VERT,
                fragment_spirv: Some(shaders::GBUFFER_FRAG),
                vertex_stride: std::mem::size_of::<Vertex>() as u32,
                attributes: &VERTEX_ATTRIBUTES,
                color_formats: &[POSITION_FORMAT, NORMAL_FORMAT, ALBEDO_FORMAT],
                depth_format: DEPTH_FORMAT,
                depth_bias: None,
                set_layouts: &[sets.layout],
                push_constant_bytes: std::mem::size_of::<DrawConstants>() as u32,
                push_constant_stages: stages,
            },
        )?;
        let target = |name, format, usage| {
            Image::new(
                ctx,
                ImageDesc {
                    name,
                    width,
                    height,
                    format,
                    usage,
                    layers: 1,
                },
            )
        };
        let color_usage = vk::ImageUsageFlags::COLOR_ATTACHMENT
            | vk::ImageUsageFlags::STORAGE
            | vk::ImageUsageFlags::TRANSFER_SRC;
        let targets = GBuffer {
            position: target("g-buffer position", POSITION_FORMAT, color_usage)?,
            normal: target("g-buffer normal", NORMAL_FORMAT, color_usage)?,
            albedo: target("g-buffer albedo", ALBEDO_FORMAT, color_usage)?,
            depth: target(
                "g-buffer depth",
                DEPTH_FORMAT,
                vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
            )?,
        };
        Ok(GBufferPass {
            ctx: ctx.clone(),
            pipeline,
            _sets: sets,
            set,
            targets,
        })
    }

    /// Rasterises object and ground (the targets' layout transitions come
    /// from [`Pass::io`]).
    fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        geometry: &SceneGeometry,
        object_albedo: Vec3,
        ground_albedo: Vec3,
    ) {
        let d = &self.ctx.device;
        let clear = vk::ClearValue {
            color: vk::ClearColorValue { float32: [0.0; 4] },
        };
        let colors: Vec<vk::RenderingAttachmentInfo> = self
            .targets
            .color_images()
            .iter()
            .map(|img| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(img.view)
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    .load_op(vk::AttachmentLoadOp::CLEAR)
                    .store_op(vk::AttachmentStoreOp::STORE)
                    .clear_value(clear)
            })
            .collect();
        let depth = crate::gpu::cleared_depth_attachment(
            self.targets.depth.view,
            vk::AttachmentStoreOp::DONT_CARE,
        );
        let extent = self.targets.position.extent;
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&colors)
            .depth_attachment(&depth);
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        unsafe {
            d.cmd_begin_rendering(cmd, &info);
            set_viewport(d, cmd, extent);
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, self.pipeline.pipeline);
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::GRAPHICS,
                self.pipeline.layout,
                0,
                &[self.set],
                &[],
            );
            geometry.bind(cmd);
            for (albedo, id, draw) in [
                (
                    object_albedo,
                    ID_OBJECT,
                    SceneGeometry::draw_object as fn(&SceneGeometry, _),
                ),
                (ground_albedo, ID_GROUND, SceneGeometry::draw_ground),
            ] {
                let constants = DrawConstants {
                    albedo: albedo.extend(1.0).to_array(),
                    id,
                    _pad: [0; 3],
                };
                d.cmd_push_constants(
                    cmd,
                    self.pipeline.layout,
                    stages,
                    0,
                    bytemuck::bytes_of(&constants),
                );
                draw(geometry, cmd);
            }
            d.cmd_end_rendering(cmd);
        }
    }
}

impl GBuffer {
    /// Declares a read of the colour targets by a compute pass (storage
    /// images, GENERAL).
    pub fn declare_read(&self, io: &mut PassIo) {
        for image in self.color_images() {
            io.image_read(image, Access::ComputeRead, vk::ImageLayout::GENERAL);
        }
    }
}

/// What the g-buffer pass draws this frame.
pub struct GBufferArgs<'a> {
    pub geometry: &'a SceneGeometry,
    pub object_albedo: Vec3,
    pub ground_albedo: Vec3,
}

impl Pass<GBufferArgs<'_>> for GBufferPass {
    fn name(&self, _: &GBufferArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, _: &GBufferArgs<'_>, io: &mut PassIo) {
        for image in self.targets.color_images() {
            io.image(
                image,
                Access::ColorAttachment,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                Contents::Discard,
            );
        }
        io.image(
            &self.targets.depth,
            Access::DepthAttachment,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            Contents::Discard,
        );
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &GBufferArgs<'_>, _: &mut Scopes<'_>) {
        self.cmd_draw(cmd, args.geometry, args.object_albedo, args.ground_albedo);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<DrawConstants>(&[
        "gbuffer.vert",
        "gbuffer.frag",
    ])]
}
