//! `FrameUniforms`: the per-frame uniform block, defined once here and
//! mirrored by shaders-glsl/common/frame.glsl (tests/gpu_layouts.rs checks
//! that they agree member by member).

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, UVec4, Vec4};

pub const MAX_LIGHTS: usize = 8;
pub const MAX_SHADOW_LAYERS: usize = 8;

pub const ID_NONE: u32 = 0;
pub const ID_OBJECT: u32 = 1;
pub const ID_GROUND: u32 = 2;

/// frame.glsl `EFFECT_*`: which learned effect the effect buffer holds.
pub const EFFECT_OFF: u32 = 0;
pub const EFFECT_AO: u32 = 1;
pub const EFFECT_GI: u32 = 2;
pub const EFFECT_SSS: u32 = 3;

/// What the composite pass shows (frame.glsl `VIEW_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum ViewMode {
    /// Direct diffuse lighting with shadows, tone-mapped.
    #[default]
    Lit = 0,
    Albedo = 1,
    Normal = 2,
    /// Direct irradiance E_direct (W/m^2) alone.
    DirectIrradiance = 3,
    /// The shadow-map visibility (1 = lit).
    Shadow = 4,
    /// The learned effect buffer alone: AO in false colour, GI indirect
    /// irradiance, SSS radiance.
    Effect = 5,
    /// The compare buffer as display colour: the viewer's FLIP error map of
    /// the method against the live reference (needs the viewer).
    Error = 6,
}

impl ViewMode {
    pub const ALL: [ViewMode; 7] = [
        ViewMode::Lit,
        ViewMode::Albedo,
        ViewMode::Normal,
        ViewMode::DirectIrradiance,
        ViewMode::Shadow,
        ViewMode::Effect,
        ViewMode::Error,
    ];

    pub fn label(self) -> &'static str {
        match self {
            ViewMode::Lit => "lit",
            ViewMode::Albedo => "albedo",
            ViewMode::Normal => "normal",
            ViewMode::DirectIrradiance => "direct irradiance",
            ViewMode::Shadow => "shadow",
            ViewMode::Effect => "effect buffer",
            ViewMode::Error => "error map (FLIP vs reference)",
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct FrameUniforms {
    pub view_proj: Mat4,
    pub inv_view_proj: Mat4,
    pub camera_position: Vec4,
    pub light_position: [Vec4; MAX_LIGHTS],
    pub light_intensity: [Vec4; MAX_LIGHTS],
    pub light_shadow: [UVec4; MAX_LIGHTS],
    pub shadow_view_proj: [Mat4; MAX_SHADOW_LAYERS],
    pub object_albedo: Vec4,
    pub ground_albedo: Vec4,
    pub counts: UVec4,
    pub params: Vec4,
    /// x: the learned effect in the effect buffer (`EFFECT_*`).
    pub shading: UVec4,
    /// rgb: the ambient irradiance AO scales (W/m^2).
    pub ambient: Vec4,
}

/// (member name, byte offset, byte size) of every member, in order; the
/// layout test compares this with the std140 layout of frame.glsl.
pub fn frame_uniforms_layout() -> crate::gpu::Layout {
    crate::gpu_layout!(FrameUniforms {
        view_proj: Mat4,
        inv_view_proj: Mat4,
        camera_position: Vec4,
        light_position: [Vec4; MAX_LIGHTS],
        light_intensity: [Vec4; MAX_LIGHTS],
        light_shadow: [UVec4; MAX_LIGHTS],
        shadow_view_proj: [Mat4; MAX_SHADOW_LAYERS],
        object_albedo: Vec4,
        ground_albedo: Vec4,
        counts: UVec4,
        params: Vec4,
        shading: UVec4,
        ambient: Vec4,
    })
}
