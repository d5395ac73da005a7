//! Recording the network's dispatches for a frame: the densities, f3D's
//! layers in order, the per-L0 heads and the per-pixel gather.

use super::*;

impl NetworkPass {
    /// Records the network for this frame: density and f3D (timer scope
    /// [`F3D`]), then the per-pixel pass ([`F2D`]). `levels` must be the
    /// levels the pass was created with (their grids' parameters are read
    /// here); their points, grids and counts, x0, the light scale and the
    /// query images must be written (and made visible) before. Ends with
    /// `output` visible to later compute shaders and transfers.
    pub fn cmd_run(
        &mut self,
        cmd: vk::CommandBuffer,
        levels: &PointLevels,
        r0: f32,
        medium: QueryMedium,
        timer: Option<&mut GpuTimer>,
    ) {
        self.cmd_record(cmd, levels, r0, medium, timer, true);
    }

    /// Records f2D only, over the latent codes (and densities) of the last
    /// frame that ran f3D with the same levels and r0: for a scene where
    /// nothing f3D sees has changed.
    pub fn cmd_run_pixels(
        &mut self,
        cmd: vk::CommandBuffer,
        levels: &PointLevels,
        r0: f32,
        medium: QueryMedium,
        timer: Option<&mut GpuTimer>,
    ) {
        self.cmd_record(cmd, levels, r0, medium, timer, false);
    }

    fn cmd_record(
        &mut self,
        cmd: vk::CommandBuffer,
        levels: &PointLevels,
        r0: f32,
        medium: QueryMedium,
        mut timer: Option<&mut GpuTimer>,
        f3d: bool,
    ) {
        debug_assert_eq!(
            levels.counts.buffer, self.counts,
            "cmd_run with other levels than the pass was created with"
        );
        let device = &self.ctx.device;
        let grids: [GridParams; POINT_SETS] = std::array::from_fn(|s| levels.sets[s].grid);
        // Whatever wrote the levels, counts, x0 and the query images (and
        // last frame's readers of our buffers) come before.
        memory_barrier(
            device,
            cmd,
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER | vk::PipelineStageFlags2::DRAW_INDIRECT,
            vk::AccessFlags2::SHADER_STORAGE_READ
                | vk::AccessFlags2::SHADER_STORAGE_WRITE
                | vk::AccessFlags2::INDIRECT_COMMAND_READ,
        );
        let (slots, uses) = self.density_plan(r0);
        if f3d {
            self.cmd_f3d(cmd, &grids, &slots, &uses, r0, timer.as_deref_mut());
        }
        self.cmd_f2d(cmd, &grids, &uses, medium, timer);
    }

    /// Density, the encoder-decoder and the per-point head.
    fn cmd_f3d(
        &self,
        cmd: vk::CommandBuffer,
        grids: &[GridParams; POINT_SETS],
        slots: &[(usize, f32)],
        uses: &[usize],
        r0: f32,
        mut timer: Option<&mut GpuTimer>,
    ) {
        let device = &self.ctx.device;
        let compute_barrier = || {
            memory_barrier(
                device,
                cmd,
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_WRITE,
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_READ | vk::AccessFlags2::SHADER_STORAGE_WRITE,
            )
        };
        let layer_timing = self.layer_timing;
        if let (false, Some(t)) = (layer_timing, timer.as_deref_mut()) {
            t.begin(cmd, F3D);
        }
        let mut scope = |cmd, name: &'static str| {
            if let (true, Some(t)) = (layer_timing, timer.as_deref_mut()) {
                t.begin(cmd, name);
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
        for layer in &self.layers {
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
                        if spec.full {
                            compute_barrier();
                        }
                    }
                    if !spec.full {
                        compute_barrier();
                    }
                    conv_index += 1;
                }
                Layer::Dense {
                    spec,
                    pipeline,
                    set,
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
                    compute_barrier();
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
            compute_barrier();
        }
    }

    /// The per-pixel pass (timer scope [`F2D`]).
    fn cmd_f2d(
        &self,
        cmd: vk::CommandBuffer,
        grids: &[GridParams; POINT_SETS],
        uses: &[usize],
        medium: QueryMedium,
        mut timer: Option<&mut GpuTimer>,
    ) {
        let device = &self.ctx.device;
        let capacity = self.capacity;
        if let Some(t) = timer.as_deref_mut() {
            t.begin(cmd, F2D);
        }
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
                pad: 0,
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
                pad: [0; 3],
                medium_a,
                medium_s,
            };
            self.pixel_pipeline
                .dispatch(cmd, self.pixel_set, &constants, groups);
        }
        memory_barrier(
            device,
            cmd,
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER | vk::PipelineStageFlags2::TRANSFER,
            vk::AccessFlags2::SHADER_STORAGE_READ
                | vk::AccessFlags2::SHADER_SAMPLED_READ
                | vk::AccessFlags2::TRANSFER_READ,
        );
        // After the barrier: the timestamp then covers the gather's work
        // (lavapipe runs dispatches asynchronously up to a barrier).
        if let Some(t) = timer {
            t.end(cmd);
        }
    }
}
