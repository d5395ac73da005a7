//! Render passes, one file each, and the frame that orders them.

pub mod compare;
pub mod composite;
pub mod finite_check;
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
pub mod scene_geometry;
pub mod screen_space;
pub mod shadow_map;
pub mod uniforms;

pub use frame::{RenderSettings, Renderer, PASS_ORDER};
pub use uniforms::ViewMode;
