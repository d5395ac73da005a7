//! deeplight: learned light transport (AO, GI, SSS) on 3D point clouds,
//! rendered in real time with raw Vulkan. See README.md and docs/.

pub mod bake;
pub mod cli;
pub mod core;
pub mod eval;
pub mod fuzzing;
pub mod gpu;
pub mod graph;
pub mod headless;
pub mod net;
pub mod points;
pub mod reference;
pub mod render;
pub mod scene;
pub mod util;
pub mod viewer;

/// SPIR-V of every shader in shaders-glsl/, compiled by build.rs.
pub mod shaders {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}
