//! The vocabulary every layer shares — the effects, the network variants,
//! the architecture numbers and the weights file — as plain data: no
//! Vulkan and no training framework, so the renderer, the CPU oracles, the
//! trainer and the evaluation all depend on this and not on each other.

pub mod effect;
pub mod far_field;
pub mod net_config;
pub mod sample_sets;
pub mod weights_file;

pub use effect::{Effect, Method, Variant};
pub use far_field::FarField;
pub use net_config::{
    gather_window, is_valid_r0, kernel_width, stat_query_ids, NetConfig, OutputActivation,
    GROUND_PATCH, HORIZON_BINS, LEGACY_GROUND_PATCH, SPLAT_FALLBACK_WEIGHT, STAT_QUERIES,
};
