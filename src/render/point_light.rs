//! Light at points: the network's per-point inputs for this frame — direct
//! irradiance at the L0 points from the scene's lights with this frame's
//! shadow maps, the light scale (mean direct luminance, the input
//! normalisation of src/net/features.rs) and the input rows x0 in the layout
//! the network passes read (row = point * colours + channel).

use super::point_levels::PointLevels;
use super::shadow_map::{declare_sampled, ShadowMapPass};
use super::uniforms::{EFFECT_AO, EFFECT_GI, EFFECT_SSS};
use crate::core::Effect;
use crate::gpu::{
    compute_barrier, memory_barrier, Bind, Buffer, ComputeKernel, Context, GpuResult, Image,
};
use crate::graph::{Access, Items, Pass, PassIo, Scopes};
use crate::scene::Medium;
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

crate::gpu_struct! {
    struct InputConstants {
        effect: u32,
        colours: u32,
        inputs: u32,
        pad: u32,
        sigma_a: [f32; 4],
        /// w: ior.
        sigma_s: [f32; 4],
    }
}

pub struct PointLightPass {
    ctx: Arc<Context>,
    direct_kernel: ComputeKernel,
    scale_kernel: ComputeKernel,
    inputs_kernel: ComputeKernel,
    /// vec4[capacity]: E_direct (rgb) and shadow visibility (a) per L0 point.
    pub direct: Buffer,
    /// One f32: the light scale (1 for AO).
    pub light_scale: Buffer,
    /// f32[capacity * colours * inputs]: the network's inputs x0.
    pub x0: Buffer,
    pub effect: Effect,
}

impl PointLightPass {
    pub const NAME: &'static str = "light at points";

    pub fn create(
        ctx: &Arc<Context>,
        uniforms: &Buffer,
        shadow: &ShadowMapPass,
        levels: &PointLevels,
        effect: Effect,
    ) -> GpuResult<PointLightPass> {
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC;
        let cap = levels.capacity as u64;
        let buf = |name: &str, bytes: u64| {
            Buffer::new(
                ctx,
                name,
                bytes.max(4),
                usage | vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuOnly,
            )
        };
        let direct = buf("light at points: direct irradiance", cap * 16)?;
        let light_scale = buf("light at points: light scale", 4)?;
        let rows = cap * effect.channels() as u64 * effect.point_inputs() as u64;
        let x0 = buf("light at points: network inputs x0", rows * 4)?;
        let l0 = &levels.sets[1].points;

        let shadow_map = Bind::Sampled {
            view: shadow.depth.view,
            sampler: shadow.sampler.sampler,
            layout: vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
        };
        use Bind::{Storage, Uniform};
        let counts = &levels.counts;
        Ok(PointLightPass {
            direct_kernel: ComputeKernel::new(
                ctx,
                "light at points: direct",
                shaders::POINT_DIRECT_COMP,
                0,
                &[],
                &[
                    Uniform(uniforms),
                    shadow_map,
                    Storage(counts),
                    Storage(l0),
                    Storage(&direct),
                ],
            )?,
            scale_kernel: ComputeKernel::new(
                ctx,
                "light at points: scale",
                shaders::POINT_SCALE_COMP,
                0,
                &[],
                &[Storage(counts), Storage(&direct), Storage(&light_scale)],
            )?,
            inputs_kernel: ComputeKernel::new(
                ctx,
                "light at points: inputs",
                shaders::POINT_INPUTS_COMP,
                std::mem::size_of::<InputConstants>() as u32,
                &[],
                &[
                    Uniform(uniforms),
                    Storage(counts),
                    Storage(l0),
                    Storage(&direct),
                    Storage(&light_scale),
                    Storage(&x0),
                ],
            )?,
            direct,
            light_scale,
            x0,
            effect,
            ctx: ctx.clone(),
        })
    }

    /// Records direct light (GI, SSS), the light scale and x0 for the L0
    /// points of `levels`. `medium`: the object's (SSS).
    fn cmd_dispatch(&self, cmd: vk::CommandBuffer, levels: &PointLevels, medium: Option<&Medium>) {
        let l0_args = PointLevels::dispatch_offset(1);
        let effect = match self.effect {
            Effect::Ao => EFFECT_AO,
            Effect::Gi => EFFECT_GI,
            Effect::Sss => EFFECT_SSS,
        };
        if self.effect == Effect::Ao {
            // AO's inputs are normals only; its scale is 1.
            unsafe {
                self.ctx.device.cmd_fill_buffer(
                    cmd,
                    self.light_scale.buffer,
                    0,
                    4,
                    1.0f32.to_bits(),
                )
            };
            // A fill is a transfer command (not CLEAR, which is for image
            // clears: the synchronisation layer flagged that barrier).
            memory_barrier(
                &self.ctx.device,
                cmd,
                vk::PipelineStageFlags2::TRANSFER,
                vk::AccessFlags2::TRANSFER_WRITE,
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_READ,
            );
        } else {
            self.direct_kernel
                .dispatch_indirect(cmd, &(), &levels.counts, l0_args);
            compute_barrier(&self.ctx.device, cmd);
            self.scale_kernel.dispatch(cmd, &(), [1, 1, 1]);
            compute_barrier(&self.ctx.device, cmd);
        }
        let m = medium.copied().unwrap_or(Medium {
            sigma_a: glam::Vec3::ZERO,
            sigma_s: glam::Vec3::ZERO,
            ior: 1.0,
        });
        let constants = InputConstants {
            effect,
            colours: self.effect.channels() as u32,
            inputs: self.effect.point_inputs() as u32,
            pad: 0,
            sigma_a: m.sigma_a.extend(0.0).to_array(),
            sigma_s: m.sigma_s.extend(m.ior).to_array(),
        };
        self.inputs_kernel
            .dispatch_indirect(cmd, &constants, &levels.counts, l0_args);
    }
}

/// What the light at points reads this frame.
pub struct LightArgs<'a> {
    /// The hierarchy of this frame (built before).
    pub levels: &'a PointLevels,
    /// The shadow maps of this frame.
    pub shadow: &'a Image,
    /// The object's medium (SSS).
    pub medium: Option<&'a Medium>,
}

impl Pass<LightArgs<'_>> for PointLightPass {
    fn name(&self, _: &LightArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, args: &LightArgs<'_>, io: &mut PassIo) {
        args.levels.declare_read(io);
        declare_sampled(io, args.shadow);
        let capacity = args.levels.capacity as u64;
        let per_l0 = |b: &Buffer| (b.size / (4 * capacity)).max(1) as u32;
        // AO's inputs are normals only: it never writes `direct`, and
        // fills its scale.
        if self.effect == Effect::Ao {
            io.buffer(&self.light_scale, Access::TransferWrite);
        } else {
            io.buffer(&self.direct, Access::ComputeWrite)
                .buffer(&self.light_scale, Access::ComputeWrite);
            io.check_buffer(
                &self.direct.name,
                &self.direct,
                per_l0(&self.direct),
                Items::Set(1),
            );
        }
        io.buffer(&self.light_scale, Access::ComputeRead)
            .buffer(&self.x0, Access::ComputeWrite);
        io.check_buffer(
            &self.light_scale.name,
            &self.light_scale,
            1,
            Items::Fixed(1),
        );
        io.check_buffer(&self.x0.name, &self.x0, per_l0(&self.x0), Items::Set(1));
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &LightArgs<'_>, _: &mut Scopes<'_>) {
        self.cmd_dispatch(cmd, args.levels, args.medium);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<InputConstants>(&[
        "point_inputs.comp",
    ])]
}
