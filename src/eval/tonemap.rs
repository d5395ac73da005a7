//! The paper's tone mapping for comparisons: one linear scale, fixed by the
//! reference image, applied to both images, then gamma 1.6 and a clamp.
//!
//! ```text
//! Y_p   = 0.2126 R + 0.7152 G + 0.0722 B        (linear, masked reference pixels)
//! P90   = 0.9 percentile of { Y_p }              (linear interpolation between ranks)
//! s     = TONEMAP_TARGET / P90                   (TONEMAP_TARGET = 1.0)
//! out_c = min(1, max(0, s * in_c)) ^ (1 / 1.6)   (every pixel, every channel)
//! ```
//!
//! So a pixel of the reference at the 0.9 luminance percentile with a grey
//! colour becomes exactly 1.0 (before and after the gamma); about 10% of
//! the masked reference pixels saturate.
//!
//! An effect that is zero on most of the mask (SSS: no subsurface light on
//! the ground) would give P90 = 0; then the percentile is taken over the
//! masked reference pixels with a positive luminance instead.

use super::{ImageRgb, Mask};
use anyhow::{ensure, Result};

/// Which luminance percentile of the reference's masked pixels is pinned.
pub const TONEMAP_PERCENTILE: f64 = 0.9;
/// The value that percentile is scaled to (before the gamma and the clamp).
pub const TONEMAP_TARGET: f64 = 1.0;
/// Display gamma: `out = in^(1 / TONEMAP_GAMMA)`.
pub const TONEMAP_GAMMA: f64 = 1.6;

/// A fixed linear scale followed by gamma 1.6 and a clamp to [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneMap {
    /// Multiplies the linear values.
    pub scale: f64,
}

impl ToneMap {
    /// The tone map of the paper for `reference`: the 0.9 luminance
    /// percentile of its masked pixels goes to 1.0. Errors if the mask is
    /// empty or does not match, on non-finite values, or when that
    /// percentile is not positive (nothing to scale by).
    pub fn from_reference(reference: &ImageRgb, mask: &Mask) -> Result<ToneMap> {
        super::check_inputs(reference, reference, mask)?;
        let mut lum: Vec<f64> = reference
            .luminance()
            .into_iter()
            .zip(&mask.bits)
            .filter_map(|(y, &m)| m.then_some(y))
            .collect();
        let mut p = percentile(&mut lum, TONEMAP_PERCENTILE);
        if p == 0.0 {
            lum.retain(|&y| y > 0.0);
            p = percentile(&mut lum, TONEMAP_PERCENTILE);
        }
        ensure!(
            p > 0.0 && p.is_finite(),
            "tone mapping: the reference's {} luminance percentile over the mask is {p}; \
             it must be positive to fix the exposure",
            TONEMAP_PERCENTILE
        );
        Ok(ToneMap {
            scale: TONEMAP_TARGET / p,
        })
    }

    /// One value: `min(1, max(0, scale * v))^(1/1.6)`. NaN maps to 0.
    pub fn apply_value(&self, v: f32) -> f32 {
        let x = (self.scale * v as f64).clamp(0.0, 1.0);
        if x.is_nan() {
            return 0.0;
        }
        x.powf(1.0 / TONEMAP_GAMMA) as f32
    }

    /// Every pixel and channel of `img` (masked or not).
    pub fn apply(&self, img: &ImageRgb) -> ImageRgb {
        ImageRgb {
            width: img.width,
            height: img.height,
            data: img.data.iter().map(|&v| self.apply_value(v)).collect(),
        }
    }
}

