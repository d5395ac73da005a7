//! A compute pipeline with specialisation constants (every layer of the
//! network is one SPIR-V module specialised with its sizes, strides and
//! weight offsets, so the channel loops unroll and the accumulators stay in
//! registers), and its direct and indirect dispatch.

use crate::gpu::{bind_compute, pipeline_layout, shader_module, Context, GpuResult, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct NetPipeline {
    ctx: Arc<Context>,
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    pub name: String,
}

impl NetPipeline {
    /// `spec[i]` is the u32 value of specialisation constant `constant_id = i`.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        spirv: &[u8],
        set_layout: vk::DescriptorSetLayout,
        push_constant_bytes: u32,
        spec: &[u32],
    ) -> GpuResult<NetPipeline> {
        let layout = pipeline_layout(
            ctx,
            name,
            &[set_layout],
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
        let data: &[u8] = bytemuck::cast_slice(spec);
        let spec_info = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main")
            .specialization_info(&spec_info);
        let info = vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout);
        let result = ctx.create_compute_pipeline(&info);
        unsafe { ctx.device.destroy_shader_module(module, None) };
        let pipeline = match result.vk("vkCreateComputePipelines") {
            Ok(p) => p,
            Err(e) => {
                unsafe { ctx.device.destroy_pipeline_layout(layout, None) };
                return Err(e);
            }
        };
        ctx.set_name(pipeline, name);
        Ok(NetPipeline {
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

    /// Dispatches with the group counts read on the GPU from `args` at byte
    /// `offset` (VkDispatchIndirectCommand: x, y, z).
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

impl Drop for NetPipeline {
    fn drop(&mut self) {
        unsafe {
            self.ctx.device.destroy_pipeline(self.pipeline, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}
