//! The networks: f3D (MC-conv encoder-decoder on the point hierarchy, giving
//! a latent code per L0 point) and f2D (the 3D-to-2D gather convolution from
//! L0 to query points — surface points in training, pixels when rendering),
//! plus the 2D-only and 3D-only ablations. Numbers: docs/learned-shading.md.

use super::layers::{lrelu, BatchNorm, Dense, Linear};
use super::mcconv::McConv;
use super::pairs::{kernel_width, normalised_density, PairList, Pairs};
use super::params::Params;
use crate::points::{kde_density, PointHierarchy};
use candle_core::{DType, Device, Result, Tensor};
use glam::Vec3;
use rayon::prelude::*;

pub use crate::core::{Effect, NetConfig, OutputActivation, Variant};

/// The output layer's activation on a tensor (the GPU's `OUTPUT` constant).
pub fn apply_output(activation: OutputActivation, y: &Tensor) -> Result<Tensor> {
    match activation {
        OutputActivation::Linear => Ok(y.clone()),
        OutputActivation::Sigmoid => candle_nn::ops::sigmoid(y),
        // max(y, 0) + ln(1 + e^-|y|): no overflow for large |y|.
        OutputActivation::Softplus => y.relu()? + (y.abs()?.neg()?.exp()? + 1.0)?.log()?,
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
    /// 3D-only: the weight of the no-geometry value at each query
    /// ([`SPLAT_FALLBACK_WEIGHT`] over the query's total), per channel row;
    /// empty for the other variants.
    pub splat_fallback: Vec<f32>,
    /// The first this many queries only give f2D's instance-norm statistics
    /// (the renderer's statistics queries, [`crate::core::stat_query_ids`]):
    /// the forward drops their outputs. 0: every query is both.
    pub stat_queries: usize,
}

impl NetGeometry {
    /// A copy sharing the tensors and indices (cheap), without the CPU pair
    /// lists (kept for tests and counts, not needed to run the network).
    pub fn clone_shallow(&self) -> NetGeometry {
        NetGeometry {
            level_sizes: self.level_sizes.clone(),
            queries: self.queries,
            convs: self.convs.clone(),
            gather: self.gather.clone(),
            pair_lists: Vec::new(),
            splat_fallback: self.splat_fallback.clone(),
            stat_queries: self.stat_queries,
        }
    }

    /// Pairs over every convolution and the gather.
    pub fn pair_count(&self) -> usize {
        self.convs.iter().map(|p| p.pairs).sum::<usize>() + self.gather.pairs
    }

    /// Approximate bytes held: per pair the tensors (indices per channel,
    /// offset, weight), the fused op's index and geometry, and the CPU list.
    pub fn bytes(&self) -> usize {
        let per = |p: &Pairs| p.pairs * (8 * p.channels + 16 + 16 + 16);
        let lists: usize = self.pair_lists.iter().map(|l| 24 * l.len()).sum();
        self.convs.iter().map(per).sum::<usize>() + per(&self.gather) + lists
    }

    /// The levels [`NetGeometry::from_hierarchy`] is built on for samples
    /// at `positions` (with `ids`): level 0 a Poisson-disk set at `r0`, then
    /// the configuration's L1..L3.
    pub fn levels(config: &NetConfig, positions: &[Vec3], ids: &[u32], r0: f32) -> PointHierarchy {
        let radii = [
            r0,
            config.level_radii[0],
            config.level_radii[1],
            config.level_radii[2],
        ];
        PointHierarchy::build(positions, ids, &radii, 0)
    }

    /// [`NetGeometry::levels`] for `positions` that already are a
    /// Poisson-disk set at `r0` (training's L0): level 0 is all of them (a
    /// Poisson set at r0 of such a set is itself), so only L1..L3 are drawn.
    pub fn levels_on_l0(
        config: &NetConfig,
        positions: &[Vec3],
        ids: &[u32],
        r0: f32,
    ) -> PointHierarchy {
        let above = PointHierarchy::build(positions, ids, &config.level_radii, 0);
        let mut hierarchy = PointHierarchy {
            levels: vec![crate::points::Level {
                radius: r0,
                indices: (0..positions.len() as u32).collect(),
            }],
        };
        hierarchy.levels.extend(above.levels);
        hierarchy
    }

    /// The geometry for a given selection of the levels (`hierarchy`:
    /// indices into `positions`, level 0 first), on these positions: the
    /// CPU oracle of the renderer's stable selection, whose levels are
    /// chosen once on the rest pose and keep their members while the
    /// object deforms.
    #[allow(clippy::too_many_arguments)]
    pub fn from_hierarchy(
        config: &NetConfig,
        hierarchy: &PointHierarchy,
        positions: &[Vec3],
        normals: &[Vec3],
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
        // Convolutions on one level mostly share their kernel width (it is
        // clamped to the level's spacing): one density estimate per
        // distinct (level, width), then the pair lists, all in parallel.
        let sigmas: Vec<(usize, f32)> = specs
            .iter()
            .map(|&(i, _, r)| (i, kernel_width(r, config.h3d, radii[i])))
            .collect();
        let mut distinct = sigmas.clone();
        distinct.sort_by(|a, b| (a.0, a.1).partial_cmp(&(b.0, b.1)).unwrap());
        distinct.dedup();
        let densities: Vec<Vec<f32>> = distinct
            .par_iter()
            .map(|&(i, sigma)| kde_density(&levels[i], sigma))
            .collect();
        let density_of =
            |key: (usize, f32)| &densities[distinct.iter().position(|&d| d == key).unwrap()];
        let built: Vec<(Pairs, PairList)> = specs
            .par_iter()
            .zip(&sigmas)
            .map(|(&(i, o, r), &key)| {
                // normalised_density: the KDE times the disc area pi r².
                let area = std::f32::consts::PI * r * r;
                let density: Vec<f32> = density_of(key).iter().map(|d| d * area).collect();
                let list = PairList::build(&levels[i], &density, &levels[o], r);
                Ok((Pairs::new(&list, channels, dtype, &device)?, list))
            })
            .collect::<Result<_>>()?;
        let (convs, mut pair_lists): (Vec<Pairs>, Vec<PairList>) = built.into_iter().unzip();
        let mut splat_fallback = Vec::new();
        let gather_list = match config.variant {
            Variant::ThreeDOnly => {
                let (list, fallback) = splat_pairs(
                    &levels[0],
                    &l0_normals,
                    query_positions,
                    query_normals,
                    config.gather_radius,
                );
                for _ in 0..channels {
                    splat_fallback.extend_from_slice(&fallback);
                }
                list
            }
            _ => {
                let sigma = kernel_width(config.gather_radius, config.h2d, r0);
                let r = config.gather_radius;
                let density = match distinct.iter().position(|&d| d == (0, sigma)) {
                    Some(k) => {
                        let area = std::f32::consts::PI * r * r;
                        densities[k].iter().map(|d| d * area).collect()
                    }
                    None => normalised_density(&levels[0], r, sigma),
                };
                let mut list =
                    PairList::build(&levels[0], &density, query_positions, config.gather_radius);
                if config.gather_window {
                    list.apply_window();
                }
                list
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
            splat_fallback,
            stat_queries: 0,
        })
    }
}

pub use crate::core::SPLAT_FALLBACK_WEIGHT;

/// The 3D-only splat: normal-aware weighted average of the L0 values within
/// `r`: w = max(0, n_q . n_j)² (1 - d / r)², averaged together with the
/// no-geometry value at weight [`SPLAT_FALLBACK_WEIGHT`] (in
/// `Network::forward`). Returns the pairs, their weights divided by the
/// query's total, and per query the fallback's share of that total.
pub fn splat_pairs(
    l0: &[Vec3],
    l0_normals: &[Vec3],
    queries: &[Vec3],
    query_normals: &[Vec3],
    r: f32,
) -> (PairList, Vec<f32>) {
    let grid = crate::points::HashGrid::build(l0, r);
    let mut list = PairList {
        n_in: l0.len(),
        n_out: queries.len(),
        ..Default::default()
    };
    let mut found: Vec<(u32, f32)> = Vec::new();
    let mut fallback = Vec::with_capacity(queries.len());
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
        let total: f32 = found.iter().map(|f| f.1).sum::<f32>() + SPLAT_FALLBACK_WEIGHT;
        for &(j, w) in &found {
            list.centre.push(q as u32);
            list.neighbour.push(j);
            list.offset.push(((l0[j as usize] - x) / r).to_array());
            list.weight.push(w / total);
        }
        fallback.push(SPLAT_FALLBACK_WEIGHT / total);
    }
    (list, fallback)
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
        let c0 = lrelu(&self.conv0.forward_with(x0, &c[0], train)?)?;
        let e0 = self.d0.forward(&c0, train)?; // L0, 16
        let (p1, c1) = down(&self.pool01, &self.d1, &self.conv1, &e0, &c[1..3], train)?;
        let e1 = Tensor::cat(&[&p1, &c1], 1)?; // L1, 32
        let (p2, c2) = down(&self.pool12, &self.d2, &self.conv2, &e1, &c[3..5], train)?;
        let e2 = Tensor::cat(&[&p2, &c2], 1)?; // L2, 64
        let (_, e3) = down(&self.pool23, &self.d3, &self.conv3, &e2, &c[5..7], train)?; // L3, 64
        let m2 = up(&self.up32, &self.m2, &e3, &e2, &c[7], train)?; // L2, 32
        let m1 = up(&self.up21, &self.m1, &m2, &e1, &c[8], train)?; // L1, 16
        up(&self.up10, &self.m0, &m1, &e0, &c[9], train) // L0, latent
    }
}

