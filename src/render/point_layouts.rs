//! GPU layouts of the point cloud, defined once here and mirrored by
//! shaders-glsl/common/points.glsl (std430; tests/gpu_layouts.rs checks them).

use bytemuck::{Pod, Zeroable};

pub const PART_OBJECT: u32 = 0;
pub const PART_GROUND: u32 = 1;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, PartialEq)]
pub struct SurfaceSample {
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
    pub part: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, PartialEq)]
pub struct CloudPoint {
    pub position: [f32; 4],
    pub normal: [f32; 4],
}

pub use crate::gpu::Layout;

/// The layout of each mirrored struct, by GLSL struct name.
pub fn point_layouts() -> Vec<(&'static str, Layout)> {
    vec![
        (
            "SurfaceSample",
            crate::gpu_layout!(SurfaceSample {
                triangle: u32,
                u: f32,
                v: f32,
                part: u32
            }),
        ),
        (
            "CloudPoint",
            crate::gpu_layout!(CloudPoint {
                position: [f32; 4],
                normal: [f32; 4]
            }),
        ),
    ]
}
