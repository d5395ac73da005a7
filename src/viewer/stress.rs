//! `--stress`: the settings and window changes the robustness test cycles
//! through, one step per frame.

use super::ViewerOptions;
use crate::render::RenderSettings;

/// The stress mode's settings for frame `i`: a different effect, method or
/// r0 every frame (SSS included, which a scene without a medium refuses:
/// the viewer shows the error and falls back to no effect).
pub(super) fn stress_settings(settings: &mut RenderSettings, options: &ViewerOptions, i: u64) {
    use crate::core::{Effect, Variant};
    use crate::render::learned::LearnedSettings;
    use crate::render::screen_space::SsQuality;
    let samples = options
        .settings
        .learned
        .map_or(6000, |l| l.samples.min(6000));
    let r0 = 0.01 + 0.01 * (i % 5) as f32;
    let l = |effect, variant| {
        Some(LearnedSettings {
            effect,
            variant,
            r0,
            samples,
            sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
            sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
        })
    };
    let (learned, ss) = match i % 8 {
        0 | 1 => (l(Effect::Ao, Variant::Ours), None),
        2 => (l(Effect::Gi, Variant::TwoDOnly), None),
        3 => (l(Effect::Ao, Variant::ThreeDOnly), None),
        4 => (None, Some((Effect::Ao, SsQuality::Fast))),
        5 => (None, Some((Effect::Gi, SsQuality::Fast))),
        6 => (None, None),
        _ => (l(Effect::Sss, Variant::Ours), None),
    };
    settings.learned = learned;
    settings.screen_space = ss;
}

/// How long the stress mode keeps its window minimised.
pub(super) const STRESS_MINIMISED: std::time::Duration = std::time::Duration::from_millis(400);
