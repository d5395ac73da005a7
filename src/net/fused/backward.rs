//! The backward pass: the features' gradient and the MLP's parameter gradients.

use super::kernels::{relu, BackLayers};
use super::{BackScratch, FusedConv};
use crate::net::mcconv::ConvMode;
use candle_core::WithDType;
use rayon::prelude::*;

impl FusedConv {
    /// One pair's share of the backward pass: its kernel values into
    /// `g_row`, its MLP parameter gradients added to `s.dw`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn backward_pair<T: WithDType>(
        &self,
        f: &[T],
        w: &[T],
        wt: &[T],
        d: &[T],
        saved: Option<&[T]>,
        p: usize,
        g_row: &mut [T],
        s: &mut BackScratch<T>,
    ) {
        let ix = &self.index;
        let l = self.layout();
        let (ci_n, co_n, k) = (self.c_in, self.c_out, self.k());
        let (n, bsz) = (l.n(), l.block);
        let zero = T::zero();
        let BackScratch {
            a,
            dw,
            dh3,
            dh2,
            dh1,
        } = s;
        let (a, dw, dh3, dh2, dh1) = (a, &mut dw[..], &mut dh3[..], &mut dh2[..], &mut dh1[..]);
        match saved {
            Some(r) => {
                let r = &r[p * self.record()..][..self.record()];
                a.v1.copy_from_slice(&r[..n]);
                a.v2.copy_from_slice(&r[n..2 * n]);
                relu(&a.v1, &mut a.h1);
                relu(&a.v2, &mut a.h2);
                a.g[..k].copy_from_slice(&r[2 * n..]);
            }
            None => self.eval_mlp(w, p, a),
        }
        g_row.copy_from_slice(&a.g[..k]);
        // dL/dg summed over the colour channels.
        let (j, o) = (ix.neighbour[p] as usize, ix.centre[p] as usize);
        dh3.iter_mut().for_each(|x| *x = zero);
        for ch in 0..self.channels {
            let fr = &f[(ch * ix.n_in + j) * ci_n..][..ci_n];
            let dr = &d[(ch * ix.n_out + o) * co_n..][..co_n];
            match self.mode {
                ConvMode::Depthwise => {
                    for c in 0..ci_n {
                        dh3[c] += fr[c] * dr[c];
                    }
                }
                ConvMode::Full => {
                    for (ci, &fv) in fr.iter().enumerate() {
                        for c in 0..co_n {
                            dh3[ci * co_n + c] += fv * dr[c];
                        }
                    }
                }
            }
        }
        let mc = T::from_f64(self.geometry.weight[p] as f64);
        for x in dh3[..k].iter_mut() {
            *x *= mc;
        }
        // Layer 3 (linear), layer 2 and layer 1 (ReLU); wt
        // holds w2 and w3 transposed per block, so the input
        // gradients are contiguous sums too.
        let mut layers = BackLayers { wt, dw, bsz };
        layers.layer(&a.h2, &a.v2, dh3, dh2, l.w3());
        layers.layer(&a.h1, &a.v1, dh2, dh1, l.w2());
        for (db, &g2) in dw[l.b2()..][..n].iter_mut().zip(dh2.iter()) {
            *db += g2;
        }
        for (db, &g1) in dw[l.b1()..][..n].iter_mut().zip(dh1.iter()) {
            *db += g1;
        }
        for (db, &g3) in dw[l.b3()..][..n].iter_mut().zip(dh3.iter()) {
            *db += g3;
        }
        let off = self.offset::<T>(p);
        for (dd, &od) in off.iter().enumerate() {
            for (dwv, &g1) in dw[l.w1() + dd * n..][..n].iter_mut().zip(dh1.iter()) {
                *dwv += od * g1;
            }
        }
    }

    simd_dispatch! {
        #[allow(clippy::too_many_arguments)]
        fn backward_pair_simd => backward_pair<T>(
            f: &[T], w: &[T], wt: &[T], d: &[T], saved: Option<&[T]>, p: usize,
            g_row: &mut [T], s: &mut BackScratch<T>,
        )
    }

    /// Gradients of the features and of the flat MLP parameters given the
    /// output's gradient `d`.
    pub(super) fn backward<T: WithDType>(&self, f: &[T], w: &[T], d: &[T]) -> (Vec<T>, Vec<T>) {
        // The forward's activations when it kept them (training).
        let kept: Option<Vec<T>> = self
            .saved
            .lock()
            .unwrap()
            .take()
            .and_then(|b| b.downcast::<Vec<T>>().ok())
            .map(|b| *b)
            .filter(|v| v.len() == self.index.len() * self.record());
        let saved = kept.as_deref();
        let ix = &self.index;
        let l = self.layout();
        let (ci_n, co_n, k) = (self.c_in, self.c_out, self.k());
        let (n, bsz) = (l.n(), l.block);
        let mut wt = w.to_vec();
        for start in [l.w2(), l.w3()] {
            for b in 0..l.blocks {
                let base = start + b * bsz * bsz;
                for i in 0..bsz {
                    for o in 0..bsz {
                        wt[base + o * bsz + i] = w[base + i * bsz + o];
                    }
                }
            }
        }
        let wt = &wt;
        // Per pair: the kernel values (kept for the features' gradient) and
        // the MLP's parameter gradients, summed per thread.
        let mut g_all = vec![T::zero(); ix.len() * k];
        let dw = g_all
            .par_chunks_mut(k)
            .enumerate()
            .fold(
                || BackScratch {
                    a: self.activations::<T>(),
                    dw: vec![T::zero(); l.len()],
                    dh3: vec![T::zero(); n],
                    dh2: vec![T::zero(); n],
                    dh1: vec![T::zero(); n],
                },
                |mut scratch, (p, g_row)| {
                    self.backward_pair_simd(f, w, wt, d, saved, p, g_row, &mut scratch);
                    scratch
                },
            )
            .map(|scratch| scratch.dw)
            .reduce(
                || vec![T::zero(); l.len()],
                |mut x, y| {
                    for (a, b) in x.iter_mut().zip(&y) {
                        *a += *b;
                    }
                    x
                },
            );
        let g = &g_all;
        let mut df = vec![T::zero(); self.channels * ix.n_in * ci_n];
        df.par_chunks_mut(ci_n)
            .enumerate()
            .for_each(|(row, f_row)| {
                let (ch, j) = (row / ix.n_in, row % ix.n_in);
                let (a, b) = (
                    ix.neighbour_start[j] as usize,
                    ix.neighbour_start[j + 1] as usize,
                );
                for &p in &ix.by_neighbour[a..b] {
                    let p = p as usize;
                    let o = ix.centre[p] as usize;
                    let dr = &d[(ch * ix.n_out + o) * co_n..][..co_n];
                    let gr = &g[p * k..][..k];
                    match self.mode {
                        ConvMode::Depthwise => {
                            for c in 0..ci_n {
                                f_row[c] += dr[c] * gr[c];
                            }
                        }
                        ConvMode::Full => {
                            for (ci, fv) in f_row.iter_mut().enumerate() {
                                let gk = &gr[ci * co_n..][..co_n];
                                let mut s = T::zero();
                                for c in 0..co_n {
                                    s += dr[c] * gk[c];
                                }
                                *fv += s;
                            }
                        }
                    }
                }
            });
        (df, dw)
    }
}
