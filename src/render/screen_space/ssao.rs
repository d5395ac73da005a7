//! SSAO: horizon-based ambient occlusion (shaders-glsl/ss_ao.comp; the CPU
//! twin is [`super::cpu::ssao`]).

/// Screen-space directions (two per slice: both sides of the pixel) and
/// march steps per direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SsaoParams {
    pub directions: u32,
    pub steps: u32,
}

impl SsaoParams {
    /// Samples per pixel.
    pub fn samples(self) -> u32 {
        self.directions * self.steps
    }
}

crate::gpu_struct! {
    pub(super) struct Constants {
        radius: f32,
        directions: u32,
        steps: u32,
        pad: u32,
    }
}

impl Constants {
    pub(super) fn new(p: SsaoParams, radius: f32) -> Constants {
        Constants {
            radius,
            directions: p.directions.max(1),
            steps: p.steps.max(1),
            pad: 0,
        }
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(super) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "ss_ao.comp",
    ])]
}
