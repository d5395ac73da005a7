//! Robustness of the GPU frame (docs/robustness.md): the NaN/Inf check pass,
//! numerical extremes of every effect and method, the error against the
//! reference across r0, modelling only what the scene requires (buffers
//! that do not grow with empty volume, passes that are off do not run,
//! latent codes re-used while nothing changes) and a soak run.
//!
//! The tests share one lock: `live_gpu_bytes` is process-wide, so a memory
//! measurement must not overlap another test's allocations.

mod common;

use common::*;
use deeplight::gpu::{live_gpu_bytes, Context};
use deeplight::headless::{new_renderer, render_with, HeadlessFrame, HeadlessOptions};
use deeplight::net::{Effect, Variant};
use deeplight::render::learned::LearnedSettings;
use deeplight::render::screen_space::SsQuality;
use deeplight::render::{RenderSettings, Renderer};
use deeplight::scene::{Camera, Scene};
use glam::Vec3;
use std::sync::{Arc, Mutex, MutexGuard};

static GPU: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    GPU.lock().unwrap_or_else(|e| e.into_inner())
}

const TREX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/meshes/trex.obj");

/// Knobs of a generated scene (a static mesh on the ground, one point light).
#[derive(Clone)]
struct SceneKnobs {
    mesh: String,
    albedo: f32,
    intensity: f32,
    /// (sigma_a, sigma_s, ior) of the object's medium.
    medium: Option<(f32, f32, f32)>,
    ground: f32,
    camera: [f32; 3],
    target: [f32; 3],
}

impl Default for SceneKnobs {
    fn default() -> Self {
        SceneKnobs {
            mesh: TREX.into(),
            albedo: 0.7,
            intensity: 15.0,
            medium: Some((0.8, 25.0, 1.3)),
            ground: 4.0,
            camera: [2.0, 0.8, 1.3],
            target: [0.0, 0.3, 0.0],
        }
    }
}

/// The scene of `k`, written as `name`.toml to a scratch folder of its own
/// (the scene holds all it loaded).
fn make_scene(name: &str, k: &SceneKnobs) -> Scene {
    let medium = k.medium.map_or(String::new(), |(a, s, ior)| {
        format!(
            "[object.medium]\nsigma_a = [{a}, {a}, {a}]\nsigma_s = [{s}, {s}, {s}]\nior = {ior}\n"
        )
    });
    let text = format!(
        "[object]\nmesh = {mesh:?}\nalbedo = [{a}, {a}, {a}]\n{medium}\n\
         [ground]\nsize = {g}\nalbedo = [0.5, 0.5, 0.5]\n\
         [light]\nkind = \"point\"\nposition = [1.6, 2.4, -0.4]\nintensity = [{i}, {i}, {i}]\n\
         [camera]\nposition = {c:?}\ntarget = {t:?}\nfov_y_deg = 40.0\n",
        mesh = k.mesh,
        a = k.albedo,
        g = k.ground,
        i = k.intensity,
        c = k.camera,
        t = k.target,
    );
    let dir = TempDir::new(name);
    let path = dir.path(&format!("{name}.toml"));
    std::fs::write(&path, &text).unwrap();
    Scene::load(&path).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"))
}

/// A box OBJ of size `s` with its corner at the origin, plus `extra` lines.
fn box_obj(dir: &TempDir, name: &str, s: [f32; 3], extra: &str) -> String {
    let mut text = String::new();
    for i in 0..8 {
        let p = [
            if i & 1 != 0 { s[0] } else { 0.0 },
            if i & 2 != 0 { s[1] } else { 0.0 },
            if i & 4 != 0 { s[2] } else { 0.0 },
        ];
        text.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        text.push_str(&format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]));
    }
    text.push_str(extra);
    let path = dir.path(&format!("{name}.obj"));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

fn learned(effect: Effect, variant: Variant, r0: f32, samples: u32) -> RenderSettings {
    RenderSettings {
        learned: Some(LearnedSettings {
            effect,
            variant,
            r0,
            samples,
            sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
            sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
        }),
        ..Default::default()
    }
}

fn screen_space(effect: Effect) -> RenderSettings {
    RenderSettings {
        screen_space: Some((effect, SsQuality::Fast)),
        ..Default::default()
    }
}

