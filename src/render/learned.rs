//! Learned shading: the paper's per-frame path as one renderer feature that
//! adds its named passes to the frame — point cloud (the fixed samples on
//! the animated mesh) -> point hierarchy (Poisson-disk levels and hash grids)
//! -> light at points (direct light, light scale, inputs) -> f3D (MC-conv
//! encoder-decoder) -> f2D (the per-pixel gather) into the effect buffer,
//! which the composite shades with.

use super::bounce_far_field::{BounceArgs, BounceFarFieldPass};
use super::composite::new_effect_image;
use super::gbuffer::GBuffer;
use super::network::{NetworkFrame, NetworkPass, QueryMedium};
use super::point_cloud::{min_r0, rest_cloud, sampled_areas, scene_samples, PointCloudPass};
use super::point_hierarchy::{PointHierarchyPass, Refresh, Select};
use super::point_layouts::{SurfaceSample, PART_OBJECT};
use super::point_levels::{SetCounts, POINT_SETS};
use super::point_light::{LightArgs, PointLightPass};
use super::sample_set_mean::{MeanArgs, SampleSetMeanPass};
use super::scene_geometry::SceneGeometry;
use super::shadow_map::ShadowMapPass;
use super::transfer::CopyPass;
use crate::core::far_field::{BounceGrid, BOUNCE_TEXELS};
use crate::core::sample_sets::{check_sample_sets, set_seed};
use crate::core::{weights_file, Effect, FarField, NetConfig, Variant};
use crate::gpu::{Buffer, Context, GpuError, GpuResult, Image};
use crate::graph::FrameGraph;
use crate::points::occlusion::sample_area;
use crate::scene::Scene;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Seed of the fixed surface samples (the same points every run).
pub const SAMPLE_SEED: u64 = 7;

/// What the learned passes compute.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedSettings {
    pub effect: Effect,
    pub variant: Variant,
    /// Poisson radius of L0 (world units of the unit-size scene).
    pub r0: f32,
    /// Fixed surface samples of the scene (object and ground patch).
    pub samples: u32,
    /// Seed of those samples: another seed is another sample set of the
    /// same density (the learned output's sample-set variance).
    pub sample_seed: u64,
    /// Sample sets per frame (1..=`MAX_SAMPLE_SETS`; seeds `sample_seed`,
    /// `sample_seed + 1`, ...): the frame shows the mean of their outputs,
    /// for that many times the learned passes' time and memory.
    pub sample_sets: u32,
}

impl LearnedSettings {
    pub const R0_RANGE: (f32, f32) = (0.005, 0.05);
    pub const DEFAULT_R0: f32 = 0.03;
    pub const DEFAULT_SAMPLES: u32 = 20_000;
    pub const DEFAULT_SAMPLE_SEED: u64 = SAMPLE_SEED;
    pub const DEFAULT_SAMPLE_SETS: u32 = 1;
}

/// How many of `samples` lie on the object: they come first, the ground's
/// after them (`scene_samples`), which the occlusion input relies on.
fn object_samples(samples: &[SurfaceSample]) -> u32 {
    let n = samples.iter().take_while(|s| s.part == PART_OBJECT).count();
    debug_assert!(samples[n..].iter().all(|s| s.part != PART_OBJECT));
    n as u32
}

/// The shipped weights file of an effect and variant.
pub fn weights_path(effect: Effect, variant: Variant) -> PathBuf {
    let dir = match std::env::var_os("DEEPLIGHT_ASSETS") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets")),
    };
    let name = match variant {
        Variant::Ours => format!("{}.safetensors", effect.name()),
        v => format!("{}-{}.safetensors", effect.name(), v.name()),
    };
    dir.join("weights").join(name)
}

/// One set of fixed samples and the passes that run on it.
struct SampleSet {
    // Drop order: the far field writes the network's grid; the network
    // reads the others' buffers and writes `output`.
    bounce: Option<BounceFarFieldPass>,
    network: NetworkPass,
    light: PointLightPass,
    hierarchy: PointHierarchyPass,
    point_cloud: PointCloudPass,
    /// The samples on the rest pose, where the levels are selected.
    rest_cloud: Buffer,
    /// The r0 (bits) of the current selection of L0..L3; None: select at
    /// the next frame. The selection is kept while the object deforms and
    /// redone only when r0 changes (a new sample set or object makes a new
    /// `LearnedShading`).
    selected: Option<u32>,
    /// Host copy of the point-set counts, written at the end of each frame.
    counts_readback: Buffer,
    /// This set's own effect image (None for the first set, which writes
    /// the frame's effect buffer).
    output: Option<Image>,
    /// The area each sample stands for (the occlusion input's disks).
    sample_area: f32,
    /// The samples on the object (the first ones; the ground's follow).
    object_samples: u32,
}

