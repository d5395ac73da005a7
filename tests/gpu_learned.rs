//! The learned-shading frame end to end on the GPU (lavapipe, validation
//! on), against the CPU oracles: direct light at the points vs the path
//! tracer, the network inputs vs src/net/features.rs, and the effect buffer
//! vs the CPU network run on the frame's own point cloud and pixels.

mod common;

use deeplight::util::f16_to_f32;

use common::gpu::{read_buffer, readback};
use common::*;
use deeplight::core::far_field::BouncePoint;
use deeplight::core::{stat_query_ids, FarField};
use deeplight::gpu::{one_shot, Context};
use deeplight::headless::{new_renderer, render_with, HeadlessOptions};
use deeplight::net::{weights, Effect, NetConfig, NetGeometry, Network, Params, Variant};
use deeplight::points::occlusion::OcclusionField;
use deeplight::points::{Level, PointHierarchy};
use deeplight::reference::{SurfacePoint, TraceParams, TraceScene};
use deeplight::render::learned::LearnedSettings;
use deeplight::render::point_layouts::CloudPoint;
use deeplight::render::point_levels::ids_of;
use deeplight::render::{RenderSettings, Renderer};
use deeplight::scene::Scene;
use glam::Vec3;
use std::path::PathBuf;
use std::sync::Arc;

/// A randomly initialised network of `effect` and `variant`, exported like
/// shipped weights (the parity does not need a trained model).
fn random_weights(effect: Effect, variant: Variant, dir: &TempDir) -> PathBuf {
    random_weights_normalised(effect, variant, false, dir)
}

/// [`random_weights`]; `instance`: with instance norm (NetConfig::instance_norm).
fn random_weights_normalised(
    effect: Effect,
    variant: Variant,
    instance: bool,
    dir: &TempDir,
) -> PathBuf {
    let mut config = NetConfig::new(effect, variant);
    config.instance_norm = instance;
    random_weights_of(config, dir)
}

/// [`random_weights`] of any configuration.
fn random_weights_of(config: NetConfig, dir: &TempDir) -> PathBuf {
    let mut p = Params::new(candle_core::DType::F32, 11);
    let path = dir.path(&format!(
        "{}-{}{}{}.safetensors",
        config.effect.name(),
        config.variant.name(),
        if config.instance_norm {
            "-instance"
        } else {
            ""
        },
        match (config.occlusion_radius, config.occlusion_horizon) {
            (Some(_), true) => "-horizon",
            (Some(_), false) => "-occlusion",
            (None, _) => "",
        }
    ));
    let net = Network::new(config, &mut p).unwrap();
    weights::export(&net, &p, &path, &Default::default()).unwrap();
    path
}

struct Frame {
    renderer: Renderer,
    options: HeadlessOptions,
    effect: Vec<f32>,
    position_id: Vec<f32>,
}

fn render(
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: Effect,
    variant: Variant,
    r0: f32,
    weights: Option<PathBuf>,
    size: u32,
) -> Frame {
    let options = HeadlessOptions {
        width: size,
        height: size,
        time: scene.time_of_frame(3),
        settings: RenderSettings {
            learned: Some(LearnedSettings {
                effect,
                variant,
                r0,
                samples: 6000,
                sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
                sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
            }),
            ..Default::default()
        },
        camera: None,
        weights,
    };
    let mut renderer = new_renderer(ctx, scene, &options).unwrap();
    let f = render_with(ctx, &mut renderer, scene, &options).unwrap();
    Frame {
        renderer,
        options,
        effect: f.effect,
        position_id: f.position_id,
    }
}

/// L0 of the frame: positions, normals, parts.
fn l0_points(ctx: &Arc<Context>, r: &Renderer) -> Vec<CloudPoint> {
    let learned = r.learned().unwrap();
    let (counts, unfinished) = learned.level_counts();
    assert!(!unfinished);
    let bytes = read_buffer(ctx, &learned.hierarchy().levels().sets[1].points);
    let pts: &[CloudPoint] = bytemuck::cast_slice(&bytes);
    pts[..counts[1] as usize].to_vec()
}

/// The frame's surface samples (set 0), moved to this frame's pose.
fn surface_samples(ctx: &Arc<Context>, r: &Renderer) -> Vec<CloudPoint> {
    let learned = r.learned().unwrap();
    let (counts, _) = learned.level_counts();
    let bytes = read_buffer(ctx, &learned.hierarchy().levels().sets[0].points);
    let pts: &[CloudPoint] = bytemuck::cast_slice(&bytes);
    pts[..counts[0] as usize].to_vec()
}

