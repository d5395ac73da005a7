//! The trained network on the GPU (docs/gpu-network.md): f3D, the Monte
//! Carlo convolution encoder-decoder over the point hierarchy
//! ([`super::point_levels::PointLevels`]), and f2D, the per-pixel gather of
//! the L0 latent codes, as Vulkan compute passes. The CPU network in
//! `src/net/` is the oracle (tests/gpu_network.rs checks the two agree).
//!
//! One frame ([`NetworkPass::cmd_run`]):
//! 1. density: the KDE of every distinct (point set, kernel width) the
//!    convolutions use, one thread per point;
//! 2. f3D: the ten convolutions (one dispatch per kernel-MLP block, or per
//!    group of blocks in full mode) and the seven 1x1 Dense layers of the
//!    encoder-decoder in the order of `Encoder::forward` (2D-only: the
//!    `lift` Dense instead; 3D-only: + the per-point head);
//! 3. f2D: one thread per pixel, the gather + head (3D-only: the splat).
//!
//! Per-point work is dispatched indirectly from the counts the hierarchy
//! pass writes; the host never needs to know how many points a level has.

pub mod layers;
pub mod pipeline;
pub mod weights;

use self::layers::{ConvSpec, DenseSpec, Features, Step, LEVEL_STRIDES};
use self::pipeline::NetPipeline;
use self::weights::GpuWeights;
use super::point_levels::{GridParams, PointLevels, POINT_SETS};
use crate::core::weights_file::WeightsSource;
use crate::core::{kernel_width, Effect, NetConfig, Variant};
use crate::gpu::{
    compute_bindings, memory_barrier, Buffer, Context, DescriptorSets, DescriptorWriter, GpuError,
    GpuResult, GpuTimer,
};
use crate::shaders;
use ash::vk;
use bytemuck::{Pod, Zeroable};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Timer scope of the density + f3D (+ per-point heads) passes.
pub const F3D: &str = "f3D";
/// Timer scope of the per-pixel pass.
pub const F2D: &str = "f2D";

/// The participating medium of the object (SSS query attributes; ignored
/// by AO and GI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryMedium {
    pub sigma_a: [f32; 3],
    pub sigma_s: [f32; 3],
    pub ior: f32,
}

impl Default for QueryMedium {
    fn default() -> QueryMedium {
        QueryMedium {
            sigma_a: [0.0; 3],
            sigma_s: [0.0; 3],
            ior: 1.0,
        }
    }
}