fn options(settings: RenderSettings, size: u32, time: f32) -> HeadlessOptions {
    HeadlessOptions {
        width: size,
        height: size,
        time,
        settings,
        camera: None,
        weights: None,
    }
}

/// A renderer with the NaN/Inf check on.
fn checked_renderer(ctx: &Arc<Context>, scene: &Scene, o: &HeadlessOptions) -> Renderer {
    let mut r = new_renderer(ctx, scene, o).unwrap();
    r.set_finite_check(true).unwrap();
    r
}

/// One checked frame: an error when any resource holds NaN/Inf.
fn checked_frame(
    ctx: &Arc<Context>,
    scene: &Scene,
    o: &HeadlessOptions,
) -> anyhow::Result<HeadlessFrame> {
    let mut r = checked_renderer(ctx, scene, o);
    let f = render_with(ctx, &mut r, scene, o)?;
    // The check really looked at the learned buffers.
    let counts = r.finite_counts().unwrap()?;
    if o.settings.learned.is_some() {
        for name in ["L0 points", "x0", "latent", "effect image", "HDR image"] {
            assert!(
                counts.iter().any(|(n, _)| n.contains(name)),
                "{name} not checked: {counts:?}"
            );
        }
    }
    Ok(f)
}

/// [`with_context`] holding the GPU lock (see the module doc).
fn serial_gpu_test(test: impl FnOnce(&Arc<Context>)) {
    let _g = serial();
    with_context(test);
}

/// The error (with its causes) of what must fail; panics with `unexpected`
/// when it succeeds.
#[track_caller]
fn error_text<T>(result: anyhow::Result<T>, unexpected: &str) -> String {
    match result {
        Ok(_) => panic!("{unexpected}"),
        Err(e) => format!("{e:#}"),
    }
}

fn has_pass(f: &HeadlessFrame, name: &str) -> bool {
    f.pass_times.iter().any(|p| p.name == name)
}

/// The check pass fails a frame with a NaN (here from a NaN light gain) and
/// names the first resource it reaches; a normal frame passes.
#[test]
fn finite_check_names_the_resource_that_holds_nan() {
    serial_gpu_test(|ctx| {
        let scene = scene("static.toml");
        let mut o = options(learned(Effect::Gi, Variant::Ours, 0.03, 4000), 16, 0.0);
        let f = checked_frame(ctx, &scene, &o).expect("a normal frame is finite");
        assert!(f.effect.iter().all(|v| v.is_finite()));

        o.settings.light_gain = f32::NAN;
        let err = error_text(
            checked_frame(ctx, &scene, &o),
            "a NaN light passed the finite check",
        );
        assert!(err.contains("NaN/Inf"), "{err}");
        assert!(err.contains("direct irradiance"), "{err}");
        assert!(err.contains("HDR image"), "{err}");
        // Screen-space frames are checked too.
        let mut ss = options(screen_space(Effect::Ao), 16, 0.0);
        checked_frame(ctx, &scene, &ss).unwrap();
        ss.settings.light_gain = f32::INFINITY;
        let err = format!("{:#}", checked_frame(ctx, &scene, &ss).err().unwrap());
        assert!(err.contains("HDR image"), "{err}");
    });
}

/// Every effect x method at both ends of r0 (a point per sample vs a
/// handful) at 16x16: no NaN/Inf in any buffer.
#[test]
fn every_effect_and_method_is_finite_at_both_ends_of_r0() {
    serial_gpu_test(|ctx| {
        let scene = make_scene("base", &SceneKnobs::default());
        for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
            for variant in [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly] {
                for r0 in [0.002, 0.2] {
                    let o = options(learned(effect, variant, r0, 4000), 16, 0.0);
                    let f = checked_frame(ctx, &scene, &o).unwrap_or_else(|e| {
                        panic!("{} {} r0 {r0}: {e:#}", effect.name(), variant.name())
                    });
                    let l0 = f.level_counts.unwrap()[1];
                    assert!(l0 > 0, "r0 {r0}: no L0 point");
                }
            }
            checked_frame(ctx, &scene, &options(screen_space(effect), 16, 0.0))
                .unwrap_or_else(|e| panic!("{} ss: {e:#}", effect.name()));
        }
    });
}

