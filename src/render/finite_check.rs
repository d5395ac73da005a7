//! NaN/Inf check (debug): after the frame, a compute reduction counts the
//! non-finite floats of every float buffer and image of the learned and
//! screen-space passes, one counter per named resource, read back when the
//! frame has retired ([`FiniteCheckPass::report`]). Enabled by
//! `DEEPLIGHT_CHECK_FINITE=1` or [`super::Renderer::set_finite_check`].

use crate::gpu::{
    memory_barrier, Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuError,
    GpuResult, Image,
};
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// How many items of a checked buffer hold this frame's values.
#[derive(Debug, Clone, Copy)]
pub enum Items {
    /// The count of point set `s` (read on the GPU from the counts buffer):
    /// the tail past it is stale or uninitialised and not checked.
    Set(usize),
    Fixed(u32),
}

/// One buffer to check: `words_per_item` f32 per item.
pub struct Checked<'a> {
    pub name: String,
    pub buffer: &'a Buffer,
    pub words_per_item: u32,
    pub items: Items,
}

crate::gpu_struct! {
    struct Constants {
        set_index: u32,
        items: u32,
        words_per_item: u32,
        slot: u32,
    }
}

/// Resources one frame can check at most (learned: 16; images: 2).
const MAX_SLOTS: usize = 32;

pub struct FiniteCheckPass {
    pipeline: ComputePipeline,
    pool: DescriptorSets,
    /// Descriptor sets of the current resource list, rebuilt only when the
    /// buffers change (then the passes were rebuilt and the GPU is idle).
    sets: Vec<vk::DescriptorSet>,
    bound: Vec<vk::Buffer>,
    names: Vec<String>,
    /// Images are copied here (then checked as buffers).
    image_copies: Vec<Buffer>,
    /// A zero SetCounts for frames without a point hierarchy.
    no_counts: Buffer,
    result: Buffer,
    ctx: Arc<Context>,
}

impl FiniteCheckPass {
    pub const NAME: &'static str = "finite check";

