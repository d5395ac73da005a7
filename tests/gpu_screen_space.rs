//! The screen-space baselines (SSAO, SSGI, SSSS) on the machine's Vulkan
//! device (lavapipe in CI), validation on: each pass against its CPU port
//! (`screen_space::cpu`, on the read-back G-buffer and the same uniforms),
//! and behaviour: AO 1 on open flat ground and < 1 at contacts, GI >= 0 and
//! 0 without albedo, SSS only on the object and 0 without light, nothing
//! NaN/Inf (borders, a camera almost touching the object, 16x16).
//!
//! `cargo test --release --test gpu_screen_space -- --ignored --nocapture`
//! prints the GPU times of docs/screen-space.md.

mod common;

use ash::vk;
use common::gpu::readback;
use common::*;
use deeplight::gpu::{one_shot, Buffer, Context, GpuTimer, Image};
use deeplight::graph::FrameGraph;
use deeplight::headless::copy_to_buffer;
use deeplight::net::Effect;
use deeplight::reference::sss::fresnel_dielectric;
use deeplight::render::composite::CompositePass;
use deeplight::render::frame::clip_range;
use deeplight::render::gbuffer::{GBufferArgs, GBufferPass};
use deeplight::render::lights::{raster_lights, shadow_views};
use deeplight::render::scene_geometry::SceneGeometry;
use deeplight::render::screen_space::{cpu, ScreenSpacePass, SsArgs, SsQuality};
use deeplight::render::shadow_map::{ShadowArgs, ShadowMapPass};
use deeplight::render::uniforms::{FrameUniforms, ID_GROUND, ID_NONE, ID_OBJECT};
use deeplight::scene::{Camera, Light, Medium, Scene};
use glam::{UVec4, Vec3, Vec4};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// One rendered frame of a screen-space pass, on the host.
struct Frame {
    width: u32,
    uniforms: FrameUniforms,
    gbuffer: cpu::GBufferData,
    /// Albedo (linear, from the RGBA8 target).
    albedo: Vec<Vec3>,
    effect: Vec<Vec4>,
    /// The pass's direct-light buffer (SSGI, SSSS).
    direct: Option<Vec<Vec4>>,
    /// GPU milliseconds of the pass (median of the timed repeats).
    ms: Option<f64>,
}

impl Frame {
    fn id(&self, i: usize) -> u32 {
        (self.gbuffer.position[i].w + 0.5) as u32
    }
}

/// The screen-space pass's arguments from the passes before it (a function,
/// not a closure: a closure's borrows would outlive the shadow pass's
/// mutable use in the same frame).
fn ss_args<'a>(
    gbuffer: &'a GBufferPass,
    shadow: &'a ShadowMapPass,
    composite: &'a CompositePass,
    medium: Option<&'a Medium>,
) -> SsArgs<'a> {
    SsArgs {
        gbuffer: &gbuffer.targets,
        shadow: &shadow.depth,
        effect: &composite.effect,
        medium,
    }
}

fn floats(b: &Buffer, n: usize) -> Vec<Vec4> {
    let f: &[f32] = bytemuck::cast_slice(&b.read_bytes().unwrap()[..n * 16]);
    f.chunks_exact(4).map(Vec4::from_slice).collect()
}

/// [`render_from`] the scene's own camera, untimed: what most tests need.
fn render(
    ctx: &Arc<Context>,
    scene: &Scene,
    size: (u32, u32),
    effect: Effect,
    quality: SsQuality,
) -> Frame {
    render_from(ctx, scene, &scene.camera, size, effect, quality, 0)
}

/// Renders shadow maps and g-buffer of `scene` at time 0 as the renderer
/// does (same uniforms), then the screen-space pass of `effect`; reads
/// everything back. `timed_repeats` > 0 re-runs the pass alone that often
/// and reports the median GPU time.
fn render_from(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    effect: Effect,
    quality: SsQuality,
    timed_repeats: usize,
) -> Frame {
    render_resized(
        ctx,
        scene,
        camera,
        None,
        size,
        effect,
        quality,
        timed_repeats,
    )
}

