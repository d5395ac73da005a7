//! Headless rendering on the machine's Vulkan device (lavapipe in CI), with
//! validation layers on: golden screenshots, animation, shadows, the direct
//! lighting formula, and agreement of the exported geometry with the raster.

mod common;

use common::*;
use deeplight::headless::{render_frame, HeadlessFrame, HeadlessOptions};
use deeplight::render::{RenderSettings, ViewMode};
use deeplight::scene::Scene;
use glam::Vec3;

fn render(scene: &Scene, size: u32, time: f32, view_mode: ViewMode) -> HeadlessFrame {
    let ctx = context();
    let frame = render_frame(
        &ctx,
        scene,
        &HeadlessOptions {
            width: size,
            height: size,
            time,
            settings: RenderSettings {
                view_mode,
                ..Default::default()
            },
            camera: None,
            weights: None,
        },
    )
    .expect("headless render");
    drop(ctx);
    assert_no_validation_errors();
    frame
}

/// The lit 128x128 frame of `scene_file` at time 0 matches the golden `golden`.
fn assert_lit_frame_matches_golden(scene_file: &str, golden: &str) {
    let frame = render(&scene(scene_file), 128, 0.0, ViewMode::Lit);
    check_golden(golden, 128, 128, &frame.ldr);
}

#[test]
fn default_scene_matches_golden() {
    assert_lit_frame_matches_golden("default.toml", "default_128.png");
}

#[test]
fn static_mesh_matches_golden() {
    assert_lit_frame_matches_golden("static.toml", "static_128.png");
}

#[test]
fn envmap_scene_matches_golden() {
    assert_lit_frame_matches_golden("envmap.toml", "envmap_128.png");
}

