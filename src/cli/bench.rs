//! `deeplight bench frame|trace|train|ground-reach|ground-falloff|env-lights`: the measurements.

use super::args::{EffectArg, FrameArg, LookArgs, SceneArg};
use crate::gpu::Context;
use crate::headless::timings;
use crate::util::parse_size;
use anyhow::{bail, Context as _};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// GPU time per pass over many frames of the animation (median/min/max).
    Frame(BenchFrameArgs),
    /// CPU path tracer: incoherent AO and GI rays per second, variance per spp.
    Trace(BenchTraceArgs),
    /// Training steps per second on a baked dataset, and where a step's time goes.
    Train(super::bench_train::BenchTrainArgs),
    /// A checkpoint's validation loss per r0 with its running batch-norm
    /// statistics, with statistics re-estimated at that r0, and with each
    /// object's own.
    BnR0(super::bench_train::BenchBnArgs),
    /// GI on the object and next to it against the ground's size (path tracer).
    GroundReach(BenchReachArgs),
    /// GI on the scene's ground against the distance from the object (path
    /// tracer): how far the learned GI's ground reaches before its far field.
    GroundFalloff(BenchFalloffArgs),
    /// Direct light on the object from N median-cut lights of the scene's
    /// environment map against the path tracer's (what the light count trades).
    EnvLights(BenchEnvLightsArgs),
}

#[derive(Args)]
pub struct BenchEnvLightsArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    #[command(flatten)]
    pub frame: FrameArg,
    /// Light counts to compare (comma-separated).
    #[arg(long, default_value = "4,8,16,32,64", value_delimiter = ',')]
    pub counts: Vec<usize>,
    /// Points on the object.
    #[arg(long, default_value_t = 2000)]
    pub points: usize,
    /// Light samples per point of the path tracer's E_direct.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
}

#[derive(Args)]
pub struct BenchFalloffArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    /// Edges of the distance bands from the object's box (ascending).
    #[arg(
        long,
        default_value = "0,0.1,0.2,0.3,0.5,0.75,1,1.5",
        value_delimiter = ','
    )]
    pub edges: Vec<f32>,
    /// Ground points, uniform over the scene's ground beside the object.
    #[arg(long, default_value_t = 4000)]
    pub points: usize,
    /// GI paths per point.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
}

#[derive(Args)]
pub struct BenchReachArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    /// Ground square sides to compare (comma-separated).
    #[arg(long, default_value = "1,1.5,2,3,4,6,8,16", value_delimiter = ',')]
    pub sizes: Vec<f32>,
    /// Points on the object (and half as many on the ground next to it).
    #[arg(long, default_value_t = 2000)]
    pub points: usize,
    /// GI paths per point.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
}

#[derive(Args)]
pub struct BenchTraceArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    #[command(flatten)]
    pub frame: FrameArg,
    /// Query points per scene.
    #[arg(long, default_value_t = 8192)]
    pub points: usize,
    /// AO rays per point.
    #[arg(long, default_value_t = 256)]
    pub ao_spp: u32,
    /// GI paths per point.
    #[arg(long, default_value_t = 64)]
    pub gi_spp: u32,
    /// Points of the variance table (0: skip it).
    #[arg(long, default_value_t = 32)]
    pub variance_points: usize,
    /// Seeds per point of the variance table.
    #[arg(long, default_value_t = 64)]
    pub variance_reps: u32,
}

#[derive(Args)]
pub struct BenchFrameArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    #[arg(long, default_value = "1024x1024", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Frames measured (after the warm-up).
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
    /// Frames rendered first and not measured.
    #[arg(long, default_value_t = 5)]
    pub warmup: usize,
    /// Also write every frame's record (CSV or JSON by extension).
    #[arg(long)]
    pub timings: Option<PathBuf>,
    #[command(flatten)]
    pub look: LookArgs,
}

pub fn bench_frame(args: BenchFrameArgs) -> anyhow::Result<()> {
    let scene = args.scene.load()?;
    let ctx = Arc::new(Context::headless().context("initialising Vulkan")?);
    let result = crate::headless::bench::bench_frames(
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

/// The scene of a ground measurement, after checking its sample counts.
fn traced_scene(scene: &SceneArg, points: usize, spp: u32) -> anyhow::Result<crate::scene::Scene> {
    if points == 0 || spp == 0 {
        bail!("--points and --spp must be at least 1");
    }
    scene.load()
}

pub fn bench_ground_reach(a: BenchReachArgs) -> anyhow::Result<()> {
    let scene = traced_scene(&a.scene, a.points, a.spp)?;
    let rows = crate::bake::reach::ground_reach(&scene, &a.sizes, a.points, a.spp, 1)?;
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

pub fn bench_ground_falloff(a: BenchFalloffArgs) -> anyhow::Result<()> {
    let scene = traced_scene(&a.scene, a.points, a.spp)?;
    let rows = crate::bake::reach::ground_falloff(&scene, &a.edges, a.points, a.spp, 1)?;
    let first = rows.first().map_or(0.0, |r| r.mean).max(1e-12);
    println!("distance from the object's box | points | E_indirect on the ground | vs the first band | one bounce of the traced radiosity | the renderer's far field | share of the ground's GI beyond");
    for r in &rows {
        println!(
            "{:>12} - {:<15} | {:>6} | {:>24.5} | {:>16.1}% | {:>34.5} | {:>24.5} | {:>13.1}%",
            r.from,
            r.to,
            r.points,
            r.mean,
            100.0 * r.mean / first,
            r.traced_radiosity_mean,
            r.bounce_mean,
            100.0 * r.share_beyond
        );
    }
    Ok(())
}

pub fn bench_env_lights(a: BenchEnvLightsArgs) -> anyhow::Result<()> {
    let scene = traced_scene(&a.scene, a.points, a.spp)?;
    if a.counts.is_empty() || a.counts.contains(&0) {
        bail!("--counts: give light counts of at least 1");
    }
    let t = a.frame.time(&scene)?;
    let report = crate::render::lights::env_light_accuracy(&scene, t, a.points, a.spp, &a.counts)?
        .context("the scene's light is not an environment map (bench env-lights needs one)")?;
    let pct = |v: f32| 100.0 * (v / report.exact.max(1e-12) - 1.0);
    let pct_un = |v: f32| 100.0 * (v / report.exact_unshadowed.max(1e-12) - 1.0);
    println!(
        "mean E_direct on the object (luminance, W/m^2), {} points",
        a.points
    );
    println!(
        "lights | unshadowed | vs the map's | shadowed (exact visibility) | vs the path tracer"
    );
    for r in &report.rows {
        let lights = if r.lights == r.count {
            r.count.to_string()
        } else {
            format!("{} ({})", r.count, r.lights)
        };
        println!(
            "{lights:>6} | {:>10.4} | {:>+11.1}% | {:>27.4} | {:>+17.1}%",
            r.unshadowed,
            pct_un(r.unshadowed),
            r.shadowed,
            pct(r.shadowed)
        );
    }
    println!(
        "   map | {:>10.4} |              | {:>27.4} | path tracer, {} spp",
        report.exact_unshadowed, report.exact, a.spp
    );
    Ok(())
}

pub fn bench_trace(args: BenchTraceArgs) -> anyhow::Result<()> {
    use crate::reference::bench::{bench_trace, TraceBenchOptions};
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
