//! Composite: direct diffuse lighting from the G-buffer and the shadow maps,
//! written as linear radiance (HDR, for EXR output and metrics) and as
//! tone-mapped display colour (LDR, for the screen and PNGs).

use super::gbuffer::GBuffer;
use super::shadow_map::{declare_sampled, ShadowMapPass};
use crate::gpu::{
    memory_barrier, one_shot, transition, Bind, Buffer, ComputeKernel, Context, GpuResult, Image,
    ImageDesc, Transition,
};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use std::sync::Arc;

pub const HDR_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
pub const LDR_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;
pub const EFFECT_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// An effect buffer (what a learned or screen-space pass writes for the
/// composite): GENERAL layout, zero until a pass writes it.
pub fn new_effect_image(
    ctx: &Arc<Context>,
    name: &'static str,
    extent: vk::Extent2D,
) -> GpuResult<Image> {
    let effect = Image::new(
        ctx,
        ImageDesc {
            name,
            width: extent.width,
            height: extent.height,
            format: EFFECT_FORMAT,
            usage: vk::ImageUsageFlags::STORAGE
                | vk::ImageUsageFlags::TRANSFER_SRC
                | vk::ImageUsageFlags::TRANSFER_DST,
            layers: 1,
        },
    )?;
    one_shot(ctx, |cmd| {
        transition(
            &ctx.device,
            cmd,
            &[Transition {
                image: effect.image,
                range: effect.full_range(),
                old: vk::ImageLayout::UNDEFINED,
                new: vk::ImageLayout::GENERAL,
                src_stage: vk::PipelineStageFlags2::NONE,
                src_access: vk::AccessFlags2::NONE,
                dst_stage: vk::PipelineStageFlags2::CLEAR,
                dst_access: vk::AccessFlags2::TRANSFER_WRITE,
            }],
        );
        unsafe {
            ctx.device.cmd_clear_color_image(
                cmd,
                effect.image,
                vk::ImageLayout::GENERAL,
                &vk::ClearColorValue { float32: [0.0; 4] },
                &[effect.full_range()],
            )
        };
        memory_barrier(
            &ctx.device,
            cmd,
            vk::PipelineStageFlags2::CLEAR,
            vk::AccessFlags2::TRANSFER_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_READ | vk::AccessFlags2::SHADER_STORAGE_WRITE,
        );
        Ok(())
    })?;
    Ok(effect)
}

pub struct CompositePass {
    ctx: Arc<Context>,
    kernel: ComputeKernel,
    pub hdr: Image,
    pub ldr: Image,
    /// The learned effect, written by the network's gather (rgb in the
    /// effect's reference units, a = 1 on surfaces); always GENERAL.
    pub effect: Image,
}

impl CompositePass {
    pub const NAME: &'static str = "composite";

    pub fn create(
        ctx: &Arc<Context>,
        uniforms: &Buffer,
        gbuffer: &GBuffer,
        shadow: &ShadowMapPass,
    ) -> GpuResult<CompositePass> {
        let extent = gbuffer.position.extent;
        let output = |name, format| {
            Image::new(
                ctx,
                ImageDesc {
                    name,
                    width: extent.width,
                    height: extent.height,
                    format,
                    usage: vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
                    layers: 1,
                },
            )
        };
        let effect = new_effect_image(ctx, "effect buffer", extent)?;
        let hdr = output("composite radiance (hdr)", HDR_FORMAT)?;
        let ldr = output("composite display (ldr)", LDR_FORMAT)?;
        use Bind::StorageImage;
        let kernel = ComputeKernel::new(
            ctx,
            Self::NAME,
            shaders::COMPOSITE_COMP,
            0,
            &[],
            &[
                Bind::Uniform(uniforms),
                StorageImage(gbuffer.position.view),
                StorageImage(gbuffer.normal.view),
                StorageImage(gbuffer.albedo.view),
                Bind::Sampled {
                    view: shadow.depth.view,
                    sampler: shadow.sampler.sampler,
                    layout: vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
                },
                StorageImage(hdr.view),
                StorageImage(ldr.view),
                StorageImage(effect.view),
                // No comparison yet: the shader never reads it (shading.z).
                StorageImage(effect.view),
            ],
        )?;
        Ok(CompositePass {
            ctx: ctx.clone(),
            kernel,
            hdr,
            ldr,
            effect,
        })
    }

    /// Binds the effect buffer of a split comparison's second method (None:
    /// none; the frame's `shading.z` says which columns read it). The GPU
    /// must no longer use the set (the previous frame has retired).
    pub fn bind_compare(&self, image: Option<&Image>) {
        let view = image.map_or(self.effect.view, |i| i.view);
        self.kernel.rebind(&self.ctx, 8, Bind::StorageImage(view));
    }
}

/// What the composite reads besides its own images this frame.
pub struct CompositeArgs<'a> {
    pub gbuffer: &'a GBuffer,
    pub shadow: &'a Image,
    /// The second side's effect buffer of a split comparison.
    pub compare: Option<&'a Image>,
}

/// Writes `hdr` and `ldr` (GENERAL) whole.
impl Pass<CompositeArgs<'_>> for CompositePass {
    fn name(&self, _: &CompositeArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, args: &CompositeArgs<'_>, io: &mut PassIo) {
        let general = vk::ImageLayout::GENERAL;
        args.gbuffer.declare_read(io);
        declare_sampled(io, args.shadow);
        io.image_read(&self.effect, Access::ComputeRead, general);
        if let Some(c) = args.compare {
            io.image_read(c, Access::ComputeRead, general);
        }
        for out in [&self.hdr, &self.ldr] {
            io.image(out, Access::ComputeWrite, general, Contents::Discard);
        }
        io.check_image("HDR image", &self.hdr);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &CompositeArgs<'_>, _: &mut Scopes<'_>) {
        let extent = self.hdr.extent;
        self.kernel.dispatch(
            cmd,
            &(),
            [extent.width.div_ceil(8), extent.height.div_ceil(8), 1],
        );
    }
}
