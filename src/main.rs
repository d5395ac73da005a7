//! The `deeplight` command line: the viewer, headless render, scene export,
//! reference, bench, bake, dataset, train, infer and eval (README: Command line).

use anyhow::{bail, Context as _};
use clap::{Args, Parser, Subcommand};
use deeplight::app::headless::{new_renderer, render_with, HeadlessOptions};
use deeplight::app::timings::{self, FrameRecord};
use deeplight::app::viewer::{self, ViewerOptions};
use deeplight::gpu::{validation_error_count, validation_requested, Context};
use deeplight::net::{Effect, Variant};
use deeplight::render::compare::CompareMethod;
use deeplight::render::learned::LearnedSettings;
use deeplight::render::screen_space::SsQuality;
use deeplight::render::{RenderSettings, ViewMode};
use deeplight::scene::{write_obj, Scene};
use deeplight::util::parse_size;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "deeplight",
    version,
    about = "Learned light transport (AO, GI, SSS) on 3D point clouds, in real time with Vulkan"
)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Without a subcommand: the viewer's options (`deeplight --effect ao`).
    #[command(flatten)]
    view: ViewArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Open the interactive viewer (the default command).
    View(ViewArgs),
    /// Render one frame headless to PNG (and EXR); no window system needed.
    Render(RenderArgs),
    /// Scene utilities.
    #[command(subcommand)]
    Scene(SceneCommand),
    /// Path-traced ground truth per pixel (CPU): AO, GI, SSS or the full radiance image.
    Reference(ReferenceArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Bake a training dataset: per-point labels from the path tracer.
    Bake(deeplight::app::learn::BakeArgs),
    /// Dataset utilities.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Train a network (CPU) on a baked dataset.
    Train(deeplight::app::learn::TrainArgs),
    /// Run trained networks on a dataset split and report the 3D MSE (CPU).
    Infer(deeplight::app::learn::InferArgs),
    /// Every method against the path-traced ground truth: accuracy, GPU
    /// time and memory, points per r0, the speed/accuracy curve, temporal
    /// stability; writes a report (markdown, JSON, plots, image grids).
    Eval(deeplight::app::eval::EvalArgs),
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Counts, label histogram and validity of every file of a dataset.
    Stats(deeplight::app::learn::DatasetStatsArgs),
    /// Label noise: RMS label difference against a re-bake with more samples.
    Compare(deeplight::app::learn::DatasetCompareArgs),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// GPU time per pass over many frames of the animation (median/min/max).
    Frame(BenchFrameArgs),
    /// CPU path tracer: incoherent AO and GI rays per second, variance per spp.
    Trace(BenchTraceArgs),
    /// Training steps per second on a baked dataset, and where a step's time goes.
    Train(deeplight::app::train_bench::BenchTrainArgs),
    /// GI on the object and next to it against the ground's size (path tracer).
    GroundReach(BenchReachArgs),
}

#[derive(Args)]
struct BenchReachArgs {
    #[command(flatten)]
    scene: SceneArg,
    /// Ground square sides to compare (comma-separated).
    #[arg(long, default_value = "1,1.5,2,3,4,6,8,16", value_delimiter = ',')]
    sizes: Vec<f32>,
    /// Points on the object (and half as many on the ground next to it).
    #[arg(long, default_value_t = 2000)]
    points: usize,
    /// GI paths per point.
    #[arg(long, default_value_t = 256)]
    spp: u32,
}

#[derive(Args)]
struct BenchTraceArgs {
    #[command(flatten)]
    scene: SceneArg,
    #[command(flatten)]
    frame: FrameArg,
    /// Query points per scene.
    #[arg(long, default_value_t = 8192)]
    points: usize,
    /// AO rays per point.
    #[arg(long, default_value_t = 256)]
    ao_spp: u32,
    /// GI paths per point.
    #[arg(long, default_value_t = 64)]
    gi_spp: u32,
    /// Points of the variance table (0: skip it).
    #[arg(long, default_value_t = 32)]
    variance_points: usize,
    /// Seeds per point of the variance table.
    #[arg(long, default_value_t = 64)]
    variance_reps: u32,
}

