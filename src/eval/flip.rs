//! LDR-FLIP (Andersson et al. 2020, "FLIP: A Difference Evaluator for
//! Alternating Images", HPG 2020), implemented from the published
//! definition and NVIDIA's reference implementation (BSD-3; the Python
//! `compute_ldrflip`): no FLIP crate is available offline.
//!
//! Inputs are display images with values in [0, 1], read as sRGB-encoded
//! (here: the tone-mapped images of `ToneMap`, i.e. what a viewer of the
//! PNG sees). Per pixel the error is in [0, 1]:
//!
//! * **Colour pipeline.** sRGB -> linear RGB -> XYZ -> YCxCz (D65); each
//!   opponent channel filtered with its contrast sensitivity function
//!   (sums of Gaussians in visual degrees, sampled at `ppd` pixels per
//!   degree, normalised to sum 1, border replicated); back to linear RGB,
//!   clamped to [0, 1]; -> CIELAB -> Hunt-adjusted L*A*B* (A = 0.01 L a,
//!   B = 0.01 L b); HyAB distance |dL| + ||(dA, dB)||, raised to qc = 0.7
//!   and redistributed to [0, 1] with pc = 0.4, pt = 0.95 relative to
//!   cmax = HyAB(green, blue)^qc.
//! * **Feature pipeline.** On the linear luminance Y: edge (first
//!   derivative of Gaussian) and point (second derivative) detectors with
//!   sd = 0.5 * 0.082 * ppd pixels, radius ceil(3 sd), positive weights
//!   normalised to sum 1 and negative ones to -1, in x and y;
//!   dE_f = (max(| |edge_r| - |edge_t| |, | |point_r| - |point_t| |) / sqrt 2)^qf,
//!   qf = 0.5.
//! * **Final.** `FLIP = dE_c^(1 - dE_f)`.
//!
//! All filters are separable and applied as two 1D passes (the same sums
//! as the 2D kernels of the reference).

use super::filter::{separable, Border};
use super::{check_inputs, ImageRgb, Mask};
use anyhow::{ensure, Result};
use std::f64::consts::PI;

/// Pixels per degree of visual angle: a 0.7 m wide 4K monitor seen from
/// 0.7 m, FLIP's default (3840 px * pi / 180 = 67.02 ppd, "67 ppd").
pub const FLIP_DEFAULT_PPD: f64 = 0.7 * 3840.0 / 0.7 * PI / 180.0;

const QC: f64 = 0.7;
const QF: f64 = 0.5;
const PC: f64 = 0.4;
const PT: f64 = 0.95;
/// Peak-to-trough width (2 standard deviations) of the human edge
/// detector, in degrees.
const EDGE_W: f64 = 0.082;

/// Contrast sensitivity functions: (a1, b1, a2, b2) per channel.
const CSF_A: [f64; 4] = [1.0, 0.0047, 0.0, 1e-5];
const CSF_RG: [f64; 4] = [1.0, 0.0053, 0.0, 1e-5];
const CSF_BY: [f64; 4] = [34.1, 0.04, 13.5, 0.025];

const D65: [f64; 3] = [0.950428545, 1.0, 1.088900371];
const INV_D65: [f64; 3] = [1.052156925, 1.0, 0.918357670];

const RGB2XYZ: [[f64; 3]; 3] = [
    [
        10135552.0 / 24577794.0,
        8788810.0 / 24577794.0,
        4435075.0 / 24577794.0,
    ],
    [
        2613072.0 / 12288897.0,
        8788810.0 / 12288897.0,
        887015.0 / 12288897.0,
    ],
    [
        1425312.0 / 73733382.0,
        8788810.0 / 73733382.0,
        70074185.0 / 73733382.0,
    ],
];
const XYZ2RGB: [[f64; 3]; 3] = [
    [3.241003275, -1.537398934, -0.498615861],
    [-0.969224334, 1.875930071, 0.041554224],
    [0.055639423, -0.204011202, 1.057148933],
];

