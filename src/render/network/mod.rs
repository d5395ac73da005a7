//! The trained network on the GPU (docs/gpu-network.md): f3D, the Monte
//! Carlo convolution encoder-decoder over the point hierarchy
//! ([`super::point_levels::PointLevels`]), and f2D, the per-pixel gather of
//! the L0 latent codes, as Vulkan compute passes. The CPU network in
//! `src/net/` is the oracle (tests/gpu_network.rs checks the two agree).
//!
//! One frame ([`NetworkPass::run`]: the passes [`record::F3d`] and [`record::F2d`]):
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

mod build;
pub mod layers;
mod record;

pub use record::{F2d, F3d, NetworkFrame};
pub mod weights;

use self::layers::{ConvSpec, DenseSpec, Features, Step, LEVEL_STRIDES};
use self::weights::GpuWeights;
use super::point_levels::{GridParams, PointLevels, POINT_SETS};
use crate::core::weights_file::WeightsSource;
use crate::core::{kernel_width, Effect, NetConfig, Variant};
use crate::gpu::ComputePipeline;
use crate::gpu::{
    compute_bindings, Buffer, Context, DescriptorSets, DescriptorWriter, GpuError, GpuResult,
};
use crate::shaders;
use ash::vk;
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

crate::gpu_struct! {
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
}

crate::gpu_struct! {
    struct ConvConstants {
        grid: GridParams,
        out_set: u32,
        density_offset: u32,
        radius: f32,
        area: f32,
        block: u32,
        pad: [u32; 3],
    }
}

crate::gpu_struct! {
    struct PointConstants {
        set_index: u32,
        pad: [u32; 3],
    }
}

crate::gpu_struct! {
    struct GatherConstants {
        grid: GridParams,
        extent: [u32; 2],
        radius: f32,
        area: f32,
        density_offset: u32,
        far_value: f32,
        far_bounce: u32,
        ground_from: u32,
        medium_a: [f32; 4],
        medium_s: [f32; 4],
        far_lo: [f32; 4],
        far_hi: [f32; 4],
        occlusion: [f32; 4],
    }
}

crate::gpu_struct! {
    struct SplatConstants {
        grid: GridParams,
        extent: [u32; 2],
        radius: f32,
        far_bounce: u32,
        far_lo: [f32; 4],
        far_hi: [f32; 4],
    }
}

// Specialisation constants: field i is `constant_id = i` of the shader (a
// u32 word each; floats by their bits, bools as VkBool32), checked against
// the GLSL by tests/gpu_layouts.rs.
crate::gpu_struct! {
    struct ConvSpecConstants {
        b: u32,
        nb: u32,
        full: u32,
        c_in: u32,
        c_out: u32,
        col: u32,
        in_stride: u32,
        in_col: u32,
        out_stride: u32,
        out_col: u32,
        w1: u32,
        b1: u32,
        w2: u32,
        b2: u32,
        w3: u32,
        b3: u32,
        bias: u32,
        g: u32,
    }
}

crate::gpu_struct! {
    struct DenseSpecConstants {
        col: u32,
        d_in: u32,
        d_out: u32,
        in_stride: u32,
        in_col: u32,
        out_stride: u32,
        out_col: u32,
        dw: u32,
        db: u32,
        raw: u32,
    }
}

crate::gpu_struct! {
    struct InstanceNormSpecConstants {
        col: u32,
        d: u32,
        stride: u32,
        col0: u32,
        gamma: u32,
        beta: u32,
    }
}

crate::gpu_struct! {
    struct PointSpecConstants {
        col: u32,
        na: u32,
        nx: u32,
        d_out: u32,
        linear: u32,
        out_stride: u32,
        dw: u32,
        db: u32,
        lw: u32,
        lb: u32,
        output: u32,
    }
}

crate::gpu_struct! {
    struct SplatSpecConstants {
        col: u32,
        empty_value: f32,
        zero_without_medium: u32,
        fallback_weight: f32,
    }
}

crate::gpu_struct! {
    struct GatherSpecConstants {
        b: u32,
        nb: u32,
        c: u32,
        col: u32,
        fq: u32,
        hid: u32,
        w1: u32,
        b1: u32,
        w2: u32,
        b2: u32,
        w3: u32,
        b3: u32,
        bias: u32,
        gamma: u32,
        beta: u32,
        dw: u32,
        db: u32,
        ow: u32,
        ob: u32,
        window: u32,
        output: u32,
        stats: u32,
        instance: u32,
        stat_max: u32,
        occlusion: u32,
        horizon: u32,
    }
}

crate::gpu_struct! {
    struct HeadStatsSpecConstants {
        c: u32,
        col: u32,
        fq: u32,
        hid: u32,
        gamma: u32,
        beta: u32,
        dw: u32,
        db: u32,
        dgamma: u32,
        dbeta: u32,
        stat_max: u32,
    }
}