/// Odd scenes: camera inside the object, albedo 0 and 1, light 0 and 1e6,
/// sigma_a -> 0 and very large, ior 1 and 2, zero-area triangles, extremely
/// thin and extremely large meshes (before normalisation). Every effect,
/// learned (ours) and screen-space: no NaN/Inf anywhere.
#[test]
fn extreme_scenes_stay_finite_for_every_effect() {
    serial_gpu_test(|ctx| {
        let dir = TempDir::new("robust-extremes");
        let unit = box_obj(&dir, "unit", [1.0; 3], "");
        // A repeated vertex and three collinear vertices: two zero-area faces.
        let degenerate = box_obj(
            &dir,
            "degenerate",
            [1.0; 3],
            "v 0.5 0.5 0.5\nv 0.75 0.75 0.75\nf 1 1 2\nf 1 8 9\nf 9 9 9\n",
        );
        let thin = box_obj(&dir, "thin", [1.0, 1e-4, 1.0], "");
        let large = box_obj(&dir, "large", [3e6, 1e6, 2e6], "");
        let base = SceneKnobs::default();
        let cases: Vec<(&str, SceneKnobs)> = vec![
            (
                "camera inside",
                SceneKnobs {
                    mesh: unit.clone(),
                    camera: [0.0, 0.5, 0.0],
                    target: [0.0, 0.5, 1.0],
                    ..base.clone()
                },
            ),
            (
                "albedo 0",
                SceneKnobs {
                    albedo: 0.0,
                    ..base.clone()
                },
            ),
            (
                "albedo 1",
                SceneKnobs {
                    albedo: 1.0,
                    ..base.clone()
                },
            ),
            (
                "light 0",
                SceneKnobs {
                    intensity: 0.0,
                    ..base.clone()
                },
            ),
            (
                "light 1e6",
                SceneKnobs {
                    intensity: 1e6,
                    ..base.clone()
                },
            ),
            (
                "sigma_a 1e-6",
                SceneKnobs {
                    medium: Some((1e-6, 25.0, 1.3)),
                    ..base.clone()
                },
            ),
            (
                "sigma_a 1e6",
                SceneKnobs {
                    medium: Some((1e6, 25.0, 1.3)),
                    ..base.clone()
                },
            ),
            (
                "ior 1.0",
                SceneKnobs {
                    medium: Some((0.8, 25.0, 1.0)),
                    ..base.clone()
                },
            ),
            (
                "ior 2.0",
                SceneKnobs {
                    medium: Some((0.8, 25.0, 2.0)),
                    ..base.clone()
                },
            ),
            (
                "zero-area triangles",
                SceneKnobs {
                    mesh: degenerate,
                    ..base.clone()
                },
            ),
            (
                "thin mesh",
                SceneKnobs {
                    mesh: thin,
                    ..base.clone()
                },
            ),
            (
                "large mesh",
                SceneKnobs {
                    mesh: large,
                    ..base.clone()
                },
            ),
        ];
        for (i, (name, knobs)) in cases.iter().enumerate() {
            let scene = make_scene(&format!("case{i}"), knobs);
            let medium_only = name.starts_with("sigma") || name.starts_with("ior");
            let effects: &[Effect] = if medium_only {
                &[Effect::Sss]
            } else {
                &[Effect::Ao, Effect::Gi, Effect::Sss]
            };
            for &effect in effects {
                for settings in [
                    learned(effect, Variant::Ours, 0.03, 3000),
                    screen_space(effect),
                ] {
                    let o = options(settings, 16, 0.0);
                    checked_frame(ctx, &scene, &o)
                        .unwrap_or_else(|e| panic!("{name}, {}: {e:#}", effect.name()));
                }
            }
        }
    });
}

