//! Building the network's layers for `NetworkPass::create`: one MC
//! convolution or Dense layer of f3D, the per-L0-point head and the
//! per-pixel pass, each with its weights' offsets (specialisation
//! constants), descriptor set and pipeline.

use super::*;
use crate::core::STAT_QUERIES;
use crate::gpu::spec_words;

/// What the layer builders share while `NetworkPass::create` runs.
#[derive(Clone, Copy)]
pub(super) struct Builder<'a> {
    pub ctx: &'a Arc<Context>,
    pub w: &'a GpuWeights,
    pub levels: &'a PointLevels,
    pub x0: &'a Buffer,
    pub light_scale: &'a Buffer,
    pub features: &'a [Buffer],
    pub latent: &'a Buffer,
    pub predictions: Option<&'a Buffer>,
    pub densities: &'a Buffer,
    pub far_grid: &'a Buffer,
    pub config: &'a NetConfig,
    pub tag: &'a str,
    pub colours: u32,
    pub fin: u32,
    pub fq: u32,
    pub nc: u32,
    pub b: usize,
}

/// A compute kernel to build: its name (timings, validation), SPIR-V,
/// push-constant size and specialisation words.
struct Kernel<'k> {
    name: &'k str,
    spirv: &'static [u8],
    push_bytes: u32,
    spec: &'k [u32],
}

impl<'k> Kernel<'k> {
    /// A kernel whose push constants are one `P`.
    fn new<P, S: bytemuck::Pod>(name: &'k str, spirv: &'static [u8], spec: &'k S) -> Self {
        Kernel {
            name,
            spirv,
            push_bytes: std::mem::size_of::<P>() as u32,
            spec: spec_words(spec),
        }
    }
}

impl<'a> Builder<'a> {
    /// A set from `pool` with `buffers` bound (and the weights from float
    /// `base` at `binding`, if any), and `kernel`'s pipeline over it.
    fn bound_kernel(
        &self,
        pool: &DescriptorSets,
        buffers: &[(u32, &Buffer)],
        weights: Option<(u32, u32)>,
        kernel: Kernel,
    ) -> GpuResult<(ComputePipeline, vk::DescriptorSet)> {
        let set = pool.allocate()?;
        DescriptorWriter::default()
            .storage_buffers(buffers)
            .write(self.ctx, set);
        if let Some((binding, base)) = weights {
            bind_weights(self.ctx, self.w, set, binding, base);
        }
        let pipeline = ComputePipeline::specialised(
            self.ctx,
            kernel.name,
            kernel.spirv,
            &[pool.layout],
            kernel.push_bytes,
            kernel.spec,
        )?;
        Ok((pipeline, set))
    }