fn mul(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

fn srgb_to_linear(v: f64) -> f64 {
    if v > 0.04045 {
        ((v + 0.055) / 1.055).powf(2.4)
    } else {
        v / 12.92
    }
}

fn xyz_to_ycxcz(c: [f64; 3]) -> [f64; 3] {
    let (x, y, z) = (c[0] * INV_D65[0], c[1] * INV_D65[1], c[2] * INV_D65[2]);
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn ycxcz_to_xyz(c: [f64; 3]) -> [f64; 3] {
    let y = (c[0] + 16.0) / 116.0;
    let x = y + c[1] / 500.0;
    let z = y - c[2] / 200.0;
    [x * D65[0], y * D65[1], z * D65[2]]
}

fn xyz_to_lab(c: [f64; 3]) -> [f64; 3] {
    let delta: f64 = 6.0 / 29.0;
    let f = |t: f64| {
        if t > delta * delta * delta {
            t.cbrt()
        } else {
            t / (3.0 * delta * delta) + 4.0 / 29.0
        }
    };
    let (x, y, z) = (
        f(c[0] * INV_D65[0]),
        f(c[1] * INV_D65[1]),
        f(c[2] * INV_D65[2]),
    );
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

/// Linear RGB -> Hunt-adjusted L*A*B*.
fn hunt_lab(rgb: [f64; 3]) -> [f64; 3] {
    let lab = xyz_to_lab(mul(&RGB2XYZ, rgb));
    [lab[0], 0.01 * lab[0] * lab[1], 0.01 * lab[0] * lab[2]]
}

fn hyab(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).abs() + ((a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The exponentiated maximum HyAB distance (green vs blue).
fn cmax() -> f64 {
    hyab(hunt_lab([0.0, 1.0, 0.0]), hunt_lab([0.0, 0.0, 1.0])).powf(QC)
}

fn redistribute(e: f64, cmax: f64) -> f64 {
    let pccmax = PC * cmax;
    if e < pccmax {
        PT / pccmax * e
    } else {
        PT + (e - pccmax) / (cmax - pccmax) * (1.0 - PT)
    }
}

/// The CSF filter of one channel as weighted separable Gaussian terms:
/// `sum_i weight_i * (k_i (x) k_i)`, together normalised to sum 1 in 2D.
fn csf_terms(ppd: f64, p: [f64; 4]) -> Vec<(f64, Vec<f64>)> {
    let max_b = [CSF_A, CSF_RG, CSF_BY]
        .iter()
        .flat_map(|c| [c[1], c[3]])
        .fold(0.0, f64::max);
    let r = (3.0 * (max_b / (2.0 * PI * PI)).sqrt() * ppd).ceil() as isize;
    let dx = 1.0 / ppd;
    let mut terms = Vec::new();
    let mut total = 0.0;
    for (a, b) in [(p[0], p[1]), (p[2], p[3])] {
        if a == 0.0 {
            continue;
        }
        let k: Vec<f64> = (-r..=r)
            .map(|i| {
                let x = i as f64 * dx;
                (-PI * PI * x * x / b).exp()
            })
            .collect();
        let c = a * (PI / b).sqrt();
        let s: f64 = k.iter().sum();
        total += c * s * s;
        terms.push((c, k));
    }
    terms.into_iter().map(|(c, k)| (c / total, k)).collect()
}

fn csf_filter(plane: &[f64], w: usize, h: usize, ppd: f64, p: [f64; 4]) -> Vec<f64> {
    let mut out = vec![0.0; w * h];
    for (c, k) in csf_terms(ppd, p) {
        let f = separable(plane, w, h, &k, &k, Border::Clamp);
        for (o, v) in out.iter_mut().zip(f) {
            *o += c * v;
        }
    }
    out
}

/// The 1D kernels of the edge or point detector: (derivative part along
/// the detection axis, Gaussian part across it).
fn feature_kernels(ppd: f64, point: bool) -> (Vec<f64>, Vec<f64>) {
    let sd = 0.5 * EDGE_W * ppd;
    let r = (3.0 * sd).ceil() as isize;
    let g: Vec<f64> = (-r..=r)
        .map(|i| (-((i * i) as f64) / (2.0 * sd * sd)).exp())
        .collect();
    let f: Vec<f64> = (-r..=r)
        .zip(&g)
        .map(|(i, g)| {
            let x = i as f64;
            if point {
                (x * x / (sd * sd) - 1.0) * g
            } else {
                -x * g
            }
        })
        .collect();
    let pos: f64 = f.iter().filter(|v| **v > 0.0).sum();
    let neg: f64 = -f.iter().filter(|v| **v < 0.0).sum::<f64>();
    let f = f
        .into_iter()
        .map(|v| if v < 0.0 { v / neg } else { v / pos })
        .collect();
    let gs: f64 = g.iter().sum();
    (f, g.into_iter().map(|v| v / gs).collect())
}

/// |(feature_x, feature_y)| per pixel.
fn feature_magnitude(y: &[f64], w: usize, h: usize, k: &(Vec<f64>, Vec<f64>)) -> Vec<f64> {
    let fx = separable(y, w, h, &k.0, &k.1, Border::Clamp);
    let fy = separable(y, w, h, &k.1, &k.0, Border::Clamp);
    fx.iter().zip(&fy).map(|(a, b)| a.hypot(*b)).collect()
}

fn check_ppd(ppd: f64) -> Result<()> {
    ensure!(
        ppd.is_finite() && ppd > 0.0 && ppd <= 1000.0,
        "FLIP: pixels per degree must be in (0, 1000], got {ppd}"
    );
    Ok(())
}

/// Per-pixel LDR-FLIP error (row-major, values in [0, 1]) between two
/// display images of the same size, over the whole image. Values are
/// clamped to [0, 1] first.
pub fn flip_map(reference: &ImageRgb, test: &ImageRgb, ppd: f64) -> Result<Vec<f64>> {
    check_ppd(ppd)?;
    let full = Mask::full(reference.width, reference.height)?;
    check_inputs(reference, test, &full)?;
    Ok(flip_map_unchecked(reference, test, ppd))
}

fn flip_map_unchecked(reference: &ImageRgb, test: &ImageRgb, ppd: f64) -> Vec<f64> {
    let (w, h) = (reference.width as usize, reference.height as usize);
    // Opponent planes (YCxCz) and linear luminance of both images.
    let opponent = |img: &ImageRgb| -> ([Vec<f64>; 3], Vec<f64>) {
        let mut planes = [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h]];
        let mut lum = vec![0.0; w * h];
        for (i, p) in img.data.chunks_exact(3).enumerate() {
            let lin = [0, 1, 2].map(|c| srgb_to_linear((p[c] as f64).clamp(0.0, 1.0)));
            let xyz = mul(&RGB2XYZ, lin);
            let o = xyz_to_ycxcz(xyz);
            for (plane, v) in planes.iter_mut().zip(o) {
                plane[i] = v;
            }
            // (Y + 16) / 116 of YCxCz: the normalised luminance.
            lum[i] = (o[0] + 16.0) / 116.0;
        }
        (planes, lum)
    };
    let (ref_o, ref_y) = opponent(reference);
    let (test_o, test_y) = opponent(test);

    // Colour pipeline.
    let filtered = |o: &[Vec<f64>; 3]| -> Vec<[f64; 3]> {
        let a = csf_filter(&o[0], w, h, ppd, CSF_A);
        let rg = csf_filter(&o[1], w, h, ppd, CSF_RG);
        let by = csf_filter(&o[2], w, h, ppd, CSF_BY);
        (0..w * h)
            .map(|i| {
                let rgb = mul(&XYZ2RGB, ycxcz_to_xyz([a[i], rg[i], by[i]]));
                hunt_lab(rgb.map(|v| v.clamp(0.0, 1.0)))
            })
            .collect()
    };
    let ref_lab = filtered(&ref_o);
    let test_lab = filtered(&test_o);
    let cmax = cmax();

    // Feature pipeline.
    let edge = feature_kernels(ppd, false);
    let point = feature_kernels(ppd, true);
    let (er, et) = (
        feature_magnitude(&ref_y, w, h, &edge),
        feature_magnitude(&test_y, w, h, &edge),
    );
    let (pr, pt) = (
        feature_magnitude(&ref_y, w, h, &point),
        feature_magnitude(&test_y, w, h, &point),
    );

    (0..w * h)
        .map(|i| {
            let de_c = redistribute(hyab(ref_lab[i], test_lab[i]).powf(QC), cmax);
            let de_f = (er[i] - et[i]).abs().max((pr[i] - pt[i]).abs());
            let de_f = (de_f / 2f64.sqrt()).powf(QF);
            de_c.powf(1.0 - de_f)
        })
        .collect()
}

/// Mean LDR-FLIP over the masked pixels. Outside the mask the test image
/// is replaced by the reference first, so unmasked pixels add no error and
/// the filters see the same background in both images; the error map is
/// then computed over the whole image (border replicated) and averaged over
/// the mask. `ppd`: pixels per degree, usually [`FLIP_DEFAULT_PPD`].
pub fn flip(reference: &ImageRgb, test: &ImageRgb, mask: &Mask, ppd: f64) -> Result<f64> {
    Ok(flip_masked(reference, test, mask, ppd)?.1)
}

/// [`flip`]'s per-pixel map (row-major, masked as described there) and its
/// mean over the mask.
pub fn flip_masked(
    reference: &ImageRgb,
    test: &ImageRgb,
    mask: &Mask,
    ppd: f64,
) -> Result<(Vec<f64>, f64)> {
    check_ppd(ppd)?;
    check_inputs(reference, test, mask)?;
    let map = flip_map_unchecked(reference, &masked_test(reference, test, mask), ppd);
    let (sum, n) = map
        .iter()
        .zip(&mask.bits)
        .filter(|(_, &m)| m)
        .fold((0.0, 0usize), |(s, n), (v, _)| (s + v, n + 1));
    Ok((map, sum / n as f64))
}

/// `test` where the mask is set, `reference` elsewhere.
pub(crate) fn masked_test(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> ImageRgb {
    let mut out = test.clone();
    for (i, &m) in mask.bits.iter().enumerate() {
        if !m {
            out.data[i * 3..i * 3 + 3].copy_from_slice(&reference.data[i * 3..i * 3 + 3]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::test_util::{noise_sweep, textured, textured_full};

    #[test]
    fn identical_images_have_zero_error() {
        let (a, mask) = textured_full(40, 30);
        assert_eq!(flip(&a, &a, &mask, FLIP_DEFAULT_PPD).unwrap(), 0.0);
        assert!(flip_map(&a, &a, FLIP_DEFAULT_PPD)
            .unwrap()
            .iter()
            .all(|v| *v == 0.0));
    }

    #[test]
    fn black_vs_white_is_close_to_one() {
        let black = ImageRgb::filled(32, 32, [0.0; 3]).unwrap();
        let white = ImageRgb::filled(32, 32, [1.0; 3]).unwrap();
        let mask = Mask::full(32, 32).unwrap();
        let e = flip(&white, &black, &mask, FLIP_DEFAULT_PPD).unwrap();
        // Uniform images: no features, so FLIP is the redistributed colour
        // error of HyAB(L 100 vs L 0) = 100; cmax = HyAB(green, blue)^0.7.
        let expect = redistribute(100f64.powf(QC), cmax());
        assert!((e - expect).abs() < 1e-7, "{e} vs {expect}");
        assert!((e - 0.967380).abs() < 1e-5, "{e}");
        // Symmetric.
        let e2 = flip(&black, &white, &mask, FLIP_DEFAULT_PPD).unwrap();
        assert!((e - e2).abs() < 1e-12);
    }

    #[test]
    fn cmax_matches_the_reference_constant() {
        // HyAB between Hunt-adjusted green and blue, before the exponent:
        // L 87.74 vs 32.30, A/B = a/b scaled by 0.01 L.
        let g = hunt_lab([0.0, 1.0, 0.0]);
        let b = hunt_lab([0.0, 0.0, 1.0]);
        assert!((g[0] - 87.7362).abs() < 1e-3, "{g:?}");
        assert!((b[0] - 32.2982).abs() < 1e-3, "{b:?}");
        let d = hyab(g, b);
        // 203.3017 from the independent Python port.
        assert!((d - 203.3017).abs() < 1e-3, "{d}");
    }

    #[test]
    fn error_grows_with_noise() {
        let amps = [0.01, 0.03, 0.08, 0.15, 0.3];
        let e = noise_sweep(48, 40, 3, &amps, |a, b, m| {
            flip(a, b, m, FLIP_DEFAULT_PPD).unwrap()
        });
        // Up from 0 at every amplitude, and below 1.
        assert!(
            e[0] > 0.0 && e.windows(2).all(|w| w[0] < w[1]),
            "{amps:?}: {e:?}"
        );
        assert!(e.iter().all(|&v| v < 1.0), "{e:?}");
    }

    #[test]
    fn unmasked_pixels_do_not_count() {
        let a = textured(32, 32);
        let mut b = a.clone();
        let mut bits = vec![true; 32 * 32];
        for y in 0..32 {
            for x in 20..32 {
                b.set_pixel(x, y, [1.0, 0.0, 1.0]);
                bits[y as usize * 32 + x as usize] = false;
            }
        }
        let mask = Mask::new(32, 32, bits).unwrap();
        assert_eq!(flip(&a, &b, &mask, FLIP_DEFAULT_PPD).unwrap(), 0.0);
        assert!(flip(&a, &b, &Mask::full(32, 32).unwrap(), FLIP_DEFAULT_PPD).unwrap() > 0.1);
    }

    #[test]
    fn feature_kernels_are_normalised() {
        for point in [false, true] {
            let (f, g) = feature_kernels(FLIP_DEFAULT_PPD, point);
            let pos: f64 = f.iter().filter(|v| **v > 0.0).sum();
            let neg: f64 = f.iter().filter(|v| **v < 0.0).sum();
            assert!((pos - 1.0).abs() < 1e-12 && (neg + 1.0).abs() < 1e-12);
            assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert_eq!(f.len(), 2 * 9 + 1); // sd = 2.75 px at 67 ppd -> radius 9
        }
        let total: f64 = csf_terms(FLIP_DEFAULT_PPD, CSF_BY)
            .iter()
            .map(|(c, k)| c * k.iter().sum::<f64>().powi(2))
            .sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert_eq!(csf_terms(FLIP_DEFAULT_PPD, CSF_A)[0].1.len(), 2 * 10 + 1);
    }

    /// Against an independent, direct (non-separable, 2D-kernel) pure-Python
    /// port of the reference `compute_ldrflip`, run once on these images.
    #[test]
    fn matches_an_independent_2d_implementation() {
        let (w, h) = (24u32, 20u32);
        let make = |test: bool| {
            let mut data = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    let (fx, fy) = (x as f64, y as f64);
                    let checker = (x / 4 + y / 4) % 2 == 1;
                    let rgb = if test {
                        [
                            0.5 + 0.4 * (fx * 0.7 + 0.3).sin() * (fy * 0.5).cos(),
                            (fx + fy) / (w + h) as f64 * 0.9 + 0.05,
                            if checker { 0.35 } else { 0.7 },
                        ]
                    } else {
                        [
                            0.5 + 0.4 * (fx * 0.7).sin() * (fy * 0.5).cos(),
                            (fx + fy) / (w + h) as f64,
                            if checker { 0.3 } else { 0.8 },
                        ]
                    };
                    data.extend(rgb.map(|v| v.clamp(0.0, 1.0) as f32));
                }
            }
            ImageRgb::new(w, h, data).unwrap()
        };
        let (r, t) = (make(false), make(true));
        let map = flip_map(&r, &t, FLIP_DEFAULT_PPD).unwrap();
        let mean = flip(&r, &t, &Mask::full(w, h).unwrap(), FLIP_DEFAULT_PPD).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() < 2e-5;
        assert!(close(mean, 0.2348413818062381), "{mean}");
        assert!(close(map[0], 0.2593559870432115), "{}", map[0]);
        assert!(
            close(map[5 * 24 + 7], 0.22193015109503691),
            "{}",
            map[5 * 24 + 7]
        );
        assert!(
            close(map[24 * 20 - 1], 0.42018237734439434),
            "{}",
            map[24 * 20 - 1]
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (a, mask) = textured_full(8, 8);
        assert!(flip(&a, &a, &mask, 0.0).is_err());
        assert!(flip(&a, &a, &mask, f64::NAN).is_err());
        assert!(flip(&a, &textured(8, 7), &mask, 67.0).is_err());
        let mut n = a.clone();
        n.set_pixel(1, 1, [f32::INFINITY; 3]);
        assert!(flip(&a, &n, &mask, 67.0).is_err());
    }
}
