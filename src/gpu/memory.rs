//! Buffers and images. Every allocation carries a name (shown in validation
//! messages and memory reports) and frees itself on drop.

use super::{Context, GpuError, GpuResult, VkContext};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Bytes currently allocated through [`Buffer`] and [`Image`] (for memory reports).
static LIVE_BYTES: AtomicU64 = AtomicU64::new(0);

pub fn live_gpu_bytes() -> u64 {
    LIVE_BYTES.load(Ordering::SeqCst)
}

fn allocate(
    ctx: &Context,
    name: &str,
    requirements: vk::MemoryRequirements,
    location: MemoryLocation,
    linear: bool,
) -> GpuResult<Allocation> {
    let allocated = ctx.allocated_bytes();
    let budget = &ctx.memory_budget;
    if allocated.saturating_add(requirements.size) > budget.bytes {
        return Err(GpuError::OutOfMemory {
            name: name.to_string(),
            size: requirements.size,
            allocated,
            budget: budget.bytes,
            budget_source: budget.source.clone(),
        });
    }
    let allocation = ctx
        .allocator
        .lock()
        .map_err(|_| GpuError::Other("allocator mutex poisoned".into()))?
        .allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        })
        .map_err(|source| GpuError::Alloc {
            name: name.to_string(),
            size: requirements.size,
            source,
        })?;
    LIVE_BYTES.fetch_add(allocation.size(), Ordering::SeqCst);
    ctx.allocated.fetch_add(allocation.size(), Ordering::SeqCst);
    Ok(allocation)
}

fn free(ctx: &Context, allocation: Allocation) {
    LIVE_BYTES.fetch_sub(allocation.size(), Ordering::SeqCst);
    ctx.allocated.fetch_sub(allocation.size(), Ordering::SeqCst);
    if let Ok(mut a) = ctx.allocator.lock() {
        let _ = a.free(allocation);
    }
}

pub struct Buffer {
    ctx: Arc<Context>,
    pub buffer: vk::Buffer,
    allocation: Option<Allocation>,
    pub size: u64,
    pub name: String,
}

impl Buffer {
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> GpuResult<Buffer> {
        let size = size.max(16);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let device = &ctx.device;
        let buffer = unsafe { device.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let requirements = unsafe { device.get_buffer_memory_requirements(buffer) };
        let allocation = allocate(ctx, name, requirements, location, true)
            .inspect_err(|_| unsafe { device.destroy_buffer(buffer, None) })?;
        unsafe { device.bind_buffer_memory(buffer, allocation.memory(), allocation.offset()) }
            .vk("vkBindBufferMemory")?;
        ctx.set_name(buffer, name);
        Ok(Buffer {
            ctx: ctx.clone(),
            buffer,
            allocation: Some(allocation),
            size,
            name: name.to_string(),
        })
    }

    /// A host-visible buffer filled with `data`.
    pub fn with_data<T: bytemuck::Pod>(
        ctx: &Arc<Context>,
        name: &str,
        usage: vk::BufferUsageFlags,
        data: &[T],
    ) -> GpuResult<Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let mut b = Buffer::new(
            ctx,
            name,
            bytes.len() as u64,
            usage,
            MemoryLocation::CpuToGpu,
        )?;
        b.write(0, data)?;
        Ok(b)
    }

