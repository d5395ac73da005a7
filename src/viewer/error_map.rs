//! The viewer's error map: the per-pixel LDR-FLIP error of the shown
//! method's effect buffer against the live reference, in false colour
//! (magma, black = no visible difference, pale yellow = 1), computed exactly
//! as the eval's comparison grids do (both images tone-mapped by the
//! reference's exposure, pixels that see neither object nor ground dark
//! grey). It runs on a worker thread: a FLIP of a window-sized image takes
//! about a second on the CPU, and the frame loop must not wait for it.

use crate::eval::flip::flip_masked;
use crate::eval::grid::false_colour;
use crate::eval::tonemap::ToneMap;
use crate::eval::{ImageRgb, Mask, FLIP_DEFAULT_PPD};
use anyhow::{Context, Result};
use std::thread::JoinHandle;

/// An error map ready for the composite pass (RGBA32F display colours, row 0
/// at the top), and its mean over the visible surface.
#[derive(Debug, Clone)]
pub struct ErrorMap {
    pub rgba: Vec<f32>,
    pub mean_flip: f64,
}

/// FLIP of `method` against `reference` (both RGBA32F effect buffers in the
/// reference's units), masked by the G-buffer's position/id read back as
/// RGBA32F.
pub fn error_map(
    width: u32,
    height: u32,
    method: &[f32],
    reference: &[f32],
    position_id: &[f32],
) -> Result<ErrorMap> {
    let mask = Mask::from_position_id(width, height, position_id)?;
    let reference = ImageRgb::from_rgba(width, height, reference).context("the reference")?;
    let method = ImageRgb::from_rgba(width, height, method).context("the method's effect")?;
    reference.check_finite("the reference")?;
    method.check_finite("the method's effect")?;
    if !mask.bits.iter().any(|&b| b) {
        // Nothing visible: nothing to compare (all background).
        let rgba = false_colour(&vec![0.0; mask.bits.len()], width, height, 1.0, Some(&mask))?;
        return Ok(ErrorMap {
            rgba: with_alpha(&rgba),
            mean_flip: 0.0,
        });
    }
    let tone = ToneMap::from_reference(&reference, &mask)?;
    let (map, mean_flip) = flip_masked(
        &tone.apply(&reference),
        &tone.apply(&method),
        &mask,
        FLIP_DEFAULT_PPD,
    )?;
    let colours = false_colour(&map, width, height, 1.0, Some(&mask))?;
    Ok(ErrorMap {
        rgba: with_alpha(&colours),
        mean_flip,
    })
}

fn with_alpha(img: &ImageRgb) -> Vec<f32> {
    img.data
        .chunks_exact(3)
        .flat_map(|c| [c[0], c[1], c[2], 1.0])
        .collect()
}

/// One error map being computed, tagged with what it was computed for.
pub struct ErrorMapJob<K> {
    pub key: K,
    /// Samples per pixel of the reference it compares against.
    pub spp: u32,
    handle: JoinHandle<Result<ErrorMap>>,
}

impl<K> ErrorMapJob<K> {
    /// Starts [`error_map`] on a worker thread (it owns its inputs).
    pub fn spawn(
        key: K,
        spp: u32,
        (width, height): (u32, u32),
        method: Vec<f32>,
        reference: Vec<f32>,
        position_id: Vec<f32>,
    ) -> Result<ErrorMapJob<K>> {
        let handle = std::thread::Builder::new()
            .name("error map".into())
            .spawn(move || error_map(width, height, &method, &reference, &position_id))
            .context("starting the error map thread")?;
        Ok(ErrorMapJob { key, spp, handle })
    }

    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the map (at once when [`Self::is_finished`]).
    pub fn join(self) -> (K, u32, Result<ErrorMap>) {
        let result = self
            .handle
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the error map thread panicked")));
        (self.key, self.spp, result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{flip, magma};

    /// A 24x16 frame: left half object (id 1), a background column at x = 0.
    fn frame() -> (u32, u32, Vec<f32>, Vec<f32>) {
        let (w, h) = (24u32, 16u32);
        let mut effect = Vec::new();
        let mut position = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let v = 0.2 + 0.6 * ((x * 7 + y * 3) % 11) as f32 / 10.0;
                effect.extend([v, v * 0.9, v * 0.8, 1.0]);
                let id = if x == 0 { 0.0 } else { 1.0 };
                position.extend([x as f32, y as f32, 0.0, id]);
            }
        }
        (w, h, effect, position)
    }

    #[test]
    fn identical_images_map_to_black_and_background_to_grey() {
        let (w, h, effect, position) = frame();
        let map = error_map(w, h, &effect, &effect, &position).unwrap();
        assert_eq!(map.mean_flip, 0.0);
        let black = magma(0.0);
        for (i, p) in map.rgba.chunks_exact(4).enumerate() {
            if i % w as usize == 0 {
                assert_ne!(&p[..3], &black, "background pixel {i} is not grey");
            } else {
                assert_eq!(&p[..3], &black, "pixel {i}");
            }
            assert_eq!(p[3], 1.0);
        }
    }

    #[test]
    fn mean_is_the_eval_flip_and_grows_with_the_error() {
        let (w, h, reference, position) = frame();
        let mask = Mask::from_position_id(w, h, &position).unwrap();
        let rgb = |rgba: &[f32]| ImageRgb::from_rgba(w, h, rgba).unwrap();
        let mut last = 0.0;
        for bias in [0.05f32, 0.2, 0.5] {
            let method: Vec<f32> = reference
                .iter()
                .enumerate()
                .map(|(i, v)| if i % 4 == 3 { *v } else { v * (1.0 - bias) })
                .collect();
            let map = error_map(w, h, &method, &reference, &position).unwrap();
            let tone = ToneMap::from_reference(&rgb(&reference), &mask).unwrap();
            let expected = flip(
                &tone.apply(&rgb(&reference)),
                &tone.apply(&rgb(&method)),
                &mask,
                FLIP_DEFAULT_PPD,
            )
            .unwrap();
            assert!((map.mean_flip - expected).abs() < 1e-12, "bias {bias}");
            assert!(
                map.mean_flip > last,
                "bias {bias}: {} <= {last}",
                map.mean_flip
            );
            last = map.mean_flip;
        }
    }

    #[test]
    fn non_finite_input_is_an_error() {
        let (w, h, reference, position) = frame();
        let mut method = reference.clone();
        method[5] = f32::NAN;
        let e = error_map(w, h, &method, &reference, &position).unwrap_err();
        assert!(format!("{e:#}").contains("method"), "{e:#}");
        assert!(error_map(w, h, &reference[4..], &reference, &position).is_err());
    }

    #[test]
    fn job_returns_its_key() {
        let (w, h, effect, position) = frame();
        let job = ErrorMapJob::spawn(7u8, 16, (w, h), effect.clone(), effect, position).unwrap();
        let (key, spp, map) = job.join();
        assert_eq!((key, spp), (7, 16));
        assert_eq!(map.unwrap().mean_flip, 0.0);
    }
}
