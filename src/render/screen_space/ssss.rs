//! SSSS: screen-space subsurface scattering (shaders-glsl/ss_sss.comp; the
//! CPU twin is [`super::cpu::ssss`]) and its diffusion profile: the dipole
//! of Jensen et al. 2001 fitted by a sum of Gaussians as in d'Eon & Luebke
//! 2007, filtered separably in screen space as in Jimenez et al. 2009.

use crate::reference::sss::fresnel_mean;
use crate::scene::Medium;
use glam::Vec3;
use std::f64::consts::PI;

/// Gaussians of the profile (ss_sss.comp `GAUSSIANS`).
pub const GAUSSIANS: usize = 4;

/// Taps per direction of the separable filter, `stride` pixels apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsssParams {
    /// Odd, so the taps are centred on the pixel.
    pub taps: u32,
    pub stride: f32,
}

impl SsssParams {
    /// Width of the window in pixels.
    pub fn window(self) -> f32 {
        self.taps as f32 * self.stride
    }
}

/// The medium's diffusion profile as a sum of Gaussians per channel:
/// `R(r) ≈ Σ_g weight[g] · exp(-r² / (2 sigma[g]²)) / (2π sigma[g]²)`, with
/// `Σ_g weight[g] = total`, the dipole's total diffuse reflectance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SssProfile {
    /// Standard deviation of each Gaussian (world units), per channel.
    pub sigma: [Vec3; GAUSSIANS],
    /// Weight of each Gaussian, per channel.
    pub weight: [Vec3; GAUSSIANS],
    /// Total diffuse reflectance R_d per channel.
    pub total: Vec3,
}

/// Radial samples of the fit.
const FIT_SAMPLES: usize = 256;
/// The widest Gaussian is at most this many mean free paths wide (σ_a = 0
/// has an infinite diffusion length).
const MAX_WIDTH_MFP: f64 = 100.0;
/// Width limits (world units) that keep 1/(2σ²) finite.
const SIGMA_RANGE: (f64, f64) = (1e-6, 1e3);

impl SssProfile {
    /// No subsurface light (no medium).
    pub fn none() -> SssProfile {
        SssProfile {
            sigma: [Vec3::splat(1e-3); GAUSSIANS],
            weight: [Vec3::ZERO; GAUSSIANS],
            total: Vec3::ZERO,
        }
    }

    /// The profile of `m` (isotropic scattering: σ_s' = σ_s), fitted per
    /// channel; the internal diffuse reflectance F_dr of the dipole's
    /// boundary condition is the exact cosine-weighted mean F̄_int of the
    /// reference (`fresnel_mean(1/ior)`).
    pub fn new(m: &Medium) -> SssProfile {
        let ior = if m.ior > 0.0 && m.ior.is_finite() {
            m.ior
        } else {
            1.0
        };
        let fdr = fresnel_mean(1.0 / ior) as f64;
        let mut p = SssProfile::none();
        for c in 0..3 {
            let fit = fit_channel(m.sigma_a[c] as f64, m.sigma_s[c] as f64, fdr);
            p.total[c] = fit.total as f32;
            for g in 0..GAUSSIANS {
                p.sigma[g][c] = fit.sigma[g] as f32;
                p.weight[g][c] = fit.weight[g] as f32;
            }
        }
        p
    }

    /// `1 / (2 σ²)` per Gaussian and channel: what the shader gets.
    pub fn inv_two_var(&self) -> [Vec3; GAUSSIANS] {
        std::array::from_fn(|g| {
            let s = self.sigma[g];
            Vec3::ONE / (2.0 * s * s)
        })
    }
}

/// Dipole quantities of one channel (Jensen et al. 2001, section 2.4).
#[derive(Debug, Clone, Copy)]
pub struct Dipole {
    /// Reduced albedo α' = σ_s' / σ_t'.
    pub albedo: f64,
    /// Effective transport coefficient σ_tr = sqrt(3 σ_a σ_t').
    pub sigma_tr: f64,
    /// Depth of the real source, 1/σ_t' (one mean free path).
    pub z_r: f64,
    /// Height of the virtual source, z_r (1 + 4A/3), A = (1 + F_dr)/(1 - F_dr).
    pub z_v: f64,
}