/// The largest headless size (2048x2048) for one cheap combination (AO,
/// ours, r0 at the top of the slider): finite, every pixel written.
#[test]
fn a_2048_frame_is_finite() {
    serial_gpu_test(|ctx| {
        let scene = scene("static.toml");
        let o = options(learned(Effect::Ao, Variant::Ours, 0.05, 4000), 2048, 0.0);
        let f = checked_frame(ctx, &scene, &o).unwrap();
        assert_eq!(f.effect.len(), 2048 * 2048 * 4);
        // Every pixel that sees a surface got the effect (a = 1).
        let mut seen = 0;
        for px in 0..2048 * 2048 {
            if f.position_id[px * 4 + 3].round() as u32 != 0 {
                assert_eq!(f.effect[px * 4 + 3], 1.0, "pixel {px}");
                seen += 1;
            }
        }
        assert!(seen > 1_000_000, "{seen} pixels see a surface");
    });
}

/// Mean absolute AO error against the path-traced reference (64 spp) of
/// the pixels that see the object or the ground.
fn ao_error(f: &HeadlessFrame, reference: &deeplight::reference::Image) -> f32 {
    let (mut sum, mut n) = (0.0f32, 0);
    for y in 0..f.height {
        for x in 0..f.width {
            if f.id_at(x, y) == 0 {
                continue;
            }
            let i = ((y * f.width + x) * 4) as usize;
            sum += (f.effect[i] - reference.at(x, y).x).abs();
            n += 1;
        }
    }
    assert!(n > 500, "{n} covered pixels");
    sum / n as f32
}

/// AO error against the reference across r0: it changes smoothly — no
/// neighbour pair differs by more than `CLIFF`x the ratio of their L0
/// spacings (sqrt of the L0 counts' ratio: a coarser L0 may cost accuracy
/// in proportion, a jump at equal spacing may not) — with enough samples
/// for the smallest r0 (80,000) and with the default 20,000, where r0 below
/// what the samples support is raised to `min_r0` (without that the error
/// jumped 9x, 0.03 -> 0.27, between r0 0.01 and 0.005, at about the same
/// L0). Since the ground's far field took the far ground's constant error
/// out of the mean, the step from r0 0.04 to 0.05 (L0 1,807 -> 1,170,
/// error 1.6x on the static scene) is the model's resolution limit showing.
#[test]
fn ao_error_against_the_reference_has_no_cliff_across_r0() {
    const CLIFF: f32 = 1.5;
    serial_gpu_test(|ctx| {
        let scene = scene("static.toml");
        let size = 40;
        let reference = deeplight::reference::render_reference(
            &scene,
            0.0,
            deeplight::reference::Effect::Ao,
            64,
            size,
            size,
            1,
            &std::sync::atomic::AtomicBool::new(false),
        )
        .unwrap();
        for samples in [80_000, LearnedSettings::DEFAULT_SAMPLES] {
            let mut errors = Vec::new();
            for r0 in [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05] {
                let o = options(learned(Effect::Ao, Variant::Ours, r0, samples), size, 0.0);
                let mut r = checked_renderer(ctx, &scene, &o);
                let f = render_with(ctx, &mut r, &scene, &o).unwrap();
                let effective = r.learned().unwrap().effective_r0();
                assert!(effective >= r0);
                errors.push((
                    r0,
                    effective,
                    ao_error(&f, &reference),
                    f.level_counts.unwrap()[1],
                ));
            }
            eprintln!(
                "{samples} samples: AO mean abs error vs the reference (r0, effective r0, error, L0 points): {errors:?}"
            );
            for w in errors.windows(2) {
                let (a, b) = (w[0].2, w[1].2);
                let (na, nb) = (w[0].3 as f32, w[1].3 as f32);
                let spacing = (na.max(nb) / na.min(nb).max(1.0)).sqrt();
                assert!(
                    a.max(b) <= CLIFF * spacing * a.min(b),
                    "{samples} samples: error jumps between r0 {} and {}: {errors:?}",
                    w[0].0,
                    w[1].0
                );
            }
        }
    });
}

