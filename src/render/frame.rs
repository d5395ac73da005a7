//! The renderer: it owns the passes, their shared images and the per-frame
//! uniforms, and records one frame's passes in order through a
//! [`FrameGraph`] (src/graph), which places the barriers between them, the
//! GPU timestamps and the NaN/Inf check from each pass's declarations.
//!
//! Order: shadow maps -> g-buffer -> [learned shading: point cloud -> point
//! hierarchy -> light at points -> f3D -> f2D, or a screen-space pass]
//! (-> the second side of a split comparison) -> composite. The learned
//! passes run only when an effect is on.

use super::compare::{CompareMethod, Comparison, COMPARE_ALIASES};
use super::composite::{new_effect_image, CompositeArgs, CompositePass};
use super::gbuffer::{GBuffer, GBufferArgs, GBufferPass};
use super::learned::{LearnedSettings, LearnedShading};
use super::lights::{raster_lights, shadow_views, RasterLight};
use super::scene_geometry::SceneGeometry;
use super::screen_space::{ScreenSpacePass, SsArgs, SsQuality};
use super::shadow_map::{ShadowArgs, ShadowMapPass};
use super::transfer::CopyPass;
use super::uniforms::{
    FrameUniforms, ViewMode, EFFECT_AO, EFFECT_GI, EFFECT_OFF, EFFECT_SSS, MAX_LIGHTS,
};
use crate::core::Effect;
use crate::gpu::{Buffer, Context, GpuError, GpuResult, GpuTimer, Image, PassTime};
use crate::graph::{FiniteCheckPass, FrameGraph, Pass};
use crate::scene::{Camera, Scene};
use ash::vk;
use glam::{UVec4, Vec4};
use gpu_allocator::MemoryLocation;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The images of a recorded frame that passes after it read (all GENERAL).
pub struct FrameImages<'a> {
    /// Tone-mapped display colour (RGBA8).
    pub ldr: &'a Image,
    /// Linear radiance (RGBA32F).
    pub hdr: &'a Image,
    /// The effect buffer (RGBA32F).
    pub effect: &'a Image,
    /// World position + object id (RGBA32F).
    pub position: &'a Image,
}

/// A pass that runs after the frame's own and reads its images
/// ([`Renderer::record_with`]).
pub trait OutputPass: for<'a> Pass<FrameImages<'a>> {}

impl<T: for<'a> Pass<FrameImages<'a>> + ?Sized> OutputPass for T {}

/// Knobs of the raster frame.
#[derive(Debug, Clone, Copy)]
pub struct RenderSettings {
    pub view_mode: ViewMode,
    pub exposure: f32,
    pub shadow_map_size: u32,
    /// The learned effect and its knobs; None: direct light only.
    pub learned: Option<LearnedSettings>,
    /// Ambient irradiance (W/m², grey) that the AO effect scales.
    pub ambient: f32,
    /// Multiplies the intensity of every light (the viewer's light control).
    pub light_gain: f32,
    /// A screen-space baseline instead of the learned effect (one of the
    /// two at most).
    pub screen_space: Option<(Effect, SsQuality)>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            view_mode: ViewMode::Lit,
            exposure: 1.0,
            shadow_map_size: 1024,
            learned: None,
            ambient: 0.5,
            light_gain: 1.0,
            screen_space: None,
        }
    }
}

pub struct Renderer {
    ctx: Arc<Context>,
    // Drop order: passes before the buffers they reference.
    /// A second method right of a divider (split comparison).
    compare: Option<Comparison>,
    /// The first pixel column the comparison shows.
    split: u32,
    learned: Option<LearnedShading>,
    screen_space: Option<ScreenSpacePass>,
    /// A weights file that replaces the shipped one of the effect/method.
    weights_override: Option<PathBuf>,
    composite: CompositePass,
    gbuffer: GBufferPass,
    shadow: ShadowMapPass,
    geometry: SceneGeometry,
    uniforms: Buffer,
    timer: GpuTimer,
    lights: Vec<RasterLight>,
    /// Skip f3D and its inputs while nothing they see changes.
    reuse_latents: bool,
    finite_check: Option<FiniteCheckPass>,
    pub settings: RenderSettings,
}

