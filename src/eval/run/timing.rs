//! GPU time and memory per method, and the speed/accuracy sweeps over r0
//! and the screen-space presets.

use super::*;

/// GPU times of `warmup + n` frames of the animation from `frame` with
/// one renderer, warm-up dropped.
pub(super) fn time_frames(
    ctx: &Arc<Context>,
    job: Job,
    first: usize,
    warmup: usize,
    n: usize,
) -> Result<Vec<MethodFrame>> {
    let scene = job.scene;
    let o = job.options(first);
    let mut r = new_renderer(ctx, scene, &o)?;
    // Time every pass, also where a static scene would re-use its latents.
    r.set_latent_reuse(false);
    let mut out = Vec::new();
    for i in 0..warmup + n {
        let oi = HeadlessOptions {
            time: scene.time_of_frame(first + i),
            ..o.clone()
        };
        let f = render_method(ctx, &mut r, scene, &oi, job.method)?;
        if i >= warmup {
            out.push(f);
        }
    }
    Ok(out)
}

pub(super) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

/// GPU bytes a renderer with `method` holds beyond one with the effect off.
pub(super) fn method_memory(ctx: &Arc<Context>, job: Job) -> Result<f64> {
    let before = live_gpu_bytes();
    let off = HeadlessOptions {
        settings: RenderSettings::default(),
        ..job.options(0)
    };
    let base = {
        let _r = new_renderer(ctx, job.scene, &off)?;
        live_gpu_bytes() - before
    };
    let with = {
        let _r = new_renderer(ctx, job.scene, &job.options(0))?;
        live_gpu_bytes() - before
    };
    Ok(with.saturating_sub(base) as f64 / 1e6)
}

/// Table 1 (every method), Table 2 and the speed/accuracy curve (r0 sweep
/// of the learned methods, screen-space presets, a resolution sweep of
/// ours) on one scene.
pub(super) fn timings_and_sweeps(
    run: &mut EffectRun<'_>,
    sc: &EvalScene,
    reference: &ImageRgb,
    mask: &Mask,
) -> Result<()> {
    let (a, ctx, effect, progress) = (run.a, run.ctx, run.effect, run.progress);
    let ename = effect.name();
    for &m in &a.methods {
        progress.step(format!("{ename} {}: timing {}", sc.name, m.name()));
        let job = Job::new(a, &sc.scene, effect, m);
        let frames = time_frames(ctx, job, a.frame, a.warmup, a.timing_frames)?;
        let ms: Vec<f64> = frames.iter().map(|f| f.method_ms).collect();
        let frame_ms: Vec<f64> = frames.iter().map(|f| f.frame_ms).collect();
        let memory = method_memory(ctx, job)?;
        let mut row = TimingRow::from_samples(ename, m.name(), &ms, Some(memory))?;
        row.frame_ms_median = Some(median(&frame_ms));
        run.report.timings.push(row);
        progress.done();
    }
    // r0 sweep: Table 2 (ours) and the curve (every learned method).
    let learned: Vec<Method> = a
        .methods
        .iter()
        .copied()
        .filter(|m| m.variant().is_some())
        .collect();
    for &m in &learned {
        for &r0 in &a.r0_sweep {
            progress.step(format!("{ename} {}: {} at r0 {r0}", sc.name, m.name()));
            let job = Job {
                r0,
                ..Job::new(a, &sc.scene, effect, m)
            };
            let (f, timed) = sweep_point(a, ctx, job)?;
            f.effect
                .check_finite(&format!("{ename} {} at r0 {r0}", m.name()))?;
            let error = mse(reference, &f.effect, mask)?;
            let ms = median(&timed.iter().map(|f| f.method_ms).collect::<Vec<_>>());
            let r0_used = f.effective_r0.unwrap_or(r0);
            run.report.curve.push(CurvePoint {
                effect: ename.into(),
                method: m.name().into(),
                r0: Some(decimal(r0_used)),
                gpu_ms: ms,
                error,
            });
            if m == Method::Ours {
                let l0 = f.level_counts.map_or(0, |c| c[1]) as u64;
                run.report.levels.push(LevelRow {
                    effect: ename.into(),
                    r0: decimal(r0_used),
                    l0_points: l0,
                    f3d_ms: median(&timed.iter().map(|f| f.pass_ms("f3D")).collect::<Vec<_>>()),
                    f2d_ms: median(&timed.iter().map(|f| f.pass_ms("f2D")).collect::<Vec<_>>()),
                });
            }
            progress.done();
        }
    }
    // Screen space: its presets as points.
    if a.methods.contains(&Method::Ss) {
        progress.step(format!("{ename} {}: screen-space presets", sc.name));
        for q in [SsQuality::Paper, SsQuality::Fast] {
            let job = Job::new(a, &sc.scene, effect, Method::Ss);
            let mut o = job.options(a.frame);
            o.settings.screen_space = Some((effect, q));
            let mut r = new_renderer(ctx, &sc.scene, &o)?;
            let mut ms = Vec::new();
            let mut last = None;
            for _ in 0..a.warmup.min(1) + a.timing_frames.min(3) {
                let f = render_method(ctx, &mut r, &sc.scene, &o, Method::Ss)?;
                ms.push(f.method_ms);
                last = Some(f);
            }
            let f = last.context("no frame")?;
            run.report.curve.push(CurvePoint {
                effect: ename.into(),
                method: format!("ss ({})", ss_quality_name(q)),
                r0: None,
                gpu_ms: median(&ms[a.warmup.min(1).min(ms.len() - 1)..]),
                error: mse(reference, &f.effect, mask)?,
            });
        }
    }
    progress.done();
    // Resolution sweep of ours at the evaluation r0 (references per size).
    if a.methods.contains(&Method::Ours) {
        progress.step(format!("{ename} {}: resolution sweep", sc.name));
        for div in [4u32, 2, 1] {
            let size = (a.size.0 / div, a.size.1 / div);
            if size.0 < 8 || size.1 < 8 {
                continue;
            }
            let reference = run.cache.get(
                &sc.scene,
                effect,
                a.frame,
                size,
                RefSamples {
                    spp: a.spp_for(&sc.name),
                    seed: 0,
                },
                progress,
            )?;
            let job = Job {
                size,
                ..Job::new(a, &sc.scene, effect, Method::Ours)
            };
            let (f, timed) = sweep_point(a, ctx, job)?;
            run.report.curve.push(CurvePoint {
                effect: ename.into(),
                method: "ours (size sweep)".into(),
                r0: Some(decimal(a.r0)),
                gpu_ms: median(&timed.iter().map(|f| f.method_ms).collect::<Vec<_>>()),
                error: mse(&reference, &f.effect, &f.mask)?,
            });
        }
    }
    progress.done();
    Ok(())
}

/// One point of a sweep with one renderer: the frame `--frame` (for the
/// error; it is also the warm-up) and up to 3 timed frames after it.
pub(super) fn sweep_point(
    a: &EvalOptions,
    ctx: &Arc<Context>,
    job: Job,
) -> Result<(MethodFrame, Vec<MethodFrame>)> {
    let mut frames = time_frames(ctx, job, a.frame, 0, 1 + a.timing_frames.min(3))?;
    let first = frames.remove(0);
    Ok((first, frames))
}
