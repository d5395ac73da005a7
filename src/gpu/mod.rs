//! Vulkan plumbing: instance and device, memory (gpu-allocator, every
//! allocation named), buffers and images, pipelines and descriptors, command
//! helpers and per-pass timestamp queries. Everything above this module talks
//! to Vulkan through these types.

mod budget;
mod commands;
mod context;
mod debug;
mod kernel;
pub mod layout;
mod memory;
mod pipeline;
pub mod swapchain;
mod timing;

pub use budget::{format_bytes, parse_size, MemoryBudget, LIMIT_VAR as MEMORY_LIMIT_VAR};
pub use commands::*;
pub use context::*;
pub use debug::{validation_error_count, validation_messages};
pub use kernel::{Bind, ComputeKernel};
pub use layout::{spec_words, Layout, PushConstantBlock, SpecConstantBlock};
pub use memory::*;
pub use pipeline::*;
pub use timing::*;

pub use ash::vk;

/// Errors of the Vulkan backend. Each says what failed and, where the cause
/// is a missing system component, what to install.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "cannot load the Vulkan loader (libvulkan.so.1): {0}. Install it with \
         `apt-get install libvulkan1 mesa-vulkan-drivers` (lavapipe is Mesa's CPU driver)"
    )]
    NoLoader(String),
    #[error(
        "no Vulkan driver found ({0}). Install one, e.g. lavapipe: `apt-get install \
         mesa-vulkan-drivers` (Mesa 25 from bookworm-backports), or point VK_DRIVER_FILES \
         at its ICD json (/usr/share/vulkan/icd.d/lvp_icd.json)"
    )]
    NoDriver(String),
    #[error("no suitable Vulkan device: {0}")]
    NoDevice(String),
    #[error(
        "DEEPLIGHT_VALIDATION=1 but the Khronos validation layer is not installed: \
         `apt-get install vulkan-validationlayers`"
    )]
    NoValidationLayer,
    #[error("Vulkan call {call} failed: {result}")]
    Vk {
        call: &'static str,
        result: vk::Result,
    },
    #[error("GPU allocation '{name}' ({size} bytes) failed: {source}")]
    Alloc {
        name: String,
        size: u64,
        #[source]
        source: gpu_allocator::AllocationError,
    },
    #[error(
        "not enough GPU memory for '{name}': it needs {}, {} are allocated already, and \
         the budget is {} ({budget_source}). A smaller image, fewer point samples or a \
         larger r0 need less",
        budget::format_bytes(*size), budget::format_bytes(*allocated),
        budget::format_bytes(*budget)
    )]
    OutOfMemory {
        name: String,
        size: u64,
        allocated: u64,
        budget: u64,
        budget_source: String,
    },
    #[error("{0}")]
    Other(String),
}

pub type GpuResult<T> = Result<T, GpuError>;

/// Attaches the name of the failing Vulkan call to its error code.
pub(crate) trait VkContext<T> {
    fn vk(self, call: &'static str) -> GpuResult<T>;
}

impl<T> VkContext<T> for Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> GpuResult<T> {
        self.map_err(|result| GpuError::Vk { call, result })
    }
}
