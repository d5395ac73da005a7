//! `deeplight reference`: the CPU path tracer's ground truth of one frame.

use super::args::{check_extension, FrameArg, SceneArg};
use crate::util::parse_size;
use anyhow::{bail, Context as _};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReferenceArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    #[command(flatten)]
    pub frame: FrameArg,
    /// What to compute: ao (all three channels), gi (E_indirect, W/m^2),
    /// sss (SSS radiance), radiance (the full image, W/(m^2 sr)).
    #[arg(long, value_enum)]
    pub effect: crate::reference::Effect,
    /// Samples per pixel (AO rays, GI/SSS/radiance paths).
    #[arg(long)]
    pub spp: u32,
    /// Image size.
    #[arg(long, default_value = "256x256", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Output: linear RGB EXR (0 where nothing is visible).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a tone-mapped sRGB PNG (AO as is, others 1 - exp(-x)).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Random seed (the same seed gives bit-identical images).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sampling of the first two dimensions.
    #[arg(long, value_enum, default_value_t = crate::reference::SamplerKind::Sobol)]
    pub sampler: crate::reference::SamplerKind,
}

pub fn is_interrupted(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<crate::reference::ReferenceError>(),
            Some(crate::reference::ReferenceError::Cancelled)
        )
    })
}

pub fn reference(args: ReferenceArgs) -> anyhow::Result<()> {
    use crate::reference::{render_image, RenderSettings, TraceScene};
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