/// [`render_from`]; with `first_size`, the pass is created for g-buffer and
/// effect images of that size, which are then recreated at `size` and
/// rebound with `ScreenSpacePass::resize`.
#[allow(clippy::too_many_arguments)]
fn render_resized(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    first_size: Option<(u32, u32)>,
    (width, height): (u32, u32),
    effect: Effect,
    quality: SsQuality,
    timed_repeats: usize,
) -> Frame {
    let t = 0.0;
    let lights = raster_lights(scene);
    let geometry = SceneGeometry::new(ctx, scene).unwrap();
    let bounds = scene.bounds_at(t);
    let (views, ranges) = shadow_views(&lights, bounds);
    let mut shadow = ShadowMapPass::create(ctx, 512, views.len() as u32).unwrap();
    let mut uniform_buffer = Buffer::new(
        ctx,
        "test frame uniforms",
        std::mem::size_of::<FrameUniforms>() as u64,
        vk::BufferUsageFlags::UNIFORM_BUFFER,
        MemoryLocation::CpuToGpu,
    )
    .unwrap();
    let (w0, h0) = first_size.unwrap_or((width, height));
    let mut gbuffer = GBufferPass::create(ctx, &uniform_buffer, w0, h0).unwrap();
    let mut composite =
        CompositePass::create(ctx, &uniform_buffer, &gbuffer.targets, &shadow).unwrap();
    let mut pass = ScreenSpacePass::create(
        ctx,
        &uniform_buffer,
        &gbuffer.targets,
        &shadow,
        &composite.effect,
        effect,
        scene.ao_radius,
        quality,
    )
    .unwrap();
    if first_size.is_some() {
        gbuffer = GBufferPass::create(ctx, &uniform_buffer, width, height).unwrap();
        composite = CompositePass::create(ctx, &uniform_buffer, &gbuffer.targets, &shadow).unwrap();
        pass.resize(&gbuffer.targets, &composite.effect).unwrap();
    }

    let aspect = width as f32 / height as f32;
    let (near, far) = clip_range(camera, bounds);
    let view_proj = camera.proj(aspect, near, far) * camera.view();
    let mut u: FrameUniforms = bytemuck::Zeroable::zeroed();
    u.view_proj = view_proj;
    u.inv_view_proj = view_proj.inverse();
    u.camera_position = camera.position.extend(1.0);
    for (i, light) in lights.iter().enumerate() {
        let (pos, intensity) = light.uniform();
        u.light_position[i] = pos;
        u.light_intensity[i] = intensity.extend(0.0);
        u.light_shadow[i] = UVec4::new(ranges[i].0, ranges[i].1, 0, 0);
    }
    for (i, v) in views.iter().enumerate() {
        u.shadow_view_proj[i] = *v;
    }
    u.object_albedo = scene.material.albedo.extend(1.0);
    u.ground_albedo = scene.ground.albedo.extend(1.0);
    u.counts = UVec4::new(lights.len() as u32, 0, width, height);
    let texel = (bounds.1 - bounds.0).length() / shadow.depth.extent.width as f32;
    u.params = Vec4::new(1.0, 2.0 * texel, t, 0.0);
    uniform_buffer.write(0, std::slice::from_ref(&u)).unwrap();

    let n = (width * height) as usize;
    let pos_buf = readback(ctx, "test readback position", n as u64 * 16);
    let normal_buf = readback(ctx, "test readback normal", n as u64 * 8);
    let albedo_buf = readback(ctx, "test readback albedo", n as u64 * 4);
    let effect_buf = readback(ctx, "test readback effect", n as u64 * 16);
    let direct_buf = readback(ctx, "test readback direct light", n as u64 * 16);
    let medium = scene.material.medium;
    let mut timer = GpuTimer::new(ctx, 4).unwrap();
    one_shot(ctx, |cmd| {
        let mut graph = FrameGraph::begin(ctx, cmd, None);
        let shadow_args = ShadowArgs {
            geometry: &geometry,
            views: &views,
        };
        graph.run(cmd, &mut shadow, &shadow_args);
        let gbuffer_args = GBufferArgs {
            geometry: &geometry,
            object_albedo: scene.material.albedo,
            ground_albedo: scene.ground.albedo,
        };
        graph.run(cmd, &mut gbuffer, &gbuffer_args);
        let ss_args = ss_args(&gbuffer, &shadow, &composite, medium.as_ref());
        graph.run(cmd, &mut pass, &ss_args);
        graph.finish(cmd);
        let images: [(&Image, &Buffer); 4] = [
            (&gbuffer.targets.position, &pos_buf),
            (&gbuffer.targets.normal, &normal_buf),
            (&gbuffer.targets.albedo, &albedo_buf),
            (&composite.effect, &effect_buf),
        ];
        for (image, buffer) in images {
            copy_to_buffer(ctx, cmd, image, buffer);
        }
        if let Some(direct) = pass.direct_light() {
            copy_to_buffer(ctx, cmd, direct, &direct_buf);
        }
        Ok(())
    })
    .unwrap();
    let mut times = Vec::new();
    for _ in 0..timed_repeats {
        one_shot(ctx, |cmd| {
            let mut graph = FrameGraph::begin(ctx, cmd, Some(&mut timer));
            let ss_args = ss_args(&gbuffer, &shadow, &composite, medium.as_ref());
            graph.run(cmd, &mut pass, &ss_args);
            graph.finish(cmd);
            Ok(())
        })
        .unwrap();
        times.extend(timer.results().iter().map(|p| p.ms));
    }
    times.sort_by(f64::total_cmp);
    let normal_bits: &[u16] = bytemuck::cast_slice(&normal_buf.read_bytes().unwrap()[..n * 8]);
    let position = floats(&pos_buf, n);
    let position_flat: Vec<f32> = position.iter().flat_map(|p| p.to_array()).collect();
    let albedo = albedo_buf.read_bytes().unwrap()[..n * 4]
        .chunks_exact(4)
        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) / 255.0)
        .collect();
    Frame {
        width,
        uniforms: u,
        gbuffer: cpu::GBufferData::from_readback(width, height, &position_flat, normal_bits),
        albedo,
        effect: floats(&effect_buf, n),
        direct: pass.direct_light().map(|_| floats(&direct_buf, n)),
        ms: (!times.is_empty()).then(|| times[times.len() / 2]),
    }
}

