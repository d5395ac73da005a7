//! Recording the network's dispatches for a frame: the densities, f3D's
//! layers in order, the per-L0 heads (pass [`F3d`]) and the per-pixel
//! gather (pass [`F2d`]). The barriers between the layers are the pass's
//! own; those before and after it come from the frame graph.

use super::*;
use crate::core::FarField;
use crate::gpu::Image;
use crate::graph::{Access, Contents, FrameGraph, Items, Pass, PassIo, Scopes};

/// What the network reads this frame: the levels it was created with
/// (their points, grids and counts written before), x0 and the light scale
/// (f3D), the query images and the output (f2D).
pub struct NetworkFrame<'a> {
    pub levels: &'a PointLevels,
    pub r0: f32,
    pub medium: QueryMedium,
    /// The ground's far field this frame (None: the network everywhere).
    pub far_field: Option<FarField>,
    pub x0: &'a Buffer,
    pub light_scale: &'a Buffer,
    pub query_position: &'a Image,
    pub query_normal: &'a Image,
    /// The effect buffer the pass writes (the one bound by `set_images`).
    pub output: &'a Image,
    /// The area each surface sample stands for (`points::occlusion`; read
    /// only by a network with the occlusion input).
    pub sample_area: f32,
    /// Set 0's samples on the object, which come before the ground's
    /// (`point_cloud::scene_samples`): the occlusion input's ground pixels
    /// sum these only.
    pub object_samples: u32,
}

/// f3D of a frame ([`F3D`]): the densities, the encoder-decoder and the
/// per-point head.
pub struct F3d<'a>(pub NetworkFrame<'a>);

/// f2D of a frame ([`F2D`]): the per-pixel gather (or splat) over the latent
/// codes and densities of the last f3D with the same levels and r0.
pub struct F2d<'a>(pub NetworkFrame<'a>);

impl NetworkPass {
    /// Runs f3D (when `f3d`) and f2D through `graph`.
    pub fn run(
        &mut self,
        graph: &mut FrameGraph<'_>,
        cmd: vk::CommandBuffer,
        frame: NetworkFrame<'_>,
        f3d: bool,
    ) {
        let f3d_args = F3d(frame);
        if f3d {
            graph.run(cmd, self, &f3d_args);
        } else {
            // The latent codes of an earlier frame: checked all the same.
            graph.declare(self, &f3d_args);
        }
        graph.run(cmd, self, &F2d(f3d_args.0));
    }

    fn per_point_words(&self, b: &Buffer) -> u32 {
        (b.size / (4 * self.capacity as u64)).max(1) as u32
    }
}

impl Pass<F3d<'_>> for NetworkPass {
    fn name(&self, _: &F3d<'_>) -> &'static str {
        F3D
    }

    fn io(&self, F3d(f): &F3d<'_>, io: &mut PassIo) {
        debug_assert_eq!(
            f.levels.counts.buffer, self.counts,
            "the network runs with other levels than it was created with"
        );
        f.levels.declare_read(io);
        io.buffer(f.x0, Access::ComputeRead)
            .buffer(f.light_scale, Access::ComputeRead)
            .buffer(&self.densities, Access::ComputeWrite);
        for b in self
            .features
            .iter()
            .chain([&self.latent])
            .chain(&self.predictions)
        {
            io.buffer(b, Access::ComputeWrite);
        }
        for (level, b) in self.features.iter().enumerate() {
            io.check_buffer(&b.name, b, self.per_point_words(b), Items::Set(level + 1));
        }
        for b in [&self.latent].into_iter().chain(&self.predictions) {
            io.check_buffer(&b.name, b, self.per_point_words(b), Items::Set(1));
        }
    }

    /// With layer timing the layers open their own scopes.
    fn timed(&self, _: &F3d<'_>) -> bool {
        !self.layer_timing
    }

    fn record(&mut self, cmd: vk::CommandBuffer, F3d(f): &F3d<'_>, scopes: &mut Scopes<'_>) {
        let grids: [GridParams; POINT_SETS] = std::array::from_fn(|s| f.levels.sets[s].grid);
        let (slots, uses) = self.density_plan(f.r0);
        self.cmd_f3d(cmd, &grids, &slots, &uses, f.r0, scopes);
    }
}