/// Every effect with every method (the learned ones with the shipped
/// weights, and the screen-space baseline) against goldens: the shaded
/// image, and the effect buffer is finite and set exactly on surfaces.
#[test]
fn effects_and_methods_match_goldens() {
    use deeplight::net::Variant;
    use deeplight::render::learned::LearnedSettings;
    use deeplight::render::screen_space::SsQuality;
    let ctx = context();
    for (file, effect) in EFFECT_SCENES {
        let scene = scene(file);
        for method in [
            Some(Variant::Ours),
            Some(Variant::TwoDOnly),
            Some(Variant::ThreeDOnly),
            None,
        ] {
            let settings = RenderSettings {
                learned: method.map(|variant| LearnedSettings {
                    effect,
                    variant,
                    r0: LearnedSettings::DEFAULT_R0,
                    samples: 8000,
                    sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
                    sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
                }),
                screen_space: method.is_none().then_some((effect, SsQuality::Fast)),
                ..Default::default()
            };
            let frame = render_frame(
                &ctx,
                &scene,
                &HeadlessOptions {
                    width: 64,
                    height: 64,
                    time: scene.time_of_frame(2),
                    settings,
                    camera: None,
                    weights: None,
                },
            )
            .expect("headless render");
            let name = format!(
                "{}_{}_64.png",
                effect.name(),
                method.map_or("ss", |v| v.name())
            );
            for (px, fx) in frame.effect.chunks_exact(4).enumerate() {
                let seen = frame.position_id[px * 4 + 3].round() as u32 != 0;
                assert!(fx.iter().all(|v| v.is_finite()), "{name}: pixel {px}");
                assert_eq!(fx[3], if seen { 1.0 } else { 0.0 }, "{name}: pixel {px}");
            }
            check_golden(&name, 64, 64, &frame.ldr);
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}

fn object_mask(frame: &HeadlessFrame) -> Vec<bool> {
    (0..frame.height)
        .flat_map(|y| (0..frame.width).map(move |x| (x, y)))
        .map(|(x, y)| frame.id_at(x, y) == 1)
        .collect()
}

#[test]
fn different_frames_give_different_poses() {
    let scene = scene("default.toml");
    let a = object_mask(&render(
        &scene,
        96,
        scene.time_of_frame(0),
        ViewMode::Albedo,
    ));
    let b = object_mask(&render(
        &scene,
        96,
        scene.time_of_frame(5),
        ViewMode::Albedo,
    ));
    let object_px = a.iter().filter(|&&m| m).count();
    let changed = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert!(object_px > 200, "the animal covers only {object_px} pixels");
    assert!(
        changed as f64 > 0.05 * object_px as f64,
        "frames 0 and 5 differ in only {changed} of {object_px} object pixels"
    );
}

/// The shadow is there, on the ground, and the lit ground obeys
/// L = albedo/pi * I cos(theta) / d^2 exactly.
#[test]
fn ground_shadow_and_point_light_radiance() {
    let (scene, position, intensity) = scene_with_point_light("default.toml");
    let shadow = render(&scene, 128, 0.0, ViewMode::Shadow);
    let lit = render(&scene, 128, 0.0, ViewMode::Lit);
    let mut ground = 0;
    let mut shadowed = 0;
    let mut checked = 0;
    for y in 0..128 {
        for x in 0..128 {
            if shadow.id_at(x, y) != 2 {
                continue;
            }
            ground += 1;
            let i = ((y * 128 + x) * 4) as usize;
            let visibility = shadow.hdr[i];
            if visibility < 0.5 {
                shadowed += 1;
            }
            if visibility == 1.0 {
                let p = Vec3::from_slice(&lit.position_id[i..i + 3]);
                let d = position - p;
                let cos = (d.y / d.length()).max(0.0);
                // The g-buffer stores albedo as 8-bit UNORM.
                let albedo = (scene.ground.albedo * 255.0).round() / 255.0;
                let expected = albedo / std::f32::consts::PI * intensity * cos / d.length_squared();
                let got = Vec3::from_slice(&lit.hdr[i..i + 3]);
                assert!(
                    (got - expected).abs().max_element() <= 1e-3 * expected.max_element() + 1e-6,
                    "pixel ({x},{y}): radiance {got} vs analytic {expected}"
                );
                checked += 1;
            }
        }
    }
    assert!(ground > 1000, "only {ground} ground pixels");
    assert!(
        shadowed as f64 > 0.01 * ground as f64,
        "no visible shadow: {shadowed} of {ground} ground pixels are shadowed"
    );
    assert!(
        checked > 500,
        "only {checked} fully lit ground pixels checked"
    );
}

/// Möller-Trumbore; returns the distance along the ray.
fn intersect(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Option<f32> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0).then_some(t)
}

/// `scene export` geometry, ray cast on the CPU through the scene's pinhole
/// camera, covers the same pixels (and the same object/ground split) as the
/// Vulkan raster.
#[test]
fn exported_geometry_lines_up_with_the_raster() {
    let scene = scene("default.toml");
    let size = 96;
    let t = scene.time_of_frame(3);
    let frame = render(&scene, size, t, ViewMode::Albedo);
    let dir = TempDir::new("export");
    let obj = dir.path("scene.obj");
    deeplight::scene::write_obj(&scene.geometry_at(t), &obj).unwrap();
    let models = load_obj(&obj);
    let mut tris: Vec<(u32, [Vec3; 3])> = Vec::new();
    for m in &models {
        let id = match m.name.as_str() {
            "object" => 1,
            "ground" => 2,
            other => panic!("unexpected OBJ group {other}"),
        };
        let p = &m.mesh.positions;
        let v = |i: u32| Vec3::from_slice(&p[3 * i as usize..3 * i as usize + 3]);
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push((id, [v(f[0]), v(f[1]), v(f[2])]));
        }
    }
    let mut mismatched = 0;
    for y in 0..size {
        for x in 0..size {
            let (o, d) = scene.camera.primary_ray(x, y, size, size);
            let mut best = (f32::INFINITY, 0u32);
            for (id, [a, b, c]) in &tris {
                if let Some(t) = intersect(o, d, *a, *b, *c) {
                    if t < best.0 {
                        best = (t, *id);
                    }
                }
            }
            if best.1 != frame.id_at(x, y) {
                mismatched += 1;
            }
        }
    }
    // Only pixels whose centre lies within rounding distance of an edge may differ.
    let fraction = mismatched as f64 / (size * size) as f64;
    assert!(
        fraction < 0.005,
        "{mismatched} of {} pixels disagree between the ray-cast export and the raster",
        size * size
    );
}
