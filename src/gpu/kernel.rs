//! A compute kernel: a pipeline and the one descriptor set it reads. Its
//! bindings are listed once; the set layout, the pool and the descriptor
//! writes all follow from that list.

use super::{Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuResult};
use ash::vk;
use std::sync::Arc;

/// What one binding of a [`ComputeKernel`]'s set holds.
pub enum Bind<'a> {
    Uniform(&'a Buffer),
    Storage(&'a Buffer),
    /// A storage image, in GENERAL layout.
    StorageImage(vk::ImageView),
    /// A combined image sampler, read in `layout`.
    Sampled {
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    },
}

impl Bind<'_> {
    fn descriptor_type(&self) -> vk::DescriptorType {
        match self {
            Bind::Uniform(_) => vk::DescriptorType::UNIFORM_BUFFER,
            Bind::Storage(_) => vk::DescriptorType::STORAGE_BUFFER,
            Bind::StorageImage(_) => vk::DescriptorType::STORAGE_IMAGE,
            Bind::Sampled { .. } => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        }
    }

    fn write(&self, writer: DescriptorWriter, binding: u32) -> DescriptorWriter {
        match *self {
            Bind::Uniform(b) => writer.buffer(binding, vk::DescriptorType::UNIFORM_BUFFER, b),
            Bind::Storage(b) => writer.buffer(binding, vk::DescriptorType::STORAGE_BUFFER, b),
            Bind::StorageImage(view) => writer.storage_image(binding, view),
            Bind::Sampled {
                view,
                sampler,
                layout,
            } => writer.sampled_image(binding, view, sampler, layout),
        }
    }
}

/// A compute pipeline with its descriptor set (binding `i` is the `i`-th
/// [`Bind`] it was created with); both freed on drop, pipeline first.
pub struct ComputeKernel {
    pub pipeline: ComputePipeline,
    pub set: vk::DescriptorSet,
    _sets: DescriptorSets,
}

impl ComputeKernel {
    /// `name` names the pipeline, the set layout and the pool (timings,
    /// validation messages); `spec`: specialisation words, as
    /// [`ComputePipeline::specialised`].
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        spirv: &[u8],
        push_constant_bytes: u32,
        spec: &[u32],
        bindings: &[Bind],
    ) -> GpuResult<ComputeKernel> {
        let layout: Vec<_> = (0u32..)
            .zip(bindings)
            .map(|(i, b)| (i, b.descriptor_type(), vk::ShaderStageFlags::COMPUTE))
            .collect();
        let sets = DescriptorSets::new(ctx, name, &layout, 1)?;
        let set = sets.allocate()?;
        (0u32..)
            .zip(bindings)
            .fold(DescriptorWriter::default(), |w, (i, b)| b.write(w, i))
            .write(ctx, set);
        let pipeline = ComputePipeline::specialised(
            ctx,
            name,
            spirv,
            &[sets.layout],
            push_constant_bytes,
            spec,
        )?;
        Ok(ComputeKernel {
            pipeline,
            set,
            _sets: sets,
        })
    }

    /// Rewrites binding `binding` of the set (the GPU must no longer use it).
    pub fn rebind(&self, ctx: &Context, binding: u32, bind: Bind) {
        bind.write(DescriptorWriter::default(), binding)
            .write(ctx, self.set);
    }

    /// Binds the pipeline and the set, pushes `constants`, dispatches `groups`.
    pub fn dispatch<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        constants: &T,
        groups: [u32; 3],
    ) {
        self.pipeline.dispatch(cmd, self.set, constants, groups);
    }

    /// [`Self::dispatch`] with the group counts read on the GPU from `args`
    /// at byte `offset`.
    pub fn dispatch_indirect<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        constants: &T,
        args: &Buffer,
        offset: u64,
    ) {
        self.pipeline
            .dispatch_indirect(cmd, self.set, constants, args, offset);
    }
}
