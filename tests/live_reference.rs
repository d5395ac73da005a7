//! The viewer's live reference (src/viewer/live_reference.rs): a coarse image
//! first, then a running mean whose error against a converged reference of
//! the same frame falls as its samples grow; a new view restarts it and an
//! old view's refinement is never shown for the new one.

mod common;

use common::*;
use deeplight::eval::run::read_rgb_exr;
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

    // The worker writes each power-of-two refinement to the output folder
    // before it publishes it, so the 8- and 128-spp means are read from
    // there: how far the worker got between two polls (the machine's load)
    // cannot change what is compared.
    let out = TempDir::new("live-reference");
    let mut live = LiveReference::with_output(scene.clone(), Some(out.0.clone()));
    live.set_view(view.clone());
    let first = wait_for(&live, |_| true);
    assert_eq!(first.view, view);
    assert_eq!(first.rgba.len(), (W * H * 4) as usize);
    wait_for(&live, |f| f.spp >= 128);
    assert!(
        out.path("reference-0000spp.exr").exists(),
        "no coarse image came first"
    );
    let refinement = |spp: u32| -> Vec<f32> {
        let path = out.path(&format!("reference-{spp:04}spp.exr"));
        let image = read_rgb_exr(&path).unwrap_or_else(|e| panic!("{e:#}"));
        assert_eq!((image.width, image.height), (W, H));
        image
            .data
            .chunks(3)
            .flat_map(|p| [p[0], p[1], p[2], 1.0])
            .collect()
    };
    let (e_early, e_late) = (rmse(&refinement(8), &truth), rmse(&refinement(128), &truth));
    eprintln!(
        "GI RMSE: first frame ({} spp) {:.4}, 8 spp {e_early:.4}, 128 spp {e_late:.4}",
        first.spp,
        rmse(&first.rgba, &truth),
    );
    assert!(
        e_late < 0.6 * e_early,
        "error did not fall with samples: 8 spp {e_early}, 128 spp {e_late}"
    );

    // A new view (the animation moved): the old refinement is not shown for
    // it, and the new one starts over from its coarse image.
    // The old view's first refinements are removed first: the new view's must be
    // written again from the coarse image on, which only a restart does (a
    // worker that kept the old sums would go on from 128 spp).
    let restarts = live.restarts();
    let moved = ReferenceView {
        time: 0.3,
        ..view.clone()
    };
    let restarted_at = [0, 4, 8].map(|spp| out.path(&format!("reference-{spp:04}spp.exr")));
    for path in &restarted_at {
        std::fs::remove_file(path).unwrap();
    }
    live.set_view(moved.clone());
    assert_eq!(live.restarts(), restarts + 1);
    assert!(live.latest().is_none_or(|f| f.view == moved));
    let fresh = wait_for(&live, |f| f.spp >= 8);
    assert_eq!(fresh.view, moved);
    for path in &restarted_at {
        assert!(
            path.exists(),
            "{}: not written after the restart",
            path.display()
        );
    }
    // The same view again does not restart.
    live.set_view(moved);
    assert_eq!(live.restarts(), restarts + 1);
}