/// A static scene with a static light re-uses its latent codes: frame 2
/// runs only f2D of the learned passes and its effect buffer equals frame
/// 1's bit for bit; a camera move still runs f2D (and stays on the reused
/// latents); a change of r0 or the light runs f3D again.
#[test]
fn a_static_scene_reuses_its_latents_until_something_changes() {
    serial_gpu_test(|ctx| {
        let scene = scene("static.toml");
        let o = options(learned(Effect::Gi, Variant::Ours, 0.03, 6000), 24, 0.0);
        let mut r = checked_renderer(ctx, &scene, &o);
        let f1 = render_with(ctx, &mut r, &scene, &o).unwrap();
        assert!(!f1.latents_reused);
        // Every learned pass runs on the first frame; the sample-set mean
        // only with several sets (one here).
        let mean = deeplight::render::sample_set_mean::SampleSetMeanPass::NAME;
        for p in deeplight::render::learned::LearnedShading::PASSES {
            assert_eq!(has_pass(&f1, p), p != mean, "{p} on frame 1");
        }
        // Same inputs, a later time (the scene is static).
        let o2 = HeadlessOptions {
            time: 1.5,
            ..o.clone()
        };
        let f2 = render_with(ctx, &mut r, &scene, &o2).unwrap();
        assert!(f2.latents_reused);
        for p in ["point cloud", "point hierarchy", "light at points", "f3D"] {
            assert!(!has_pass(&f2, p), "{p} ran on a reused frame");
        }
        assert!(has_pass(&f2, "f2D"));
        assert_eq!(f1.effect, f2.effect, "reused latents changed the effect");
        let gpu_ms = |f: &HeadlessFrame| f.pass_times.iter().map(|p| p.ms).sum::<f64>();
        eprintln!(
            "GI 24x24, 6000 samples: full frame {:.2} GPU ms, reused-latents frame {:.2} GPU ms",
            gpu_ms(&f1),
            gpu_ms(&f2)
        );
        let rec = deeplight::headless::timings::FrameRecord::new(
            2,
            false,
            "dev",
            (24, 24),
            &o.settings,
            f2.level_counts,
            1.0,
            &f2.pass_times,
        );
        assert!(rec.latents_reused);

        // A camera move: f2D only, on new pixels.
        let mut moved = o.clone();
        moved.camera = Some(Camera {
            position: scene.camera.position + Vec3::new(0.3, 0.2, 0.0),
            ..scene.camera.clone()
        });
        let f3 = render_with(ctx, &mut r, &scene, &moved).unwrap();
        assert!(f3.latents_reused);
        assert_ne!(f1.effect, f3.effect, "the camera move changed nothing");
        // The same view without reuse agrees.
        let mut fresh = checked_renderer(ctx, &scene, &moved);
        fresh.set_latent_reuse(false);
        let full = render_with(ctx, &mut fresh, &scene, &moved).unwrap();
        assert!(!full.latents_reused);
        let worst = full
            .effect
            .iter()
            .zip(&f3.effect)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-4, "reused vs full frame differ by {worst}");
        drop(fresh);

        // r0 changes: everything reruns, then is reused again. (Up, not down:
        // 6000 samples over a 4x4 ground patch raise any r0 below ~0.036 to
        // what they support, so a smaller one would not change the levels.)
        let before = r.learned().unwrap().effective_r0();
        let mut r0 = o.clone();
        r0.settings.learned.as_mut().unwrap().r0 = 0.05;
        r.set_learned(&scene, r0.settings.learned, None).unwrap();
        assert_ne!(
            r.learned().unwrap().effective_r0(),
            before,
            "r0 did not change"
        );
        let f4 = render_with(ctx, &mut r, &scene, &r0).unwrap();
        assert!(!f4.latents_reused && has_pass(&f4, "f3D"));
        assert!(
            render_with(ctx, &mut r, &scene, &r0)
                .unwrap()
                .latents_reused
        );

        // The light changes.
        r.settings.light_gain = 2.0;
        let f5 = render_with(ctx, &mut r, &scene, &r0).unwrap();
        assert!(!f5.latents_reused && has_pass(&f5, "f3D"));
        // Reuse off: f3D every frame.
        r.set_latent_reuse(false);
        let f6 = render_with(ctx, &mut r, &scene, &r0).unwrap();
        assert!(!f6.latents_reused && has_pass(&f6, "f3D"));
    });
}