impl Dipole {
    /// None when the medium does not scatter (σ_s = 0 or σ_t = 0).
    pub fn new(sigma_a: f64, sigma_s: f64, fdr: f64) -> Option<Dipole> {
        let sa = if sigma_a.is_finite() {
            sigma_a.max(0.0)
        } else {
            0.0
        };
        let ss = if sigma_s.is_finite() {
            sigma_s.max(0.0)
        } else {
            0.0
        };
        let st = sa + ss;
        if ss <= 0.0 || st <= 0.0 {
            return None;
        }
        let a = (1.0 + fdr) / (1.0 - fdr).max(1e-6);
        let z_r = 1.0 / st;
        Some(Dipole {
            albedo: ss / st,
            sigma_tr: (3.0 * sa * st).sqrt(),
            z_r,
            z_v: z_r * (1.0 + 4.0 * a / 3.0),
        })
    }

    /// R_d(r): exitance at distance r per unit power entering (per area).
    pub fn profile(&self, r: f64) -> f64 {
        let term = |z: f64| {
            let d = (r * r + z * z).sqrt();
            z * (1.0 + self.sigma_tr * d) * (-self.sigma_tr * d).exp() / (d * d * d)
        };
        self.albedo / (4.0 * PI) * (term(self.z_r) + term(self.z_v))
    }

    /// ∫ R_d dA = α'/2 (e^{-σ_tr z_r} + e^{-σ_tr z_v}).
    pub fn total(&self) -> f64 {
        0.5 * self.albedo * ((-self.sigma_tr * self.z_r).exp() + (-self.sigma_tr * self.z_v).exp())
    }

    /// The diffusion length 1/σ_tr (infinite without absorption).
    pub fn diffusion_length(&self) -> f64 {
        if self.sigma_tr > 0.0 {
            1.0 / self.sigma_tr
        } else {
            f64::INFINITY
        }
    }
}

struct ChannelFit {
    sigma: [f64; GAUSSIANS],
    weight: [f64; GAUSSIANS],
    total: f64,
}

/// Widths: geometric from half the smaller of (mean free path, diffusion
/// length) to the diffusion length (at most 100 mean free paths, at least 4x
/// the smallest); weights: non-negative least squares of the dipole in the
/// measure 2πr dr on (0, 3 σ_max], rescaled to sum to the dipole's total.
fn fit_channel(sigma_a: f64, sigma_s: f64, fdr: f64) -> ChannelFit {
    let Some(dp) = Dipole::new(sigma_a, sigma_s, fdr) else {
        return ChannelFit {
            sigma: [1e-3; GAUSSIANS],
            weight: [0.0; GAUSSIANS],
            total: 0.0,
        };
    };
    let ell = dp.diffusion_length();
    let lo = (0.5 * dp.z_r.min(ell)).clamp(SIGMA_RANGE.0, SIGMA_RANGE.1);
    let hi = ell
        .min(MAX_WIDTH_MFP * dp.z_r)
        .max(4.0 * lo)
        .clamp(SIGMA_RANGE.0, SIGMA_RANGE.1);
    let sigma: [f64; GAUSSIANS] =
        std::array::from_fn(|g| lo * (hi / lo).powf(g as f64 / (GAUSSIANS - 1) as f64));
    let r_max = 3.0 * hi;
    let mut gram = [[0.0f64; GAUSSIANS]; GAUSSIANS];
    let mut rhs = [0.0f64; GAUSSIANS];
    for i in 0..FIT_SAMPLES {
        let r = (i as f64 + 0.5) / FIT_SAMPLES as f64 * r_max;
        let y = 2.0 * PI * r * dp.profile(r);
        let b: [f64; GAUSSIANS] = std::array::from_fn(|g| {
            let s2 = sigma[g] * sigma[g];
            r / s2 * (-r * r / (2.0 * s2)).exp()
        });
        for a in 0..GAUSSIANS {
            rhs[a] += b[a] * y;
            for c in 0..GAUSSIANS {
                gram[a][c] += b[a] * b[c];
            }
        }
    }
    let w = nnls_exhaustive(&gram, &rhs);
    let sum: f64 = w.iter().sum();
    let total = dp.total();
    let weight = if sum > 0.0 && sum.is_finite() {
        w.map(|x| x / sum * total)
    } else {
        [total / GAUSSIANS as f64; GAUSSIANS]
    };
    ChannelFit {
        sigma,
        weight,
        total,
    }
}

