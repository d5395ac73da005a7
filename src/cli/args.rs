//! The options several commands share: the scene, the frame, the look of
//! a rendered frame (view mode, effect, method, r0, ...), and their checks.

use crate::core::{Effect, Method};
use crate::render::learned::LearnedSettings;
use crate::render::screen_space::SsQuality;
use crate::render::{RenderSettings, ViewMode};
use crate::scene::Scene;
use anyhow::bail;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Clone)]
pub struct SceneArg {
    /// Scene file (TOML, see docs/scene-format.md); default: the shipped animated horse.
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

impl SceneArg {
    pub fn load(&self) -> anyhow::Result<Scene> {
        let path = self.scene.clone().unwrap_or_else(Scene::default_path);
        Ok(Scene::load(&path)?)
    }
}

#[derive(Args, Clone)]
pub struct FrameArg {
    /// Keyframe index (time = N / fps; loops past the last keyframe).
    #[arg(long, conflicts_with = "time")]
    pub frame: Option<usize>,
    /// Animation time in seconds.
    #[arg(long)]
    pub time: Option<f32>,
}

impl FrameArg {
    pub fn time(&self, scene: &Scene) -> anyhow::Result<f32> {
        match (self.frame, self.time) {
            (_, Some(t)) if !t.is_finite() || t < 0.0 => {
                bail!("--time {t}: must be a finite number of seconds >= 0")
            }
            (_, Some(t)) => Ok(t),
            (Some(f), None) => Ok(scene.time_of_frame(f)),
            (None, None) => Ok(0.0),
        }
    }
}

#[derive(Args, Clone)]
pub struct LookArgs {
    /// What to show (reference: the viewer's live path-traced reference).
    #[arg(long, value_enum, default_value_t = ViewModeArg::Lit)]
    pub view_mode: ViewModeArg,
    /// Exposure multiplier before tone mapping.
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f32,
    /// Shadow-map resolution (square, per layer).
    #[arg(long, default_value_t = 1024)]
    pub shadow_map_size: u32,
    /// Learned effect: off (direct light only), ao, gi or sss [default: gi
    /// for the viewer, off for render and bench].
    #[arg(long, value_enum)]
    pub effect: Option<EffectArg>,
    /// Method of the effect: ours (f3D + f2D), 2d-only, 3d-only (the
    /// ablations) or ss (the screen-space baseline: SSAO, SSGI, SSSS).
    #[arg(long, value_parser = super::values::frame_method(), default_value_t = Method::Ours)]
    pub method: Method,
    /// Quality preset of the screen-space baselines.
    #[arg(long, value_enum, default_value_t = SsQuality::Paper)]
    pub ss_quality: SsQuality,
    /// Poisson-disk radius of the network's level 0 (unit-size scene; the
    /// speed/accuracy knob; the shipped models are trained for 0.02-0.04).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_R0)]
    pub r0: f32,
    /// Fixed surface samples of the scene that the point cloud draws from.
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_SAMPLES)]
    pub samples: u32,
    /// Seed of those samples (another seed draws another sample set of the
    /// same density: how much the learned output depends on which points
    /// it got).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_SAMPLE_SEED)]
    pub sample_seed: u64,
    /// Sample sets per frame (1-8): the learned path runs on that many sets
    /// of fixed samples (seeds --sample-seed, +1, ...) and shows the mean,
    /// for that many times its time and memory; fewer blotches.
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_SAMPLE_SETS)]
    pub sample_sets: u32,
    /// Ambient irradiance (W/m², grey) that AO scales in the composite.
    #[arg(long, default_value_t = 0.5)]
    pub ambient: f32,
    /// Weights file to use instead of the shipped one (assets/weights/).
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EffectArg {
    Off,
    Ao,
    Gi,
    Sss,
}

impl LookArgs {
    /// The render settings, with `default_effect` where no --effect was given.
    pub fn settings(&self, default_effect: EffectArg) -> anyhow::Result<RenderSettings> {
        let effect_arg = self.effect.unwrap_or(default_effect);
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            bail!("--exposure {}: must be a positive number", self.exposure);
        }
        if !(16..=8192).contains(&self.shadow_map_size) {
            bail!(
                "--shadow-map-size {}: must be in 16..=8192",
                self.shadow_map_size
            );
        }
        if !crate::core::is_valid_r0(self.r0) {
            bail!(
                "--r0 {}: must be in (0, 1] (the slider's range is 0.005-0.05)",
                self.r0
            );
        }
        if !(1..=4_000_000).contains(&self.samples) {
            bail!("--samples {}: must be in 1..=4000000", self.samples);
        }
        if let Err(e) = crate::core::sample_sets::check_sample_sets(self.sample_sets) {
            bail!("{e}");
        }
        if !(self.ambient.is_finite() && self.ambient >= 0.0) {
            bail!("--ambient {}: must be a number >= 0", self.ambient);
        }
        if effect_arg == EffectArg::Off && self.weights.is_some() {
            bail!("--weights needs --effect ao|gi|sss");
        }
        let effect = match effect_arg {
            EffectArg::Off => None,
            EffectArg::Ao => Some(Effect::Ao),
            EffectArg::Gi => Some(Effect::Gi),
            EffectArg::Sss => Some(Effect::Sss),
        };
        if let Some(w) = &self.weights {
            if !w.is_file() {
                bail!("--weights {}: no such file", w.display());
            }
        }
        let variant = self.method.variant();
        if variant.is_none() && self.weights.is_some() {
            bail!("--weights is for the learned methods, not --method ss");
        }
        if variant.is_none() && effect.is_none() {
            bail!("--method ss needs --effect ao|gi|sss");
        }
        Ok(RenderSettings {
            view_mode: self.view_mode.view_mode()?,
            exposure: self.exposure,
            shadow_map_size: self.shadow_map_size,
            learned: effect
                .zip(variant)
                .map(|(effect, variant)| LearnedSettings {
                    effect,
                    variant,
                    r0: self.r0,
                    samples: self.samples,
                    sample_seed: self.sample_seed,
                    sample_sets: self.sample_sets,
                }),
            ambient: self.ambient,
            light_gain: 1.0,
            screen_space: effect
                .filter(|_| variant.is_none())
                .map(|e| (e, self.ss_quality)),
        })
    }
}

/// The renderer's view modes, and the viewer's live reference.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewModeArg {
    Lit,
    Albedo,
    Normal,
    DirectIrradiance,
    Shadow,
    Effect,
    Reference,
    /// The viewer's FLIP error map of the method against the live reference.
    Error,
}

impl ViewModeArg {
    pub fn view_mode(self) -> anyhow::Result<ViewMode> {
        Ok(match self {
            ViewModeArg::Lit => ViewMode::Lit,
            ViewModeArg::Albedo => ViewMode::Albedo,
            ViewModeArg::Normal => ViewMode::Normal,
            ViewModeArg::DirectIrradiance => ViewMode::DirectIrradiance,
            ViewModeArg::Shadow => ViewMode::Shadow,
            ViewModeArg::Effect => ViewMode::Effect,
            ViewModeArg::Reference => bail!(
                "--view-mode reference is the viewer's live path tracer; headless, use `deeplight reference --effect ao|gi|sss`"
            ),
            ViewModeArg::Error => bail!(
                "--view-mode error is the viewer's error map against its live reference; headless, `deeplight eval` draws the FLIP maps"
            ),
        })
    }
}

pub fn check_extension(path: &std::path::Path, ext: &str, flag: &str) -> anyhow::Result<()> {
    let ok = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(ext));
    if !ok {
        bail!("{flag} {}: expected a .{ext} file", path.display());
    }
    Ok(())
}
