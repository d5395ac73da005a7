//! Unit tests of the evaluation run's helpers.

use super::*;
use crate::scene::Light;

#[test]
fn method_time_leaves_out_direct_light_and_raster_passes() {
    let p = |name, ms| PassTime { name, ms };
    let passes = [
        p("shadow maps", 5.0),
        p("point hierarchy", 2.0),
        p(crate::render::point_light::PointLightPass::NAME, 1.0),
        p("f3D", 10.0),
        p("f2D", 3.0),
        p("SSAO", 7.0),
        p("composite", 4.0),
    ];
    assert_eq!(method_gpu_ms(&passes, Method::Ours), 15.0);
    assert_eq!(method_gpu_ms(&passes, Method::Ss), 7.0);
}

#[test]
fn cache_keys_change_with_every_input() {
    let scene = Scene::load(&Scene::default_path()).unwrap();
    let k = |e, t, s, spp| ReferenceCache::key(&scene, e, t, s, spp, 0);
    let base = k(Effect::Ao, 0.0, (32, 32), 16);
    assert_eq!(base, k(Effect::Ao, 0.0, (32, 32), 16));
    for other in [
        k(Effect::Gi, 0.0, (32, 32), 16),
        k(Effect::Ao, 0.5, (32, 32), 16),
        k(Effect::Ao, 0.0, (32, 16), 16),
        k(Effect::Ao, 0.0, (32, 32), 17),
        ReferenceCache::key(&scene, Effect::Ao, 0.0, (32, 32), 16, 1),
    ] {
        assert_ne!(base, other);
    }
    let mut moved = scene.clone();
    moved.camera.position.x += 0.01;
    assert_ne!(
        base,
        ReferenceCache::key(&moved, Effect::Ao, 0.0, (32, 32), 16, 0)
    );
}

/// An env-lit scene reached through another path to the same map keeps
/// its key; another scale or rotation of the map does not.
#[test]
fn cache_keys_follow_the_env_map_not_its_path() {
    let fox = Scene::default_path().with_file_name("fox.toml");
    let scene = Scene::load(&fox).unwrap();
    let key = |s: &Scene| ReferenceCache::key(s, Effect::Gi, 0.0, (16, 16), 4, 0);
    let Light::EnvMap { path, .. } = &scene.light else {
        panic!("fox.toml is env-lit");
    };
    let mut elsewhere = scene.clone();
    if let Light::EnvMap { path: p, .. } = &mut elsewhere.light {
        *p = std::path::Path::new("/some/other/dir/../..").join(path.file_name().unwrap());
    }
    assert_eq!(key(&scene), key(&elsewhere));
    for edit in [
        |s: &mut f32, _: &mut f32| *s *= 1.5,
        |_: &mut f32, r: &mut f32| *r += 10.0,
    ] {
        let mut other = scene.clone();
        if let Light::EnvMap {
            scale,
            rotation_deg,
            ..
        } = &mut other.light
        {
            edit(scale, rotation_deg);
        }
        assert_ne!(key(&scene), key(&other));
    }
}

#[test]
fn grids_shrink_by_box_filtering() {
    let img = ImageRgb::new(4, 2, (0..24).map(|v| v as f32).collect()).unwrap();
    let s = shrink(&img, 2);
    assert_eq!((s.width, s.height), (2, 1));
    // Block of pixels 0, 1, 4, 5 (channel 0: 0, 3, 12, 15).
    assert_eq!(s.pixel(0, 0)[0], 7.5);
    assert_eq!(shrink(&img, 1), img);
    let m = Mask::new(
        4,
        2,
        vec![true, true, false, false, true, false, false, false],
    )
    .unwrap();
    let sm = shrink_mask(&m, 2).unwrap();
    assert_eq!(sm.bits, vec![true, false]);
}

#[test]
fn markdown_links_point_into_the_report_folder() {
    assert_eq!(
        link_prefix(Path::new("docs/results.md"), Path::new("docs/results")),
        "results/"
    );
    assert_eq!(link_prefix(Path::new("r/report2.md"), Path::new("r")), "");
}

/// Issue 14's evaluation: at least 4 scenes per effect, 4x4 grounds, an
/// environment map among the lights, a medium for SSS, and no animal of
/// the clips the training bakes use (alpaca, cow, stag).
#[test]
fn default_eval_scenes_cover_what_the_evaluation_needs() {
    for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
        let scenes: Vec<Scene> = default_scenes(effect)
            .iter()
            .map(|p| Scene::load(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
            .collect();
        assert!(scenes.len() >= 4, "{effect:?}: {} scenes", scenes.len());
        assert!(
            scenes
                .iter()
                .any(|s| matches!(s.light, crate::scene::Light::EnvMap { .. })),
            "{effect:?}: no environment-map scene"
        );
        for s in &scenes {
            assert_eq!(s.ground.size, 4.0, "{effect:?} {}", s.object_name);
            for trained in ["alpaca", "cow", "stag"] {
                assert!(
                    !s.object_name.starts_with(trained),
                    "{effect:?}: {} is a training animal",
                    s.object_name
                );
            }
            if effect == Effect::Sss {
                assert!(s.material.medium.is_some(), "{}", s.object_name);
            }
        }
    }
}
