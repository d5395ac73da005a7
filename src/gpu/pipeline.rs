//! Shader modules, descriptor-set layouts and pools, pipeline layouts and
//! compute pipelines. Graphics pipelines are built by the passes that own them.

use super::{Context, GpuError, GpuResult, VkContext};
use ash::vk;
use std::sync::Arc;

pub fn shader_module(ctx: &Context, name: &str, spirv: &[u8]) -> GpuResult<vk::ShaderModule> {
    let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv))
        .map_err(|e| GpuError::Other(format!("shader '{name}': invalid SPIR-V: {e}")))?;
    let module = unsafe {
        ctx.device
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
    }
    .vk("vkCreateShaderModule")?;
    ctx.set_name(module, name);
    Ok(module)
}

/// A descriptor-set layout together with a pool sized for `max_sets` of it.
pub struct DescriptorSets {
    ctx: Arc<Context>,
    pub layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
}

impl DescriptorSets {
    /// `bindings`: (binding, type, stages), one descriptor each.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        bindings: &[(u32, vk::DescriptorType, vk::ShaderStageFlags)],
        max_sets: u32,
    ) -> GpuResult<DescriptorSets> {
        let vk_bindings: Vec<vk::DescriptorSetLayoutBinding> = bindings
            .iter()
            .map(|&(binding, ty, stages)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(binding)
                    .descriptor_type(ty)
                    .descriptor_count(1)
                    .stage_flags(stages)
            })
            .collect();
        let layout = unsafe {
            ctx.device.create_descriptor_set_layout(
                &vk::DescriptorSetLayoutCreateInfo::default().bindings(&vk_bindings),
                None,
            )
        }
        .vk("vkCreateDescriptorSetLayout")?;
        ctx.set_name(layout, &format!("{name} (set layout)"));
        let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
        for &(_, ty, _) in bindings {
            match sizes.iter_mut().find(|s| s.ty == ty) {
                Some(s) => s.descriptor_count += max_sets,
                None => sizes.push(vk::DescriptorPoolSize {
                    ty,
                    descriptor_count: max_sets,
                }),
            }
        }
        let pool = unsafe {
            ctx.device.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(max_sets)
                    .pool_sizes(&sizes),
                None,
            )
        }
        .vk("vkCreateDescriptorPool")?;
        ctx.set_name(pool, &format!("{name} (pool)"));
        Ok(DescriptorSets {
            ctx: ctx.clone(),
            layout,
            pool,
        })
    }

    pub fn allocate(&self) -> GpuResult<vk::DescriptorSet> {
        let layouts = [self.layout];
        let sets = unsafe {
            self.ctx.device.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(self.pool)
                    .set_layouts(&layouts),
            )
        }
        .vk("vkAllocateDescriptorSets")?;
        Ok(sets[0])
    }

    /// Frees every set of the pool (none may be in use by pending commands).
    pub fn reset(&self) -> GpuResult<()> {
        unsafe {
            self.ctx
                .device
                .reset_descriptor_pool(self.pool, vk::DescriptorPoolResetFlags::empty())
        }
        .vk("vkResetDescriptorPool")
    }
}

impl Drop for DescriptorSets {
    fn drop(&mut self) {
        unsafe {
            self.ctx.device.destroy_descriptor_pool(self.pool, None);
            self.ctx
                .device
                .destroy_descriptor_set_layout(self.layout, None);
        }
    }
}

/// Descriptor writes for one set, collected then applied at once.
#[derive(Default)]
pub struct DescriptorWriter {
    buffers: Vec<(u32, vk::DescriptorType, vk::DescriptorBufferInfo)>,
    images: Vec<(u32, vk::DescriptorType, vk::DescriptorImageInfo)>,
}

impl DescriptorWriter {
    pub fn buffer(mut self, binding: u32, ty: vk::DescriptorType, buffer: &super::Buffer) -> Self {
        self.buffers.push((binding, ty, buffer.descriptor()));
        self
    }

    /// [`Self::buffer`] for each (binding, buffer), all storage buffers.
    pub fn storage_buffers(self, buffers: &[(u32, &super::Buffer)]) -> Self {
        buffers.iter().fold(self, |writer, &(binding, buffer)| {
            writer.buffer(binding, vk::DescriptorType::STORAGE_BUFFER, buffer)
        })
    }

