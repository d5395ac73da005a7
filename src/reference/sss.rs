//! The dielectric boundary of the subsurface medium: Fresnel reflectance
//! and its cosine-weighted hemispherical mean.

use glam::Vec3;

/// Unpolarised Fresnel reflectance of a smooth dielectric boundary for
/// light arriving at `cos_i` (cosine to the normal on the incident side)
/// when `eta = n_transmitted / n_incident`. 1 under total internal
/// reflection and at grazing incidence; exactly 0 for `eta = 1`.
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    if eta == 1.0 {
        return 0.0;
    }
    let cos_i = cos_i.clamp(0.0, 1.0);
    if cos_i <= 0.0 {
        return 1.0;
    }
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    (0.5 * (rs * rs + rp * rp)).clamp(0.0, 1.0)
}

/// `Fbar = 2 * integral_0^1 F(mu) mu dmu`: the reflectance of the boundary
/// for cosine-distributed (diffuse) incident light (midpoint rule, 2^16 steps).
pub fn fresnel_mean(eta: f32) -> f32 {
    if eta == 1.0 {
        return 0.0;
    }
    let n = 1usize << 16;
    let mut s = 0.0f64;
    for k in 0..n {
        let mu = (k as f64 + 0.5) / n as f64;
        s += 2.0 * mu * fresnel_dielectric(mu as f32, eta) as f64;
    }
    (s / n as f64) as f32
}

/// The medium as the walk uses it.
#[derive(Clone, Copy, Debug)]
pub struct MediumData {
    pub sigma_a: Vec3,
    pub sigma_s: Vec3,
    pub sigma_t: Vec3,
    pub ior: f32,
    /// Mean internal reflectance (light inside hitting the boundary).
    pub fbar_int: f32,
    /// Mean external reflectance (light outside arriving at the boundary).
    pub fbar_ext: f32,
}

impl MediumData {
    pub fn new(sigma_a: Vec3, sigma_s: Vec3, ior: f32) -> MediumData {
        MediumData {
            sigma_a,
            sigma_s,
            sigma_t: sigma_a + sigma_s,
            ior,
            fbar_int: fresnel_mean(1.0 / ior),
            fbar_ext: fresnel_mean(ior),
        }
    }

    /// Transmittance leaving the medium at internal cosine `cos`.
    #[inline]
    pub fn t_int(&self, cos: f32) -> f32 {
        1.0 - fresnel_dielectric(cos, 1.0 / self.ior)
    }

    /// Transmittance entering the medium at external cosine `cos`.
    #[inline]
    pub fn t_ext(&self, cos: f32) -> f32 {
        1.0 - fresnel_dielectric(cos, self.ior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_known_values() {
        // Normal incidence ((n-1)/(n+1))^2; ior 1 reflects nothing; TIR.
        let r0 = ((1.5f32 - 1.0) / 2.5).powi(2);
        assert!((fresnel_dielectric(1.0, 1.5) - r0).abs() < 1e-6);
        assert!((fresnel_dielectric(1.0, 1.0 / 1.5) - r0).abs() < 1e-6);
        assert_eq!(fresnel_dielectric(0.3, 1.0), 0.0);
        let crit = (1.0f32 - 1.0 / (1.5 * 1.5)).sqrt(); // cos of the critical angle
        assert_eq!(fresnel_dielectric(crit * 0.99, 1.0 / 1.5), 1.0);
        assert!(fresnel_dielectric(crit * 1.01, 1.0 / 1.5) < 1.0);
        assert_eq!(fresnel_dielectric(0.0, 1.5), 1.0);
    }

    #[test]
    fn mean_reflectances_obey_the_eta_squared_relation() {
        // Reciprocity: 1 - Fbar_int = (1 - Fbar_ext) / eta^2.
        for eta in [1.0f32, 1.3, 1.5, 2.0, 3.0] {
            let (ext, int) = (fresnel_mean(eta), fresnel_mean(1.0 / eta));
            assert!(
                ((1.0 - int) - (1.0 - ext) / (eta * eta)).abs() < 2e-4,
                "eta {eta}: ext {ext} int {int}"
            );
        }
        // Published value: Fbar_ext(1.5) = 0.0918 (e.g. d'Eon's tables: 0.092).
        assert!(
            (fresnel_mean(1.5) - 0.0918).abs() < 0.001,
            "{}",
            fresnel_mean(1.5)
        );
    }
}