/// An animated object never re-uses latents across a change of time; the
/// same time twice does.
#[test]
fn an_animated_scene_reruns_f3d_whenever_time_changes() {
    serial_gpu_test(|ctx| {
        let scene = scene("default.toml");
        assert!(scene.is_animated());
        let mut o = options(learned(Effect::Ao, Variant::Ours, 0.03, 4000), 16, 0.0);
        let mut r = checked_renderer(ctx, &scene, &o);
        for frame in 0..4 {
            o.time = scene.time_of_frame(frame) + 0.01;
            let f = render_with(ctx, &mut r, &scene, &o).unwrap();
            assert!(!f.latents_reused && has_pass(&f, "f3D"), "frame {frame}");
        }
        let f = render_with(ctx, &mut r, &scene, &o).unwrap();
        assert!(f.latents_reused, "the same time twice");
    });
}

/// Passes of effects and methods that are off do not run (they are absent
/// from the timing capture); SSS needs a medium (a clear error, learned or
/// screen-space).
#[test]
fn passes_that_are_off_do_not_run() {
    serial_gpu_test(|ctx| {
        let scene = scene("static.toml");
        let learned_passes = deeplight::render::learned::LearnedShading::PASSES;
        let ss_passes = deeplight::render::screen_space::ScreenSpacePass::PASSES;

        let off = checked_frame(ctx, &scene, &options(Default::default(), 16, 0.0)).unwrap();
        for p in learned_passes.iter().chain(&ss_passes) {
            assert!(!has_pass(&off, p), "{p} ran with no effect on");
        }
        assert!(has_pass(
            &off,
            deeplight::render::gbuffer::GBufferPass::NAME
        ));

        let ao = checked_frame(
            ctx,
            &scene,
            &options(learned(Effect::Ao, Variant::Ours, 0.03, 4000), 16, 0.0),
        )
        .unwrap();
        for p in &ss_passes {
            assert!(!has_pass(&ao, p), "{p} ran with learned AO");
        }
        // 2D-only has no f3D encoder, but its lift layer is timed as f3D.
        let ss = checked_frame(ctx, &scene, &options(screen_space(Effect::Gi), 16, 0.0)).unwrap();
        for p in learned_passes.iter().chain(&["SSAO", "SSSS"]) {
            assert!(!has_pass(&ss, p), "{p} ran with SSGI");
        }
        assert!(has_pass(&ss, "SSGI"));

        // static.toml has no medium: SSS is refused, naming the fix.
        assert!(scene.material.medium.is_none());
        for settings in [
            learned(Effect::Sss, Variant::Ours, 0.03, 4000),
            screen_space(Effect::Sss),
        ] {
            let err = error_text(
                new_renderer(ctx, &scene, &options(settings, 16, 0.0)),
                "SSS ran on a scene without a medium",
            );
            assert!(err.contains("[object.medium]"), "{err}");
        }
    });
}

/// The point cloud covers surfaces only: the same object with a 4x larger
/// ground and the camera 4x farther away allocates exactly the same GPU
/// bytes and gets about the same points per level.
#[test]
fn empty_volume_costs_no_memory_or_points() {
    serial_gpu_test(|ctx| {
        let near = make_scene("near", &SceneKnobs::default());
        let far_knobs = SceneKnobs {
            ground: 16.0,
            camera: [8.0, 3.2, 5.2],
            target: [0.0, 0.3, 0.0],
            ..SceneKnobs::default()
        };
        let far = make_scene("far", &far_knobs);
        let mut results = Vec::new();
        for (name, scene) in [("near", &near), ("far", &far)] {
            let before = live_gpu_bytes();
            let o = options(learned(Effect::Gi, Variant::Ours, 0.03, 20_000), 64, 0.0);
            let mut r = new_renderer(ctx, scene, &o).unwrap();
            r.set_latent_reuse(false);
            let bytes = live_gpu_bytes() - before;
            let mut f3d = Vec::new();
            let mut counts = [0; 5];
            for _ in 0..3 {
                let f = render_with(ctx, &mut r, scene, &o).unwrap();
                counts = f.level_counts.unwrap();
                let ms: f64 = f
                    .pass_times
                    .iter()
                    .filter(|p| ["point hierarchy", "f3D"].contains(&p.name))
                    .map(|p| p.ms)
                    .sum();
                f3d.push(ms);
            }
            results.push((name, bytes, counts, f3d));
        }
        eprintln!("(scene, GPU bytes, points per set, hierarchy+f3D ms per frame): {results:?}");
        assert_eq!(
            results[0].1, results[1].1,
            "GPU bytes grew with empty volume"
        );
        for s in 0..5 {
            let (a, b) = (results[0].2[s] as f32, results[1].2[s] as f32);
            assert!(
                (a - b).abs() <= 0.05 * a.max(b) + 2.0,
                "set {s}: {results:?}"
            );
        }
    });
}

