//! Render passes, one file each, and the frame that orders them.

pub mod bounce_far_field;
pub mod compare;
pub mod composite;
pub mod frame;
pub mod gbuffer;
pub mod learned;
pub mod lights;
pub mod network;
pub mod point_cloud;
pub mod point_hierarchy;
pub mod point_layouts;
pub mod point_levels;
pub mod point_light;
pub mod sample_set_mean;
pub mod scene_geometry;
pub mod screen_space;
pub mod shadow_map;
pub mod transfer;
pub mod uniforms;

pub use frame::{FrameImages, OutputPass, RenderSettings, Renderer};
pub use uniforms::ViewMode;

/// Every push-constant block the renderer pushes, with the shaders it fills
/// (tests/gpu_layouts.rs checks each against the GLSL).
pub fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    let mut blocks = Vec::new();
    blocks.extend(bounce_far_field::push_constant_blocks());
    blocks.extend(crate::graph::finite_check::push_constant_blocks());
    blocks.extend(gbuffer::push_constant_blocks());
    blocks.extend(network::push_constant_blocks());
    blocks.extend(point_cloud::push_constant_blocks());
    blocks.extend(point_hierarchy::push_constant_blocks());
    blocks.extend(point_light::push_constant_blocks());
    blocks.extend(sample_set_mean::push_constant_blocks());
    blocks.extend(screen_space::push_constant_blocks());
    blocks.extend(shadow_map::push_constant_blocks());
    blocks
}

/// Every shader's specialisation constants as the renderer sets them
/// (tests/gpu_layouts.rs checks each against the GLSL's `constant_id`s).
pub fn spec_constant_blocks() -> Vec<crate::gpu::SpecConstantBlock> {
    let mut blocks = network::spec_constant_blocks();
    blocks.extend(bounce_far_field::spec_constant_blocks());
    blocks.extend(sample_set_mean::spec_constant_blocks());
    blocks
}
