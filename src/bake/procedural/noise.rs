//! Smooth fractal value noise for SDF displacement.

use glam::Vec3;

/// Smooth fractal value noise in [-1, 1]: `octaves` octaves of trilinearly
/// interpolated lattice values (quintic fade), frequency doubling and
/// amplitude times `gain` per octave, normalised by the sum of amplitudes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Noise {
    pub seed: u32,
    pub frequency: f32,
    pub octaves: u32,
    pub gain: f32,
}

impl Noise {
    pub fn eval(&self, p: Vec3) -> f32 {
        let mut sum = 0.0;
        let mut norm = 0.0;
        let mut amp = 1.0;
        let mut freq = self.frequency;
        for o in 0..self.octaves.max(1) {
            let seed = self.seed.wrapping_add(o.wrapping_mul(0x9e37_79b9));
            let offset = Vec3::new(17.31, 5.77, 11.13) * o as f32;
            sum += amp * value_noise(seed, p * freq + offset);
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        sum / norm
    }

    /// Upper bound of the gradient magnitude: per octave at most
    /// `2 * 15/8 * sqrt(3) * frequency` (the fade's steepest slope on a
    /// lattice step of at most 2).
    pub fn lipschitz(&self) -> f32 {
        let mut sum = 0.0;
        let mut norm = 0.0;
        let mut amp = 1.0;
        let mut freq = self.frequency;
        for _ in 0..self.octaves.max(1) {
            sum += amp * freq;
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        2.0 * 1.875 * 3f32.sqrt() * sum / norm
    }
}

fn hash3(seed: u32, x: i32, y: i32, z: i32) -> u32 {
    let mut h = seed
        ^ (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^ (h >> 16)
}

fn lattice(seed: u32, x: i32, y: i32, z: i32) -> f32 {
    (hash3(seed, x, y, z) >> 8) as f32 * (2.0 / 16_777_215.0) - 1.0
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn value_noise(seed: u32, p: Vec3) -> f32 {
    let f = p.floor();
    let (x, y, z) = (f.x as i32, f.y as i32, f.z as i32);
    let t = p - f;
    let (u, v, w) = (fade(t.x), fade(t.y), fade(t.z));
    let l = |dx, dy, dz| lattice(seed, x + dx, y + dy, z + dz);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(l(0, 0, 0), l(1, 0, 0), u);
    let x10 = lerp(l(0, 1, 0), l(1, 1, 0), u);
    let x01 = lerp(l(0, 0, 1), l(1, 0, 1), u);
    let x11 = lerp(l(0, 1, 1), l(1, 1, 1), u);
    lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
}
