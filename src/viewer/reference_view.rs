//! The live reference inside the frame loop: tracing the view in the
//! background, uploading its refinements or the error map against it.

use super::error_map::ErrorMapJob;
use super::live_reference::{LiveReference, ReferenceView};
use super::*;
use crate::gpu::{Buffer, GpuResult};
use crate::headless::write_rgb_exr;
use crate::render::compare::CompareMethod;
use crate::render::ViewMode;
use crate::scene::Camera;
use anyhow::Context as _;
use ash::vk;
use gpu_allocator::MemoryLocation;

impl ViewerState {
    /// While the reference is compared: traces this frame's view in the
    /// background and uploads its newest refinement (GI and SSS scaled by
    /// the light control: both are linear in the light) or, in the error
    /// map view, the FLIP map of the method against it. The previous frame
    /// has retired, so the upload buffer and any readback are free.
    pub(super) fn update_live_reference(
        &mut self,
        camera: &Camera,
        options: &ViewerOptions,
    ) -> anyhow::Result<()> {
        use crate::core::Effect;
        let effect = self.renderer.settings.learned.map(|l| l.effect).or(self
            .renderer
            .settings
            .screen_space
            .map(|s| s.0));
        let (Some(CompareMethod::Reference), Some(effect)) = (self.compare, effect) else {
            if let Some(live) = self.live.take() {
                println!("reference: {} restarts", live.restarts());
            }
            self.uploaded = None;
            self.shown_spp = None;
            self.error_readback = None;
            self.error_job = None;
            self.error_mean = None;
            return Ok(());
        };
        let live = self.live.get_or_insert_with(|| {
            LiveReference::with_output(options.scene.clone(), options.reference_out.clone())
        });
        if let Some(err) = live.error() {
            if options.reference_out.is_some() {
                // A test asked for the files: a failure must not pass silently.
                anyhow::bail!("{err} (--reference-out)");
            }
            self.learned_error = Some(err);
        }
        let extent = self.renderer.extent();
        live.set_view(ReferenceView {
            effect: match effect {
                Effect::Ao => crate::reference::Effect::Ao,
                Effect::Gi => crate::reference::Effect::Gi,
                Effect::Sss => crate::reference::Effect::Sss,
            },
            // A static object holds still while the clock runs.
            time: if options.scene.is_animated() {
                self.playback.time
            } else {
                0.0
            },
            camera: camera.clone(),
            width: extent.width,
            height: extent.height,
        });
        let restarts = live.restarts();
        let gain = self.renderer.settings.light_gain;
        let error_mode = self.renderer.settings.view_mode == ViewMode::Error;
        let busy = self.error_readback.is_some() || self.error_job.is_some();
        let fresh = live
            .status()
            .map(|(pass, _)| (restarts, pass, gain.to_bits(), error_mode))
            .filter(|key| self.uploaded != Some(*key) && !(error_mode && busy));
        // Only a new refinement (or light gain) copies the pixels.
        if let Some(frame) = fresh.and_then(|_| live.latest()) {
            let key = (restarts, frame.pass, gain.to_bits(), error_mode);
            let mut rgba = frame.rgba;
            if effect != Effect::Ao && gain != 1.0 {
                for (i, v) in rgba.iter_mut().enumerate() {
                    if i % 4 != 3 {
                        *v *= gain;
                    }
                }
            }
            if error_mode {
                // The method's side of this very view is copied out in this
                // frame; the map follows on a worker thread.
                let bytes = extent.width as u64 * extent.height as u64 * 16;
                let readback = |name| {
                    Buffer::new(
                        &self.ctx,
                        name,
                        bytes,
                        vk::BufferUsageFlags::TRANSFER_DST,
                        MemoryLocation::GpuToCpu,
                    )
                };
                self.error_readback = Some(ErrorReadback {
                    key,
                    spp: frame.spp,
                    reference: rgba,
                    effect: readback("error map: effect readback")?,
                    position_id: readback("error map: position/id readback")?,
                    recorded: false,
                });
            } else {
                self.renderer
                    .set_compare_effect(&rgba)
                    .context("showing the live reference")?;
                self.uploaded = Some(key);
                self.shown_spp = Some(frame.spp);
            }
        }
        if !error_mode {
            self.error_readback = None;
            self.error_job = None;
            self.error_mean = None;
            return Ok(());
        }
        if let Some(r) = self.error_readback.take_if(|r| r.recorded) {
            if let Some(dir) = &options.reference_out {
                // The exact reference of the map (for tests and bug reports).
                let path = dir.join("error-map-reference.exr");
                write_rgb_exr(&path, extent.width, extent.height, &r.reference)
                    .with_context(|| format!("--reference-out: writing {}", path.display()))?;
            }
            let floats = |b: &Buffer| -> GpuResult<Vec<f32>> {
                Ok(bytemuck::cast_slice(b.read_bytes()?).to_vec())
            };
            self.error_job = Some(ErrorMapJob::spawn(
                r.key,
                r.spp,
                (extent.width, extent.height),
                floats(&r.effect)?,
                r.reference,
                floats(&r.position_id)?,
            )?);
        }
        if let Some(job) = self.error_job.take_if(|j| j.is_finished()) {
            let (key, spp, map) = job.join();
            // A map of an older view or size is dropped (the next follows).
            let current = key.0 == restarts && key.2 == gain.to_bits();
            match map {
                Ok(map)
                    if current && map.rgba.len() == (extent.width * extent.height * 4) as usize =>
                {
                    self.renderer
                        .set_compare_effect(&map.rgba)
                        .context("showing the error map")?;
                    self.uploaded = Some(key);
                    self.shown_spp = Some(spp);
                    self.error_mean = Some((map.mean_flip, spp));
                }
                Ok(_) => {}
                Err(e) => {
                    // Shown in the panel; not retried for this refinement.
                    self.learned_error = Some(format!("error map: {e:#}"));
                    self.uploaded = Some(key);
                }
            }
        }
        Ok(())
    }
}