/// The levels L0..L3 the GPU selected, as indices into L0 (the CPU
/// oracle's input: `NetGeometry::from_hierarchy`).
fn gpu_selection(ctx: &Arc<Context>, r: &Renderer) -> PointHierarchy {
    let learned = r.learned().unwrap();
    let (counts, _) = learned.level_counts();
    let sets = &learned.hierarchy().levels().sets;
    let ids = |s: usize| ids_of(&read_buffer(ctx, &sets[s].ids), counts[s] as usize);
    let l0 = ids(1);
    let index: std::collections::HashMap<u32, u32> = l0
        .iter()
        .enumerate()
        .map(|(k, &id)| (id, k as u32))
        .collect();
    let radii = [0.0, 0.05, 0.15, 0.5];
    PointHierarchy {
        levels: (1..5)
            .map(|s| Level {
                radius: radii[s - 1],
                indices: ids(s).iter().map(|id| index[id]).collect(),
            })
            .collect(),
    }
}

/// The medium columns of an SSS input row for colour `k` (as
/// src/net/features.rs): ln(1 + sigma_a), ln(1 + sigma_s), ior - 1; the
/// ground has no medium: 0, 0, -1.
fn medium_columns(ground: bool, medium: Option<deeplight::scene::Medium>, k: usize) -> [f32; 3] {
    match (ground, medium) {
        (false, Some(m)) => [
            (1.0 + m.sigma_a[k]).ln(),
            (1.0 + m.sigma_s[k]).ln(),
            m.ior - 1.0,
        ],
        _ => [0.0, 0.0, -1.0],
    }
}

