//! The sample-set mean: with several sets of fixed samples
//! ([`crate::core::sample_sets`]) the first set's f2D writes the effect
//! buffer and every further set's its own image; this pass writes the mean
//! of them all into the effect buffer in one dispatch
//! (`sample_set_mean.comp`; CPU oracle
//! [`sample_set_mean`](crate::core::sample_sets::sample_set_mean)).

use crate::core::sample_sets::MAX_SAMPLE_SETS;
use crate::gpu::{Bind, ComputeKernel, Context, GpuResult, Image};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use std::sync::Arc;

crate::gpu_struct! {
    struct MeanConstants {
        width: u32,
        height: u32,
    }
}

crate::gpu_struct! {
    struct MeanSpecConstants {
        /// Further sets bound (1 .. MAX_SAMPLE_SETS - 1).
        further: u32,
    }
}

pub struct SampleSetMeanPass {
    kernel: ComputeKernel,
    extent: vk::Extent2D,
}

impl SampleSetMeanPass {
    pub const NAME: &'static str = "sample-set mean";

    /// `mean`: the effect buffer (the first set's output, then the mean);
    /// `sets`: the further sets' images, in set order, of `mean`'s size
    /// (1 to `MAX_SAMPLE_SETS - 1` of them).
    pub fn create(ctx: &Arc<Context>, mean: &Image, sets: &[&Image]) -> GpuResult<Self> {
        let err = |m: String| crate::gpu::GpuError::Other(format!("sample-set mean: {m}"));
        if sets.is_empty() || sets.len() >= MAX_SAMPLE_SETS as usize {
            return Err(err(format!(
                "{} further sets; 1 to {} can be averaged",
                sets.len(),
                MAX_SAMPLE_SETS - 1
            )));
        }
        if let Some(set) = sets.iter().find(|s| s.extent != mean.extent) {
            return Err(err(format!(
                "image '{}' is {}x{}, the effect buffer {}x{}",
                set.name,
                set.extent.width,
                set.extent.height,
                mean.extent.width,
                mean.extent.height
            )));
        }
        let mut binds = vec![Bind::StorageImage(mean.view)];
        binds.extend(
            (0..MAX_SAMPLE_SETS as usize - 1)
                .map(|i| Bind::StorageImage(sets[i.min(sets.len() - 1)].view)),
        );
        let spec = MeanSpecConstants {
            further: sets.len() as u32,
        };
        let kernel = ComputeKernel::new(
            ctx,
            Self::NAME,
            shaders::SAMPLE_SET_MEAN_COMP,
            std::mem::size_of::<MeanConstants>() as u32,
            crate::gpu::spec_words(&spec),
            &binds,
        )?;
        Ok(SampleSetMeanPass {
            kernel,
            extent: mean.extent,
        })
    }
}

/// The images of one frame: the effect buffer and the further sets'.
pub struct MeanArgs<'a> {
    pub mean: &'a Image,
    pub sets: Vec<&'a Image>,
}

impl Pass<MeanArgs<'_>> for SampleSetMeanPass {
    fn name(&self, _: &MeanArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, args: &MeanArgs<'_>, io: &mut PassIo) {
        let general = vk::ImageLayout::GENERAL;
        for set in &args.sets {
            io.image_read(set, Access::ComputeRead, general);
        }
        io.image(args.mean, Access::ComputeWrite, general, Contents::Keep);
        io.check_image("effect image", args.mean);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &MeanArgs<'_>, _: &mut Scopes<'_>) {
        let c = MeanConstants {
            width: self.extent.width,
            height: self.extent.height,
        };
        let groups = [
            self.extent.width.div_ceil(8),
            self.extent.height.div_ceil(8),
            1,
        ];
        self.kernel.dispatch(cmd, &c, groups);
    }
}

/// The push-constant block of this file's shader (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<MeanConstants>(&[
        "sample_set_mean.comp",
    ])]
}

/// The specialisation constants of this file's shader (tests/gpu_layouts.rs).
pub(crate) fn spec_constant_blocks() -> Vec<crate::gpu::SpecConstantBlock> {
    vec![crate::gpu::SpecConstantBlock::of::<MeanSpecConstants>(
        "sample_set_mean.comp",
    )]
}
