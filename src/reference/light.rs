//! Lights as the path tracer sees them, and the environment-map
//! importance sampler (a 2D CDF over the texels, built once per scene).

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

use crate::scene::{env_lookup_direction, EnvMap, Light};
use crate::util::luminance;

/// The light of a [`super::TraceScene`].
#[derive(Clone, Debug)]
pub enum TraceLight {
    /// No light (AO only).
    None,
    /// Isotropic point light: radiant intensity (W/sr).
    Point { position: Vec3, intensity: Vec3 },
    /// An environment map, sampled by luminance (see [`EnvSampler`]).
    Env(Box<EnvSampler>),
    /// A verification light: every surface point receives this direct
    /// irradiance (W/m^2) whatever its orientation or visibility, as if it
    /// sat inside an enclosure emitting radiance `E / pi` towards it
    /// (the furnace test). Fresnel-weighted entry into a medium receives
    /// `E * (1 - Fbar_ext)`, the cosine-weighted mean transmittance.
    UniformIrradiance(Vec3),
}

impl TraceLight {
    /// The path tracer's form of a scene light (builds the env-map CDF).
    pub fn from_light(light: &Light) -> TraceLight {
        match light {
            Light::Point {
                position,
                intensity,
            } => TraceLight::Point {
                position: *position,
                intensity: *intensity,
            },
            Light::EnvMap { .. } => TraceLight::Env(Box::new(EnvSampler::new(light.clone()))),
        }
    }

    /// Whether the light can illuminate anything (a non-zero intensity, a
    /// map with a non-zero texel and a non-zero scale).
    pub fn gives_light(&self) -> bool {
        match self {
            TraceLight::None => false,
            TraceLight::Point { intensity, .. } => intensity.max_element() > 0.0,
            TraceLight::Env(e) => e.total > 0.0,
            TraceLight::UniformIrradiance(e) => e.max_element() > 0.0,
        }
    }
}

/// Luminance-times-solid-angle importance sampling of an environment map.
///
/// Texel `(i, j)` is chosen with probability proportional to
/// `w(i, j) = max luminance over its 3x3 neighbourhood * sin(theta_j)`
/// (the neighbourhood covers the bilinear filter's footprint, so the pdf is
/// non-zero wherever the filtered radiance is), then a point uniformly in
/// the texel's (u, v) rectangle. The solid-angle pdf of the direction is
/// `P(i, j) * W * H / (2 pi^2 sin(theta))`. Directions and radiance go
/// through the scene module's mapping (`EnvMap::direction_of_uv`,
/// `env_lookup_direction`, `Light::environment_radiance`), rotation and
/// scale included.
#[derive(Clone, Debug)]
pub struct EnvSampler {
    light: Light,
    rotation_deg: f32,
    width: u32,
    height: u32,
    /// Cumulative row weights, normalised (length H, last = 1).
    row_cdf: Vec<f32>,
    /// Per row, cumulative texel weights, normalised (H x W).
    col_cdf: Vec<f32>,
    /// Probability of each texel (H x W).
    prob: Vec<f32>,
    /// Sum of the weights (0: the map gives no light).
    pub total: f64,
}

