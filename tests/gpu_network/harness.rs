//! The GPU harness of tests/gpu_network.rs: images and point sets built from
//! a CPU record, one run of the network pass, and the comparison with the
//! CPU network.

use super::*;
// ---------------------------------------------------------------------------
// GPU plumbing
// ---------------------------------------------------------------------------

pub(super) fn image(ctx: &Arc<Context>, name: &str, size: u32, format: vk::Format) -> Image {
    Image::new(
        ctx,
        ImageDesc {
            name,
            width: size,
            height: size,
            format,
            usage: vk::ImageUsageFlags::STORAGE
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::TRANSFER_SRC,
            layers: 1,
        },
    )
    .unwrap()
}

pub(super) fn copy_region(size: u32) -> vk::BufferImageCopy {
    vk::BufferImageCopy {
        buffer_offset: 0,
        buffer_row_length: 0,
        buffer_image_height: 0,
        image_subresource: vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        },
        image_offset: vk::Offset3D::default(),
        image_extent: vk::Extent3D {
            width: size,
            height: size,
            depth: 1,
        },
    }
}

/// Fills `image` with `bytes` and leaves it in GENERAL layout; `None`:
/// only the layout change.
pub(super) fn prepare_image(ctx: &Arc<Context>, image: &Image, bytes: Option<&[u8]>) {
    let staging = bytes.map(|b| {
        Buffer::with_data(
            ctx,
            "test image staging",
            vk::BufferUsageFlags::TRANSFER_SRC,
            b,
        )
        .unwrap()
    });
    one_shot(ctx, |cmd| {
        let mut t = Transition {
            image: image.image,
            range: image.full_range(),
            old: vk::ImageLayout::UNDEFINED,
            new: vk::ImageLayout::GENERAL,
            src_stage: vk::PipelineStageFlags2::NONE,
            src_access: vk::AccessFlags2::NONE,
            dst_stage: vk::PipelineStageFlags2::COMPUTE_SHADER,
            dst_access: vk::AccessFlags2::SHADER_STORAGE_READ
                | vk::AccessFlags2::SHADER_STORAGE_WRITE,
        };
        if let Some(s) = &staging {
            let mut to_dst = t;
            to_dst.new = vk::ImageLayout::TRANSFER_DST_OPTIMAL;
            to_dst.dst_stage = vk::PipelineStageFlags2::TRANSFER;
            to_dst.dst_access = vk::AccessFlags2::TRANSFER_WRITE;
            transition(&ctx.device, cmd, &[to_dst]);
            unsafe {
                ctx.device.cmd_copy_buffer_to_image(
                    cmd,
                    s.buffer,
                    image.image,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &[copy_region(image.extent.width)],
                )
            };
            t.old = vk::ImageLayout::TRANSFER_DST_OPTIMAL;
            t.src_stage = vk::PipelineStageFlags2::TRANSFER;
            t.src_access = vk::AccessFlags2::TRANSFER_WRITE;
        }
        transition(&ctx.device, cmd, &[t]);
        Ok(())
    })
    .unwrap();
}

pub(super) fn cloud_point(p: Vec3, n: Vec3, object: bool) -> CloudPoint {
    let part = if object { PART_OBJECT } else { PART_GROUND };
    CloudPoint {
        position: [p.x, p.y, p.z, part as f32],
        normal: [n.x, n.y, n.z, 0.0],
    }
}

