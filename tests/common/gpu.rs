//! Buffer plumbing of the GPU tests: upload, read back, and the copy and
//! barrier that make a transfer visible to the host.

use ash::vk;
use deeplight::gpu::{host_read_barrier, one_shot, Buffer, Context};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// A storage buffer holding `data` (also a copy source, to read it back).
pub fn storage_buffer<T: bytemuck::Pod>(ctx: &Arc<Context>, name: &str, data: &[T]) -> Buffer {
    Buffer::with_data(
        ctx,
        name,
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
        data,
    )
    .unwrap()
}

/// A host-visible buffer of `bytes` to copy GPU results into.
pub fn readback(ctx: &Arc<Context>, name: &str, bytes: u64) -> Buffer {
    Buffer::new(
        ctx,
        name,
        bytes,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )
    .unwrap()
}

/// Records a copy of all of `src` to the start of `dst`.
pub fn cmd_copy_buffer(ctx: &Context, cmd: vk::CommandBuffer, src: &Buffer, dst: &Buffer) {
    unsafe {
        ctx.device.cmd_copy_buffer(
            cmd,
            src.buffer,
            dst.buffer,
            &[vk::BufferCopy {
                src_offset: 0,
                dst_offset: 0,
                size: src.size,
            }],
        )
    };
}

/// Records the barrier that makes the transfers before it visible to host
/// reads (after the command buffer has completed).
pub fn cmd_host_read_barrier(ctx: &Context, cmd: vk::CommandBuffer) {
    host_read_barrier(&ctx.device, cmd);
}

/// A GPU buffer's bytes on the host (copied through a readback buffer).
pub fn read_buffer(ctx: &Arc<Context>, src: &Buffer) -> Vec<u8> {
    let dst = readback(ctx, "test readback", src.size);
    one_shot(ctx, |cmd| {
        cmd_copy_buffer(ctx, cmd, src, &dst);
        cmd_host_read_barrier(ctx, cmd);
        Ok(())
    })
    .unwrap();
    dst.read_bytes().unwrap().to_vec()
}
