//! The screen-space baselines the paper compares against (its section 4.1.1,
//! "SS"): SSAO (horizon-based in screen-space slices with GTAO's
//! cosine-weighted slice integral, after [Mit07]/HBAO), SSGI (a one-bounce
//! gather over a 54x54 pixel window with an SSDO-style visibility test,
//! after [RGS09]) and SSSS (a separable sum-of-Gaussians diffusion filter,
//! after [JSG09]). Each is one to three compute dispatches that write the
//! renderer's effect buffer in the units of the path-traced reference
//! (docs/ground-truth.md): AO dimensionless (1 = unoccluded), GI
//! E_indirect in W/m², SSS L_sss in W/(m² sr). docs/screen-space.md gives
//! the formulas, presets and measured times; [`cpu`] is a line-by-line CPU
//! port of every pass, the parity oracle of tests/gpu_screen_space.rs.

pub mod cpu;
mod ssao;
mod ssgi;
mod ssss;

pub use ssao::SsaoParams;
pub use ssgi::SsgiParams;
pub use ssss::{SssProfile, SsssParams, GAUSSIANS};

use super::composite::EFFECT_FORMAT;
use super::gbuffer::GBuffer;
use super::shadow_map::{declare_sampled, ShadowMapPass};
use crate::core::Effect;
use crate::gpu::{
    compute_barrier, Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuResult,
    Image, ImageDesc,
};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use crate::scene::Medium;
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::{Arc, Mutex};

/// Sample counts of the screen-space passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SsQuality {
    /// The paper's settings: SSAO 16 directions x 32 steps; SSGI and SSSS
    /// over a 54x54 window with 45 samples per row (2,025 per pixel).
    #[default]
    Paper,
    /// About 8x cheaper: SSAO 8 x 8; SSGI 15x15 samples over the same
    /// window; SSSS 15 taps per direction.
    Fast,
}

impl SsQuality {
    pub const ALL: [SsQuality; 2] = [SsQuality::Paper, SsQuality::Fast];

    pub fn name(self) -> &'static str {
        match self {
            SsQuality::Paper => "paper",
            SsQuality::Fast => "fast",
        }
    }

    pub fn ssao(self) -> SsaoParams {
        PRESETS[self as usize].0
    }

    pub fn ssgi(self) -> SsgiParams {
        PRESETS[self as usize].1
    }

    pub fn ssss(self) -> SsssParams {
        PRESETS[self as usize].2
    }
}

/// Each quality's parameters, in the order of the enum's variants.
const PRESETS: [(SsaoParams, SsgiParams, SsssParams); 2] = [
    (
        SsaoParams {
            directions: 16,
            steps: 32,
        },
        SsgiParams {
            grid: 45,
            stride: 1.2,
            visibility_steps: 4,
        },
        SsssParams {
            taps: 45,
            stride: 1.2,
        },
    ),
    (
        SsaoParams {
            directions: 8,
            steps: 8,
        },
        SsgiParams {
            grid: 15,
            stride: 3.6,
            visibility_steps: 2,
        },
        SsssParams {
            taps: 15,
            stride: 3.6,
        },
    ),
];

/// Descriptor bindings shared by every screen-space shader (each shader
/// declares the ones it uses): 0 frame uniforms, 1 g-buffer position + id,
/// 2 normal, 3 albedo, 4 shadow maps, 5 effect buffer (written), 6 the
/// direct-light buffer (SSGI, SSSS), 7 SSSS's horizontal results.
const BINDINGS: [(u32, vk::DescriptorType); 8] = [
    (0, vk::DescriptorType::UNIFORM_BUFFER),
    (1, vk::DescriptorType::STORAGE_IMAGE),
    (2, vk::DescriptorType::STORAGE_IMAGE),
    (3, vk::DescriptorType::STORAGE_IMAGE),
    (4, vk::DescriptorType::COMBINED_IMAGE_SAMPLER),
    (5, vk::DescriptorType::STORAGE_IMAGE),
    (6, vk::DescriptorType::STORAGE_IMAGE),
    (7, vk::DescriptorType::STORAGE_BUFFER),
];

