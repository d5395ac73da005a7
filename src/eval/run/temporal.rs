//! The temporal table: each method against the reference over the frames
//! of an animated clip, the reference's own floor, and the eps-flicker.

use super::timing::time_frames;
use super::*;

/// Animation steps of the reference-free flicker, in keyframes.
pub const EPS_KEYFRAMES: [f64; 3] = [0.5, 0.05, 0.005];

/// Temporal error and flicker over the clip, the reference's own floor (a
/// second reference of the same frames with another seed, scored as a
/// method), the eps-flicker and the static flicker.
pub(super) fn temporal_rows(run: &mut EffectRun<'_>, sc: &EvalScene) -> Result<()> {
    let (a, ctx, effect, progress) = (run.a, run.ctx, run.effect, run.progress);
    let ename = effect.name();
    let size = a.temporal_size.unwrap_or((a.size.0 / 2, a.size.1 / 2));
    let size = (size.0.max(8), size.1.max(8));
    progress.step(format!(
        "{ename} {}: temporal references (2 seeds)",
        sc.name
    ));
    let mut refs = Vec::new();
    let mut refs_b = Vec::new();
    for k in 0..a.frames {
        let (r, r_b) = run.cache.get_pair(
            &sc.scene,
            effect,
            a.frame + k,
            size,
            a.spp_for(&sc.name),
            progress,
        )?;
        refs.push(r);
        refs_b.push(r_b);
    }
    progress.done();
    let mut floor = None;
    for &m in &a.methods {
        progress.step(format!("{ename} {}: temporal clip, {}", sc.name, m.name()));
        let job = Job {
            size,
            ..Job::new(a, &sc.scene, effect, m)
        };
        let frames = time_frames(ctx, job, a.frame, 0, a.frames)?;
        let images: Vec<ImageRgb> = frames.iter().map(|f| f.effect.clone()).collect();
        let masks: Vec<Mask> = frames.iter().map(|f| f.mask.clone()).collect();
        let t = temporal_metrics(&images, &refs, &masks)?;
        // The masks are the G-buffer's, the same for every method.
        let floor = *floor.get_or_insert(temporal_metrics(&refs_b, &refs, &masks)?.temporal_error);
        // Static camera and light: the animation advanced by eps keyframes.
        let o = job.options(a.frame);
        let mut r = new_renderer(ctx, &sc.scene, &o)?;
        r.set_latent_reuse(false);
        let base = render_method(ctx, &mut r, &sc.scene, &o, m)?;
        let mut eps_flicker = Vec::new();
        for eps in EPS_KEYFRAMES {
            let oe = HeadlessOptions {
                time: o.time + (eps / sc.scene.fps as f64) as f32,
                ..o.clone()
            };
            let f = render_method(ctx, &mut r, &sc.scene, &oe, m)?;
            let fl = crate::eval::flicker(
                &[base.effect.clone(), f.effect],
                std::slice::from_ref(&base.mask),
            )?;
            eps_flicker.push([eps, fl]);
        }
        // Static: the same frame twice with one renderer.
        let again = render_method(ctx, &mut r, &sc.scene, &o, m)?;
        let static_flicker = crate::eval::flicker(
            &[base.effect.clone(), again.effect],
            std::slice::from_ref(&base.mask),
        )?;
        run.report.temporal.push(TemporalRow {
            effect: ename.into(),
            method: m.name().into(),
            scene: Some(sc.name.clone()),
            temporal_error: t.temporal_error,
            flicker: t.flicker,
            reference_flicker: Some(t.reference_flicker),
            static_flicker: Some(static_flicker),
            reference_floor: Some(floor),
            eps_flicker,
        });
        progress.done();
    }
    Ok(())
}
