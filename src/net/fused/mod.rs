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
use candle_core::{Result, Tensor};
use std::sync::Arc;

/// Defines `fn $dispatch` on [`FusedConv`], which runs the `#[inline(always)]`
/// method `$inner` compiled with AVX2 when `simd` is set (the same code, so
/// the same arithmetic in the same order) and as it is otherwise. Defined
/// before the submodules that use it.
macro_rules! simd_dispatch {
    ($(#[$attr:meta])* fn $dispatch:ident => $inner:ident<$t:ident>($($arg:ident: $ty:ty),* $(,)?)) => {
        $(#[$attr])*
        #[inline(always)]
        fn $dispatch<$t: candle_core::WithDType>(&self, $($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            if self.simd {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2<$t: candle_core::WithDType>(
                    conv: &$crate::net::fused::FusedConv,
                    $($arg: $ty),*
                ) {
                    conv.$inner($($arg),*)
                }
                // SAFETY: `simd` is set only where the CPU has AVX2.
                unsafe { avx2(self, $($arg),*) };
                return;
            }
            self.$inner($($arg),*)
        }
    };
}

mod backward;
mod forward;
mod kernels;
mod layer_ops;
mod op;

pub use layer_ops::{column_stats, BatchNormTrain, LeakyRelu};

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
}
