//! The frame's triangles on the GPU: the animated object and the ground in
//! one host-visible vertex buffer (rewritten every frame: the animals have
//! 1-2k triangles) and one index buffer (uploaded once: topology is fixed).

use crate::gpu::{Buffer, Context, GpuError, GpuResult};
use crate::scene::{FrameGeometry, Scene};
use ash::vk;
use bytemuck::{Pod, Zeroable};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, PartialEq)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

pub const VERTEX_ATTRIBUTES: [(u32, vk::Format, u32); 2] = [
    (0, vk::Format::R32G32B32_SFLOAT, 0),
    (1, vk::Format::R32G32B32_SFLOAT, 12),
];

pub struct SceneGeometry {
    ctx: Arc<Context>,
    vertices: Buffer,
    indices: Buffer,
    object_vertices: u32,
    object_indices: u32,
    ground_indices: u32,
}

impl SceneGeometry {
    pub fn new(ctx: &Arc<Context>, scene: &Scene) -> GpuResult<SceneGeometry> {
        let g = scene.geometry_at(0.0);
        let vertex_count = g.object.positions.len() + g.ground.positions.len();
        let vertices = Buffer::new(
            ctx,
            "scene vertices",
            (vertex_count * std::mem::size_of::<Vertex>()) as u64,
            vk::BufferUsageFlags::VERTEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
        )?;
        let all_indices: Vec<u32> = g
            .object
            .indices
            .iter()
            .chain(g.ground.indices.iter())
            .copied()
            .collect();
        let indices = Buffer::with_data(
            ctx,
            "scene indices",
            vk::BufferUsageFlags::INDEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER,
            &all_indices,
        )?;
        let mut geometry = SceneGeometry {
            ctx: ctx.clone(),
            vertices,
            indices,
            object_vertices: g.object.positions.len() as u32,
            object_indices: g.object.indices.len() as u32,
            ground_indices: g.ground.indices.len() as u32,
        };
        geometry.update(&g)?;
        Ok(geometry)
    }

    /// Writes this frame's positions and normals.
    pub fn update(&mut self, g: &FrameGeometry) -> GpuResult<()> {
        if g.object.positions.len() as u32 != self.object_vertices {
            return Err(GpuError::Other(format!(
                "animated mesh changed vertex count ({} -> {})",
                self.object_vertices,
                g.object.positions.len()
            )));
        }
        let vertices: Vec<Vertex> = [&g.object, &g.ground]
            .iter()
            .flat_map(|m| {
                m.positions.iter().zip(&m.normals).map(|(p, n)| Vertex {
                    position: p.to_array(),
                    normal: n.to_array(),
                })
            })
            .collect();
        self.vertices.write(0, &vertices)
    }

    pub fn bind(&self, cmd: vk::CommandBuffer) {
        let d = &self.ctx.device;
        unsafe {
            d.cmd_bind_vertex_buffers(cmd, 0, &[self.vertices.buffer], &[0]);
            d.cmd_bind_index_buffer(cmd, self.indices.buffer, 0, vk::IndexType::UINT32);
        }
    }

    pub fn draw_object(&self, cmd: vk::CommandBuffer) {
        unsafe {
            self.ctx
                .device
                .cmd_draw_indexed(cmd, self.object_indices, 1, 0, 0, 0)
        };
    }

    pub fn draw_ground(&self, cmd: vk::CommandBuffer) {
        unsafe {
            self.ctx.device.cmd_draw_indexed(
                cmd,
                self.ground_indices,
                1,
                self.object_indices,
                self.object_vertices as i32,
                0,
            )
        };
    }

    /// Object vertices then ground vertices (position, normal: 6 floats each).
    pub fn vertex_buffer(&self) -> &Buffer {
        &self.vertices
    }

    /// Object triangles then ground triangles (ground indices are relative
    /// to the first ground vertex).
    pub fn index_buffer(&self) -> &Buffer {
        &self.indices
    }

    pub fn triangle_count(&self) -> u32 {
        (self.object_indices + self.ground_indices) / 3
    }
}