/// min |y - B w|² subject to w >= 0 from the normal equations (Gram matrix
/// and B^T y), by trying every support set (4 unknowns: 15 sets).
fn nnls_exhaustive(
    gram: &[[f64; GAUSSIANS]; GAUSSIANS],
    rhs: &[f64; GAUSSIANS],
) -> [f64; GAUSSIANS] {
    let mut best = [0.0; GAUSSIANS];
    // Residual up to the constant |y|²: w^T G w - 2 w^T b (0 for w = 0).
    let mut best_value = 0.0;
    for mask in 1u32..(1 << GAUSSIANS) {
        let idx: Vec<usize> = (0..GAUSSIANS).filter(|&g| mask & (1 << g) != 0).collect();
        let n = idx.len();
        let mut a = vec![vec![0.0f64; n + 1]; n];
        for (i, &gi) in idx.iter().enumerate() {
            for (j, &gj) in idx.iter().enumerate() {
                a[i][j] = gram[gi][gj];
            }
            a[i][n] = rhs[gi];
        }
        let Some(x) = solve(a) else { continue };
        if x.iter().any(|&v| v.is_nan() || v < 0.0) {
            continue;
        }
        let mut w = [0.0; GAUSSIANS];
        for (i, &gi) in idx.iter().enumerate() {
            w[gi] = x[i];
        }
        let mut value = 0.0;
        for p in 0..GAUSSIANS {
            value -= 2.0 * w[p] * rhs[p];
            for q in 0..GAUSSIANS {
                value += w[p] * gram[p][q] * w[q];
            }
        }
        if value < best_value {
            best_value = value;
            best = w;
        }
    }
    best
}

