//! Masked image metrics: MSE (linear and tone-mapped), SSIM/DSSIM, and the
//! temporal error and flicker of image sequences. FLIP is in `flip.rs`.
//! Definitions: docs/evaluation.md.

use super::filter::{gaussian, separable, Border};
use super::{check_inputs, ImageRgb, Mask, ToneMap};
use anyhow::{bail, ensure, Result};

/// SSIM window: `SSIM_WINDOW x SSIM_WINDOW` Gaussian taps, sigma
/// `SSIM_SIGMA` pixels (Wang et al. 2004).
pub const SSIM_WINDOW: usize = 11;
pub const SSIM_SIGMA: f64 = 1.5;
pub const SSIM_K1: f64 = 0.01;
pub const SSIM_K2: f64 = 0.03;
/// Dynamic range of the (tone-mapped) values.
pub const SSIM_L: f64 = 1.0;

/// Mean squared error over the masked pixels and the three channels:
/// `sum_{p in mask, c} (test - reference)^2 / (3 |mask|)`, on the values
/// as given. On linear radiance this is the paper's 2D MSE.
pub fn mse(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<f64> {
    check_inputs(reference, test, mask)?;
    let mut sum = 0.0;
    for (i, _) in mask.bits.iter().enumerate().filter(|(_, m)| **m) {
        for c in 0..3 {
            let d = test.data[i * 3 + c] as f64 - reference.data[i * 3 + c] as f64;
            sum += d * d;
        }
    }
    Ok(sum / (3 * mask.count()) as f64)
}

/// Relative bias of `test`'s mean luminance over the mask against the
/// reference's: `mean(test) / mean(reference) - 1` (0.05 = 5% too bright).
/// `None` where the reference is black over the mask (no scale to compare).
pub fn relative_bias(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<Option<f64>> {
    check_inputs(reference, test, mask)?;
    let mean = |img: &ImageRgb| -> f64 {
        let sum: f64 = mask
            .bits
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| {
                (0..3)
                    .map(|c| super::REC709[c] * img.data[i * 3 + c] as f64)
                    .sum::<f64>()
            })
            .sum();
        sum / mask.count() as f64
    };
    let r = mean(reference);
    Ok((r > 1e-12).then(|| mean(test) / r - 1.0))
}

/// [`relative_bias`] over each part of the image (`[object, ground]` as
/// `Mask::parts_from_position_id` gives them); a part with no pixel in
/// view has none.
pub fn part_bias(
    reference: &ImageRgb,
    test: &ImageRgb,
    parts: &[Mask; 2],
) -> Result<[Option<f64>; 2]> {
    let one = |m: &Mask| -> Result<Option<f64>> {
        if m.count() == 0 {
            Ok(None)
        } else {
            relative_bias(reference, test, m)
        }
    };
    Ok([one(&parts[0])?, one(&parts[1])?])
}

/// MSE after the paper's tone mapping (fixed by `reference`, see
/// [`ToneMap::from_reference`]) of both linear images.
pub fn mse_tonemapped(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<f64> {
    check_inputs(reference, test, mask)?;
    let tm = ToneMap::from_reference(reference, mask)?;
    mse(&tm.apply(reference), &tm.apply(test), mask)
}

/// MSE of per-point values (e.g. the paper's 3D MSE: network output vs
/// reference at the points, flattened): `sum (test - reference)^2 / n`.
pub fn mse_points(reference: &[f32], test: &[f32]) -> Result<f64> {
    ensure!(
        reference.len() == test.len(),
        "point values differ in count: reference {}, test {}",
        reference.len(),
        test.len()
    );
    ensure!(!reference.is_empty(), "no point values to compare");
    let mut sum = 0.0;
    for (i, (r, t)) in reference.iter().zip(test).enumerate() {
        if !r.is_finite() || !t.is_finite() {
            bail!("point value {i} is not finite (reference {r}, test {t})");
        }
        let d = *t as f64 - *r as f64;
        sum += d * d;
    }
    Ok(sum / reference.len() as f64)
}

/// Per-pixel SSIM (row-major; `None` outside the mask) of the luma of two
/// tone-mapped images. Local statistics use the 11x11 Gaussian window
/// (sigma 1.5) restricted to pixels that are inside the image *and* the
/// mask, with the weights renormalised to sum 1 over those pixels:
///
/// ```text
/// W      = sum_q w(q - p) m(q)
/// mu_x   = sum_q w m x / W,   sigma_x^2 = sum_q w m x^2 / W - mu_x^2
/// sigma_xy = sum_q w m x y / W - mu_x mu_y
/// SSIM_p = (2 mu_x mu_y + C1)(2 sigma_xy + C2)
///        / ((mu_x^2 + mu_y^2 + C1)(sigma_x^2 + sigma_y^2 + C2))
/// C1 = (K1 L)^2, C2 = (K2 L)^2
/// ```
///
/// Luma: `0.2126 R + 0.7152 G + 0.0722 B` of the tone-mapped values.
pub fn ssim_map(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<Vec<Option<f64>>> {
    check_inputs(reference, test, mask)?;
    let (w, h) = (reference.width as usize, reference.height as usize);
    let x = reference.luminance();
    let y = test.luminance();
    let m: Vec<f64> = mask
        .bits
        .iter()
        .map(|&b| if b { 1.0 } else { 0.0 })
        .collect();
    let k = gaussian(SSIM_SIGMA, SSIM_WINDOW / 2);
    let blur = |f: &dyn Fn(usize) -> f64| {
        let plane: Vec<f64> = (0..w * h).map(|i| m[i] * f(i)).collect();
        separable(&plane, w, h, &k, &k, Border::Zero)
    };
    let sw = blur(&|_| 1.0);
    let sx = blur(&|i| x[i]);
    let sy = blur(&|i| y[i]);
    let sxx = blur(&|i| x[i] * x[i]);
    let syy = blur(&|i| y[i] * y[i]);
    let sxy = blur(&|i| x[i] * y[i]);
    let c1 = (SSIM_K1 * SSIM_L).powi(2);
    let c2 = (SSIM_K2 * SSIM_L).powi(2);
    Ok((0..w * h)
        .map(|i| {
            if !mask.bits[i] {
                return None;
            }
            let wsum = sw[i];
            let (mx, my) = (sx[i] / wsum, sy[i] / wsum);
            let vx = sxx[i] / wsum - mx * mx;
            let vy = syy[i] / wsum - my * my;
            let cxy = sxy[i] / wsum - mx * my;
            let num = (2.0 * mx * my + c1) * (2.0 * cxy + c2);
            let den = (mx * mx + my * my + c1) * (vx + vy + c2);
            Some(num / den)
        })
        .collect())
}

/// Mean SSIM over the masked pixels ([`ssim_map`]); inputs are tone-mapped
/// images (display values, nominally in [0, 1]).
pub fn ssim(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<f64> {
    let map = ssim_map(reference, test, mask)?;
    let (sum, n) = map
        .iter()
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    Ok(sum / n as f64)
}

/// Structural dissimilarity `(1 - SSIM) / 2`.
pub fn dssim(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<f64> {
    Ok((1.0 - ssim(reference, test, mask)?) / 2.0)
}

/// Temporal metrics of a sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporalMetrics {
    /// Mean `|(I_t - I_{t-1}) - (R_t - R_{t-1})|`.
    pub temporal_error: f64,
    /// Mean `|I_t - I_{t-1}|` of the method.
    pub flicker: f64,
    /// Mean `|R_t - R_{t-1}|` of the reference (the flicker the method
    /// should have).
    pub reference_flicker: f64,
    /// Pixel-channel samples averaged (over all t >= 1).
    pub samples: usize,
}

/// Frame-to-frame metrics of `method` (I_t) against `reference` (R_t),
/// t = 0..n-1, n >= 2. `masks`: one per frame, or one for all frames; a
/// pixel counts for the step t-1 -> t when it is masked in both frames.
/// Every mean pools all steps, masked pixels and the three channels:
///
/// ```text
/// temporal error = sum_{t>=1} sum_{p in M_t and M_{t-1}} sum_c
///                    |(I_t - I_{t-1}) - (R_t - R_{t-1})|  /  (3 sum_t |M_t and M_{t-1}|)
/// flicker        = same with |I_t - I_{t-1}|
/// ```
///
/// Values as given (the evaluation passes linear images).
pub fn temporal_metrics(
    method: &[ImageRgb],
    reference: &[ImageRgb],
    masks: &[Mask],
) -> Result<TemporalMetrics> {
    ensure!(
        method.len() == reference.len(),
        "sequences differ in length: method {} frames, reference {}",
        method.len(),
        reference.len()
    );
    ensure!(
        method.len() >= 2,
        "temporal metrics need at least 2 frames, got {}",
        method.len()
    );
    ensure!(
        masks.len() == 1 || masks.len() == method.len(),
        "give one mask for all frames or one per frame ({} frames, {} masks)",
        method.len(),
        masks.len()
    );
    let mask_at = |t: usize| &masks[if masks.len() == 1 { 0 } else { t }];
    for t in 0..method.len() {
        // Sizes, finiteness; the mask may be empty in a single frame.
        let m = mask_at(t);
        let full = Mask::full(m.width.max(1), m.height.max(1))?;
        let check = if m.count() > 0 { m } else { &full };
        check_inputs(&reference[t], &method[t], check)
            .map_err(|e| anyhow::anyhow!("frame {t}: {e}"))?;
        ensure!(
            reference[t].width == reference[0].width && reference[t].height == reference[0].height,
            "frame {t} is {}x{} but frame 0 is {}x{}",
            reference[t].width,
            reference[t].height,
            reference[0].width,
            reference[0].height
        );
    }
    let (mut err, mut fl, mut rfl, mut n) = (0.0, 0.0, 0.0, 0usize);
    for t in 1..method.len() {
        let (m0, m1) = (mask_at(t - 1), mask_at(t));
        let (i0, i1, r0, r1) = (&method[t - 1], &method[t], &reference[t - 1], &reference[t]);
        for p in 0..m1.bits.len() {
            if !(m0.bits[p] && m1.bits[p]) {
                continue;
            }
            for c in 0..3 {
                let k = p * 3 + c;
                let di = i1.data[k] as f64 - i0.data[k] as f64;
                let dr = r1.data[k] as f64 - r0.data[k] as f64;
                err += (di - dr).abs();
                fl += di.abs();
                rfl += dr.abs();
                n += 1;
            }
        }
    }
    ensure!(
        n > 0,
        "temporal metrics: no pixel is masked in two consecutive frames"
    );
    Ok(TemporalMetrics {
        temporal_error: err / n as f64,
        flicker: fl / n as f64,
        reference_flicker: rfl / n as f64,
        samples: n,
    })
}

/// [`TemporalMetrics::temporal_error`] of [`temporal_metrics`].
pub fn temporal_error(method: &[ImageRgb], reference: &[ImageRgb], masks: &[Mask]) -> Result<f64> {
    Ok(temporal_metrics(method, reference, masks)?.temporal_error)
}

/// Mean `|I_t - I_{t-1}|` of one sequence (same pooling and masks as
/// [`temporal_metrics`]).
pub fn flicker(frames: &[ImageRgb], masks: &[Mask]) -> Result<f64> {
    Ok(temporal_metrics(frames, frames, masks)?.flicker)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::test_util::{add_noise, noise, noise_sweep, textured, textured_full};

    #[test]
    fn part_bias_measures_each_part_alone() {
        // Left half object, right half ground; the test image is 20% dark
        // on the object and 20% bright on the ground: the whole image's
        // mean hides both.
        let (w, h) = (8u32, 4u32);
        let position_id: Vec<f32> = (0..w * h)
            .flat_map(|i| {
                let id = if i % w < w / 2 { 1.0 } else { 2.0 };
                [0.0, 0.0, 0.0, id]
            })
            .collect();
        let parts = Mask::parts_from_position_id(w, h, &position_id).unwrap();
        assert_eq!((parts[0].count(), parts[1].count()), (16, 16));
        let reference = ImageRgb::filled(w, h, [0.5; 3]).unwrap();
        let mut test = reference.clone();
        for (i, v) in test.data.iter_mut().enumerate() {
            *v *= if (i / 3) as u32 % w < w / 2 { 0.8 } else { 1.2 };
        }
        let [object, ground] = part_bias(&reference, &test, &parts).unwrap();
        assert!((object.unwrap() + 0.2).abs() < 1e-6, "{object:?}");
        assert!((ground.unwrap() - 0.2).abs() < 1e-6, "{ground:?}");
        let whole = Mask::from_position_id(w, h, &position_id).unwrap();
        assert!(
            relative_bias(&reference, &test, &whole)
                .unwrap()
                .unwrap()
                .abs()
                < 1e-6
        );
        // No ground in view: no ground bias, and no error.
        let object_only: Vec<f32> = (0..w * h).flat_map(|_| [0.0, 0.0, 0.0, 1.0]).collect();
        let parts = Mask::parts_from_position_id(w, h, &object_only).unwrap();
        let [object, ground] = part_bias(&reference, &test, &parts).unwrap();
        assert!(object.is_some());
        assert_eq!(ground, None);
    }

    #[test]
    fn relative_bias_is_the_ratio_of_mean_luminances() {
        let (a, mask) = textured_full(32, 24);
        let brighter = ImageRgb {
            data: a.data.iter().map(|v| v * 1.1).collect(),
            ..a.clone()
        };
        let b = relative_bias(&a, &brighter, &mask).unwrap().unwrap();
        assert!((b - 0.1).abs() < 1e-6, "{b}");
        assert!(relative_bias(&a, &a, &mask).unwrap().unwrap().abs() < 1e-12);
        // Zero-mean noise moves the mean little; a black reference has no scale.
        let n = noise(32, 24, 5);
        let noisy = add_noise(&a, &n, 0.01);
        assert!(relative_bias(&a, &noisy, &mask).unwrap().unwrap().abs() < 0.02);
        let black = ImageRgb::filled(32, 24, [0.0; 3]).unwrap();
        assert_eq!(relative_bias(&black, &a, &mask).unwrap(), None);
    }

    fn offset(img: &ImageRgb, c: f32) -> ImageRgb {
        ImageRgb {
            data: img.data.iter().map(|v| v + c).collect(),
            ..img.clone()
        }
    }

    #[test]
    fn mse_ignores_unmasked_pixels() {
        let a = ImageRgb::filled(4, 2, [0.5; 3]).unwrap();
        let mut b = a.clone();
        b.set_pixel(0, 0, [100.0; 3]); // unmasked: ignored
        b.set_pixel(3, 1, [0.5, 0.5, 1.5]); // masked: one channel off by 1
        let mut bits = vec![true; 8];
        bits[0] = false;
        let mask = Mask::new(4, 2, bits).unwrap();
        let e = mse(&a, &b, &mask).unwrap();
        assert!((e - 1.0 / 21.0).abs() < 1e-12, "{e}");
        assert!(mse(&a, &b, &Mask::full(4, 2).unwrap()).unwrap() > 1000.0);
        assert_eq!(mse(&a, &a, &mask).unwrap(), 0.0);
    }

    #[test]
    fn mse_tonemapped_uses_the_reference_scale() {
        // Reference grey 0.5 everywhere: P90 = 0.5, scale 2 -> tone-mapped 1.
        // Test 0.25 -> 0.5^(1/1.6).
        let r = ImageRgb::filled(3, 3, [0.5; 3]).unwrap();
        let t = ImageRgb::filled(3, 3, [0.25; 3]).unwrap();
        let m = Mask::full(3, 3).unwrap();
        let d = 1.0 - 0.5f64.powf(1.0 / 1.6);
        let e = mse_tonemapped(&r, &t, &m).unwrap();
        assert!((e - d * d).abs() < 1e-6, "{e} vs {}", d * d);
    }

    #[test]
    fn mse_points_checks_inputs() {
        assert_eq!(mse_points(&[1.0, 2.0], &[1.0, 4.0]).unwrap(), 2.0);
        assert!(mse_points(&[1.0], &[1.0, 2.0]).is_err());
        assert!(mse_points(&[], &[]).is_err());
        assert!(mse_points(&[f32::NAN], &[1.0]).is_err());
    }

    #[test]
    fn ssim_of_an_image_with_itself_is_one() {
        let a = textured(37, 23);
        let mut bits = vec![true; 37 * 23];
        for (i, b) in bits.iter_mut().enumerate() {
            *b = i % 5 != 0;
        }
        for mask in [
            Mask::full(37, 23).unwrap(),
            Mask::new(37, 23, bits).unwrap(),
        ] {
            assert_eq!(ssim(&a, &a, &mask).unwrap(), 1.0);
            assert_eq!(dssim(&a, &a, &mask).unwrap(), 0.0);
        }
    }

    #[test]
    fn ssim_decreases_with_noise() {
        let amps = [0.005, 0.02, 0.05, 0.1, 0.2];
        let s = noise_sweep(48, 40, 11, &amps, |a, b, m| {
            let s = ssim(a, b, m).unwrap();
            let d = dssim(a, b, m).unwrap();
            assert!((d - (1.0 - s) / 2.0).abs() < 1e-15);
            s
        });
        // Down from 1 at every amplitude, and well above 0.
        assert!(
            s[0] < 1.0 && s.windows(2).all(|w| w[1] < w[0]),
            "{amps:?}: {s:?}"
        );
        let last = s[s.len() - 1];
        assert!(last > 0.0 && last < 0.9, "{last}");
    }

    #[test]
    fn ssim_of_constant_images_is_the_luminance_term() {
        // No variance: SSIM = (2 a b + C1) / (a^2 + b^2 + C1) at every pixel.
        let (a, b) = (0.6f64, 0.3f64);
        let x = ImageRgb::filled(20, 15, [a as f32; 3]).unwrap();
        let y = ImageRgb::filled(20, 15, [b as f32; 3]).unwrap();
        let mut bits = vec![false; 300];
        bits[..150].iter_mut().for_each(|v| *v = true);
        let mask = Mask::new(20, 15, bits).unwrap();
        let c1 = 0.01f64 * 0.01;
        let expect = (2.0 * a * b + c1) / (a * a + b * b + c1);
        let got = ssim(&x, &y, &mask).unwrap();
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
        // Luma weighting: only green differs by d -> luma differs by 0.7152 d.
        let g = ImageRgb::filled(20, 15, [a as f32, (a - 0.2) as f32, a as f32]).unwrap();
        let lb = a - 0.7152 * 0.2;
        let expect = (2.0 * a * lb + c1) / (a * a + lb * lb + c1);
        let got = ssim(&x, &g, &mask).unwrap();
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
    }

    #[test]
    fn ssim_structure_term_matches_a_hand_computed_window() {
        // A 1x2 image, both pixels masked, window weights w0 (centre) and
        // w1 (neighbour) -> at each pixel the weights are (w0, w1)/(w0 + w1).
        let x = ImageRgb::new(2, 1, vec![0.2, 0.2, 0.2, 0.8, 0.8, 0.8]).unwrap();
        let y = ImageRgb::new(2, 1, vec![0.8, 0.8, 0.8, 0.2, 0.2, 0.2]).unwrap();
        let mask = Mask::full(2, 1).unwrap();
        let g = gaussian(1.5, 5);
        let (w0, w1) = (g[5] * g[5], g[6] * g[5]);
        let (p, q) = (w0 / (w0 + w1), w1 / (w0 + w1));
        let (c1, c2) = (1e-4, 9e-4);
        let lum = |v: f64| v * (0.2126 + 0.7152 + 0.0722);
        let (lo, hi) = (lum(0.2f32 as f64), lum(0.8f32 as f64));
        // Pixel 0: x = (lo, hi) weights (p, q); y = (hi, lo).
        let mx = p * lo + q * hi;
        let my = p * hi + q * lo;
        let vx = p * lo * lo + q * hi * hi - mx * mx;
        let vy = p * hi * hi + q * lo * lo - my * my;
        let cxy = p * lo * hi + q * hi * lo - mx * my;
        let s0 =
            (2.0 * mx * my + c1) * (2.0 * cxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2));
        let map = ssim_map(&x, &y, &mask).unwrap();
        assert!((map[0].unwrap() - s0).abs() < 1e-9, "{:?} vs {s0}", map[0]);
        // By symmetry pixel 1 has the same value.
        assert!((map[1].unwrap() - s0).abs() < 1e-9);
        assert!(
            s0 < 0.0,
            "anti-correlated structure gives negative SSIM: {s0}"
        );
    }

    #[test]
    fn ssim_ignores_unmasked_pixels() {
        let a = textured(30, 30);
        let mut b = a.clone();
        let mut bits = vec![true; 900];
        for y in 0..30u32 {
            for x in 15..30u32 {
                b.set_pixel(x, y, [0.0, 1.0, 0.0]);
                bits[(y * 30 + x) as usize] = false;
            }
        }
        let mask = Mask::new(30, 30, bits).unwrap();
        assert_eq!(ssim(&a, &b, &mask).unwrap(), 1.0);
        assert!(ssim(&a, &b, &Mask::full(30, 30).unwrap()).unwrap() < 0.9);
    }

    #[test]
    fn temporal_error_ignores_static_offsets_but_not_changing_ones() {
        let (w, h) = (12, 9);
        let base = textured(w, h);
        let n = noise(w, h, 5);
        let reference: Vec<ImageRgb> = (0..5)
            .map(|t| add_noise(&base, &n, 0.02 * t as f32))
            .collect();
        let mask = [Mask::full(w, h).unwrap()];
        // Method = reference + a constant offset (the same in every frame):
        // frame differences are identical -> 0.
        let method: Vec<ImageRgb> = reference.iter().map(|r| offset(r, 0.3)).collect();
        let e = temporal_error(&method, &reference, &mask).unwrap();
        assert!(e < 1e-6, "{e}");
        // A static per-pixel bias also cancels.
        let bias = noise(w, h, 99);
        let method: Vec<ImageRgb> = reference.iter().map(|r| add_noise(r, &bias, 0.0)).collect();
        assert_eq!(temporal_error(&method, &reference, &mask).unwrap(), 0.0);
        let biased: Vec<ImageRgb> = reference
            .iter()
            .map(|r| ImageRgb {
                data: r.data.iter().zip(&bias).map(|(v, b)| v + 0.1 * b).collect(),
                ..r.clone()
            })
            .collect();
        assert!(temporal_error(&biased, &reference, &mask).unwrap() < 1e-6);
        // An offset that changes per frame, c_t, does not cancel:
        // error = mean_t |c_t - c_{t-1}|.
        let c = [0.0f32, 0.1, -0.1, 0.3, 0.3];
        let method: Vec<ImageRgb> = reference.iter().zip(c).map(|(r, c)| offset(r, c)).collect();
        let expect = (0.1 + 0.2 + 0.4 + 0.0) / 4.0;
        let e = temporal_error(&method, &reference, &mask).unwrap();
        assert!((e - expect).abs() < 1e-6, "{e} vs {expect}");
    }

    #[test]
    fn flicker_of_a_constant_sequence_is_zero() {
        let a = textured(10, 10);
        let frames = vec![a.clone(), a.clone(), a.clone()];
        let mask = [Mask::full(10, 10).unwrap()];
        assert_eq!(flicker(&frames, &mask).unwrap(), 0.0);
        // Alternating +-0.1 flickers by 0.2 per step.
        let frames = vec![a.clone(), offset(&a, 0.2), a.clone()];
        assert!((flicker(&frames, &mask).unwrap() - 0.2).abs() < 1e-6);
        let tm = temporal_metrics(&frames, &[a.clone(), a.clone(), a.clone()], &mask).unwrap();
        assert!((tm.temporal_error - 0.2).abs() < 1e-6);
        assert_eq!(tm.reference_flicker, 0.0);
        assert_eq!(tm.samples, 2 * 100 * 3);
    }

    #[test]
    fn temporal_masks_must_overlap_between_frames() {
        let a = textured(4, 1);
        let b = offset(&a, 1.0);
        let m0 = Mask::new(4, 1, vec![true, true, false, false]).unwrap();
        let m1 = Mask::new(4, 1, vec![false, true, true, false]).unwrap();
        // Only pixel 1 is in both masks.
        let tm = temporal_metrics(
            &[a.clone(), b.clone()],
            &[a.clone(), a.clone()],
            &[m0.clone(), m1],
        )
        .unwrap();
        assert_eq!(tm.samples, 3);
        assert!((tm.temporal_error - 1.0).abs() < 1e-6);
        let m2 = Mask::new(4, 1, vec![false, false, true, true]).unwrap();
        let e = temporal_metrics(&[a.clone(), b.clone()], &[a.clone(), a.clone()], &[m0, m2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("no pixel is masked"), "{e}");
    }

    #[test]
    fn temporal_inputs_are_validated() {
        let a = textured(4, 4);
        let m = [Mask::full(4, 4).unwrap()];
        let one = std::slice::from_ref(&a);
        assert!(temporal_metrics(one, one, &m).is_err());
        assert!(temporal_metrics(&[a.clone(), a.clone()], one, &m).is_err());
        let small = textured(4, 3);
        assert!(temporal_metrics(&[a.clone(), small.clone()], &[a.clone(), small], &m).is_err());
        let mut nan = a.clone();
        nan.set_pixel(3, 3, [f32::NAN; 3]);
        let e = temporal_metrics(&[a.clone(), nan], &[a.clone(), a.clone()], &m)
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1") && e.contains("NaN"), "{e}");
        let three = [m[0].clone(), m[0].clone(), m[0].clone()];
        assert!(
            temporal_metrics(&[a.clone(), a.clone()], &[a.clone(), a.clone()], &three).is_err()
        );
    }
}