#[derive(Args)]
struct ReferenceArgs {
    #[command(flatten)]
    scene: SceneArg,
    #[command(flatten)]
    frame: FrameArg,
    /// What to compute: ao (all three channels), gi (E_indirect, W/m^2),
    /// sss (SSS radiance), radiance (the full image, W/(m^2 sr)).
    #[arg(long, value_enum)]
    effect: deeplight::reference::Effect,
    /// Samples per pixel (AO rays, GI/SSS/radiance paths).
    #[arg(long)]
    spp: u32,
    /// Image size.
    #[arg(long, default_value = "256x256", value_parser = parse_size)]
    size: (u32, u32),
    /// Output: linear RGB EXR (0 where nothing is visible).
    #[arg(long)]
    out: PathBuf,
    /// Also write a tone-mapped sRGB PNG (AO as is, others 1 - exp(-x)).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Random seed (the same seed gives bit-identical images).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sampling of the first two dimensions.
    #[arg(long, value_enum, default_value_t = deeplight::reference::SamplerKind::Sobol)]
    sampler: deeplight::reference::SamplerKind,
}

#[derive(Args)]
struct BenchFrameArgs {
    #[command(flatten)]
    scene: SceneArg,
    #[arg(long, default_value = "1024x1024", value_parser = parse_size)]
    size: (u32, u32),
    /// Frames measured (after the warm-up).
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// Frames rendered first and not measured.
    #[arg(long, default_value_t = 5)]
    warmup: usize,
    /// Also write every frame's record (CSV or JSON by extension).
    #[arg(long)]
    timings: Option<PathBuf>,
    #[command(flatten)]
    look: LookArgs,
}

#[derive(Subcommand)]
enum SceneCommand {
    /// Write the normalised world-space geometry (object + ground) of one frame as OBJ.
    Export(ExportArgs),
}

#[derive(Args, Clone)]
struct SceneArg {
    /// Scene file (TOML, see docs/scene-format.md); default: the shipped animated horse.
    #[arg(long)]
    scene: Option<PathBuf>,
}

impl SceneArg {
    fn load(&self) -> anyhow::Result<Scene> {
        let path = self.scene.clone().unwrap_or_else(Scene::default_path);
        Ok(Scene::load(&path)?)
    }
}

#[derive(Args, Clone)]
struct FrameArg {
    /// Keyframe index (time = N / fps; loops past the last keyframe).
    #[arg(long, conflicts_with = "time")]
    frame: Option<usize>,
    /// Animation time in seconds.
    #[arg(long)]
    time: Option<f32>,
}

impl FrameArg {
    fn time(&self, scene: &Scene) -> anyhow::Result<f32> {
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
struct LookArgs {
    /// What to show (reference: the viewer's live path-traced reference).
    #[arg(long, value_enum, default_value_t = ViewModeArg::Lit)]
    view_mode: ViewModeArg,
    /// Exposure multiplier before tone mapping.
    #[arg(long, default_value_t = 1.0)]
    exposure: f32,
    /// Shadow-map resolution (square, per layer).
    #[arg(long, default_value_t = 1024)]
    shadow_map_size: u32,
    /// Learned effect: off (direct light only), ao, gi or sss [default: gi
    /// for the viewer, off for render and bench].
    #[arg(long, value_enum)]
    effect: Option<EffectArg>,
    /// Method of the effect: ours (f3D + f2D), 2d-only, 3d-only (the
    /// ablations) or ss (the screen-space baseline: SSAO, SSGI, SSSS).
    #[arg(long, value_enum, default_value_t = MethodArg::Ours)]
    method: MethodArg,
    /// Quality preset of the screen-space baselines.
    #[arg(long, value_enum, default_value_t = SsQuality::Paper)]
    ss_quality: SsQuality,
    /// Poisson-disk radius of the network's level 0 (unit-size scene; the
    /// speed/accuracy knob; the shipped models are trained for 0.02-0.04).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_R0)]
    r0: f32,
    /// Fixed surface samples of the scene that the point cloud draws from.
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_SAMPLES)]
    samples: u32,
    /// Ambient irradiance (W/m², grey) that AO scales in the composite.
    #[arg(long, default_value_t = 0.5)]
    ambient: f32,
    /// Weights file to use instead of the shipped one (assets/weights/).
    #[arg(long)]
    weights: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MethodArg {
    Ours,
    #[value(name = "2d-only")]
    TwoDOnly,
    #[value(name = "3d-only")]
    ThreeDOnly,
    Ss,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum EffectArg {
    Off,
    Ao,
    Gi,
    Sss,
}

impl LookArgs {
    /// The render settings, with `default_effect` where no --effect was given.
    fn settings(&self, default_effect: EffectArg) -> anyhow::Result<RenderSettings> {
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
        if !(self.r0.is_finite() && self.r0 > 0.0 && self.r0 <= 1.0) {
            bail!(
                "--r0 {}: must be in (0, 1] (the slider's range is 0.005-0.05)",
                self.r0
            );
        }
        if !(1..=4_000_000).contains(&self.samples) {
            bail!("--samples {}: must be in 1..=4000000", self.samples);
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
        let variant = match self.method {
            MethodArg::Ours => Some(Variant::Ours),
            MethodArg::TwoDOnly => Some(Variant::TwoDOnly),
            MethodArg::ThreeDOnly => Some(Variant::ThreeDOnly),
            MethodArg::Ss => None,
        };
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
                }),
            ambient: self.ambient,
            light_gain: 1.0,
            screen_space: effect
                .filter(|_| variant.is_none())
                .map(|e| (e, self.ss_quality)),
        })
    }
}