    /// [`Self::buffer`] by handle (the whole buffer).
    pub fn raw_buffer(mut self, binding: u32, ty: vk::DescriptorType, buffer: vk::Buffer) -> Self {
        self.buffers.push((
            binding,
            ty,
            vk::DescriptorBufferInfo {
                buffer,
                offset: 0,
                range: vk::WHOLE_SIZE,
            },
        ));
        self
    }

    pub fn storage_image(mut self, binding: u32, view: vk::ImageView) -> Self {
        self.images.push((
            binding,
            vk::DescriptorType::STORAGE_IMAGE,
            vk::DescriptorImageInfo {
                sampler: vk::Sampler::null(),
                image_view: view,
                image_layout: vk::ImageLayout::GENERAL,
            },
        ));
        self
    }

    pub fn sampled_image(
        mut self,
        binding: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) -> Self {
        self.images.push((
            binding,
            vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
            vk::DescriptorImageInfo {
                sampler,
                image_view: view,
                image_layout: layout,
            },
        ));
        self
    }

    pub fn write(self, ctx: &Context, set: vk::DescriptorSet) {
        let write = |binding: u32, ty: vk::DescriptorType| {
            vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(binding)
                .descriptor_type(ty)
        };
        let buffers = self
            .buffers
            .iter()
            .map(|(b, ty, info)| write(*b, *ty).buffer_info(std::slice::from_ref(info)));
        let images = self
            .images
            .iter()
            .map(|(b, ty, info)| write(*b, *ty).image_info(std::slice::from_ref(info)));
        let writes: Vec<vk::WriteDescriptorSet> = buffers.chain(images).collect();
        unsafe { ctx.device.update_descriptor_sets(&writes, &[]) };
    }
}

pub fn pipeline_layout(
    ctx: &Context,
    name: &str,
    set_layouts: &[vk::DescriptorSetLayout],
    push_constant_bytes: u32,
    stages: vk::ShaderStageFlags,
) -> GpuResult<vk::PipelineLayout> {
    let ranges = [vk::PushConstantRange {
        stage_flags: stages,
        offset: 0,
        size: push_constant_bytes,
    }];
    let mut info = vk::PipelineLayoutCreateInfo::default().set_layouts(set_layouts);
    if push_constant_bytes > 0 {
        info = info.push_constant_ranges(&ranges);
    }
    let layout =
        unsafe { ctx.device.create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
    ctx.set_name(layout, &format!("{name} (layout)"));
    Ok(layout)
}

/// A compute pipeline with its layout; freed on drop.
pub struct ComputePipeline {
    ctx: Arc<Context>,
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    pub name: String,
}

impl ComputePipeline {
    /// [`ComputePipeline::new`] for a shader whose push constants are one `T`.
    pub fn with_push<T>(
        ctx: &Arc<Context>,
        name: &str,
        spirv: &[u8],
        set_layouts: &[vk::DescriptorSetLayout],
    ) -> GpuResult<ComputePipeline> {
        Self::new(
            ctx,
            name,
            spirv,
            set_layouts,
            std::mem::size_of::<T>() as u32,
        )
    }

    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        spirv: &[u8],
        set_layouts: &[vk::DescriptorSetLayout],
        push_constant_bytes: u32,
    ) -> GpuResult<ComputePipeline> {
        Self::specialised(ctx, name, spirv, set_layouts, push_constant_bytes, &[])
    }

    /// A pipeline whose specialisation constant `constant_id = i` is
    /// `spec[i]` (a u32; a float passes its bits). The network specialises
    /// one module per layer with its sizes, strides and weight offsets, so
    /// the channel loops unroll and the accumulators stay in registers.
    pub fn specialised(
        ctx: &Arc<Context>,
        name: &str,
        spirv: &[u8],
        set_layouts: &[vk::DescriptorSetLayout],
        push_constant_bytes: u32,
        spec: &[u32],
    ) -> GpuResult<ComputePipeline> {
        let layout = pipeline_layout(
            ctx,
            name,
            set_layouts,
            push_constant_bytes,
            vk::ShaderStageFlags::COMPUTE,
        )?;
        let module = match shader_module(ctx, name, spirv) {
            Ok(m) => m,
            Err(e) => {
                unsafe { ctx.device.destroy_pipeline_layout(layout, None) };
                return Err(e);
            }
        };
        let entries: Vec<vk::SpecializationMapEntry> = (0..spec.len() as u32)
            .map(|i| vk::SpecializationMapEntry {
                constant_id: i,
                offset: i * 4,
                size: 4,
            })
            .collect();
        let spec_info = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(bytemuck::cast_slice(spec));
        let mut stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main");
        if !spec.is_empty() {
            stage = stage.specialization_info(&spec_info);
        }
        let info = vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout);
        let result = ctx.create_pipeline(|d, cache| unsafe {
            d.create_compute_pipelines(cache, std::slice::from_ref(&info), None)
        });
        unsafe { ctx.device.destroy_shader_module(module, None) };
        let pipeline = match result.vk("vkCreateComputePipelines") {
            Ok(p) => p,
            Err(e) => {
                unsafe { ctx.device.destroy_pipeline_layout(layout, None) };
                return Err(e);
            }
        };
        ctx.set_name(pipeline, name);
        Ok(ComputePipeline {
            ctx: ctx.clone(),
            pipeline,
            layout,
            name: name.to_string(),
        })
    }

    fn bind<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        set: vk::DescriptorSet,
        constants: &T,
    ) {
        bind_compute(
            &self.ctx.device,
            cmd,
            self.pipeline,
            self.layout,
            set,
            constants,
        );
    }

    /// Binds the pipeline and `set`, pushes `constants`, dispatches `groups`.
    pub fn dispatch<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        set: vk::DescriptorSet,
        constants: &T,
        groups: [u32; 3],
    ) {
        self.bind(cmd, set, constants);
        unsafe {
            self.ctx
                .device
                .cmd_dispatch(cmd, groups[0], groups[1], groups[2])
        };
    }

    /// Like [`ComputePipeline::dispatch`], with the group counts read on the
    /// GPU from `args` at byte `offset` (a `VkDispatchIndirectCommand`;
    /// `args` needs INDIRECT_BUFFER usage).
    pub fn dispatch_indirect<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        set: vk::DescriptorSet,
        constants: &T,
        args: &super::Buffer,
        offset: u64,
    ) {
        self.dispatch_indirect_at(cmd, set, constants, args.buffer, offset);
    }

    /// [`ComputePipeline::dispatch_indirect`] with a raw buffer handle.
    pub fn dispatch_indirect_at<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        set: vk::DescriptorSet,
        constants: &T,
        args: vk::Buffer,
        offset: u64,
    ) {
        self.bind(cmd, set, constants);
        unsafe { self.ctx.device.cmd_dispatch_indirect(cmd, args, offset) };
    }
}

