//! Per-point sampling density for Monte Carlo convolution.
//!
//! MC convolution integrates over the surface inside the receptive ball:
//! every neighbour's contribution is divided by the sampling density at that
//! neighbour, so the result does not depend on how (or how unevenly) the
//! surface was sampled. We estimate the surface density (points per unit
//! area) once per point and level with a Gaussian kernel of width sigma:
//!
//!   rho(y) = sqrt(2 pi) sigma * max( sum_{k != y, |y_k - y| < 3 sigma} K_sigma(y - y_k), K_sigma(0) ),
//!   K_sigma(d) = exp(-|d|² / (2 sigma²)) / ((2 pi)^{3/2} sigma³).
//!
//! The sum runs over the kernel's support (3 sigma). sigma must be at least
//! the point spacing (for a Poisson-disk level: its radius), otherwise the
//! sum misses the neighbours and rho falls to the floor below, whatever the
//! real density (the MC convolution picks sigma = max(h r, level radius)).
//!
//! The factor sqrt(2 pi) sigma is the inverse of the integral of the 3D
//! kernel over a plane through its centre, so on a flat, uniformly sampled
//! surface rho equals the points per unit area. The sum leaves the point
//! itself out (its own term would bias rho upwards by 1 / (2 pi sigma² rho));
//! the self term K(0) survives only as a floor, which bounds rho away from 0
//! for isolated points. [`kde_density`] is O(k) per point.
//!
//! The original MCCNN code re-estimates the density for every (centre x,
//! neighbour y) pair over the centre's receptive field,
//! p(y | x) = (1/|N(x)|) sum_{k in N(x)} K(y - y_k) ([`kde_density_per_pair`]):
//! O(k²) per output point, and different for every centre.

use super::HashGrid;
use glam::Vec3;
use rayon::prelude::*;

fn gaussian(d2: f32, sigma: f32) -> f32 {
    let norm = 1.0 / ((2.0 * std::f32::consts::PI).powf(1.5) * sigma * sigma * sigma);
    norm * (-d2 / (2.0 * sigma * sigma)).exp()
}

/// Surface sampling density rho(y) (points per unit area) of every point,
/// with kernel width `sigma` (see the module docs). The sum runs over the
/// kernel's support (3 sigma), independent of any convolution radius.
pub fn kde_density(positions: &[Vec3], sigma: f32) -> Vec<f32> {
    let support = 3.0 * sigma;
    let grid = HashGrid::build(positions, support);
    let plane = (2.0 * std::f32::consts::PI).sqrt() * sigma;
    let floor = gaussian(0.0, sigma);
    (0..positions.len())
        .into_par_iter()
        .map(|j| {
            let y = positions[j];
            let mut sum = 0.0f32;
            grid.for_each_within(positions, y, support, |k, d2| {
                if k as usize != j {
                    sum += gaussian(d2, sigma);
                }
            });
            plane * sum.max(floor)
        })
        .collect()
}

/// The original per-pair estimate p(y_j | x) over the centre's receptive
/// field `neighbours` (a pdf in 1/volume, normalised by |N(x)|).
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

    fn interior_mean(pts: &[Vec3], d: &[f32]) -> f32 {
        let inner: Vec<f32> = pts
            .iter()
            .zip(d)
            .filter(|(p, _)| p.x > 0.2 && p.x < 0.8 && p.z > 0.2 && p.z < 0.8)
            .map(|(_, d)| *d)
            .collect();
        inner.iter().sum::<f32>() / inner.len() as f32
    }

    /// On a uniformly sampled unit square rho equals the number of points
    /// per unit area, at any sampling rate.
    #[test]
    fn density_is_points_per_area() {
        let r = 0.05;
        for n in [5_000usize, 20_000] {
            let pts = plane(n, n as u64);
            let mean = interior_mean(&pts, &kde_density(&pts, 0.25 * r));
            assert!(
                (mean / n as f32 - 1.0).abs() < 0.05,
                "n = {n}: rho = {mean}"
            );
        }
    }

    /// A 4:1 step in sampling rate is seen as a 4:1 step in rho.
    #[test]
    fn density_follows_uneven_sampling() {
        let mut r = Pcg32::new(8, 8);
        let pts: Vec<Vec3> = (0..20_000)
            .map(|_| {
                let x = if r.next_f32() < 0.8 {
                    r.next_f32() * 0.5
                } else {
                    0.5 + r.next_f32() * 0.5
                };
                Vec3::new(x, 0.0, r.next_f32())
            })
            .collect();
        let d = kde_density(&pts, 0.25 * 0.05);
        let side = |lo: f32, hi: f32| {
            let v: Vec<f32> = pts
                .iter()
                .zip(&d)
                .filter(|(p, _)| p.x > lo && p.x < hi && p.z > 0.2 && p.z < 0.8)
                .map(|(_, d)| *d)
                .collect();
            v.iter().sum::<f32>() / v.len() as f32
        };
        let ratio = side(0.1, 0.4) / side(0.6, 0.9);
        assert!((ratio - 4.0).abs() < 0.3, "{ratio}");
    }

    #[test]
    fn per_point_and_per_pair_agree_in_the_interior() {
        // Up to the normalisation: per-pair is a pdf over the receptive
        // field, p(y|x) = rho(y) / (sqrt(2 pi) sigma |N(x)|) (+ self term).
        let r = 0.05;
        let h = 0.25;
        let sigma = h * r;
        let pts = plane(20_000, 3);
        let grid = HashGrid::build(&pts, r);
        let d = kde_density(&pts, h * r);
        let centre = Vec3::new(0.5, 0.0, 0.5);
        let neighbours = grid.within(&pts, centre, r);
        assert!(neighbours.len() > 50);
        let mut worst = 0.0f32;
        for &j in &neighbours {
            if pts[j as usize].distance(centre) < 0.2 * r {
                let pair = kde_density_per_pair(&pts, &neighbours, j, r, h)
                    - gaussian(0.0, sigma) / neighbours.len() as f32;
                let from_point = d[j as usize]
                    / ((2.0 * std::f32::consts::PI).sqrt() * sigma * neighbours.len() as f32);
                worst = worst.max((pair / from_point - 1.0).abs());
            }
        }
        assert!(worst < 0.25, "per-pair vs per-point differ by {worst}");
    }

    #[test]
    fn isolated_and_duplicate_points_stay_finite() {
        let pts = vec![Vec3::ZERO, Vec3::ZERO, Vec3::new(10.0, 0.0, 0.0), Vec3::NAN];
        let d = kde_density(&pts, 0.025);
        assert!(d.iter().all(|x| x.is_finite() && *x > 0.0), "{d:?}");
        // The isolated point sits on the floor (its own kernel only).
        let sigma = 0.025;
        let floor = (2.0 * std::f32::consts::PI).sqrt() * sigma * gaussian(0.0, sigma);
        assert_eq!(d[2], floor);
        // Two coincident points: each sees the other's full kernel, K(0).
        assert_eq!(d[0], floor);
        let three = vec![Vec3::ZERO; 3];
        let d3 = kde_density(&three, 0.025);
        assert!((d3[0] / floor - 2.0).abs() < 1e-5);
    }
}
