//! The MLP's inner loops: ReLU and block-diagonal layers, forward and backward.

use candle_core::WithDType;

/// h = max(v, 0).
#[inline(always)]
pub(super) fn relu<T: WithDType>(v: &[T], h: &mut [T]) {
    let zero = T::zero();
    for (h, &v) in h.iter_mut().zip(v) {
        *h = if v > zero { v } else { zero };
    }
}

/// Forward through one block-diagonal layer (blocks of B): out = in W + b.
#[inline(always)]
pub(super) fn block_layer<T: WithDType, const B: usize>(
    input: &[T],
    out: &mut [T],
    m: &[T],
    bias: &[T],
) {
    for (((inp, o), mb), bb) in input
        .chunks_exact(B)
        .zip(out.chunks_exact_mut(B))
        .zip(m.chunks_exact(B * B))
        .zip(bias.chunks_exact(B))
    {
        let mut acc: [T; B] = std::array::from_fn(|k| bb[k]);
        for (i, row) in mb.chunks_exact(B).enumerate() {
            let xi = inp[i];
            for k in 0..B {
                acc[k] += xi * row[k];
            }
        }
        o.copy_from_slice(&acc);
    }
}

#[inline(always)]
pub(super) fn block_layer_any<T: WithDType>(
    input: &[T],
    out: &mut [T],
    m: &[T],
    bias: &[T],
    bsz: usize,
) {
    for (((inp, o), mb), bb) in input
        .chunks_exact(bsz)
        .zip(out.chunks_exact_mut(bsz))
        .zip(m.chunks_exact(bsz * bsz))
        .zip(bias.chunks_exact(bsz))
    {
        o.copy_from_slice(bb);
        for (&xi, row) in inp.iter().zip(mb.chunks_exact(bsz)) {
            for (ov, &wv) in o.iter_mut().zip(row) {
                *ov += xi * wv;
            }
        }
    }
}

/// The backward through the block-diagonal layers of one pair: W
/// transposed per block (`wt`), the parameter gradients being summed (`dw`,
/// the flat layout) and the block size.
pub(super) struct BackLayers<'a, T> {
    pub wt: &'a [T],
    pub dw: &'a mut [T],
    pub bsz: usize,
}

impl<T: WithDType> BackLayers<'_, T> {
    /// Backward through the layer y = x W + b with W at `w_at`: adds x (x) dy
    /// to W's gradient and writes dx = dy W^T, zero where the ReLU that made
    /// x = relu(v) was off (v < 0).
    #[inline(always)]
    pub(super) fn layer(&mut self, x: &[T], v: &[T], dy: &[T], dx: &mut [T], w_at: usize) {
        match self.bsz {
            8 => self.layer_n::<8>(x, v, dy, dx, w_at),
            4 => self.layer_n::<4>(x, v, dy, dx, w_at),
            _ => self.layer_any(x, v, dy, dx, w_at),
        }
    }

    #[inline(always)]
    fn layer_n<const B: usize>(&mut self, x: &[T], v: &[T], dy: &[T], dx: &mut [T], w_at: usize) {
        let zero = T::zero();
        let blocks = x.len() / B;
        let gw_all = &mut self.dw[w_at..][..blocks * B * B];
        let m_all = &self.wt[w_at..][..blocks * B * B];
        for (((((xb, vb), dyb), dxb), gw), m) in x
            .chunks_exact(B)
            .zip(v.chunks_exact(B))
            .zip(dy.chunks_exact(B))
            .zip(dx.chunks_exact_mut(B))
            .zip(gw_all.chunks_exact_mut(B * B))
            .zip(m_all.chunks_exact(B * B))
        {
            let d: [T; B] = std::array::from_fn(|k| dyb[k]);
            for (i, row) in gw.chunks_exact_mut(B).enumerate() {
                let xi = xb[i];
                for k in 0..B {
                    row[k] += xi * d[k];
                }
            }
            let mut acc = [zero; B];
            for (o, row) in m.chunks_exact(B).enumerate() {
                let dv = d[o];
                for k in 0..B {
                    acc[k] += dv * row[k];
                }
            }
            for k in 0..B {
                dxb[k] = if vb[k] < zero { zero } else { acc[k] };
            }
        }
    }

    #[inline(always)]
    fn layer_any(&mut self, x: &[T], v: &[T], dy: &[T], dx: &mut [T], w_at: usize) {
        let (zero, bsz) = (T::zero(), self.bsz);
        for (b, (((xb, vb), dyb), dxb)) in x
            .chunks_exact(bsz)
            .zip(v.chunks_exact(bsz))
            .zip(dy.chunks_exact(bsz))
            .zip(dx.chunks_exact_mut(bsz))
            .enumerate()
        {
            let gw = &mut self.dw[w_at + b * bsz * bsz..][..bsz * bsz];
            for (&xi, row) in xb.iter().zip(gw.chunks_exact_mut(bsz)) {
                for (g, &d) in row.iter_mut().zip(dyb) {
                    *g += xi * d;
                }
            }
            dxb.iter_mut().for_each(|v| *v = zero);
            let m = &self.wt[w_at + b * bsz * bsz..][..bsz * bsz];
            for (&d, row) in dyb.iter().zip(m.chunks_exact(bsz)) {
                for (v, &wv) in dxb.iter_mut().zip(row) {
                    *v += d * wv;
                }
            }
            for (d, &vi) in dxb.iter_mut().zip(vb) {
                if vi < zero {
                    *d = zero;
                }
            }
        }
    }
}
