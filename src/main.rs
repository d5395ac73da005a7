//! The `deeplight` command line: view, render, scene export.

use anyhow::{bail, Context as _};
use clap::{Args, Parser, Subcommand};
use deeplight::app::headless::{render_frame, HeadlessOptions};
use deeplight::app::viewer::{self, ViewerOptions};
use deeplight::gpu::{validation_error_count, validation_requested, Context};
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
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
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
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Counts, label histogram and validity of every file of a dataset.
    Stats(deeplight::app::learn::DatasetStatsArgs),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// GPU time per pass over many frames of the animation (median/min/max).
    Frame(BenchFrameArgs),
    /// CPU path tracer: incoherent AO and GI rays per second, variance per spp.
    Trace(BenchTraceArgs),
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
    /// What to show.
    #[arg(long, value_enum, default_value_t = ViewMode::Lit)]
    view_mode: ViewMode,
    /// Exposure multiplier before tone mapping.
    #[arg(long, default_value_t = 1.0)]
    exposure: f32,
    /// Shadow-map resolution (square, per layer).
    #[arg(long, default_value_t = 1024)]
    shadow_map_size: u32,
}

impl LookArgs {
    fn settings(&self) -> anyhow::Result<RenderSettings> {
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            bail!("--exposure {}: must be a positive number", self.exposure);
        }
        if !(16..=8192).contains(&self.shadow_map_size) {
            bail!(
                "--shadow-map-size {}: must be in 16..=8192",
                self.shadow_map_size
            );
        }
        Ok(RenderSettings {
            view_mode: self.view_mode,
            exposure: self.exposure,
            shadow_map_size: self.shadow_map_size,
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
    /// With --exit-after-frames: save the last presented frame (PNG).
    #[arg(long, requires = "exit_after_frames")]
    screenshot: Option<PathBuf>,
    #[command(flatten)]
    look: LookArgs,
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
    /// Also write linear radiance as an EXR.
    #[arg(long)]
    exr: Option<PathBuf>,
    /// Print the GPU time of each pass.
    #[arg(long)]
    timings: bool,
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
    let cli = Cli::parse();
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
        None => match Cli::parse_from(["deeplight", "view"]).command {
            Some(Command::View(a)) => view(a),
            _ => unreachable!("`deeplight view` parses as the view command"),
        },
        Some(Command::View(a)) => view(a),
        Some(Command::Render(a)) => render(a),
        Some(Command::Scene(SceneCommand::Export(a))) => export(a),
        Some(Command::Bench(BenchCommand::Frame(a))) => bench_frame(a),
        Some(Command::Bench(BenchCommand::Trace(a))) => bench_trace(a),
        Some(Command::Reference(a)) => reference(a),
        Some(Command::Bake(a)) => deeplight::app::learn::run_bake(a),
        Some(Command::Dataset(DatasetCommand::Stats(a))) => {
            deeplight::app::learn::run_dataset_stats(a)
        }
        Some(Command::Train(a)) => deeplight::app::learn::run_train(a),
        Some(Command::Infer(a)) => deeplight::app::learn::run_infer(a),
    }
}

fn view(args: ViewArgs) -> anyhow::Result<()> {
    let scene = args.scene.load()?;
    viewer::run(ViewerOptions {
        scene,
        width: args.size.0,
        height: args.size.1,
        exit_after_frames: args.exit_after_frames,
        screenshot: args.screenshot,
        settings: args.look.settings()?,
    })
}

fn render(args: RenderArgs) -> anyhow::Result<()> {
    check_extension(&args.out, "png", "--out")?;
    if let Some(exr) = &args.exr {
        check_extension(exr, "exr", "--exr")?;
    }
    let scene = args.scene.load()?;
    let options = HeadlessOptions {
        width: args.size.0,
        height: args.size.1,
        time: args.frame.time(&scene)?,
        settings: args.look.settings()?,
        camera: None,
    };
    let ctx = Arc::new(Context::headless().context("initialising Vulkan")?);
    let frame = render_frame(&ctx, &scene, &options)?;
    frame.write_png(&args.out)?;
    if let Some(exr) = &args.exr {
        frame.write_exr(exr)?;
    }
    if args.timings {
        println!("device: {}", ctx.device_name);
        for p in &frame.pass_times {
            println!("{:<16} {:8.3} ms", p.name, p.ms);
        }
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
        args.look.settings()?,
        args.warmup,
        args.frames,
    )?;
    print!("{result}");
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
