//! Parameter draws: the seeded random stream a shape builder consumes.

use std::f32::consts::PI;

use glam::{Quat, Vec3};

use crate::util::rng::Pcg32;

pub(super) use crate::util::rng::mix64;

/// Parameter draws for one shape.
pub(super) struct Draw {
    pub(super) rng: Pcg32,
}

impl Draw {
    pub(super) fn new(index: u64, seed: u64) -> Draw {
        Draw {
            rng: Pcg32::new(mix64(seed ^ mix64(index ^ 0x632b_e59b_d9b4_e019)), index),
        }
    }

    pub(super) fn unit(&mut self) -> f32 {
        self.rng.next_f32()
    }

    pub(super) fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `lo..=hi`.
    pub(super) fn int(&mut self, lo: u32, hi: u32) -> u32 {
        let span = (hi - lo) as u64 + 1;
        lo + ((self.rng.next_u32() as u64 * span) >> 32) as u32
    }

    pub(super) fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }

    pub(super) fn weighted(&mut self, weights: &[f32]) -> usize {
        let total: f32 = weights.iter().sum();
        let mut x = self.unit() * total;
        for (i, &w) in weights.iter().enumerate() {
            if x < w {
                return i;
            }
            x -= w;
        }
        weights.len() - 1
    }

    /// Uniform on the unit sphere.
    pub(super) fn direction(&mut self) -> Vec3 {
        let z = 2.0 * self.unit() - 1.0;
        let phi = 2.0 * PI * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), z, r * phi.sin())
    }

    /// Uniform random rotation (Shoemake).
    pub(super) fn rotation(&mut self) -> Quat {
        let (u1, u2, u3) = (self.unit(), self.unit(), self.unit());
        let a = (1.0 - u1).sqrt();
        let b = u1.sqrt();
        let (t2, t3) = (2.0 * PI * u2, 2.0 * PI * u3);
        Quat::from_xyzw(a * t2.sin(), a * t2.cos(), b * t3.sin(), b * t3.cos()).normalize()
    }

    /// A random unit vector perpendicular to the unit vector `n`.
    pub(super) fn perpendicular(&mut self, n: Vec3) -> Vec3 {
        let (a, b) = n.any_orthonormal_pair();
        let t = 2.0 * PI * self.unit();
        a * t.cos() + b * t.sin()
    }

    /// `(1, u, v)` with `u, v` uniform in `[lo, 1]`, in a random order.
    pub(super) fn aspect(&mut self, lo: f32) -> Vec3 {
        let v = Vec3::new(1.0, self.range(lo, 1.0), self.range(lo, 1.0));
        self.permuted(v)
    }

    /// `v` with its components in a random order.
    fn permuted(&mut self, v: Vec3) -> Vec3 {
        let mut c = v.to_array();
        for i in (1..3).rev() {
            let j = self.int(0, i as u32) as usize;
            c.swap(i, j);
        }
        Vec3::from_array(c)
    }
}