impl QueryMedium {
    /// The network's medium attributes (as `features::medium_row`):
    /// (ln(1 + sigma_a), 0) and (ln(1 + sigma_s), ior - 1).
    fn attributes(&self) -> ([f32; 4], [f32; 4]) {
        let ln1p = |x: f32| (1.0 + x.max(0.0)).ln();
        let a = self.sigma_a.map(ln1p);
        let s = self.sigma_s.map(ln1p);
        ([a[0], a[1], a[2], 0.0], [s[0], s[1], s[2], self.ior - 1.0])
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct DensityConstants {
    grid: GridParams,
    set_index: u32,
    offset: u32,
    support: f32,
    two_sigma2: f32,
    norm: f32,
    plane: f32,
    pad: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ConvConstants {
    grid: GridParams,
    out_set: u32,
    density_offset: u32,
    radius: f32,
    area: f32,
    block: u32,
    pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct PointConstants {
    set_index: u32,
    pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GatherConstants {
    grid: GridParams,
    extent: [u32; 2],
    radius: f32,
    area: f32,
    density_offset: u32,
    pad: [u32; 3],
    medium_a: [f32; 4],
    medium_s: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SplatConstants {
    grid: GridParams,
    extent: [u32; 2],
    radius: f32,
    pad: u32,
}

/// pi r², as `normalised_density` computes it.
fn disc_area(r: f32) -> f32 {
    std::f32::consts::PI * r * r
}

/// Point set of level `l` (L0 = set 1).
fn set_of(level: usize) -> usize {
    level + 1
}

enum Layer {
    Conv {
        spec: ConvSpec,
        blocks: u32,
        group: u32,
        pipeline: NetPipeline,
        set: vk::DescriptorSet,
    },
    Dense {
        spec: DenseSpec,
        pipeline: NetPipeline,
        set: vk::DescriptorSet,
    },
}

/// The per-L0-point head: 2D-only `lift` or 3D-only `point_head`.
struct PointLayer {
    pipeline: NetPipeline,
    set: vk::DescriptorSet,
}

/// The kernel-MLP offsets of MC conv `name` with `k` kernel outputs and
/// `c_out` biases, checked against the weights: [B, NB, W1, B1, W2, B2, W3,
/// B3, BIAS].
fn conv_weights(
    w: &GpuWeights,
    name: &str,
    k: usize,
    c_out: usize,
    b: usize,
) -> GpuResult<[u32; 9]> {
    let nb = k.div_ceil(b);
    let n = nb * b;
    Ok([
        b as u32,
        nb as u32,
        w.tensor(&format!("{name}.mlp.w1"), &[3, n])?,
        w.tensor(&format!("{name}.mlp.b1"), &[n])?,
        w.tensor(&format!("{name}.mlp.w2"), &[nb, b, b])?,
        w.tensor(&format!("{name}.mlp.b2"), &[nb, 1, b])?,
        w.tensor(&format!("{name}.mlp.w3"), &[nb, b, b])?,
        w.tensor(&format!("{name}.mlp.b3"), &[nb, 1, b])?,
        w.tensor(&format!("{name}.bias"), &[c_out])?,
    ])
}

/// Rebases tensor offsets on the layer's first tensor: returns that base
/// (where the layer binds the weights buffer); `offsets` become relative.
fn rebase(offsets: &mut [u32]) -> u32 {
    let base = offsets.iter().copied().min().unwrap_or(0);
    for o in offsets.iter_mut() {
        *o -= base;
    }
    base
}

/// Binds the weights from float `base` on at `binding` of `set`.
fn bind_weights(ctx: &Context, w: &GpuWeights, set: vk::DescriptorSet, binding: u32, base: u32) {
    let info = [w.range_from(base)];
    let write = vk::WriteDescriptorSet::default()
        .dst_set(set)
        .dst_binding(binding)
        .descriptor_type(STORAGE)
        .buffer_info(&info);
    unsafe { ctx.device.update_descriptor_sets(&[write], &[]) };
}

/// The network of one effect and variant on the GPU, bound to one
/// [`PointLevels`], one x0 buffer and one set of query/output images.
pub struct NetworkPass {
    pub config: NetConfig,
    colours: u32,
    capacity: u32,
    counts: vk::Buffer,
    extent: vk::Extent2D,
    layers: Vec<Layer>,
    point: Option<PointLayer>,
    density_pipeline: NetPipeline,
    density_sets: [vk::DescriptorSet; 4],
    pixel_pipeline: NetPipeline,
    pixel_set: vk::DescriptorSet,
    _density_pool: DescriptorSets,
    _conv_pool: DescriptorSets,
    _dense_pool: DescriptorSets,
    _point_pool: DescriptorSets,
    _pixel_pool: DescriptorSets,
    weights: GpuWeights,
    densities: Buffer,
    features: Vec<Buffer>,
    latent: Buffer,
    predictions: Option<Buffer>,
    layer_timing: bool,
    ctx: Arc<Context>,
}

/// Kernel-MLP blocks per dispatch of a full-mode conv (see net_conv.comp).
const FULL_GROUP: u32 = 4;

const STORAGE: vk::DescriptorType = vk::DescriptorType::STORAGE_BUFFER;

impl NetworkPass {
    /// Builds the passes for `weights` over `levels`. `x0`: float[capacity *
    /// colours * point_inputs] (row i * colours + k, the columns of
    /// `features::point_row`); `light_scale`: one f32. The images: see
    /// [`NetworkPass::set_images`].
    #[allow(clippy::too_many_arguments)]
    pub fn create(
        ctx: &Arc<Context>,
        weights: &impl WeightsSource,
        levels: &PointLevels,
        x0: &Buffer,
        light_scale: &Buffer,
        query_position: vk::ImageView,
        query_normal: vk::ImageView,
        output: vk::ImageView,
        extent: vk::Extent2D,
    ) -> GpuResult<NetworkPass> {
        let weights = weights.weights_file();
        let weights = weights.as_ref();
        let config = weights.config.clone();
        let effect = config.effect;
        let variant = config.variant;
        let tag = format!("{} {}", effect.name(), variant.name());
        let colours = effect.channels() as u32;
        let fin = effect.point_inputs() as u32;
        let fq = effect.query_inputs() as u32;
        let nc = config.latent as u32;
        let b = config.block;
        let capacity = levels.capacity;
        let gpu_weights = GpuWeights::upload(ctx, weights)?;
        let w = &gpu_weights;

        let x0_bytes = capacity as u64 * colours as u64 * fin as u64 * 4;
        if x0.size < x0_bytes {
            return Err(GpuError::Other(format!(
                "network {tag}: x0 buffer '{}' holds {} bytes, {x0_bytes} needed for {capacity} points",
                x0.name, x0.size
            )));
        }
        if light_scale.size < 4 {
            return Err(GpuError::Other(format!(
                "network {tag}: light scale buffer '{}' is empty",
                light_scale.name
            )));
        }

        let max_range = ctx.capabilities.max_storage_buffer_range as u64;
        let feature_buffer = |name: &str, stride: u32| -> GpuResult<Buffer> {
            let bytes = capacity as u64 * colours as u64 * stride as u64 * 4;
            if bytes > max_range {
                return Err(GpuError::Other(format!(
                    "network {tag}: '{name}' would need {bytes} bytes for {capacity} points, \
                     over the device's storage-buffer range ({max_range}): use fewer samples"
                )));
            }
            Buffer::new(
                ctx,
                name,
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
            )
        };
        let has_f3d = variant != Variant::TwoDOnly;
        let steps = if has_f3d {
            layers::encoder(fin, nc)
        } else {
            Vec::new()
        };
        let mut features = Vec::new();
        if has_f3d {
            for (l, &stride) in LEVEL_STRIDES.iter().enumerate() {
                features.push(feature_buffer(&format!("network L{l} features"), stride)?);
            }
        }
        let latent = feature_buffer("network L0 latent", nc)?;
        let predictions = if variant == Variant::ThreeDOnly {
            Some(feature_buffer("network L0 predictions", 1)?)
        } else {
            None
        };
        // One density slot (capacity floats) per conv at most, plus the gather.
        let n_convs = steps.iter().filter(|s| matches!(s, Step::Conv(_))).count();
        let density_bytes = (n_convs as u64 + 1) * capacity as u64 * 4;
        if density_bytes > max_range {
            return Err(GpuError::Other(format!(
                "network {tag}: densities for {capacity} points exceed the storage-buffer range"
            )));
        }
        let densities = Buffer::new(
            ctx,
            "network densities",
            density_bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;

        // Density: one descriptor set per level.
        let density_pool = DescriptorSets::new(ctx, "network density", &compute_bindings(5, 0), 4)?;
        let mut density_sets = [vk::DescriptorSet::null(); 4];
        for (l, set) in density_sets.iter_mut().enumerate() {
            *set = density_pool.allocate()?;
            let s = &levels.sets[set_of(l)];
            DescriptorWriter::default()
                .buffer(0, STORAGE, &levels.counts)
                .buffer(1, STORAGE, &s.points)
                .buffer(2, STORAGE, &s.grid_starts)
                .buffer(3, STORAGE, &s.grid_entries)
                .buffer(4, STORAGE, &densities)
                .write(ctx, *set);
        }
        let density_pipeline = NetPipeline::new(
            ctx,
            "network density",
            shaders::NET_DENSITY_COMP,
            density_pool.layout,
            std::mem::size_of::<DensityConstants>() as u32,
            &[],
        )?;

        // f3D: convolutions and Dense layers.
        let conv_pool = DescriptorSets::new(
            ctx,
            "network f3D conv",
            &compute_bindings(10, 0),
            n_convs.max(1) as u32,
        )?;
        let dense_pool = DescriptorSets::new(
            ctx,
            "network f3D dense",
            &compute_bindings(4, 0),
            (steps.len() - n_convs).max(1) as u32,
        )?;
        let buffer_of = |f: Features| -> &Buffer {
            match f {
                Features::X0 => x0,
                Features::Level(l) => &features[l],
                Features::Latent => &latent,
            }
        };
        let stride_of = |f: Features| -> u32 {
            match f {
                Features::X0 => fin,
                Features::Level(l) => LEVEL_STRIDES[l],
                Features::Latent => nc,
            }
        };
        let mut layers = Vec::new();
        for step in steps {
            match step {
                Step::Conv(spec) => {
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
                    let [bb, nb, mut offsets @ ..] =
                        conv_weights(w, spec.name, k, spec.c_out as usize, b)?;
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
                    let constants = [
                        bb,
                        nb,
                        spec.full as u32,
                        spec.c_in,
                        spec.c_out,
                        colours,
                        stride_of(spec.input),
                        spec.in_col,
                        stride_of(out_buf),
                        spec.out_col,
                        w1,
                        b1,
                        w2,
                        b2,
                        w3,
                        b3,
                        bias,
                        group,
                    ];
                    let set = conv_pool.allocate()?;
                    let input = &levels.sets[set_of(spec.in_level)];
                    DescriptorWriter::default()
                        .buffer(0, STORAGE, &levels.counts)
                        .buffer(1, STORAGE, &input.points)
                        .buffer(2, STORAGE, &input.grid_starts)
                        .buffer(3, STORAGE, &input.grid_entries)
                        .buffer(4, STORAGE, &levels.sets[set_of(spec.out_level)].points)
                        .buffer(6, STORAGE, &densities)
                        .buffer(7, STORAGE, buffer_of(spec.input))
                        .buffer(8, STORAGE, buffer_of(out_buf))
                        .buffer(
                            9,
                            STORAGE,
                            &levels.sets[set_of(spec.out_level)].grid_entries,
                        )
                        .write(ctx, set);
                    bind_weights(ctx, w, set, 5, base);
                    let pipeline = NetPipeline::new(
                        ctx,
                        &format!("network {}", spec.name),
                        shaders::NET_CONV_COMP,
                        conv_pool.layout,
                        std::mem::size_of::<ConvConstants>() as u32,
                        &constants,
                    )?;
                    layers.push(Layer::Conv {
                        spec,
                        blocks: nb,
                        group,
                        pipeline,
                        set,
                    });
                }
                Step::Dense(spec) => {
                    let (d_in, d_out) = (spec.d_in as usize, spec.d_out as usize);
                    let mut offsets = [
                        w.tensor(&format!("{}.w", spec.name), &[d_in, d_out])?,
                        w.tensor(&format!("{}.b", spec.name), &[d_out])?,
                    ];
                    let base = rebase(&mut offsets);
                    let [dw, db] = offsets;
                    let level = Features::Level(spec.level);
                    let constants = [
                        colours,
                        spec.d_in,
                        spec.d_out,
                        stride_of(level),
                        spec.in_col,
                        stride_of(spec.out),
                        spec.out_col,
                        dw,
                        db,
                    ];
                    let set = dense_pool.allocate()?;
                    DescriptorWriter::default()
                        .buffer(0, STORAGE, &levels.counts)
                        .buffer(2, STORAGE, buffer_of(level))
                        .buffer(3, STORAGE, buffer_of(spec.out))
                        .write(ctx, set);
                    bind_weights(ctx, w, set, 1, base);
                    let pipeline = NetPipeline::new(
                        ctx,
                        &format!("network {}", spec.name),
                        shaders::NET_DENSE_COMP,
                        dense_pool.layout,
                        std::mem::size_of::<PointConstants>() as u32,
                        &constants,
                    )?;
                    layers.push(Layer::Dense {
                        spec,
                        pipeline,
                        set,
                    });
                }
            }
        }

        // Per-L0-point heads.
        let point_pool =
            DescriptorSets::new(ctx, "network point head", &compute_bindings(5, 0), 1)?;
        let point = match variant {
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
                    .buffer(1, STORAGE, &latent)
                    .buffer(2, STORAGE, x0)
                    .buffer(4, STORAGE, out_buf)
                    .write(ctx, set);
                bind_weights(ctx, w, set, 3, base);
                let pipeline = NetPipeline::new(
                    ctx,
                    &format!("network {d_name}"),
                    shaders::NET_POINT_COMP,
                    point_pool.layout,
                    std::mem::size_of::<PointConstants>() as u32,
                    &[
                        colours,
                        na,
                        fin,
                        d_out,
                        three as u32,
                        out_stride,
                        dw,
                        db,
                        lw,
                        lb,
                        config.output_activation() as u32,
                    ],
                )?;
                Some(PointLayer { pipeline, set })
            }
        };

        // The per-pixel pass.
        let l0 = &levels.sets[set_of(0)];
        let (pixel_pool, pixel_pipeline, pixel_set) = if variant == Variant::ThreeDOnly {
            let pool = DescriptorSets::new(ctx, "network f2D splat", &compute_bindings(5, 3), 1)?;
            let set = pool.allocate()?;
            DescriptorWriter::default()
                .buffer(0, STORAGE, &l0.points)
                .buffer(1, STORAGE, &l0.grid_starts)
                .buffer(2, STORAGE, &l0.grid_entries)
                .buffer(3, STORAGE, predictions.as_ref().unwrap())
                .buffer(4, STORAGE, light_scale)
                .write(ctx, set);
            let pipeline = NetPipeline::new(
                ctx,
                "network f2D splat",
                shaders::NET_SPLAT_COMP,
                pool.layout,
                std::mem::size_of::<SplatConstants>() as u32,
                // Spec constants are raw 32-bit words: the float's bits.
                &[
                    colours,
                    effect.empty_splat_value().to_bits(),
                    (effect == Effect::Sss) as u32,
                    crate::core::SPLAT_FALLBACK_WEIGHT.to_bits(),
                ],
            )?;
            (pool, pipeline, set)
        } else {
            let pool = DescriptorSets::new(ctx, "network f2D gather", &compute_bindings(7, 3), 1)?;
            let set = pool.allocate()?;
            DescriptorWriter::default()
                .buffer(0, STORAGE, &l0.points)
                .buffer(1, STORAGE, &l0.grid_starts)
                .buffer(2, STORAGE, &l0.grid_entries)
                .buffer(4, STORAGE, &densities)
                .buffer(5, STORAGE, &latent)
                .buffer(6, STORAGE, light_scale)
                .write(ctx, set);
            let [bb, nb, w1, b1, w2, b2, w3, b3, bias] =
                conv_weights(w, "f2d.gather", nc as usize, nc as usize, b)?;
            let hid = w.shape("f2d.d.b").map(|s| s[0]).unwrap_or(8);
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
            ];
            let base = rebase(&mut offsets);
            bind_weights(ctx, w, set, 3, base);
            let mut constants = vec![bb, nb, nc, colours, fq, hid as u32];
            constants.extend_from_slice(&offsets);
            constants.push(config.gather_window as u32);
            constants.push(config.output_activation() as u32);
            let pipeline = NetPipeline::new(
                ctx,
                "network f2D gather",
                shaders::NET_GATHER_COMP,
                pool.layout,
                std::mem::size_of::<GatherConstants>() as u32,
                &constants,
            )?;
            (pool, pipeline, set)
        };

        gpu_weights.check_all_requested()?;
        let mut pass = NetworkPass {
            config,
            colours,
            capacity,
            counts: levels.counts.buffer,
            extent,
            layers,
            point,
            density_pipeline,
            density_sets,
            pixel_pipeline,
            pixel_set,
            _density_pool: density_pool,
            _conv_pool: conv_pool,
            _dense_pool: dense_pool,
            _point_pool: point_pool,
            _pixel_pool: pixel_pool,
            weights: gpu_weights,
            densities,
            features,
            latent,
            predictions,
            layer_timing: false,
            ctx: ctx.clone(),
        };
        pass.set_images(query_position, query_normal, output, extent);
        Ok(pass)
    }

    /// Binds the query and output images (after a resize; the descriptor
    /// set must not be in use by a pending command buffer).
    /// `query_position`: rgba32f (xyz position, w = id: 0 nothing, 1 object,
    /// 2 ground); `query_normal`: rgba16f (xyz unit normal); `output`:
    /// rgba32f (rgb = the effect, a = 1; 0 where id = 0). All STORAGE images,
    /// in GENERAL layout when `cmd_run` records.
    pub fn set_images(
        &mut self,
        query_position: vk::ImageView,
        query_normal: vk::ImageView,
        output: vk::ImageView,
        extent: vk::Extent2D,
    ) {
        let first = if self.config.variant == Variant::ThreeDOnly {
            5
        } else {
            7
        };
        DescriptorWriter::default()
            .storage_image(first, query_position)
            .storage_image(first + 1, query_normal)
            .storage_image(first + 2, output)
            .write(&self.ctx, self.pixel_set);
        self.extent = extent;
    }

    /// With `on`, `cmd_run` times every layer as its own scope (named
    /// "density", the layer's tensor prefix, e.g. "f3d.conv0", then "f2D")
    /// instead of one "f3D" scope: for profiling.
    pub fn set_layer_timing(&mut self, on: bool) {
        self.layer_timing = on;
    }

    pub fn effect(&self) -> Effect {
        self.config.effect
    }

    /// Colour channels the network runs over (1 for AO, 3 for GI and SSS).
    pub fn colours(&self) -> u32 {
        self.colours
    }

    /// The densities, `slot * capacity + i` (see [`NetworkPass::density_plan`]).
    pub fn densities(&self) -> &Buffer {
        &self.densities
    }

    /// The L0 latent codes (float, row i * colours + k, nc per row).
    pub fn latent(&self) -> &Buffer {
        &self.latent
    }

    /// 3D-only: the per-L0-point predictions (one float per row i * colours + k).
    pub fn point_predictions(&self) -> Option<&Buffer> {
        self.predictions.as_ref()
    }

    /// The per-level feature buffers (empty for 2D-only).
    pub fn level_features(&self) -> &[Buffer] {
        &self.features
    }

    pub fn weights(&self) -> &GpuWeights {
        &self.weights
    }

    /// The distinct (level, kernel width) pairs whose density is computed at
    /// Poisson radius `r0`, and for every conv in order (then the gather)
    /// its slot.
    pub fn density_plan(&self, r0: f32) -> (Vec<(usize, f32)>, Vec<usize>) {
        let c = &self.config;
        let radii = [r0, c.level_radii[0], c.level_radii[1], c.level_radii[2]];
        let mut slots: Vec<(usize, f32)> = Vec::new();
        let mut uses = Vec::new();
        let mut slot = |level: usize, sigma: f32| -> usize {
            match slots
                .iter()
                .position(|&(l, s)| l == level && s.to_bits() == sigma.to_bits())
            {
                Some(i) => i,
                None => {
                    slots.push((level, sigma));
                    slots.len() - 1
                }
            }
        };
        for layer in &self.layers {
            if let Layer::Conv { spec, .. } = layer {
                let r = self.conv_radius(spec, r0);
                let sigma = kernel_width(r, c.h3d, radii[spec.in_level]);
                uses.push(slot(spec.in_level, sigma));
            }
        }
        if c.variant != Variant::ThreeDOnly {
            uses.push(slot(0, kernel_width(c.gather_radius, c.h2d, r0)));
        }
        (slots, uses)
    }

    fn conv_radius(&self, spec: &ConvSpec, r0: f32) -> f32 {
        match spec.radius {
            None => self.config.conv0_factor * r0,
            Some(i) => self.config.conv_radii[i],
        }
    }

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