/// `DEEPLIGHT_CHECK_FINITE=1`: every renderer runs the NaN/Inf check.
pub fn finite_check_requested() -> bool {
    std::env::var("DEEPLIGHT_CHECK_FINITE").is_ok_and(|v| v == "1")
}

impl Renderer {
    pub fn new(
        ctx: &Arc<Context>,
        scene: &Scene,
        width: u32,
        height: u32,
        settings: RenderSettings,
    ) -> GpuResult<Renderer> {
        validate_extent(width, height)?;
        let lights = raster_lights(scene);
        if lights.len() > MAX_LIGHTS {
            return Err(GpuError::Other(format!(
                "{} lights; at most {MAX_LIGHTS} are supported",
                lights.len()
            )));
        }
        let uniforms = Buffer::new(
            ctx,
            "frame uniforms",
            std::mem::size_of::<FrameUniforms>() as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            MemoryLocation::CpuToGpu,
        )?;
        let geometry = SceneGeometry::new(ctx, scene)?;
        let (views, _) = shadow_views(&lights, scene.bounds_at(0.0));
        let shadow = ShadowMapPass::create(ctx, settings.shadow_map_size, views.len() as u32)?;
        let gbuffer = GBufferPass::create(ctx, &uniforms, width, height)?;
        let composite = CompositePass::create(ctx, &uniforms, &gbuffer.targets, &shadow)?;
        // A split comparison runs some passes twice.
        let timer = GpuTimer::new(ctx, 32)?;
        let mut renderer = Renderer {
            compare: None,
            split: width / 2,
            learned: None,
            screen_space: None,
            weights_override: None,
            ctx: ctx.clone(),
            composite,
            gbuffer,
            shadow,
            geometry,
            uniforms,
            timer,
            lights,
            reuse_latents: true,
            finite_check: None,
            settings,
        };
        renderer.learned = match settings.learned {
            Some(l) => Some(renderer.new_learned(scene, &renderer.composite.effect, l, None)?),
            None => None,
        };
        renderer.set_finite_check(finite_check_requested())?;
        renderer.set_screen_space(scene, settings.screen_space)?;
        Ok(renderer)
    }

    /// Learned passes over this renderer's geometry, shadow maps and
    /// g-buffer, writing `effect`.
    fn new_learned(
        &self,
        scene: &Scene,
        effect: &crate::gpu::Image,
        settings: LearnedSettings,
        weights: Option<&Path>,
    ) -> GpuResult<LearnedShading> {
        LearnedShading::create(
            &self.ctx,
            scene,
            &self.geometry,
            &self.uniforms,
            &self.shadow,
            &self.gbuffer.targets,
            effect,
            settings,
            weights,
        )
    }

    /// The screen-space pass of `effect` over this renderer's shadow maps
    /// and g-buffer, writing `effect_image`.
    fn new_screen_space(
        &self,
        scene: &Scene,
        effect_image: &crate::gpu::Image,
        effect: Effect,
        quality: SsQuality,
    ) -> GpuResult<ScreenSpacePass> {
        ScreenSpacePass::create(
            &self.ctx,
            &self.uniforms,
            &self.gbuffer.targets,
            &self.shadow,
            effect_image,
            effect,
            scene.ao_radius,
            quality,
        )
    }

    /// Turns the NaN/Inf check of every later frame on or off (read the
    /// result with [`Renderer::check_finite`] once a frame has retired).
    pub fn set_finite_check(&mut self, on: bool) -> GpuResult<()> {
        match (on, self.finite_check.is_some()) {
            (true, false) => self.finite_check = Some(FiniteCheckPass::create(&self.ctx)?),
            (false, true) => self.finite_check = None,
            _ => {}
        }
        Ok(())
    }

    /// The NaN/Inf count per checked resource of the last retired frame
    /// (None when the check is off).
    pub fn finite_counts(&self) -> Option<GpuResult<Vec<(String, u32)>>> {
        self.finite_check.as_ref().map(|c| c.counts())
    }

    /// An error naming the resources with NaN/Inf values in the last
    /// retired frame; Ok when the check is off.
    pub fn check_finite(&self) -> GpuResult<()> {
        match &self.finite_check {
            Some(c) => c.report(),
            None => Ok(()),
        }
    }

