//! Split comparison: a second method of the same effect on the same frame.
//! It reads this frame's G-buffer, runs its own passes (timed under
//! "compare: ..." names) into its own effect buffer, and the composite
//! shades the columns right of the divider with it. The divider costs only
//! the second method's passes.

use super::bounce_far_field::BounceFarFieldPass;
use super::learned::{LearnedSettings, LearnedShading};
use super::point_cloud::PointCloudPass;
use super::point_hierarchy::PointHierarchyPass;
use super::point_light::PointLightPass;
use super::sample_set_mean::SampleSetMeanPass;
use super::screen_space::{ScreenSpacePass, SsQuality};
use crate::core::{Effect, Variant};
use crate::gpu::{Image, PassTime};

/// The method shown right of the divider.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompareMethod {
    /// Direct light only (the effect off).
    Off,
    /// A learned method: ours or an ablation.
    Learned(Variant),
    /// The screen-space baseline of the effect.
    ScreenSpace(SsQuality),
    /// An effect buffer from the host (the viewer's live path-traced
    /// reference, [`crate::render::Renderer::set_compare_effect`]).
    Reference,
}

impl CompareMethod {
    /// The label the viewer and the timing output use.
    pub fn label(self) -> &'static str {
        match self {
            CompareMethod::Off => "effect off",
            CompareMethod::Learned(v) => v.name(),
            CompareMethod::ScreenSpace(_) => "ss",
            CompareMethod::Reference => "reference",
        }
    }
}

/// Timing names of the second side's passes (the same passes as the first
/// side's, so they need names of their own in the timing output).
pub const COMPARE_ALIASES: [(&str, &str); 11] = [
    (PointCloudPass::NAME, "compare: point cloud"),
    (PointHierarchyPass::SELECT_NAME, "compare: point selection"),
    (PointHierarchyPass::NAME, "compare: point hierarchy"),
    (PointLightPass::NAME, "compare: light at points"),
    (BounceFarFieldPass::NAME, "compare: GI far field"),
    ("f3D", "compare: f3D"),
    ("f2D", "compare: f2D"),
    (SampleSetMeanPass::NAME, "compare: sample-set mean"),
    (ScreenSpacePass::PASSES[0], "compare: SSAO"),
    (ScreenSpacePass::PASSES[1], "compare: SSGI"),
    (ScreenSpacePass::PASSES[2], "compare: SSSS"),
];

/// Whether a timed pass belongs to the comparison's second side.
pub fn is_compare_pass(p: &PassTime) -> bool {
    p.name.starts_with("compare: ")
}

/// The second side of a split comparison: its passes and its effect buffer.
pub struct Comparison {
    // Drop order: the passes write the image.
    pub learned: Option<LearnedShading>,
    pub screen_space: Option<ScreenSpacePass>,
    pub effect: Image,
    /// Host pixels for the effect buffer (the reference), copied in at the
    /// next frame when `pending`.
    pub upload: Option<crate::gpu::Buffer>,
    pub pending: bool,
    pub method: CompareMethod,
}

impl Comparison {
    /// The learned settings of the second side, from the first side's.
    pub fn learned_settings(
        method: CompareMethod,
        first: LearnedSettings,
    ) -> Option<LearnedSettings> {
        match method {
            CompareMethod::Learned(variant) => Some(LearnedSettings { variant, ..first }),
            _ => None,
        }
    }

    /// The effect the second side shows (None: off).
    pub fn shown(&self, effect: Effect) -> Option<Effect> {
        (self.method != CompareMethod::Off).then_some(effect)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every learned and screen-space pass has a timing name of its own on
    /// the second side (a pass without one would be timed twice under one
    /// name).
    #[test]
    fn every_method_pass_has_a_compare_alias() {
        for name in LearnedShading::PASSES
            .iter()
            .chain(&ScreenSpacePass::PASSES)
        {
            assert!(
                COMPARE_ALIASES.iter().any(|(first, _)| first == name),
                "no compare alias for the pass '{name}'"
            );
        }
    }
}
