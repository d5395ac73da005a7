//! The window's swapchain and its per-image semaphores.

use super::color_range;
use crate::gpu::{Context, GpuError, GpuResult, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct Swapchain {
    ctx: Arc<Context>,
    pub loader: ash::khr::swapchain::Device,
    pub swapchain: vk::SwapchainKHR,
    pub images: Vec<vk::Image>,
    pub views: Vec<vk::ImageView>,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    /// Signalled when rendering into image i is done; waited on by present.
    pub render_finished: Vec<vk::Semaphore>,
    pub supports_transfer_src: bool,
}

impl Swapchain {
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> GpuResult<Swapchain> {
        let loader = ash::khr::swapchain::Device::new(&ctx.instance, &ctx.device);
        let mut s = Swapchain {
            ctx: ctx.clone(),
            loader,
            swapchain: vk::SwapchainKHR::null(),
            images: Vec::new(),
            views: Vec::new(),
            format: vk::Format::UNDEFINED,
            extent: vk::Extent2D::default(),
            render_finished: Vec::new(),
            supports_transfer_src: false,
        };
        s.recreate(width, height)?;
        Ok(s)
    }

    /// (Re)creates the swapchain for the window's current size. Returns
    /// false (and keeps nothing) when the window has zero area (minimised).
    pub fn recreate(&mut self, width: u32, height: u32) -> GpuResult<bool> {
        let ctx = self.ctx.clone();
        let surface = ctx
            .surface
            .as_ref()
            .ok_or_else(|| GpuError::Other("swapchain without a window surface".into()))?;
        let pd = self.ctx.physical_device;
        let caps = unsafe {
            surface
                .loader
                .get_physical_device_surface_capabilities(pd, surface.surface)
        }
        .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: width.clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: height.clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        self.ctx.wait_idle();
        self.destroy_images();
        if extent.width == 0 || extent.height == 0 {
            return Ok(false);
        }
        let formats = unsafe {
            surface
                .loader
                .get_physical_device_surface_formats(pd, surface.surface)
        }
        .vk("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        // UNORM: the composite already writes sRGB-encoded values.
        let format = formats
            .iter()
            .find(|f| {
                matches!(
                    f.format,
                    vk::Format::B8G8R8A8_UNORM | vk::Format::R8G8B8A8_UNORM
                ) && f.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR
            })
            .or(formats.first())
            .copied()
            .ok_or_else(|| GpuError::Other("the surface offers no formats".into()))?;
        let supports_transfer_src = caps
            .supported_usage_flags
            .contains(vk::ImageUsageFlags::TRANSFER_SRC);
        let mut usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_DST;
        if supports_transfer_src {
            usage |= vk::ImageUsageFlags::TRANSFER_SRC;
        }
        let mut image_count = caps.min_image_count + 1;
        if caps.max_image_count > 0 {
            image_count = image_count.min(caps.max_image_count);
        }
        let old = self.swapchain;
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(surface.surface)
            .min_image_count(image_count)
            .image_format(format.format)
            .image_color_space(format.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(vk::CompositeAlphaFlagsKHR::OPAQUE)
            .present_mode(vk::PresentModeKHR::FIFO)
            .clipped(true)
            .old_swapchain(old);
        let swapchain =
            unsafe { self.loader.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        if old != vk::SwapchainKHR::null() {
            unsafe { self.loader.destroy_swapchain(old, None) };
        }
        self.swapchain = swapchain;
        self.images =
            unsafe { self.loader.get_swapchain_images(swapchain) }.vk("vkGetSwapchainImagesKHR")?;
        for (i, &image) in self.images.iter().enumerate() {
            self.ctx.set_name(image, &format!("swapchain image {i}"));
            let view = unsafe {
                self.ctx.device.create_image_view(
                    &vk::ImageViewCreateInfo::default()
                        .image(image)
                        .view_type(vk::ImageViewType::TYPE_2D)
                        .format(format.format)
                        .subresource_range(color_range()),
                    None,
                )
            }
            .vk("vkCreateImageView")?;
            self.views.push(view);
            let sem = unsafe {
                self.ctx
                    .device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
            }
            .vk("vkCreateSemaphore")?;
            self.ctx.set_name(sem, &format!("render finished {i}"));
            self.render_finished.push(sem);
        }
        self.format = format.format;
        self.extent = extent;
        self.supports_transfer_src = supports_transfer_src;
        Ok(true)
    }

    /// Drops the images as a minimise does (a zero-extent recreate): the
    /// swapchain is unusable until the next `recreate`. For the viewer's
    /// stress mode, where a window system may not minimise.
    pub fn release_images(&mut self) {
        self.ctx.wait_idle();
        self.destroy_images();
    }

    pub fn is_usable(&self) -> bool {
        self.swapchain != vk::SwapchainKHR::null() && !self.images.is_empty()
    }

    fn destroy_images(&mut self) {
        unsafe {
            for v in self.views.drain(..) {
                self.ctx.device.destroy_image_view(v, None);
            }
            for s in self.render_finished.drain(..) {
                self.ctx.device.destroy_semaphore(s, None);
            }
        }
        self.images.clear();
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        self.ctx.wait_idle();
        self.destroy_images();
        if self.swapchain != vk::SwapchainKHR::null() {
            unsafe { self.loader.destroy_swapchain(self.swapchain, None) };
        }
    }
}