    /// With `on` (the default), a frame whose f3D inputs equal the last
    /// frame's re-uses the latent codes and runs only f2D of the learned
    /// passes. Off: every pass runs every frame (benchmarks of f3D).
    pub fn set_latent_reuse(&mut self, on: bool) {
        self.reuse_latents = on;
        if let (false, Some(l)) = (on, &mut self.learned) {
            l.invalidate();
        }
    }

    /// Whether the last recorded frame re-used the latent codes.
    pub fn latents_reused(&self) -> bool {
        self.learned.as_ref().is_some_and(|l| l.latents_reused())
    }

    /// Switches the screen-space baseline (the caller makes sure the GPU no
    /// longer uses the old one).
    pub fn set_screen_space(
        &mut self,
        scene: &Scene,
        screen_space: Option<(Effect, SsQuality)>,
    ) -> GpuResult<()> {
        if screen_space.is_some() && self.learned.is_some() {
            return Err(GpuError::Other(
                "a screen-space method and a learned effect cannot run together".into(),
            ));
        }
        let same = match (&self.screen_space, screen_space) {
            (Some(cur), Some((e, q))) => cur.effect == e && cur.quality == q,
            (None, None) => true,
            _ => false,
        };
        if !same {
            self.screen_space = None;
            if let Some((effect, quality)) = screen_space {
                if effect == Effect::Sss && scene.material.medium.is_none() {
                    return Err(GpuError::Other(
                        "the SSS effect needs a scene whose object has a medium ([object.medium] in the scene file, docs/scene-format.md)".into(),
                    ));
                }
                let pass = self.new_screen_space(scene, &self.composite.effect, effect, quality)?;
                self.screen_space = Some(pass);
            }
        }
        self.settings.screen_space = screen_space;
        Ok(())
    }

    pub fn extent(&self) -> vk::Extent2D {
        self.composite.hdr.extent
    }

    /// Recreates the size-dependent targets. The caller makes sure the GPU
    /// no longer uses them (the previous frame has retired).
    pub fn resize(&mut self, width: u32, height: u32) -> GpuResult<()> {
        validate_extent(width, height)?;
        let gbuffer = GBufferPass::create(&self.ctx, &self.uniforms, width, height)?;
        let composite =
            CompositePass::create(&self.ctx, &self.uniforms, &gbuffer.targets, &self.shadow)?;
        self.composite = composite;
        self.gbuffer = gbuffer;
        if let Some(l) = &mut self.learned {
            l.resize(&self.gbuffer.targets, &self.composite.effect)?;
        }
        if let Some(ss) = &mut self.screen_space {
            ss.resize(&self.gbuffer.targets, &self.composite.effect)?;
        }
        if let Some(c) = &mut self.compare {
            c.effect = new_effect_image(
                &self.ctx,
                "compare: effect buffer",
                self.composite.hdr.extent,
            )?;
            // Host pixels of the old size no longer fit.
            c.upload = None;
            c.pending = false;
            if let Some(l) = &mut c.learned {
                l.resize(&self.gbuffer.targets, &c.effect)?;
            }
            if let Some(ss) = &mut c.screen_space {
                ss.resize(&self.gbuffer.targets, &c.effect)?;
            }
            self.composite.bind_compare(Some(&c.effect));
        }
        self.split = self.split.min(width);
        Ok(())
    }

    /// [`Self::resize`], but a size over the GPU memory budget keeps the
    /// renderer at its current size (the caller scales the image to its
    /// target) and returns the budget error as `Ok(Some(error))`. Other
    /// errors, or one restoring the current size, are returned as errors.
    ///
    /// It goes through a tiny size, so that the old targets are freed
    /// before the new ones are made: the peak is the larger of the two sizes'
    /// targets, not their sum, and the current size, which fitted, fits again.
    pub fn resize_or_keep(&mut self, width: u32, height: u32) -> GpuResult<Option<GpuError>> {
        const STEP: u32 = 16;
        let current = self.extent();
        if (width, height) == (current.width, current.height) {
            return Ok(None);
        }
        self.resize(STEP, STEP)?;
        match self.resize(width, height) {
            Ok(()) => Ok(None),
            Err(e @ GpuError::OutOfMemory { .. }) => {
                // The failed resize may have replaced some targets already.
                self.resize(STEP, STEP)?;
                self.resize(current.width, current.height)?;
                Ok(Some(e))
            }
            Err(e) => Err(e),
        }
    }

