//! One frame of the viewer, step by step: retire the last frame, follow
//! the window, run the panel, apply its settings, record, present.

use super::panel::{divider, panel, PanelState};
use super::present;
use super::stress::{stress_settings, STRESS_MINIMISED};
use super::*;
use crate::gpu::{Buffer, VkContext};
use crate::headless::write_rgba8_png;
use crate::render::compare::CompareMethod;
use crate::render::{OutputPass, RenderSettings, ViewMode};
use anyhow::Context as _;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::time::Instant;

impl ViewerState {
    /// One frame of the viewer; returns whether one was drawn (false:
    /// minimised, resized away or out of date).
    pub(super) fn draw(
        &mut self,
        options: &ViewerOptions,
        frame_index: u64,
    ) -> anyhow::Result<bool> {
        self.paused = false;
        if self.pause_while_minimised(options) {
            return Ok(false);
        }
        let dt = self.advance_clock(options, frame_index);
        self.retire_previous_frame(options, frame_index, dt)?;
        if options.stress && self.stress_window(options) {
            return Ok(false);
        }
        if !self.resize_if_needed()? {
            return Ok(false);
        }
        let Some(image_index) = self.acquire_image()? else {
            return Ok(false);
        };
        let (settings, compare, output) = self.run_panel(options);
        self.apply_settings(options, frame_index, settings, compare)?;
        let (primitives, pixels_per_point) = self.prepare_egui(output)?;
        self.update_live_reference(&self.orbit.camera(), options)?;
        self.finished = options
            .exit_at_spp
            .is_some_and(|n| self.shown_spp.is_some_and(|spp| spp >= n));
        let take_screenshot = options.screenshot.is_some()
            && (self.finished
                || options
                    .exit_after_frames
                    .is_some_and(|n| frame_index + 1 == n));
        let extent = self.swapchain.extent;
        if take_screenshot {
            if !self.swapchain.supports_transfer_src {
                anyhow::bail!("this window surface cannot be read back (no TRANSFER_SRC usage): no screenshot possible");
            }
            self.screenshot_buffer = Some(Buffer::new(
                &self.ctx,
                "screenshot readback",
                extent.width as u64 * extent.height as u64 * 4,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?);
        }
        self.record_frame(
            options,
            image_index,
            &primitives,
            pixels_per_point,
            take_screenshot,
        )?;
        self.submit_and_present(image_index)?;
        self.report_first_effect_frame();
        if take_screenshot {
            self.save_screenshot(options)?;
        }
        Ok(true)
    }

    /// Minimised: nothing is drawn; says so once, and when it is restored.
    /// Returns whether the frame is skipped.
    fn pause_while_minimised(&mut self, options: &ViewerOptions) -> bool {
        // Minimised (a window manager's iconify; X11 keeps the window's size,
        // so the swapchain would not notice): draw nothing, burn no CPU.
        if self.window.is_minimized() == Some(true) {
            let since = *self.minimised_since.get_or_insert_with(|| {
                println!("window minimised: drawing paused");
                Instant::now()
            });
            if options.stress && since.elapsed() >= STRESS_MINIMISED {
                self.window.set_minimized(false);
            }
            self.paused = true;
            return true;
        }
        if let Some(since) = self.minimised_since.take() {
            println!(
                "window restored after {:.1} s: drawing resumed",
                since.elapsed().as_secs_f32()
            );
            self.needs_resize = true;
        }
        false
    }

    /// The frame time (smoothed for the panel) and the animation clock; returns
    /// the seconds since the last frame.
    fn advance_clock(&mut self, options: &ViewerOptions, frame_index: u64) -> f32 {
        let now = Instant::now();
        let dt = (now - self.last_frame).as_secs_f32();
        self.last_frame = now;
        self.frame_ms = self.frame_ms * 0.9 + dt * 1000.0 * 0.1;
        let scene = &options.scene;
        if self.playback.playing {
            self.playback.time =
                (self.playback.time + dt * self.playback.speed) % scene.duration().max(1e-6);
        }
        // Headless-style runs (tests) advance by whole keyframes so the result
        // does not depend on wall-clock speed.
        if options.exit_after_frames.is_some() && options.paused_at.is_none() {
            self.playback.time = scene.time_of_frame(frame_index as usize);
        }
        dt
    }

    /// Waits for the previous frame, then takes its timings (graph, capture),
    /// checks it for NaN/Inf on request and frees its egui textures.
    fn retire_previous_frame(
        &mut self,
        options: &ViewerOptions,
        frame_index: u64,
        dt: f32,
    ) -> anyhow::Result<()> {
        let d = self.ctx.device.clone();
        unsafe { d.wait_for_fences(&[self.sync.fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        // The previous frame has retired: its timings are readable and its
        // egui textures may be freed.
        self.pass_times = self.renderer.pass_times();
        // DEEPLIGHT_CHECK_FINITE=1: stop at the first frame with NaN/Inf.
        self.renderer
            .check_finite()
            .context("checking the frame for NaN/Inf")?;
        self.level_counts = self.renderer.learned().map(|l| l.level_counts());
        if frame_index > 0 {
            let gpu: f64 = self.pass_times.iter().map(|p| p.ms).sum();
            self.history.push_back((dt * 1000.0, gpu as f32));
            while self.history.len() > GRAPH_FRAMES {
                self.history.pop_front();
            }
            if options.capture.is_some() {
                let extent = self.renderer.extent();
                self.records
                    .push(crate::headless::timings::FrameRecord::new(
                        frame_index - 1,
                        frame_index - 1 < CAPTURE_WARMUP,
                        &self.ctx.device_name,
                        (extent.width, extent.height),
                        &self.last_settings,
                        self.level_counts.map(|c| c.0),
                        dt as f64 * 1000.0,
                        &self.pass_times,
                    ));
            }
        }
        for id in std::mem::take(&mut self.pending_free) {
            self.egui_renderer
                .free_texture(id)
                .map_err(|e| anyhow::anyhow!("egui: {e}"))?;
        }
        Ok(())
    }

    /// --stress: resizes, empties or minimises the window every few frames.
    /// Returns whether the frame is skipped.
    fn stress_window(&mut self, options: &ViewerOptions) -> bool {
        self.stress_step += 1;
        match self.stress_step % 8 {
            // Alternate sizes; the Resized event recreates the swapchain.
            3 => {
                let small = (self.stress_step / 8) % 2 == 0;
                let (w, h) = if small {
                    (200, 150)
                } else {
                    (options.width, options.height)
                };
                let _ = self
                    .window
                    .request_inner_size(winit::dpi::PhysicalSize::new(w, h));
                self.needs_resize = true;
            }
            // A zero-area window (how Windows and Wayland minimise; X11
            // never reports one): no images, nothing drawn this call.
            6 => {
                self.swapchain.release_images();
                self.paused = true;
                return true;
            }
            // A real minimise: takes effect where a window manager
            // runs; the check above then pauses until it is restored.
            7 if self.stress_step % 16 == 7 => self.window.set_minimized(true),
            _ => {}
        }
        false
    }

    /// Recreates the swapchain (and resizes the renderer) after a resize;
    /// returns false when the window has no area to draw into.
    fn resize_if_needed(&mut self) -> anyhow::Result<bool> {
        if self.needs_resize || !self.swapchain.is_usable() {
            let size = self.window.inner_size();
            if !self.swapchain.recreate(size.width, size.height)? {
                self.paused = true;
                return Ok(false);
            }
            self.viewport =
                scene_viewport(self.swapchain.extent, self.window.scale_factor() as f32);
            let e = self.viewport.1;
            // Over the GPU memory budget: keep the last size that fitted,
            // scaled to the window by the blit, and say so in the panel.
            self.size_error = self
                .renderer
                .resize_or_keep(e.width, e.height)
                .context("resizing the renderer")?
                .map(|err| {
                    let kept = self.renderer.extent();
                    let text = format!(
                        "{}x{}: {err}; rendering at {}x{}, scaled",
                        e.width, e.height, kept.width, kept.height
                    );
                    eprintln!("warning: {text}");
                    text
                });
            self.needs_resize = false;
        }
        Ok(true)
    }

    /// The next swapchain image (None: out of date, recreated next frame).
    fn acquire_image(&mut self) -> anyhow::Result<Option<u32>> {
        let d = self.ctx.device.clone();
        let (image_index, _suboptimal) = match unsafe {
            self.swapchain.loader.acquire_next_image(
                self.swapchain.swapchain,
                u64::MAX,
                self.sync.image_available,
                vk::Fence::null(),
            )
        } {
            Ok(r) => r,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.needs_resize = true;
                return Ok(None);
            }
            Err(e) => return Err(e).vk("vkAcquireNextImageKHR").map_err(Into::into),
        };
        unsafe { d.reset_fences(&[self.sync.fence]) }.vk("vkResetFences")?;
        Ok(Some(image_index))
    }

    /// Runs the egui panel and the split divider over this frame's state;
    /// returns the settings and comparison the user asked for, and egui's output.
    fn run_panel(
        &mut self,
        options: &ViewerOptions,
    ) -> (RenderSettings, Option<CompareMethod>, egui::FullOutput) {
        let scene = &options.scene;
        // egui
        let raw_input = self.egui_winit.take_egui_input(&self.window);
        let mut settings = self.renderer.settings;
        let ui_state = PanelState {
            frame_ms: self.frame_ms,
            pass_times: &self.pass_times,
            duration: scene.duration(),
            frame_count: scene.frame_count(),
            device: &self.ctx.device_name,
            extent: self.swapchain.extent,
            triangles: self.renderer.triangle_count(),
            history: &self.history,
            level_counts: self.level_counts,
            learned_error: self.learned_error.as_deref(),
            size_error: self.size_error.as_deref(),
            error_map: (self.renderer.settings.view_mode == ViewMode::Error).then(|| {
                match (self.error_mean, self.live.as_ref().and_then(|l| l.spp())) {
                    (Some((mean, spp)), _) => {
                        format!("mean FLIP {mean:.3} against the reference at {spp} spp")
                    }
                    (None, Some(spp)) => format!("computing the FLIP map ({spp} spp)..."),
                    (None, None) => "tracing the reference...".into(),
                }
            }),
            compiling: self.warmup.as_ref().map(|w| {
                let (k, n) = w.progress();
                let what = w.settings.learned.map_or("ss", |l| l.variant.name());
                let effect = w
                    .settings
                    .learned
                    .map(|l| l.effect)
                    .or(w.settings.screen_space.map(|s| s.0))
                    .map_or("", |e| e.name());
                if n == 0 {
                    format!("compiling shaders for {effect} {what}: counting...")
                } else if w.is_dispatching() {
                    format!("compiling shaders {n}/{n} for {effect} {what}: first dispatch (driver JIT)")
                } else {
                    format!("compiling shaders {k}/{n} for {effect} {what}")
                }
            }),
        };
        let mut orbit = self.orbit;
        let home = Orbit::from_camera(&scene.camera);
        let docked = self.viewport.0 > 0;
        let mut compare = self.compare;
        let mut split = self.split;
        let full_reference = self.full_reference;
        let reference_spp = self.live.as_ref().and_then(|l| l.spp());
        let ppp = self.window.scale_factor() as f32;
        let scene_rect = egui::Rect::from_min_size(
            egui::pos2(self.viewport.0 as f32 / ppp, 0.0),
            egui::vec2(
                self.viewport.1.width as f32 / ppp,
                self.viewport.1.height as f32 / ppp,
            ),
        );
        let playback = &mut self.playback;
        let output = self.egui_ctx.run_ui(raw_input, |ui| {
            panel(
                ui,
                &ui_state,
                &mut settings,
                &mut compare,
                playback,
                &mut orbit,
                home,
                docked,
            );
            if let Some(method) = compare {
                let error_map = settings.view_mode == ViewMode::Error;
                let second = match (method, reference_spp) {
                    (CompareMethod::Reference, Some(spp)) if error_map => {
                        format!("FLIP error vs reference  {spp} spp")
                    }
                    (CompareMethod::Reference, Some(spp)) => format!("reference  {spp} spp"),
                    (CompareMethod::Reference, None) => "reference  tracing...".into(),
                    (m, _) => m.label().to_string(),
                };
                divider(
                    ui,
                    &ui_state,
                    scene_rect,
                    &mut split,
                    &settings,
                    &second,
                    !full_reference,
                );
            }
        });
        self.split = split;
        self.orbit = orbit;
        if settings.view_mode == ViewMode::Error
            && self.renderer.settings.view_mode != ViewMode::Error
        {
            // The error map is against the live reference, over the whole view.
            compare = Some(CompareMethod::Reference);
            self.full_reference = true;
            self.split = 0.0;
        }
        (settings, compare, output)
    }

    /// Rebuilds what the new settings need (the learned or screen-space
    /// passes, the comparison; a finished shader warm-up takes over); a failure
    /// is shown in the panel and the effect switched off.
    fn apply_settings(
        &mut self,
        options: &ViewerOptions,
        frame_index: u64,
        mut settings: RenderSettings,
        mut compare: Option<CompareMethod>,
    ) -> anyhow::Result<()> {
        let scene = &options.scene;
        if options.stress {
            stress_settings(&mut settings, options, frame_index);
        }
        let user_changed = settings.learned != self.renderer.settings.learned
            || settings.screen_space != self.renderer.settings.screen_space
            || compare != self.compare;
        if user_changed {
            // The user's choice wins over the start's effect still warming.
            self.abandoned.extend(self.warmup.take());
        } else if let Some(w) = self.warmup.take_if(|w| w.is_done()) {
            let (wanted, wanted_compare, seconds) = (w.settings, w.compare, w.elapsed());
            match w.finish() {
                Ok(()) => {
                    println!(
                        "shaders compiled off the frame loop in {:.1} s",
                        seconds.as_secs_f32()
                    );
                    settings.learned = wanted.learned;
                    settings.screen_space = wanted.screen_space;
                    compare = wanted_compare;
                }
                Err(e) => self.learned_error = Some(format!("{e:#}")),
            }
        }
        let compare_changed = compare != self.compare;
        if settings.learned != self.renderer.settings.learned
            || settings.screen_space != self.renderer.settings.screen_space
            || compare_changed
        {
            // The previous frame has retired (its fence was waited above), so
            // the passes may be rebuilt. A --weights file serves the effect
            // and method it was given for.
            let initial = options.settings.learned.map(|l| (l.effect, l.variant));
            let weights = options
                .weights
                .as_deref()
                .filter(|_| settings.learned.map(|l| (l.effect, l.variant)) == initial);
            let switched = (|| {
                self.renderer.set_screen_space(scene, None)?;
                self.renderer
                    .set_learned(scene, settings.learned, weights)?;
                self.renderer
                    .set_screen_space(scene, settings.screen_space)?;
                // Follows the effect; a comparison with the method shown, or
                // with no effect on, ends it.
                let shown = settings.learned.is_some() || settings.screen_space.is_some();
                if compare.is_some() && !shown {
                    compare = None;
                }
                match self.renderer.set_compare(scene, compare, None) {
                    Err(e) if compare_changed => Err(e),
                    Err(_) => {
                        compare = None;
                        self.renderer.set_compare(scene, None, None)
                    }
                    ok => ok,
                }
            })();
            match switched {
                Ok(()) => self.learned_error = None,
                Err(e) if compare_changed && compare.is_some() => {
                    // Only the comparison failed: keep the first method.
                    self.learned_error = Some(e.to_string());
                    compare = None;
                    self.renderer.set_compare(scene, None, None)?;
                }
                Err(e) => {
                    self.learned_error = Some(e.to_string());
                    settings.learned = None;
                    settings.screen_space = None;
                    compare = None;
                    self.renderer.set_compare(scene, None, None)?;
                    self.renderer.set_learned(scene, None, None)?;
                    self.renderer.set_screen_space(scene, None)?;
                }
            }
        }
        if self.full_reference && compare != Some(CompareMethod::Reference) {
            // Another comparison picked: back to a split at the middle.
            self.full_reference = false;
            self.split = 0.5;
        }
        self.compare = compare;
        if settings.view_mode == ViewMode::Error && compare != Some(CompareMethod::Reference) {
            // Another comparison picked, or the effect switched off.
            settings.view_mode = ViewMode::Lit;
        }
        let width = self.renderer.extent().width;
        self.renderer
            .set_split((self.split * width as f32).round() as u32);
        self.renderer.settings = settings;
        self.last_settings = settings;
        Ok(())
    }

    /// Tessellates egui's shapes and uploads its new textures (freed ones are
    /// freed once this frame retires).
    fn prepare_egui(
        &mut self,
        mut output: egui::FullOutput,
    ) -> anyhow::Result<(Vec<egui::ClippedPrimitive>, f32)> {
        self.egui_winit
            .handle_platform_output(&self.window, output.platform_output);
        let primitives = self
            .egui_ctx
            .tessellate(output.shapes, output.pixels_per_point);
        let mut textures = std::mem::take(&mut output.textures_delta);
        let uploaded = (|| {
            for (id, deltas) in textures.set.drain() {
                for delta in &deltas {
                    self.egui_renderer
                        .set_texture(self.ctx.queue, self.ctx.command_pool, id, delta)
                        .map_err(|e| anyhow::anyhow!("egui texture upload: {e}"))?;
                }
            }
            anyhow::Ok(())
        })();
        self.pending_free.extend(textures.free.drain());
        textures.clear();
        uploaded?;
        Ok((primitives, output.pixels_per_point))
    }

    /// Records the frame: the renderer's passes, the error map's readback,
    /// the blit into the swapchain image, egui on top, the screenshot copy.
    fn record_frame(
        &mut self,
        options: &ViewerOptions,
        image_index: u32,
        primitives: &[egui::ClippedPrimitive],
        pixels_per_point: f32,
        take_screenshot: bool,
    ) -> anyhow::Result<()> {
        let scene = &options.scene;
        let d = self.ctx.device.clone();
        let extent = self.swapchain.extent;
        let cmd = self.sync.cmd;
        let swap_image = self.swapchain.images[image_index as usize];
        let swap_view = self.swapchain.views[image_index as usize];
        unsafe {
            d.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
                .vk("vkResetCommandBuffer")?;
            d.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
                .vk("vkBeginCommandBuffer")?;
        }
        let camera = self.orbit.camera();
        let mut outputs: Vec<&mut dyn OutputPass> = Vec::new();
        let mut error_readback = self
            .error_readback
            .as_mut()
            .filter(|r| !r.recorded)
            .map(|r| {
                r.recorded = true;
                present::ErrorReadback {
                    device: &d,
                    effect: &r.effect,
                    position_id: &r.position_id,
                }
            });
        if let Some(r) = error_readback.as_mut() {
            outputs.push(r);
        }
        let mut blit = present::Blit {
            device: &d,
            image: swap_image,
            viewport: self.viewport,
        };
        let mut overlay = present::Overlay {
            device: &d,
            renderer: &mut self.egui_renderer,
            image: swap_image,
            view: swap_view,
            extent,
            pixels_per_point,
            primitives,
            result: Ok(()),
        };
        outputs.push(&mut blit);
        outputs.push(&mut overlay);
        let mut screenshot = self
            .screenshot_buffer
            .as_ref()
            .filter(|_| take_screenshot)
            .map(|buffer| present::Screenshot {
                device: &d,
                image: swap_image,
                extent,
                buffer,
            });
        if let Some(s) = screenshot.as_mut() {
            outputs.push(s);
        }
        let mut present = present::Present { image: swap_image };
        outputs.push(&mut present);
        self.renderer
            .record_with(cmd, scene, self.playback.time, &camera, &mut outputs)?;
        drop(outputs);
        overlay.result?;
        unsafe { d.end_command_buffer(cmd) }.vk("vkEndCommandBuffer")?;
        Ok(())
    }

    /// Submits the recorded frame and presents it.
    fn submit_and_present(&mut self, image_index: u32) -> anyhow::Result<()> {
        let d = self.ctx.device.clone();
        let cmd = self.sync.cmd;
        let wait = [self.sync.image_available];
        let wait_stages =
            [vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT];
        let signal = [self.swapchain.render_finished[image_index as usize]];
        let cmds = [cmd];
        let submit = vk::SubmitInfo::default()
            .wait_semaphores(&wait)
            .wait_dst_stage_mask(&wait_stages)
            .command_buffers(&cmds)
            .signal_semaphores(&signal);
        unsafe { d.queue_submit(self.ctx.queue, &[submit], self.sync.fence) }
            .vk("vkQueueSubmit")?;
        let swapchains = [self.swapchain.swapchain];
        let indices = [image_index];
        let present = vk::PresentInfoKHR::default()
            .wait_semaphores(&signal)
            .swapchains(&swapchains)
            .image_indices(&indices);
        match unsafe {
            self.swapchain
                .loader
                .queue_present(self.ctx.queue, &present)
        } {
            Ok(false) => {}
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => self.needs_resize = true,
            Err(e) => return Err(e).vk("vkQueuePresentKHR").map_err(Into::into),
        }
        Ok(())
    }

    /// Says how long the first frame with an effect took after the window opened.
    fn report_first_effect_frame(&mut self) {
        if !self.first_learned_seen
            && (self.renderer.settings.learned.is_some()
                || self.renderer.settings.screen_space.is_some())
        {
            self.first_learned_seen = true;
            println!(
                "first frame with the effect after {:.1} s",
                self.opened.elapsed().as_secs_f32()
            );
        }
    }

    /// Waits for the frame and writes the swapchain image's copy as PNG.
    fn save_screenshot(&mut self, options: &ViewerOptions) -> anyhow::Result<()> {
        let d = self.ctx.device.clone();
        let extent = self.swapchain.extent;
        unsafe { d.wait_for_fences(&[self.sync.fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        let path = options.screenshot.as_ref().unwrap();
        let buffer = self.screenshot_buffer.take().unwrap();
        let mut rgba = buffer.read_bytes()?.to_vec();
        if matches!(
            self.swapchain.format,
            vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB
        ) {
            for p in rgba.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        write_rgba8_png(path, extent.width, extent.height, &rgba)
            .with_context(|| format!("saving the screenshot {}", path.display()))?;
        Ok(())
    }
}
