//! Point cloud: the scene's fixed surface samples (drawn once, area-uniform
//! on the rest pose; ground samples on the square the network was trained
//! with) evaluated on this frame's animated triangles, on the GPU.

use super::point_layouts::{CloudPoint, SurfaceSample, PART_GROUND, PART_OBJECT};
use super::scene_geometry::SceneGeometry;
use crate::core::{Effect, FarField, NetConfig};
use crate::gpu::{Bind, Buffer, ComputeKernel, Context, GpuResult};
use crate::graph::{Access, Items, Pass, PassIo, Scopes};
use crate::points::sample_surface;
use crate::scene::Scene;
use crate::shaders;
use crate::util::rng::Pcg32;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

pub use crate::points::GROUND_PATCH;

/// The side of the ground patch the learned pass samples for `config`'s
/// network: the patch it was trained on, or — with instance norm — a
/// smaller one, within the patches training drew ([`MIN_TRAINED_PATCH`],
/// the trained patch). Instance norm normalises by the object's own
/// statistics, so the share of ground samples sets them, and the error
/// falls from the trained 4x4 patch to a smaller one (docs/training.md,
/// "Instance norm"):
/// - the weights' own `render_patch`, where their export measured one
///   (`export --render-patch`: shipped GI samples 2x2, the best of five
///   patches; the bounce far field shades the ground beyond the reach, and
///   the object sees ground bounce from much farther than the reach, so a
///   footprint patch is too small);
/// - else AO: the square around the object's footprint over the whole clip
///   plus the far field's reach and band on every side (the ground beyond
///   is the far field's exact 1);
/// - else the trained patch (GI and SSS).
pub fn sampled_patch(scene: &Scene, config: &NetConfig) -> f32 {
    let trained = config.ground_patch;
    if !config.instance_norm {
        return trained;
    }
    let side = match (config.render_patch, config.effect) {
        (Some(measured), _) => measured,
        (None, Effect::Ao) => {
            let Some((reach, band)) = FarField::reach_and_band(Effect::Ao, scene.ao_radius) else {
                return trained;
            };
            let mut footprint: f32 = 0.0;
            for frame in 0..scene.frame_count() {
                if let Some((lo, hi)) = scene.object_bounds_at(scene.time_of_frame(frame)) {
                    footprint =
                        footprint.max(lo.x.abs().max(hi.x.abs()).max(lo.z.abs()).max(hi.z.abs()));
                }
            }
            2.0 * (footprint + reach + band)
        }
        (None, _) => trained,
    };
    let (lo, hi) = config.patch_range();
    side.clamp(lo, hi)
}

pub use crate::core::net_config::MIN_TRAINED_PATCH;

