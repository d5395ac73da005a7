//! Monte Carlo convolution (Hermosilla et al. 2018):
//!
//!   out(x)[c] = sum_{j in N(x)} f_j[c] * g_c((y_j - x) / r) / (pi r² rho(y_j))
//!
//! (rho: the surface sampling density at y_j, docs/point-cloud.md; on a
//! uniformly sampled flat surface pi r² rho = the expected |N(x)|, so this is
//! the original "divide by density and neighbour count", computed with one
//! density per point instead of one per pair)
//!
//! with g a small MLP on the offset, in independent blocks of B neurons
//! (3 -> B -> B -> B, ReLU, ReLU, linear). Depthwise mode: one kernel output
//! per channel (C_out = C_in). Full mode: C_in * C_out kernel outputs. An
//! empty neighbourhood gives exactly 0 (plus the bias).

use super::fused::FusedConv;
use super::pairs::Pairs;
use super::params::Params;
use candle_core::{Result, Tensor, D};

/// The kernel MLP: `outputs` = blocks * B neurons, each block independent.
pub struct KernelMlp {
    blocks: usize,
    block: usize,
    w1: Tensor, // [3, blocks * B]
    b1: Tensor, // [blocks * B]
    w2: Tensor, // [blocks, B, B]
    b2: Tensor, // [blocks, 1, B]
    w3: Tensor, // [blocks, B, B]
    b3: Tensor, // [blocks, 1, B]
}

impl KernelMlp {
    pub fn new(p: &mut Params, name: &str, outputs: usize, block: usize) -> Result<KernelMlp> {
        let blocks = outputs.div_ceil(block);
        let n = blocks * block;
        Ok(KernelMlp {
            blocks,
            block,
            w1: p.uniform(&format!("{name}.mlp.w1"), (3, n), 3)?,
            b1: p.constant(&format!("{name}.mlp.b1"), n, 0.0)?,
            w2: p.uniform(&format!("{name}.mlp.w2"), (blocks, block, block), block)?,
            b2: p.constant(&format!("{name}.mlp.b2"), (blocks, 1, block), 0.0)?,
            w3: p.uniform(&format!("{name}.mlp.w3"), (blocks, block, block), block)?,
            b3: p.constant(&format!("{name}.mlp.b3"), (blocks, 1, block), 0.0)?,
        })
    }

