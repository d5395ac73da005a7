//! Command-buffer helpers: one-shot submission and image layout transitions.

use super::{Context, GpuResult, VkContext};
use ash::vk;

/// Records commands with `record`, submits them and waits for completion.
pub fn one_shot<R>(
    ctx: &Context,
    record: impl FnOnce(vk::CommandBuffer) -> GpuResult<R>,
) -> GpuResult<R> {
    let device = &ctx.device;
    let cmd = unsafe {
        device.allocate_command_buffers(
            &vk::CommandBufferAllocateInfo::default()
                .command_pool(ctx.command_pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1),
        )
    }
    .vk("vkAllocateCommandBuffers")?[0];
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

/// One image layout transition with explicit stages and accesses (sync2).
#[derive(Clone, Copy)]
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
    let dep = vk::DependencyInfo::default().image_memory_barriers(&barriers);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dep) };
}

/// A global memory barrier (buffer writes -> reads between passes).
/// Makes this command buffer's transfer writes visible to the host (a
/// readback mapped after the fence).
pub fn host_read_barrier(device: &ash::Device, cmd: vk::CommandBuffer) {
    memory_barrier(
        device,
        cmd,
        vk::PipelineStageFlags2::TRANSFER,
        vk::AccessFlags2::TRANSFER_WRITE,
        vk::PipelineStageFlags2::HOST,
        vk::AccessFlags2::HOST_READ,
    );
}

pub fn memory_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    src_stage: vk::PipelineStageFlags2,
    src_access: vk::AccessFlags2,
    dst_stage: vk::PipelineStageFlags2,
    dst_access: vk::AccessFlags2,
) {
    let barrier = [vk::MemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)];
    let dep = vk::DependencyInfo::default().memory_barriers(&barrier);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dep) };
}