    /// Copies `data` into a host-visible buffer at byte `offset`.
    pub fn write<T: bytemuck::Pod>(&mut self, offset: u64, data: &[T]) -> GpuResult<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let name = self.name.clone();
        let size = self.size;
        let mapped = self
            .allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or_else(|| GpuError::Other(format!("buffer '{name}' is not host visible")))?;
        let start = offset as usize;
        let end = start + bytes.len();
        if end as u64 > size || end > mapped.len() {
            return Err(GpuError::Other(format!(
                "write of {} bytes at {offset} overflows buffer '{name}' ({size} bytes)",
                bytes.len()
            )));
        }
        mapped[start..end].copy_from_slice(bytes);
        Ok(())
    }

    /// The mapped contents of a host-visible buffer.
    pub fn read_bytes(&self) -> GpuResult<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
            .ok_or_else(|| GpuError::Other(format!("buffer '{}' is not host visible", self.name)))
    }

    pub fn descriptor(&self) -> vk::DescriptorBufferInfo {
        vk::DescriptorBufferInfo {
            buffer: self.buffer,
            offset: 0,
            range: vk::WHOLE_SIZE,
        }
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        unsafe { self.ctx.device.destroy_buffer(self.buffer, None) };
        if let Some(a) = self.allocation.take() {
            free(&self.ctx, a);
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct ImageDesc<'a> {
    pub name: &'a str,
    pub width: u32,
    pub height: u32,
    pub format: vk::Format,
    pub usage: vk::ImageUsageFlags,
    /// Array layers; > 1 gives a 2D-array view plus one view per layer.
    pub layers: u32,
}

pub struct Image {
    ctx: Arc<Context>,
    pub image: vk::Image,
    /// View of all layers (2D, or 2D array when layers > 1).
    pub view: vk::ImageView,
    /// One 2D view per layer (render targets of array images); empty for 1 layer.
    pub layer_views: Vec<vk::ImageView>,
    allocation: Option<Allocation>,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub layers: u32,
    pub name: String,
}

pub fn is_depth_format(format: vk::Format) -> bool {
    matches!(
        format,
        vk::Format::D32_SFLOAT | vk::Format::D16_UNORM | vk::Format::D24_UNORM_S8_UINT
    )
}

impl Image {
    pub fn new(ctx: &Arc<Context>, desc: ImageDesc<'_>) -> GpuResult<Image> {
        let device = &ctx.device;
        let layers = desc.layers.max(1);
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(desc.format)
            .extent(vk::Extent3D {
                width: desc.width,
                height: desc.height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(layers)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        let image = unsafe { device.create_image(&info, None) }.vk("vkCreateImage")?;
        let requirements = unsafe { device.get_image_memory_requirements(image) };
        let allocation = allocate(ctx, desc.name, requirements, MemoryLocation::GpuOnly, false)
            .inspect_err(|_| unsafe { device.destroy_image(image, None) })?;
        unsafe { device.bind_image_memory(image, allocation.memory(), allocation.offset()) }
            .vk("vkBindImageMemory")?;
        ctx.set_name(image, desc.name);
        let aspect = aspect_of(desc.format);
        let make_view = |base_layer: u32, count: u32, view_type: vk::ImageViewType| {
            let info = vk::ImageViewCreateInfo::default()
                .image(image)
                .view_type(view_type)
                .format(desc.format)
                .subresource_range(vk::ImageSubresourceRange {
                    aspect_mask: aspect,
                    base_mip_level: 0,
                    level_count: 1,
                    base_array_layer: base_layer,
                    layer_count: count,
                });
            unsafe { device.create_image_view(&info, None) }.vk("vkCreateImageView")
        };
        let view_type = if layers > 1 {
            vk::ImageViewType::TYPE_2D_ARRAY
        } else {
            vk::ImageViewType::TYPE_2D
        };
        let view = make_view(0, layers, view_type)?;
        ctx.set_name(view, &format!("{} (view)", desc.name));
        let mut layer_views = Vec::new();
        if layers > 1 {
            for l in 0..layers {
                let v = make_view(l, 1, vk::ImageViewType::TYPE_2D)?;
                ctx.set_name(v, &format!("{} (layer {l})", desc.name));
                layer_views.push(v);
            }
        }
        Ok(Image {
            ctx: ctx.clone(),
            image,
            view,
            layer_views,
            allocation: Some(allocation),
            format: desc.format,
            extent: vk::Extent2D {
                width: desc.width,
                height: desc.height,
            },
            layers,
            name: desc.name.to_string(),
        })
    }

    pub fn aspect(&self) -> vk::ImageAspectFlags {
        aspect_of(self.format)
    }

    pub fn full_range(&self) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: self.aspect(),
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: 0,
            layer_count: self.layers,
        }
    }
}

fn aspect_of(format: vk::Format) -> vk::ImageAspectFlags {
    if is_depth_format(format) {
        vk::ImageAspectFlags::DEPTH
    } else {
        vk::ImageAspectFlags::COLOR
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        unsafe {
            for v in self.layer_views.drain(..) {
                self.ctx.device.destroy_image_view(v, None);
            }
            self.ctx.device.destroy_image_view(self.view, None);
            self.ctx.device.destroy_image(self.image, None);
        }
        if let Some(a) = self.allocation.take() {
            free(&self.ctx, a);
        }
    }
}