/// Direct light at the L0 points (shadow maps) agrees with the path
/// tracer's exact E_direct except near shadow edges; the light scale and
/// the input rows are exactly those of src/net/features.rs.
#[test]
fn light_at_points_matches_the_path_tracer_and_the_cpu_inputs() {
    with_context(|ctx| {
        let dir = TempDir::new("learned-light");
        for (scene_file, effect) in [("default.toml", Effect::Gi), ("sss.toml", Effect::Sss)] {
            let scene = scene(scene_file);
            let w = random_weights(effect, Variant::Ours, &dir);
            let f = render(ctx, &scene, effect, Variant::Ours, 0.03, Some(w), 32);
            let learned = f.renderer.learned().unwrap();
            let l0 = l0_points(ctx, &f.renderer);
            assert!(l0.len() > 500, "{} L0 points", l0.len());
            let direct_bytes = read_buffer(ctx, &learned.light().direct);
            let direct: Vec<Vec3> = bytemuck::cast_slice::<u8, [f32; 4]>(&direct_bytes)[..l0.len()]
                .iter()
                .map(|d| Vec3::new(d[0], d[1], d[2]))
                .collect();
            let trace = TraceScene::from_scene(&scene, f.options.time).unwrap();
            let points: Vec<SurfacePoint> = l0
                .iter()
                .map(|p| SurfacePoint {
                    position: Vec3::from_slice(&p.position[..3]),
                    normal: Vec3::from_slice(&p.normal[..3]),
                    on_object: p.position[3] < 0.5,
                })
                .collect();
            let exact = trace.direct(&points, &TraceParams::new(1, 1)).unwrap();
            let mean = exact.iter().map(|e| e.y).sum::<f32>() / exact.len() as f32;
            let close = direct
                .iter()
                .zip(&exact)
                .filter(|(g, c)| {
                    (**g - **c).abs().max_element() <= 0.05 * c.max_element() + 0.02 * mean
                })
                .count();
            let frac = close as f32 / l0.len() as f32;
            // Shadow-map edges and acne are the only disagreements.
            assert!(frac > 0.9, "{scene_file}: {frac} of the points agree");
            let mae = direct
                .iter()
                .zip(&exact)
                .map(|(g, c)| (*g - *c).abs().y)
                .sum::<f32>()
                / l0.len() as f32;
            assert!(
                mae < 0.05 * mean,
                "{scene_file}: mean abs error {mae}, mean {mean}"
            );

            let scale_bytes = read_buffer(ctx, &learned.light().light_scale);
            let scale = f32::from_le_bytes(scale_bytes[..4].try_into().unwrap());
            let want = deeplight::net::features::light_scale(&direct);
            assert!((scale - want).abs() <= 1e-5 * want, "{scale} vs {want}");

            let x0_bytes = read_buffer(ctx, &learned.light().x0);
            let x0: &[f32] = bytemuck::cast_slice(&x0_bytes);
            let fin = effect.point_inputs();
            let medium = scene.material.medium;
            for (i, p) in l0.iter().enumerate() {
                let ground = p.position[3] > 0.5;
                let albedo = if ground {
                    scene.ground.albedo
                } else {
                    scene.material.albedo
                };
                for k in 0..3 {
                    let mut want = vec![p.normal[0], p.normal[1], p.normal[2]];
                    want.push(direct[i][k] / scale);
                    want.push(albedo[k]);
                    if effect == Effect::Sss {
                        want.extend(medium_columns(ground, medium, k));
                    }
                    let row = &x0[(i * 3 + k) * fin..(i * 3 + k + 1) * fin];
                    for (g, w) in row.iter().zip(&want) {
                        assert!(
                            (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                            "point {i} ch {k}: {row:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    });
}

/// No light at the points: the GPU's light scale is 0, as the CPU's
/// `features::light_scale`, and the light columns of the inputs are 0.
#[test]
fn without_light_the_scale_and_the_light_inputs_are_zero_as_on_the_cpu() {
    with_context(|ctx| {
        let dir = TempDir::new("learned-unlit");
        let mut scene = scene("default.toml");
        scene.light = deeplight::scene::Light::Point {
            position: Vec3::new(0.0, 3.0, 0.0),
            intensity: Vec3::ZERO,
        };
        let effect = Effect::Gi;
        let w = random_weights(effect, Variant::Ours, &dir);
        let f = render(ctx, &scene, effect, Variant::Ours, 0.03, Some(w), 16);
        let learned = f.renderer.learned().unwrap();
        let n = l0_points(ctx, &f.renderer).len();
        let direct_bytes = read_buffer(ctx, &learned.light().direct);
        let direct: Vec<Vec3> = bytemuck::cast_slice::<u8, [f32; 4]>(&direct_bytes)[..n]
            .iter()
            .map(|d| Vec3::new(d[0], d[1], d[2]))
            .collect();
        assert!(direct.iter().all(|d| *d == Vec3::ZERO));
        let scale_bytes = read_buffer(ctx, &learned.light().light_scale);
        let scale = f32::from_le_bytes(scale_bytes[..4].try_into().unwrap());
        assert_eq!(scale, deeplight::net::features::light_scale(&direct));
        assert_eq!(scale, 0.0);
        let x0_bytes = read_buffer(ctx, &learned.light().x0);
        let x0: &[f32] = bytemuck::cast_slice(&x0_bytes);
        let fin = effect.point_inputs();
        assert!(x0[..n * 3 * fin].chunks(fin).all(|row| row[3] == 0.0));
        let nonzero: Vec<&[f32]> = f
            .effect
            .chunks(4)
            .filter(|p| p[..3] != [0.0; 3])
            .take(4)
            .collect();
        assert!(nonzero.is_empty(), "GI without light is 0: {nonzero:?}");
    });
}

/// The effect buffer equals the CPU network evaluated on the frame's own
/// L0 points and pixels (positions, camera-facing normals as stored),
/// for every effect and variant.
#[test]
fn effect_buffer_matches_the_cpu_network_on_the_same_inputs() {
    with_context(|ctx| {
        let dir = TempDir::new("learned-parity");
        for (scene_file, effect) in EFFECT_SCENES {
            let scene = scene(scene_file);
            for variant in [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly] {
                let w = random_weights(effect, variant, &dir);
                assert_matches_cpu_network(ctx, &scene, effect, variant, 0.03, &w, 24, scene_file);
            }
            // Instance norm: f3D's norm passes and f2D's statistics queries,
            // the CPU's statistics from this frame's surface samples.
            for variant in [Variant::Ours, Variant::TwoDOnly] {
                let w = random_weights_normalised(effect, variant, true, &dir);
                let label = format!("{scene_file} instance norm");
                assert_matches_cpu_network(ctx, &scene, effect, variant, 0.03, &w, 24, &label);
            }
            // AO's occlusion input, over the renderer's own samples and
            // sample area (set 0's grid then has cells of the radius).
            if effect == Effect::Ao {
                let mut config = NetConfig::new(effect, Variant::Ours);
                config.instance_norm = true;
                config.occlusion_radius = Some(scene.ao_radius);
                for horizon in [false, true] {
                    config.occlusion_horizon = horizon;
                    let w = random_weights_of(config.clone(), &dir);
                    let label = format!("{scene_file} occlusion input, horizon {horizon}");
                    assert_matches_cpu_network(
                        ctx,
                        &scene,
                        effect,
                        Variant::Ours,
                        0.03,
                        &w,
                        24,
                        &label,
                    );
                }
            }
        }
    });
}

/// The same parity at the extremes of the inputs (docs/robustness.md):
/// albedo 0 and 1, light 0 and 1e6, sigma_a 1e-6 and 1e6 with ior 1 and 2,
/// the camera inside the object, and r0 at both ends (0.002, raised to
/// min_r0, and 0.2), for every variant.
#[test]
fn parity_holds_at_the_extremes() {
    with_context(|ctx| {
        let dir = TempDir::new("learned-parity-extremes");
        let default = scene("default.toml");
        let sss = scene("sss.toml");
        let with = |base: &Scene, edit: &dyn Fn(&mut Scene)| {
            let mut s = base.clone();
            edit(&mut s);
            s
        };
        // The object's and the ground's albedo.
        let albedo = |albedo: Vec3| {
            move |s: &mut Scene| {
                s.material.albedo = albedo;
                s.ground.albedo = albedo;
            }
        };
        let light = |intensity: f32| {
            move |s: &mut Scene| {
                if let deeplight::scene::Light::Point { intensity: i, .. } = &mut s.light {
                    *i = Vec3::splat(intensity);
                }
            }
        };
        let medium = |sigma_a: f32, ior: f32| {
            move |s: &mut Scene| {
                let m = s.material.medium.as_mut().unwrap();
                m.sigma_a = Vec3::splat(sigma_a);
                m.ior = ior;
            }
        };
        let inside = |s: &mut Scene| {
            // The centroid of the pose's vertices lies inside the horse's body.
            let frame = &s.keyframes[3 % s.keyframes.len()];
            let c = frame.iter().copied().sum::<Vec3>() / frame.len() as f32;
            s.camera.position = c;
            s.camera.target = c + Vec3::new(1.0, -0.2, 0.3);
        };
        let cases: Vec<(&str, Scene, Effect, f32)> = vec![
            (
                "albedo 0",
                with(&default, &albedo(Vec3::ZERO)),
                Effect::Gi,
                0.03,
            ),
            (
                "albedo 1",
                with(&default, &albedo(Vec3::ONE)),
                Effect::Gi,
                0.03,
            ),
            ("light 0", with(&default, &light(0.0)), Effect::Gi, 0.03),
            ("light 1e6", with(&default, &light(1e6)), Effect::Gi, 0.03),
            (
                "sigma_a 1e6, ior 2",
                with(&sss, &medium(1e6, 2.0)),
                Effect::Sss,
                0.03,
            ),
            (
                "sigma_a 1e-6, ior 1",
                with(&sss, &medium(1e-6, 1.0)),
                Effect::Sss,
                0.03,
            ),
            ("camera inside", with(&default, &inside), Effect::Ao, 0.03),
            ("r0 0.002", default.clone(), Effect::Ao, 0.002),
            ("r0 0.2", default.clone(), Effect::Ao, 0.2),
        ];
        for (label, scene, effect, r0) in &cases {
            for variant in [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly] {
                let w = random_weights(*effect, variant, &dir);
                assert_matches_cpu_network(ctx, scene, *effect, variant, *r0, &w, 24, label);
            }
        }
    });
}

/// Renders `scene` with the network `w` and checks the effect buffer
/// against the CPU network on the frame's own L0 points and pixels.
#[allow(clippy::too_many_arguments)]
fn assert_matches_cpu_network(
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: Effect,
    variant: Variant,
    r0: f32,
    w: &std::path::Path,
    size: u32,
    label: &str,
) {
    let f = render(ctx, scene, effect, variant, r0, Some(w.to_path_buf()), size);
    // The renderer may raise r0 (min_r0); the CPU builds its geometry at the same.
    let r0 = f.renderer.learned().unwrap().effective_r0();
    if effect == Effect::Sss {
        // No medium on the ground: SSS there is exactly 0.
        let ground: Vec<usize> = (0..f.position_id.len() / 4)
            .filter(|&i| f.position_id[i * 4 + 3] > 1.5)
            .collect();
        assert!(ground.len() > 20, "{} ground pixels", ground.len());
        for i in ground {
            assert_eq!(
                f.effect[i * 4..i * 4 + 3],
                [0.0; 3],
                "{label}: {variant:?} pixel {i}"
            );
        }
    }
    let learned = f.renderer.learned().unwrap();
    let l0 = l0_points(ctx, &f.renderer);
    let normal_bytes = {
        let img = f.renderer.gbuffer_normal();
        let buf = readback(ctx, "normal readback", (size * size * 8) as u64);
        one_shot(ctx, |cmd| {
            deeplight::headless::copy_to_buffer(ctx, cmd, img, &buf);
            Ok(())
        })
        .unwrap();
        buf.read_bytes().unwrap().to_vec()
    };
    let halves: &[u16] = bytemuck::cast_slice(&normal_bytes);
    let mut q_pos = Vec::new();
    let mut q_nrm = Vec::new();
    let mut q_pixel = Vec::new();
    let mut q_ground = Vec::new();
    for px in 0..(size * size) as usize {
        let id = f.position_id[px * 4 + 3].round() as u32;
        if id == 0 {
            continue;
        }
        q_pos.push(Vec3::from_slice(&f.position_id[px * 4..px * 4 + 3]));
        q_nrm.push(Vec3::new(
            f16_to_f32(halves[px * 4]),
            f16_to_f32(halves[px * 4 + 1]),
            f16_to_f32(halves[px * 4 + 2]),
        ));
        q_pixel.push(px);
        q_ground.push(id == 2);
    }
    assert!(q_pos.len() > 100);
    // CPU inputs from the GPU's own x0 (checked separately above).
    let loaded = weights::load(w, Some((effect, variant))).unwrap();
    let config = loaded.net.config.clone();
    let colours = effect.channels();
    let fin = effect.point_inputs();
    let x0_bytes = read_buffer(ctx, &learned.light().x0);
    let x0_gpu: &[f32] = bytemuck::cast_slice(&x0_bytes);
    // GPU rows are point-major; the CPU network is channel-major.
    let mut x0 = Vec::new();
    for k in 0..colours {
        for i in 0..l0.len() {
            let o = (i * colours + k) * fin;
            x0.extend_from_slice(&x0_gpu[o..o + fin]);
        }
    }
    // With instance norm the CPU forward leads with the renderer's f2D
    // statistics queries: every k-th surface sample of this frame (set 0).
    let n_pixels = q_pos.len();
    if config.instance_norm && variant != Variant::ThreeDOnly {
        let samples = surface_samples(ctx, &f.renderer);
        let l0_ids = ids_of(
            &read_buffer(
                ctx,
                &f.renderer.learned().unwrap().hierarchy().levels().sets[1].ids,
            ),
            l0.len(),
        );
        let ids = stat_query_ids(samples.len() as u32, &l0_ids);
        let stat = |i: &u32| samples[*i as usize];
        q_pos.splice(
            0..0,
            ids.iter().map(|i| Vec3::from_slice(&stat(i).position[..3])),
        );
        q_nrm.splice(
            0..0,
            ids.iter().map(|i| Vec3::from_slice(&stat(i).normal[..3])),
        );
        q_ground.splice(0..0, ids.iter().map(|i| stat(i).position[3] > 0.5));
    }
    let stat_queries = q_pos.len() - n_pixels;
    // The occlusion input over this frame's surface samples (set 0).
    let occlusion: Option<Vec<Vec<f32>>> = config.occlusion_radius.map(|radius| {
        let samples = surface_samples(ctx, &f.renderer);
        let sp: Vec<Vec3> = samples
            .iter()
            .map(|s| Vec3::from_slice(&s.position[..3]))
            .collect();
        let sn: Vec<Vec3> = samples
            .iter()
            .map(|s| Vec3::from_slice(&s.normal[..3]))
            .collect();
        let area = learned.sample_area();
        assert!(area > 0.0 && area < 1e-2, "sample area {area}");
        let ground: Vec<bool> = samples.iter().map(|s| s.position[3] > 0.5).collect();
        let field = OcclusionField::new(&sp, &sn, ground, radius, area);
        q_pos
            .iter()
            .zip(&q_nrm)
            .zip(&q_ground)
            .map(|((&x, &n), &g)| {
                field.attributes(x, n, g, config.occlusion_horizon)[..config.occlusion_inputs()]
                    .to_vec()
            })
            .collect()
    });
    if let Some(o) = &occlusion {
        // Pixels and statistics queries (surface samples) alike.
        let occluded = o.iter().filter(|a| a.iter().all(|&v| v < 0.95)).count();
        assert!(occluded > 20, "{label}: {occluded} occluded queries");
    }
    let medium = scene.material.medium;
    let mut q = Vec::new();
    for k in 0..colours {
        for (j, (n, &ground)) in q_nrm.iter().zip(&q_ground).enumerate() {
            q.extend_from_slice(&n.to_array());
            if effect == Effect::Sss {
                q.extend(medium_columns(ground, medium, k));
            }
            if let Some(o) = &occlusion {
                q.extend_from_slice(&o[j]);
            }
        }
    }
    let pos: Vec<Vec3> = l0
        .iter()
        .map(|p| Vec3::from_slice(&p.position[..3]))
        .collect();
    let nrm: Vec<Vec3> = l0
        .iter()
        .map(|p| Vec3::from_slice(&p.normal[..3]))
        .collect();
    // The GPU's selection (made on the rest pose, kept by sample id while
    // the horse deforms): each level as indices into L0.
    let mut geometry = NetGeometry::from_hierarchy(
        &config,
        &gpu_selection(ctx, &f.renderer),
        &pos,
        &nrm,
        r0,
        &q_pos,
        &q_nrm,
        candle_core::DType::F32,
    )
    .unwrap();
    geometry.stat_queries = stat_queries;
    let dev = candle_core::Device::Cpu;
    let x0 = candle_core::Tensor::from_vec(x0, (colours * l0.len(), fin), &dev).unwrap();
    let qt = candle_core::Tensor::from_vec(q, (colours * q_pos.len(), config.query_inputs()), &dev)
        .unwrap();
    let out: Vec<f32> = loaded
        .net
        .forward(&x0, &qt, &geometry, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    let scale_bytes = read_buffer(ctx, &learned.light().light_scale);
    let scale = f32::from_le_bytes(scale_bytes[..4].try_into().unwrap());
    let n = n_pixels;
    let (q_pos, q_ground) = (&q_pos[stat_queries..], &q_ground[stat_queries..]);
    // The ground's far field around the object's box at the frame's time
    // (src/core/far_field.rs), as the renderer computes it.
    let bounce = learned.bounce_grid();
    assert_eq!(
        bounce.is_some(),
        effect == Effect::Gi,
        "GI alone has the bounce grid"
    );
    let far = FarField::new(
        effect,
        scene.ao_radius,
        scene.object_bounds_at(scene.time_of_frame(3)),
        bounce,
    );
    // GI's far value: the bounce grid from the frame's L0 points and their
    // direct light (the light at points', checked above), on the CPU.
    let bounce_values = bounce.map(|grid| {
        let direct_bytes = read_buffer(ctx, &learned.light().direct);
        let direct: &[f32] = bytemuck::cast_slice(&direct_bytes);
        let points: Vec<BouncePoint> = l0
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let on_object = p.position[3] < 0.5;
                BouncePoint {
                    position: Vec3::from_slice(&p.position[..3]),
                    normal: Vec3::from_slice(&p.normal[..3]),
                    on_object,
                    direct: Vec3::from_slice(&direct[i * 4..i * 4 + 3]),
                    albedo: if on_object {
                        scene.material.albedo
                    } else {
                        scene.ground.albedo
                    },
                }
            })
            .collect::<Vec<_>>();
        (grid, grid.values(&points))
    });
    let mut far_pixels = 0;
    let mut max_err = 0f32;
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for (j, &px) in q_pixel.iter().enumerate() {
        for k in 0..3 {
            let mut cpu = out[(k % colours) * n + j] * scale;
            if let (Some(far), true) = (far, q_ground[j]) {
                cpu = match &bounce_values {
                    Some((grid, values)) => {
                        // GI: the grid's value, its reach from the surface.
                        let g = grid.sample(values, q_pos[j]);
                        let w = far.weight_at(g.w);
                        far_pixels += (k == 0 && w < 1.0) as usize;
                        g[k] + (cpu - g[k]) * w
                    }
                    None => far.apply(q_pos[j], cpu),
                };
            }
            let gpu = f.effect[px * 4 + k];
            assert!(gpu.is_finite());
            max_err = max_err.max((gpu - cpu).abs());
            lo = lo.min(cpu);
            hi = hi.max(cpu);
        }
        assert_eq!(f.effect[px * 4 + 3], 1.0);
    }
    if bounce_values.is_some() {
        assert!(
            far_pixels > 20,
            "{label}: {far_pixels} pixels in GI's far field"
        );
    }
    let range = (hi - lo).max(1e-6);
    assert!(
        max_err <= 1e-3 * range.max(scale),
        "{label}: {} {}: max abs error {max_err} over range {range}",
        effect.name(),
        variant.name()
    );
}

/// r0 is the speed/accuracy knob: a smaller radius gives more L0 points,
/// the renderer runs at both ends of the slider and beyond, and the
/// output stays finite.
#[test]
fn r0_changes_the_point_counts_and_both_ends_work() {
    with_context(|ctx| {
        let scene = scene("default.toml");
        let mut counts = Vec::new();
        for r0 in [0.005, 0.02, 0.05, 0.2] {
            let f = render(ctx, &scene, Effect::Ao, Variant::Ours, r0, None, 32);
            let c = f.renderer.learned().unwrap().level_counts().0;
            assert!(f.effect.iter().all(|v| v.is_finite()), "r0 {r0}");
            counts.push(c);
        }
        // L0 shrinks as r0 grows; within a frame the levels are nested subsets
        // (L1 may grow with r0: once L0 is as sparse as L1's radius, L1 = L0).
        for w in counts.windows(2) {
            assert!(w[0][1] > w[1][1], "L0 counts {counts:?}");
        }
        for c in &counts {
            assert!(c.windows(2).all(|l| l[0] >= l[1] && l[1] > 0), "{counts:?}");
        }
        assert_eq!(counts[0][0], 6000);
    });
}

/// The sample ids and counts of L0..L3 of the renderer's last frame.
fn selection_ids(ctx: &Arc<Context>, r: &Renderer) -> Vec<Vec<u32>> {
    let learned = r.learned().unwrap();
    let (counts, _) = learned.level_counts();
    let sets = &learned.hierarchy().levels().sets;
    (1..5)
        .map(|s| ids_of(&read_buffer(ctx, &sets[s].ids), counts[s] as usize))
        .collect()
}

fn options_at(
    effect: Effect,
    r0: f32,
    time: f32,
    weights: Option<PathBuf>,
    size: u32,
) -> HeadlessOptions {
    HeadlessOptions {
        width: size,
        height: size,
        time,
        settings: RenderSettings {
            learned: Some(LearnedSettings {
                effect,
                variant: Variant::Ours,
                r0,
                samples: 6000,
                sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
                sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
            }),
            ..Default::default()
        },
        camera: None,
        weights,
    }
}

/// The stable selection: L0..L3 are chosen once on the rest pose and keep
/// their sample ids on every frame of the gallop at a fixed r0, while the
/// points move with the horse; a new r0 selects anew.
#[test]
fn the_levels_keep_their_samples_while_the_animal_moves() {
    with_context(|ctx| {
        let scene = scene("default.toml");
        let o = options_at(Effect::Ao, 0.04, 0.0, None, 24);
        let mut r = new_renderer(ctx, &scene, &o).unwrap();
        let mut first: Option<Vec<Vec<u32>>> = None;
        let mut l0_positions = Vec::new();
        for frame in 0..6 {
            let o = options_at(Effect::Ao, 0.04, scene.time_of_frame(frame), None, 24);
            let f = render_with(ctx, &mut r, &scene, &o).unwrap();
            assert!(f.effect.iter().all(|v| v.is_finite()));
            let ids = selection_ids(ctx, &r);
            assert!(ids.iter().all(|l| !l.is_empty()));
            match &first {
                None => first = Some(ids),
                Some(f0) => assert_eq!(&ids, f0, "frame {frame}: the selection changed"),
            }
            l0_positions.push(l0_points(ctx, &r));
        }
        // The same samples, at this frame's positions: the object's L0 points move.
        let moved = l0_positions[0]
            .iter()
            .zip(&l0_positions[3])
            .filter(|(a, b)| a.position != b.position)
            .count();
        assert!(
            moved > 50,
            "only {moved} L0 points moved between frames 0 and 3"
        );
        // A new r0 (the slider) selects anew: other counts and members.
        let o = options_at(Effect::Ao, 0.06, scene.time_of_frame(2), None, 24);
        r.set_learned(&scene, o.settings.learned, None).unwrap();
        render_with(ctx, &mut r, &scene, &o).unwrap();
        let other = selection_ids(ctx, &r);
        let f0 = first.unwrap();
        assert!(
            other[0].len() < f0[0].len(),
            "{} vs {}",
            other[0].len(),
            f0[0].len()
        );
        // ... and going back to the first r0 gives the first selection again
        // (it is made on the rest pose, whatever frame asks for it).
        let o = options_at(Effect::Ao, 0.04, scene.time_of_frame(4), None, 24);
        r.set_learned(&scene, o.settings.learned, None).unwrap();
        render_with(ctx, &mut r, &scene, &o).unwrap();
        assert_eq!(selection_ids(ctx, &r), f0);
    });
}

/// `--sample-seed`: another seed draws another set of fixed samples (the
/// same count, other points, another output), the same seed the same set
/// and the same output; switching the seed rebuilds the learned passes.
#[test]
fn the_sample_seed_draws_another_sample_set() {
    with_context(|ctx| {
        let scene = scene("default.toml");
        let mut o = options_at(Effect::Ao, 0.04, scene.time_of_frame(1), None, 24);
        let mut r = new_renderer(ctx, &scene, &o).unwrap();
        let first = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        let first_samples = surface_samples(ctx, &r);
        let again = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        assert_eq!(first, again, "the same seed must give the same frame");
        o.settings.learned.as_mut().unwrap().sample_seed += 1;
        r.set_learned(&scene, o.settings.learned, None).unwrap();
        let other = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        let other_samples = surface_samples(ctx, &r);
        assert_eq!(first_samples.len(), other_samples.len());
        let same = first_samples
            .iter()
            .zip(&other_samples)
            .filter(|(a, b)| a.position == b.position)
            .count();
        assert!(same < first_samples.len() / 10, "{same} samples unchanged");
        assert!(other.iter().all(|v| v.is_finite()));
        assert_ne!(first, other, "another sample set must change the output");
    });
}

/// `--sample-sets K`: the frame is the mean of the K sets' outputs — the
/// GPU's sample-set mean against `sample_set_mean` (the CPU oracle) over
/// the frames rendered with each set's seed alone; and the mean is
/// smoother than one set (its pixel-to-pixel changes are smaller).
#[test]
fn sample_sets_average_the_outputs_of_their_seeds() {
    with_context(|ctx| {
        let scene = scene("default.toml");
        let time = scene.time_of_frame(2);
        let sets = 3u32;
        let mut o = options_at(Effect::Ao, 0.04, time, None, 32);
        let mut singles = Vec::new();
        for k in 0..sets {
            let l = o.settings.learned.as_mut().unwrap();
            l.sample_seed = deeplight::core::sample_sets::set_seed(7, k);
            l.sample_sets = 1;
            let mut r = new_renderer(ctx, &scene, &o).unwrap();
            singles.push(render_with(ctx, &mut r, &scene, &o).unwrap().effect);
        }
        let l = o.settings.learned.as_mut().unwrap();
        l.sample_seed = 7;
        l.sample_sets = sets;
        let mut r = new_renderer(ctx, &scene, &o).unwrap();
        let mean = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        assert_eq!(r.learned().unwrap().sample_sets(), sets as usize);
        let refs: Vec<&[f32]> = singles.iter().map(|v| v.as_slice()).collect();
        let want = deeplight::core::sample_sets::sample_set_mean(&refs);
        let worst = mean
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "GPU mean vs CPU mean: {worst}");
        assert_ne!(singles[0], singles[1], "the sets must differ");
        // A second frame re-uses each set's latents and still averages.
        let again = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        assert_eq!(again, mean);
        // Out of range: a clear error, no panic.
        let l = o.settings.learned.as_mut().unwrap();
        l.sample_sets = 0;
        let e = new_renderer(ctx, &scene, &o)
            .err()
            .expect("0 sets must fail");
        assert!(format!("{e:#}").contains("--sample-sets 0"), "{e:#}");
    });
}

/// Flicker without a reference: static camera and light, only the
/// animation time advances by eps keyframes; the learned output's mean
/// change must shrink with eps (no pops left when the motion is small).
#[test]
fn the_learned_output_changes_smoothly_with_time() {
    with_context(|ctx| {
        let dir = TempDir::new("learned-eps-flicker");
        let scene = scene("default.toml");
        let w = random_weights(Effect::Ao, Variant::Ours, &dir);
        let t0 = scene.time_of_frame(2);
        let keyframe = scene.time_of_frame(1) - scene.time_of_frame(0);
        let o = options_at(Effect::Ao, 0.04, t0, Some(w.clone()), 48);
        let mut r = new_renderer(ctx, &scene, &o).unwrap();
        r.set_latent_reuse(false);
        let base = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
        let mut changes = Vec::new();
        for eps in [0.5f32, 0.05, 0.005] {
            let o = options_at(Effect::Ao, 0.04, t0 + eps * keyframe, Some(w.clone()), 48);
            let e = render_with(ctx, &mut r, &scene, &o).unwrap().effect;
            let n = (e.len() / 4) as f64;
            let mean: f64 = (0..e.len() / 4)
                .map(|i| (e[i * 4] - base[i * 4]).abs() as f64)
                .sum::<f64>()
                / n;
            changes.push(mean);
        }
        assert!(
            changes.windows(2).all(|w| w[1] < w[0]) && changes[2] < 0.2 * changes[0],
            "mean |change| at eps 0.5 / 0.05 / 0.005 keyframes: {changes:?}"
        );
    });
}