/// Areas of the object (rest pose) and of the ground patch of side `patch`
/// (at most the ground) that the samples cover.
pub fn sampled_areas(scene: &Scene, patch: f32) -> (f64, f64) {
    let rest = scene.geometry_at(0.0).object;
    let object_area: f64 = rest
        .indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| rest.positions[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .filter(|a| a.is_finite())
        .sum();
    let patch = patch.min(scene.ground.size) as f64;
    (object_area, patch * patch)
}

/// Points a saturated Poisson-disk set of radius r holds per unit area,
/// times r² (measured: L0 of 80,000-200,000 samples at r0 0.005-0.01 on
/// the shipped scenes).
pub const POISSON_DENSITY: f64 = 0.45;

/// The smallest Poisson radius `count` samples over `area` support: below
/// it L0 is no longer a Poisson-disk set of radius r0 but (nearly) all the
/// samples, sparser than the network expects, and the output degrades
/// sharply (docs/robustness.md, "Numerical extremes").
pub fn min_r0(area: f64, count: usize) -> f32 {
    (POISSON_DENSITY * area / count.max(1) as f64).sqrt() as f32
}

/// `count` samples split between the object (rest pose) and the ground
/// patch of side `patch` in proportion to their areas; deterministic in
/// `seed`.
pub fn scene_samples(scene: &Scene, count: usize, seed: u64, patch: f32) -> Vec<SurfaceSample> {
    let rest = scene.geometry_at(0.0).object;
    let (object_area, ground_area) = sampled_areas(scene, patch);
    let patch = ground_area.sqrt();
    let n_object = ((count as f64) * object_area / (object_area + ground_area)).round() as usize;
    let mut out: Vec<SurfaceSample> = sample_surface(&rest, n_object, seed)
        .into_iter()
        .map(|s| SurfaceSample {
            triangle: s.triangle,
            u: s.u,
            v: s.v,
            part: PART_OBJECT,
        })
        .collect();
    let mut r = Pcg32::new(seed, 0x6a0d);
    let half = (patch * 0.5) as f32;
    while out.len() < count {
        out.push(SurfaceSample {
            triangle: 0,
            u: (r.next_f32() * 2.0 - 1.0) * half,
            v: (r.next_f32() * 2.0 - 1.0) * half,
            part: PART_GROUND,
        });
    }
    out
}

/// The samples evaluated on the rest pose (t = 0) on the CPU, as
/// point_cloud.comp evaluates them on a frame: the points the stable
/// selection of the levels is drawn on (`PointHierarchyPass::cmd_build`).
pub fn rest_cloud(scene: &Scene, samples: &[SurfaceSample]) -> Vec<CloudPoint> {
    let rest = scene.geometry_at(0.0).object;
    samples
        .iter()
        .map(|s| {
            if s.part == PART_GROUND {
                return CloudPoint {
                    position: [s.u, 0.0, s.v, PART_GROUND as f32],
                    normal: [0.0, 1.0, 0.0, 0.0],
                };
            }
            let (p, n) = crate::points::SurfaceSample {
                triangle: s.triangle,
                u: s.u,
                v: s.v,
            }
            .evaluate(&rest);
            CloudPoint {
                position: [p.x, p.y, p.z, s.part as f32],
                normal: [n.x, n.y, n.z, 0.0],
            }
        })
        .collect()
}

crate::gpu_struct! {
    struct Constants {
        sample_count: u32,
        pad: [u32; 3],
    }
}

pub struct PointCloudPass {
    kernel: ComputeKernel,
    _samples: Buffer,
    pub points: Buffer,
    pub count: u32,
}

impl PointCloudPass {
    pub const NAME: &'static str = "point cloud";

    pub fn create(
        ctx: &Arc<Context>,
        geometry: &SceneGeometry,
        samples: &[SurfaceSample],
    ) -> GpuResult<PointCloudPass> {
        let samples_buf = Buffer::with_data(
            ctx,
            "point cloud samples",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            samples,
        )?;
        let points = Buffer::new(
            ctx,
            "point cloud points",
            (samples.len().max(1) * std::mem::size_of::<CloudPoint>()) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        use Bind::Storage;
        let kernel = ComputeKernel::new(
            ctx,
            Self::NAME,
            shaders::POINT_CLOUD_COMP,
            std::mem::size_of::<Constants>() as u32,
            &[],
            &[
                Storage(geometry.vertex_buffer()),
                Storage(geometry.index_buffer()),
                Storage(&samples_buf),
                Storage(&points),
            ],
        )?;
        Ok(PointCloudPass {
            kernel,
            _samples: samples_buf,
            points,
            count: samples.len() as u32,
        })
    }
}

/// Evaluates the samples on this frame's triangles (the vertex buffer the
/// host wrote before the submission).
impl Pass for PointCloudPass {
    fn name(&self, _: &()) -> &'static str {
        Self::NAME
    }

    fn io(&self, _: &(), io: &mut PassIo) {
        io.buffer(&self.points, Access::ComputeWrite);
        io.check_buffer(&self.points.name, &self.points, 8, Items::Fixed(self.count));
    }

    fn record(&mut self, cmd: vk::CommandBuffer, _: &(), _: &mut Scopes<'_>) {
        let constants = Constants {
            sample_count: self.count,
            pad: [0; 3],
        };
        self.kernel
            .dispatch(cmd, &constants, [self.count.div_ceil(64).max(1), 1, 1]);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "point_cloud.comp",
    ])]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Effect, Variant};

    fn shipped(name: &str) -> Scene {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/scenes")
            .join(name);
        Scene::load(&p).unwrap()
    }

    fn config(effect: Effect, instance: bool) -> NetConfig {
        let mut c = NetConfig::new(effect, Variant::Ours);
        c.instance_norm = instance;
        c
    }

    /// With instance norm: the weights' measured patch where they have one,
    /// else AO the footprint over the clip plus reach and band on each side;
    /// everything else: the trained patch.
    #[test]
    fn the_sampled_patch_shrinks_only_for_instance_norm_with_a_far_field() {
        let horse = shipped("default.toml");
        let mut footprint: f32 = 0.0;
        for f in 0..horse.frame_count() {
            let (lo, hi) = horse.object_bounds_at(horse.time_of_frame(f)).unwrap();
            footprint = footprint.max(lo.x.abs().max(hi.x.abs()).max(lo.z.abs()).max(hi.z.abs()));
        }
        assert!(horse.frame_count() > 1 && footprint > 0.4, "{footprint}");
        let side = sampled_patch(&horse, &config(Effect::Ao, true));
        let want = 2.0 * (footprint + 2.0 * horse.ao_radius);
        assert!((side - want).abs() < 1e-6, "{side} vs {want}");
        assert!(side < GROUND_PATCH);
        let mut measured = config(Effect::Gi, true);
        measured.render_patch = Some(2.0);
        assert_eq!(sampled_patch(&horse, &measured), 2.0);
        let mut ao_measured = config(Effect::Ao, true);
        ao_measured.render_patch = Some(3.0);
        assert_eq!(sampled_patch(&horse, &ao_measured), 3.0, "measured wins");
        let mut running = measured.clone();
        running.instance_norm = false;
        assert_eq!(sampled_patch(&horse, &running), GROUND_PATCH);
        let mut small = measured;
        small.ground_patch = 1.5;
        assert_eq!(
            sampled_patch(&horse, &small),
            1.5,
            "never above the trained patch"
        );
        for (effect, instance) in [
            (Effect::Ao, false),
            (Effect::Gi, false),
            (Effect::Gi, true),
            (Effect::Sss, true),
            (Effect::Sss, false),
        ] {
            let trained = config(effect, instance).ground_patch;
            assert_eq!(sampled_patch(&horse, &config(effect, instance)), trained);
        }
        // Never below the smallest patch training drew, nor above the trained one.
        let mut tiny = shipped("static.toml");
        tiny.ao_radius = 0.001;
        assert_eq!(
            sampled_patch(&tiny, &config(Effect::Ao, true)),
            MIN_TRAINED_PATCH
        );
        let mut wide = horse;
        wide.ao_radius = 10.0;
        assert_eq!(
            sampled_patch(&wide, &config(Effect::Ao, true)),
            GROUND_PATCH
        );
    }
}
