//! Per-pixel reference images: one camera ray through each pixel centre
//! (no jitter: per-pixel exact, comparable with the G-buffer), then the
//! effect's estimator at the visible point. Pixels that see nothing are 0.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Context as _;
use glam::Vec3;
use indicatif::ProgressBar;

use super::{Effect, ReferenceError, SamplerKind, TraceParams, TraceScene};
use crate::scene::{Camera, Scene};

/// A linear RGB float image, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

fn srgb_encode(x: f32) -> u8 {
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

impl Image {
    pub fn at(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Linear RGB float EXR, written atomically.
    pub fn write_exr(&self, path: &Path) -> anyhow::Result<()> {
        let (w, h) = (self.width as usize, self.height as usize);
        let px = &self.pixels;
        crate::util::atomic_write(path, |tmp| {
            exr::prelude::write_rgb_file(tmp, w, h, |x, y| {
                let p = px[y * w + x];
                (p.x, p.y, p.z)
            })
            .with_context(|| format!("{}: writing EXR", path.display()))
        })
    }

    /// An sRGB PNG for viewing: AO as is, other effects tone-mapped with
    /// `1 - exp(-x)` (the raster's tone map at exposure 1). Written atomically.
    pub fn write_png(&self, path: &Path, effect: Effect) -> anyhow::Result<()> {
        let rgb: Vec<u8> = self
            .pixels
            .iter()
            .flat_map(|p| {
                let q = if effect == Effect::Ao {
                    *p
                } else {
                    Vec3::ONE - (-*p).exp()
                };
                [srgb_encode(q.x), srgb_encode(q.y), srgb_encode(q.z)]
            })
            .collect();
        let img = image::RgbImage::from_raw(self.width, self.height, rgb)
            .context("image buffer does not match its size")?;
        crate::util::atomic_write(path, |tmp| {
            img.save_with_format(tmp, image::ImageFormat::Png)
                .with_context(|| format!("{}: writing PNG", path.display()))
        })
    }
}

/// What a per-pixel reference renders.
#[derive(Clone, Copy, Debug)]
pub struct RenderSettings {
    pub effect: Effect,
    pub spp: u32,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    pub sampler: SamplerKind,
    /// AO radius (world units).
    pub ao_radius: f32,
}

/// Renders `settings.effect` of a trace scene through `camera`.
/// Seeds are per pixel (`index = y * width + x`).
pub fn render_image(
    trace: &TraceScene,
    camera: &Camera,
    settings: &RenderSettings,
    cancel: Option<&AtomicBool>,
    progress: Option<&ProgressBar>,
) -> Result<Image, ReferenceError> {
    let (w, h) = (settings.width, settings.height);
    if w == 0 || h == 0 {
        return Err(ReferenceError::EmptyImage(w, h));
    }
    if settings.spp == 0 {
        return Err(ReferenceError::ZeroSamples);
    }
    trace.check_effect(settings.effect)?;
    if settings.effect == super::Effect::Ao
        && !(settings.ao_radius.is_finite() && settings.ao_radius > 0.0)
    {
        return Err(ReferenceError::BadRadius(settings.ao_radius));
    }
    let params = TraceParams {
        spp: settings.spp,
        seed: settings.seed,
        sampler: settings.sampler,
        cancel,
        progress,
    };
    let n = w as usize * h as usize;
    let pixels = trace.par_map(n, &params, |i, c| {
        let (px, py) = ((i % w as usize) as u32, (i / w as usize) as u32);
        let (o, d) = camera.primary_ray(px, py, w, h);
        let Some(s) = trace.trace(o, d, c) else {
            return Vec3::ZERO;
        };
        let item = params.item(i as u64);
        match settings.effect {
            Effect::Ao => Vec3::splat(trace.ao_at(&s, settings.ao_radius, item, c)),
            Effect::Gi => trace.indirect_at(&s, item, c),
            Effect::Sss if s.part == super::Part::Object => trace.sss_at(&s, item, c),
            Effect::Sss => Vec3::ZERO,
            Effect::Radiance => trace.radiance_at(&s, item, c),
        }
    })?;
    Ok(Image {
        width: w,
        height: h,
        pixels,
    })
}

/// Renders `effect` of `scene` at time `t` (seconds) through the scene's
/// camera, Sobol sampling, the scene's AO radius.
#[allow(clippy::too_many_arguments)]
pub fn render_reference(
    scene: &Scene,
    t: f32,
    effect: Effect,
    spp: u32,
    width: u32,
    height: u32,
    seed: u64,
    cancel: &AtomicBool,
) -> Result<Image, ReferenceError> {
    if width == 0 || height == 0 {
        return Err(ReferenceError::EmptyImage(width, height));
    }
    if spp == 0 {
        return Err(ReferenceError::ZeroSamples);
    }
    let trace = TraceScene::from_scene(scene, t)?;
    let settings = RenderSettings {
        effect,
        spp,
        width,
        height,
        seed,
        sampler: SamplerKind::Sobol,
        ao_radius: scene.ao_radius,
    };
    render_image(&trace, &scene.camera, &settings, Some(cancel), None)
}