/// The format of the direct-light buffer (binding 6).
pub const DIRECT_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The screen-space pass of one effect: its pipelines, descriptors and
/// size-dependent intermediates. `cmd_dispatch` writes the effect buffer.
pub struct ScreenSpacePass {
    ctx: Arc<Context>,
    pub effect: Effect,
    pub quality: SsQuality,
    /// World units (SSAO's search radius; the scene's `ao_radius`).
    pub ao_radius: f32,
    /// The final dispatch (SSAO, SSGI gather, SSSS blur).
    main: ComputePipeline,
    /// SSGI and SSSS: the direct-light pass.
    direct_pipeline: Option<ComputePipeline>,
    _sets: DescriptorSets,
    set: vk::DescriptorSet,
    /// SSGI: outgoing direct radiance; SSSS: irradiance entering the medium.
    direct: Option<Image>,
    /// SSSS: the horizontal pass's per-Gaussian results (4 vec4 per pixel).
    horizontal: Option<Buffer>,
    extent: vk::Extent2D,
    /// SSSS: the fitted profile of the last medium.
    profile: Mutex<Option<(Medium, SssProfile)>>,
}

impl ScreenSpacePass {
    /// GPU timing names, by effect.
    pub const PASSES: [&'static str; 3] = ["SSAO", "SSGI", "SSSS"];

    /// The timing name of the pass of `effect`.
    pub fn name_of(effect: Effect) -> &'static str {
        match effect {
            Effect::Ao => Self::PASSES[0],
            Effect::Gi => Self::PASSES[1],
            Effect::Sss => Self::PASSES[2],
        }
    }

    pub fn name(&self) -> &'static str {
        Self::name_of(self.effect)
    }

    #[allow(clippy::too_many_arguments)]
    pub fn create(
        ctx: &Arc<Context>,
        uniforms: &Buffer,
        gbuffer: &GBuffer,
        shadow: &ShadowMapPass,
        effect_image: &Image,
        effect: Effect,
        ao_radius: f32,
        quality: SsQuality,
    ) -> GpuResult<Self> {
        let name = Self::name_of(effect);
        let c = vk::ShaderStageFlags::COMPUTE;
        let bindings: Vec<_> = BINDINGS.iter().map(|&(b, t)| (b, t, c)).collect();
        let sets = DescriptorSets::new(ctx, name, &bindings, 1)?;
        let set = sets.allocate()?;
        let layouts = [sets.layout];
        let direct = |name| {
            ComputePipeline::with_push::<ssgi::DirectConstants>(
                ctx,
                name,
                shaders::SS_DIRECT_COMP,
                &layouts,
            )
        };
        let (main, direct_pipeline) = match effect {
            Effect::Ao => (
                ComputePipeline::with_push::<ssao::Constants>(
                    ctx,
                    "SSAO",
                    shaders::SS_AO_COMP,
                    &layouts,
                )?,
                None,
            ),
            Effect::Gi => (
                ComputePipeline::with_push::<ssgi::Constants>(
                    ctx,
                    "SSGI gather",
                    shaders::SS_GI_COMP,
                    &layouts,
                )?,
                Some(direct("SSGI direct light")?),
            ),
            Effect::Sss => (
                ComputePipeline::with_push::<ssss::Constants>(
                    ctx,
                    "SSSS blur",
                    shaders::SS_SSS_COMP,
                    &layouts,
                )?,
                Some(direct("SSSS irradiance")?),
            ),
        };
        DescriptorWriter::default()
            .buffer(0, vk::DescriptorType::UNIFORM_BUFFER, uniforms)
            .sampled_image(
                4,
                shadow.depth.view,
                shadow.sampler.sampler,
                vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
            )
            .write(ctx, set);
        let mut pass = ScreenSpacePass {
            ctx: ctx.clone(),
            effect,
            quality,
            ao_radius,
            main,
            direct_pipeline,
            _sets: sets,
            set,
            direct: None,
            horizontal: None,
            extent: effect_image.extent,
            profile: Mutex::new(None),
        };
        pass.resize(gbuffer, effect_image)?;
        Ok(pass)
    }

    /// Recreates the size-dependent intermediates and rebinds the g-buffer
    /// and effect images (after they were recreated). The caller makes sure
    /// the GPU no longer uses the old ones.
    pub fn resize(&mut self, gbuffer: &GBuffer, effect_image: &Image) -> GpuResult<()> {
        let extent = effect_image.extent;
        self.extent = extent;
        let pixels = extent.width as u64 * extent.height as u64;
        self.direct = None;
        self.horizontal = None;
        if self.effect != Effect::Ao {
            self.direct = Some(Image::new(
                &self.ctx,
                ImageDesc {
                    name: match self.effect {
                        Effect::Gi => "SSGI direct radiance",
                        _ => "SSSS irradiance",
                    },
                    width: extent.width,
                    height: extent.height,
                    format: DIRECT_FORMAT,
                    usage: vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
                    layers: 1,
                },
            )?);
        }
        if self.effect == Effect::Sss {
            self.horizontal = Some(Buffer::new(
                &self.ctx,
                "SSSS horizontal",
                pixels * GAUSSIANS as u64 * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
            )?);
        }
        let mut writer = DescriptorWriter::default()
            .storage_image(1, gbuffer.position.view)
            .storage_image(2, gbuffer.normal.view)
            .storage_image(3, gbuffer.albedo.view)
            .storage_image(5, effect_image.view);
        if let Some(d) = &self.direct {
            writer = writer.storage_image(6, d.view);
        }
        if let Some(h) = &self.horizontal {
            writer = writer.buffer(7, vk::DescriptorType::STORAGE_BUFFER, h);
        }
        debug_assert_eq!(effect_image.format, EFFECT_FORMAT);
        writer.write(&self.ctx, self.set);
        Ok(())
    }

    /// The direct-light buffer (SSGI: L_direct = albedo/π · E_direct;
    /// SSSS: E_in on object pixels), GENERAL layout, for tests and debugging.
    pub fn direct_light(&self) -> Option<&Image> {
        self.direct.as_ref()
    }

    /// The SSSS profile of `medium` (cached: the fit runs once per medium).
    pub fn profile(&self, medium: Option<&Medium>) -> SssProfile {
        let Some(m) = medium else {
            return SssProfile::none();
        };
        let mut cache = self.profile.lock().unwrap_or_else(|e| e.into_inner());
        match &*cache {
            Some((cached, p)) if cached == m => *p,
            _ => {
                let p = SssProfile::new(m);
                *cache = Some((*m, p));
                p
            }
        }
    }

    /// Records the pass: writes the effect buffer (rgb in the reference
    /// units; a = 1 on surfaces, 0 where nothing is seen). `medium`: the
    /// object's (SSSS; None gives 0).
    fn cmd_dispatch(&self, cmd: vk::CommandBuffer, medium: Option<&Medium>) {
        let groups = [
            self.extent.width.div_ceil(8),
            self.extent.height.div_ceil(8),
            1,
        ];
        if let (Some(_), Some(pipeline)) = (&self.direct, &self.direct_pipeline) {
            let constants = match self.effect {
                Effect::Sss => ssgi::DirectConstants::irradiance(medium.map_or(1.0, |m| m.ior)),
                _ => ssgi::DirectConstants::radiance(),
            };
            pipeline.dispatch(cmd, self.set, &constants, groups);
            compute_barrier(&self.ctx.device, cmd);
        }
        match self.effect {
            Effect::Ao => {
                let c = ssao::Constants::new(self.quality.ssao(), self.ao_radius);
                self.main.dispatch(cmd, self.set, &c, groups);
            }
            Effect::Gi => {
                let c = ssgi::Constants::new(self.quality.ssgi());
                self.main.dispatch(cmd, self.set, &c, groups);
            }
            Effect::Sss => {
                let profile = self.profile(medium);
                let params = self.quality.ssss();
                let h = ssss::Constants::new(&profile, params, 0);
                self.main.dispatch(cmd, self.set, &h, groups);
                compute_barrier(&self.ctx.device, cmd);
                let v = ssss::Constants::new(&profile, params, 1);
                self.main.dispatch(cmd, self.set, &v, groups);
            }
        }
    }
}

