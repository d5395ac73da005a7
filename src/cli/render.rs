//! `deeplight render`: one frame headless to PNG and EXR, with its timings.

use super::args::{check_extension, EffectArg, FrameArg, LookArgs, SceneArg};
use crate::gpu::Context;
use crate::headless::timings::{self, FrameRecord};
use crate::headless::{new_renderer, render_with, HeadlessOptions};
use crate::util::parse_size;
use anyhow::{bail, Context as _};
use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    #[command(flatten)]
    pub frame: FrameArg,
    /// Output PNG (tone-mapped).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write an EXR: with --effect the effect buffer of the method
    /// (learned or ss; the units of `deeplight reference --effect`),
    /// otherwise the linear radiance.
    #[arg(long)]
    pub exr: Option<PathBuf>,
    /// Also write the linear radiance as an EXR (with --effect).
    #[arg(long)]
    pub radiance_exr: Option<PathBuf>,
    /// Write the frame-timing record(s) as JSON (or CSV by extension) and
    /// print the GPU time of each pass.
    #[arg(long)]
    pub timings: Option<PathBuf>,
    /// Render the frame this many times after the warm-up (timing records).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Render the frame this many times first (marked as warm-up in the records).
    #[arg(long, default_value_t = 0)]
    pub warmup: usize,
    #[command(flatten)]
    pub look: LookArgs,
}

pub fn render(args: RenderArgs) -> anyhow::Result<()> {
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
            crate::gpu::format_bytes(ctx.memory_budget.bytes),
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
