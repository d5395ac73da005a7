//! A whole Monte Carlo convolution — the kernel MLP at every pair and the
//! sum — as one candle op, forward and backward, on the CPU with rayon:
//!
//!   g[p] = MLP(R off_p) * w_p          (blocks of B: 3 -> B -> B -> B)
//!   out[k n_out + o, co] = sum over pairs p of centre o of
//!       depthwise: f[k n_in + nb(p), co] * g[p, co]
//!       full:      sum_ci f[k n_in + nb(p), ci] * g[p, ci c_out + co]
//!
//! (k: the colour channel, whose rows share the pair's kernel values; R a
//! rotation about +Y, so a cached pair list serves every rotation of the
//! training augmentation). The composed candle version
//! (`McConv::forward_composed`: batched matmuls, index_select, a
//! [pairs, c_in, c_out] product, index_add) spends most of a training step
//! in small ops, broadcast reductions and gradient bookkeeping; this one
//! walks the pair lists, grouped by centre for the output and by neighbour
//! for the features' gradient, so every output row is written by one thread,
//! and the MLP's parameter gradients are summed per thread.

use super::mcconv::ConvMode;
use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor, WithDType};
use rayon::prelude::*;
use std::sync::Arc;

/// A pair list's indices, grouped two ways.
#[derive(Debug)]
pub struct PairIndex {
    pub n_in: usize,
    pub n_out: usize,
    pub neighbour: Vec<u32>,
    pub centre: Vec<u32>,
    /// Pair ids sorted by centre, and where each centre's run starts.
    pub by_centre: Vec<u32>,
    pub centre_start: Vec<u32>,
    /// Pair ids sorted by neighbour, and where each neighbour's run starts.
    pub by_neighbour: Vec<u32>,
    pub neighbour_start: Vec<u32>,
    /// The pairs are in centre order (as `PairList::build` makes them):
    /// each centre's pairs are one contiguous run.
    pub sorted: bool,
}

impl PairIndex {
    pub fn new(centre: &[u32], neighbour: &[u32], n_in: usize, n_out: usize) -> PairIndex {
        let (by_centre, centre_start) = group(centre, n_out);
        let (by_neighbour, neighbour_start) = group(neighbour, n_in);
        PairIndex {
            n_in,
            n_out,
            sorted: centre.windows(2).all(|w| w[0] <= w[1]),
            neighbour: neighbour.to_vec(),
            centre: centre.to_vec(),
            by_centre,
            centre_start,
            by_neighbour,
            neighbour_start,
        }
    }

    pub fn len(&self) -> usize {
        self.centre.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centre.is_empty()
    }
}