fn host_rss_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: u64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    pages * 4096
}

/// `frames` headless frames of the animated scene at 32x32 with r0 changing
/// every `every` frames: host RSS and GPU bytes after warm-up stay put.
fn soak(frames: usize, every: usize) {
    serial_gpu_test(|ctx| {
        let scene = scene("default.toml");
        let r0s = [0.03, 0.01, 0.05, 0.02];
        let mut o = options(learned(Effect::Gi, Variant::Ours, r0s[0], 6000), 32, 0.0);
        let mut r = checked_renderer(ctx, &scene, &o);
        let warmup = 2 * every;
        let (mut rss0, mut gpu0) = (0, 0);
        let (mut rss_max, mut gpu_max) = (0, 0);
        for i in 0..frames {
            if i % every == 0 {
                let l = o.settings.learned.as_mut().unwrap();
                l.r0 = r0s[(i / every) % r0s.len()];
                r.set_learned(&scene, o.settings.learned, None).unwrap();
            }
            o.time = scene.time_of_frame(i);
            let f =
                render_with(ctx, &mut r, &scene, &o).unwrap_or_else(|e| panic!("frame {i}: {e:#}"));
            assert!(!f.latents_reused);
            if i == warmup {
                (rss0, gpu0) = (host_rss_bytes(), live_gpu_bytes());
            }
            if i >= warmup {
                rss_max = rss_max.max(host_rss_bytes());
                gpu_max = gpu_max.max(live_gpu_bytes());
            }
        }
        eprintln!(
            "soak {frames} frames: host RSS {rss0} -> max {rss_max} bytes, GPU {gpu0} -> max {gpu_max} bytes"
        );
        assert_eq!(gpu_max, gpu0, "GPU allocations grew");
        // Allocator and driver caches settle within a few MiB.
        assert!(
            rss_max <= rss0 + 16 * 1024 * 1024,
            "host RSS grew from {rss0} to {rss_max}"
        );
    });
}

/// CI soak: 300 frames, animation running, r0 changing every 20 frames.
#[test]
fn soak_300_frames_does_not_grow() {
    soak(300, 20);
}

/// The documented long run: 10,000 frames, r0 changing every 100.
#[test]
#[ignore = "the long soak (about 30 min on lavapipe): cargo test --test gpu_robustness -- --ignored soak_10000"]
fn soak_10000_frames_does_not_grow() {
    soak(10_000, 100);
}

/// GI is linear in the light: the light scale normalises the network's
/// inputs, so 1e6 W/sr gives the 15 W/sr frame times 1e6 / 15 (a parity
/// check at the extreme that needs no oracle), and no light gives no
/// indirect light.
#[test]
fn gi_scales_with_the_light_and_vanishes_without_it() {
    serial_gpu_test(|ctx| {
        let mut frames = Vec::new();
        for intensity in [15.0, 1e6, 0.0] {
            let knobs = SceneKnobs {
                intensity,
                medium: None,
                ..SceneKnobs::default()
            };
            let scene = make_scene(&format!("i{}", intensity as u32), &knobs);
            let o = options(learned(Effect::Gi, Variant::Ours, 0.03, 6000), 24, 0.0);
            frames.push(checked_frame(ctx, &scene, &o).unwrap().effect);
        }
        // rgb only (a = 1 where a surface is seen).
        let rgb = |f: &[f32]| -> Vec<f32> {
            f.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
        };
        let (base, bright) = (rgb(&frames[0]), rgb(&frames[1]));
        let peak = base.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(peak > 0.0);
        let k = 1e6 / 15.0;
        let worst = base
            .iter()
            .zip(&bright)
            .map(|(a, b)| (b / k - a).abs())
            .fold(0.0f32, f32::max);
        let zero = frames[2]
            .chunks_exact(4)
            .map(|p| p[0].abs().max(p[1].abs()).max(p[2].abs()))
            .fold(0.0f32, f32::max);
        eprintln!("GI: peak {peak}, 1e6 vs 15 W/sr worst {worst}, no light: max {zero}");
        assert!(
            worst <= 1e-4 * peak,
            "1e6 W/sr is not 15 W/sr scaled: {worst} of {peak}"
        );
        assert!(zero <= 1e-6, "GI without light: {zero}");
    });
}

