//! `deeplight eval`: its options; the evaluation itself is `eval::run`.

use crate::core::{Effect, Method};
use crate::eval::run::{run_eval, EvalOptions};
use crate::render::learned::LearnedSettings;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Effects to evaluate (comma-separated: ao,gi,sss).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        required_unless_present = "replot"
    )]
    pub effect: Vec<Effect>,
    /// Evaluate nothing: redraw --out's report (report.md, the plots, and
    /// --markdown) from its results.json, e.g. after a change of the plots.
    #[arg(long)]
    pub replot: bool,
    /// With --replot: take the temporal table (and its note) from the
    /// report in this folder (a `--temporal-only` run), writing the merged
    /// results.json.
    #[arg(long, requires = "replot", value_name = "REPORT_DIR")]
    pub temporal_from: Option<PathBuf>,
    /// With --replot: take the effects this report lacks (their rows,
    /// grids and curve) from the report in this folder, e.g. after
    /// evaluating one effect again; a note names the folder.
    #[arg(long, requires = "replot", value_name = "REPORT_DIR")]
    pub effects_from: Option<PathBuf>,
    /// Scene files (default: the shipped test scenes of each effect; a
    /// scene without a medium is skipped for SSS).
    #[arg(long, num_args = 1..)]
    pub scenes: Vec<PathBuf>,
    /// Baked dataset folders for the 3D MSE on their test split (one per
    /// effect; the effect is read from the manifest). Without one, the 3D
    /// MSE column stays empty for that effect.
    #[arg(long)]
    pub data: Vec<PathBuf>,
    /// Split of the datasets for the 3D MSE.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Methods to compare (comma-separated).
    #[arg(long, value_parser = super::values::eval_method(), value_delimiter = ',', default_values_t = Method::ALL)]
    pub methods: Vec<Method>,
    /// Evaluation resolution (images, timings, memory).
    #[arg(long, default_value = "512x512", value_parser = crate::util::parse_size)]
    pub size: (u32, u32),
    /// Keyframe of the image comparison.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Consecutive keyframes of the temporal clip (from --frame; 0 or 1: no
    /// temporal measurement).
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    /// Resolution of the temporal clip (default: half of --size).
    #[arg(long, value_parser = crate::util::parse_size)]
    pub temporal_size: Option<(u32, u32)>,
    /// Only the temporal table (every animated scene, the reference's own
    /// floor, the eps-flicker): no still images, timings or sweeps.
    #[arg(long)]
    pub temporal_only: bool,
    /// Reference samples per pixel.
    #[arg(long, default_value_t = 512)]
    pub spp: u32,
    /// Reference samples per pixel for one scene (NAME=SPP, repeatable):
    /// for a scene whose light needs more samples than --spp for the
    /// reference's own floor to sit well below the methods' error.
    #[arg(long, value_name = "NAME=SPP", value_parser = parse_scene_spp)]
    pub scene_spp: Vec<(String, u32)>,
    /// Poisson radius of the learned methods (images, Table 1, 3D MSE).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_R0)]
    pub r0: f32,
    /// Sample sets per frame of the learned methods (1-8; their mean is
    /// shown, for that many times the learned passes' time).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_SAMPLE_SETS)]
    pub sample_sets: u32,
    /// r0 values of Table 2 and the speed/accuracy curve (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [0.01f32, 0.015, 0.02, 0.03, 0.04, 0.05])]
    pub r0_sweep: Vec<f32>,
    /// Frames timed per method (after the warm-up; median, min, max).
    #[arg(long, default_value_t = 10)]
    pub timing_frames: usize,
    /// Frames rendered before timing.
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// Reference image cache (default: $XDG_CACHE_HOME/deeplight/reference
    /// or ~/.cache/deeplight/reference).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Report folder: report.md, results.json, curve.csv/png, grids.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest tile side of the image grids: bigger images are shown
    /// box-filtered by an integer factor (metrics always use full size).
    #[arg(long, default_value_t = 256)]
    pub grid_max: u32,
    /// Also write the report's markdown here, its links pointing into --out
    /// (e.g. docs/results.md next to --out docs/results).
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

impl From<EvalArgs> for EvalOptions {
    fn from(a: EvalArgs) -> EvalOptions {
        EvalOptions {
            effect: a.effect,
            replot: a.replot,
            temporal_from: a.temporal_from,
            effects_from: a.effects_from,
            scenes: a.scenes,
            data: a.data,
            split: a.split,
            methods: a.methods,
            size: a.size,
            frame: a.frame,
            frames: a.frames,
            temporal_size: a.temporal_size,
            temporal_only: a.temporal_only,
            spp: a.spp,
            scene_spp: a.scene_spp,
            r0: a.r0,
            sample_sets: a.sample_sets,
            r0_sweep: a.r0_sweep,
            timing_frames: a.timing_frames,
            warmup: a.warmup,
            cache: a.cache,
            out: a.out,
            grid_max: a.grid_max,
            markdown: a.markdown,
        }
    }
}

fn parse_scene_spp(s: &str) -> Result<(String, u32), String> {
    let (name, spp) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected NAME=SPP, e.g. fox=16384"))?;
    let spp: u32 = spp
        .parse()
        .ok()
        .filter(|&n| n > 0)
        .ok_or_else(|| format!("{s:?}: SPP must be a positive whole number"))?;
    if name.is_empty() {
        return Err(format!("{s:?}: the scene name is empty"));
    }
    Ok((name.to_string(), spp))
}

pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    run_eval(a.into())
}
