//! The occlusion input's per-sample pass (`sample_occlusion.comp`): every
//! surface sample's attribute (`points::occlusion::OcclusionField::
//! sample_attributes`, the CPU oracle), which f2D's gather interpolates at
//! each pixel. Run with f3D, so a frame that re-uses the latent codes
//! re-uses these too.

use super::STORAGE;
use crate::gpu::{
    compute_bindings, Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuResult,
};
use crate::render::point_levels::{GridParams, PointLevels};
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

crate::gpu_struct! {
    pub(super) struct SampleOcclusionConstants {
        grid: GridParams,
        radius: f32,
        area: f32,
        pad: [u32; 2],
    }
}

pub(super) struct SampleOcclusion {
    pipeline: ComputePipeline,
    set: vk::DescriptorSet,
    _pool: DescriptorSets,
    /// One f32 per sample (set 0's capacity).
    pub(super) values: Buffer,
    radius: f32,
}

impl SampleOcclusion {
    pub(super) fn create(
        ctx: &Arc<Context>,
        levels: &PointLevels,
        radius: f32,
    ) -> GpuResult<SampleOcclusion> {
        let values = Buffer::new(
            ctx,
            "network sample occlusion",
            levels.capacity.max(1) as u64 * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        let pool =
            DescriptorSets::new(ctx, "network sample occlusion", &compute_bindings(5, 0), 1)?;
        let set = pool.allocate()?;
        let samples = &levels.sets[0];
        DescriptorWriter::default()
            .buffer(0, STORAGE, &levels.counts)
            .buffer(1, STORAGE, &samples.points)
            .buffer(2, STORAGE, &samples.grid_starts)
            .buffer(3, STORAGE, &samples.grid_entries)
            .buffer(4, STORAGE, &values)
            .write(ctx, set);
        let pipeline = ComputePipeline::specialised(
            ctx,
            "network sample occlusion",
            shaders::SAMPLE_OCCLUSION_COMP,
            &[pool.layout],
            std::mem::size_of::<SampleOcclusionConstants>() as u32,
            &[],
        )?;
        Ok(SampleOcclusion {
            pipeline,
            set,
            _pool: pool,
            values,
            radius,
        })
    }

    /// Every sample of set 0 (`grid`: its grid this frame), each standing
    /// for `area`; dispatched from the set's count.
    pub(super) fn cmd_dispatch(
        &self,
        cmd: vk::CommandBuffer,
        counts: vk::Buffer,
        grid: GridParams,
        area: f32,
    ) {
        let constants = SampleOcclusionConstants {
            grid,
            radius: self.radius,
            area,
            pad: [0; 2],
        };
        self.pipeline.dispatch_indirect_at(
            cmd,
            self.set,
            &constants,
            counts,
            PointLevels::dispatch_offset(0),
        );
    }
}

pub(super) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<SampleOcclusionConstants>(&["sample_occlusion.comp"])]
}