    fn buffer_of(&self, f: Features) -> &'a Buffer {
        match f {
            Features::X0 => self.x0,
            Features::Level(l) => &self.features[l],
            Features::Latent => self.latent,
        }
    }

    fn stride_of(&self, f: Features) -> u32 {
        match f {
            Features::X0 => self.fin,
            Features::Level(l) => LEVEL_STRIDES[l],
            Features::Latent => self.nc,
        }
    }

    /// One MC convolution + LeakyReLU of f3D.
    pub(super) fn conv_layer(
        &self,
        conv_pool: &DescriptorSets,
        spec: ConvSpec,
    ) -> GpuResult<Layer> {
        let Builder {
            w,
            levels,
            densities,
            tag,
            colours,
            b,
            ..
        } = *self;
        let (buffer_of, stride_of) = (|f| self.buffer_of(f), |f| self.stride_of(f));
        let k = if spec.full {
            spec.c_in * spec.c_out
        } else {
            spec.c_in
        } as usize;
        if spec.full && spec.c_out as usize % b != 0 {
            return Err(GpuError::Other(format!(
                "network {tag}: kernel-MLP block size {b} does not divide the {} outputs of {}",
                spec.c_out, spec.name
            )));
        }
        let [bb, nb, mut offsets @ ..] = conv_weights(w, spec.name, k, spec.c_out as usize, b)?;
        let base = rebase(&mut offsets);
        let [w1, b1, w2, b2, w3, b3, bias] = offsets;
        let out_buf = Features::Level(spec.out_level);
        // Blocks per dispatch (one neighbour search for all of
        // them). Full mode with B = C_OUT keeps one register
        // block whatever the group; depthwise groups would
        // multiply the registers (and llvmpipe's compile time).
        let group = if spec.full && spec.c_out as usize == b {
            nb.min(FULL_GROUP)
        } else {
            1
        };
        let constants = ConvSpecConstants {
            b: bb,
            nb,
            full: spec.full as u32,
            c_in: spec.c_in,
            c_out: spec.c_out,
            col: colours,
            in_stride: stride_of(spec.input),
            in_col: spec.in_col,
            out_stride: stride_of(out_buf),
            out_col: spec.out_col,
            w1,
            b1,
            w2,
            b2,
            w3,
            b3,
            bias,
            g: group,
        };
        let input = &levels.sets[set_of(spec.in_level)];
        let output = &levels.sets[set_of(spec.out_level)];
        let (pipeline, set) = self.bound_kernel(
            conv_pool,
            &[
                (0, &levels.counts),
                (1, &input.points),
                (2, &input.grid_starts),
                (3, &input.grid_entries),
                (4, &output.points),
                (6, densities),
                (7, buffer_of(spec.input)),
                (8, buffer_of(out_buf)),
                (9, &output.grid_entries),
            ],
            Some((5, base)),
            Kernel::new::<ConvConstants, _>(
                &format!("network {}", spec.name),
                shaders::NET_CONV_COMP,
                &constants,
            ),
        )?;
        Ok(Layer::Conv {
            spec,
            blocks: nb,
            group,
            pipeline,
            set,
        })
    }

    /// One 1x1 Dense + LeakyReLU of f3D: batch norm folded, or (the
    /// configuration's instance norm) the raw 1x1 then the norm pass.
    pub(super) fn dense_layer(
        &self,
        dense_pool: &DescriptorSets,
        norm_pool: &DescriptorSets,
        spec: DenseSpec,
    ) -> GpuResult<Layer> {
        let Builder {
            w, levels, colours, ..
        } = *self;
        let (buffer_of, stride_of) = (|f| self.buffer_of(f), |f| self.stride_of(f));
        let (d_in, d_out) = (spec.d_in as usize, spec.d_out as usize);
        let mut offsets = [
            w.tensor(&format!("{}.w", spec.name), &[d_in, d_out])?,
            w.tensor(&format!("{}.b", spec.name), &[d_out])?,
        ];
        let base = rebase(&mut offsets);
        let [dw, db] = offsets;
        let level = Features::Level(spec.level);
        let instance = self.config.instance_norm;
        let constants = DenseSpecConstants {
            col: colours,
            d_in: spec.d_in,
            d_out: spec.d_out,
            in_stride: stride_of(level),
            in_col: spec.in_col,
            out_stride: stride_of(spec.out),
            out_col: spec.out_col,
            dw,
            db,
            raw: instance as u32,
        };
        let (pipeline, set) = self.bound_kernel(
            dense_pool,
            &[
                (0, &levels.counts),
                (2, buffer_of(level)),
                (3, buffer_of(spec.out)),
            ],
            Some((1, base)),
            Kernel::new::<PointConstants, _>(
                &format!("network {}", spec.name),
                shaders::NET_DENSE_COMP,
                &constants,
            ),
        )?;
        let norm = if instance {
            let mut offsets = [
                w.tensor(&format!("{}.bn.gamma", spec.name), &[d_out])?,
                w.tensor(&format!("{}.bn.beta", spec.name), &[d_out])?,
            ];
            let base = rebase(&mut offsets);
            let [gamma, beta] = offsets;
            Some(self.bound_kernel(
                norm_pool,
                &[(0, &levels.counts), (2, buffer_of(spec.out))],
                Some((1, base)),
                Kernel::new::<PointConstants, _>(
                    &format!("network {} instance norm", spec.name),
                    shaders::NET_INSTANCE_NORM_COMP,
                    &InstanceNormSpecConstants {
                        col: colours,
                        d: spec.d_out,
                        stride: stride_of(spec.out),
                        col0: spec.out_col,
                        gamma,
                        beta,
                    },
                ),
            )?)
        } else {
            None
        };
        Ok(Layer::Dense {
            spec,
            pipeline,
            set,
            norm,
        })
    }

    /// The per-L0-point head of the ablations (2D-only `lift`, 3D-only
    /// `point_head`); none for ours.
    pub(super) fn point_head(&self, point_pool: &DescriptorSets) -> GpuResult<Option<PointLayer>> {
        let Builder {
            w,
            levels,
            x0,
            latent,
            predictions,
            config,
            tag,
            colours,
            fin,
            nc,
            ..
        } = *self;
        let variant = config.variant;
        Ok(match variant {
            Variant::Ours => None,
            Variant::TwoDOnly | Variant::ThreeDOnly => {
                let three = variant == Variant::ThreeDOnly;
                let (na, d_name, out_buf, out_stride) = if three {
                    (nc, "point_head.d", predictions.as_ref().unwrap(), 1)
                } else {
                    (0, "lift", &latent, nc)
                };
                let d_out = if three { 8 } else { nc };
                let d_out = w
                    .shape(&format!("{d_name}.b"))
                    .map(|s| s[0] as u32)
                    .unwrap_or(d_out);
                let dw = w.tensor(
                    &format!("{d_name}.w"),
                    &[(na + fin) as usize, d_out as usize],
                )?;
                let db = w.tensor(&format!("{d_name}.b"), &[d_out as usize])?;
                let (lw, lb) = if three {
                    (
                        w.tensor("point_head.out.w", &[d_out as usize, 1])?,
                        w.tensor("point_head.out.b", &[1])?,
                    )
                } else {
                    (dw, dw)
                };
                let mut offsets = [dw, db, lw, lb];
                let base = rebase(&mut offsets);
                let [dw, db, lw, lb] = offsets;
                if !three && d_out != nc {
                    return Err(GpuError::Other(format!(
                        "network {tag}: lift has {d_out} outputs, latent is {nc}"
                    )));
                }
                let (pipeline, set) = self.bound_kernel(
                    point_pool,
                    &[(0, &levels.counts), (1, latent), (2, x0), (4, out_buf)],
                    Some((3, base)),
                    Kernel::new::<PointConstants, _>(
                        &format!("network {d_name}"),
                        shaders::NET_POINT_COMP,
                        &PointSpecConstants {
                            col: colours,
                            na,
                            nx: fin,
                            d_out,
                            linear: three as u32,
                            out_stride,
                            dw,
                            db,
                            lw,
                            lb,
                            output: config.output_activation() as u32,
                        },
                    ),
                )?;
                Some(PointLayer { pipeline, set })
            }
        })
    }

    /// The per-pixel pass: f2D's gather, or the 3D-only splat.
    #[allow(clippy::type_complexity)]
    pub(super) fn pixel_pass(
        &self,
    ) -> GpuResult<(
        DescriptorSets,
        ComputePipeline,
        vk::DescriptorSet,
        Option<InstanceStats>,
    )> {
        let Builder {
            ctx,
            w,
            levels,
            light_scale,
            latent,
            predictions,
            densities,
            far_grid,
            config,
            colours,
            fq,
            nc,
            b,
            ..
        } = *self;
        let (effect, variant) = (config.effect, config.variant);
        let l0 = &levels.sets[set_of(0)];
        Ok(if variant == Variant::ThreeDOnly {
            let mut bindings = compute_bindings(5, 3);
            bindings.push((8, STORAGE, vk::ShaderStageFlags::COMPUTE));
            let pool = DescriptorSets::new(ctx, "network f2D splat", &bindings, 1)?;
            let (pipeline, set) = self.bound_kernel(
                &pool,
                &[
                    (0, &l0.points),
                    (1, &l0.grid_starts),
                    (2, &l0.grid_entries),
                    (3, predictions.as_ref().unwrap()),
                    (4, light_scale),
                    (8, far_grid),
                ],
                None,
                Kernel::new::<SplatConstants, _>(
                    "network f2D splat",
                    shaders::NET_SPLAT_COMP,
                    &SplatSpecConstants {
                        col: colours,
                        empty_value: effect.empty_splat_value(),
                        zero_without_medium: (effect == Effect::Sss) as u32,
                        fallback_weight: crate::core::SPLAT_FALLBACK_WEIGHT,
                    },
                ),
            )?;
            (pool, pipeline, set, None)
        } else {
            let instance = config.instance_norm;
            let [bb, nb, w1, b1, w2, b2, w3, b3, bias] =
                conv_weights(w, "f2d.gather", nc as usize, nc as usize, b)?;
            let hid = w.shape("f2d.d.b").map(|s| s[0]).unwrap_or(8);
            let head_norm = if instance {
                [
                    w.tensor("f2d.d.bn.gamma", &[hid])?,
                    w.tensor("f2d.d.bn.beta", &[hid])?,
                ]
            } else {
                [0; 2]
            };
            let mut offsets = [
                w1,
                b1,
                w2,
                b2,
                w3,
                b3,
                bias,
                w.tensor("f2d.bn.gamma", &[nc as usize])?,
                w.tensor("f2d.bn.beta", &[nc as usize])?,
                w.tensor("f2d.d.w", &[(nc + fq) as usize, hid])?,
                w.tensor("f2d.d.b", &[hid])?,
                w.tensor("f2d.out.w", &[hid, 1])?,
                w.tensor("f2d.out.b", &[1])?,
                head_norm[0],
                head_norm[1],
            ];
            if !instance {
                // No head norm: its slots repeat the first tensor.
                offsets[13] = offsets[0];
                offsets[14] = offsets[0];
            }
            let base = rebase(&mut offsets);
            let [w1, b1, w2, b2, w3, b3, bias, gamma, beta, dw, db, ow, ob, dgamma, dbeta] =
                offsets;
            let constants = GatherSpecConstants {
                b: bb,
                nb,
                c: nc,
                col: colours,
                fq,
                hid: hid as u32,
                w1,
                b1,
                w2,
                b2,
                w3,
                b3,
                bias,
                gamma,
                beta,
                dw,
                db,
                ow,
                ob,
                window: config.gather_window as u32,
                output: config.output_activation() as u32,
                stats: 0,
                instance: instance as u32,
                stat_max: STAT_QUERIES,
                occlusion: config.occlusion_radius.is_some() as u32,
                horizon: config.occlusion_horizon as u32,
            };
            let stat_buffers = if instance {
                let floats = |n: u32| n as u64 * 4;
                let rows = STAT_QUERIES * colours;
                let stat_rows = Buffer::new(
                    ctx,
                    "network f2D statistics rows",
                    floats(rows * (nc + fq + 1)),
                    vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                    MemoryLocation::GpuOnly,
                )?;
                let affine = Buffer::new(
                    ctx,
                    "network f2D instance norm",
                    floats(2 * (nc + hid as u32)),
                    vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                    MemoryLocation::GpuOnly,
                )?;
                Some((stat_rows, affine))
            } else {
                None
            };
            // Without instance norm 12 and 13 are bound but never read:
            // every binding of the layout is valid.
            let (rows_binding, affine_binding) = match &stat_buffers {
                Some((rows, affine)) => (rows, affine),
                None => (densities, densities),
            };
            let mut bindings = compute_bindings(7, 3);
            bindings.extend((10..17).map(|i| (i, STORAGE, vk::ShaderStageFlags::COMPUTE)));
            let pool = DescriptorSets::new(ctx, "network f2D gather", &bindings, 1)?;
            let (pipeline, set) = self.bound_kernel(
                &pool,
                &[
                    (0, &l0.points),
                    (1, &l0.grid_starts),
                    (2, &l0.grid_entries),
                    (4, densities),
                    (5, latent),
                    (6, light_scale),
                    (10, &levels.sets[0].points),
                    (11, &levels.counts),
                    (12, rows_binding),
                    (13, affine_binding),
                    (14, far_grid),
                    (15, &levels.sets[0].grid_starts),
                    (16, &levels.sets[0].grid_entries),
                ],
                Some((3, base)),
                Kernel::new::<GatherConstants, _>(
                    "network f2D gather",
                    shaders::NET_GATHER_COMP,
                    &constants,
                ),
            )?;
            let stats = if let Some((stat_rows, affine)) = stat_buffers {
                let gather_pipeline = ComputePipeline::specialised(
                    ctx,
                    "network f2D statistics queries",
                    shaders::NET_GATHER_COMP,
                    &[pool.layout],
                    std::mem::size_of::<GatherConstants>() as u32,
                    spec_words(&GatherSpecConstants {
                        stats: 1,
                        ..constants
                    }),
                )?;
                let head_pool = DescriptorSets::new(
                    ctx,
                    "network f2D head statistics",
                    &compute_bindings(4, 0),
                    1,
                )?;
                let (head_pipeline, head_set) = self.bound_kernel(
                    &head_pool,
                    &[(0, &levels.counts), (2, &stat_rows), (3, &affine)],
                    Some((1, base)),
                    Kernel::new::<(), _>(
                        "network f2D head statistics",
                        shaders::NET_HEAD_STATS_COMP,
                        &HeadStatsSpecConstants {
                            c: nc,
                            col: colours,
                            fq,
                            hid: hid as u32,
                            gamma,
                            beta,
                            dw,
                            db,
                            dgamma,
                            dbeta,
                            stat_max: STAT_QUERIES,
                        },
                    ),
                )?;
                Some(InstanceStats {
                    gather_pipeline,
                    head_pipeline,
                    head_set,
                    _head_pool: head_pool,
                    _stat_rows: stat_rows,
                    _affine: affine,
                })
            } else {
                None
            };
            (pool, pipeline, set, stats)
        })
    }
}