#[derive(Args, Clone)]
struct ViewArgs {
    #[command(flatten)]
    scene: SceneArg,
    /// Window size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: (u32, u32),
    /// Render this many frames, then exit (for tests; the animation advances
    /// one keyframe per frame).
    #[arg(long)]
    exit_after_frames: Option<u64>,
    /// With --exit-after-frames or --exit-at-spp: save the last presented
    /// frame (PNG).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Exit at the first frame that shows the live reference (or the error
    /// map against it) with at least this many samples per pixel (for
    /// tests; needs --view-mode reference|error or --compare reference; the
    /// animation holds still at --frame/--time).
    #[arg(long, conflicts_with_all = ["exit_after_frames", "stress"])]
    exit_at_spp: Option<u32>,
    /// Write the live reference's coarse image and every refinement at a
    /// power-of-two spp as DIR/reference-NNNNspp.exr (the effect buffer in
    /// the reference's units; the coarse image is 0000spp); with
    /// --view-mode error also DIR/error-map-reference.exr, the refinement
    /// the last error map was computed against.
    #[arg(long, value_name = "DIR")]
    reference_out: Option<PathBuf>,
    /// Record every frame's timings (per-pass GPU ms, CPU ms, point counts,
    /// r0, effect, method) and write them as CSV (or JSON) on exit.
    #[arg(long)]
    capture: Option<PathBuf>,
    /// With --exit-after-frames: switch effect / method / r0 every frame
    /// and resize / minimise the window every few frames (robustness test).
    #[arg(long, requires = "exit_after_frames")]
    stress: bool,
    /// Start paused at this keyframe / time (the animation holds still, so
    /// a live reference keeps refining; also with --exit-after-frames).
    #[command(flatten)]
    frame: FrameArg,
    /// Split comparison: this method right of a draggable divider, the
    /// --method left of it (same effect, same frame): ours, 2d-only,
    /// 3d-only, ss (at --ss-quality), off (the effect off) or reference
    /// (the CPU path tracer, refining while the view holds still).
    #[arg(long, value_enum)]
    compare: Option<CompareArg>,
    #[command(flatten)]
    look: LookArgs,
}

