//! SSGI: one-bounce indirect irradiance gathered in screen space
//! (shaders-glsl/ss_gi.comp), and the direct-light pass it shares with SSSS
//! (shaders-glsl/ss_direct.comp). The CPU twin is [`super::cpu::ssgi`].

/// The gather pattern: `grid` x `grid` samples `stride` pixels apart
/// (window `grid * stride` pixels wide), and the points per sample of the
/// visibility test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsgiParams {
    /// Samples per row and column (odd, so the pattern is centred).
    pub grid: u32,
    /// Pixels between samples (each sample stands for stride² pixels).
    pub stride: f32,
    pub visibility_steps: u32,
}

impl SsgiParams {
    /// Samples per pixel (the centre, the pixel itself, is skipped).
    pub fn samples(self) -> u32 {
        self.grid * self.grid - 1
    }

    /// Width of the window in pixels.
    pub fn window(self) -> f32 {
        self.grid as f32 * self.stride
    }
}

crate::gpu_struct! {
    pub(super) struct Constants {
        grid: u32,
        stride: f32,
        vis_steps: u32,
        pad: u32,
    }
}

impl Constants {
    pub(super) fn new(p: SsgiParams) -> Constants {
        Constants {
            grid: p.grid | 1,
            stride: p.stride,
            vis_steps: p.visibility_steps,
            pad: 0,
        }
    }
}

crate::gpu_struct! {
    /// ss_direct.comp's push constants: mode 0 outgoing diffuse radiance
    /// (SSGI), mode 1 Fresnel-weighted irradiance on the object (SSSS).
    pub(super) struct DirectConstants {
        mode: u32,
        ior: f32,
        pad: [u32; 2],
    }
}

impl DirectConstants {
    pub(super) fn radiance() -> DirectConstants {
        DirectConstants {
            mode: 0,
            ior: 1.0,
            pad: [0; 2],
        }
    }

    pub(super) fn irradiance(ior: f32) -> DirectConstants {
        DirectConstants {
            mode: 1,
            ior: if ior > 0.0 && ior.is_finite() {
                ior
            } else {
                1.0
            },
            pad: [0; 2],
        }
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(super) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    use crate::gpu::PushConstantBlock as Block;
    vec![
        Block::of::<Constants>(&["ss_gi.comp"]),
        Block::of::<DirectConstants>(&["ss_direct.comp"]),
    ]
}