/// A counting sort of the pair ids by `keys` (< n): the sorted ids and
/// where each key's run starts (n + 1 entries); stable.
fn group(keys: &[u32], n: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &k in keys {
        start[k as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut next = start.clone();
    let mut sorted = vec![0u32; keys.len()];
    for (p, &k) in keys.iter().enumerate() {
        sorted[next[k as usize] as usize] = p as u32;
        next[k as usize] += 1;
    }
    (sorted, start)
}

/// Where each kernel-MLP tensor starts in the op's flat parameter input
/// (w1 [3, n], b1 [n], w2 [nb, B, B], b2 [nb, B], w3 [nb, B, B], b3 [nb, B]).
#[derive(Clone, Copy, Debug)]
struct MlpLayout {
    blocks: usize,
    block: usize,
}

impl MlpLayout {
    fn n(&self) -> usize {
        self.blocks * self.block
    }
    fn w1(&self) -> usize {
        0
    }
    fn b1(&self) -> usize {
        3 * self.n()
    }
    fn w2(&self) -> usize {
        self.b1() + self.n()
    }
    fn b2(&self) -> usize {
        self.w2() + self.blocks * self.block * self.block
    }
    fn w3(&self) -> usize {
        self.b2() + self.n()
    }
    fn b3(&self) -> usize {
        self.w3() + self.blocks * self.block * self.block
    }
    fn len(&self) -> usize {
        self.b3() + self.n()
    }
}

/// Pair offsets and Monte Carlo weights, fixed for an op (no gradient).
#[derive(Debug)]
pub struct PairGeometry {
    pub offset: Vec<[f32; 3]>,
    pub weight: Vec<f32>,
}

/// The fused convolution: inputs `features` [channels n_in, c_in] and the
/// kernel MLP's parameters flattened in the order of [`MlpLayout`];
/// output [channels n_out, c_out] (without the bias).
#[derive(Clone)]
pub struct FusedConv {
    pub index: Arc<PairIndex>,
    pub geometry: Arc<PairGeometry>,
    pub channels: usize,
    pub c_in: usize,
    pub c_out: usize,
    pub mode: ConvMode,
    pub blocks: usize,
    pub block: usize,
    /// (cos, sin) of the rotation about +Y applied to the offsets.
    pub rotation: [f32; 2],
    /// Run the AVX2 build of the inner loops ([`FusedConv::simd_available`]).
    pub simd: bool,
    /// Training: the forward keeps every pair's MLP activations (v1, v2,
    /// g) for the backward instead of it evaluating the MLP again.
    pub keep_activations: bool,
    pub saved: Arc<std::sync::Mutex<Option<Box<dyn std::any::Any + Send>>>>,
}

/// A backward worker's buffers: activations, its share of the parameter
/// gradients, and the per-pair gradients of the MLP's three layers.
struct BackScratch<T> {
    a: Activations<T>,
    dw: Vec<T>,
    dh3: Vec<T>,
    dh2: Vec<T>,
    dh1: Vec<T>,
}

/// Per-pair activations of the kernel MLP.
struct Activations<T> {
    /// Pre-activations of layers 1 and 2 (their sign is the ReLU's mask:
    /// on at >= 0, as candle's ReLU gradient).
    v1: Vec<T>,
    v2: Vec<T>,
    h1: Vec<T>,
    h2: Vec<T>,
    g: Vec<T>,
}

impl FusedConv {
    fn k(&self) -> usize {
        match self.mode {
            ConvMode::Depthwise => self.c_in,
            ConvMode::Full => self.c_in * self.c_out,
        }
    }

    fn layout(&self) -> MlpLayout {
        MlpLayout {
            blocks: self.blocks,
            block: self.block,
        }
    }

    /// Whether this CPU runs the AVX2 inner loops (the same arithmetic in
    /// the same order, 8 lanes wide: results are identical either way).
    pub fn simd_available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
            *AVX2.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
        }
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// The number of parameters the op expects (the flat input's length).
    pub fn parameter_count(blocks: usize, block: usize) -> usize {
        MlpLayout { blocks, block }.len()
    }

    pub fn apply(&self, features: &Tensor, parameters: &Tensor) -> Result<Tensor> {
        features
            .contiguous()?
            .apply_op2(&parameters.contiguous()?, self.clone())
    }

    fn offset<T: WithDType>(&self, p: usize) -> [T; 3] {
        let [x, y, z] = self.geometry.offset[p].map(|v| T::from_f64(v as f64));
        let [c, s] = self.rotation.map(|v| T::from_f64(v as f64));
        // Quat::from_rotation_y: x' = c x + s z, z' = c z - s x (in T).
        [c * x + s * z, y, c * z - s * x]
    }

    /// The kernel MLP at pair `p`: fills `a` (h1, h2 and g = h3 * w_p; g
    /// past the K kernel outputs is unused). Loops run over contiguous
    /// output neurons, so they vectorise.
    #[inline(always)]
    fn eval_mlp<T: WithDType>(&self, w: &[T], p: usize, a: &mut Activations<T>) {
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

    fn activations<T: WithDType>(&self) -> Activations<T> {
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

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_centre_avx2<T: WithDType>(
        &self,
        f: &[T],
        w: &[T],
        o: usize,
        rows: &mut [T],
        run: &mut [T],
        a: &mut Activations<T>,
    ) {
        self.forward_centre(f, w, o, rows, run, a)
    }

    /// Floats of one pair's saved activations (v1, v2 and g).
    fn record(&self) -> usize {
        2 * self.layout().n() + self.k()
    }

    fn forward<T: WithDType>(&self, f: &[T], w: &[T]) -> Vec<T> {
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
                |a, (o, (rows, run))| {
                    #[cfg(target_arch = "x86_64")]
                    if self.simd {
                        // SAFETY: `simd` is set only where the CPU has AVX2.
                        unsafe { self.forward_centre_avx2(f, w, o, rows, run, a) };
                        return;
                    }
                    self.forward_centre(f, w, o, rows, run, a);
                },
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
        back_layer(&a.h2, &a.v2, dh3, dh2, dw, wt, l.w3(), bsz);
        back_layer(&a.h1, &a.v1, dh2, dh1, dw, wt, l.w2(), bsz);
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

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn backward_pair_avx2<T: WithDType>(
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
        self.backward_pair(f, w, wt, d, saved, p, g_row, s)
    }

    /// Gradients of the features and of the flat MLP parameters given the
    /// output's gradient `d`.
    fn backward<T: WithDType>(&self, f: &[T], w: &[T], d: &[T]) -> (Vec<T>, Vec<T>) {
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
                    #[cfg(target_arch = "x86_64")]
                    if self.simd {
                        // SAFETY: `simd` is set only where the CPU has AVX2.
                        unsafe {
                            self.backward_pair_avx2(f, w, wt, d, saved, p, g_row, &mut scratch)
                        };
                        return scratch;
                    }
                    self.backward_pair(f, w, wt, d, saved, p, g_row, &mut scratch);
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

/// h = max(v, 0).
#[inline(always)]
fn relu<T: WithDType>(v: &[T], h: &mut [T]) {
    let zero = T::zero();
    for (h, &v) in h.iter_mut().zip(v) {
        *h = if v > zero { v } else { zero };
    }
}

/// Forward through one block-diagonal layer (blocks of B): out = in W + b.
#[inline(always)]
fn block_layer<T: WithDType, const B: usize>(input: &[T], out: &mut [T], m: &[T], bias: &[T]) {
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
fn block_layer_any<T: WithDType>(input: &[T], out: &mut [T], m: &[T], bias: &[T], bsz: usize) {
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

/// Backward through one block-diagonal layer y = x W + b: adds x (x) dy to
/// W's gradient (at `w_at` of `dw`) and writes dx = dy W^T, zero where the
/// ReLU that made x = relu(v) was off (v < 0). `wt` holds W transposed per
/// block.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn back_layer<T: WithDType>(
    x: &[T],
    v: &[T],
    dy: &[T],
    dx: &mut [T],
    dw: &mut [T],
    wt: &[T],
    w_at: usize,
    bsz: usize,
) {
    match bsz {
        8 => back_layer_n::<T, 8>(x, v, dy, dx, dw, wt, w_at),
        4 => back_layer_n::<T, 4>(x, v, dy, dx, dw, wt, w_at),
        _ => back_layer_any(x, v, dy, dx, dw, wt, w_at, bsz),
    }
}

#[inline(always)]
fn back_layer_n<T: WithDType, const B: usize>(
    x: &[T],
    v: &[T],
    dy: &[T],
    dx: &mut [T],
    dw: &mut [T],
    wt: &[T],
    w_at: usize,
) {
    let zero = T::zero();
    let blocks = x.len() / B;
    let gw_all = &mut dw[w_at..][..blocks * B * B];
    let m_all = &wt[w_at..][..blocks * B * B];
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

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn back_layer_any<T: WithDType>(
    x: &[T],
    v: &[T],
    dy: &[T],
    dx: &mut [T],
    dw: &mut [T],
    wt: &[T],
    w_at: usize,
    bsz: usize,
) {
    let zero = T::zero();
    for (b, (((xb, vb), dyb), dxb)) in x
        .chunks_exact(bsz)
        .zip(v.chunks_exact(bsz))
        .zip(dy.chunks_exact(bsz))
        .zip(dx.chunks_exact_mut(bsz))
        .enumerate()
    {
        let gw = &mut dw[w_at + b * bsz * bsz..][..bsz * bsz];
        for (&xi, row) in xb.iter().zip(gw.chunks_exact_mut(bsz)) {
            for (g, &d) in row.iter_mut().zip(dyb) {
                *g += xi * d;
            }
        }
        dxb.iter_mut().for_each(|v| *v = zero);
        let m = &wt[w_at + b * bsz * bsz..][..bsz * bsz];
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

fn contiguous<'a, T: WithDType>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [T]> {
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
