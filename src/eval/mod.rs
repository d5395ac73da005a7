//! Evaluation of rendered images against a reference (`deeplight eval`):
//! the paper's tone mapping, the object/ground mask, image metrics (MSE,
//! SSIM/DSSIM, LDR-FLIP, temporal error and flicker), and the report writer
//! (results.json, report.md, a speed/accuracy curve, comparison grids).
//! Pure CPU; every definition is spelled out in docs/evaluation.md.
//!
//! Images are [`ImageRgb`]: `width x height` pixels, row-major with row 0 at
//! the top, three interleaved `f32` channels (R, G, B) per pixel.
//! Invalid inputs (mismatched sizes, empty masks, NaN or infinite values)
//! give errors, never panics.

mod filter;
pub mod flip;
pub mod grid;
pub mod metrics;
pub mod report;
pub mod run;
pub mod split_mse;
pub mod tonemap;

pub use flip::{flip, flip_map, FLIP_DEFAULT_PPD};
pub use grid::{
    comparison_rows, compose_grid, false_colour, magma, write_comparison_grid, write_grid_png, Tile,
};
pub use metrics::{
    dssim, flicker, mse, mse_points, mse_tonemapped, part_bias, relative_bias, ssim, ssim_map,
    temporal_error, temporal_metrics, TemporalMetrics, SSIM_K1, SSIM_K2, SSIM_L, SSIM_SIGMA,
    SSIM_WINDOW,
};
pub use report::{
    AccuracyRow, CurvePoint, FloorRow, GridEntry, LevelRow, Report, ReportMeta, TemporalRow,
    TimingRow,
};
pub use tonemap::{ToneMap, TONEMAP_GAMMA, TONEMAP_PERCENTILE, TONEMAP_TARGET};

use anyhow::{bail, ensure, Result};

/// Rec. 709 / sRGB luminance weights (linear RGB -> Y).
pub const REC709: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// `what` of `width`x`height` pixels must be at least 1x1 and hold
/// `per_pixel` values (`unit`) a pixel: `len` in all.
fn check_size(
    what: &str,
    width: u32,
    height: u32,
    per_pixel: usize,
    unit: &str,
    len: usize,
) -> Result<()> {
    ensure!(
        width > 0 && height > 0,
        "{what} of {width}x{height} pixels: width and height must be at least 1"
    );
    let n = width as usize * height as usize * per_pixel;
    ensure!(
        len == n,
        "{what} of {width}x{height} pixels needs {n} {unit}, got {len}"
    );
    Ok(())
}

/// An RGB float image: `width * height` pixels, row-major (row 0 at the
/// top), channels interleaved R, G, B.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageRgb {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` values.
    pub data: Vec<f32>,
}

impl ImageRgb {
    /// Checks that `data` holds `width * height * 3` values.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<ImageRgb> {
        check_size("image", width, height, 3, "RGB values", data.len())?;
        Ok(ImageRgb {
            width,
            height,
            data,
        })
    }

    /// Every pixel set to `rgb`.
    pub fn filled(width: u32, height: u32, rgb: [f32; 3]) -> Result<ImageRgb> {
        let n = width as usize * height as usize;
        ImageRgb::new(
            width,
            height,
            rgb.iter().copied().cycle().take(n * 3).collect(),
        )
    }

    /// From RGBA32F pixels (e.g. `HeadlessFrame::hdr` or `effect`); alpha is
    /// dropped.
    pub fn from_rgba(width: u32, height: u32, rgba: &[f32]) -> Result<ImageRgb> {
        let n = width as usize * height as usize * 4;
        ensure!(
            rgba.len() == n,
            "RGBA image of {width}x{height} pixels needs {n} values, got {}",
            rgba.len()
        );
        let data = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        ImageRgb::new(width, height, data)
    }

    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn pixel(&self, x: u32, y: u32) -> [f32; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    pub fn set_pixel(&mut self, x: u32, y: u32, rgb: [f32; 3]) {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.data[i..i + 3].copy_from_slice(&rgb);
    }

    /// Rec. 709 luminance of every pixel (of whatever values the image
    /// holds: linear radiance or display values).
    pub fn luminance(&self) -> Vec<f64> {
        self.data
            .chunks_exact(3)
            .map(|p| REC709[0] * p[0] as f64 + REC709[1] * p[1] as f64 + REC709[2] * p[2] as f64)
            .collect()
    }

    /// Errors on the first NaN or infinite value, naming the pixel.
    pub fn check_finite(&self, what: &str) -> Result<()> {
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let p = i / 3;
            bail!(
                "{what}: pixel ({}, {}) channel {} is {} (values must be finite)",
                p % self.width as usize,
                p / self.width as usize,
                ["R", "G", "B"][i % 3],
                self.data[i]
            );
        }
        Ok(())
    }

    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// Which pixels count in a metric: those whose G-buffer id is the object or