    /// [P, 3] offsets -> [P, blocks * B] kernel values.
    pub fn forward(&self, offsets: &Tensor) -> Result<Tensor> {
        let p = offsets.dim(0)?;
        let (nb, b) = (self.blocks, self.block);
        let h1 = offsets.matmul(&self.w1)?.broadcast_add(&self.b1)?.relu()?;
        // [P, nb*B] -> [nb, P, B] for the per-block layers.
        let h1 = h1.reshape((p, nb, b))?.transpose(0, 1)?.contiguous()?;
        let h2 = h1.matmul(&self.w2)?.broadcast_add(&self.b2)?.relu()?;
        let h3 = h2.matmul(&self.w3)?.broadcast_add(&self.b3)?;
        h3.transpose(0, 1)?.contiguous()?.reshape((p, nb * b))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConvMode {
    Depthwise,
    Full,
}

pub struct McConv {
    pub c_in: usize,
    pub c_out: usize,
    pub mode: ConvMode,
    mlp: KernelMlp,
    bias: Tensor,
}

impl McConv {
    pub fn depthwise(p: &mut Params, name: &str, channels: usize, block: usize) -> Result<McConv> {
        Ok(McConv {
            c_in: channels,
            c_out: channels,
            mode: ConvMode::Depthwise,
            mlp: KernelMlp::new(p, name, channels, block)?,
            bias: p.constant(&format!("{name}.bias"), channels, 0.0)?,
        })
    }

    pub fn full(
        p: &mut Params,
        name: &str,
        c_in: usize,
        c_out: usize,
        block: usize,
    ) -> Result<McConv> {
        Ok(McConv {
            c_in,
            c_out,
            mode: ConvMode::Full,
            mlp: KernelMlp::new(p, name, c_in * c_out, block)?,
            bias: p.constant(&format!("{name}.bias"), c_out, 0.0)?,
        })
    }

    /// Kernel values for every pair, once for all colour channels: [P, K].
    pub fn kernel(&self, pairs: &Pairs) -> Result<Tensor> {
        let k = match self.mode {
            ConvMode::Depthwise => self.c_in,
            ConvMode::Full => self.c_in * self.c_out,
        };
        let offset = if pairs.rotation == [1.0, 0.0] {
            pairs.offset.clone()
        } else {
            // Row vectors times M: x' = c x + s z, y' = y, z' = c z - s x.
            let [c, s] = pairs.rotation;
            let m = Tensor::from_vec(
                vec![c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c],
                (3, 3),
                pairs.offset.device(),
            )?
            .to_dtype(pairs.offset.dtype())?;
            pairs.offset.matmul(&m)?
        };
        let g = self.mlp.forward(&offset)?.narrow(1, 0, k)?;
        g.broadcast_mul(&pairs.weight)
    }

    /// `features`: [channels * n_in, c_in] -> [channels * n_out, c_out]:
    /// the kernel MLP and the sum in one fused op ([`FusedConv`]).
    pub fn forward(&self, features: &Tensor, pairs: &Pairs) -> Result<Tensor> {
        self.forward_with(features, pairs, false)
    }

    /// [`McConv::forward`]; `train` keeps the pairs' activations for the
    /// backward pass (memory for speed).
    pub fn forward_with(&self, features: &Tensor, pairs: &Pairs, train: bool) -> Result<Tensor> {
        if pairs.pairs == 0 {
            let rows_out = pairs.channels * pairs.n_out;
            let zeros = Tensor::zeros((rows_out, self.c_out), features.dtype(), features.device())?;
            return zeros.broadcast_add(&self.bias);
        }
        let m = &self.mlp;
        let parameters = Tensor::cat(
            &[&m.w1, &m.b1, &m.w2, &m.b2, &m.w3, &m.b3]
                .map(|t| t.flatten_all())
                .into_iter()
                .collect::<Result<Vec<_>>>()?,
            0,
        )?;
        let op = FusedConv {
            index: pairs.index.clone(),
            geometry: pairs.geometry.clone(),
            channels: pairs.channels,
            c_in: self.c_in,
            c_out: self.c_out,
            mode: self.mode,
            blocks: m.blocks,
            block: m.block,
            rotation: pairs.rotation,
            simd: FusedConv::simd_available(),
            keep_activations: train,
            saved: Default::default(),
        };
        op.apply(features, &parameters)?.broadcast_add(&self.bias)
    }

    /// [`McConv::forward`] composed of candle's own ops (index_select, the
    /// per-pair product, index_add): the fused op's oracle.
    pub fn forward_composed(&self, features: &Tensor, pairs: &Pairs) -> Result<Tensor> {
        let rows_out = pairs.channels * pairs.n_out;
        let zeros = Tensor::zeros((rows_out, self.c_out), features.dtype(), features.device())?;
        if pairs.pairs == 0 {
            return zeros.broadcast_add(&self.bias);
        }
        let g = self.kernel(pairs)?;
        // The same kernel values serve every colour channel.
        let g = if pairs.channels > 1 {
            Tensor::cat(&vec![&g; pairs.channels], 0)?
        } else {
            g
        };
        let f = features.index_select(&pairs.neighbour, 0)?; // [P*ch, c_in]
        let contrib = match self.mode {
            ConvMode::Depthwise => (f * g)?,
            ConvMode::Full => {
                let rows = f.dim(0)?;
                let g = g.reshape((rows, self.c_in, self.c_out))?;
                f.unsqueeze(D::Minus1)?.broadcast_mul(&g)?.sum(1)?
            }
        };
        zeros
            .index_add(&pairs.centre, &contrib, 0)?
            .broadcast_add(&self.bias)
    }
}
