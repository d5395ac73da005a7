//! The forward pass: the kernel MLP at every pair and the per-centre sums.

use super::kernels::{block_layer, block_layer_any, relu};
use super::{Activations, FusedConv};
use crate::net::mcconv::ConvMode;
use candle_core::WithDType;
use rayon::prelude::*;

impl FusedConv {
    pub(super) fn offset<T: WithDType>(&self, p: usize) -> [T; 3] {
        let [x, y, z] = self.geometry.offset[p].map(|v| T::from_f64(v as f64));
        let [c, s] = self.rotation.map(|v| T::from_f64(v as f64));
        // Quat::from_rotation_y: x' = c x + s z, z' = c z - s x (in T).
        [c * x + s * z, y, c * z - s * x]
    }

    /// The kernel MLP at pair `p`: fills `a` (h1, h2 and g = h3 * w_p; g
    /// past the K kernel outputs is unused). Loops run over contiguous
    /// output neurons, so they vectorise.
    #[inline(always)]
    pub(super) fn eval_mlp<T: WithDType>(&self, w: &[T], p: usize, a: &mut Activations<T>) {
        let l = self.layout();
        let (n, bsz) = (l.n(), l.block);
        let [x, y, z] = self.offset::<T>(p);
        let (w1x, rest) = w[l.w1()..].split_at(n);
        let (w1y, rest) = rest.split_at(n);
        let (w1z, rest) = rest.split_at(n);
        let b1 = &rest[..n];
        for ((((v, &wx), &wy), &wz), &bb) in a.v1.iter_mut().zip(w1x).zip(w1y).zip(w1z).zip(b1) {
            *v = x * wx + y * wy + z * wz + bb;
        }
        relu(&a.v1, &mut a.h1);
        let (m2, bias2) = (&w[l.w2()..][..l.blocks * bsz * bsz], &w[l.b2()..][..n]);
        let (m3, bias3) = (&w[l.w3()..][..l.blocks * bsz * bsz], &w[l.b3()..][..n]);
        match bsz {
            8 => {
                block_layer::<T, 8>(&a.h1, &mut a.v2, m2, bias2);
                relu(&a.v2, &mut a.h2);
                block_layer::<T, 8>(&a.h2, &mut a.g, m3, bias3);
            }
            4 => {
                block_layer::<T, 4>(&a.h1, &mut a.v2, m2, bias2);
                relu(&a.v2, &mut a.h2);
                block_layer::<T, 4>(&a.h2, &mut a.g, m3, bias3);
            }
            _ => {
                block_layer_any(&a.h1, &mut a.v2, m2, bias2, bsz);
                relu(&a.v2, &mut a.h2);
                block_layer_any(&a.h2, &mut a.g, m3, bias3, bsz);
            }
        }
        let mc = T::from_f64(self.geometry.weight[p] as f64);
        for g in a.g.iter_mut() {
            *g *= mc;
        }
    }

    pub(super) fn activations<T: WithDType>(&self) -> Activations<T> {
        let n = self.layout().n();
        Activations {
            v1: vec![T::zero(); n],
            v2: vec![T::zero(); n],
            h1: vec![T::zero(); n],
            h2: vec![T::zero(); n],
            g: vec![T::zero(); n],
        }
    }

    /// out_row += f_row (x) g, the pair's contribution to one output row.
    #[inline(always)]
    fn accumulate<T: WithDType>(&self, o_row: &mut [T], fr: &[T], g: &[T]) {
        let co_n = self.c_out;
        match self.mode {
            ConvMode::Depthwise => {
                for c in 0..co_n {
                    o_row[c] += fr[c] * g[c];
                }
            }
            ConvMode::Full => {
                for (ci, &fv) in fr.iter().enumerate() {
                    let gk = &g[ci * co_n..][..co_n];
                    for c in 0..co_n {
                        o_row[c] += fv * gk[c];
                    }
                }
            }
        }
    }

    /// Output rows (every channel) of centre `o`; its pairs' activations
    /// into `run` when it is not empty.
    #[inline(always)]
    fn forward_centre<T: WithDType>(
        &self,
        f: &[T],
        w: &[T],
        o: usize,
        rows: &mut [T],
        run: &mut [T],
        a: &mut Activations<T>,
    ) {
        let ix = &self.index;
        let (ci_n, co_n, k) = (self.c_in, self.c_out, self.k());
        let n = self.layout().n();
        let (s, e) = (ix.centre_start[o] as usize, ix.centre_start[o + 1] as usize);
        for (q, &p) in ix.by_centre[s..e].iter().enumerate() {
            let p = p as usize;
            self.eval_mlp(w, p, a);
            if !run.is_empty() {
                let r = &mut run[q * self.record()..][..self.record()];
                r[..n].copy_from_slice(&a.v1);
                r[n..2 * n].copy_from_slice(&a.v2);
                r[2 * n..].copy_from_slice(&a.g[..k]);
            }
            let j = ix.neighbour[p] as usize;
            for ch in 0..self.channels {
                let fr = &f[(ch * ix.n_in + j) * ci_n..][..ci_n];
                self.accumulate(&mut rows[ch * co_n..][..co_n], fr, &a.g[..k]);
            }
        }
    }

    simd_dispatch! {
        fn forward_centre_simd => forward_centre<T>(
            f: &[T], w: &[T], o: usize, rows: &mut [T], run: &mut [T], a: &mut Activations<T>,
        )
    }

    /// Floats of one pair's saved activations (v1, v2 and g).
    pub(super) fn record(&self) -> usize {
        2 * self.layout().n() + self.k()
    }

    pub(super) fn forward<T: WithDType>(&self, f: &[T], w: &[T]) -> Vec<T> {
        let ix = &self.index;
        let co_n = self.c_out;
        let ch_n = self.channels;
        let keep = self.keep_activations && ix.sorted;
        let rec = self.record();
        let mut saved = vec![T::zero(); if keep { ix.len() * rec } else { 0 }];
        // Each centre's run of saved records (pairs are in centre order).
        let mut runs: Vec<&mut [T]> = Vec::with_capacity(ix.n_out);
        {
            let mut rest = &mut saved[..];
            for o in 0..ix.n_out {
                let len = if keep {
                    (ix.centre_start[o + 1] - ix.centre_start[o]) as usize * rec
                } else {
                    0
                };
                let (run, tail) = rest.split_at_mut(len);
                runs.push(run);
                rest = tail;
            }
        }
        // One task per centre, centre-major ([n_out, channels, c_out]): the
        // kernel once per pair for every channel.
        let mut by_centre = vec![T::zero(); ix.n_out * ch_n * co_n];
        by_centre
            .par_chunks_mut(ch_n * co_n)
            .zip(runs.par_iter_mut())
            .enumerate()
            .for_each_init(
                || self.activations::<T>(),
                |a, (o, (rows, run))| self.forward_centre_simd(f, w, o, rows, run, a),
            );
        drop(runs);
        if keep {
            *self.saved.lock().unwrap() = Some(Box::new(saved));
        }
        if ch_n == 1 {
            return by_centre;
        }
        let mut out = vec![T::zero(); ch_n * ix.n_out * co_n];
        for o in 0..ix.n_out {
            for ch in 0..ch_n {
                out[(ch * ix.n_out + o) * co_n..][..co_n]
                    .copy_from_slice(&by_centre[(o * ch_n + ch) * co_n..][..co_n]);
            }
        }
        out
    }
}