    /// Switches the learned effect, method, sample count or r0. A change of
    /// anything but r0 rebuilds the learned passes: the caller makes sure the
    /// GPU no longer uses them (the previous frame has retired).
    pub fn set_learned(
        &mut self,
        scene: &Scene,
        learned: Option<LearnedSettings>,
        weights: Option<&Path>,
    ) -> GpuResult<()> {
        if learned.is_some() && self.screen_space.is_some() {
            return Err(GpuError::Other(
                "a learned effect and a screen-space method cannot run together".into(),
            ));
        }
        let same_passes = match (&self.learned, learned) {
            (Some(cur), Some(new)) => {
                cur.settings.effect == new.effect
                    && cur.settings.variant == new.variant
                    && cur.settings.samples == new.samples
                    && cur.settings.sample_seed == new.sample_seed
                    && cur.settings.sample_sets == new.sample_sets
                    && self.weights_override.as_deref() == weights
            }
            (None, None) => true,
            _ => false,
        };
        if same_passes {
            if let (Some(cur), Some(new)) = (&mut self.learned, learned) {
                cur.settings.r0 = new.r0;
            }
        } else {
            self.learned = None;
            self.learned = match learned {
                Some(l) => Some(self.new_learned(scene, &self.composite.effect, l, weights)?),
                None => None,
            };
            self.weights_override = weights.map(Path::to_path_buf);
        }
        self.settings.learned = learned;
        Ok(())
    }

    /// Shows `method` right of the divider ([`Renderer::set_split`]) for the
    /// effect the renderer shows, or no comparison. Call it after every
    /// switch of the effect or method (it rebuilds the second side when the
    /// effect changed); the caller makes sure the GPU no longer uses the
    /// old passes (the previous frame has retired).
    pub fn set_compare(
        &mut self,
        scene: &Scene,
        method: Option<CompareMethod>,
        weights: Option<&Path>,
    ) -> GpuResult<()> {
        let first = match (&self.learned, &self.screen_space) {
            (Some(l), _) => Some((l.settings.effect, Some(l.settings), None)),
            (None, Some(ss)) => Some((ss.effect, None, Some(ss.quality))),
            (None, None) => None,
        };
        let Some(method) = method else {
            self.compare = None;
            self.composite.bind_compare(None);
            return Ok(());
        };
        let Some((effect, first_learned, first_ss)) = first else {
            return Err(GpuError::Other(
                "a comparison needs an effect on (--effect ao|gi|sss)".into(),
            ));
        };
        let same = match method {
            CompareMethod::Off | CompareMethod::Reference => false,
            CompareMethod::Learned(v) => first_learned.is_some_and(|l| l.variant == v),
            CompareMethod::ScreenSpace(q) => first_ss == Some(q),
        };
        if same {
            return Err(GpuError::Other(format!(
                "--compare {}: the method already shown; compare with another one",
                method.label()
            )));
        }
        let settings = first_learned.unwrap_or(LearnedSettings {
            effect,
            variant: crate::core::Variant::Ours,
            r0: LearnedSettings::DEFAULT_R0,
            samples: LearnedSettings::DEFAULT_SAMPLES,
            sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
            sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
        });
        let unchanged = self.compare.as_ref().is_some_and(|c| {
            c.method == method
                && c.learned.as_ref().is_none_or(|l| {
                    l.settings.effect == effect
                        && l.settings.samples == settings.samples
                        && l.settings.sample_seed == settings.sample_seed
                        && l.settings.sample_sets == settings.sample_sets
                })
                && c.screen_space.as_ref().is_none_or(|ss| ss.effect == effect)
        });
        if unchanged {
            return Ok(());
        }
        self.compare = None;
        self.composite.bind_compare(None);
        let image = new_effect_image(&self.ctx, "compare: effect buffer", self.extent())?;
        let mut c = Comparison {
            learned: None,
            screen_space: None,
            effect: image,
            upload: None,
            pending: false,
            method,
        };
        match method {
            CompareMethod::Off | CompareMethod::Reference => {}
            CompareMethod::Learned(variant) => {
                let settings = LearnedSettings {
                    variant,
                    ..settings
                };
                c.learned = Some(self.new_learned(scene, &c.effect, settings, weights)?)
            }
            CompareMethod::ScreenSpace(quality) => {
                c.screen_space = Some(self.new_screen_space(scene, &c.effect, effect, quality)?)
            }
        }
        self.composite.bind_compare(Some(&c.effect));
        self.compare = Some(c);
        Ok(())
    }

