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
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// GPU time per pass over many frames of the animation (median/min/max).
    Frame(BenchFrameArgs),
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
