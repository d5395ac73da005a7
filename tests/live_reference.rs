//! The viewer's live reference (src/app/live_reference.rs): a coarse image
//! first, then a running mean whose error against a converged reference of
//! the same frame falls as its samples grow; a new view restarts it and an
//! old view's refinement is never shown for the new one.

mod common;

use common::*;
use deeplight::reference::{render_image, Effect, RenderSettings, SamplerKind, TraceScene};
use deeplight::viewer::live_reference::{LiveReference, ReferenceFrame, ReferenceView};

const W: u32 = 40;
const H: u32 = 30;

/// Polls until `done` holds for the newest refinement (the worker runs on
/// its own; this only waits for it, generously, and fails instead of hanging).
fn wait_for(live: &LiveReference, done: impl Fn(&ReferenceFrame) -> bool) -> ReferenceFrame {
    for _ in 0..60_000 {
        if let Some(f) = live.latest().filter(|f| done(f)) {
            return f;
        }
        assert!(live.error().is_none(), "{:?}", live.error());
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("the live reference made no progress in 10 minutes");
}

fn rmse(a: &[f32], b: &[[f32; 3]]) -> f64 {
    let sum: f64 = b
        .iter()
        .enumerate()
        .map(|(i, p)| {
            (0..3)
                .map(|c| (a[i * 4 + c] as f64 - p[c] as f64).powi(2))
                .sum::<f64>()
        })
        .sum();
    (sum / (b.len() * 3) as f64).sqrt()
}

#[test]
fn the_live_reference_converges_and_restarts_on_a_new_view() {
    let scene = scene("default.toml");
    let view = ReferenceView {
        effect: Effect::Gi,
        time: 0.2,
        camera: scene.camera.clone(),
        width: W,
        height: H,
    };
    let trace = TraceScene::from_scene(&scene, view.time).unwrap();
    let converged = render_image(
        &trace,
        &scene.camera,
        &RenderSettings {
            effect: Effect::Gi,
            spp: 2048,
            width: W,
            height: H,
            seed: 99,
            sampler: SamplerKind::Sobol,
            ao_radius: scene.ao_radius,
        },
        None,
        None,
    )
    .unwrap();
    let truth: Vec<[f32; 3]> = converged.pixels.iter().map(|p| p.to_array()).collect();

    let mut live = LiveReference::new(scene.clone());
    live.set_view(view.clone());
    let coarse = wait_for(&live, |_| true);
    assert_eq!(coarse.view, view);
    assert_eq!(coarse.rgba.len(), (W * H * 4) as usize);
    let early = wait_for(&live, |f| f.spp >= 8);
    let late = wait_for(&live, |f| f.spp >= 128);
    let (e_early, e_late) = (rmse(&early.rgba, &truth), rmse(&late.rgba, &truth));
    eprintln!(
        "GI RMSE: coarse {:.4}, {} spp {e_early:.4}, {} spp {e_late:.4}",
        rmse(&coarse.rgba, &truth),
        early.spp,
        late.spp
    );
    assert!(
        e_late < 0.6 * e_early,
        "error did not fall with samples: {} spp {e_early}, {} spp {e_late}",
        early.spp,
        late.spp
    );

    // A new view (the animation moved): the old refinement is not shown for
    // it, and the new one starts over from its coarse image.
    let restarts = live.restarts();
    let moved = ReferenceView {
        time: 0.3,
        ..view.clone()
    };
    live.set_view(moved.clone());
    assert_eq!(live.restarts(), restarts + 1);
    assert!(live.latest().is_none_or(|f| f.view == moved));
    let fresh = wait_for(&live, |_| true);
    assert_eq!(fresh.view, moved);
    assert!(
        fresh.spp < late.spp,
        "{} spp right after a restart",
        fresh.spp
    );
    // The same view again does not restart.
    live.set_view(moved);
    assert_eq!(live.restarts(), restarts + 1);
}