pub struct LearnedShading {
    /// Folds the further sets into the effect buffer (None with one set).
    /// First: it reads the sets' images.
    mean: Option<SampleSetMeanPass>,
    /// `settings.sample_sets` sets, seeds `sample_seed`, `sample_seed + 1`, ...
    sets: Vec<SampleSet>,
    config: NetConfig,
    /// What f3D and its inputs saw in the last recorded frame (see
    /// [`LearnedShading::record`]).
    last_inputs: Option<Vec<u32>>,
    reused: bool,
    /// The smallest r0 the fixed samples support ([`min_r0`]).
    min_r0: f32,
    pub settings: LearnedSettings,
    pub weights_file: PathBuf,
    ctx: Arc<Context>,
}

impl LearnedShading {
    pub const PASSES: [&'static str; 8] = [
        PointCloudPass::NAME,
        PointHierarchyPass::SELECT_NAME,
        PointHierarchyPass::NAME,
        PointLightPass::NAME,
        BounceFarFieldPass::NAME,
        "f3D",
        "f2D",
        SampleSetMeanPass::NAME,
    ];

    #[allow(clippy::too_many_arguments)]
    pub fn create(
        ctx: &Arc<Context>,
        scene: &Scene,
        geometry: &SceneGeometry,
        uniforms: &Buffer,
        shadow: &ShadowMapPass,
        gbuffer: &GBuffer,
        effect: &Image,
        settings: LearnedSettings,
        weights_file: Option<&Path>,
    ) -> GpuResult<LearnedShading> {
        if settings.effect == Effect::Sss && scene.material.medium.is_none() {
            return Err(GpuError::Other(
                "the SSS effect needs a scene whose object has a medium ([object.medium] in the scene file, docs/scene-format.md)".into(),
            ));
        }
        check_sample_sets(settings.sample_sets).map_err(GpuError::Other)?;
        let path = weights_file
            .map(Path::to_path_buf)
            .unwrap_or_else(|| weights_path(settings.effect, settings.variant));
        let loaded = weights_file::load(&path, Some((settings.effect, settings.variant)))
            .map_err(|e| GpuError::Other(format!("{e:#}")))?;
        // The ground patch the weights were trained on (with instance norm
        // and a far field: the object's footprint and the far field's reach).
        let patch = super::point_cloud::sampled_patch(scene, &loaded.config);
        let (object_area, patch_area) = sampled_areas(scene, patch);
        let mut sets = Vec::new();
        let mut min_r0_all = 0.0f32;
        for k in 0..settings.sample_sets {
            let output = if k == 0 {
                None
            } else {
                Some(new_effect_image(
                    ctx,
                    "learned shading: another sample set's effect",
                    effect.extent,
                )?)
            };
            let samples = scene_samples(
                scene,
                settings.samples.max(1) as usize,
                set_seed(settings.sample_seed, k),
                patch,
            );
            min_r0_all = min_r0_all.max(min_r0(object_area + patch_area, samples.len()));
            let point_cloud = PointCloudPass::create(ctx, geometry, &samples)?;
            let rest_cloud = Buffer::with_data(
                ctx,
                "point cloud rest pose",
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                &rest_cloud(scene, &samples),
            )?;
            let hierarchy = PointHierarchyPass::create(ctx, point_cloud.count)?;
            let light =
                PointLightPass::create(ctx, uniforms, shadow, hierarchy.levels(), settings.effect)?;
            let out = output.as_ref().unwrap_or(effect);
            let network = NetworkPass::create(
                ctx,
                &loaded,
                hierarchy.levels(),
                &light.x0,
                &light.light_scale,
                gbuffer.position.view,
                gbuffer.normal.view,
                out.view,
                out.extent,
            )?;
            // GI's far field: the object's bounce light on the ground square.
            let bounce = if settings.effect == Effect::Gi {
                Some(BounceFarFieldPass::create(
                    ctx,
                    uniforms,
                    hierarchy.levels(),
                    &light.direct,
                    network.far_grid(),
                    BounceGrid {
                        half: 0.5 * scene.ground.size,
                        texels: BOUNCE_TEXELS,
                        object_area: object_area as f32,
                        patch_area: patch_area as f32,
                    },
                )?)
            } else {
                None
            };
            let counts_readback = Buffer::new(
                ctx,
                "learned shading: counts readback",
                std::mem::size_of::<SetCounts>() as u64,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?;
            sets.push(SampleSet {
                bounce,
                network,
                light,
                hierarchy,
                point_cloud,
                rest_cloud,
                selected: None,
                counts_readback,
                output,
                sample_area: sample_area(object_area + patch_area, samples.len()).unwrap_or(0.0),
                object_samples: object_samples(&samples),
            });
        }
        let mean = Self::mean_pass(ctx, &sets, effect)?;
        Ok(LearnedShading {
            mean,
            sets,
            last_inputs: None,
            reused: false,
            min_r0: min_r0_all,
            config: loaded.config.clone(),
            settings,
            weights_file: path,
            ctx: ctx.clone(),
        })
    }

    /// The mean pass over the further sets' images (None with one set).
    fn mean_pass(
        ctx: &Arc<Context>,
        sets: &[SampleSet],
        effect: &Image,
    ) -> GpuResult<Option<SampleSetMeanPass>> {
        let images: Vec<&Image> = sets.iter().filter_map(|s| s.output.as_ref()).collect();
        if images.is_empty() {
            return Ok(None);
        }
        Ok(Some(SampleSetMeanPass::create(ctx, effect, &images)?))
    }

    /// Rebinds the per-pixel images after a resize (the further sets' own
    /// images are made anew at the effect buffer's size).
    pub fn resize(&mut self, gbuffer: &GBuffer, effect: &Image) -> GpuResult<()> {
        self.mean = None;
        for set in &mut self.sets {
            if set.output.is_some() {
                set.output = Some(new_effect_image(
                    &self.ctx,
                    "learned shading: another sample set's effect",
                    effect.extent,
                )?);
            }
            let out = set.output.as_ref().unwrap_or(effect);
            set.network.set_images(
                gbuffer.position.view,
                gbuffer.normal.view,
                out.view,
                out.extent,
            );
        }
        self.mean = Self::mean_pass(&self.ctx, &self.sets, effect)?;
        Ok(())
    }

    /// Records the learned passes through `graph` (after the shadow maps
    /// and the g-buffer of this frame, before the composite), writing
    /// `effect` (the effect buffer the passes were created with).
    /// `inputs`: everything but the camera that the point cloud, the
    /// hierarchy, the light at points and f3D depend on (animation time,
    /// lights, materials); when it and r0 equal the last frame's, their
    /// outputs are still in the buffers and only f2D runs (the latent codes
    /// are re-used). None: always run all. With several sample sets each
    /// runs the whole path, and the sample-set mean folds them into `effect`.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        graph: &mut FrameGraph<'_>,
        cmd: vk::CommandBuffer,
        scene: &Scene,
        shadow: &Image,
        gbuffer: &GBuffer,
        effect: &Image,
        inputs: Option<Vec<u32>>,
        object_bounds: Option<(glam::Vec3, glam::Vec3)>,
    ) {
        let r0 = self.effective_r0();
        let inputs = inputs.map(|mut k| {
            k.push(r0.to_bits());
            k
        });
        self.reused = inputs.is_some() && inputs == self.last_inputs;
        self.last_inputs = inputs;
        for set in &mut self.sets {
            // Held aside while the set's passes record (they write it).
            let own = set.output.take();
            let output = own.as_ref().unwrap_or(effect);
            let run = SetRun {
                scene,
                shadow,
                gbuffer,
                output,
                object_bounds,
                r0,
                reused: self.reused,
                config: &self.config,
                effect: self.settings.effect,
            };
            set.record(graph, cmd, &run);
            set.output = own;
        }
        if let Some(mean) = &mut self.mean {
            let args = MeanArgs {
                mean: effect,
                sets: self.sets.iter().filter_map(|s| s.output.as_ref()).collect(),
            };
            graph.run(cmd, mean, &args);
        }
    }

