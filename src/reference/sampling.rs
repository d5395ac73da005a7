//! Random numbers and sample patterns: a PCG32 generator seeded per point /
//! pixel (never per thread), hash-based Owen-scrambled Sobol points for the
//! first two dimensions, and the warps (cosine hemisphere, uniform sphere).
//!
//! Everything here is a pure function of its seed, so a result does not
//! depend on how rayon splits the work.

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

pub use crate::util::rng::mix64;

/// The seed of one work item: a hash of the user's seed, the item's index
/// (point or pixel) and a tag that separates the estimators.
pub fn item_seed(seed: u64, index: u64, tag: u64) -> u64 {
    mix64(seed ^ mix64(index ^ mix64(tag)))
}

/// PCG32 (O'Neill's pcg32: 64-bit LCG state, XSH-RR output), seeded with
/// [`Rng::from_seed`].
pub type Rng = crate::util::rng::Pcg32;

/// Which pattern gives the first two dimensions of each estimator (the AO
/// direction, the first GI bounce, the direct-light sample).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SamplerKind {
    /// Independent uniform random numbers (PCG32).
    Random,
    /// Owen-scrambled Sobol (0,2)-sequence, a different scramble per point
    /// (randomised quasi-Monte Carlo: unbiased, lower variance).
    #[default]
    Sobol,
}

/// A 2D sample source for one work item.
#[derive(Clone, Debug)]
pub struct Sampler2D {
    kind: SamplerKind,
    seed_x: u32,
    seed_y: u32,
}

impl Sampler2D {
    pub fn new(kind: SamplerKind, seed: u64) -> Sampler2D {
        let h = mix64(seed ^ 0x0123_4567_89ab_cdef);
        Sampler2D {
            kind,
            seed_x: h as u32,
            seed_y: (h >> 32) as u32,
        }
    }

    /// Sample `k` of the item (Sobol), or the next two numbers of `rng` (random).
    #[inline]
    pub fn get(&self, k: u32, rng: &mut Rng) -> Vec2 {
        match self.kind {
            SamplerKind::Random => rng.next_2d(),
            SamplerKind::Sobol => Vec2::new(
                to_unit(owen_scramble(sobol_dim0(k), self.seed_x)),
                to_unit(owen_scramble(sobol_dim1(k), self.seed_y)),
            ),
        }
    }
}

#[inline]
fn to_unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// First Sobol dimension: the base-2 van der Corput sequence.
#[inline]
pub fn sobol_dim0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Second Sobol dimension (primitive polynomial x + 1: v_k = v_{k-1} ^ (v_{k-1} >> 1)).
#[inline]
pub fn sobol_dim1(mut i: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut x = 0u32;
    while i != 0 {
        if i & 1 != 0 {
            x ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    x
}

/// Nested uniform (Owen) scramble of a 32-bit fraction, hash-based
/// (Burley 2020, "Practical Hash-based Owen Scrambling").
#[inline]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v = v.wrapping_add(seed);
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v.reverse_bits()
}

/// An orthonormal basis `(t, b)` with `t x b = n` (Duff et al. 2017).
#[inline]
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// Concentric (Shirley-Chiu) map of the unit square onto the unit disk.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, PI / 4.0 * (o.y / o.x))
    } else {
        (o.y, PI / 2.0 - PI / 4.0 * (o.x / o.y))
    };
    Vec2::new(r * theta.cos(), r * theta.sin())
}

/// A cosine-distributed direction about the unit normal `n`
/// (pdf = cos(theta) / pi), by Malley's method on the concentric disk.
#[inline]
pub fn cosine_hemisphere(n: Vec3, u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    let (t, b) = basis(n);
    (t * d.x + b * d.y + n * z).normalize_or(n)
}

/// A uniformly distributed unit vector (pdf = 1 / (4 pi)).
#[inline]
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobol_prefixes_are_02_nets() {
        // Every power-of-two prefix of the scrambled (0,2)-sequence has
        // exactly one point in each of the 2^m elementary intervals of any shape.
        let s = Sampler2D::new(SamplerKind::Sobol, 42);
        let mut rng = Rng::from_seed(0);
        for m in 0..=8u32 {
            let n = 1u32 << m;
            let pts: Vec<Vec2> = (0..n).map(|k| s.get(k, &mut rng)).collect();
            for a in 0..=m {
                let (nx, ny) = (1u32 << a, 1u32 << (m - a));
                let mut seen = vec![false; n as usize];
                for p in &pts {
                    let cell = (p.x * nx as f32) as u32 * ny + (p.y * ny as f32) as u32;
                    assert!(!seen[cell as usize], "m={m} a={a}: two points in one cell");
                    seen[cell as usize] = true;
                }
            }
        }
    }

    #[test]
    fn rng_is_uniform_and_seeded() {
        let mut a = Rng::from_seed(7);
        let mut b = Rng::from_seed(7);
        let mut c = Rng::from_seed(8);
        let xs: Vec<u32> = (0..8).map(|_| a.next_u32()).collect();
        assert_eq!(xs, (0..8).map(|_| b.next_u32()).collect::<Vec<_>>());
        assert_ne!(xs, (0..8).map(|_| c.next_u32()).collect::<Vec<_>>());
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| a.next_f32() as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
    }

    #[test]
    fn cosine_hemisphere_has_the_right_moments() {
        // E[cos] = 2/3 under the cosine distribution; every sample above the surface.
        let n = Vec3::new(0.3, -0.8, 0.52).normalize();
        let mut rng = Rng::from_seed(1);
        let k = 200_000;
        let mut sum = 0.0f64;
        for _ in 0..k {
            let d = cosine_hemisphere(n, rng.next_2d());
            let c = d.dot(n);
            assert!(c >= -1e-6 && (d.length() - 1.0).abs() < 1e-5);
            sum += c as f64;
        }
        assert!((sum / k as f64 - 2.0 / 3.0).abs() < 0.003);
        let (t, b) = basis(n);
        assert!(t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6 && t.dot(b).abs() < 1e-6);
    }
}
