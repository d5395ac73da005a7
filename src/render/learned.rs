//! Learned shading: the paper's per-frame path as one renderer feature that
//! adds its named passes to the frame — point cloud (the fixed samples on
//! the animated mesh) -> point hierarchy (Poisson-disk levels and hash grids)
//! -> light at points (direct light, light scale, inputs) -> f3D (MC-conv
//! encoder-decoder) -> f2D (the per-pixel gather) into the effect buffer,
//! which the composite shades with.

use super::bounce_far_field::{BounceArgs, BounceFarFieldPass};
use super::gbuffer::GBuffer;
use super::network::{NetworkFrame, NetworkPass, QueryMedium};
use super::point_cloud::{min_r0, rest_cloud, sampled_areas, scene_samples, PointCloudPass};
use super::point_hierarchy::{PointHierarchyPass, Refresh, Select};
use super::point_levels::{SetCounts, POINT_SETS};
use super::point_light::{LightArgs, PointLightPass};
use super::scene_geometry::SceneGeometry;
use super::shadow_map::ShadowMapPass;
use super::transfer::CopyPass;
use crate::core::far_field::{BounceGrid, BOUNCE_TEXELS};
use crate::core::{weights_file, Effect, FarField, NetConfig, Variant};
use crate::gpu::{Buffer, Context, GpuError, GpuResult, Image};
use crate::graph::FrameGraph;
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
}

impl LearnedSettings {
    pub const R0_RANGE: (f32, f32) = (0.005, 0.05);
    pub const DEFAULT_R0: f32 = 0.03;
    pub const DEFAULT_SAMPLES: u32 = 20_000;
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

pub struct LearnedShading {
    // Drop order: the far field writes the network's grid; the network
    // reads the others' buffers.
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
    config: NetConfig,
    /// Host copy of the point-set counts, written at the end of each frame.
    counts_readback: Buffer,
    /// What f3D and its inputs saw in the last recorded frame (see
    /// [`LearnedShading::cmd_record`]).
    last_inputs: Option<Vec<u32>>,
    reused: bool,
    /// The smallest r0 the fixed samples support ([`min_r0`]).
    min_r0: f32,
    pub settings: LearnedSettings,
    pub weights_file: PathBuf,
}

impl LearnedShading {
    pub const PASSES: [&'static str; 7] = [
        PointCloudPass::NAME,
        PointHierarchyPass::SELECT_NAME,
        PointHierarchyPass::NAME,
        PointLightPass::NAME,
        BounceFarFieldPass::NAME,
        "f3D",
        "f2D",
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
        let path = weights_file
            .map(Path::to_path_buf)
            .unwrap_or_else(|| weights_path(settings.effect, settings.variant));
        let loaded = weights_file::load(&path, Some((settings.effect, settings.variant)))
            .map_err(|e| GpuError::Other(format!("{e:#}")))?;
        // The ground patch the weights were trained on (with instance norm
        // and a far field: the object's footprint and the far field's reach).
        let patch = super::point_cloud::sampled_patch(scene, &loaded.config);
        let samples = scene_samples(scene, settings.samples.max(1) as usize, SAMPLE_SEED, patch);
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
        let network = NetworkPass::create(
            ctx,
            &loaded,
            hierarchy.levels(),
            &light.x0,
            &light.light_scale,
            gbuffer.position.view,
            gbuffer.normal.view,
            effect.view,
            effect.extent,
        )?;
        let (object_area, patch_area) = sampled_areas(scene, patch);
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
        Ok(LearnedShading {
            counts_readback,
            last_inputs: None,
            reused: false,
            min_r0: min_r0(object_area + patch_area, samples.len()),
            bounce,
            network,
            light,
            hierarchy,
            point_cloud,
            rest_cloud,
            selected: None,
            config: loaded.config.clone(),
            settings,
            weights_file: path,
        })
    }

    /// Rebinds the per-pixel images after a resize.
    pub fn resize(&mut self, gbuffer: &GBuffer, effect: &Image) -> GpuResult<()> {
        self.network.set_images(
            gbuffer.position.view,
            gbuffer.normal.view,
            effect.view,
            effect.extent,
        );
        Ok(())
    }

    /// Records the learned passes through `graph` (after the shadow maps
    /// and the g-buffer of this frame, before the composite), writing
    /// `effect` (the effect buffer the passes were created with).
    /// `inputs`: everything but the camera that the point cloud, the
    /// hierarchy, the light at points and f3D depend on (animation time,
    /// lights, materials); when it and r0 equal the last frame's, their
    /// outputs are still in the buffers and only f2D runs (the latent codes
    /// are re-used). None: always run all.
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
        let medium = scene
            .material
            .medium
            .map(|m| QueryMedium {
                sigma_a: m.sigma_a.to_array(),
                sigma_s: m.sigma_s.to_array(),
                ior: m.ior,
            })
            .unwrap_or_default();
        let inputs = inputs.map(|mut k| {
            k.push(r0.to_bits());
            k
        });
        self.reused = inputs.is_some() && inputs == self.last_inputs;
        self.last_inputs = inputs;
        let count = self.point_cloud.count;
        if !self.reused {
            graph.run(cmd, &mut self.point_cloud, &());
            if self.selected != Some(r0.to_bits()) {
                // L0..L3 chosen once on the rest pose, by sample id.
                let select = Select {
                    samples: &self.rest_cloud,
                    count,
                    r0,
                    config: &self.config,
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
            shadow,
            medium: scene.material.medium.as_ref(),
        };
        if self.reused {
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
            if self.reused {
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
                self.settings.effect,
                scene.ao_radius,
                object_bounds,
                self.bounce.as_ref().map(|b| b.grid),
            ),
            x0: &self.light.x0,
            light_scale: &self.light.light_scale,
            query_position: &gbuffer.position,
            query_normal: &gbuffer.normal,
            output: effect,
        };
        self.network.run(graph, cmd, frame, !self.reused);
        let levels = self.hierarchy.levels();
        // The point-set counts for the host ([`Self::level_counts`]).
        let mut readback = CopyPass::Readback {
            name: "learned shading: counts readback",
            device: &levels.context().device,
            src: &levels.counts,
            dst: &self.counts_readback,
        };
        graph.run(cmd, &mut readback, &());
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
            .counts_readback
            .read_bytes()
            .ok()
            .and_then(|b| bytemuck::try_pod_read_unaligned(b).ok())
            .unwrap_or_default();
        (std::array::from_fn(|s| c.set(s)), c.status[0] != 0)
    }

    /// The point hierarchy of the frame (for counts and tests).
    pub fn hierarchy(&self) -> &PointHierarchyPass {
        &self.hierarchy
    }

    /// GI's bounce far field: where its grid lies (None for AO and SSS).
    pub fn bounce_grid(&self) -> Option<BounceGrid> {
        self.bounce.as_ref().map(|b| b.grid)
    }

    pub fn light(&self) -> &PointLightPass {
        &self.light
    }

    pub fn point_cloud(&self) -> &PointCloudPass {
        &self.point_cloud
    }

    pub fn network(&self) -> &NetworkPass {
        &self.network
    }
}