    /// The r0 the passes run at: the setting, but not below what the
    /// samples support (a smaller one would leave the convolutions'
    /// receptive fields nearly empty).
    pub fn effective_r0(&self) -> f32 {
        self.settings
            .r0
            .clamp(LearnedSettings::R0_RANGE.0 * 0.1, 1.0)
            .max(self.min_r0.min(1.0))
    }

    /// The area each surface sample of the first set stands for (the
    /// occlusion input's disks; every set has the same density).
    pub fn sample_area(&self) -> f32 {
        self.sets[0].sample_area
    }

    /// Whether the last recorded frame re-used the latent codes (skipped
    /// the point cloud, hierarchy, light at points and f3D).
    pub fn latents_reused(&self) -> bool {
        self.reused
    }

    /// Forgets the last frame's inputs: the next frame runs every pass.
    pub fn invalidate(&mut self) {
        self.last_inputs = None;
    }

    /// Point counts of the samples and L0..L3 of the last retired frame,
    /// and whether a Poisson level hit the round limit.
    pub fn level_counts(&self) -> ([u32; POINT_SETS], bool) {
        let c: SetCounts = self
            .first()
            .counts_readback
            .read_bytes()
            .ok()
            .and_then(|b| bytemuck::try_pod_read_unaligned(b).ok())
            .unwrap_or_default();
        (std::array::from_fn(|s| c.set(s)), c.status[0] != 0)
    }