/// Everything one GPU run needs, built from a record on the CPU.
pub(super) struct Setup {
    pub(super) levels: PointLevels,
    pub(super) x0: Buffer,
    pub(super) light_scale: Buffer,
    pub(super) query_position: Image,
    pub(super) query_normal: Image,
    pub(super) output: Image,
    pub(super) size: u32,
    /// CPU side: the network inputs and geometry, the query texels.
    pub(super) x0_cpu: Tensor,
    pub(super) q_cpu: Tensor,
    pub(super) geometry: NetGeometry,
    pub(super) texels: Vec<Texel>,
    pub(super) scale: f32,
    pub(super) n0: usize,
    pub(super) level_sizes: [usize; POINT_SETS],
    /// The area a sample stands for (the occlusion input's).
    pub(super) sample_area: f32,
    /// CPU queries whose occlusion attributes are all below 0.95.
    pub(super) occluded_queries: usize,
    /// The cloud's object samples (they come first).
    pub(super) object_samples: u32,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn setup(
    ctx: &Arc<Context>,
    config: &NetConfig,
    cloud: &Cloud,
    rec: &ObjectRecord,
    r0: f32,
    queries: Queries,
    size: u32,
    zero_x0: bool,
    texels: Option<Vec<Texel>>,
) -> Setup {
    let effect = config.effect;
    let colours = effect.channels();
    let fin = effect.point_inputs();
    // L0 and the network inputs exactly as training prepares them.
    let prepared = prepare(config, rec, r0, 1, 0.0, DType::F32).unwrap();
    let l0 = prepared.l0.clone();
    let n0 = l0.len();
    let l0_pos: Vec<Vec3> = l0.iter().map(|&i| cloud.positions[i as usize]).collect();
    let l0_nrm: Vec<Vec3> = l0.iter().map(|&i| cloud.normals[i as usize]).collect();
    // The hierarchy of NetGeometry::levels (over L0, with L0's ids).
    let radii = [
        r0,
        config.level_radii[0],
        config.level_radii[1],
        config.level_radii[2],
    ];
    let hierarchy = PointHierarchy::build(&l0_pos, &l0, &radii, 0);
    let mut level_indices: Vec<Vec<u32>> =
        hierarchy.levels.iter().map(|l| l.indices.clone()).collect();
    while level_indices.len() < 4 {
        level_indices.push(level_indices.last().cloned().unwrap_or_default());
    }
    assert_eq!(
        level_indices[0],
        (0..n0 as u32).collect::<Vec<_>>(),
        "L0 of the hierarchy is L0"
    );

    let texels = texels.unwrap_or_else(|| query_texels(cloud, &l0, queries, size));
    assert_eq!(texels.len(), (size * size) as usize);
    let live: Vec<&Texel> = texels.iter().filter(|t| t.id != 0).collect();
    // With instance norm the CPU forward leads with the renderer's f2D
    // statistics queries (every k-th surface sample: set 0 is the cloud).
    let stat_ids = if config.instance_norm && config.variant != Variant::ThreeDOnly {
        stat_query_ids(cloud.positions.len() as u32, &l0)
    } else {
        Vec::new()
    };
    // (position, normal, on the object) of every CPU query, statistics first.
    let queries: Vec<(Vec3, Vec3, bool)> = stat_ids
        .iter()
        .map(|&i| {
            let i = i as usize;
            (cloud.positions[i], cloud.normals[i], cloud.on_object[i])
        })
        .chain(
            live.iter()
                .map(|t| (t.position, round_f16(t.normal), t.id == 1)),
        )
        .collect();
    let q_pos: Vec<Vec3> = queries.iter().map(|q| q.0).collect();
    let q_nrm: Vec<Vec3> = queries.iter().map(|q| q.1).collect();
    let levels = NetGeometry::levels(config, &l0_pos, &l0, r0);
    let mut geometry = NetGeometry::from_hierarchy(
        config,
        &levels,
        &l0_pos,
        &l0_nrm,
        r0,
        &q_pos,
        &q_nrm,
        DType::F32,
    )
    .unwrap();
    geometry.stat_queries = stat_ids.len();
    // The occlusion attributes (points::occlusion) over every sample: the
    // sum, and with occlusion_horizon the horizon.
    let sample_area = record_sample_area(rec, config.ground_patch).unwrap();
    let occlusion: Option<Vec<Vec<f32>>> = config.occlusion_radius.map(|radius| {
        let ground: Vec<bool> = cloud.on_object.iter().map(|&o| !o).collect();
        let field = OcclusionField::new(
            &cloud.positions,
            &cloud.normals,
            ground,
            radius,
            sample_area,
        );
        queries
            .iter()
            .map(|&(x, n, object)| {
                field.attributes(x, n, !object, config.occlusion_horizon)
                    [..config.occlusion_inputs()]
                    .to_vec()
            })
            .collect()
    });
    let occluded_queries = occlusion.as_ref().map_or(0, |o| {
        o.iter().filter(|a| a.iter().all(|&v| v < 0.95)).count()
    });
    // Query rows as features::query_row: normal; SSS: the medium (zeros on
    // the ground); the occlusion attribute.
    let (ma, ms) = (MEDIUM.sigma_a, MEDIUM.sigma_s);
    let mut q = Vec::new();
    for k in 0..colours {
        for (j, &(_, n, object)) in queries.iter().enumerate() {
            q.extend_from_slice(&n.to_array());
            if effect == Effect::Sss {
                let m = if object {
                    [ma[k], ms[k], MEDIUM.ior]
                } else {
                    [0.0; 3]
                };
                q.push((1.0 + m[0].max(0.0)).ln());
                q.push((1.0 + m[1].max(0.0)).ln());
                q.push(m[2] - 1.0);
            }
            if let Some(o) = &occlusion {
                q.extend_from_slice(&o[j]);
            }
        }
    }
    let q_cpu = Tensor::from_vec(
        q,
        (colours * queries.len(), config.query_inputs()),
        &Device::Cpu,
    )
    .unwrap();
    let x0_cpu = if zero_x0 {
        Tensor::zeros((colours * n0, fin), DType::F32, &Device::Cpu).unwrap()
    } else {
        prepared.x0.clone()
    };

    // GPU side.
    let capacity = cloud.positions.len() as u32;
    let mut levels = PointLevels::new(ctx, capacity, MemoryLocation::CpuToGpu).unwrap();
    let mut sets = vec![(
        (0..cloud.positions.len())
            .map(|i| cloud_point(cloud.positions[i], cloud.normals[i], cloud.on_object[i]))
            .collect::<Vec<_>>(),
        (0..capacity).collect::<Vec<u32>>(),
    )];
    for idx in &level_indices {
        let samples: Vec<u32> = idx.iter().map(|&k| l0[k as usize]).collect();
        let points = samples
            .iter()
            .map(|&i| {
                let i = i as usize;
                cloud_point(cloud.positions[i], cloud.normals[i], cloud.on_object[i])
            })
            .collect();
        sets.push((points, samples));
    }
    let level_sizes: [usize; POINT_SETS] = std::array::from_fn(|s| sets[s].0.len());
    assert_eq!(&level_sizes[1..], &geometry.level_sizes[..]);
    levels.upload(&sets, grid_cell_sizes(r0, config)).unwrap();

    // x0 rows: point-major on the GPU (row i * colours + k).
    let x0_flat = to_vec(&x0_cpu);
    let mut x0_gpu = vec![0.0f32; capacity as usize * colours * fin];
    for k in 0..colours {
        for i in 0..n0 {
            let src = (k * n0 + i) * fin;
            let dst = (i * colours + k) * fin;
            x0_gpu[dst..dst + fin].copy_from_slice(&x0_flat[src..src + fin]);
        }
    }
    let x0 = storage_buffer(ctx, "test x0", &x0_gpu);
    // Without light the scale is 0 and every output would be 0; the divisor
    // (1 then) keeps the network's raw response to all-zero inputs compared.
    let scale = deeplight::net::features::light_divisor(prepared.scale);
    let light_scale = storage_buffer(ctx, "test light scale", &[scale]);

    let query_position = image(
        ctx,
        "test query position",
        size,
        vk::Format::R32G32B32A32_SFLOAT,
    );
    let query_normal = image(
        ctx,
        "test query normal",
        size,
        vk::Format::R16G16B16A16_SFLOAT,
    );
    let output = image(ctx, "test output", size, vk::Format::R32G32B32A32_SFLOAT);
    let pos_bytes: Vec<f32> = texels
        .iter()
        .flat_map(|t| [t.position.x, t.position.y, t.position.z, t.id as f32])
        .collect();
    let nrm_bytes: Vec<u16> = texels
        .iter()
        .flat_map(|t| [t.normal.x, t.normal.y, t.normal.z, 0.0].map(f16_bits))
        .collect();
    prepare_image(ctx, &query_position, Some(bytemuck::cast_slice(&pos_bytes)));
    prepare_image(ctx, &query_normal, Some(bytemuck::cast_slice(&nrm_bytes)));
    prepare_image(ctx, &output, None);
    Setup {
        levels,
        x0,
        light_scale,
        query_position,
        query_normal,
        output,
        size,
        x0_cpu,
        q_cpu,
        geometry,
        texels,
        scale,
        n0,
        level_sizes,
        sample_area,
        occluded_queries,
        object_samples: cloud.on_object.iter().take_while(|&&o| o).count() as u32,
    }
}

/// What one GPU run gave back.
pub(super) struct GpuRun {
    /// rgba per texel.
    pub(super) output: Vec<f32>,
    /// The latent buffer's first n0 * colours rows.
    pub(super) latent: Vec<f32>,
    pub(super) times: Vec<(&'static str, f64)>,
}

pub(super) fn run_gpu(
    ctx: &Arc<Context>,
    pass: &mut NetworkPass,
    s: &Setup,
    r0: f32,
    far_field: Option<FarField>,
) -> GpuRun {
    let px = (s.size * s.size) as u64;
    let out_rb = readback(ctx, "test output readback", px * 16);
    let latent = pass.latent();
    let latent_rb = readback(ctx, "test latent readback", latent.size);
    let mut timer = GpuTimer::new(ctx, 24).unwrap();
    one_shot(ctx, |cmd| {
        let mut graph = FrameGraph::begin(ctx, cmd, Some(&mut timer));
        let frame = NetworkFrame {
            levels: &s.levels,
            r0,
            medium: MEDIUM,
            far_field,
            x0: &s.x0,
            light_scale: &s.light_scale,
            query_position: &s.query_position,
            query_normal: &s.query_normal,
            output: &s.output,
            sample_area: s.sample_area,
            object_samples: s.object_samples,
        };
        pass.run(&mut graph, cmd, frame, true);
        graph.finish(cmd);
        unsafe {
            ctx.device.cmd_copy_image_to_buffer(
                cmd,
                s.output.image,
                vk::ImageLayout::GENERAL,
                out_rb.buffer,
                &[copy_region(s.size)],
            );
        }
        cmd_copy_buffer(ctx, cmd, pass.latent(), &latent_rb);
        cmd_host_read_barrier(ctx, cmd);
        Ok(())
    })
    .unwrap();
    GpuRun {
        output: bytemuck::cast_slice(out_rb.read_bytes().unwrap()).to_vec(),
        latent: bytemuck::cast_slice(latent_rb.read_bytes().unwrap()).to_vec(),
        times: timer.results().iter().map(|t| (t.name, t.ms)).collect(),
    }
}

pub(super) fn create_pass(ctx: &Arc<Context>, w: &LoadedWeights, s: &Setup) -> NetworkPass {
    NetworkPass::create(
        ctx,
        w,
        &s.levels,
        &s.x0,
        &s.light_scale,
        s.query_position.view,
        s.query_normal.view,
        s.output.view,
        vk::Extent2D {
            width: s.size,
            height: s.size,
        },
    )
    .unwrap()
}

/// Max |a - b| relative to the range of `want` (its max |value| if the
/// range is 0, exact equality if `want` is all zero).
pub(super) fn relative_error(got: &[f32], want: &[f32]) -> (f32, f32) {
    assert_eq!(got.len(), want.len());
    let lo = want.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = want.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let peak = want.iter().map(|x| x.abs()).fold(0.0, f32::max);
    let range = if hi > lo { hi - lo } else { peak };
    let worst = got
        .iter()
        .zip(want)
        .map(|(g, w)| {
            if g.is_finite() {
                (g - w).abs()
            } else {
                f32::INFINITY
            }
        })
        .fold(0.0, f32::max);
    if range == 0.0 {
        (if worst == 0.0 { 0.0 } else { f32::INFINITY }, 0.0)
    } else {
        (worst / range, range)
    }
}

pub(super) struct Outcome {
    pub(super) output_error: f32,
    pub(super) n0: usize,
    pub(super) empty_queries: usize,
    pub(super) occluded_queries: usize,
}

/// Runs `w` on the GPU and the CPU over `cloud` at `r0` and compares.
#[allow(clippy::too_many_arguments)]
pub(super) fn compare(
    ctx: &Arc<Context>,
    w: &LoadedWeights,
    cloud: &Cloud,
    rec: &ObjectRecord,
    r0: f32,
    queries: Queries,
    zero_x0: bool,
    check_latent: bool,
) -> Outcome {
    compare_far(
        ctx,
        w,
        cloud,
        rec,
        r0,
        (queries, None),
        zero_x0,
        check_latent,
    )
}

/// [`compare`] with the ground's far field on (the CPU side:
/// `FarField::apply` on the network's output at each ground texel).
#[allow(clippy::too_many_arguments)]
pub(super) fn compare_far(
    ctx: &Arc<Context>,
    w: &LoadedWeights,
    cloud: &Cloud,
    rec: &ObjectRecord,
    r0: f32,
    (queries, far_field): (Queries, Option<FarField>),
    zero_x0: bool,
    check_latent: bool,
) -> Outcome {
    let config = &w.net.config;
    let tag = format!(
        "{} {} r0 = {r0} {queries:?}{}{}",
        config.effect.name(),
        config.variant.name(),
        if zero_x0 { " x0 = 0" } else { "" },
        if far_field.is_some() {
            " far field"
        } else {
            ""
        }
    );
    let s = setup(
        ctx, config, cloud, rec, r0, queries, QUERY_SIZE, zero_x0, None,
    );
    let mut pass = create_pass(ctx, w, &s);
    let gpu = run_gpu(ctx, &mut pass, &s, r0, far_field);
    let colours = config.effect.channels();

    // CPU reference: [colours * Nq, 1], channel-major; times the light scale.
    let cpu = to_vec(
        &w.net
            .forward(&s.x0_cpu, &s.q_cpu, &s.geometry, false)
            .unwrap(),
    );
    let nq = s.texels.iter().filter(|t| t.id != 0).count();
    assert_eq!(cpu.len(), colours * nq);
    let mut got = Vec::new();
    let mut want = Vec::new();
    let mut q = 0;
    for (t, texel) in s.texels.iter().enumerate() {
        let rgba = &gpu.output[t * 4..t * 4 + 4];
        assert!(
            rgba.iter().all(|v| v.is_finite()),
            "{tag}: texel {t} {rgba:?}"
        );
        if texel.id == 0 {
            assert_eq!(rgba, &[0.0; 4], "{tag}: id-0 texel {t}");
            continue;
        }
        assert_eq!(rgba[3], 1.0, "{tag}: alpha of texel {t}");
        for (c, v) in rgba[..3].iter().enumerate() {
            let k = if colours == 1 { 0 } else { c };
            got.push(*v);
            let net = cpu[k * nq + q] * s.scale;
            want.push(match far_field {
                Some(f) if texel.id == 2 => f.apply(texel.position, net),
                _ => net,
            });
        }
        q += 1;
    }
    let (output_error, range) = relative_error(&got, &want);
    if !gpu.times.is_empty() {
        let names: Vec<&str> = gpu.times.iter().map(|t| t.0).collect();
        assert_eq!(names, [F3D, F2D], "{tag}: timer scopes");
    }
    let empty_queries = s
        .geometry
        .pair_lists
        .last()
        .map(|g| {
            // The statistics queries lead the CPU's queries.
            let mut has = vec![false; s.geometry.queries];
            for &c in &g.centre {
                has[c as usize] = true;
            }
            has[s.geometry.stat_queries..]
                .iter()
                .filter(|h| !**h)
                .count()
        })
        .unwrap_or(0);

    let latent_error = check_latent.then(|| {
        let cpu_latent = to_vec(&cpu_latent(w, &s.x0_cpu, &s.geometry));
        let nc = config.latent;
        let mut gpu_latent = Vec::new();
        for k in 0..colours {
            for i in 0..s.n0 {
                let row = i * colours + k;
                gpu_latent.extend_from_slice(&gpu.latent[row * nc..row * nc + nc]);
            }
        }
        assert!(
            cpu_latent.iter().any(|v| *v != 0.0),
            "{tag}: latent all zero"
        );
        relative_error(&gpu_latent, &cpu_latent).0
    });
    eprintln!(
        "{tag}: levels {:?}, {nq} queries ({empty_queries} with an empty gather), output range {range:.4}, \
         max error / range {output_error:.2e}, latent {latent_error:?}, GPU {:?}",
        s.level_sizes, gpu.times
    );
    assert!(
        output_error <= TOLERANCE,
        "{tag}: GPU output differs from the CPU network by {output_error:.3e} of the range {range}"
    );
    if let Some(e) = latent_error {
        assert!(
            e <= TOLERANCE,
            "{tag}: latent codes differ by {e:.3e} of their range"
        );
    }
    drop(pass);
    Outcome {
        output_error,
        n0: s.n0,
        empty_queries,
        occluded_queries: s.occluded_queries,
    }
}
