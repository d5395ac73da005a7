//! The candle `CustomOp2` glue: input checks, dtype dispatch, forward and backward.

use super::FusedConv;
use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor, WithDType};

impl FusedConv {
    fn check(&self, f: &Layout, w: &Layout) -> Result<()> {
        let ix = &self.index;
        let want_f = [self.channels * ix.n_in, self.c_in];
        let want_w = [self.layout().len()];
        if f.dims() != want_f || w.dims() != want_w {
            candle_core::bail!(
                "fused mcconv: features {:?} and parameters {:?}, expected {want_f:?} and {want_w:?}",
                f.dims(),
                w.dims()
            );
        }
        if self.k() > self.layout().n() {
            candle_core::bail!(
                "fused mcconv: {} kernel outputs but {} MLP neurons",
                self.k(),
                self.layout().n()
            );
        }
        Ok(())
    }
}

pub(super) fn contiguous<'a, T: WithDType>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&T::cpu_storage_as_slice(s)?[a..b]),
        None => candle_core::bail!("fused mcconv: a non-contiguous input"),
    }
}

impl CustomOp2 for FusedConv {
    fn name(&self) -> &'static str {
        "fused-mcconv"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        self.check(l1, l2)?;
        let shape = Shape::from((self.channels * self.index.n_out, self.c_out));
        let out = match (s1, s2) {
            (CpuStorage::F32(_), CpuStorage::F32(_)) => {
                CpuStorage::F32(self.forward::<f32>(contiguous(s1, l1)?, contiguous(s2, l2)?))
            }
            (CpuStorage::F64(_), CpuStorage::F64(_)) => {
                CpuStorage::F64(self.forward::<f64>(contiguous(s1, l1)?, contiguous(s2, l2)?))
            }
            _ => candle_core::bail!("fused mcconv: f32 or f64 inputs of one type"),
        };
        Ok((out, shape))
    }

    fn bwd(
        &self,
        features: &Tensor,
        parameters: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (f_dims, w_dims) = (features.dims().to_vec(), parameters.dims().to_vec());
        let dev = features.device();
        macro_rules! run {
            ($t:ty) => {{
                let (df, dw) = self.backward::<$t>(
                    &features.flatten_all()?.to_vec1()?,
                    &parameters.flatten_all()?.to_vec1()?,
                    &grad.flatten_all()?.to_vec1()?,
                );
                (
                    Tensor::from_vec(df, f_dims, dev)?,
                    Tensor::from_vec(dw, w_dims, dev)?,
                )
            }};
        }
        let (df, dw) = match features.dtype() {
            candle_core::DType::F32 => run!(f32),
            candle_core::DType::F64 => run!(f64),
            other => candle_core::bail!("fused mcconv: no backward for {other:?}"),
        };
        Ok((Some(df), Some(dw)))
    }
}