    /// Replaces the comparison's effect buffer with host pixels (RGBA32F,
    /// row 0 at the top, the renderer's size; the reference's units) from
    /// the next recorded frame on. The caller makes sure the previous frame
    /// has retired.
    pub fn set_compare_effect(&mut self, rgba: &[f32]) -> GpuResult<()> {
        let extent = self.extent();
        let c = self
            .compare
            .as_mut()
            .ok_or_else(|| GpuError::Other("set_compare_effect: no comparison is on".into()))?;
        let len = extent.width as usize * extent.height as usize * 4;
        if rgba.len() != len {
            return Err(GpuError::Other(format!(
                "set_compare_effect: {} floats for a {}x{} effect buffer ({len})",
                rgba.len(),
                extent.width,
                extent.height
            )));
        }
        if c.upload.is_none() {
            c.upload = Some(Buffer::new(
                &self.ctx,
                "compare: effect upload",
                (len * 4) as u64,
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
            )?);
        }
        c.upload.as_mut().expect("made above").write(0, rgba)?;
        c.pending = true;
        Ok(())
    }

    /// The method right of the divider, if any.
    pub fn compare_method(&self) -> Option<CompareMethod> {
        self.compare.as_ref().map(|c| c.method)
    }

    /// The second side's effect buffer (while comparing).
    pub fn compare_effect(&self) -> Option<&crate::gpu::Image> {
        self.compare.as_ref().map(|c| &c.effect)
    }

    /// The first pixel column of the comparison (the divider's position).
    pub fn set_split(&mut self, column: u32) {
        self.split = column.min(self.extent().width);
    }

    /// The learned passes, when an effect is on.
    pub fn learned(&self) -> Option<&LearnedShading> {
        self.learned.as_ref()
    }

    /// The effect buffer (RGBA32F; rgb in the effect's reference units).
    pub fn effect(&self) -> &crate::gpu::Image {
        &self.composite.effect
    }