/// The renderer's view modes, and the viewer's live reference.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ViewModeArg {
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
    fn view_mode(self) -> anyhow::Result<ViewMode> {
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

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CompareArg {
    Ours,
    #[value(name = "2d-only")]
    TwoDOnly,
    #[value(name = "3d-only")]
    ThreeDOnly,
    Ss,
    Off,
    Reference,
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArg,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: (u32, u32),
    #[command(flatten)]
    frame: FrameArg,
    /// Output PNG (tone-mapped).
    #[arg(long)]
    out: PathBuf,
    /// Also write an EXR: with --effect the effect buffer of the method
    /// (learned or ss; the units of `deeplight reference --effect`),
    /// otherwise the linear radiance.
    #[arg(long)]
    exr: Option<PathBuf>,
    /// Also write the linear radiance as an EXR (with --effect).
    #[arg(long)]
    radiance_exr: Option<PathBuf>,
    /// Write the frame-timing record(s) as JSON (or CSV by extension) and
    /// print the GPU time of each pass.
    #[arg(long)]
    timings: Option<PathBuf>,
    /// Render the frame this many times after the warm-up (timing records).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Render the frame this many times first (marked as warm-up in the records).
    #[arg(long, default_value_t = 0)]
    warmup: usize,
    #[command(flatten)]
    look: LookArgs,
}

#[derive(Args)]
struct ExportArgs {
    #[command(flatten)]
    scene: SceneArg,
    #[command(flatten)]
    frame: FrameArg,
    /// Output OBJ (`o object`, `o ground`, with vertex normals).
    #[arg(long)]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // --help, --version and a bare `deeplight scene` print help as clap does.
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => {
            // Every failure of the program is one `error: ...` line (scripts
            // and tests rely on it); clap's usage errors span several lines.
            eprintln!("error: {}", usage_error_line(&e.render().to_string()));
            return ExitCode::from(2);
        }
    };
    let result = run(cli);
    let validation_errors = validation_error_count();
    match result {
        Err(e) if is_interrupted(&e) => {
            eprintln!("error: interrupted (Ctrl-C); no output written");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
        Ok(()) if validation_requested() && validation_errors > 0 => {
            eprintln!("error: {validation_errors} Vulkan validation error(s), see above");
            ExitCode::from(3)
        }
        Ok(()) => ExitCode::SUCCESS,
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => view(cli.view),
        Some(Command::View(a)) => view(a),
        Some(Command::Render(a)) => render(a),
        Some(Command::Scene(SceneCommand::Export(a))) => export(a),
        Some(Command::Bench(BenchCommand::Frame(a))) => bench_frame(a),
        Some(Command::Bench(BenchCommand::Trace(a))) => bench_trace(a),
        Some(Command::Bench(BenchCommand::GroundReach(a))) => bench_ground_reach(a),
        Some(Command::Bench(BenchCommand::Train(a))) => {
            deeplight::app::train_bench::run_bench_train(a)
        }
        Some(Command::Reference(a)) => reference(a),
        Some(Command::Bake(a)) => deeplight::app::learn::run_bake(a),
        Some(Command::Dataset(DatasetCommand::Stats(a))) => {
            deeplight::app::learn::run_dataset_stats(a)
        }
        Some(Command::Dataset(DatasetCommand::Compare(a))) => {
            deeplight::app::learn::run_dataset_compare(a)
        }
        Some(Command::Train(a)) => deeplight::app::learn::run_train(a),
        Some(Command::Infer(a)) => deeplight::app::learn::run_infer(a),
        Some(Command::Eval(a)) => deeplight::app::eval::run_eval(a),
    }
}

fn view(args: ViewArgs) -> anyhow::Result<()> {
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
        CompareArg::Ours => CompareMethod::Learned(Variant::Ours),
        CompareArg::TwoDOnly => CompareMethod::Learned(Variant::TwoDOnly),
        CompareArg::ThreeDOnly => CompareMethod::Learned(Variant::ThreeDOnly),
        CompareArg::Ss => CompareMethod::ScreenSpace(args.look.ss_quality),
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
fn check_compare(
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

fn render(args: RenderArgs) -> anyhow::Result<()> {
    check_extension(&args.out, "png", "--out")?;
    for (exr, flag) in [(&args.exr, "--exr"), (&args.radiance_exr, "--radiance-exr")] {
        if let Some(exr) = exr {
            check_extension(exr, "exr", flag)?;
        }
    }
    if let Some(t) = &args.timings {
        if !matches!(t.extension().and_then(|e| e.to_str()), Some("json" | "csv")) {
            bail!("--timings {}: expected a .json or .csv file", t.display());
        }
    }
    if args.repeat == 0 {
        bail!("--repeat 0: must be at least 1");
    }
    let scene = args.scene.load()?;
    let settings = args.look.settings(EffectArg::Off)?;
    if args.radiance_exr.is_some() && settings.learned.is_none() && settings.screen_space.is_none()
    {
        bail!("--radiance-exr needs --effect (without it, --exr is the radiance)");
    }
    let options = HeadlessOptions {
        width: args.size.0,
        height: args.size.1,
        time: args.frame.time(&scene)?,
        settings,
        camera: None,
        weights: args.look.weights.clone(),
    };
    let ctx = Arc::new(Context::headless().context("initialising Vulkan")?);
    let mut renderer = new_renderer(&ctx, &scene, &options)?;
    // --repeat measures every pass of every frame (no re-used latents).
    renderer.set_latent_reuse(false);
    let mut records = Vec::new();
    let mut frame = None;
    for i in 0..args.warmup + args.repeat {
        let start = std::time::Instant::now();
        let f = render_with(&ctx, &mut renderer, &scene, &options)?;
        let cpu_ms = start.elapsed().as_secs_f64() * 1e3;
        records.push(FrameRecord::new(
            i as u64,
            i < args.warmup,
            &ctx.device_name,
            args.size,
            &settings,
            f.level_counts,
            cpu_ms,
            &f.pass_times,
        ));
        frame = Some(f);
    }
    let frame = frame.context("no frame rendered")?;
    if let Some(l) = renderer.learned() {
        if l.level_counts().1 {
            eprintln!(
                "warning: a Poisson-disk level did not converge within the round limit (docs/gpu-hierarchy.md)"
            );
        }
    }
    frame.write_png(&args.out)?;
    if let Some(exr) = &args.exr {
        // Learned and screen-space methods alike write the effect buffer.
        if settings.learned.is_some() || settings.screen_space.is_some() {
            frame.write_effect_exr(exr)?;
        } else {
            frame.write_exr(exr)?;
        }
    }
    if let Some(exr) = &args.radiance_exr {
        frame.write_exr(exr)?;
    }
    if let Some(path) = &args.timings {
        println!(
            "device: {} (memory budget {}: {})",
            ctx.device_name,
            deeplight::gpu::format_bytes(ctx.memory_budget.bytes),
            ctx.memory_budget.source
        );
        if let Some(p) = frame.level_counts {
            println!(
                "points: samples {} L0 {} L1 {} L2 {} L3 {}",
                p[0], p[1], p[2], p[3], p[4]
            );
        }
        for p in &frame.pass_times {
            println!("{:<16} {:8.3} ms", p.name, p.ms);
        }
        timings::write(path, &records)?;
    }
    Ok(())
}

fn bench_frame(args: BenchFrameArgs) -> anyhow::Result<()> {
    let scene = args.scene.load()?;
    let ctx = Arc::new(Context::headless().context("initialising Vulkan")?);
    let result = deeplight::app::bench::bench_frames(
        &ctx,
        &scene,
        args.size.0,
        args.size.1,
        args.look.settings(EffectArg::Off)?,
        args.look.weights.as_deref(),
        args.warmup,
        args.frames,
    )?;
    print!("{result}");
    if let Some(path) = &args.timings {
        timings::write(path, &result.records)?;
    }
    Ok(())
}

fn is_interrupted(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<deeplight::reference::ReferenceError>(),
            Some(deeplight::reference::ReferenceError::Cancelled)
        )
    })
}

