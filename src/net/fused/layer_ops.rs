//! The other fused layer ops: batch norm in training mode and leaky ReLU.

use super::op::contiguous;
use candle_core::{CpuStorage, Layout, Result, Shape, Tensor, WithDType};
use rayon::prelude::*;
use std::sync::Arc;

/// Batch norm in training mode as one op: inputs x [N, C], gamma [C],
/// beta [C]; y = (x - mean) / sqrt(var + eps) * gamma + beta with the
/// batch's per-column mean and (biased) variance, which the caller computed
/// (`column_stats`) and keeps for the running statistics. The gradient
/// includes the statistics' dependence on x.
#[derive(Clone)]
pub struct BatchNormTrain {
    pub mean: Arc<Vec<f64>>,
    /// 1 / sqrt(var + eps) per column.
    pub inv_std: Arc<Vec<f64>>,
}

/// Per-column mean and biased variance of a row-major [rows, cols] matrix.
pub fn column_stats(x: &[f64], cols: usize) -> (Vec<f64>, Vec<f64>) {
    let rows = x.len() / cols.max(1);
    let mut mean = vec![0.0; cols];
    for row in x.chunks_exact(cols) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= rows.max(1) as f64);
    let mut var = vec![0.0; cols];
    for row in x.chunks_exact(cols) {
        for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (v - m) * (v - m);
        }
    }
    var.iter_mut().for_each(|s| *s /= rows.max(1) as f64);
    (mean, var)
}

impl BatchNormTrain {
    fn forward<T: WithDType>(&self, x: &[T], gamma: &[T], beta: &[T]) -> Vec<T> {
        let c = gamma.len();
        let scale: Vec<f64> = (0..c)
            .map(|k| self.inv_std[k] * gamma[k].to_f64())
            .collect();
        let mut y = vec![T::zero(); x.len()];
        y.par_chunks_mut(c)
            .zip(x.par_chunks(c))
            .for_each(|(yr, xr)| {
                for k in 0..c {
                    yr[k] =
                        T::from_f64((xr[k].to_f64() - self.mean[k]) * scale[k] + beta[k].to_f64());
                }
            });
        y
    }

    fn backward<T: WithDType>(&self, x: &[T], gamma: &[T], dy: &[T]) -> (Vec<T>, Vec<T>, Vec<T>) {
        let c = gamma.len();
        let n = (x.len() / c.max(1)).max(1) as f64;
        let mut dbeta = vec![0.0f64; c];
        let mut dgamma = vec![0.0f64; c];
        for (xr, dr) in x.chunks_exact(c).zip(dy.chunks_exact(c)) {
            for k in 0..c {
                let xhat = (xr[k].to_f64() - self.mean[k]) * self.inv_std[k];
                let d = dr[k].to_f64();
                dbeta[k] += d;
                dgamma[k] += d * xhat;
            }
        }
        let mut dx = vec![T::zero(); x.len()];
        dx.par_chunks_mut(c)
            .zip(x.par_chunks(c).zip(dy.par_chunks(c)))
            .for_each(|(dxr, (xr, dr))| {
                for k in 0..c {
                    let xhat = (xr[k].to_f64() - self.mean[k]) * self.inv_std[k];
                    let g = gamma[k].to_f64() * self.inv_std[k] / n;
                    dxr[k] = T::from_f64(g * (n * dr[k].to_f64() - dbeta[k] - xhat * dgamma[k]));
                }
            });
        let back = |v: Vec<f64>| v.into_iter().map(T::from_f64).collect::<Vec<T>>();
        (dx, back(dgamma), back(dbeta))
    }
}

impl candle_core::CustomOp3 for BatchNormTrain {
    fn name(&self) -> &'static str {
        "batch-norm-train"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let c = self.mean.len();
        if l1.dims().len() != 2 || l1.dims()[1] != c || l2.dims() != [c] || l3.dims() != [c] {
            candle_core::bail!(
                "batch norm: x {:?}, gamma {:?}, beta {:?} for {c} columns",
                l1.dims(),
                l2.dims(),
                l3.dims()
            );
        }
        let out = match s1 {
            CpuStorage::F32(_) => CpuStorage::F32(self.forward::<f32>(
                contiguous(s1, l1)?,
                contiguous(s2, l2)?,
                contiguous(s3, l3)?,
            )),
            CpuStorage::F64(_) => CpuStorage::F64(self.forward::<f64>(
                contiguous(s1, l1)?,
                contiguous(s2, l2)?,
                contiguous(s3, l3)?,
            )),
            _ => candle_core::bail!("batch norm: f32 or f64 inputs"),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let dev = x.device();
        let (xd, gd) = (x.dims().to_vec(), gamma.dims().to_vec());
        macro_rules! run {
            ($t:ty) => {{
                let (dx, dg, db) = self.backward::<$t>(
                    &x.flatten_all()?.to_vec1()?,
                    &gamma.flatten_all()?.to_vec1()?,
                    &grad.flatten_all()?.to_vec1()?,
                );
                (
                    Tensor::from_vec(dx, xd, dev)?,
                    Tensor::from_vec(dg, gd.clone(), dev)?,
                    Tensor::from_vec(db, gd, dev)?,
                )
            }};
        }
        let (dx, dg, db) = match x.dtype() {
            candle_core::DType::F32 => run!(f32),
            candle_core::DType::F64 => run!(f64),
            other => candle_core::bail!("batch norm: no backward for {other:?}"),
        };
        Ok((Some(dx), Some(dg), Some(db)))
    }
}

/// LeakyReLU as one op: y = x for x > 0, else slope x; the gradient is 1
/// or slope (candle's composed version is five ops and their backwards).
#[derive(Clone, Copy)]
pub struct LeakyRelu {
    pub slope: f64,
}

impl LeakyRelu {
    fn map<T: WithDType>(&self, x: &[T]) -> Vec<T> {
        let (zero, a) = (T::zero(), T::from_f64(self.slope));
        x.par_iter()
            .map(|&v| if v > zero { v } else { v * a })
            .collect()
    }
}

impl candle_core::CustomOp1 for LeakyRelu {
    fn name(&self) -> &'static str {
        "leaky-relu"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = match s {
            CpuStorage::F32(_) => CpuStorage::F32(self.map::<f32>(contiguous(s, l)?)),
            CpuStorage::F64(_) => CpuStorage::F64(self.map::<f64>(contiguous(s, l)?)),
            _ => candle_core::bail!("leaky relu: f32 or f64 input"),
        };
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let dev = x.device();
        macro_rules! run {
            ($t:ty) => {{
                let xs: Vec<$t> = x.flatten_all()?.to_vec1()?;
                let gs: Vec<$t> = grad.flatten_all()?.to_vec1()?;
                let a = self.slope as $t;
                let d: Vec<$t> = xs
                    .par_iter()
                    .zip(gs.par_iter())
                    .map(|(&v, &g)| if v > 0.0 { g } else { g * a })
                    .collect();
                Tensor::from_vec(d, x.dims(), dev)?
            }};
        }
        Ok(Some(match x.dtype() {
            candle_core::DType::F32 => run!(f32),
            candle_core::DType::F64 => run!(f64),
            other => candle_core::bail!("leaky relu: no backward for {other:?}"),
        }))
    }
}