/// The bindings of a compute set with `buffers` storage buffers (bindings
/// 0..buffers) followed by `images` storage images.
pub fn compute_bindings(
    buffers: u32,
    images: u32,
) -> Vec<(u32, vk::DescriptorType, vk::ShaderStageFlags)> {
    let compute = vk::ShaderStageFlags::COMPUTE;
    (0..buffers)
        .map(|i| (i, vk::DescriptorType::STORAGE_BUFFER, compute))
        .chain((buffers..buffers + images).map(|i| (i, vk::DescriptorType::STORAGE_IMAGE, compute)))
        .collect()
}

/// Binds a compute `pipeline` and its descriptor `set`, and pushes
/// `constants` (nothing for a zero-sized type): what every dispatch does first.
pub fn bind_compute<T: bytemuck::Pod>(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    pipeline: vk::Pipeline,
    layout: vk::PipelineLayout,
    set: vk::DescriptorSet,
    constants: &T,
) {
    unsafe {
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline);
        d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::COMPUTE, layout, 0, &[set], &[]);
        let bytes: &[u8] = bytemuck::bytes_of(constants);
        if !bytes.is_empty() {
            d.cmd_push_constants(cmd, layout, vk::ShaderStageFlags::COMPUTE, 0, bytes);
        }
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        unsafe {
            self.ctx.device.destroy_pipeline(self.pipeline, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}

/// A sampler; freed on drop.
pub struct Sampler {
    ctx: Arc<Context>,
    pub sampler: vk::Sampler,
}

impl Sampler {
    pub fn new(ctx: &Arc<Context>, name: &str, info: &vk::SamplerCreateInfo) -> GpuResult<Sampler> {
        let sampler = unsafe { ctx.device.create_sampler(info, None) }.vk("vkCreateSampler")?;
        ctx.set_name(sampler, name);
        Ok(Sampler {
            ctx: ctx.clone(),
            sampler,
        })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        unsafe { self.ctx.device.destroy_sampler(self.sampler, None) };
    }
}

/// What differs between the raster pipelines of the passes.
pub struct GraphicsPipelineDesc<'a> {
    pub name: &'a str,
    pub vertex_spirv: &'a [u8],
    pub fragment_spirv: Option<&'a [u8]>,
    pub vertex_stride: u32,
    /// (location, format, offset) per vertex attribute.
    pub attributes: &'a [(u32, vk::Format, u32)],
    pub color_formats: &'a [vk::Format],
    pub depth_format: vk::Format,
    /// Slope-scaled depth bias, for shadow maps.
    pub depth_bias: Option<(f32, f32)>,
    pub set_layouts: &'a [vk::DescriptorSetLayout],
    pub push_constant_bytes: u32,
    pub push_constant_stages: vk::ShaderStageFlags,
}

