//! Command-buffer helpers: one-shot submission and image layout transitions.

use super::{Context, GpuResult, VkContext};
use ash::vk;

/// Records commands with `record`, submits them and waits for completion.
pub fn one_shot<R>(
    ctx: &Context,
    record: impl FnOnce(vk::CommandBuffer) -> GpuResult<R>,
) -> GpuResult<R> {
    let device = &ctx.device;
    let cmd = allocate_command_buffer(ctx)?;
    let result = (|| {
        unsafe {
            device.begin_command_buffer(
                cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
        }
        .vk("vkBeginCommandBuffer")?;
        let r = record(cmd)?;
        unsafe { device.end_command_buffer(cmd) }.vk("vkEndCommandBuffer")?;
        let fence = unsafe { device.create_fence(&vk::FenceCreateInfo::default(), None) }
            .vk("vkCreateFence")?;
        let cmds = [cmd];
        let submit = vk::SubmitInfo::default().command_buffers(&cmds);
        let submitted = unsafe { device.queue_submit(ctx.queue, &[submit], fence) }
            .vk("vkQueueSubmit")
            .and_then(|_| {
                unsafe { device.wait_for_fences(&[fence], true, u64::MAX) }.vk("vkWaitForFences")
            });
        unsafe { device.destroy_fence(fence, None) };
        submitted.map(|_| r)
    })();
    unsafe { device.free_command_buffers(ctx.command_pool, &[cmd]) };
    result
}

/// One primary command buffer from the context's pool.
pub fn allocate_command_buffer(ctx: &Context) -> GpuResult<vk::CommandBuffer> {
    let cmd = unsafe {
        ctx.device.allocate_command_buffers(
            &vk::CommandBufferAllocateInfo::default()
                .command_pool(ctx.command_pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1),
        )
    }
    .vk("vkAllocateCommandBuffers")?;
    Ok(cmd[0])
}

/// One image layout transition with explicit stages and accesses (sync2).
#[derive(Debug, Clone, Copy)]
pub struct Transition {
    pub image: vk::Image,
    pub range: vk::ImageSubresourceRange,
    pub old: vk::ImageLayout,
    pub new: vk::ImageLayout,
    pub src_stage: vk::PipelineStageFlags2,
    pub src_access: vk::AccessFlags2,
    pub dst_stage: vk::PipelineStageFlags2,
    pub dst_access: vk::AccessFlags2,
}

pub fn transition(device: &ash::Device, cmd: vk::CommandBuffer, transitions: &[Transition]) {
    pipeline_barrier(device, cmd, None, transitions);
}

/// One `vkCmdPipelineBarrier2`: an optional global memory barrier and the
/// image layout transitions.
pub fn pipeline_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    memory: Option<vk::MemoryBarrier2>,
    transitions: &[Transition],
) {
    let barriers: Vec<vk::ImageMemoryBarrier2> = transitions
        .iter()
        .map(|t| {
            vk::ImageMemoryBarrier2::default()
                .image(t.image)
                .subresource_range(t.range)
                .old_layout(t.old)
                .new_layout(t.new)
                .src_stage_mask(t.src_stage)
                .src_access_mask(t.src_access)
                .dst_stage_mask(t.dst_stage)
                .dst_access_mask(t.dst_access)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        })
        .collect();
    let memory: Vec<vk::MemoryBarrier2> = memory.into_iter().collect();
    let dep = vk::DependencyInfo::default()
        .memory_barriers(&memory)
        .image_memory_barriers(&barriers);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dep) };
}

/// The stages of one side of a memory dependency and the accesses at them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncScope {
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
}

// The scopes the one-off barriers of several passes share.
impl SyncScope {
    /// Copies, fills and clears.
    pub const TRANSFER_WRITE: SyncScope = SyncScope {
        stage: vk::PipelineStageFlags2::TRANSFER,
        access: vk::AccessFlags2::TRANSFER_WRITE,
    };
    /// Host reads of mapped memory (after the fence).
    pub const HOST_READ: SyncScope = SyncScope {
        stage: vk::PipelineStageFlags2::HOST,
        access: vk::AccessFlags2::HOST_READ,
    };
    /// Storage writes of compute shaders.
    pub const COMPUTE_WRITE: SyncScope = SyncScope {
        stage: vk::PipelineStageFlags2::COMPUTE_SHADER,
        access: vk::AccessFlags2::SHADER_STORAGE_WRITE,
    };
    /// Storage reads and writes of compute shaders.
    pub const COMPUTE_READ_WRITE: SyncScope = SyncScope {
        stage: vk::PipelineStageFlags2::COMPUTE_SHADER,
        // `|` is not const for ash's flags.
        access: vk::AccessFlags2::from_raw(
            vk::AccessFlags2::SHADER_STORAGE_READ.as_raw()
                | vk::AccessFlags2::SHADER_STORAGE_WRITE.as_raw(),
        ),
    };
}

/// Makes this command buffer's transfer writes visible to the host (a
/// readback mapped after the fence).
pub fn host_read_barrier(device: &ash::Device, cmd: vk::CommandBuffer) {
    scope_barrier(device, cmd, SyncScope::TRANSFER_WRITE, SyncScope::HOST_READ);
}

/// A global memory barrier (buffer writes -> reads between passes).
pub fn memory_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    src_stage: vk::PipelineStageFlags2,
    src_access: vk::AccessFlags2,
    dst_stage: vk::PipelineStageFlags2,
    dst_access: vk::AccessFlags2,
) {
    let barrier = vk::MemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access);
    pipeline_barrier(device, cmd, Some(barrier), &[]);
}

/// [`memory_barrier`] from the scope `src` to the scope `dst`.
pub fn scope_barrier(device: &ash::Device, cmd: vk::CommandBuffer, src: SyncScope, dst: SyncScope) {
    memory_barrier(device, cmd, src.stage, src.access, dst.stage, dst.access);
}

/// Mip 0, layer 0 of a colour image.
pub fn color_range() -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: 0,
        layer_count: 1,
    }
}

/// Compute writes before the next dispatch's reads and writes (between the
/// dispatches of one pass).
pub fn compute_barrier(device: &ash::Device, cmd: vk::CommandBuffer) {
    scope_barrier(
        device,
        cmd,
        SyncScope::COMPUTE_WRITE,
        SyncScope::COMPUTE_READ_WRITE,
    );
}

/// Records the copy of mip 0, layer 0 of `image` (`extent`, in `layout`)
/// into `buffer`, tightly packed rows; no barrier.
pub fn cmd_copy_image_to_buffer(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    (image, aspect, layout): (vk::Image, vk::ImageAspectFlags, vk::ImageLayout),
    extent: vk::Extent2D,
    buffer: vk::Buffer,
) {
    let region = vk::BufferImageCopy {
        buffer_offset: 0,
        buffer_row_length: 0,
        buffer_image_height: 0,
        image_subresource: vk::ImageSubresourceLayers {
            aspect_mask: aspect,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        },
        image_offset: vk::Offset3D::default(),
        image_extent: vk::Extent3D {
            width: extent.width,
            height: extent.height,
            depth: 1,
        },
    };
    unsafe { device.cmd_copy_image_to_buffer(cmd, image, layout, buffer, &[region]) };
}

/// A depth attachment of dynamic rendering cleared to the far plane (1.0);
/// `store` says whether a later pass reads it.
pub fn cleared_depth_attachment(
    view: vk::ImageView,
    store: vk::AttachmentStoreOp,
) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(store)
        .clear_value(vk::ClearValue {
            depth_stencil: vk::ClearDepthStencilValue {
                depth: 1.0,
                stencil: 0,
            },
        })
}