/// the ground (background pixels, id 0, are left out).
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    /// Row-major, `width * height` entries.
    pub bits: Vec<bool>,
}

impl Mask {
    pub fn new(width: u32, height: u32, bits: Vec<bool>) -> Result<Mask> {
        check_size("mask", width, height, 1, "entries", bits.len())?;
        Ok(Mask {
            width,
            height,
            bits,
        })
    }

    /// Every pixel counts.
    pub fn full(width: u32, height: u32) -> Result<Mask> {
        Mask::new(width, height, vec![true; width as usize * height as usize])
    }

    /// From per-pixel G-buffer ids: object (1) and ground (2) count, none
    /// (0) does not (`crate::render::uniforms::ID_*`).
    pub fn from_ids(width: u32, height: u32, ids: &[u32]) -> Result<Mask> {
        Mask::new(
            width,
            height,
            ids.iter()
                .map(|&id| id == ID_OBJECT || id == ID_GROUND)
                .collect(),
        )
    }

    /// The pixels of one part, object and ground in that order (`[object,
    /// ground]`), from the G-buffer position/id target: where the mean of
    /// the whole image hides a bright ground and a dark object.
    pub fn parts_from_position_id(
        width: u32,
        height: u32,
        position_id: &[f32],
    ) -> Result<[Mask; 2]> {
        let ids = ids_from_position_id(width, height, position_id)?;
        let part = |want: u32| Mask::new(width, height, ids.iter().map(|&id| id == want).collect());
        Ok([part(ID_OBJECT)?, part(ID_GROUND)?])
    }

    /// From the G-buffer position/id target read back as RGBA32F
    /// (`HeadlessFrame::position_id`: xyz position, w the id as a float).
    pub fn from_position_id(width: u32, height: u32, position_id: &[f32]) -> Result<Mask> {
        Mask::from_ids(
            width,
            height,
            &ids_from_position_id(width, height, position_id)?,
        )
    }

    pub fn count(&self) -> usize {
        self.bits.iter().filter(|&&b| b).count()
    }

    pub fn get(&self, x: u32, y: u32) -> bool {
        self.bits[y as usize * self.width as usize + x as usize]
    }

    /// Pixels set in both masks.
    pub fn and(&self, other: &Mask) -> Result<Mask> {
        ensure!(
            self.width == other.width && self.height == other.height,
            "masks of different sizes: {}x{} and {}x{}",
            self.width,
            self.height,
            other.width,
            other.height
        );
        Mask::new(
            self.width,
            self.height,
            self.bits
                .iter()
                .zip(&other.bits)
                .map(|(a, b)| *a && *b)
                .collect(),
        )
    }
}

/// The per-pixel ids of an RGBA32F position/id target (w: the id as a
/// float; anything not a finite non-negative number reads as none, 0).
fn ids_from_position_id(width: u32, height: u32, position_id: &[f32]) -> Result<Vec<u32>> {
    let n = width as usize * height as usize * 4;
    ensure!(
        position_id.len() == n,
        "position/id buffer of {width}x{height} pixels needs {n} values, got {}",
        position_id.len()
    );
    Ok(position_id
        .chunks_exact(4)
        .map(|p| {
            let w = p[3];
            if w.is_finite() && w >= 0.0 {
                w.round() as u32
            } else {
                0
            }
        })
        .collect())
}

/// G-buffer ids (mirrors `crate::render::uniforms`; kept here so the
/// evaluation stays independent of the GPU modules).
const ID_OBJECT: u32 = 1;
const ID_GROUND: u32 = 2;

/// Checks a (reference, test, mask) triple: equal sizes, a mask with at
/// least one pixel, finite values everywhere.
pub(crate) fn check_inputs(reference: &ImageRgb, test: &ImageRgb, mask: &Mask) -> Result<()> {
    ensure!(
        reference.size() == test.size(),
        "image sizes differ: reference {}x{}, test {}x{}",
        reference.width,
        reference.height,
        test.width,
        test.height
    );
    ensure!(
        (mask.width, mask.height) == reference.size(),
        "mask is {}x{} but the images are {}x{}",
        mask.width,
        mask.height,
        reference.width,
        reference.height
    );
    ensure!(
        reference.data.len() == reference.pixel_count() * 3
            && test.data.len() == test.pixel_count() * 3
            && mask.bits.len() == reference.pixel_count(),
        "image or mask buffer does not match its size"
    );
    ensure!(
        mask.count() > 0,
        "the mask is empty: no pixel sees the object or the ground"
    );
    reference.check_finite("reference image")?;
    test.check_finite("test image")?;
    Ok(())
}

