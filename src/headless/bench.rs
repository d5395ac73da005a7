//! Frame-timing capture: renders many frames of the animated scene with one
//! renderer and reports the GPU time of each pass (median, min, max after a
//! warm-up) and the wall-clock time per frame.

use super::timings::FrameRecord;
use super::{new_renderer, render_with, HeadlessOptions};
use crate::gpu::Context;
use crate::render::RenderSettings;
use crate::scene::Scene;
use anyhow::Context as _;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, Clone)]
pub struct PassStats {
    pub name: String,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
}

#[derive(Debug, Clone)]
pub struct FrameBench {
    pub device: String,
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    pub passes: Vec<PassStats>,
    /// GPU time of all passes of a frame.
    pub gpu_total: PassStats,
    /// Wall-clock time of a whole frame (record, submit, wait, read back).
    pub wall: PassStats,
    /// Every frame, warm-up included (marked).
    pub records: Vec<FrameRecord>,
}

fn stats(name: &str, mut v: Vec<f64>) -> PassStats {
    v.sort_by(f64::total_cmp);
    PassStats {
        name: name.to_string(),
        median_ms: v.get(v.len() / 2).copied().unwrap_or(0.0),
        min_ms: v.first().copied().unwrap_or(0.0),
        max_ms: v.last().copied().unwrap_or(0.0),
    }
}

/// Renders `warmup + frames` frames, advancing one keyframe per frame.
#[allow(clippy::too_many_arguments)]
pub fn bench_frames(
    ctx: &Arc<Context>,
    scene: &Scene,
    width: u32,
    height: u32,
    settings: RenderSettings,
    weights: Option<&std::path::Path>,
    warmup: usize,
    frames: usize,
) -> anyhow::Result<FrameBench> {
    if frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    let base = HeadlessOptions {
        width,
        height,
        time: 0.0,
        settings,
        camera: None,
        weights: weights.map(|w| w.to_path_buf()),
    };
    let mut renderer = new_renderer(ctx, scene, &base).context("creating the renderer")?;
    // A benchmark measures every pass of every frame.
    renderer.set_latent_reuse(false);
    let mut records = Vec::new();
    let mut per_pass: Vec<(String, Vec<f64>)> = Vec::new();
    let mut totals = Vec::new();
    let mut walls = Vec::new();
    let progress = indicatif::ProgressBar::new((warmup + frames) as u64).with_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    for i in 0..warmup + frames {
        let options = HeadlessOptions {
            time: scene.time_of_frame(i),
            ..base.clone()
        };
        let start = Instant::now();
        let frame = render_with(ctx, &mut renderer, scene, &options)?;
        let wall = start.elapsed().as_secs_f64() * 1e3;
        progress.inc(1);
        records.push(FrameRecord::new(
            i as u64,
            i < warmup,
            &ctx.device_name,
            (width, height),
            &settings,
            frame.level_counts,
            wall,
            &frame.pass_times,
        ));
        if i < warmup {
            continue;
        }
        walls.push(wall);
        totals.push(frame.pass_times.iter().map(|p| p.ms).sum());
        for p in frame.pass_times {
            match per_pass.iter_mut().find(|(n, _)| n == p.name) {
                Some((_, v)) => v.push(p.ms),
                None => per_pass.push((p.name.to_string(), vec![p.ms])),
            }
        }
    }
    progress.finish_and_clear();
    Ok(FrameBench {
        device: ctx.device_name.clone(),
        width,
        height,
        frames,
        passes: per_pass.into_iter().map(|(n, v)| stats(&n, v)).collect(),
        gpu_total: stats("gpu total", totals),
        wall: stats("wall (frame)", walls),
        records,
    })
}

impl std::fmt::Display for FrameBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} at {}x{}, {} frames (cores: {})",
            self.device,
            self.width,
            self.height,
            self.frames,
            std::thread::available_parallelism().map_or(0, |n| n.get())
        )?;
        writeln!(
            f,
            "{:<16} {:>10} {:>10} {:>10}",
            "pass", "median ms", "min ms", "max ms"
        )?;
        for p in self.passes.iter().chain([&self.gpu_total, &self.wall]) {
            writeln!(
                f,
                "{:<16} {:>10.3} {:>10.3} {:>10.3}",
                p.name, p.median_ms, p.min_ms, p.max_ms
            )?;
        }
        Ok(())
    }
}
