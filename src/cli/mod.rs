//! The `deeplight` command line: one file per command, its options beside
//! it (README: Command line). `main.rs` parses and calls [`run`].

pub mod args;
pub mod bake;
pub mod bench;
pub mod bench_train;
pub mod dataset;
pub mod eval;
pub mod export;
pub mod infer;
pub mod reference;
pub mod render;
pub mod scene;
pub mod train;
mod values;
pub mod view;

use self::bench::BenchCommand;
use self::reference::ReferenceArgs;
use self::render::RenderArgs;
use self::scene::SceneCommand;
use self::view::ViewArgs;
use clap::{Parser, Subcommand};

pub use self::reference::is_interrupted;

#[derive(Parser)]
#[command(
    name = "deeplight",
    version,
    about = "Learned light transport (AO, GI, SSS) on 3D point clouds, in real time with Vulkan"
)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Without a subcommand: the viewer's options (`deeplight --effect ao`).
    #[command(flatten)]
    pub view: ViewArgs,
}

#[derive(Subcommand)]
pub enum Command {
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
    Bake(bake::BakeArgs),
    /// Dataset utilities.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Train a network (CPU) on a baked dataset.
    Train(train::TrainArgs),
    /// Run trained networks on a dataset split and report the 3D MSE (CPU).
    Infer(infer::InferArgs),
    /// Write a training checkpoint's weights file (no dataset needed).
    Export(export::ExportArgs),
    /// Every method against the path-traced ground truth: accuracy, GPU
    /// time and memory, points per r0, the speed/accuracy curve, temporal
    /// stability; writes a report (markdown, JSON, plots, image grids).
    Eval(eval::EvalArgs),
}

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Counts, label histogram and validity of every file of a dataset.
    Stats(dataset::DatasetStatsArgs),
    /// Label noise: RMS label difference against a re-bake with more samples.
    Compare(dataset::DatasetCompareArgs),
}

/// Runs the command `cli` names (the viewer when it names none).
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => view::view(cli.view),
        Some(Command::View(a)) => view::view(a),
        Some(Command::Render(a)) => render::render(a),
        Some(Command::Scene(SceneCommand::Export(a))) => scene::export(a),
        Some(Command::Bench(BenchCommand::Frame(a))) => bench::bench_frame(a),
        Some(Command::Bench(BenchCommand::Trace(a))) => bench::bench_trace(a),
        Some(Command::Bench(BenchCommand::GroundReach(a))) => bench::bench_ground_reach(a),
        Some(Command::Bench(BenchCommand::GroundFalloff(a))) => bench::bench_ground_falloff(a),
        Some(Command::Bench(BenchCommand::EnvLights(a))) => bench::bench_env_lights(a),
        Some(Command::Bench(BenchCommand::BnR0(a))) => bench_train::run_bench_bn(a),
        Some(Command::Bench(BenchCommand::Train(a))) => bench_train::run_bench_train(a),
        Some(Command::Reference(a)) => reference::reference(a),
        Some(Command::Bake(a)) => bake::run_bake(a),
        Some(Command::Dataset(DatasetCommand::Stats(a))) => dataset::run_dataset_stats(a),
        Some(Command::Dataset(DatasetCommand::Compare(a))) => dataset::run_dataset_compare(a),
        Some(Command::Train(a)) => train::run_train(a),
        Some(Command::Infer(a)) => infer::run_infer(a),
        Some(Command::Export(a)) => export::run_export(a),
        Some(Command::Eval(a)) => eval::run(a),
    }
}

/// A clap usage error (message, tips, usage, possible values) as one line.
pub fn usage_error_line(rendered: &str) -> String {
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