impl Pass<F2d<'_>> for NetworkPass {
    fn name(&self, _: &F2d<'_>) -> &'static str {
        F2D
    }

    fn io(&self, F2d(f): &F2d<'_>, io: &mut PassIo) {
        let general = vk::ImageLayout::GENERAL;
        f.levels.declare_read(io);
        io.buffer(&self.densities, Access::ComputeRead);
        for b in [&self.latent].into_iter().chain(&self.predictions) {
            io.buffer(b, Access::ComputeRead);
        }
        for q in [f.query_position, f.query_normal] {
            io.image_read(q, Access::ComputeRead, general);
        }
        if f.far_field.is_some_and(|far| far.bounce.is_some()) {
            io.buffer(&self.far_grid, Access::ComputeRead);
        }
        io.image(f.output, Access::ComputeWrite, general, Contents::Keep);
        io.check_image("effect image", f.output);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, F2d(f): &F2d<'_>, _: &mut Scopes<'_>) {
        let grids: [GridParams; POINT_SETS] = std::array::from_fn(|s| f.levels.sets[s].grid);
        let (_, uses) = self.density_plan(f.r0);
        self.cmd_f2d(cmd, &grids, &uses, f, f.sample_area);
    }
}

impl NetworkPass {
    /// Density, the encoder-decoder and the per-point head.
    fn cmd_f3d(
        &self,
        cmd: vk::CommandBuffer,
        grids: &[GridParams; POINT_SETS],
        slots: &[(usize, f32)],
        uses: &[usize],
        r0: f32,
        scopes: &mut Scopes<'_>,
    ) {
        let device = &self.ctx.device;
        let compute_barrier = || crate::gpu::compute_barrier(device, cmd);
        let layer_timing = self.layer_timing;
        let mut scope = |cmd, name: &'static str| {
            if layer_timing {
                scopes.begin(cmd, name);
            }
        };
        scope(cmd, "density");
        let capacity = self.capacity;
        for (i, &(level, sigma)) in slots.iter().enumerate() {
            let s = set_of(level);
            let constants = DensityConstants {
                grid: grids[s],
                set_index: s as u32,
                offset: i as u32 * capacity,
                support: 3.0 * sigma,
                two_sigma2: 2.0 * sigma * sigma,
                norm: 1.0 / ((2.0 * std::f32::consts::PI).powf(1.5) * sigma * sigma * sigma),
                plane: (2.0 * std::f32::consts::PI).sqrt() * sigma,
                pad: [0; 2],
            };
            self.density_pipeline.dispatch_indirect_at(
                cmd,
                self.density_sets[level],
                &constants,
                self.counts,
                PointLevels::dispatch_offset(s),
            );
        }
        compute_barrier();

