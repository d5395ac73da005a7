//! `deeplight view` (and no command): the interactive viewer's options,
//! checked before a window opens.

use super::args::{EffectArg, FrameArg, LookArgs, SceneArg, ViewModeArg};
use crate::core::{Effect, Method};
use crate::render::compare::CompareMethod;
use crate::render::{RenderSettings, ViewMode};
use crate::scene::Scene;
use crate::util::parse_size;
use crate::viewer::{self, ViewerOptions};
use anyhow::{bail, Context as _};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Clone)]
pub struct ViewArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    /// Window size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Render this many frames, then exit (for tests; the animation advances
    /// one keyframe per frame).
    #[arg(long)]
    pub exit_after_frames: Option<u64>,
    /// With --exit-after-frames or --exit-at-spp: save the last presented
    /// frame (PNG).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Exit at the first frame that shows the live reference (or the error
    /// map against it) with at least this many samples per pixel (for
    /// tests; needs --view-mode reference|error or --compare reference; the
    /// animation holds still at --frame/--time).
    #[arg(long, conflicts_with_all = ["exit_after_frames", "stress"])]
    pub exit_at_spp: Option<u32>,
    /// Write the live reference's coarse image and every refinement at a
    /// power-of-two spp as DIR/reference-NNNNspp.exr (the effect buffer in
    /// the reference's units; the coarse image is 0000spp); with
    /// --view-mode error also DIR/error-map-reference.exr, the refinement
    /// the last error map was computed against.
    #[arg(long, value_name = "DIR")]
    pub reference_out: Option<PathBuf>,
    /// Record every frame's timings (per-pass GPU ms, CPU ms, point counts,
    /// r0, effect, method) and write them as CSV (or JSON) on exit.
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// With --exit-after-frames: switch effect / method / r0 every frame
    /// and resize / minimise the window every few frames (robustness test).
    #[arg(long, requires = "exit_after_frames")]
    pub stress: bool,
    /// Start paused at this keyframe / time (the animation holds still, so
    /// a live reference keeps refining; also with --exit-after-frames).
    #[command(flatten)]
    pub frame: FrameArg,
    /// Split comparison: this method right of a draggable divider, the
    /// --method left of it (same effect, same frame): ours, 2d-only,
    /// 3d-only, ss (at --ss-quality), off (the effect off) or reference
    /// (the CPU path tracer, refining while the view holds still).
    #[arg(long, value_enum)]
    pub compare: Option<CompareArg>,
    #[command(flatten)]
    pub look: LookArgs,
}

/// `--compare`: a method, or the effect off, or the live reference.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum CompareArg {
    Method(Method),
    Off,
    Reference,
}

impl clap::ValueEnum for CompareArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            CompareArg::Method(Method::Ours),
            CompareArg::Method(Method::TwoDOnly),
            CompareArg::Method(Method::ThreeDOnly),
            CompareArg::Method(Method::Ss),
            CompareArg::Off,
            CompareArg::Reference,
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(match self {
            CompareArg::Method(m) => m.name(),
            CompareArg::Off => "off",
            CompareArg::Reference => "reference",
        }))
    }
}

pub fn view(args: ViewArgs) -> anyhow::Result<()> {
    if let Some(c) = &args.capture {
        if !matches!(c.extension().and_then(|e| e.to_str()), Some("json" | "csv")) {
            bail!("--capture {}: expected a .csv or .json file", c.display());
        }
    }
    let scene = args.scene.load()?;
    // --view-mode reference: the lit frame, the live reference over all of
    // it; --view-mode error: the error map against it, over all of it.
    let error_map = args.look.view_mode == ViewModeArg::Error;
    let full_reference = args.look.view_mode == ViewModeArg::Reference || error_map;
    let mut look = args.look.clone();
    if full_reference {
        if args.compare.is_some() {
            bail!("--view-mode reference|error shows the whole view against the reference; for a split use --compare reference");
        }
        look.view_mode = ViewModeArg::Lit;
    }
    let mut settings = look.settings(EffectArg::Gi)?;
    if error_map {
        if settings.learned.is_none() && settings.screen_space.is_none() {
            bail!("--view-mode error: needs an effect on (--effect ao|gi|sss) to compare with the reference");
        }
        settings.view_mode = ViewMode::Error;
    }
    let live_reference = full_reference || args.compare == Some(CompareArg::Reference);
    if args.exit_at_spp.is_some() && !live_reference {
        bail!("--exit-at-spp: needs the live reference (--view-mode reference|error or --compare reference)");
    }
    if args.reference_out.is_some() && !live_reference {
        bail!("--reference-out: needs the live reference (--view-mode reference|error or --compare reference)");
    }
    if args.screenshot.is_some() && args.exit_after_frames.is_none() && args.exit_at_spp.is_none() {
        bail!("--screenshot: needs --exit-after-frames or --exit-at-spp (the frame it saves is the last)");
    }
    if let Some(dir) = &args.reference_out {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "--reference-out {}: cannot create the folder",
                dir.display()
            )
        })?;
    }
    let compare = args.compare.map(|c| match c {
        CompareArg::Method(m) => match m.variant() {
            Some(v) => CompareMethod::Learned(v),
            None => CompareMethod::ScreenSpace(args.look.ss_quality),
        },
        CompareArg::Off => CompareMethod::Off,
        CompareArg::Reference => CompareMethod::Reference,
    });
    let compare = if full_reference {
        Some(CompareMethod::Reference)
    } else {
        compare
    };
    if let Some(c) = compare {
        check_compare(&scene, &settings, c)?;
    }
    // --exit-at-spp holds the animation still (at time 0 unless --frame/--time).
    let paused_at =
        (args.frame.frame.is_some() || args.frame.time.is_some() || args.exit_at_spp.is_some())
            .then(|| args.frame.time(&scene))
            .transpose()?;
    viewer::run(ViewerOptions {
        scene,
        width: args.size.0,
        height: args.size.1,
        exit_after_frames: args.exit_after_frames,
        screenshot: args.screenshot,
        settings,
        weights: args.look.weights.clone(),
        capture: args.capture,
        stress: args.stress,
        compare,
        full_reference,
        paused_at,
        exit_at_spp: args.exit_at_spp,
        reference_out: args.reference_out,
    })
}

/// `--compare` against the first method, before a window opens.
pub fn check_compare(
    scene: &Scene,
    settings: &RenderSettings,
    compare: CompareMethod,
) -> anyhow::Result<()> {
    let label = compare.label();
    let (effect, same) = match (settings.learned, settings.screen_space) {
        (Some(l), _) => (l.effect, compare == CompareMethod::Learned(l.variant)),
        (None, Some((e, q))) => (e, compare == CompareMethod::ScreenSpace(q)),
        (None, None) => bail!("--compare {label}: needs an effect on (--effect ao|gi|sss)"),
    };
    if same {
        bail!("--compare {label}: that is the --method already shown; compare with another method");
    }
    if effect == Effect::Sss && scene.material.medium.is_none() {
        bail!("--compare {label}: the scene cannot show SSS (its object has no [object.medium]; docs/scene-format.md)");
    }
    Ok(())
}
