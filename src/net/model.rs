//! The networks: f3D (MC-conv encoder-decoder on the point hierarchy, giving
//! a latent code per L0 point) and f2D (the 3D-to-2D gather convolution from
//! L0 to query points — surface points in training, pixels when rendering),
//! plus the 2D-only and 3D-only ablations. Numbers: DESIGN.md section 4.

use super::layers::{lrelu, BatchNorm, Dense, Linear};
use super::mcconv::McConv;
use super::pairs::{kernel_width, normalised_density, PairList, Pairs};
use super::params::Params;
use crate::points::PointHierarchy;
use candle_core::{DType, Device, Result, Tensor};
use glam::Vec3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Effect {
    Ao,
    Gi,
    Sss,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Variant {
    /// f3D encoder-decoder + f2D gather (the paper's method).
    Ours,
    /// No encoder-decoder: f2D gathers the raw L0 attributes.
    #[value(name = "2d-only")]
    TwoDOnly,
    /// f3D predicts per L0 point; splatted to the queries.
    #[value(name = "3d-only")]
    ThreeDOnly,
}

impl Effect {
    /// The 3D-only splat's value at a query with no L0 point in reach:
    /// the effect with no geometry nearby (AO: unoccluded; no indirect
    /// light, no subsurface light). Never NaN.
    pub fn empty_splat_value(self) -> f32 {
        match self {
            Effect::Ao => 1.0,
            Effect::Gi | Effect::Sss => 0.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Effect::Ao => "ao",
            Effect::Gi => "gi",
            Effect::Sss => "sss",
        }
    }

    /// Colour channels the single-channel network runs over.
    pub fn channels(self) -> usize {
        match self {
            Effect::Ao => 1,
            Effect::Gi | Effect::Sss => 3,
        }
    }

    /// Per-point input attributes of f3D, per channel: AO normal; GI normal,
    /// direct irradiance, albedo; SSS GI's + sigma_a, sigma_s, ior.
    pub fn point_inputs(self) -> usize {
        match self {
            Effect::Ao => 3,
            Effect::Gi => 5,
            Effect::Sss => 8,
        }
    }

    /// Per-query attributes concatenated in f2D: normal; SSS also the medium.
    pub fn query_inputs(self) -> usize {
        match self {
            Effect::Ao | Effect::Gi => 3,
            Effect::Sss => 6,
        }
    }
}

impl Variant {
    pub fn name(self) -> &'static str {
        match self {
            Variant::Ours => "ours",
            Variant::TwoDOnly => "2d-only",
            Variant::ThreeDOnly => "3d-only",
        }
    }
}

/// Radii and sizes of the architecture (world units of the unit-size scene).
#[derive(Debug, Clone, PartialEq)]
pub struct NetConfig {
    pub effect: Effect,
    pub variant: Variant,
    /// Kernel-MLP block size B.
    pub block: usize,
    /// Latent channels nc.
    pub latent: usize,
    /// KDE bandwidth (relative to the conv radius) in f3D and in f2D.
    pub h3d: f32,
    pub h2d: f32,
    /// Poisson radii of L1, L2, L3 (L0's radius r0 is a run-time knob).
    pub level_radii: [f32; 3],
    /// The L0 conv radius is this multiple of r0 (0.025 at r0 = 0.01).
    pub conv0_factor: f32,
    /// Radii of: pool L0->L1, conv L1, pool L1->L2, conv L2, pool L2->L3,
    /// conv L3, up L3->L2, up L2->L1, up L1->L0.
    pub conv_radii: [f32; 9],
    /// Receptive radius of the gather f2D (and of the 3D-only splat).
    pub gather_radius: f32,
}

impl NetConfig {
    pub fn new(effect: Effect, variant: Variant) -> NetConfig {
        NetConfig {
            effect,
            variant,
            block: 8,
            latent: 8,
            h3d: 0.25,
            h2d: 0.2,
            level_radii: [0.05, 0.15, 0.5],
            conv0_factor: 2.5,
            conv_radii: [0.05, 0.1, 0.2, 0.2, 0.4, 1.0, 0.4, 0.2, 0.1],
            gather_radius: 0.05,
        }
    }
}

/// Everything position-dependent of one forward pass, prepared on the CPU:
/// the hierarchy and the pairs of every convolution.
pub struct NetGeometry {
    pub level_sizes: Vec<usize>,
    pub queries: usize,
    /// conv0, pool01, conv1, pool12, conv2, pool23, conv3, up32, up21, up10.
    pub convs: Vec<Pairs>,
    /// L0 -> queries (the gather, or the 3D-only splat).
    pub gather: Pairs,
    pub pair_lists: Vec<PairList>,
}