/// A size or point count the device cannot hold: the allocation that would
/// pass the memory budget fails with a message naming it and the budget,
/// before the driver is asked; what was allocated on the way is freed, and
/// the same context goes on rendering what fits. A renderer resized past
/// the budget keeps its size (`resize_or_keep`, the viewer's window resize).
#[test]
fn over_the_memory_budget_is_an_error_and_the_context_stays_usable() {
    let _g = serial();
    std::env::set_var("DEEPLIGHT_VALIDATION", "1");
    let mut ctx = Context::headless().unwrap();
    let budget = 96u64 << 20;
    ctx.memory_budget = deeplight::gpu::MemoryBudget {
        bytes: budget,
        source: "test budget".into(),
    };
    let ctx = Arc::new(ctx);
    let scene = scene("static.toml");
    let before = ctx.allocated_bytes();
    for (settings, size, needle) in [
        (RenderSettings::default(), 2048, "g-buffer"),
        (
            learned(Effect::Gi, Variant::Ours, 0.03, 1_000_000),
            16,
            "'point",
        ),
    ] {
        let o = options(settings, size, 0.0);
        let err = error_text(
            new_renderer(&ctx, &scene, &o),
            &format!("{size}x{size} fits a 96 MiB budget"),
        );
        assert!(err.contains("not enough GPU memory for"), "{err}");
        assert!(err.contains(needle), "{err}");
        assert!(
            err.contains("the budget is 96.0 MiB (test budget)"),
            "{err}"
        );
        assert_eq!(ctx.allocated_bytes(), before, "freed on the error path");
    }
    // What fits still renders, under the budget all the way.
    let o = options(learned(Effect::Gi, Variant::Ours, 0.03, 6000), 32, 0.0);
    let mut r = new_renderer(&ctx, &scene, &o).unwrap();
    let f = render_with(&ctx, &mut r, &scene, &o).unwrap();
    assert!(ctx.allocated_bytes() <= budget);
    assert!(f.hdr.iter().all(|v| v.is_finite()));
    // A window resized past the budget (the viewer's path): the renderer
    // keeps its size and renders on; a size that fits is taken.
    // The sizes fail at different allocations (the g-buffer, the composite,
    // the learned passes' per-pixel targets), after some were replaced.
    let held = ctx.allocated_bytes();
    let mut failed_at = std::collections::BTreeSet::new();
    for size in (640..=2048).rev().step_by(32) {
        let Some(err) = r.resize_or_keep(size, size).unwrap() else {
            // The largest that fits: the renderer took it.
            assert_eq!((r.extent().width, r.extent().height), (size, size));
            break;
        };
        let text = err.to_string();
        assert!(text.contains("not enough GPU memory"), "{text}");
        failed_at.insert(text.split('\'').nth(1).unwrap().to_string());
        assert_eq!((r.extent().width, r.extent().height), (32, 32));
        assert_eq!(ctx.allocated_bytes(), held, "{size}: {text}");
        let again = render_with(&ctx, &mut r, &scene, &o).unwrap();
        assert_eq!(
            again.hdr, f.hdr,
            "{size}: the kept renderer renders the same frame"
        );
    }
    eprintln!("failed at {failed_at:?}");
    assert!(failed_at.len() >= 2, "{failed_at:?}");
    assert!(r.resize_or_keep(48, 40).unwrap().is_none());
    assert_eq!((r.extent().width, r.extent().height), (48, 40));
    drop(r);
    assert_eq!(ctx.allocated_bytes(), before);
    drop(ctx);
    assert_no_validation_errors();
}