    /// Updates the frame's geometry and uniforms for time `t` seen by
    /// `camera`, then records every pass into `cmd`. The outputs end in
    /// GENERAL layout, visible to every later command and the host.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        scene: &Scene,
        t: f32,
        camera: &Camera,
    ) -> GpuResult<()> {
        self.record_with(cmd, scene, t, camera, &mut [])
    }

    /// [`Self::record`], then `outputs` (passes that read the frame's
    /// images: readbacks, the viewer's presentation) through the same graph.
    pub fn record_with(
        &mut self,
        cmd: vk::CommandBuffer,
        scene: &Scene,
        t: f32,
        camera: &Camera,
        outputs: &mut [&mut dyn OutputPass],
    ) -> GpuResult<()> {
        let geometry = scene.geometry_at(t);
        self.geometry.update(&geometry)?;
        let object_bounds = crate::scene::animation::aabb(&geometry.object.positions);
        let bounds = scene.bounds_around(object_bounds);
        let (views, ranges) = shadow_views(&self.lights, bounds);
        let extent = self.extent();
        let aspect = extent.width as f32 / extent.height as f32;
        let (near, far) = clip_range(camera, bounds);
        let view_proj = camera.proj(aspect, near, far) * camera.view();

        let mut u = FrameUniforms::zeroed();
        u.view_proj = view_proj;
        u.inv_view_proj = view_proj.inverse();
        u.camera_position = camera.position.extend(1.0);
        for (i, light) in self.lights.iter().enumerate() {
            let (pos, intensity) = light.uniform();
            u.light_position[i] = pos;
            u.light_intensity[i] = (intensity * self.settings.light_gain).extend(0.0);
            u.light_shadow[i] = UVec4::new(ranges[i].0, ranges[i].1, 0, 0);
        }
        for (i, v) in views.iter().enumerate() {
            u.shadow_view_proj[i] = *v;
        }
        u.object_albedo = scene.material.albedo.extend(1.0);
        u.ground_albedo = scene.ground.albedo.extend(1.0);
        u.counts = UVec4::new(
            self.lights.len() as u32,
            self.settings.view_mode as u32,
            extent.width,
            extent.height,
        );
        // Normal offset against shadow acne: about two shadow-map texels of
        // the scene's extent.
        let texel = (bounds.1 - bounds.0).length() / self.shadow.depth.extent.width as f32;
        u.params = Vec4::new(self.settings.exposure, 2.0 * texel, t, 0.0);
        let shown = match (&self.learned, &self.screen_space) {
            (Some(l), _) => Some(l.settings.effect),
            (None, Some(ss)) => Some(ss.effect),
            (None, None) => None,
        };
        let effect = match shown {
            None => EFFECT_OFF,
            Some(Effect::Ao) => EFFECT_AO,
            Some(Effect::Gi) => EFFECT_GI,
            Some(Effect::Sss) => EFFECT_SSS,
        };
        let (compare_effect, split) = match &self.compare {
            Some(c) if c.method == CompareMethod::Off => (EFFECT_OFF, self.split),
            Some(_) => (effect, self.split),
            None => (EFFECT_OFF, u32::MAX),
        };
        u.shading = UVec4::new(effect, compare_effect, split, 0);
        u.ambient = Vec4::new(
            self.settings.ambient,
            self.settings.ambient,
            self.settings.ambient,
            0.0,
        );
        self.uniforms.write(0, std::slice::from_ref(&u))?;

        let mut graph = FrameGraph::begin(&self.ctx, cmd, Some(&mut self.timer));
        let shadow_args = ShadowArgs {
            geometry: &self.geometry,
            views: &views,
        };
        graph.run(cmd, &mut self.shadow, &shadow_args);
        let gbuffer_args = GBufferArgs {
            geometry: &self.geometry,
            object_albedo: scene.material.albedo,
            ground_albedo: scene.ground.albedo,
        };
        graph.run(cmd, &mut self.gbuffer, &gbuffer_args);
        let inputs = self
            .reuse_latents
            .then(|| f3d_inputs(&u, scene, t, self.settings.ambient));
        let shadow = &self.shadow.depth;
        let gbuffer = &self.gbuffer.targets;
        record_method(
            &mut graph,
            cmd,
            scene,
            (shadow, gbuffer, &self.composite.effect),
            (self.learned.as_mut(), self.screen_space.as_mut()),
            inputs.clone(),
            object_bounds,
        );
        if let Some(c) = &mut self.compare {
            if let (true, Some(upload)) = (c.pending, &c.upload) {
                // The viewer's live reference on the second side.
                let mut pass = CopyPass::Upload {
                    name: "compare: upload",
                    device: &self.ctx.device,
                    src: upload,
                    dst: &c.effect,
                };
                graph.run(cmd, &mut pass, &());
                c.pending = false;
            }
            // The same r0 on both sides of the divider.
            if let (Some(l), Some(first)) = (&mut c.learned, &self.learned) {
                l.settings.r0 = first.settings.r0;
            }
            graph.set_second_side(Some(&COMPARE_ALIASES));
            record_method(
                &mut graph,
                cmd,
                scene,
                (shadow, gbuffer, &c.effect),
                (c.learned.as_mut(), c.screen_space.as_mut()),
                inputs,
                object_bounds,
            );
            graph.set_second_side(None);
        }
        let composite_args = CompositeArgs {
            gbuffer,
            shadow,
            compare: self.compare.as_ref().map(|c| &c.effect),
        };
        graph.run(cmd, &mut self.composite, &composite_args);
        if let Some(check) = &mut self.finite_check {
            let checks = graph.checks();
            check.prepare(&checks)?;
            graph.run(cmd, check, &checks);
        }
        let images = FrameImages {
            ldr: &self.composite.ldr,
            hdr: &self.composite.hdr,
            effect: &self.composite.effect,
            position: &self.gbuffer.targets.position,
        };
        for pass in outputs.iter_mut() {
            graph.run(cmd, &mut **pass, &images);
        }
        graph.finish(cmd);
        Ok(())
    }

    /// Tone-mapped display image (RGBA8, sRGB-encoded values).
    pub fn ldr(&self) -> &crate::gpu::Image {
        &self.composite.ldr
    }

    /// Linear radiance (RGBA32F).
    pub fn hdr(&self) -> &crate::gpu::Image {
        &self.composite.hdr
    }

    /// World position + object id per pixel (RGBA32F).
    pub fn gbuffer_position(&self) -> &crate::gpu::Image {
        &self.gbuffer.targets.position
    }

    /// Unit normal facing the camera per pixel (RGBA16F).
    pub fn gbuffer_normal(&self) -> &crate::gpu::Image {
        &self.gbuffer.targets.normal
    }

    /// GPU time of each pass of the last completed frame.
    pub fn pass_times(&self) -> Vec<PassTime> {
        self.timer.results()
    }

    pub fn triangle_count(&self) -> u32 {
        self.geometry.triangle_count()
    }
}