impl NetGeometry {
    /// `points`: positions and normals of the samples; `l0` the Poisson radius
    /// of level 0; `queries`: positions and normals of the query points.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        config: &NetConfig,
        positions: &[Vec3],
        normals: &[Vec3],
        ids: &[u32],
        r0: f32,
        query_positions: &[Vec3],
        query_normals: &[Vec3],
        dtype: DType,
    ) -> Result<NetGeometry> {
        let radii = [
            r0,
            config.level_radii[0],
            config.level_radii[1],
            config.level_radii[2],
        ];
        let hierarchy = PointHierarchy::build(positions, ids, &radii, 0);
        let mut levels: Vec<Vec<Vec3>> = hierarchy
            .levels
            .iter()
            .map(|l| l.indices.iter().map(|&i| positions[i as usize]).collect())
            .collect();
        // Every level exists (a level may be as small as one point).
        while levels.len() < 4 {
            levels.push(levels.last().cloned().unwrap_or_default());
        }
        let l0_normals: Vec<Vec3> = hierarchy
            .levels
            .first()
            .map(|l| l.indices.iter().map(|&i| normals[i as usize]).collect())
            .unwrap_or_default();
        let c = &config.conv_radii;
        // (input level, output level, radius) of every f3D convolution.
        let specs = [
            (0, 0, config.conv0_factor * r0),
            (0, 1, c[0]),
            (1, 1, c[1]),
            (1, 2, c[2]),
            (2, 2, c[3]),
            (2, 3, c[4]),
            (3, 3, c[5]),
            (3, 2, c[6]),
            (2, 1, c[7]),
            (1, 0, c[8]),
        ];
        let channels = config.effect.channels();
        let device = Device::Cpu;
        let mut convs = Vec::new();
        let mut pair_lists = Vec::new();
        for (i, o, r) in specs {
            let sigma = kernel_width(r, config.h3d, radii[i]);
            let density = normalised_density(&levels[i], r, sigma);
            let list = PairList::build(&levels[i], &density, &levels[o], r);
            convs.push(Pairs::new(&list, channels, dtype, &device)?);
            pair_lists.push(list);
        }
        let gather_list = match config.variant {
            Variant::ThreeDOnly => splat_pairs(
                &levels[0],
                &l0_normals,
                query_positions,
                query_normals,
                config.gather_radius,
            ),
            _ => {
                let sigma = kernel_width(config.gather_radius, config.h2d, r0);
                let density = normalised_density(&levels[0], config.gather_radius, sigma);
                PairList::build(&levels[0], &density, query_positions, config.gather_radius)
            }
        };
        let gather = Pairs::new(&gather_list, channels, dtype, &device)?;
        pair_lists.push(gather_list);
        Ok(NetGeometry {
            level_sizes: levels.iter().map(|l| l.len()).collect(),
            queries: query_positions.len(),
            convs,
            gather,
            pair_lists,
        })
    }
}

/// The 3D-only splat: normal-aware weighted average of the L0 values within
/// `r`: w = max(0, n_q . n_j)² (1 - d / r)², normalised per query; a query
/// with no usable neighbour gets `Effect::empty_splat_value` (in
/// `Network::forward`).
pub fn splat_pairs(
    l0: &[Vec3],
    l0_normals: &[Vec3],
    queries: &[Vec3],
    query_normals: &[Vec3],
    r: f32,
) -> PairList {
    let grid = crate::points::HashGrid::build(l0, r);
    let mut list = PairList {
        n_in: l0.len(),
        n_out: queries.len(),
        ..Default::default()
    };
    let mut found: Vec<(u32, f32)> = Vec::new();
    for (q, (&x, &n)) in queries.iter().zip(query_normals).enumerate() {
        found.clear();
        grid.for_each_within(l0, x, r, |j, d2| {
            let facing = n.dot(l0_normals[j as usize]).max(0.0);
            let w = facing * facing * (1.0 - d2.sqrt() / r).powi(2);
            if w > 0.0 {
                found.push((j, w));
            }
        });
        found.sort_unstable_by_key(|f| f.0);
        let total: f32 = found.iter().map(|f| f.1).sum();
        for &(j, w) in &found {
            list.centre.push(q as u32);
            list.neighbour.push(j);
            list.offset.push(((l0[j as usize] - x) / r).to_array());
            list.weight.push(w / total);
        }
    }
    list
}

