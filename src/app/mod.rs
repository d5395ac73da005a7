//! The applications on top of the renderer: the windowed viewer (winit +
//! egui) and the headless renderer.

pub mod bench;
pub mod error_map;
pub mod eval;
pub mod headless;
pub mod learn;
pub mod live_reference;
pub mod shader_warmup;
pub mod swapchain;
pub mod timings;
pub mod train_bench;
pub mod viewer;