/// GPU against CPU, per pixel and channel: returns (max |difference|,
/// range = max |CPU value|, the worst pixel).
fn compare(gpu: &[Vec4], cpu: &[Vec4]) -> (f32, f32, usize) {
    assert_eq!(gpu.len(), cpu.len());
    let mut worst = (0.0f32, 0usize);
    let mut range = 0.0f32;
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        let d = (*g - *c).abs().max_element();
        if d > worst.0 || d.is_nan() {
            worst = (d, i);
        }
        range = range.max(c.truncate().abs().max_element());
    }
    (worst.0, range, worst.1)
}

/// The parity bar: every pixel within 1e-3 of the CPU value, relative to
/// the value range of the image (docs/screen-space.md explains the choice).
const PARITY: f32 = 1e-3;

fn assert_parity(what: &str, frame: &Frame, cpu: &[Vec4]) {
    let (err, range, at) = compare(&frame.effect, cpu);
    eprintln!(
        "{what}: max |GPU - CPU| = {err:.3e}, range {range:.4}, relative {:.3e}",
        err / range.max(1e-30)
    );
    assert!(range > 0.0, "{what}: the image is all zero");
    assert!(
        err <= PARITY * range,
        "{what}: pixel ({}, {}) differs by {err} (range {range}): GPU {:?}, CPU {:?}",
        at as u32 % frame.width,
        at as u32 / frame.width,
        frame.effect[at],
        cpu[at]
    );
}

fn assert_finite(what: &str, frame: &Frame) {
    for (i, v) in frame.effect.iter().enumerate() {
        assert!(
            v.is_finite(),
            "{what}: pixel ({}, {}) is {v:?}",
            i as u32 % frame.width,
            i as u32 / frame.width
        );
        // a = 1 on surfaces, 0 where nothing is seen.
        let expected_a = if frame.id(i) == ID_NONE { 0.0 } else { 1.0 };
        assert_eq!(v.w, expected_a, "{what}: alpha at pixel {i}");
        if frame.id(i) == ID_NONE {
            assert_eq!(v.truncate(), Vec3::ZERO, "{what}: background pixel {i}");
        }
    }
    if let Some(d) = &frame.direct {
        assert!(
            d.iter().all(|v| v.is_finite()),
            "{what}: direct light not finite"
        );
    }
}

