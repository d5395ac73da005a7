//! NaN/Inf check (debug): after the frame, a compute reduction counts the
//! non-finite floats of every buffer and image the passes declared as
//! checked ([`super::PassIo::check_buffer`], [`super::PassIo::check_image`]),
//! one counter per named resource, read back when the frame has retired
//! ([`FiniteCheckPass::report`]). Enabled by `DEEPLIGHT_CHECK_FINITE=1` or
//! `Renderer::set_finite_check`.

use super::{Access, Contents, DeclaredChecks, Pass, PassIo, Scopes};
use crate::gpu::{
    scope_barrier, Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuError,
    GpuResult, SyncScope,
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
#[derive(Debug, Clone)]
pub struct CheckedBuffer {
    pub name: String,
    pub buffer: vk::Buffer,
    pub size: u64,
    pub words_per_item: u32,
    pub items: Items,
}

/// One image to check (RGBA32F, GENERAL layout).
#[derive(Debug, Clone)]
pub struct CheckedImage {
    pub name: String,
    pub image: vk::Image,
    pub extent: vk::Extent2D,
    pub aspect: vk::ImageAspectFlags,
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

/// One checked buffer as the shader sees it.
struct Slot {
    name: String,
    buffer: vk::Buffer,
    size: u64,
    words_per_item: u32,
    items: Items,
}

pub struct FiniteCheckPass {
    pipeline: ComputePipeline,
    pool: DescriptorSets,
    /// Descriptor sets of the current resource list, rebuilt only when the
    /// buffers change (then the passes were rebuilt and the GPU is idle).
    sets: Vec<vk::DescriptorSet>,
    bound: Vec<vk::Buffer>,
    names: Vec<String>,
    /// This frame's slots (images: their copies), from [`Self::prepare`].
    slots: Vec<Slot>,
    /// This frame's images and the buffers they are copied to.
    images: Vec<(CheckedImage, vk::Buffer)>,
    /// The counts buffer of this frame.
    counts: vk::Buffer,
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
            slots: Vec::new(),
            images: Vec::new(),
            counts: no_counts.buffer,
            image_copies: Vec::new(),
            no_counts,
            result,
            ctx: ctx.clone(),
        })
    }

    /// Sizes the image copies and binds the descriptor sets for `checks`
    /// (point-set items counted from its counts buffer) before the pass
    /// records ([`FrameGraph::run`](super::FrameGraph::run) with `checks`).
    pub fn prepare(&mut self, checks: &DeclaredChecks) -> GpuResult<()> {
        let (buffers, images) = (&checks.buffers, &checks.images);
        if buffers.len() + images.len() > MAX_SLOTS {
            return Err(GpuError::Other(format!(
                "finite check: {} resources, at most {MAX_SLOTS}",
                buffers.len() + images.len()
            )));
        }
        // Image copies sized for this frame's images (a resize has idled
        // the GPU before the images change).
        let sizes: Vec<u64> = images
            .iter()
            .map(|im| im.extent.width as u64 * im.extent.height as u64 * 16)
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
            for (im, &size) in images.iter().zip(&sizes) {
                self.image_copies.push(Buffer::new(
                    &self.ctx,
                    &format!("finite check: copy of {}", im.name),
                    size,
                    vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuOnly,
                )?);
            }
        }
        let (counts, _) = checks
            .counts
            .unwrap_or((self.no_counts.buffer, self.no_counts.size));
        self.counts = counts;
        self.slots = buffers
            .iter()
            .map(|b| Slot {
                name: b.name.clone(),
                buffer: b.buffer,
                size: b.size,
                words_per_item: b.words_per_item,
                items: b.items,
            })
            .collect();
        for (im, copy) in images.iter().zip(&self.image_copies) {
            self.slots.push(Slot {
                name: im.name.clone(),
                buffer: copy.buffer,
                size: copy.size,
                words_per_item: 4,
                items: Items::Fixed(im.extent.width * im.extent.height),
            });
        }
        self.images = images
            .iter()
            .cloned()
            .zip(self.image_copies.iter().map(|c| c.buffer))
            .collect();
        let handles: Vec<vk::Buffer> = std::iter::once(counts)
            .chain(self.slots.iter().map(|l| l.buffer))
            .collect();
        if handles != self.bound {
            self.pool.reset()?;
            self.sets.clear();
            for slot in &self.slots {
                let set = self.pool.allocate()?;
                DescriptorWriter::default()
                    .raw_buffer(0, vk::DescriptorType::STORAGE_BUFFER, counts)
                    .raw_buffer(1, vk::DescriptorType::STORAGE_BUFFER, slot.buffer)
                    .buffer(2, vk::DescriptorType::STORAGE_BUFFER, &self.result)
                    .write(&self.ctx, set);
                self.sets.push(set);
            }
            self.bound = handles;
        }
        self.names = self.slots.iter().map(|l| l.name.clone()).collect();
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

/// Reads every checked resource after the passes that wrote them; counts
/// into the host-visible counters.
impl Pass<DeclaredChecks> for FiniteCheckPass {
    fn name(&self, _: &DeclaredChecks) -> &'static str {
        Self::NAME
    }

    fn io(&self, checks: &DeclaredChecks, io: &mut PassIo) {
        if let Some((counts, _)) = checks.counts {
            io.raw_buffer(counts, Access::ComputeRead);
        }
        for b in &checks.buffers {
            io.raw_buffer(b.buffer, Access::ComputeRead);
        }
        for im in &checks.images {
            io.raw_image(
                im.image,
                crate::gpu::color_range(),
                Access::TransferRead,
                vk::ImageLayout::GENERAL,
                Contents::Keep,
            );
        }
        for copy in &self.image_copies {
            io.buffer(copy, Access::TransferWrite);
        }
        io.buffer(&self.result, Access::TransferWrite);
    }

    /// Not timed: a debug check, not part of the frame's cost.
    fn timed(&self, _: &DeclaredChecks) -> bool {
        false
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &DeclaredChecks, _: &mut Scopes<'_>) {
        let device = &self.ctx.device;
        unsafe { device.cmd_fill_buffer(cmd, self.result.buffer, 0, vk::WHOLE_SIZE, 0) };
        for (im, copy) in &self.images {
            crate::gpu::cmd_copy_image_to_buffer(
                device,
                cmd,
                (im.image, im.aspect, vk::ImageLayout::GENERAL),
                im.extent,
                *copy,
            );
        }
        // The copies and the cleared counters before the reduction.
        scope_barrier(
            device,
            cmd,
            SyncScope::TRANSFER_WRITE,
            SyncScope::COMPUTE_READ_WRITE,
        );
        for (slot_index, (slot, &set)) in self.slots.iter().zip(&self.sets).enumerate() {
            let (set_index, n) = match slot.items {
                Items::Set(s) => (s as u32, 0),
                Items::Fixed(n) => (u32::MAX, n),
            };
            // Enough groups for the largest possible count; the shader
            // strides over the rest.
            let max_words = (slot.size / 4).min(1 << 24) as u32;
            let constants = Constants {
                set_index,
                items: n,
                words_per_item: slot.words_per_item,
                slot: slot_index as u32,
            };
            self.pipeline.dispatch(
                cmd,
                set,
                &constants,
                [max_words.div_ceil(256).clamp(1, 1024), 1, 1],
            );
        }
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "check_finite.comp",
    ])]
}