#[cfg(test)]
pub(crate) mod test_util {
    use super::*;
    use crate::util::rng::Pcg32;

    /// A smooth, textured image with values in [0.2, 0.8].
    pub fn textured(w: u32, h: u32) -> ImageRgb {
        let mut data = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
                let base = 0.5 + 0.2 * (fx * 9.0).sin() * (fy * 7.0).cos();
                data.extend([base, 0.5 + 0.25 * (fx - 0.5), base * 0.9 + 0.05]);
            }
        }
        ImageRgb::new(w, h, data).unwrap()
    }

    /// Uniform noise in [-1, 1] per value, reproducible.
    pub fn noise(w: u32, h: u32, seed: u64) -> Vec<f32> {
        let mut r = Pcg32::new(seed, 7);
        (0..w * h * 3).map(|_| r.next_f32() * 2.0 - 1.0).collect()
    }

    /// [`textured`] and a mask over all of it.
    pub fn textured_full(w: u32, h: u32) -> (ImageRgb, Mask) {
        (textured(w, h), Mask::full(w, h).unwrap())
    }

    /// `metric(image, noisy image, mask)` of [`textured_full`] with
    /// [`noise`] (`seed`) added at each amplitude of `amps`, in order.
    pub fn noise_sweep(
        w: u32,
        h: u32,
        seed: u64,
        amps: &[f32],
        mut metric: impl FnMut(&ImageRgb, &ImageRgb, &Mask) -> f64,
    ) -> Vec<f64> {
        let (a, mask) = textured_full(w, h);
        let n = noise(w, h, seed);
        amps.iter()
            .map(|&amp| metric(&a, &add_noise(&a, &n, amp), &mask))
            .collect()
    }

    pub fn add_noise(img: &ImageRgb, noise: &[f32], amp: f32) -> ImageRgb {
        let data = img
            .data
            .iter()
            .zip(noise)
            .map(|(v, n)| (v + amp * n).clamp(0.0, 1.0))
            .collect();
        ImageRgb::new(img.width, img.height, data).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_and_mask_constructors_validate() {
        assert!(ImageRgb::new(2, 2, vec![0.0; 12]).is_ok());
        assert!(ImageRgb::new(2, 2, vec![0.0; 11]).is_err());
        assert!(ImageRgb::new(0, 2, vec![]).is_err());
        assert!(ImageRgb::from_rgba(1, 2, &[1.0, 2.0, 3.0, 9.0, 4.0, 5.0, 6.0, 9.0]).is_ok());
        assert_eq!(
            ImageRgb::from_rgba(1, 2, &[1.0, 2.0, 3.0, 9.0, 4.0, 5.0, 6.0, 9.0])
                .unwrap()
                .data,
            vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        assert!(ImageRgb::from_rgba(1, 2, &[0.0; 7]).is_err());
        assert!(Mask::new(2, 2, vec![true; 3]).is_err());
        let m = Mask::from_position_id(
            3,
            1,
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0],
        )
        .unwrap();
        assert_eq!(m.bits, vec![false, true, true]);
        assert_eq!(Mask::from_ids(2, 1, &[0, 5]).unwrap().count(), 0);
    }

    #[test]
    fn check_inputs_reports_each_problem() {
        let a = ImageRgb::filled(4, 4, [0.5; 3]).unwrap();
        let b = ImageRgb::filled(4, 3, [0.5; 3]).unwrap();
        let m = Mask::full(4, 4).unwrap();
        let e = check_inputs(&a, &b, &m).unwrap_err().to_string();
        assert!(e.contains("sizes differ"), "{e}");
        let e = check_inputs(&a, &a, &Mask::full(3, 4).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("mask is 3x4"), "{e}");
        let empty = Mask::new(4, 4, vec![false; 16]).unwrap();
        let e = check_inputs(&a, &a, &empty).unwrap_err().to_string();
        assert!(e.contains("mask is empty"), "{e}");
        let mut n = a.clone();
        n.set_pixel(2, 1, [0.0, f32::NAN, 0.0]);
        let e = check_inputs(&a, &n, &m).unwrap_err().to_string();
        assert!(e.contains("pixel (2, 1) channel G is NaN"), "{e}");
        assert!(check_inputs(&a, &a, &m).is_ok());
    }
}