/// One level down f3D's encoder: the pooled `x` and the convolution of its
/// 1x1 layer (`pairs`: the pooling's, then the convolution's).
fn down(
    pool: &McConv,
    d: &Dense,
    conv: &McConv,
    x: &Tensor,
    pairs: &[Pairs],
    train: bool,
) -> Result<(Tensor, Tensor)> {
    let p = lrelu(&pool.forward_with(x, &pairs[0], train)?)?;
    let c = lrelu(&conv.forward_with(&d.forward(&p, train)?, &pairs[1], train)?)?;
    Ok((p, c))
}

/// One level up f3D's decoder: `x` carried up, joined with the level's
/// encoder features `skip`, through the 1x1 layer `d`.
fn up(
    conv: &McConv,
    d: &Dense,
    x: &Tensor,
    skip: &Tensor,
    pairs: &Pairs,
    train: bool,
) -> Result<Tensor> {
    let u = lrelu(&conv.forward_with(x, pairs, train)?)?;
    d.forward(&Tensor::cat(&[&u, skip], 1)?, train)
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
        let mut v = self.encoder_denses();
        v.extend(self.lift.iter());
        v.extend(self.point_head.iter().map(|(d, _)| d));
        v.extend(self.head.iter().map(|(d, _)| d));
        v
    }

    /// f3D's 1x1 layers.
    pub fn encoder_denses(&self) -> Vec<&Dense> {
        self.f3d.as_ref().map(|e| e.denses()).unwrap_or_default()
    }

    /// The layers normalised by each object's own statistics at inference
    /// (`config.instance_norm`; never folded): f3D's 1x1 layers, f2D's batch
    /// norm and head. The ablations' per-point heads keep running statistics.
    pub fn instance_norms(&self) -> Vec<&BatchNorm> {
        if !self.config.instance_norm {
            return Vec::new();
        }
        let mut v: Vec<&BatchNorm> = self.encoder_denses().into_iter().map(|d| &d.bn).collect();
        v.extend(self.gather_bn.iter());
        v.extend(self.head.iter().map(|(d, _)| &d.bn));
        v
    }

    fn is_instance(&self, bn: &BatchNorm) -> bool {
        self.instance_norms().iter().any(|b| b.name == bn.name)
    }

    /// The 1x1 layers whose batch norm folds into their weights on export.
    pub fn folding_denses(&self) -> Vec<&Dense> {
        self.denses()
            .into_iter()
            .filter(|d| !self.is_instance(&d.bn))
            .collect()
    }

    /// The standalone batch norms exported as a folded per-channel affine.
    pub fn folding_batch_norms(&self) -> Vec<&BatchNorm> {
        self.standalone_batch_norms()
            .into_iter()
            .filter(|b| !self.is_instance(b))
            .collect()
    }

    /// Inference normalises f2D's queries by each object's own statistics
    /// (`own`) or by the running ones (`bench bn-r0` compares them).
    pub fn set_f2d_own_stats(&self, own: bool) {
        for bn in self
            .gather_bn
            .iter()
            .chain(self.head.iter().map(|(d, _)| &d.bn))
        {
            bn.own_stats.set(own);
        }
    }

    /// Inference normalises f3D's points by each object's own statistics
    /// (`own`) or by the running ones (`bench bn-r0` compares them).
    pub fn set_encoder_own_stats(&self, own: bool) {
        for d in self.encoder_denses() {
            d.bn.own_stats.set(own);
        }
    }

    /// Batch norms that follow a convolution (exported as a per-channel affine).
    pub fn standalone_batch_norms(&self) -> Vec<&BatchNorm> {
        self.gather_bn.iter().collect()
    }

    /// Every batch norm: the 1x1 layers' then the standalone ones (the
    /// layers whose running statistics a checkpoint keeps).
    pub fn batch_norms(&self) -> Vec<&BatchNorm> {
        let mut v: Vec<&BatchNorm> = self.denses().into_iter().map(|d| &d.bn).collect();
        v.extend(self.standalone_batch_norms());
        v
    }

    pub fn new(config: NetConfig, p: &mut Params) -> Result<Network> {
        let fin = config.effect.point_inputs();
        let fq = config.query_inputs();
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
        let net = Network {
            config,
            f3d,
            lift,
            point_head,
            gather,
            gather_bn,
            head,
        };
        for bn in net.instance_norms() {
            bn.own_stats.set(true);
        }
        Ok(net)
    }

    /// `x0`: [channels * N0, point_inputs] attributes of the L0 points
    /// (channel-major); `q`: [channels * Nq, query_inputs]. Returns
    /// [channels * Nq, 1]. SSS is 0 at queries without a medium (the
    /// ground: ior - 1 = -1 in their last column), where the reference is 0
    /// by construction; the GPU's gather and splat skip those pixels.
    /// The first `g.stat_queries` queries only give statistics: their rows
    /// are not in the result.
    pub fn forward(&self, x0: &Tensor, q: &Tensor, g: &NetGeometry, train: bool) -> Result<Tensor> {
        let out = self.forward_unmasked(x0, q, g, train)?;
        let out = if self.config.effect != Effect::Sss {
            out
        } else {
            let fq = q.dim(1)?;
            let has_medium = q.narrow(1, fq - 1, 1)?.gt(-0.5)?.to_dtype(out.dtype())?;
            (out * has_medium)?
        };
        match self.query_rows(g, false) {
            Some(rows) => out.index_select(&rows, 0),
            None => Ok(out),
        }
    }

    /// Per channel block of the query rows: the statistics queries'
    /// (`stats`) or the others'; None when every query is both.
    fn query_rows(&self, g: &NetGeometry, stats: bool) -> Option<Tensor> {
        if g.stat_queries == 0 {
            return None;
        }
        let n = g.queries;
        let rows: Vec<u32> = (0..self.config.effect.channels())
            .flat_map(|k| {
                let range = if stats {
                    0..g.stat_queries
                } else {
                    g.stat_queries..n
                };
                range.map(move |j| (k * n + j) as u32)
            })
            .collect();
        let len = rows.len();
        Some(Tensor::from_vec(rows, len, &Device::Cpu).expect("an index tensor"))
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
                let v = apply_output(self.config.output_activation(), &v)?;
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
                // The effect's value with no geometry nearby, at its small
                // weight in the average (all of it without a usable point).
                let share =
                    Tensor::from_slice(&g.splat_fallback, (g.splat_fallback.len(), 1), v.device())?
                        .to_dtype(v.dtype())?;
                splat + (share * fallback as f64)?
            }
            _ => {
                let latent = match &self.f3d {
                    Some(f3d) => f3d.forward(x0, g, train)?,
                    None => self.lift.as_ref().unwrap().forward(x0, train)?,
                };
                let gathered_raw = self
                    .gather
                    .as_ref()
                    .unwrap()
                    .forward_with(&latent, &g.gather, train)?;
                let stat_rows = self.query_rows(g, true);
                let stat_rows = stat_rows.as_ref();
                let gathered = self.gather_bn.as_ref().unwrap();
                let gathered = lrelu(&gathered.forward_rows(&gathered_raw, train, stat_rows)?)?;
                let (d, out) = self.head.as_ref().unwrap();
                let h = d.forward_rows(&Tensor::cat(&[&gathered, q], 1)?, train, stat_rows)?;
                let y = out.forward(&h)?;
                apply_output(self.config.output_activation(), &y)
            }
        }
    }
}