#[test]
fn ssao_matches_cpu_and_is_one_on_open_ground() {
    let scene = scene("default.toml");
    let ctx = context();
    let object = scene.geometry_at(0.0).object;
    let r = scene.ao_radius;
    for quality in SsQuality::ALL {
        let f = render(&ctx, &scene, (96, 96), Effect::Ao, quality);
        let reference = cpu::ssao(&f.gbuffer, &f.uniforms, r, quality);
        assert_parity(&format!("SSAO {}", quality.name()), &f, &reference);
        assert_finite("SSAO", &f);
        let (mut open, mut contact, mut contact_sum) = (0, 0, 0.0f32);
        for (i, v) in f.effect.iter().enumerate() {
            assert!(v.x >= 0.0 && v.x <= 1.0 && v.x == v.y && v.y == v.z);
            if f.id(i) != ID_GROUND {
                continue;
            }
            let p = f.gbuffer.position[i].truncate();
            let nearest = object
                .positions
                .iter()
                .map(|q| q.distance(p))
                .fold(f32::INFINITY, f32::min);
            if nearest > 2.0 * r {
                // Open flat ground: nothing within the AO radius.
                assert_eq!(v.x, 1.0, "open ground pixel {i} at {p} has AO {}", v.x);
                open += 1;
            } else if object
                .positions
                .iter()
                .any(|q| q.y < 0.03 && q.distance(p) < 0.3 * r)
            {
                // Next to a hoof on the ground.
                contact += 1;
                contact_sum += v.x;
            }
        }
        assert!(open > 1000, "{open} open ground pixels");
        assert!(contact >= 3, "{contact} contact pixels");
        let mean = contact_sum / contact as f32;
        eprintln!(
            "SSAO {}: {open} open pixels = 1, {contact} contact pixels, mean AO {mean:.3}",
            quality.name()
        );
        assert!(mean < 0.9, "contact AO {mean}");
        // Occlusion on the object's own surface too (legs, belly).
        let object_mean: f32 = f
            .effect
            .iter()
            .enumerate()
            .filter(|(i, _)| f.id(*i) == ID_OBJECT)
            .map(|(_, v)| v.x)
            .sum::<f32>()
            / f.effect
                .iter()
                .enumerate()
                .filter(|(i, _)| f.id(*i) == ID_OBJECT)
                .count() as f32;
        assert!(
            object_mean < 0.99 && object_mean > 0.5,
            "object mean AO {object_mean}"
        );
    }
    drop(ctx);
    assert_no_validation_errors();
}

#[test]
fn ssgi_matches_cpu_and_is_non_negative() {
    let (scene, light_pos, intensity) = scene_with_point_light("default.toml");
    let ctx = context();
    for quality in SsQuality::ALL {
        let f = render(&ctx, &scene, (64, 64), Effect::Gi, quality);
        let direct = f.direct.as_ref().unwrap();
        let reference = cpu::ssgi(&f.gbuffer, &f.uniforms, direct, quality);
        assert_parity(&format!("SSGI {}", quality.name()), &f, &reference);
        assert_finite("SSGI", &f);
        assert!(
            f.effect.iter().all(|v| v.min_element() >= 0.0),
            "negative GI"
        );
        // Indirect light reaches the ground next to the lit horse.
        let ground_gi = f
            .effect
            .iter()
            .enumerate()
            .filter(|(i, _)| f.id(*i) == ID_GROUND)
            .map(|(_, v)| v.x)
            .fold(0.0f32, f32::max);
        assert!(ground_gi > 0.05, "max ground E_indirect {ground_gi}");
        // The direct-light buffer is albedo/π · I cos/d² on unshadowed ground.
        let (mut lit, mut exact) = (0, 0);
        for (i, value) in direct.iter().enumerate() {
            if f.id(i) != ID_GROUND {
                continue;
            }
            let p = f.gbuffer.position[i].truncate();
            let to_light = light_pos - p;
            let cos = to_light.normalize().y;
            let expected =
                f.albedo[i] / std::f32::consts::PI * intensity * cos / to_light.length_squared();
            let ratio = value.x / expected.x;
            assert!(
                (0.0..=1.0 + 1e-4).contains(&ratio),
                "direct/expected = {ratio}"
            );
            lit += 1;
            if (ratio - 1.0).abs() < 1e-4 {
                exact += 1;
            }
        }
        assert!(
            exact as f32 > 0.8 * lit as f32,
            "{exact} of {lit} ground pixels exact"
        );
    }
    drop(ctx);
    assert_no_validation_errors();
}

/// `effect` (fast, 48x48) on `scene` is finite and 0 everywhere, on a
/// frame that does cover pixels (alpha 1 somewhere).
fn assert_effect_is_zero(what: &str, scene: &Scene, effect: Effect) {
    let ctx = context();
    let f = render(&ctx, scene, (48, 48), effect, SsQuality::Fast);
    assert_finite(what, &f);
    assert!(f.effect.iter().all(|v| v.truncate() == Vec3::ZERO));
    assert!(f.effect.iter().any(|v| v.w == 1.0));
    drop(ctx);
    assert_no_validation_errors();
}

