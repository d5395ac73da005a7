//! Copy passes: a transfer that the frame graph orders like any other pass,
//! its reads and writes declared in one place.

use crate::gpu::{Buffer, Image};
use crate::graph::{Access, Contents, Pass, PassIo, Scopes};
use ash::vk;

/// One copy command, named for timings and validation messages.
pub enum CopyPass<'a> {
    /// A whole buffer into another of at least its size; not timed (a few
    /// bytes for the host).
    Readback {
        name: &'static str,
        device: &'a ash::Device,
        src: &'a Buffer,
        dst: &'a Buffer,
    },
    /// Tightly packed host pixels into a colour image kept in GENERAL.
    Upload {
        name: &'static str,
        device: &'a ash::Device,
        src: &'a Buffer,
        dst: &'a Image,
    },
}

impl Pass for CopyPass<'_> {
    fn name(&self, _: &()) -> &'static str {
        match self {
            CopyPass::Readback { name, .. } | CopyPass::Upload { name, .. } => name,
        }
    }

    fn io(&self, _: &(), io: &mut PassIo) {
        match *self {
            CopyPass::Readback { src, dst, .. } => {
                io.buffer(src, Access::TransferRead)
                    .buffer(dst, Access::TransferWrite);
            }
            CopyPass::Upload { dst, .. } => {
                let general = vk::ImageLayout::GENERAL;
                io.image(dst, Access::TransferWrite, general, Contents::Keep);
                io.check_image("effect image", dst);
            }
        }
    }

    fn timed(&self, _: &()) -> bool {
        matches!(self, CopyPass::Upload { .. })
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &(), _: &mut Scopes<'_>) {
        match *self {
            CopyPass::Readback {
                device, src, dst, ..
            } => {
                let region = vk::BufferCopy {
                    src_offset: 0,
                    dst_offset: 0,
                    size: dst.size,
                };
                unsafe { device.cmd_copy_buffer(cmd, src.buffer, dst.buffer, &[region]) };
            }
            CopyPass::Upload {
                device, src, dst, ..
            } => {
                let region = vk::BufferImageCopy {
                    image_subresource: vk::ImageSubresourceLayers {
                        aspect_mask: vk::ImageAspectFlags::COLOR,
                        mip_level: 0,
                        base_array_layer: 0,
                        layer_count: 1,
                    },
                    image_extent: vk::Extent3D {
                        width: dst.extent.width,
                        height: dst.extent.height,
                        depth: 1,
                    },
                    ..Default::default()
                };
                let general = vk::ImageLayout::GENERAL;
                unsafe {
                    device.cmd_copy_buffer_to_image(cmd, src.buffer, dst.image, general, &[region])
                };
            }
        }
    }
}