    /// The point hierarchy of the frame (for counts and tests).
    pub fn hierarchy(&self) -> &PointHierarchyPass {
        &self.first().hierarchy
    }

    /// GI's bounce far field: where its grid lies (None for AO and SSS).
    pub fn bounce_grid(&self) -> Option<BounceGrid> {
        self.first().bounce.as_ref().map(|b| b.grid)
    }

    pub fn light(&self) -> &PointLightPass {
        &self.first().light
    }

    pub fn point_cloud(&self) -> &PointCloudPass {
        &self.first().point_cloud
    }

    pub fn network(&self) -> &NetworkPass {
        &self.first().network
    }

    /// How many sample sets each frame averages.
    pub fn sample_sets(&self) -> usize {
        self.sets.len()
    }

    /// The first sample set: what the accessors above show (every set has
    /// the same passes and counts of the same size).
    fn first(&self) -> &SampleSet {
        &self.sets[0]
    }
}

/// What one sample set's passes read this frame.
struct SetRun<'a> {
    scene: &'a Scene,
    shadow: &'a Image,
    gbuffer: &'a GBuffer,
    output: &'a Image,
    object_bounds: Option<(glam::Vec3, glam::Vec3)>,
    r0: f32,
    reused: bool,
    config: &'a NetConfig,
    effect: Effect,
}

impl SampleSet {
    /// This set's passes of one frame ([`LearnedShading::record`]).
    fn record(&mut self, graph: &mut FrameGraph<'_>, cmd: vk::CommandBuffer, run: &SetRun<'_>) {
        let (scene, r0) = (run.scene, run.r0);
        let medium = scene
            .material
            .medium
            .map(|m| QueryMedium {
                sigma_a: m.sigma_a.to_array(),
                sigma_s: m.sigma_s.to_array(),
                ior: m.ior,
            })
            .unwrap_or_default();
        let count = self.point_cloud.count;
        if !run.reused {
            graph.run(cmd, &mut self.point_cloud, &());
            if self.selected != Some(r0.to_bits()) {
                // L0..L3 chosen once on the rest pose, by sample id.
                let select = Select {
                    samples: &self.rest_cloud,
                    count,
                    r0,
                    config: run.config,
                };
                graph.run(cmd, &mut self.hierarchy, &select);
                self.selected = Some(r0.to_bits());
            }
            let refresh = Refresh {
                samples: &self.point_cloud.points,
                count,
            };
            graph.run(cmd, &mut self.hierarchy, &refresh);
        }
        let light = LightArgs {
            levels: self.hierarchy.levels(),
            shadow: run.shadow,
            medium: scene.material.medium.as_ref(),
        };
        if run.reused {
            // Their outputs, last written by an earlier frame, are checked too.
            graph.declare(&self.point_cloud, &());
            let refresh = Refresh {
                samples: &self.point_cloud.points,
                count,
            };
            graph.declare(&self.hierarchy, &refresh);
            graph.declare(&self.light, &light);
        } else {
            graph.run(cmd, &mut self.light, &light);
        }
        if let Some(bounce) = &mut self.bounce {
            let args = BounceArgs {
                levels: self.hierarchy.levels(),
                direct: &self.light.direct,
                far_grid: self.network.far_grid(),
            };
            if run.reused {
                graph.declare(bounce, &args);
            } else {
                graph.run(cmd, bounce, &args);
            }
        }
        let frame = NetworkFrame {
            levels: self.hierarchy.levels(),
            r0,
            medium,
            far_field: FarField::new(
                run.effect,
                scene.ao_radius,
                run.object_bounds,
                self.bounce.as_ref().map(|b| b.grid),
            ),
            x0: &self.light.x0,
            light_scale: &self.light.light_scale,
            query_position: &run.gbuffer.position,
            query_normal: &run.gbuffer.normal,
            output: run.output,
            sample_area: self.sample_area,
            object_samples: self.object_samples,
        };
        self.network.run(graph, cmd, frame, !run.reused);
        let levels = self.hierarchy.levels();
        // The point-set counts for the host ([`LearnedShading::level_counts`]).
        let mut readback = CopyPass::Readback {
            name: "learned shading: counts readback",
            device: &levels.context().device,
            src: &levels.counts,
            dst: &self.counts_readback,
        };
        graph.run(cmd, &mut readback, &());
    }
}