        let mut conv_index = 0;
        let layer_count = self.layers.len();
        for (i, layer) in self.layers.iter().enumerate() {
            // After the pass's last dispatch the graph places the barrier.
            let more = i + 1 < layer_count || self.point.is_some();
            match layer {
                Layer::Conv {
                    spec,
                    blocks,
                    group,
                    pipeline,
                    set,
                } => {
                    scope(cmd, spec.name);
                    let r = self.conv_radius(spec, r0);
                    let out_set = set_of(spec.out_level);
                    let last_block = (0..*blocks).step_by(*group as usize).next_back();
                    for block in (0..*blocks).step_by(*group as usize) {
                        let constants = ConvConstants {
                            grid: grids[set_of(spec.in_level)],
                            out_set: out_set as u32,
                            density_offset: uses[conv_index] as u32 * capacity,
                            radius: r,
                            area: disc_area(r),
                            block,
                            pad: [0; 3],
                        };
                        pipeline.dispatch_indirect_at(
                            cmd,
                            *set,
                            &constants,
                            self.counts,
                            PointLevels::dispatch_offset(out_set),
                        );
                        // Full mode: the blocks add to each other's sums.
                        // Depthwise: they write disjoint channels.
                        if spec.full && (more || Some(block) != last_block) {
                            compute_barrier();
                        }
                    }
                    if !spec.full && more {
                        compute_barrier();
                    }
                    conv_index += 1;
                }
                Layer::Dense {
                    spec,
                    pipeline,
                    set,
                    norm,
                } => {
                    scope(cmd, spec.name);
                    let s = set_of(spec.level);
                    let constants = PointConstants {
                        set_index: s as u32,
                        pad: [0; 3],
                    };
                    pipeline.dispatch_indirect_at(
                        cmd,
                        *set,
                        &constants,
                        self.counts,
                        PointLevels::dispatch_offset(s),
                    );
                    if let Some((norm_pipeline, norm_set)) = norm {
                        compute_barrier();
                        norm_pipeline.dispatch(cmd, *norm_set, &constants, [1, 1, 1]);
                    }
                    if more {
                        compute_barrier();
                    }
                }
            }
        }
        if let Some(p) = &self.point {
            scope(cmd, "point head");
            let constants = PointConstants {
                set_index: set_of(0) as u32,
                pad: [0; 3],
            };
            p.pipeline.dispatch_indirect_at(
                cmd,
                p.set,
                &constants,
                self.counts,
                PointLevels::dispatch_offset(set_of(0)),
            );
        }
    }

    /// The per-pixel pass.
    fn cmd_f2d(
        &self,
        cmd: vk::CommandBuffer,
        grids: &[GridParams; POINT_SETS],
        uses: &[usize],
        f: &NetworkFrame<'_>,
        sample_area: f32,
    ) {
        let (medium, far_field) = (f.medium, f.far_field.as_ref());
        let (far_lo, far_hi, far_value, far_bounce) = FarField::push(far_field);
        let capacity = self.capacity;
        let groups = [
            self.extent.width.div_ceil(8),
            self.extent.height.div_ceil(8),
            1,
        ];
        let extent = [self.extent.width, self.extent.height];
        let radius = self.config.gather_radius;
        if self.config.variant == Variant::ThreeDOnly {
            let constants = SplatConstants {
                grid: grids[set_of(0)],
                extent,
                radius,
                far_bounce,
                far_lo,
                far_hi,
            };
            self.pixel_pipeline
                .dispatch(cmd, self.pixel_set, &constants, groups);
        } else {
            let (medium_a, medium_s) = medium.attributes();
            let constants = GatherConstants {
                grid: grids[set_of(0)],
                extent,
                radius,
                area: disc_area(radius),
                density_offset: *uses.last().unwrap() as u32 * capacity,
                far_value,
                far_bounce,
                ground_from: f.object_samples,
                medium_a,
                medium_s,
                far_lo,
                far_hi,
                occlusion: [
                    grids[0].cell_size,
                    grids[0].inv_cell,
                    self.config.occlusion_radius.unwrap_or(0.0),
                    sample_area,
                ],
            };
            if let Some(stats) = &self.instance_stats {
                stats.gather_pipeline.dispatch(
                    cmd,
                    self.pixel_set,
                    &constants,
                    [crate::core::STAT_QUERIES.div_ceil(64), 1, 1],
                );
                let barrier = || crate::gpu::compute_barrier(&self.ctx.device, cmd);
                barrier();
                stats
                    .head_pipeline
                    .dispatch(cmd, stats.head_set, &(), [1, 1, 1]);
                barrier();
            }
            self.pixel_pipeline
                .dispatch(cmd, self.pixel_set, &constants, groups);
        }
    }
}