impl EnvSampler {
    /// `light` must be `Light::EnvMap`; a point light gives an empty sampler.
    pub fn new(light: Light) -> EnvSampler {
        let (map, scale, rotation_deg) = match &light {
            Light::EnvMap {
                map,
                scale,
                rotation_deg,
                ..
            } => (map.clone(), *scale, *rotation_deg),
            Light::Point { .. } => (
                std::sync::Arc::new(EnvMap::constant(1, 1, Vec3::ZERO)),
                0.0,
                0.0,
            ),
        };
        let (w, h) = (map.width as usize, map.height as usize);
        let lum: Vec<f32> = map.texels.iter().map(|&c| luminance(c).max(0.0)).collect();
        let mut weight = vec![0.0f64; w * h];
        for j in 0..h {
            let sin_t = ((j as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin();
            for i in 0..w {
                let mut m = 0.0f32;
                for dj in -1i64..=1 {
                    let jj = (j as i64 + dj).clamp(0, h as i64 - 1) as usize;
                    for di in -1i64..=1 {
                        let ii = (i as i64 + di).rem_euclid(w as i64) as usize;
                        m = m.max(lum[jj * w + ii]);
                    }
                }
                weight[j * w + i] = m as f64 * sin_t * scale.max(0.0) as f64;
            }
        }
        let total: f64 = weight.iter().sum();
        let mut row_cdf = vec![0.0f32; h];
        let mut col_cdf = vec![0.0f32; w * h];
        let mut prob = vec![0.0f32; w * h];
        if total > 0.0 {
            let mut acc = 0.0f64;
            for j in 0..h {
                let row = &weight[j * w..(j + 1) * w];
                let rs: f64 = row.iter().sum();
                let mut racc = 0.0f64;
                for i in 0..w {
                    racc += row[i];
                    col_cdf[j * w + i] = if rs > 0.0 { (racc / rs) as f32 } else { 0.0 };
                    prob[j * w + i] = (row[i] / total) as f32;
                }
                if rs > 0.0 {
                    col_cdf[j * w + w - 1] = 1.0;
                }
                acc += rs;
                row_cdf[j] = (acc / total) as f32;
            }
            row_cdf[h - 1] = 1.0;
        }
        EnvSampler {
            light,
            rotation_deg,
            width: w as u32,
            height: h as u32,
            row_cdf,
            col_cdf,
            prob,
            total,
        }
    }

    /// Radiance arriving from world direction `dir` (the scene's lookup).
    #[inline]
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        self.light.environment_radiance(dir)
    }

    /// A direction (world) and its solid-angle pdf; `None` if the map is black.
    pub fn sample(&self, u: Vec2) -> Option<(Vec3, f32)> {
        if self.total <= 0.0 {
            return None;
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let j = self.row_cdf.partition_point(|&c| c <= u.y).min(h - 1);
        let lo = if j == 0 { 0.0 } else { self.row_cdf[j - 1] };
        let span = self.row_cdf[j] - lo;
        // Re-use the remainder of u.y for the position within the row.
        let fy = if span > 0.0 {
            ((u.y - lo) / span).clamp(0.0, 0.999_999)
        } else {
            0.5
        };
        let row = &self.col_cdf[j * w..(j + 1) * w];
        let i = row.partition_point(|&c| c <= u.x).min(w - 1);
        let clo = if i == 0 { 0.0 } else { row[i - 1] };
        let cspan = row[i] - clo;
        let fx = if cspan > 0.0 {
            ((u.x - clo) / cspan).clamp(0.0, 0.999_999)
        } else {
            0.5
        };
        let uu = (i as f32 + fx) / w as f32;
        let vv = (j as f32 + fy) / h as f32;
        let d_map = EnvMap::direction_of_uv(uu, vv);
        // World direction: the inverse of the lookup rotation.
        let dir = env_lookup_direction(d_map, -self.rotation_deg).normalize_or_zero();
        let pdf = self.pdf(dir);
        if pdf > 0.0 && dir != Vec3::ZERO {
            Some((dir, pdf))
        } else {
            None
        }
    }

    /// Solid-angle pdf of sampling world direction `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        if self.total <= 0.0 {
            return 0.0;
        }
        let (u, v) = EnvMap::uv_of_direction(env_lookup_direction(dir, self.rotation_deg));
        let (w, h) = (self.width as usize, self.height as usize);
        let i = ((u * w as f32) as usize).min(w - 1);
        let j = ((v * h as f32) as usize).min(h - 1);
        let sin_t = (v * PI).sin();
        if sin_t <= 1e-7 {
            return 0.0;
        }
        self.prob[j * w + i] * (w * h) as f32 / (2.0 * PI * PI * sin_t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::sampling::Rng;
    use std::sync::Arc;

    fn env(map: EnvMap, rot: f32) -> Light {
        Light::EnvMap {
            map: Arc::new(map),
            path: "test.exr".into(),
            scale: 2.0,
            rotation_deg: rot,
        }
    }

    #[test]
    fn pdf_integrates_to_one_and_matches_sampling() {
        // A map with a bright blob: the pdf integrates to 1 over the sphere
        // and the estimator of the total radiance over the sphere is right.
        let (w, h) = (32u32, 16u32);
        let texels = (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                if (5..8).contains(&i) && (3..6).contains(&j) {
                    Vec3::new(50.0, 40.0, 30.0)
                } else {
                    Vec3::splat(0.2) * (j as f32 / h as f32)
                }
            })
            .collect();
        let light = env(EnvMap::from_texels(w, h, texels).unwrap(), 37.0);
        let s = EnvSampler::new(light.clone());
        // Quadrature of the pdf and of the radiance over the sphere.
        let n = 400;
        let (mut ipdf, mut irad) = (0.0f64, Vec3::ZERO.as_dvec3());
        for a in 0..n {
            for b in 0..2 * n {
                let theta = (a as f64 + 0.5) / n as f64 * std::f64::consts::PI;
                let phi = (b as f64 + 0.5) / (2 * n) as f64 * 2.0 * std::f64::consts::PI;
                let d = Vec3::new(
                    (theta.sin() * phi.cos()) as f32,
                    theta.cos() as f32,
                    (theta.sin() * phi.sin()) as f32,
                );
                let dw = theta.sin() * (std::f64::consts::PI / n as f64).powi(2);
                ipdf += s.pdf(d) as f64 * dw;
                irad += light.environment_radiance(d).as_dvec3() * dw;
            }
        }
        assert!((ipdf - 1.0).abs() < 0.01, "pdf integral {ipdf}");
        let mut rng = Rng::from_seed(3);
        let k = 200_000;
        let mut est = Vec3::ZERO.as_dvec3();
        for _ in 0..k {
            let (d, pdf) = s.sample(rng.next_2d()).unwrap();
            assert!((s.pdf(d) - pdf).abs() <= 1e-3 * pdf);
            est += (light.environment_radiance(d) / pdf).as_dvec3();
        }
        est /= k as f64;
        let rel = (est - irad).abs() / irad;
        assert!(rel.max_element() < 0.01, "{est} vs {irad}");
    }

    #[test]
    fn black_map_gives_no_light() {
        let s = EnvSampler::new(env(EnvMap::constant(8, 4, Vec3::ZERO), 0.0));
        assert_eq!(s.total, 0.0);
        assert!(s.sample(Vec2::splat(0.5)).is_none());
        assert!(!TraceLight::Env(Box::new(s)).gives_light());
    }
}