/// The trainable network for one effect and variant.
pub struct Network {
    pub config: NetConfig,
    f3d: Option<Encoder>,
    /// 2D-only: per-point 1x1 on the raw inputs before the gather.
    lift: Option<Dense>,
    /// 3D-only: per-L0-point prediction head.
    point_head: Option<(Dense, Linear)>,
    gather: Option<McConv>,
    gather_bn: Option<BatchNorm>,
    head: Option<(Dense, Linear)>,
}

struct Encoder {
    conv0: McConv,
    d0: Dense,
    pool01: McConv,
    d1: Dense,
    conv1: McConv,
    pool12: McConv,
    d2: Dense,
    conv2: McConv,
    pool23: McConv,
    d3: Dense,
    conv3: McConv,
    up32: McConv,
    m2: Dense,
    up21: McConv,
    m1: Dense,
    up10: McConv,
    m0: Dense,
}

impl Encoder {
    fn new(p: &mut Params, fin: usize, latent: usize, b: usize) -> Result<Encoder> {
        Ok(Encoder {
            conv0: McConv::full(p, "f3d.conv0", fin, 8, b)?,
            d0: Dense::new(p, "f3d.d0", 8, 16)?,
            pool01: McConv::depthwise(p, "f3d.pool01", 16, b)?,
            d1: Dense::new(p, "f3d.d1", 16, 16)?,
            conv1: McConv::depthwise(p, "f3d.conv1", 16, b)?,
            pool12: McConv::depthwise(p, "f3d.pool12", 32, b)?,
            d2: Dense::new(p, "f3d.d2", 32, 32)?,
            conv2: McConv::depthwise(p, "f3d.conv2", 32, b)?,
            pool23: McConv::depthwise(p, "f3d.pool23", 64, b)?,
            d3: Dense::new(p, "f3d.d3", 64, 64)?,
            conv3: McConv::depthwise(p, "f3d.conv3", 64, b)?,
            up32: McConv::depthwise(p, "f3d.up32", 64, b)?,
            m2: Dense::new(p, "f3d.m2", 64 + 64, 32)?,
            up21: McConv::depthwise(p, "f3d.up21", 32, b)?,
            m1: Dense::new(p, "f3d.m1", 32 + 32, 16)?,
            up10: McConv::depthwise(p, "f3d.up10", 16, b)?,
            m0: Dense::new(p, "f3d.m0", 16 + 16, latent)?,
        })
    }

    fn forward(&self, x0: &Tensor, g: &NetGeometry, train: bool) -> Result<Tensor> {
        let c = &g.convs;
        let c0 = lrelu(&self.conv0.forward(x0, &c[0])?)?;
        let e0 = self.d0.forward(&c0, train)?; // L0, 16
        let p1 = lrelu(&self.pool01.forward(&e0, &c[1])?)?;
        let c1 = lrelu(&self.conv1.forward(&self.d1.forward(&p1, train)?, &c[2])?)?;
        let e1 = Tensor::cat(&[&p1, &c1], 1)?; // L1, 32
        let p2 = lrelu(&self.pool12.forward(&e1, &c[3])?)?;
        let c2 = lrelu(&self.conv2.forward(&self.d2.forward(&p2, train)?, &c[4])?)?;
        let e2 = Tensor::cat(&[&p2, &c2], 1)?; // L2, 64
        let p3 = lrelu(&self.pool23.forward(&e2, &c[5])?)?;
        let e3 = lrelu(&self.conv3.forward(&self.d3.forward(&p3, train)?, &c[6])?)?; // L3, 64
        let u2 = lrelu(&self.up32.forward(&e3, &c[7])?)?;
        let m2 = self.m2.forward(&Tensor::cat(&[&u2, &e2], 1)?, train)?; // L2, 32
        let u1 = lrelu(&self.up21.forward(&m2, &c[8])?)?;
        let m1 = self.m1.forward(&Tensor::cat(&[&u1, &e1], 1)?, train)?; // L1, 16
        let u0 = lrelu(&self.up10.forward(&m1, &c[9])?)?;
        self.m0.forward(&Tensor::cat(&[&u0, &e0], 1)?, train) // L0, latent
    }
}

impl Encoder {
    fn denses(&self) -> Vec<&Dense> {
        vec![
            &self.d0, &self.d1, &self.d2, &self.d3, &self.m2, &self.m1, &self.m0,
        ]
    }
}

impl Network {
    /// Every 1x1 + batch-norm layer (their batch norms fold into the weights).
    pub fn denses(&self) -> Vec<&Dense> {
        let mut v = self.f3d.as_ref().map(|e| e.denses()).unwrap_or_default();
        v.extend(self.lift.iter());
        v.extend(self.point_head.iter().map(|(d, _)| d));
        v.extend(self.head.iter().map(|(d, _)| d));
        v
    }