/// What a screen-space pass reads and writes besides its own buffers.
pub struct SsArgs<'a> {
    pub gbuffer: &'a GBuffer,
    pub shadow: &'a Image,
    /// The effect buffer it writes (the one it was created with).
    pub effect: &'a Image,
    /// The object's medium (SSSS).
    pub medium: Option<&'a Medium>,
}

impl Pass<SsArgs<'_>> for ScreenSpacePass {
    fn name(&self, _: &SsArgs<'_>) -> &'static str {
        Self::name_of(self.effect)
    }

    fn io(&self, args: &SsArgs<'_>, io: &mut PassIo) {
        let general = vk::ImageLayout::GENERAL;
        args.gbuffer.declare_read(io);
        declare_sampled(io, args.shadow);
        if let Some(direct) = &self.direct {
            io.image(direct, Access::ComputeWrite, general, Contents::Discard);
        }
        if let Some(h) = &self.horizontal {
            io.buffer(h, Access::ComputeWrite);
        }
        io.image(args.effect, Access::ComputeWrite, general, Contents::Keep);
        io.check_image("effect image", args.effect);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &SsArgs<'_>, _: &mut Scopes<'_>) {
        self.cmd_dispatch(cmd, args.medium);
    }
}

/// The push-constant blocks of this module's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    let mut blocks = ssao::push_constant_blocks();
    blocks.extend(ssgi::push_constant_blocks());
    blocks.extend(ssss::push_constant_blocks());
    blocks
}