/// A raster pipeline (dynamic rendering, dynamic viewport and scissor, no
/// culling: the scenes' surfaces are two-sided) with its layout.
pub struct GraphicsPipeline {
    ctx: Arc<Context>,
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
}

impl GraphicsPipeline {
    pub fn new(ctx: &Arc<Context>, desc: &GraphicsPipelineDesc<'_>) -> GpuResult<GraphicsPipeline> {
        let layout = pipeline_layout(
            ctx,
            desc.name,
            desc.set_layouts,
            desc.push_constant_bytes,
            desc.push_constant_stages,
        )?;
        let vert = shader_module(ctx, &format!("{} (vertex)", desc.name), desc.vertex_spirv)?;
        let frag = desc
            .fragment_spirv
            .map(|s| shader_module(ctx, &format!("{} (fragment)", desc.name), s))
            .transpose()?;
        let mut stages = vec![vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::VERTEX)
            .module(vert)
            .name(c"main")];
        if let Some(frag) = frag {
            stages.push(
                vk::PipelineShaderStageCreateInfo::default()
                    .stage(vk::ShaderStageFlags::FRAGMENT)
                    .module(frag)
                    .name(c"main"),
            );
        }
        let bindings = [vk::VertexInputBindingDescription {
            binding: 0,
            stride: desc.vertex_stride,
            input_rate: vk::VertexInputRate::VERTEX,
        }];
        let attributes: Vec<vk::VertexInputAttributeDescription> = desc
            .attributes
            .iter()
            .map(
                |&(location, format, offset)| vk::VertexInputAttributeDescription {
                    location,
                    binding: 0,
                    format,
                    offset,
                },
            )
            .collect();
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&bindings)
            .vertex_attribute_descriptions(&attributes);
        let input_assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let (bias_on, bias_constant, bias_slope) = match desc.depth_bias {
            Some((c, s)) => (true, c, s),
            None => (false, 0.0, 0.0),
        };
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
            .line_width(1.0)
            .depth_bias_enable(bias_on)
            .depth_bias_constant_factor(bias_constant)
            .depth_bias_slope_factor(bias_slope);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(true)
            .depth_compare_op(vk::CompareOp::LESS);
        let blend_attachments: Vec<vk::PipelineColorBlendAttachmentState> = desc
            .color_formats
            .iter()
            .map(|_| {
                vk::PipelineColorBlendAttachmentState::default()
                    .color_write_mask(vk::ColorComponentFlags::RGBA)
            })
            .collect();
        let blend =
            vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(desc.color_formats)
            .depth_attachment_format(desc.depth_format);
        let info = vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&input_assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout)
            .push_next(&mut rendering);
        let result = ctx.create_pipeline(|d, cache| unsafe {
            d.create_graphics_pipelines(cache, std::slice::from_ref(&info), None)
        });
        unsafe {
            ctx.device.destroy_shader_module(vert, None);
            if let Some(frag) = frag {
                ctx.device.destroy_shader_module(frag, None);
            }
        }
        let pipeline = result.vk("vkCreateGraphicsPipelines")?;
        ctx.set_name(pipeline, desc.name);
        Ok(GraphicsPipeline {
            ctx: ctx.clone(),
            pipeline,
            layout,
        })
    }
}

impl Drop for GraphicsPipeline {
    fn drop(&mut self) {
        unsafe {
            self.ctx.device.destroy_pipeline(self.pipeline, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}

/// Sets a full-extent viewport and scissor.
pub fn set_viewport(device: &ash::Device, cmd: vk::CommandBuffer, extent: vk::Extent2D) {
    let viewport = vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: extent.width as f32,
        height: extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    let scissor = vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent,
    };
    unsafe {
        device.cmd_set_viewport(cmd, 0, &[viewport]);
        device.cmd_set_scissor(cmd, 0, &[scissor]);
    }
}