    /// Batch norms that follow a convolution (exported as a per-channel affine).
    pub fn standalone_batch_norms(&self) -> Vec<&BatchNorm> {
        self.gather_bn.iter().collect()
    }

    pub fn new(config: NetConfig, p: &mut Params) -> Result<Network> {
        let fin = config.effect.point_inputs();
        let fq = config.effect.query_inputs();
        let b = config.block;
        let nc = config.latent;
        let f3d = match config.variant {
            Variant::Ours | Variant::ThreeDOnly => Some(Encoder::new(p, fin, nc, b)?),
            Variant::TwoDOnly => None,
        };
        let lift = match config.variant {
            Variant::TwoDOnly => Some(Dense::new(p, "lift", fin, nc)?),
            _ => None,
        };
        let point_head = match config.variant {
            Variant::ThreeDOnly => Some((
                Dense::new(p, "point_head.d", nc + fin, 8)?,
                Linear::new(p, "point_head.out", 8, 1)?,
            )),
            _ => None,
        };
        let (gather, gather_bn, head) = match config.variant {
            Variant::ThreeDOnly => (None, None, None),
            _ => (
                Some(McConv::depthwise(p, "f2d.gather", nc, b)?),
                Some(BatchNorm::new(p, "f2d.bn", nc)?),
                Some((
                    Dense::new(p, "f2d.d", nc + fq, 8)?,
                    Linear::new(p, "f2d.out", 8, 1)?,
                )),
            ),
        };
        Ok(Network {
            config,
            f3d,
            lift,
            point_head,
            gather,
            gather_bn,
            head,
        })
    }

    /// `x0`: [channels * N0, point_inputs] attributes of the L0 points
    /// (channel-major); `q`: [channels * Nq, query_inputs]. Returns
    /// [channels * Nq, 1]. SSS is 0 at queries without a medium (the
    /// ground: ior - 1 = -1 in their last column), where the reference is 0
    /// by construction; the GPU's gather and splat skip those pixels.
    pub fn forward(&self, x0: &Tensor, q: &Tensor, g: &NetGeometry, train: bool) -> Result<Tensor> {
        let out = self.forward_unmasked(x0, q, g, train)?;
        if self.config.effect != Effect::Sss {
            return Ok(out);
        }
        let fq = q.dim(1)?;
        let has_medium = q.narrow(1, fq - 1, 1)?.gt(-0.5)?.to_dtype(out.dtype())?;
        out * has_medium
    }

    fn forward_unmasked(
        &self,
        x0: &Tensor,
        q: &Tensor,
        g: &NetGeometry,
        train: bool,
    ) -> Result<Tensor> {
        match self.config.variant {
            Variant::ThreeDOnly => {
                let latent = self.f3d.as_ref().unwrap().forward(x0, g, train)?;
                let (d, out) = self.point_head.as_ref().unwrap();
                let v = out.forward(&d.forward(&Tensor::cat(&[&latent, x0], 1)?, train)?)?;
                // Fixed, normalised splat weights: a weighted average.
                let vals = v.index_select(&g.gather.neighbour, 0)?;
                let w = if g.gather.channels > 1 {
                    Tensor::cat(&vec![&g.gather.weight; g.gather.channels], 0)?
                } else {
                    g.gather.weight.clone()
                };
                let zeros = Tensor::zeros(
                    (g.gather.channels * g.gather.n_out, 1),
                    v.dtype(),
                    v.device(),
                )?;
                let splat = zeros.index_add(&g.gather.centre, &(vals * &w)?, 0)?;
                let fallback = self.config.effect.empty_splat_value();
                if fallback == 0.0 {
                    return Ok(splat);
                }
                // Queries without a usable neighbour get the effect's value
                // with no geometry nearby.
                let hits = zeros.index_add(&g.gather.centre, &w.ones_like()?, 0)?;
                let empty = hits.eq(0.0)?.to_dtype(v.dtype())?;
                splat + (empty * fallback as f64)?
            }
            _ => {
                let latent = match &self.f3d {
                    Some(f3d) => f3d.forward(x0, g, train)?,
                    None => self.lift.as_ref().unwrap().forward(x0, train)?,
                };
                let gathered = self.gather.as_ref().unwrap().forward(&latent, &g.gather)?;
                let gathered = lrelu(&self.gather_bn.as_ref().unwrap().forward(&gathered, train)?)?;
                let (d, out) = self.head.as_ref().unwrap();
                out.forward(&d.forward(&Tensor::cat(&[&gathered, q], 1)?, train)?)
            }
        }
    }
}