#[test]
fn ssgi_is_zero_without_albedo() {
    let mut scene = scene("default.toml");
    scene.material.albedo = Vec3::ZERO;
    scene.ground.albedo = Vec3::ZERO;
    assert_effect_is_zero("SSGI albedo 0", &scene, Effect::Gi);
}

#[test]
fn ssss_matches_cpu_and_stays_on_the_object() {
    let (scene, light_pos, _) = scene_with_point_light("sss.toml");
    let medium = scene.material.medium.unwrap();
    let ctx = context();
    for quality in SsQuality::ALL {
        let f = render(&ctx, &scene, (64, 64), Effect::Sss, quality);
        let profile = deeplight::render::screen_space::SssProfile::new(&medium);
        let irradiance = f.direct.as_ref().unwrap();
        let reference = cpu::ssss(&f.gbuffer, &f.uniforms, irradiance, &profile, quality);
        assert_parity(&format!("SSSS {}", quality.name()), &f, &reference);
        assert_finite("SSSS", &f);
        let mut on_object = 0;
        for (i, v) in f.effect.iter().enumerate() {
            if f.id(i) == ID_OBJECT {
                assert!(v.min_element() >= 0.0);
                on_object += (v.x > 0.0) as u32;
            } else {
                assert_eq!(v.truncate(), Vec3::ZERO, "SSS off the object at {i}");
                assert_eq!(irradiance[i], Vec4::ZERO);
            }
        }
        assert!(on_object > 100, "{on_object} object pixels with SSS");
        // E_in is T_ext(cos) times the composite's E_direct: compare with
        // SSGI's direct-light buffer (albedo/π · E_direct) of the same frame.
        if quality == SsQuality::Fast {
            let gi = render(&ctx, &scene, (64, 64), Effect::Gi, quality);
            let radiance = gi.direct.as_ref().unwrap();
            let mut checked = 0;
            for i in 0..radiance.len() {
                if f.id(i) != ID_OBJECT || radiance[i].x <= 0.0 {
                    continue;
                }
                let p = f.gbuffer.position[i].truncate();
                let n = f.gbuffer.normal[i].normalize();
                let cos = n.dot((light_pos - p).normalize());
                let e_direct = radiance[i].x * std::f32::consts::PI / f.albedo[i].x;
                let expected = (1.0 - fresnel_dielectric(cos, medium.ior)) * e_direct;
                assert!(
                    (irradiance[i].x - expected).abs() <= 1e-4 * expected.max(1.0),
                    "E_in {} vs T_ext E_direct {expected} (cos {cos})",
                    irradiance[i].x
                );
                checked += 1;
            }
            assert!(checked > 100, "{checked} lit object pixels");
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}

#[test]
fn ssss_is_zero_without_light() {
    let mut scene = scene("sss.toml");
    if let Light::Point { intensity, .. } = &mut scene.light {
        *intensity = Vec3::ZERO;
    }
    assert_effect_is_zero("SSSS no light", &scene, Effect::Sss);
}

/// After `resize` the passes run on the new targets: parity at the new size.
#[test]
fn resize_rebinds_the_new_targets() {
    let ctx = context();
    let sss = scene("sss.toml");
    let medium = sss.material.medium.unwrap();
    let profile = deeplight::render::screen_space::SssProfile::new(&medium);
    let q = SsQuality::Fast;
    for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
        let f = render_resized(
            &ctx,
            &sss,
            &sss.camera,
            Some((24, 40)),
            (56, 48),
            effect,
            q,
            0,
        );
        assert_eq!(f.effect.len(), 56 * 48);
        let reference = match effect {
            Effect::Ao => cpu::ssao(&f.gbuffer, &f.uniforms, sss.ao_radius, q),
            Effect::Gi => cpu::ssgi(&f.gbuffer, &f.uniforms, f.direct.as_ref().unwrap(), q),
            Effect::Sss => cpu::ssss(
                &f.gbuffer,
                &f.uniforms,
                f.direct.as_ref().unwrap(),
                &profile,
                q,
            ),
        };
        assert_parity(&format!("{effect:?} after resize"), &f, &reference);
        assert_finite("after resize", &f);
    }
    drop(ctx);
    assert_no_validation_errors();
}

/// Tiny images, the object at the image border and a camera almost touching
/// the object: every pass stays finite and keeps the alpha convention.
#[test]
fn no_nan_or_inf_at_borders_close_up_and_16x16() {
    let ctx = context();
    let sss = scene("sss.toml");
    let object = sss.geometry_at(0.0).object;
    // A vertex on the horse's flank and a camera 3 mm off it along the
    // normal, looking at it (the near plane is at 1 mm).
    let k = object.positions.len() / 2;
    let v = object.positions[k];
    let close = Camera {
        position: v + object.normals[k] * 0.003,
        target: v,
        fov_y_deg: 60.0,
    };
    // Looking past the horse so that it is cut by the image border.
    let border = Camera {
        position: sss.camera.position,
        target: sss.camera.target + Vec3::new(0.55, 0.0, -0.35),
        fov_y_deg: 40.0,
    };
    for quality in SsQuality::ALL {
        for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
            for (what, camera, size) in [
                ("16x16", &sss.camera, (16, 16)),
                ("close-up", &close, (32, 24)),
                ("border", &border, (40, 40)),
            ] {
                let f = render_from(&ctx, &sss, camera, size, effect, quality, 0);
                assert_finite(&format!("{effect:?} {} {what}", quality.name()), &f);
                let (w, h) = size;
                let on_border = (0..w * h).any(|i| {
                    let (x, y) = (i % w, i / w);
                    (x == 0 || y == 0 || x == w - 1 || y == h - 1) && f.id(i as usize) == ID_OBJECT
                });
                let covered = (0..(w * h) as usize).all(|i| f.id(i) == ID_OBJECT);
                match what {
                    "border" => assert!(on_border, "the horse does not reach the border"),
                    "close-up" => assert!(covered, "the close-up does not fill the image"),
                    _ => {}
                }
            }
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}

/// The GPU times of docs/screen-space.md (median of 5 runs of the pass
/// alone, GpuTimer): `cargo test --release --test gpu_screen_space --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn timings() {
    let ctx = context();
    let default = scene("default.toml");
    let sss = scene("sss.toml");
    eprintln!("device: lavapipe = {}", ctx.is_cpu_device());
    for size in [256u32, 512] {
        for quality in SsQuality::ALL {
            for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
                let s = if effect == Effect::Sss {
                    &sss
                } else {
                    &default
                };
                let f = render_from(&ctx, s, &s.camera, (size, size), effect, quality, 5);
                eprintln!(
                    "{size}x{size} {:>5} {}: {:.1} ms",
                    quality.name(),
                    ScreenSpacePass::name_of(effect),
                    f.ms.unwrap_or(f64::NAN)
                );
            }
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}

/// How far the baselines are from the path tracer on the shipped scenes
/// (docs/screen-space.md): `cargo test --test gpu_screen_space
/// baselines_vs_reference -- --ignored --nocapture`.
#[test]
#[ignore]
fn baselines_vs_reference() {
    let ctx = context();
    for (name, effect) in EFFECT_SCENES {
        let scene = scene(name);
        for quality in SsQuality::ALL {
            let f = render(&ctx, &scene, (64, 64), effect, quality);
            let pixels: Vec<usize> = (0..f.effect.len())
                .filter(|&i| {
                    f.id(i) == ID_OBJECT || (f.id(i) == ID_GROUND && effect != Effect::Sss)
                })
                .collect();
            let r = reference_at(&scene, &f, &pixels, effect);
            for part in [ID_OBJECT, ID_GROUND] {
                let (mut se, mut s2, mut ms, mut mr, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0);
                for (k, &i) in pixels.iter().enumerate() {
                    if f.id(i) != part {
                        continue;
                    }
                    let (a, b) = (f.effect[i].truncate(), r[k]);
                    se += (a - b).length_squared() as f64;
                    s2 += b.length_squared() as f64;
                    ms += a.element_sum() as f64;
                    mr += b.element_sum() as f64;
                    n += 1;
                }
                if n > 0 {
                    eprintln!(
                        "{name} {effect:?} {} {}: {n} px, relative MSE {:.4}, mean SS / path tracer {:.3}",
                        quality.name(),
                        if part == ID_OBJECT { "object" } else { "ground" },
                        se / s2,
                        ms / mr
                    );
                }
            }
        }
    }
}

/// OBJ text of axis-aligned quads, each with its own vertices (flat normals).
fn quads_obj(quads: &[[Vec3; 4]]) -> String {
    let mut s = String::new();
    for q in quads {
        for v in q {
            s += &format!("v {} {} {}\n", v.x, v.y, v.z);
        }
    }
    for i in 0..quads.len() {
        let b = 4 * i + 1;
        s += &format!("f {} {} {}\nf {} {} {}\n", b, b + 1, b + 2, b, b + 2, b + 3);
    }
    s
}

/// A scene of the given quads (the object) from scene-file text.
fn custom_scene(dir: &TempDir, quads: &[[Vec3; 4]], rest: &str) -> Scene {
    std::fs::write(dir.path("object.obj"), quads_obj(quads)).unwrap();
    let path = dir.path("scene.toml");
    let text = format!("[object]\nmesh = \"object.obj\"\n{rest}");
    std::fs::write(&path, &text).unwrap();
    Scene::from_toml_str(&text, &path).unwrap()
}

/// A wall (x in [-0.5, 0.5], y in [0, 0.5], z = 0, facing +z) on the ground.
fn wall() -> [Vec3; 4] {
    [
        Vec3::new(-0.5, 0.0, 0.0),
        Vec3::new(0.5, 0.0, 0.0),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::new(-0.5, 0.5, 0.0),
    ]
}

/// A closed box [-0.5, 0.5] x [0, h] x [-0.5, 0.5], faces counter-clockwise
/// seen from outside.
fn slab(h: f32) -> Vec<[Vec3; 4]> {
    let v = |x: f32, y: f32, z: f32| Vec3::new(x - 0.5, y * h, z - 0.5);
    vec![
        [v(0., 1., 0.), v(0., 1., 1.), v(1., 1., 1.), v(1., 1., 0.)], // top
        [v(0., 0., 0.), v(1., 0., 0.), v(1., 0., 1.), v(0., 0., 1.)], // bottom
        [v(0., 0., 1.), v(1., 0., 1.), v(1., 1., 1.), v(0., 1., 1.)], // +z
        [v(1., 0., 0.), v(0., 0., 0.), v(0., 1., 0.), v(1., 1., 0.)], // -z
        [v(1., 0., 1.), v(1., 0., 0.), v(1., 1., 0.), v(1., 1., 1.)], // +x
        [v(0., 0., 0.), v(0., 0., 1.), v(0., 1., 1.), v(0., 1., 0.)], // -x
    ]
}

/// The path tracer at the visible points of `pixels` of `f`.
fn reference_at(scene: &Scene, f: &Frame, pixels: &[usize], effect: Effect) -> Vec<Vec3> {
    use deeplight::reference::{SurfacePoint, TraceParams, TraceScene};
    let trace = TraceScene::from_scene(scene, 0.0).unwrap();
    let points: Vec<SurfacePoint> = pixels
        .iter()
        .map(|&i| SurfacePoint {
            position: f.gbuffer.position[i].truncate(),
            normal: f.gbuffer.normal[i].normalize(),
            on_object: f.id(i) == ID_OBJECT,
        })
        .collect();
    let p = TraceParams::new(512, 3);
    match effect {
        Effect::Ao => trace
            .ao(&points, scene.ao_radius, &p)
            .unwrap()
            .into_iter()
            .map(Vec3::splat)
            .collect(),
        Effect::Gi => trace.indirect(&points, &p).unwrap(),
        Effect::Sss => trace.sss(&points, &p).unwrap(),
    }
}

/// Where screen space is (nearly) exact, the passes agree with the path
/// tracer — an independent check of the units and formulas that the CPU
/// port cannot give (it shares them). A lit wall on a black ground: the
/// wall-ground corner is a heightfield seen from the camera (AO), and the
/// ground's indirect light is exactly one bounce off the wall, all of it in
/// view and inside the window (GI). A thick, uniformly lit slab of the
/// jade medium: SSSS gives R_d E_in / π there.
#[test]
fn units_agree_with_the_path_tracer_where_screen_space_is_exact() {
    let ctx = context();
    let dir = TempDir::new("ss-units");
    let mut scene = custom_scene(
        &dir,
        &[wall()],
        "albedo = [0.8, 0.8, 0.8]\n[ground]\nsize = 4.0\nalbedo = [0.0, 0.0, 0.0]\n\
         [light]\nkind = \"point\"\nposition = [0.4, 1.5, 1.2]\nintensity = [10.0, 10.0, 10.0]\n\
         [camera]\nposition = [0.0, 0.9, 1.6]\ntarget = [0.0, 0.15, 0.0]\nfov_y_deg = 40.0\n",
    );
    scene.ao_radius = 0.2;
    // (effect, size, quality, bound on |mean ratio - 1|, on the mean |difference|)
    let cases = [
        (Effect::Ao, 128, SsQuality::Paper, 0.01, 0.015),
        (Effect::Ao, 128, SsQuality::Fast, 0.03, 0.03),
        (Effect::Gi, 48, SsQuality::Paper, 0.05, 0.05),
        (Effect::Gi, 48, SsQuality::Fast, 0.2, 0.2),
    ];
    for (effect, size, quality, ratio_bound, diff_bound) in cases {
        let f = render(&ctx, &scene, (size, size), effect, quality);
        for part in [ID_GROUND, ID_OBJECT] {
            // The ground in front of the wall and the wall's lower half, away
            // from its ends.
            let pixels: Vec<usize> = (0..f.effect.len())
                .filter(|&i| {
                    let p = f.gbuffer.position[i];
                    f.id(i) == part
                        && p.x.abs() < 0.25
                        && match part {
                            ID_OBJECT => p.y < 0.25,
                            _ => p.z > 0.01 && p.z < 0.3,
                        }
                })
                .collect();
            assert!(pixels.len() > 50, "{} pixels", pixels.len());
            let r = reference_at(&scene, &f, &pixels, effect);
            let (mut ms, mut mr, mut mad) = (0.0f32, 0.0f32, 0.0f32);
            for (k, &i) in pixels.iter().enumerate() {
                ms += f.effect[i].x;
                mr += r[k].x;
                mad += (f.effect[i].x - r[k].x).abs();
            }
            let n = pixels.len() as f32;
            let what = format!(
                "{effect:?} {} on {}",
                quality.name(),
                if part == ID_OBJECT {
                    "the wall"
                } else {
                    "the ground"
                }
            );
            eprintln!(
                "{what}: {n} px, mean SS {:.4}, path tracer {:.4}, mean |diff| {:.4}",
                ms / n,
                mr / n,
                mad / n
            );
            if effect == Effect::Gi && part == ID_OBJECT {
                // A plane facing a black ground receives nothing.
                assert!(ms == 0.0 && mr == 0.0, "{what}: {ms} {mr}");
                continue;
            }
            assert!(
                (ms / mr - 1.0).abs() < ratio_bound,
                "{what}: mean ratio {}",
                ms / mr
            );
            let scale = if effect == Effect::Ao { 1.0 } else { mr / n };
            assert!(
                mad / n < diff_bound * scale,
                "{what}: mean |diff| {}",
                mad / n
            );
        }
    }
    let scene = custom_scene(
        &dir,
        &slab(0.5),
        "albedo = [0.8, 0.8, 0.8]\n[object.medium]\nsigma_a = [0.8, 0.3, 0.6]\nsigma_s = [25.0, 30.0, 25.0]\nior = 1.3\n\
         [ground]\nsize = 4.0\nalbedo = [0.5, 0.5, 0.5]\n\
         [light]\nkind = \"point\"\nposition = [0.0, 3.0, 0.0]\nintensity = [30.0, 30.0, 30.0]\n\
         [camera]\nposition = [0.0, 2.0, 1.2]\ntarget = [0.0, 0.4, 0.0]\nfov_y_deg = 40.0\n",
    );
    for quality in SsQuality::ALL {
        let f = render(&ctx, &scene, (64, 64), Effect::Sss, quality);
        // The middle of the top face.
        let pixels: Vec<usize> = (0..f.effect.len())
            .filter(|&i| {
                let p = f.gbuffer.position[i];
                f.id(i) == ID_OBJECT && p.x.abs() < 0.2 && p.z.abs() < 0.2 && p.y > 0.5 - 1e-3
            })
            .collect();
        assert!(pixels.len() > 50, "{} pixels", pixels.len());
        let r = reference_at(&scene, &f, &pixels, Effect::Sss);
        let ms = pixels.iter().map(|&i| f.effect[i].truncate()).sum::<Vec3>() / pixels.len() as f32;
        let mr = r.iter().copied().sum::<Vec3>() / pixels.len() as f32;
        let ratio = ms / mr;
        eprintln!(
            "SSS {} on the slab: mean SS {ms:.4}, path tracer {mr:.4}, ratio {ratio:.3}",
            quality.name()
        );
        // The dipole runs a few percent low against the exact transport.
        assert!(
            ratio.min_element() > 0.9 && ratio.max_element() < 1.05,
            "SSS ratio {ratio}"
        );
    }
    drop(ctx);
    assert_no_validation_errors();
}
