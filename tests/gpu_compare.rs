//! The split comparison (`view --compare`): both halves come from one
//! frame's G-buffer; left of the divider every pixel is the first method's
//! frame alone, right of it the second method's alone, bit for bit; the
//! second side's passes are timed under their own names.

mod common;

use common::*;
use deeplight::headless::{new_renderer, render_with, HeadlessFrame, HeadlessOptions};
use deeplight::net::{Effect, Variant};
use deeplight::render::compare::CompareMethod;
use deeplight::render::learned::LearnedSettings;
use deeplight::render::screen_space::SsQuality;
use deeplight::render::RenderSettings;
use deeplight::scene::Scene;

const W: u32 = 48;
const H: u32 = 32;

/// One test's devices at a time: a CI run crashed this binary once
/// (SIGSEGV, no message) while its four tests each held their own lavapipe
/// device with validation on; 15 runs since did not repeat it. The tests
/// are small, so running them in turn costs little.
static GPU: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    GPU.lock().unwrap_or_else(|e| e.into_inner())
}

fn learned(effect: Effect, variant: Variant) -> RenderSettings {
    RenderSettings {
        learned: Some(LearnedSettings {
            effect,
            variant,
            r0: 0.03,
            samples: 6000,
            sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
            sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
        }),
        ..Default::default()
    }
}

/// A W x H frame at `time` with `settings`.
fn options(settings: RenderSettings, time: f32) -> HeadlessOptions {
    HeadlessOptions {
        width: W,
        height: H,
        time,
        settings,
        camera: None,
        weights: None,
    }
}

fn render(
    scene: &Scene,
    settings: RenderSettings,
    compare: Option<(CompareMethod, u32)>,
) -> HeadlessFrame {
    let _serial = serial();
    let ctx = context();
    let options = options(settings, 0.1);
    let mut renderer = new_renderer(&ctx, scene, &options).unwrap();
    if let Some((method, split)) = compare {
        renderer.set_compare(scene, Some(method), None).unwrap();
        renderer.set_split(split);
    }
    let frame = render_with(&ctx, &mut renderer, scene, &options).unwrap();
    assert_no_validation_errors();
    frame
}

/// Pixels of `a` and `b` in columns `x0..x1` differ (HDR, exactly).
fn columns_equal(a: &HeadlessFrame, b: &HeadlessFrame, x0: u32, x1: u32) -> bool {
    (0..H).all(|y| {
        (x0..x1).all(|x| {
            let i = ((y * W + x) * 4) as usize;
            a.hdr[i..i + 4] == b.hdr[i..i + 4]
        })
    })
}

fn check_split(
    scene: &Scene,
    first: RenderSettings,
    second: RenderSettings,
    method: CompareMethod,
) {
    let split = W / 3;
    let alone = render(scene, first, None);
    let other = render(scene, second, None);
    let both = render(scene, first, Some((method, split)));
    assert!(
        columns_equal(&both, &alone, 0, split),
        "{method:?}: left of the divider is not the first method alone"
    );
    assert!(
        columns_equal(&both, &other, split, W),
        "{method:?}: right of the divider is not the second method alone"
    );
    // The comparison is visible: the two methods differ somewhere right of it.
    assert!(
        !columns_equal(&alone, &other, split, W),
        "{method:?}: the two methods give the same image; the test shows nothing"
    );
    // The first side's effect buffer is untouched by the second side.
    assert_eq!(both.effect, alone.effect, "{method:?}");
    // The divider costs the second method's passes, under their own names;
    // the effect off costs none.
    let names: Vec<&str> = both.pass_times.iter().map(|p| p.name).collect();
    let second = names.iter().filter(|n| n.starts_with("compare: ")).count();
    if method == CompareMethod::Off {
        assert_eq!(second, 0, "{names:?}");
    } else {
        assert!(second > 0, "{method:?}: no compare pass timed: {names:?}");
    }
    let first: Vec<&str> = alone.pass_times.iter().map(|p| p.name).collect();
    assert_eq!(names.len(), first.len() + second, "{names:?} vs {first:?}");
}

#[test]
fn learned_against_screen_space_splits_at_the_divider() {
    let scene = scene("default.toml");
    let ss = RenderSettings {
        screen_space: Some((Effect::Ao, SsQuality::Fast)),
        ..Default::default()
    };
    check_split(
        &scene,
        learned(Effect::Ao, Variant::Ours),
        ss,
        CompareMethod::ScreenSpace(SsQuality::Fast),
    );
}

#[test]
fn an_ablation_against_ours_and_the_effect_off_split_at_the_divider() {
    let scene = scene("default.toml");
    check_split(
        &scene,
        learned(Effect::Gi, Variant::TwoDOnly),
        learned(Effect::Gi, Variant::Ours),
        CompareMethod::Learned(Variant::Ours),
    );
    check_split(
        &scene,
        learned(Effect::Gi, Variant::Ours),
        RenderSettings::default(),
        CompareMethod::Off,
    );
}

#[test]
fn a_comparison_needs_an_effect_and_another_method() {
    let scene = scene("default.toml");
    let _serial = serial();
    let ctx = context();
    let options = options(RenderSettings::default(), 0.0);
    let mut off = new_renderer(&ctx, &scene, &options).unwrap();
    let err = off
        .set_compare(&scene, Some(CompareMethod::Off), None)
        .unwrap_err();
    assert!(err.to_string().contains("needs an effect"), "{err}");
    let options = HeadlessOptions {
        settings: learned(Effect::Ao, Variant::Ours),
        ..options
    };
    let mut ours = new_renderer(&ctx, &scene, &options).unwrap();
    let err = ours
        .set_compare(&scene, Some(CompareMethod::Learned(Variant::Ours)), None)
        .unwrap_err();
    assert!(err.to_string().contains("already shown"), "{err}");
    assert_no_validation_errors();
}

/// The reference side shows exactly the host pixels it is given: the first
/// method's own effect buffer uploaded as the "reference", over the whole
/// frame (divider at 0), reproduces the first method's frame bit for bit.
#[test]
fn an_uploaded_reference_is_shaded_like_the_effect_buffer() {
    let scene = scene("default.toml");
    let settings = learned(Effect::Gi, Variant::Ours);
    let alone = render(&scene, settings, None);
    let _serial = serial();
    let ctx = context();
    let options = options(settings, 0.1);
    let mut renderer = new_renderer(&ctx, &scene, &options).unwrap();
    renderer
        .set_compare(&scene, Some(CompareMethod::Reference), None)
        .unwrap();
    renderer.set_split(0);
    // Wrong size: a clear error.
    let err = renderer.set_compare_effect(&[0.0; 12]).unwrap_err();
    assert!(err.to_string().contains("48x32"), "{err}");
    renderer.set_compare_effect(&alone.effect).unwrap();
    let frame = render_with(&ctx, &mut renderer, &scene, &options).unwrap();
    assert!(columns_equal(&frame, &alone, 0, W));
    // Zeros instead: the frame changes (the upload is what is shown).
    renderer
        .set_compare_effect(&vec![0.0; alone.effect.len()])
        .unwrap();
    let zero = render_with(&ctx, &mut renderer, &scene, &options).unwrap();
    assert!(!columns_equal(&zero, &alone, 0, W));
    assert_no_validation_errors();
}