/// f2D's instance norm: the statistics queries' gather, their rows and the
/// head-statistics pass that turns them into the affine maps the pixel
/// pipeline reads.
struct InstanceStats {
    gather_pipeline: ComputePipeline,
    head_pipeline: ComputePipeline,
    head_set: vk::DescriptorSet,
    _head_pool: DescriptorSets,
    /// Per statistics query and colour: C gathered values + bias, FQ
    /// attributes, 1 (0: an L0 member, not counted).
    _stat_rows: Buffer,
    /// [scale C, shift C, head scale HID, head shift HID].
    _affine: Buffer,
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
        pipeline: ComputePipeline,
        set: vk::DescriptorSet,
    },
    Dense {
        spec: DenseSpec,
        pipeline: ComputePipeline,
        set: vk::DescriptorSet,
        /// Instance norm + LeakyReLU after the raw 1x1 (one workgroup).
        norm: Option<(ComputePipeline, vk::DescriptorSet)>,
    },
}

/// The per-L0-point head: 2D-only `lift` or 3D-only `point_head`.
struct PointLayer {
    pipeline: ComputePipeline,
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
    density_pipeline: ComputePipeline,
    density_sets: [vk::DescriptorSet; 4],
    pixel_pipeline: ComputePipeline,
    pixel_set: vk::DescriptorSet,
    instance_stats: Option<InstanceStats>,
    _density_pool: DescriptorSets,
    _conv_pool: DescriptorSets,
    _dense_pool: DescriptorSets,
    _norm_pool: DescriptorSets,
    _point_pool: DescriptorSets,
    _pixel_pool: DescriptorSets,
    weights: GpuWeights,
    densities: Buffer,
    features: Vec<Buffer>,
    latent: Buffer,
    predictions: Option<Buffer>,
    /// GI's bounce grid (written by the far field's pass, read by f2D);
    /// one header texel for the other effects.
    far_grid: Buffer,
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
        let fq = config.query_inputs() as u32;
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

        let grid_texels = if effect == Effect::Gi {
            crate::core::far_field::BOUNCE_TEXELS.pow(2) as u64
        } else {
            0
        };
        let far_grid = Buffer::new(
            ctx,
            "network f2D GI bounce grid",
            (grid_texels + 1) * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_SRC
                | vk::BufferUsageFlags::TRANSFER_DST,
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
        let density_pipeline = ComputePipeline::specialised(
            ctx,
            "network density",
            shaders::NET_DENSITY_COMP,
            &[density_pool.layout],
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
        let norm_pool = DescriptorSets::new(
            ctx,
            "network f3D instance norm",
            &compute_bindings(3, 0),
            (steps.len() - n_convs).max(1) as u32,
        )?;
        let builder = build::Builder {
            ctx,
            w,
            levels,
            x0,
            light_scale,
            features: &features,
            latent: &latent,
            predictions: predictions.as_ref(),
            densities: &densities,
            far_grid: &far_grid,
            config: &config,
            tag: &tag,
            colours,
            fin,
            fq,
            nc,
            b,
        };
        let mut layers = Vec::new();
        for step in steps {
            match step {
                Step::Conv(spec) => layers.push(builder.conv_layer(&conv_pool, spec)?),
                Step::Dense(spec) => {
                    layers.push(builder.dense_layer(&dense_pool, &norm_pool, spec)?)
                }
            }
        }

        // Per-L0-point heads.
        let point_pool =
            DescriptorSets::new(ctx, "network point head", &compute_bindings(5, 0), 1)?;
        let point = builder.point_head(&point_pool)?;

        // The per-pixel pass.
        let (pixel_pool, pixel_pipeline, pixel_set, instance_stats) = builder.pixel_pass()?;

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
            instance_stats,
            _density_pool: density_pool,
            _conv_pool: conv_pool,
            _dense_pool: dense_pool,
            _norm_pool: norm_pool,
            _point_pool: point_pool,
            _pixel_pool: pixel_pool,
            weights: gpu_weights,
            densities,
            features,
            latent,
            predictions,
            far_grid,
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
    /// in GENERAL layout when the pass records.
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

    /// With `on`, f3D times every layer as its own scope (named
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

    /// GI's bounce grid, which f2D reads on the far ground
    /// ([`crate::render::bounce_far_field`] writes it).
    pub fn far_grid(&self) -> &Buffer {
        &self.far_grid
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
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    use crate::gpu::PushConstantBlock as Block;
    vec![
        Block::of::<DensityConstants>(&["net_density.comp"]),
        Block::of::<ConvConstants>(&["net_conv.comp"]),
        Block::of::<PointConstants>(&[
            "net_dense.comp",
            "net_point.comp",
            "net_instance_norm.comp",
        ]),
        Block::of::<GatherConstants>(&["net_gather.comp"]),
        Block::of::<SplatConstants>(&["net_splat.comp"]),
    ]
}

/// The specialisation constants of the network's shaders (tests/gpu_layouts.rs).
pub(crate) fn spec_constant_blocks() -> Vec<crate::gpu::SpecConstantBlock> {
    use crate::gpu::SpecConstantBlock as Block;
    vec![
        Block::of::<ConvSpecConstants>("net_conv.comp"),
        Block::of::<DenseSpecConstants>("net_dense.comp"),
        Block::of::<InstanceNormSpecConstants>("net_instance_norm.comp"),
        Block::of::<PointSpecConstants>("net_point.comp"),
        Block::of::<SplatSpecConstants>("net_splat.comp"),
        Block::of::<GatherSpecConstants>("net_gather.comp"),
        Block::of::<HeadStatsSpecConstants>("net_head_stats.comp"),
    ]
}