fn reference(args: ReferenceArgs) -> anyhow::Result<()> {
    use deeplight::reference::{render_image, RenderSettings, TraceScene};
    use std::sync::atomic::{AtomicBool, Ordering};
    check_extension(&args.out, "exr", "--out")?;
    if let Some(png) = &args.png {
        check_extension(png, "png", "--png")?;
    }
    if args.spp == 0 {
        bail!("--spp 0: must be at least 1");
    }
    let scene = args.scene.load()?;
    let t = args.frame.time(&scene)?;
    let trace = TraceScene::from_scene(&scene, t).context("building the trace scene")?;
    trace
        .check_effect(args.effect)
        .with_context(|| format!("--effect {}", args.effect))?;
    let cancel: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(false)));
    // First Ctrl-C: stop cleanly (nothing is written). A second one exits at once.
    ctrlc::set_handler(move || {
        if cancel.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    })
    .context("installing the Ctrl-C handler")?;
    let (w, h) = args.size;
    let settings = RenderSettings {
        effect: args.effect,
        spp: args.spp,
        width: w,
        height: h,
        seed: args.seed,
        sampler: args.sampler,
        ao_radius: scene.ao_radius,
    };
    let bar = indicatif::ProgressBar::new(w as u64 * h as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} px, {elapsed_precise} elapsed, ETA {eta}",
        )
        .expect("valid progress template")
        .progress_chars("=> "),
    );
    bar.set_message(format!(
        "reference {} {w}x{h} {} spp",
        args.effect, args.spp
    ));
    eprintln!(
        "deeplight reference: {} at t = {t} s, {w}x{h}, {} spp, {} triangles, {} threads",
        args.effect,
        args.spp,
        trace.triangle_count(),
        rayon::current_num_threads()
    );
    let start = std::time::Instant::now();
    let image = render_image(&trace, &scene.camera, &settings, Some(cancel), Some(&bar));
    bar.finish_and_clear();
    let image = image?;
    image.write_exr(&args.out)?;
    if let Some(png) = &args.png {
        image.write_png(png, args.effect)?;
    }
    println!(
        "wrote {} ({} {w}x{h}, {} spp, {:.2} s): {}",
        args.out.display(),
        args.effect,
        args.spp,
        start.elapsed().as_secs_f64(),
        trace.stats()
    );
    Ok(())
}