/// The `q` quantile (0..=1) of `values` with linear interpolation between
/// the closest ranks (NumPy's default): position `q * (n - 1)` in the
/// sorted values. `values` is sorted in place; NaN if empty.
pub fn percentile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let pos = q.clamp(0.0, 1.0) * (values.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(values.len() - 1);
    let f = pos - lo as f64;
    values[lo] + (values[hi] - values[lo]) * f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::test_util::textured;

    #[test]
    fn percentile_interpolates_like_numpy() {
        let mut v: Vec<f64> = (0..11).map(|i| i as f64).collect();
        assert_eq!(percentile(&mut v, 0.9), 9.0);
        let mut v = vec![4.0, 1.0, 3.0, 2.0];
        // position 0.9 * 3 = 2.7 -> 3 + 0.7 * (4 - 3)
        assert!((percentile(&mut v, 0.9) - 3.7).abs() < 1e-12);
        assert!(percentile(&mut [], 0.9).is_nan());
    }

    #[test]
    fn ninetieth_percentile_maps_to_one() {
        // 10 masked grey pixels with luminance 0.1 .. 1.0, one unmasked bright one.
        let mut data = Vec::new();
        for i in 1..=10 {
            let v = i as f32 * 0.1;
            data.extend([v, v, v]);
        }
        data.extend([100.0, 100.0, 100.0]);
        let img = ImageRgb::new(11, 1, data).unwrap();
        let mut bits = vec![true; 10];
        bits.push(false);
        let mask = Mask::new(11, 1, bits).unwrap();
        let tm = ToneMap::from_reference(&img, &mask).unwrap();
        // P90 of 0.1..1.0 at position 8.1: 0.9 + 0.1 * 0.1 = 0.91.
        let p90 = 0.91;
        assert!((tm.scale - 1.0 / p90).abs() < 1e-6, "{}", tm.scale);
        // A grey pixel at P90 maps to exactly the target; half of it to 0.5^(1/1.6).
        assert!((tm.apply_value(p90 as f32) - 1.0).abs() < 1e-6);
        let half = tm.apply_value((p90 * 0.5) as f32);
        assert!(
            (half as f64 - 0.5f64.powf(1.0 / 1.6)).abs() < 1e-6,
            "{half}"
        );
        // Clamp: above the target saturates, negatives go to 0.
        assert_eq!(tm.apply_value(50.0), 1.0);
        assert_eq!(tm.apply_value(-1.0), 0.0);
        let out = tm.apply(&img);
        assert_eq!(out.pixel(10, 0), [1.0; 3]);
        assert!(out.data.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn scaling_both_images_leaves_the_tone_map_unchanged() {
        let reference = textured(16, 12);
        let test = ImageRgb {
            data: reference.data.iter().map(|v| v * 0.8 + 0.05).collect(),
            ..reference.clone()
        };
        let mask = Mask::full(16, 12).unwrap();
        let tm = ToneMap::from_reference(&reference, &mask).unwrap();
        let (r0, t0) = (tm.apply(&reference), tm.apply(&test));
        for k in [4.0f32, 3.7, 0.013] {
            let scale = |img: &ImageRgb| ImageRgb {
                data: img.data.iter().map(|v| v * k).collect(),
                ..img.clone()
            };
            let (rk, tk) = (scale(&reference), scale(&test));
            let tmk = ToneMap::from_reference(&rk, &mask).unwrap();
            let (r1, t1) = (tmk.apply(&rk), tmk.apply(&tk));
            let tol = if k == 4.0 { 0.0 } else { 1e-6 };
            for (a, b) in r0
                .data
                .iter()
                .zip(&r1.data)
                .chain(t0.data.iter().zip(&t1.data))
            {
                assert!((a - b).abs() <= tol, "k = {k}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn mostly_black_references_use_their_lit_pixels() {
        // 97 of 100 pixels black (like SSS on the ground): P90 over all is 0,
        // so it comes from the lit ones (1, 2, 4): 2 + 0.8 (4 - 2) = 3.6.
        let mut data = vec![0.0f32; 300];
        data[..3].copy_from_slice(&[1.0; 3]);
        data[3..6].copy_from_slice(&[2.0; 3]);
        data[6..9].copy_from_slice(&[4.0; 3]);
        let img = ImageRgb::new(100, 1, data).unwrap();
        let tm = ToneMap::from_reference(&img, &Mask::full(100, 1).unwrap()).unwrap();
        assert!((tm.scale - 1.0 / 3.6).abs() < 1e-6, "{}", tm.scale);
    }

    #[test]
    fn dark_or_invalid_references_are_errors() {
        let black = ImageRgb::filled(4, 4, [0.0; 3]).unwrap();
        let mask = Mask::full(4, 4).unwrap();
        let e = ToneMap::from_reference(&black, &mask)
            .unwrap_err()
            .to_string();
        assert!(e.contains("must be positive"), "{e}");
        let empty = Mask::new(4, 4, vec![false; 16]).unwrap();
        assert!(ToneMap::from_reference(&textured(4, 4), &empty).is_err());
        let mut nan = textured(4, 4);
        nan.set_pixel(0, 0, [f32::NAN; 3]);
        assert!(ToneMap::from_reference(&nan, &mask).is_err());
    }
}
