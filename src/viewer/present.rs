//! The viewer's passes after the frame's own, all through the renderer's
//! frame graph ([`crate::render::Renderer::record_with`]): the error map's
//! readback, the blit of the display image into the swapchain image, egui
//! on top, the screenshot copy and the hand-over to presentation. None is
//! timed: the frame's GPU times are the renderer's.

use crate::gpu::{cmd_copy_image_to_buffer, color_range, Buffer};
use crate::graph::{Access, Contents, PassIo, UntimedPass};
use crate::headless::cmd_copy_image;
use crate::render::FrameImages;
use ash::vk;

type Frame<'a> = FrameImages<'a>;

/// Declares the acquired swapchain image for `access`, in the layout of
/// that use (the blit writes it, egui draws on it, the screenshot copies
/// it, presentation takes it).
fn swap_image(io: &mut PassIo, image: vk::Image, access: Access) {
    // Its contents before the blit are never read: the blit's clear and
    // copy overwrite it.
    let (layout, contents) = match access {
        Access::TransferWrite => (vk::ImageLayout::TRANSFER_DST_OPTIMAL, Contents::Discard),
        Access::ColorAttachment => (vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL, Contents::Keep),
        Access::TransferRead => (vk::ImageLayout::TRANSFER_SRC_OPTIMAL, Contents::Keep),
        Access::Present => (vk::ImageLayout::PRESENT_SRC_KHR, Contents::Keep),
        other => unreachable!("no swapchain image use is {other:?}"),
    };
    io.raw_image(image, color_range(), access, layout, contents);
}

/// Copies the effect buffer and the positions for the error map.
pub struct ErrorReadback<'a> {
    pub device: &'a ash::Device,
    pub effect: &'a Buffer,
    pub position_id: &'a Buffer,
}

impl UntimedPass<Frame<'_>> for ErrorReadback<'_> {
    const NAME: &'static str = "error map readback";

    fn io(&self, f: &Frame<'_>, io: &mut PassIo) {
        let general = vk::ImageLayout::GENERAL;
        for image in [f.effect, f.position] {
            io.image_read(image, Access::TransferRead, general);
        }
        io.buffer(self.effect, Access::TransferWrite)
            .buffer(self.position_id, Access::TransferWrite);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, f: &Frame<'_>) {
        cmd_copy_image(self.device, cmd, f.effect, self.effect);
        cmd_copy_image(self.device, cmd, f.position, self.position_id);
    }
}

/// The display image into the viewport of the swapchain image (the docked
/// panel's strip cleared grey).
pub struct Blit<'a> {
    pub device: &'a ash::Device,
    pub image: vk::Image,
    /// The first column and the size of the viewport.
    pub viewport: (u32, vk::Extent2D),
}

impl UntimedPass<Frame<'_>> for Blit<'_> {
    const NAME: &'static str = "blit to swapchain";

    fn io(&self, f: &Frame<'_>, io: &mut PassIo) {
        io.image_read(f.ldr, Access::TransferRead, vk::ImageLayout::GENERAL);
        swap_image(io, self.image, Access::TransferWrite);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, f: &Frame<'_>) {
        let d = self.device;
        let (x0, view) = self.viewport;
        let region = vk::ImageBlit {
            src_subresource: layers(),
            src_offsets: [vk::Offset3D::default(), corner(f.ldr.extent)],
            dst_subresource: layers(),
            dst_offsets: [
                vk::Offset3D {
                    x: x0 as i32,
                    y: 0,
                    z: 0,
                },
                vk::Offset3D {
                    x: (x0 + view.width) as i32,
                    y: view.height as i32,
                    z: 1,
                },
            ],
        };
        unsafe {
            // The docked panel's strip: egui paints it, but nothing may show
            // an undefined image where it is not opaque.
            d.cmd_clear_color_image(
                cmd,
                self.image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &vk::ClearColorValue {
                    float32: [0.1, 0.1, 0.1, 1.0],
                },
                &[color_range()],
            );
            // The blit overwrites the clear inside the viewport.
            crate::gpu::memory_barrier(
                d,
                cmd,
                vk::PipelineStageFlags2::CLEAR,
                vk::AccessFlags2::TRANSFER_WRITE,
                vk::PipelineStageFlags2::BLIT,
                vk::AccessFlags2::TRANSFER_WRITE,
            );
            d.cmd_blit_image(
                cmd,
                f.ldr.image,
                vk::ImageLayout::GENERAL,
                self.image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
                vk::Filter::NEAREST,
            );
        }
    }
}

/// The egui panel drawn over the swapchain image.
pub struct Overlay<'a> {
    pub device: &'a ash::Device,
    pub renderer: &'a mut egui_ash_renderer::Renderer<egui_ash_renderer::allocator::GpuAllocator>,
    pub image: vk::Image,
    pub view: vk::ImageView,
    pub extent: vk::Extent2D,
    pub pixels_per_point: f32,
    pub primitives: &'a [egui::ClippedPrimitive],
    /// What egui's draw returned (a pass records without failing).
    pub result: anyhow::Result<()>,
}

impl UntimedPass<Frame<'_>> for Overlay<'_> {
    const NAME: &'static str = "egui";

    fn io(&self, _: &Frame<'_>, io: &mut PassIo) {
        swap_image(io, self.image, Access::ColorAttachment);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &Frame<'_>) {
        let attachment = [vk::RenderingAttachmentInfo::default()
            .image_view(self.view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::LOAD)
            .store_op(vk::AttachmentStoreOp::STORE)];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: self.extent,
            })
            .layer_count(1)
            .color_attachments(&attachment);
        unsafe { self.device.cmd_begin_rendering(cmd, &info) };
        self.result = self
            .renderer
            .cmd_draw(cmd, self.extent, self.pixels_per_point, self.primitives)
            .map_err(|e| anyhow::anyhow!("egui draw: {e}"));
        unsafe { self.device.cmd_end_rendering(cmd) };
    }
}

/// The presented image (panel included) into a host buffer.
pub struct Screenshot<'a> {
    pub device: &'a ash::Device,
    pub image: vk::Image,
    pub extent: vk::Extent2D,
    pub buffer: &'a Buffer,
}

impl UntimedPass<Frame<'_>> for Screenshot<'_> {
    const NAME: &'static str = "screenshot";

    fn io(&self, _: &Frame<'_>, io: &mut PassIo) {
        swap_image(io, self.image, Access::TransferRead);
        io.buffer(self.buffer, Access::TransferWrite);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &Frame<'_>) {
        cmd_copy_image_to_buffer(
            self.device,
            cmd,
            (
                self.image,
                vk::ImageAspectFlags::COLOR,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            ),
            self.extent,
            self.buffer.buffer,
        );
    }
}

/// Hands the swapchain image to presentation (its layout; no commands).
pub struct Present {
    pub image: vk::Image,
}

impl UntimedPass<Frame<'_>> for Present {
    const NAME: &'static str = "present";

    fn io(&self, _: &Frame<'_>, io: &mut PassIo) {
        swap_image(io, self.image, Access::Present);
    }

    fn record(&mut self, _: vk::CommandBuffer, _: &Frame<'_>) {}
}

fn layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        mip_level: 0,
        base_array_layer: 0,
        layer_count: 1,
    }
}

fn corner(e: vk::Extent2D) -> vk::Offset3D {
    vk::Offset3D {
        x: e.width as i32,
        y: e.height as i32,
        z: 1,
    }
}