fn bench_ground_reach(a: BenchReachArgs) -> anyhow::Result<()> {
    if a.points == 0 || a.spp == 0 {
        bail!("--points and --spp must be at least 1");
    }
    let scene = a.scene.load()?;
    let rows = deeplight::bake::reach::ground_reach(&scene, &a.sizes, a.points, a.spp, 1)?;
    let last = rows
        .last()
        .copied()
        .context("--sizes: give at least one size")?;
    println!("ground side | E_indirect on the object | vs the largest | on the ground next to it | vs the largest");
    for r in &rows {
        println!(
            "{:>11} | {:>24.4} | {:>13.1}% | {:>24.4} | {:>13.1}%",
            r.size,
            r.object,
            100.0 * r.object / last.object.max(1e-12),
            r.ground_near,
            100.0 * r.ground_near / last.ground_near.max(1e-12)
        );
    }
    Ok(())
}

fn bench_trace(args: BenchTraceArgs) -> anyhow::Result<()> {
    use deeplight::reference::bench::{bench_trace, TraceBenchOptions};
    if args.ao_spp == 0 || args.gi_spp == 0 {
        bail!("--ao-spp and --gi-spp must be at least 1");
    }
    if args.points == 0 {
        bail!("--points must be at least 1");
    }
    let scene = args.scene.load()?;
    let t = args.frame.time(&scene)?;
    let opts = TraceBenchOptions {
        points: args.points,
        ao_spp: args.ao_spp,
        gi_spp: args.gi_spp,
        variance_points: args.variance_points,
        variance_reps: args.variance_reps.max(2),
        seed: 1,
    };
    let result = bench_trace(&scene, t, &opts)?;
    print!("{result}");
    Ok(())
}

fn export(args: ExportArgs) -> anyhow::Result<()> {
    check_extension(&args.out, "obj", "--out")?;
    let scene = args.scene.load()?;
    let geometry = scene.geometry_at(args.frame.time(&scene)?);
    write_obj(&geometry, &args.out)?;
    Ok(())
}

fn check_extension(path: &std::path::Path, ext: &str, flag: &str) -> anyhow::Result<()> {
    let ok = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(ext));
    if !ok {
        bail!("{flag} {}: expected a .{ext} file", path.display());
    }
    Ok(())
}

/// A clap usage error (message, tips, usage, possible values) as one line.
fn usage_error_line(rendered: &str) -> String {
    let parts: Vec<&str> = rendered
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    let mut line = String::new();
    for p in parts {
        if !line.is_empty() {
            // "...not provided:" introduces the next line; others are separate items.
            line.push_str(if line.ends_with(':') { " " } else { "; " });
        }
        line.push_str(p);
    }
    let line = line.strip_prefix("error: ").unwrap_or(&line);
    format!("{line} (see --help)")
}
