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
    pub config: &'a NetConfig,
    pub tag: &'a str,
    pub colours: u32,
    pub fin: u32,
    pub fq: u32,
    pub nc: u32,
    pub b: usize,
}

impl<'a> Builder<'a> {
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
            ctx,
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
        let set = conv_pool.allocate()?;
        let input = &levels.sets[set_of(spec.in_level)];
        DescriptorWriter::default()
            .buffer(0, STORAGE, &levels.counts)
            .buffer(1, STORAGE, &input.points)
            .buffer(2, STORAGE, &input.grid_starts)
            .buffer(3, STORAGE, &input.grid_entries)
            .buffer(4, STORAGE, &levels.sets[set_of(spec.out_level)].points)
            .buffer(6, STORAGE, densities)
            .buffer(7, STORAGE, buffer_of(spec.input))
            .buffer(8, STORAGE, buffer_of(out_buf))
            .buffer(
                9,
                STORAGE,
                &levels.sets[set_of(spec.out_level)].grid_entries,
            )
            .write(ctx, set);
        bind_weights(ctx, w, set, 5, base);
        let pipeline = ComputePipeline::specialised(
            ctx,
            &format!("network {}", spec.name),
            shaders::NET_CONV_COMP,
            &[conv_pool.layout],
            std::mem::size_of::<ConvConstants>() as u32,
            spec_words(&constants),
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
            ctx,
            w,
            levels,
            colours,
            ..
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
        let set = dense_pool.allocate()?;
        DescriptorWriter::default()
            .buffer(0, STORAGE, &levels.counts)
            .buffer(2, STORAGE, buffer_of(level))
            .buffer(3, STORAGE, buffer_of(spec.out))
            .write(ctx, set);
        bind_weights(ctx, w, set, 1, base);
        let pipeline = ComputePipeline::specialised(
            ctx,
            &format!("network {}", spec.name),
            shaders::NET_DENSE_COMP,
            &[dense_pool.layout],
            std::mem::size_of::<PointConstants>() as u32,
            spec_words(&constants),
        )?;
        let norm = if instance {
            let mut offsets = [
                w.tensor(&format!("{}.bn.gamma", spec.name), &[d_out])?,
                w.tensor(&format!("{}.bn.beta", spec.name), &[d_out])?,
            ];
            let base = rebase(&mut offsets);
            let [gamma, beta] = offsets;
            let norm_set = norm_pool.allocate()?;
            DescriptorWriter::default()
                .buffer(0, STORAGE, &levels.counts)
                .buffer(2, STORAGE, buffer_of(spec.out))
                .write(ctx, norm_set);
            bind_weights(ctx, w, norm_set, 1, base);
            let norm_pipeline = ComputePipeline::specialised(
                ctx,
                &format!("network {} instance norm", spec.name),
                shaders::NET_INSTANCE_NORM_COMP,
                &[norm_pool.layout],
                std::mem::size_of::<PointConstants>() as u32,
                spec_words(&InstanceNormSpecConstants {
                    col: colours,
                    d: spec.d_out,
                    stride: stride_of(spec.out),
                    col0: spec.out_col,
                    gamma,
                    beta,
                }),
            )?;
            Some((norm_pipeline, norm_set))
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
            ctx,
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
                let set = point_pool.allocate()?;
                DescriptorWriter::default()
                    .buffer(0, STORAGE, &levels.counts)
                    .buffer(1, STORAGE, latent)
                    .buffer(2, STORAGE, x0)
                    .buffer(4, STORAGE, out_buf)
                    .write(ctx, set);
                bind_weights(ctx, w, set, 3, base);
                let pipeline = ComputePipeline::specialised(
                    ctx,
                    &format!("network {d_name}"),
                    shaders::NET_POINT_COMP,
                    &[point_pool.layout],
                    std::mem::size_of::<PointConstants>() as u32,
                    spec_words(&PointSpecConstants {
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
                    }),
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
            let pool = DescriptorSets::new(ctx, "network f2D splat", &compute_bindings(5, 3), 1)?;
            let set = pool.allocate()?;
            DescriptorWriter::default()
                .buffer(0, STORAGE, &l0.points)
                .buffer(1, STORAGE, &l0.grid_starts)
                .buffer(2, STORAGE, &l0.grid_entries)
                .buffer(3, STORAGE, predictions.as_ref().unwrap())
                .buffer(4, STORAGE, light_scale)
                .write(ctx, set);
            let pipeline = ComputePipeline::specialised(
                ctx,
                "network f2D splat",
                shaders::NET_SPLAT_COMP,
                &[pool.layout],
                std::mem::size_of::<SplatConstants>() as u32,
                spec_words(&SplatSpecConstants {
                    col: colours,
                    empty_value: effect.empty_splat_value(),
                    zero_without_medium: (effect == Effect::Sss) as u32,
                    fallback_weight: crate::core::SPLAT_FALLBACK_WEIGHT,
                }),
            )?;
            (pool, pipeline, set, None)
        } else {
            let instance = config.instance_norm;
            let mut bindings = compute_bindings(7, 3);
            bindings.extend((10..14).map(|i| (i, STORAGE, vk::ShaderStageFlags::COMPUTE)));
            let pool = DescriptorSets::new(ctx, "network f2D gather", &bindings, 1)?;
            let set = pool.allocate()?;
            DescriptorWriter::default()
                .buffer(0, STORAGE, &l0.points)
                .buffer(1, STORAGE, &l0.grid_starts)
                .buffer(2, STORAGE, &l0.grid_entries)
                .buffer(4, STORAGE, densities)
                .buffer(5, STORAGE, latent)
                .buffer(6, STORAGE, light_scale)
                .write(ctx, set);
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
            bind_weights(ctx, w, set, 3, base);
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
            };
            let pipeline = ComputePipeline::specialised(
                ctx,
                "network f2D gather",
                shaders::NET_GATHER_COMP,
                &[pool.layout],
                std::mem::size_of::<GatherConstants>() as u32,
                spec_words(&constants),
            )?;
            let stats = if instance {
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
                DescriptorWriter::default()
                    .buffer(10, STORAGE, &levels.sets[0].points)
                    .buffer(11, STORAGE, &levels.counts)
                    .buffer(12, STORAGE, &stat_rows)
                    .buffer(13, STORAGE, &affine)
                    .write(ctx, set);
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
                let head_set = head_pool.allocate()?;
                DescriptorWriter::default()
                    .buffer(0, STORAGE, &levels.counts)
                    .buffer(2, STORAGE, &stat_rows)
                    .buffer(3, STORAGE, &affine)
                    .write(ctx, head_set);
                bind_weights(ctx, w, head_set, 1, base);
                let head_pipeline = ComputePipeline::specialised(
                    ctx,
                    "network f2D head statistics",
                    shaders::NET_HEAD_STATS_COMP,
                    &[head_pool.layout],
                    0,
                    spec_words(&HeadStatsSpecConstants {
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
                    }),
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
                // Bound but never read: every binding of the layout is valid.
                DescriptorWriter::default()
                    .buffer(10, STORAGE, &levels.sets[0].points)
                    .buffer(11, STORAGE, &levels.counts)
                    .buffer(12, STORAGE, densities)
                    .buffer(13, STORAGE, densities)
                    .write(ctx, set);
                None
            };
            (pool, pipeline, set, stats)
        })
    }
}