/// Gaussian elimination with partial pivoting of an n x (n+1) system.
fn solve(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let n = a.len();
    let scale = a
        .iter()
        .flat_map(|row| row[..n].iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if !scale.is_finite() || scale <= 0.0 {
        return None;
    }
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() <= scale * 1e-13 {
            return None;
        }
        a.swap(col, pivot);
        let (upper, lower) = a.split_at_mut(col + 1);
        let pivot_row = &upper[col];
        for row in lower.iter_mut() {
            let f = row[col] / pivot_row[col];
            for (t, p) in row[col..=n].iter_mut().zip(&pivot_row[col..=n]) {
                *t -= f * p;
            }
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let mut s = a[row][n];
        for k in row + 1..n {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    Some(x)
}

crate::gpu_struct! {
    /// ss_sss.comp's push constants (128 bytes, the guaranteed minimum).
    pub(super) struct Constants {
        inv_two_var: [[f32; 4]; GAUSSIANS],
        weights: [[f32; 4]; 3],
        taps: u32,
        stride: f32,
        direction: u32,
        pad: u32,
    }
}

impl Constants {
    pub(super) fn new(profile: &SssProfile, p: SsssParams, direction: u32) -> Constants {
        let inv = profile.inv_two_var();
        let mut flat = [0.0f32; 12];
        for g in 0..GAUSSIANS {
            for c in 0..3 {
                flat[3 * g + c] = profile.weight[g][c];
            }
        }
        Constants {
            inv_two_var: inv.map(|v| v.extend(0.0).to_array()),
            weights: std::array::from_fn(|i| std::array::from_fn(|j| flat[4 * i + j])),
            taps: p.taps | 1,
            stride: p.stride,
            direction,
            pad: 0,
        }
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(super) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "ss_sss.comp",
    ])]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn medium(sa: f32, ss: f32, ior: f32) -> Medium {
        Medium {
            sigma_a: Vec3::splat(sa),
            sigma_s: Vec3::splat(ss),
            ior,
        }
    }

    #[test]
    fn dipole_total_matches_its_integral_and_closed_form() {
        for &(sa, ss, fdr) in &[(0.8, 25.0, 0.44), (0.3, 30.0, 0.0), (5.0, 5.0, 0.6)] {
            let d = Dipole::new(sa, ss, fdr).unwrap();
            // Midpoint rule of ∫ R 2πr dr out to many diffusion lengths.
            let r_max = 60.0 * d.diffusion_length().min(1e3 * d.z_r);
            let n = 400_000;
            let mut s = 0.0;
            for i in 0..n {
                let r = (i as f64 + 0.5) / n as f64 * r_max;
                s += 2.0 * PI * r * d.profile(r) * r_max / n as f64;
            }
            assert!(
                (s - d.total()).abs() < 2e-3 * d.total(),
                "{s} vs {}",
                d.total()
            );
            // Jensen's closed form.
            let a = (1.0 + fdr) / (1.0 - fdr);
            let k = (3.0 * (1.0 - d.albedo)).sqrt();
            let jensen = 0.5 * d.albedo * (1.0 + (-4.0 / 3.0 * a * k).exp()) * (-k).exp();
            assert!((jensen - d.total()).abs() < 1e-12);
        }
    }

    #[test]
    fn profile_conserves_energy_and_is_monotone_in_absorption() {
        // No absorption: everything that enters leaves (R_d = 1), any ior.
        for ior in [1.0, 1.3, 1.5] {
            let p = SssProfile::new(&medium(0.0, 20.0, ior));
            let sum: Vec3 = p.weight.iter().copied().sum();
            assert!(
                (p.total - Vec3::ONE).abs().max_element() < 1e-6,
                "{:?}",
                p.total
            );
            assert!((sum - Vec3::ONE).abs().max_element() < 1e-5);
        }
        let mut last = f32::INFINITY;
        for sa in [0.01, 0.1, 1.0, 10.0, 100.0] {
            let p = SssProfile::new(&medium(sa, 20.0, 1.3));
            assert!(p.total.x < last && p.total.x > 0.0);
            last = p.total.x;
            for g in 0..GAUSSIANS {
                assert!(p.weight[g].min_element() >= 0.0);
                assert!(p.sigma[g].is_finite() && p.sigma[g].min_element() > 0.0);
                assert!(p.inv_two_var()[g].is_finite());
            }
        }
        // No scattering or an empty medium: no SSS, finite widths.
        for m in [medium(1.0, 0.0, 1.3), medium(0.0, 0.0, 1.3)] {
            let p = SssProfile::new(&m);
            assert_eq!(p.total, Vec3::ZERO);
            assert!(p.inv_two_var().iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn gaussian_fit_follows_the_dipole() {
        // The shipped jade (sss.toml, red channel): the fitted sum of
        // Gaussians carries the dipole's energy within 10% in each band.
        let m = Medium {
            sigma_a: Vec3::new(0.8, 0.3, 0.6),
            sigma_s: Vec3::new(25.0, 30.0, 25.0),
            ior: 1.3,
        };
        let p = SssProfile::new(&m);
        eprintln!("sss.toml profile: {p:?}");
        let fdr = fresnel_mean(1.0 / 1.3) as f64;
        for c in 0..3 {
            let d = Dipole::new(m.sigma_a[c] as f64, m.sigma_s[c] as f64, fdr).unwrap();
            let ell = d.diffusion_length();
            // Energy inside radius R of the dipole vs the fit.
            for &radius in &[0.5 * ell, ell, 2.0 * ell] {
                let n = 20_000;
                let (mut e_d, mut e_g) = (0.0, 0.0);
                for i in 0..n {
                    let r = (i as f64 + 0.5) / n as f64 * radius;
                    let dr = radius / n as f64;
                    e_d += 2.0 * PI * r * d.profile(r) * dr;
                    for g in 0..GAUSSIANS {
                        let s = p.sigma[g][c] as f64;
                        e_g += p.weight[g][c] as f64 * r / (s * s)
                            * (-r * r / (2.0 * s * s)).exp()
                            * dr;
                    }
                }
                eprintln!("channel {c}, R {radius:.4}: fit {e_g:.4}, dipole {e_d:.4}");
                assert!(
                    (e_g - e_d).abs() < 0.1 * d.total(),
                    "channel {c}, R {radius}: fit {e_g}, dipole {e_d}"
                );
            }
        }
    }
}
