//! 1x1 layers (per-point linear maps) with batch norm, and LeakyReLU.

use super::fused::{column_stats, BatchNormTrain};
use super::params::Params;
use candle_core::{DType, Result, Tensor};
use std::cell::{Cell, RefCell};
use std::sync::Arc;

pub const LEAKY_SLOPE: f64 = 0.2;
pub const BN_EPS: f64 = 1e-5;
const BN_MOMENTUM: f64 = 0.1;

pub fn lrelu(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?
        .apply_op1(super::fused::LeakyRelu { slope: LEAKY_SLOPE })
}

pub struct Linear {
    pub w: Tensor, // [in, out]
    pub b: Tensor, // [out]
}

impl Linear {
    pub fn new(p: &mut Params, name: &str, c_in: usize, c_out: usize) -> Result<Linear> {
        Ok(Linear {
            w: p.uniform(&format!("{name}.w"), (c_in, c_out), c_in)?,
            b: p.constant(&format!("{name}.b"), c_out, 0.0)?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.matmul(&self.w)?.broadcast_add(&self.b)
    }
}

/// Batch norm over the points (rows). Running statistics are kept for
/// inference, where the layer is a fixed per-channel affine map (folded into
/// the preceding 1x1 layer on export where there is one).
pub struct BatchNorm {
    pub name: String,
    /// Exported/loaded weights: the layer is the affine x * gamma + beta.
    pub folded: Cell<bool>,
    /// Inference normalises by the input's own statistics (instance norm:
    /// training's per-object batch is one object) instead of the running ones.
    pub own_stats: Cell<bool>,
    pub gamma: Tensor,
    pub beta: Tensor,
    pub running_mean: RefCell<Tensor>,
    pub running_var: RefCell<Tensor>,
}

impl BatchNorm {
    pub fn new(p: &mut Params, name: &str, c: usize) -> Result<BatchNorm> {
        let gamma = p.constant(&format!("{name}.gamma"), c, 1.0)?;
        let beta = p.constant(&format!("{name}.beta"), c, 0.0)?;
        let zeros = Tensor::zeros(c, p.dtype, &p.device)?;
        let ones = Tensor::ones(c, p.dtype, &p.device)?;
        Ok(BatchNorm {
            name: name.to_string(),
            folded: Cell::new(false),
            own_stats: Cell::new(false),
            gamma,
            beta,
            running_mean: RefCell::new(zeros),
            running_var: RefCell::new(ones),
        })
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.forward_rows(x, train, None)
    }

    /// [`BatchNorm::forward`]; with own statistics at inference, taken over
    /// `stat_rows` of `x` (None: all rows).
    pub fn forward_rows(
        &self,
        x: &Tensor,
        train: bool,
        stat_rows: Option<&Tensor>,
    ) -> Result<Tensor> {
        if self.folded.get() {
            return x.broadcast_mul(&self.gamma)?.broadcast_add(&self.beta);
        }
        if !train && self.own_stats.get() {
            let s = match stat_rows {
                Some(rows) => x.index_select(rows, 0)?,
                None => x.clone(),
            };
            if s.dim(0)? == 0 {
                return Ok(x.clone());
            }
            // Sums of the offsets from the first row (as the GPU sums them):
            // a constant column then has exactly zero deviations and gives
            // beta, instead of its rounding noise scaled by 1 / sqrt(eps).
            let first = s.narrow(0, 0, 1)?;
            let offsets = s.broadcast_sub(&first)?;
            let mean_offset = offsets.mean(0)?;
            let var = offsets.broadcast_sub(&mean_offset)?.sqr()?.mean(0)?;
            let mean = first.squeeze(0)?.add(&mean_offset)?;
            let scale = self.gamma.broadcast_div(&(var + BN_EPS)?.sqrt()?)?;
            return x
                .broadcast_sub(&mean)?
                .broadcast_mul(&scale)?
                .broadcast_add(&self.beta);
        }
        if !(train && x.dim(0)? > 1) {
            return self.forward_composed(x, false);
        }
        // Training: the batch statistics, then one fused op (the composed
        // version's column reductions were a large share of a step).
        let c = x.dim(1)?;
        let data: Vec<f64> = x.to_dtype(DType::F64)?.flatten_all()?.to_vec1()?;
        let (mean, var) = column_stats(&data, c);
        let m = BN_MOMENTUM;
        let stat = |v: &[f64]| Tensor::from_slice(v, c, x.device())?.to_dtype(x.dtype());
        let new_mean = ((self.running_mean.borrow().clone() * (1.0 - m))? + (stat(&mean)? * m)?)?;
        let new_var = ((self.running_var.borrow().clone() * (1.0 - m))? + (stat(&var)? * m)?)?;
        *self.running_mean.borrow_mut() = new_mean;
        *self.running_var.borrow_mut() = new_var;
        let op = BatchNormTrain {
            mean: Arc::new(mean),
            inv_std: Arc::new(var.iter().map(|v| 1.0 / (v + BN_EPS).sqrt()).collect()),
        };
        x.contiguous()?
            .apply_op3(&self.gamma.contiguous()?, &self.beta.contiguous()?, op)
    }

    /// [`BatchNorm::forward`] of candle's own ops (the fused op's oracle).
    pub fn forward_composed(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let (mean, var) = if train && x.dim(0)? > 1 {
            let mean = x.mean(0)?;
            let centred = x.broadcast_sub(&mean)?;
            let var = centred.sqr()?.mean(0)?;
            let m = BN_MOMENTUM;
            let new_mean =
                ((self.running_mean.borrow().clone() * (1.0 - m))? + (mean.detach() * m)?)?;
            let new_var = ((self.running_var.borrow().clone() * (1.0 - m))? + (var.detach() * m)?)?;
            *self.running_mean.borrow_mut() = new_mean;
            *self.running_var.borrow_mut() = new_var;
            (mean, var)
        } else {
            (
                self.running_mean.borrow().clone(),
                self.running_var.borrow().clone(),
            )
        };
        let (scale, shift) = self.affine_from(&mean, &var)?;
        x.broadcast_mul(&scale)?.broadcast_add(&shift)
    }

    fn affine_from(&self, mean: &Tensor, var: &Tensor) -> Result<(Tensor, Tensor)> {
        let scale = self.gamma.broadcast_div(&(var + BN_EPS)?.sqrt()?)?;
        let shift = (&self.beta - mean.broadcast_mul(&scale)?)?;
        Ok((scale, shift))
    }

    /// The inference-time map y = x * scale + shift.
    pub fn inference_affine(&self) -> Result<(Tensor, Tensor)> {
        let mean = self.running_mean.borrow().clone();
        let var = self.running_var.borrow().clone();
        let (s, t) = self.affine_from(&mean, &var)?;
        Ok((s.detach(), t.detach()))
    }
}

/// 1x1 -> BN -> LeakyReLU.
pub struct Dense {
    pub name: String,
    pub linear: Linear,
    pub bn: BatchNorm,
    /// Exported/loaded weights: the batch norm is inside the 1x1 weights.
    pub folded: Cell<bool>,
}

impl Dense {
    pub fn new(p: &mut Params, name: &str, c_in: usize, c_out: usize) -> Result<Dense> {
        Ok(Dense {
            name: name.to_string(),
            linear: Linear::new(p, name, c_in, c_out)?,
            bn: BatchNorm::new(p, &format!("{name}.bn"), c_out)?,
            folded: Cell::new(false),
        })
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.forward_rows(x, train, None)
    }

    /// [`Dense::forward`] with the batch norm's own statistics over `stat_rows`.
    pub fn forward_rows(
        &self,
        x: &Tensor,
        train: bool,
        stat_rows: Option<&Tensor>,
    ) -> Result<Tensor> {
        let y = self.linear.forward(x)?;
        if self.folded.get() {
            return lrelu(&y);
        }
        lrelu(&self.bn.forward_rows(&y, train, stat_rows)?)
    }

    /// The 1x1 weights with the batch norm folded in: (W * scale, b * scale + shift).
    pub fn folded(&self) -> Result<(Tensor, Tensor)> {
        let (scale, shift) = self.bn.inference_affine()?;
        let w = self.linear.w.detach().broadcast_mul(&scale)?;
        let b = (self.linear.b.detach().broadcast_mul(&scale)? + shift)?;
        Ok((w, b))
    }
}
