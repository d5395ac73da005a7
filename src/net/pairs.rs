//! The (centre, neighbour) pairs of one Monte Carlo convolution, prepared
//! on the CPU from positions: relative offsets in the unit ball and the
//! Monte Carlo weight 1 / n(y_j) of every pair (n: the expected neighbour
//! count at y_j's sampling density). No gradient flows
//! through positions or densities.

use super::fused::{PairGeometry, PairIndex};
pub use crate::core::{gather_window, kernel_width};
use crate::points::{kde_density, HashGrid};
use std::sync::Arc;

use candle_core::{DType, Device, Result, Tensor};
use glam::Vec3;

/// The level's surface density (kernel width `sigma`) times the disc area
/// pi r²: the neighbour count a point would have within `r` on a flat
/// surface at its local sampling rate. A pair's Monte Carlo weight is its
/// inverse, so sum_j f_j g_j / n(y_j) estimates the mean of f g over the
/// disc, whatever the sampling (docs/point-cloud.md).
pub fn normalised_density(positions: &[Vec3], r: f32, sigma: f32) -> Vec<f32> {
    let area = std::f32::consts::PI * r * r;
    kde_density(positions, sigma)
        .into_iter()
        .map(|rho| rho * area)
        .collect()
}

/// CPU-side pairs (also what the GPU port is checked against).
#[derive(Debug, Clone, Default)]
pub struct PairList {
    pub centre: Vec<u32>,
    pub neighbour: Vec<u32>,
    /// (y_j - x) / r, in the unit ball.
    pub offset: Vec<[f32; 3]>,
    /// 1 / n(y_j), n the expected neighbour count of [`normalised_density`].
    pub weight: Vec<f32>,
    pub n_in: usize,
    pub n_out: usize,
}

impl PairList {
    /// Pairs of every output point `x` with the input points within `r`.
    /// `density` is the input level's normalised density at radius `r`.
    pub fn build(inputs: &[Vec3], density: &[f32], outputs: &[Vec3], r: f32) -> PairList {
        let grid = HashGrid::build(inputs, r);
        let mut list = PairList {
            n_in: inputs.len(),
            n_out: outputs.len(),
            ..Default::default()
        };
        let mut found = Vec::new();
        for (o, &x) in outputs.iter().enumerate() {
            found.clear();
            grid.for_each_within(inputs, x, r, |j, _| found.push(j));
            found.sort_unstable();
            for &j in &found {
                let d = (inputs[j as usize] - x) / r;
                list.centre.push(o as u32);
                list.neighbour.push(j);
                list.offset.push(d.to_array());
                list.weight.push(1.0 / density[j as usize].max(1e-12));
            }
        }
        list
    }

    /// Multiplies every pair's weight by the window (1 - |d|²)², d the
    /// offset over the radius: 1 at the centre, 0 with zero slope at the
    /// radius, so the convolution is continuous in the output's position.
    pub fn apply_window(&mut self) {
        for (w, o) in self.weight.iter_mut().zip(&self.offset) {
            *w *= gather_window(Vec3::from(*o).length_squared());
        }
    }

    pub fn len(&self) -> usize {
        self.centre.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centre.is_empty()
    }
}

/// The pair list as tensors. With `channels` > 1 the feature rows of the
/// colour channels are stacked (channel k of point i at row k * n + i) and
/// the index tensors address every channel; offsets and weights stay
/// per pair, so the kernel MLP runs once per pair for all channels.
#[derive(Debug, Clone)]
pub struct Pairs {
    pub centre: Tensor,
    pub neighbour: Tensor,
    pub offset: Tensor,
    pub weight: Tensor,
    pub n_in: usize,
    pub n_out: usize,
    pub pairs: usize,
    pub channels: usize,
    /// The same pairs grouped for the fused convolution, and their offsets
    /// and weights as it reads them.
    pub index: Arc<PairIndex>,
    pub geometry: Arc<PairGeometry>,
    /// (cos, sin) of a rotation about +Y the fused convolution applies to
    /// the offsets (the `offset` tensor is not rotated); (1, 0) for none.
    pub rotation: [f32; 2],
}

impl Pairs {
    pub fn new(list: &PairList, channels: usize, dtype: DType, device: &Device) -> Result<Pairs> {
        let p = list.len();
        let mut centre = Vec::with_capacity(p * channels);
        let mut neighbour = Vec::with_capacity(p * channels);
        for k in 0..channels {
            centre.extend(list.centre.iter().map(|&c| c + (k * list.n_out) as u32));
            neighbour.extend(list.neighbour.iter().map(|&n| n + (k * list.n_in) as u32));
        }
        let offset: Vec<f32> = list.offset.iter().flatten().copied().collect();
        Ok(Pairs {
            centre: Tensor::from_vec(centre, p * channels, device)?,
            neighbour: Tensor::from_vec(neighbour, p * channels, device)?,
            offset: Tensor::from_vec(offset, (p, 3), device)?.to_dtype(dtype)?,
            weight: Tensor::from_vec(list.weight.clone(), (p, 1), device)?.to_dtype(dtype)?,
            n_in: list.n_in,
            n_out: list.n_out,
            pairs: p,
            channels,
            index: Arc::new(PairIndex::new(
                &list.centre,
                &list.neighbour,
                list.n_in,
                list.n_out,
            )),
            geometry: Arc::new(PairGeometry {
                offset: list.offset.clone(),
                weight: list.weight.clone(),
            }),
            rotation: [1.0, 0.0],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_cover_neighbourhoods_and_weights_average() {
        let mut rng = crate::util::rng::Pcg32::new(1, 1);
        let inputs: Vec<Vec3> = (0..2000)
            .map(|_| Vec3::new(rng.next_f32() * 0.2, 0.0, rng.next_f32() * 0.2))
            .collect();
        let density = normalised_density(&inputs, 0.035, 0.25 * 0.035);
        let outputs = vec![Vec3::new(0.1, 0.0, 0.1), Vec3::new(5.0, 0.0, 5.0)];
        let list = PairList::build(&inputs, &density, &outputs, 0.035);
        // Every pair is within r; the far output has no pair (its conv is 0).
        assert!(list.offset.iter().all(|o| Vec3::from(*o).length() < 1.0));
        assert!(list.centre.iter().all(|&c| c == 0));
        let n = list.len();
        assert!(n > 20, "{n} pairs");
        // Away from the border the weights of a centre sum to ~1: the
        // convolution averages over its disc.
        let sum: f32 = list.weight.iter().sum();
        assert!((sum - 1.0).abs() < 0.15, "{sum}");
    }
}
