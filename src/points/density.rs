//! Per-point density for Monte Carlo convolution.
//!
//! MC convolution divides each neighbour's contribution by the sampling
//! density at that neighbour, so the result does not depend on how densely
//! the surface was sampled. The density is a Gaussian kernel density
//! estimate with bandwidth sigma = h * r:
//!
//!   p(y) = (1 / |N_r(y)|) * sum_{k in N_r(y)} K_sigma(y - y_k),
//!   K_sigma(d) = exp(-|d|² / (2 sigma²)) / ((2 pi)^{3/2} sigma³),
//!
//! where N_r(y) are the level's points within r of y, y itself included (the
//! self term keeps p > 0). [`kde_density`] evaluates it once per point and
//! level, O(k) per point. The original MCCNN code instead re-estimates it for
//! every (centre x, neighbour y) pair over the centre's receptive field,
//! [`kde_density_per_pair`], which is O(k²) per output point and depends on
//! the centre.

use super::HashGrid;
use glam::Vec3;
use rayon::prelude::*;

fn gaussian(d2: f32, sigma: f32) -> f32 {
    let norm = 1.0 / ((2.0 * std::f32::consts::PI).powf(1.5) * sigma * sigma * sigma);
    norm * (-d2 / (2.0 * sigma * sigma)).exp()
}

/// p(y) for every point of a level (see the module docs), with receptive
/// radius `r` and relative bandwidth `h`.
pub fn kde_density(positions: &[Vec3], grid: &HashGrid, r: f32, h: f32) -> Vec<f32> {
    let sigma = h * r;
    positions
        .par_iter()
        .map(|&y| {
            let mut sum = 0.0f32;
            let mut count = 0u32;
            grid.for_each_within(positions, y, r, |_, d2| {
                sum += gaussian(d2, sigma);
                count += 1;
            });
            if count == 0 {
                // Only a non-finite position has no neighbour (not even itself).
                gaussian(0.0, sigma)
            } else {
                sum / count as f32
            }
        })
        .collect()
}

/// The original per-pair estimate: the density at neighbour `y_j` of centre
/// `x`, estimated over x's receptive field `neighbours` only.
pub fn kde_density_per_pair(positions: &[Vec3], neighbours: &[u32], j: u32, r: f32, h: f32) -> f32 {
    let sigma = h * r;
    let y = positions[j as usize];
    let sum: f32 = neighbours
        .iter()
        .map(|&k| gaussian(positions[k as usize].distance_squared(y), sigma))
        .sum();
    sum / neighbours.len().max(1) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    fn plane(n: usize, seed: u64) -> Vec<Vec3> {
        let mut r = Pcg32::new(seed, 4);
        (0..n)
            .map(|_| Vec3::new(r.next_f32(), 0.0, r.next_f32()))
            .collect()
    }

    /// p is the sampling pdf normalised over the neighbourhood. On a plane
    /// sampled uniformly at rho points per unit area (sigma << r):
    ///   sum_k K ~ rho / (sqrt(2 pi) sigma) + K(0)   (the continuum plus the self term),
    ///   |N_r| ~ rho pi r²,
    /// so p ~ (rho / (sqrt(2 pi) sigma) + K(0)) / (rho pi r²): independent of rho
    /// but for the self term, which adds 1 / (2 pi sigma² rho) relative.
    #[test]
    fn density_matches_its_analytic_value_at_two_sampling_rates() {
        let r = 0.05;
        let h = 0.25;
        let sigma = h * r;
        let pi = std::f32::consts::PI;
        let interior = |p: &Vec3| p.x > 0.2 && p.x < 0.8 && p.z > 0.2 && p.z < 0.8;
        for n in [5_000usize, 20_000] {
            let pts = plane(n, n as u64);
            let grid = HashGrid::build(&pts, r);
            let d = kde_density(&pts, &grid, r, h);
            let inner: Vec<f32> = pts
                .iter()
                .zip(&d)
                .filter(|(p, _)| interior(p))
                .map(|(_, d)| *d)
                .collect();
            let mean = inner.iter().sum::<f32>() / inner.len() as f32;
            let rho = n as f32;
            let analytic =
                (rho / ((2.0 * pi).sqrt() * sigma) + gaussian(0.0, sigma)) / (rho * pi * r * r);
            assert!(
                (mean / analytic - 1.0).abs() < 0.1,
                "n = {n}: {mean} vs analytic {analytic}"
            );
        }
    }

    #[test]
    fn per_point_and_per_pair_agree_in_the_interior() {
        let r = 0.05;
        let h = 0.25;
        let pts = plane(20_000, 3);
        let grid = HashGrid::build(&pts, r);
        let d = kde_density(&pts, &grid, r, h);
        let centre = Vec3::new(0.5, 0.0, 0.5);
        let neighbours = grid.within(&pts, centre, r);
        assert!(neighbours.len() > 50);
        // Neighbours near the centre see nearly the same neighbourhood either way.
        let mut worst = 0.0f32;
        for &j in &neighbours {
            if pts[j as usize].distance(centre) < 0.2 * r {
                let pair = kde_density_per_pair(&pts, &neighbours, j, r, h);
                worst = worst.max((pair / d[j as usize] - 1.0).abs());
            }
        }
        assert!(worst < 0.25, "per-pair vs per-point differ by {worst}");
    }

    #[test]
    fn isolated_and_duplicate_points_stay_finite() {
        let pts = vec![Vec3::ZERO, Vec3::ZERO, Vec3::new(10.0, 0.0, 0.0), Vec3::NAN];
        let grid = HashGrid::build(&pts, 0.1);
        let d = kde_density(&pts, &grid, 0.1, 0.25);
        assert!(d.iter().all(|x| x.is_finite() && *x > 0.0), "{d:?}");
        // The isolated point has only its self term: the largest possible density.
        assert_eq!(d[2], gaussian(0.0, 0.025));
    }
}