use bytemuck::Zeroable;

/// Records one method's passes (learned or screen space) into `effect`,
/// after this frame's shadow maps and g-buffer.
fn record_method(
    graph: &mut FrameGraph<'_>,
    cmd: vk::CommandBuffer,
    scene: &Scene,
    (shadow, gbuffer, effect): (&Image, &GBuffer, &Image),
    (learned, screen_space): (Option<&mut LearnedShading>, Option<&mut ScreenSpacePass>),
    inputs: Option<Vec<u32>>,
    object_bounds: Option<(glam::Vec3, glam::Vec3)>,
) {
    if let Some(l) = learned {
        l.record(
            graph,
            cmd,
            scene,
            shadow,
            gbuffer,
            effect,
            inputs,
            object_bounds,
        );
    }
    if let Some(ss) = screen_space {
        let args = SsArgs {
            gbuffer,
            shadow,
            effect,
            medium: scene.material.medium.as_ref(),
        };
        graph.run(cmd, ss, &args);
    }
}

fn validate_extent(width: u32, height: u32) -> GpuResult<()> {
    const MAX: u32 = 8192;
    if width == 0 || height == 0 || width > MAX || height > MAX {
        return Err(GpuError::Other(format!(
            "image size {width}x{height} is out of range (1x1 to {MAX}x{MAX})"
        )));
    }
    Ok(())
}

/// What the point cloud, the hierarchy, the light at points and f3D of a
/// frame depend on besides r0 and the learned passes' own settings (a
/// change of those rebuilds the passes): the lights, their shadow views,
/// the materials, and the time when the object is animated. Not the camera.
fn f3d_inputs(u: &FrameUniforms, scene: &Scene, t: f32, ambient: f32) -> Vec<u32> {
    let mut key: Vec<u32> = Vec::new();
    let mut push = |bytes: &[u8]| {
        key.extend(bytes.chunks(4).map(|c| {
            let mut w = [0u8; 4];
            w[..c.len()].copy_from_slice(c);
            u32::from_le_bytes(w)
        }))
    };
    push(bytemuck::bytes_of(&u.light_position));
    push(bytemuck::bytes_of(&u.light_intensity));
    push(bytemuck::bytes_of(&u.light_shadow));
    push(bytemuck::bytes_of(&u.shadow_view_proj));
    push(bytemuck::bytes_of(&u.object_albedo));
    push(bytemuck::bytes_of(&u.ground_albedo));
    push(bytemuck::bytes_of(&u.counts.x));
    push(bytemuck::bytes_of(&u.params.y));
    push(bytemuck::bytes_of(&ambient));
    if let Some(m) = scene.material.medium {
        push(bytemuck::bytes_of(&[m.sigma_a, m.sigma_s]));
        push(bytemuck::bytes_of(&m.ior));
    }
    // Any change of time may move an animated object; a static one does
    // not move (the lights are static in the scene format).
    let time = if scene.is_animated() { t } else { 0.0 };
    push(bytemuck::bytes_of(&time));
    key
}

/// Near/far planes that enclose the scene bounds as seen from the camera.
pub fn clip_range(camera: &Camera, bounds: (glam::Vec3, glam::Vec3)) -> (f32, f32) {
    let center = (bounds.0 + bounds.1) * 0.5;
    let radius = (bounds.1 - bounds.0).length() * 0.5;
    let dist = camera.position.distance(center);
    let far = (dist + radius) * 1.1 + 0.1;
    let near = (far * 1e-4).max(1e-3);
    (near, far)
}