    pub fn create(ctx: &Arc<Context>) -> GpuResult<FiniteCheckPass> {
        let s = vk::DescriptorType::STORAGE_BUFFER;
        let c = vk::ShaderStageFlags::COMPUTE;
        let pool = DescriptorSets::new(
            ctx,
            Self::NAME,
            &[(0, s, c), (1, s, c), (2, s, c)],
            MAX_SLOTS as u32,
        )?;
        let pipeline = ComputePipeline::new(
            ctx,
            Self::NAME,
            shaders::CHECK_FINITE_COMP,
            &[pool.layout],
            std::mem::size_of::<Constants>() as u32,
        )?;
        let no_counts = Buffer::with_data(
            ctx,
            "finite check: no counts",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            &[0u32; 64],
        )?;
        let result = Buffer::new(
            ctx,
            "finite check: counters",
            (MAX_SLOTS * 4) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        Ok(FiniteCheckPass {
            pipeline,
            pool,
            sets: Vec::new(),
            bound: Vec::new(),
            names: Vec::new(),
            image_copies: Vec::new(),
            no_counts,
            result,
            ctx: ctx.clone(),
        })
    }

    /// Records the check of `buffers` (point-set items counted from
    /// `counts`, a SetCounts buffer) and `images` (RGBA32F, GENERAL layout),
    /// after every pass that writes them.
    pub fn cmd_check(
        &mut self,
        cmd: vk::CommandBuffer,
        counts: Option<&Buffer>,
        buffers: &[Checked<'_>],
        images: &[(&str, &Image)],
    ) -> GpuResult<()> {
        if buffers.len() + images.len() > MAX_SLOTS {
            return Err(GpuError::Other(format!(
                "finite check: {} resources, at most {MAX_SLOTS}",
                buffers.len() + images.len()
            )));
        }
        let device = &self.ctx.device;
        // Image copies sized for this frame's images (a resize has idled
        // the GPU before the images change).
        let sizes: Vec<u64> = images
            .iter()
            .map(|(_, im)| im.extent.width as u64 * im.extent.height as u64 * 16)
            .collect();
        if self.image_copies.len() != images.len()
            || self
                .image_copies
                .iter()
                .zip(&sizes)
                .any(|(b, &s)| b.size != s)
        {
            self.image_copies.clear();
            self.bound.clear();
            for ((name, _), &size) in images.iter().zip(&sizes) {
                self.image_copies.push(Buffer::new(
                    &self.ctx,
                    &format!("finite check: copy of {name}"),
                    size,
                    vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuOnly,
                )?);
            }
        }
        let counts = counts.unwrap_or(&self.no_counts);
        let mut list: Vec<(String, &Buffer, u32, Items)> = buffers
            .iter()
            .map(|b| (b.name.clone(), b.buffer, b.words_per_item, b.items))
            .collect();
        for ((name, im), copy) in images.iter().zip(&self.image_copies) {
            let texels = im.extent.width * im.extent.height;
            list.push((name.to_string(), copy, 4, Items::Fixed(texels)));
        }
        let handles: Vec<vk::Buffer> = std::iter::once(counts.buffer)
            .chain(list.iter().map(|l| l.1.buffer))
            .collect();
        if handles != self.bound {
            self.pool.reset()?;
            self.sets.clear();
            for (_, buffer, _, _) in &list {
                let set = self.pool.allocate()?;
                DescriptorWriter::default()
                    .buffer(0, vk::DescriptorType::STORAGE_BUFFER, counts)
                    .buffer(1, vk::DescriptorType::STORAGE_BUFFER, buffer)
                    .buffer(2, vk::DescriptorType::STORAGE_BUFFER, &self.result)
                    .write(&self.ctx, set);
                self.sets.push(set);
            }
            self.bound = handles;
        }
        self.names = list.iter().map(|l| l.0.clone()).collect();

        memory_barrier(
            device,
            cmd,
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_WRITE,
            vk::PipelineStageFlags2::TRANSFER | vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::TRANSFER_READ
                | vk::AccessFlags2::TRANSFER_WRITE
                | vk::AccessFlags2::SHADER_STORAGE_READ,
        );
        unsafe { device.cmd_fill_buffer(cmd, self.result.buffer, 0, vk::WHOLE_SIZE, 0) };
        for ((_, im), copy) in images.iter().zip(&self.image_copies) {
            let region = vk::BufferImageCopy {
                buffer_offset: 0,
                buffer_row_length: 0,
                buffer_image_height: 0,
                image_subresource: vk::ImageSubresourceLayers {
                    aspect_mask: im.aspect(),
                    mip_level: 0,
                    base_array_layer: 0,
                    layer_count: 1,
                },
                image_offset: vk::Offset3D::default(),
                image_extent: vk::Extent3D {
                    width: im.extent.width,
                    height: im.extent.height,
                    depth: 1,
                },
            };
            unsafe {
                device.cmd_copy_image_to_buffer(
                    cmd,
                    im.image,
                    vk::ImageLayout::GENERAL,
                    copy.buffer,
                    &[region],
                )
            };
        }
        memory_barrier(
            device,
            cmd,
            vk::PipelineStageFlags2::TRANSFER,
            vk::AccessFlags2::TRANSFER_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_READ | vk::AccessFlags2::SHADER_STORAGE_WRITE,
        );
        for (slot, ((_, buffer, words, items), &set)) in list.iter().zip(&self.sets).enumerate() {
            let (set_index, n) = match *items {
                Items::Set(s) => (s as u32, 0),
                Items::Fixed(n) => (u32::MAX, n),
            };
            // Enough groups for the largest possible count; the shader
            // strides over the rest.
            let max_words = (buffer.size / 4).min(1 << 24) as u32;
            let constants = Constants {
                set_index,
                items: n,
                words_per_item: *words,
                slot: slot as u32,
            };
            self.pipeline.dispatch(
                cmd,
                set,
                &constants,
                [max_words.div_ceil(256).clamp(1, 1024), 1, 1],
            );
        }
        memory_barrier(
            device,
            cmd,
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_WRITE,
            vk::PipelineStageFlags2::HOST,
            vk::AccessFlags2::HOST_READ,
        );
        Ok(())
    }

    /// The non-finite count per checked resource of the last retired frame.
    pub fn counts(&self) -> GpuResult<Vec<(String, u32)>> {
        let bytes = self.result.read_bytes()?;
        let counters: &[u32] = bytemuck::cast_slice(&bytes[..MAX_SLOTS * 4]);
        Ok(self
            .names
            .iter()
            .zip(counters)
            .map(|(n, &c)| (n.clone(), c))
            .collect())
    }

    /// An error naming every resource with NaN/Inf values in the last
    /// retired frame.
    pub fn report(&self) -> GpuResult<()> {
        let bad: Vec<String> = self
            .counts()?
            .into_iter()
            .filter(|(_, c)| *c > 0)
            .map(|(n, c)| format!("'{n}': {c} NaN/Inf values"))
            .collect();
        if bad.is_empty() {
            Ok(())
        } else {
            Err(GpuError::Other(format!(
                "non-finite values after the frame (DEEPLIGHT_CHECK_FINITE): {}",
                bad.join(", ")
            )))
        }
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "check_finite.comp",
    ])]
}
