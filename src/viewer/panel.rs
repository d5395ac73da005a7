//! The egui side panel (settings, timings, the frame graph) and the split
//! comparison's divider.

use super::*;
use crate::gpu::PassTime;
use crate::render::compare::{is_compare_pass, CompareMethod};
use crate::render::{RenderSettings, ViewMode};
use ash::vk;

/// Logical width of the panel when it is docked at the window's left.
const PANEL_WIDTH: f32 = 300.0;

/// Where the scene goes in a window of `window` pixels at `scale` pixels
/// per point: the x offset and the extent. Windows at least twice the
/// panel's width dock it at the left and frame the scene in the rest;
/// narrower ones float the panel over a full-window scene.
pub fn scene_viewport(window: vk::Extent2D, scale: f32) -> (u32, vk::Extent2D) {
    let panel = (PANEL_WIDTH * scale).ceil() as u32;
    if window.width < 2 * panel {
        return (0, window);
    }
    (
        panel,
        vk::Extent2D {
            width: window.width - panel,
            height: window.height,
        },
    )
}
pub(super) struct PanelState<'a> {
    pub(super) frame_ms: f32,
    pub(super) pass_times: &'a [PassTime],
    pub(super) duration: f32,
    pub(super) frame_count: usize,
    pub(super) device: &'a str,
    pub(super) extent: vk::Extent2D,
    pub(super) triangles: u32,
    pub(super) history: &'a std::collections::VecDeque<(f32, f32)>,
    pub(super) level_counts: Option<([u32; 5], bool)>,
    pub(super) learned_error: Option<&'a str>,
    pub(super) size_error: Option<&'a str>,
    /// The error map view's status (mean FLIP and spp, or what it waits for).
    pub(super) error_map: Option<String>,
    /// "compiling shaders k/n" while the start's effect warms up.
    pub(super) compiling: Option<String>,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn panel(
    ui: &mut egui::Ui,
    s: &PanelState<'_>,
    settings: &mut RenderSettings,
    compare: &mut Option<CompareMethod>,
    playback: &mut Playback,
    orbit: &mut Orbit,
    home: Orbit,
    docked: bool,
) {
    let contents = |ui: &mut egui::Ui| {
        ui.heading("deeplight");
        ui.label("learned light transport on point clouds");
        ui.separator();
        if let Some(text) = &s.compiling {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.colored_label(egui::Color32::LIGHT_BLUE, text);
            });
            ui.label("(the scene is drawn meanwhile; the effect appears when ready)");
        }
        // What the program is for comes first: effect, method, r0.
        learned_controls(ui, s, settings);
        compare_control(ui, settings, compare);
        ui.separator();
        ui.label(format!(
            "{} - {}x{}",
            s.device, s.extent.width, s.extent.height
        ));
        if let Some(err) = s.size_error {
            ui.colored_label(egui::Color32::YELLOW, err);
        }
        ui.label(format!(
            "frame {:.1} ms ({:.0} fps), {} triangles",
            s.frame_ms,
            1000.0 / s.frame_ms.max(1e-3),
            s.triangles
        ));
        frame_graph(ui, s.history);
        ui.separator();
        ui.label("GPU time per pass");
        let total: f64 = s.pass_times.iter().map(|p| p.ms).sum();
        egui::Grid::new("pass times").num_columns(2).show(ui, |ui| {
            for p in s.pass_times {
                ui.label(p.name);
                ui.monospace(format!("{:7.2} ms", p.ms));
                ui.end_row();
            }
            ui.label("total");
            ui.monospace(format!("{total:7.2} ms"));
            ui.end_row();
        });
        ui.separator();
        ui.label(format!("Animation ({} keyframes)", s.frame_count));
        ui.horizontal(|ui| {
            if ui
                .button(if playback.playing { "pause" } else { "play" })
                .clicked()
            {
                playback.playing = !playback.playing;
            }
            ui.add(egui::Slider::new(&mut playback.speed, 0.0..=2.0).text("speed"));
        });
        let duration = s.duration.max(1e-3);
        ui.add(
            egui::Slider::new(&mut playback.time, 0.0..=duration)
                // Test runs step whole keyframes past the end (the clip
                // loops); the slider must not move them back.
                .clamping(egui::SliderClamping::Never)
                .text("time (s)"),
        );
        ui.separator();
        egui::ComboBox::from_label("view")
            .selected_text(settings.view_mode.label())
            .show_ui(ui, |ui| {
                for m in ViewMode::ALL {
                    ui.selectable_value(&mut settings.view_mode, m, m.label());
                }
            });
        if let Some(text) = &s.error_map {
            ui.label(text);
        }
        ui.add(
            egui::Slider::new(&mut settings.exposure, 0.05..=16.0)
                .logarithmic(true)
                .text("exposure"),
        );
        ui.label("Light");
        ui.add(egui::Slider::new(&mut settings.light_gain, 0.0..=10.0).text("intensity x"));
        ui.add(egui::Slider::new(&mut settings.ambient, 0.0..=5.0).text("ambient (AO) W/m²"));
        ui.separator();
        ui.label("Camera: drag to orbit, wheel to zoom");
        if ui.button("reset camera").clicked() {
            *orbit = home;
        }
    };
    if docked {
        // Docked at the left; the scene is framed in the rest of the window.
        egui::Panel::left("deeplight panel")
            .exact_size(PANEL_WIDTH)
            .resizable(false)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, contents);
            });
    } else {
        // A small window: a floating, collapsible panel over the scene.
        egui::Window::new("deeplight")
            .default_pos([8.0, 8.0])
            .default_width(250.0)
            .frame(egui::Frame::window(&ui.ctx().global_style()).multiply_with_opacity(0.85))
            .show(ui.ctx(), contents);
    }
}

/// Effect, method, the Poisson radius r0 (log slider) and the point counts
/// it gives per level.
pub(super) fn learned_controls(
    ui: &mut egui::Ui,
    s: &PanelState<'_>,
    settings: &mut RenderSettings,
) {
    use crate::core::{Effect, Variant};
    use crate::render::learned::LearnedSettings;
    let previous = settings.learned;
    let mut effect = previous
        .map(|l| l.effect)
        .or(settings.screen_space.map(|s| s.0));
    let label = |e: Option<Effect>| e.map_or("off", |e| e.name());
    egui::ComboBox::from_label("effect")
        .selected_text(label(effect))
        .show_ui(ui, |ui| {
            for e in [None, Some(Effect::Ao), Some(Effect::Gi), Some(Effect::Sss)] {
                ui.selectable_value(&mut effect, e, label(e));
            }
        });
    let mut l = previous.unwrap_or(LearnedSettings {
        effect: Effect::Ao,
        variant: Variant::Ours,
        r0: LearnedSettings::DEFAULT_R0,
        samples: LearnedSettings::DEFAULT_SAMPLES,
        sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
        sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
    });
    let Some(e) = effect else {
        settings.learned = None;
        settings.screen_space = None;
        if let Some(err) = s.learned_error {
            ui.colored_label(egui::Color32::LIGHT_RED, err);
        }
        return;
    };
    l.effect = e;
    use crate::render::screen_space::SsQuality;
    // None: the screen-space baseline.
    let mut method = if settings.screen_space.is_some() {
        None
    } else {
        Some(l.variant)
    };
    let method_label = |m: Option<Variant>| m.map_or("screen space", |v| v.name());
    egui::ComboBox::from_label("method")
        .selected_text(method_label(method))
        .show_ui(ui, |ui| {
            for m in [
                Some(Variant::Ours),
                Some(Variant::TwoDOnly),
                Some(Variant::ThreeDOnly),
                None,
            ] {
                ui.selectable_value(&mut method, m, method_label(m));
            }
        });
    let Some(variant) = method else {
        let mut quality = settings.screen_space.map_or(SsQuality::Paper, |s| s.1);
        egui::ComboBox::from_label("quality")
            .selected_text(quality.name())
            .show_ui(ui, |ui| {
                for q in [SsQuality::Paper, SsQuality::Fast] {
                    ui.selectable_value(&mut quality, q, q.name());
                }
            });
        settings.learned = None;
        settings.screen_space = Some((e, quality));
        if let Some(err) = s.learned_error {
            ui.colored_label(egui::Color32::LIGHT_RED, err);
        }
        return;
    };
    l.variant = variant;
    settings.screen_space = None;
    let (lo, hi) = LearnedSettings::R0_RANGE;
    ui.add(
        egui::Slider::new(&mut l.r0, lo..=hi)
            .logarithmic(true)
            .fixed_decimals(4)
            .text("Poisson radius r0"),
    );
    // More sets: the mean of that many learned paths (fewer blotches, that
    // many times the learned passes' time); a change rebuilds the passes.
    ui.add(
        egui::Slider::new(
            &mut l.sample_sets,
            1..=crate::core::sample_sets::MAX_SAMPLE_SETS,
        )
        .text("sample sets"),
    );
    if let Some((c, unfinished)) = s.level_counts {
        ui.label(format!(
            "points: {} samples -> L0 {} / L1 {} / L2 {} / L3 {}",
            c[0], c[1], c[2], c[3], c[4]
        ));
        if unfinished {
            ui.colored_label(egui::Color32::YELLOW, "a Poisson level hit the round limit");
        }
    }
    if let Some(err) = s.learned_error {
        ui.colored_label(egui::Color32::LIGHT_RED, err);
    }
    settings.learned = Some(l);
}

/// "compare with": a second method right of a draggable divider.
pub(super) fn compare_control(
    ui: &mut egui::Ui,
    settings: &RenderSettings,
    compare: &mut Option<CompareMethod>,
) {
    use crate::core::Variant;
    use crate::render::screen_space::SsQuality;
    if settings.learned.is_none() && settings.screen_space.is_none() {
        return;
    }
    let quality = settings.screen_space.map_or(SsQuality::Paper, |s| s.1);
    let label = |m: Option<CompareMethod>| m.map_or("none", |m| m.label());
    egui::ComboBox::from_label("compare with")
        .selected_text(label(*compare))
        .show_ui(ui, |ui| {
            for m in [
                None,
                Some(CompareMethod::Learned(Variant::Ours)),
                Some(CompareMethod::Learned(Variant::TwoDOnly)),
                Some(CompareMethod::Learned(Variant::ThreeDOnly)),
                Some(CompareMethod::ScreenSpace(quality)),
                Some(CompareMethod::Off),
                Some(CompareMethod::Reference),
            ] {
                ui.selectable_value(compare, m, label(m));
            }
        });
}

/// The label of the first method of a comparison.
pub(super) fn first_label(settings: &RenderSettings) -> &'static str {
    match (settings.learned, settings.screen_space) {
        (Some(l), _) => l.variant.name(),
        (None, Some(_)) => "ss",
        (None, None) => "effect off",
    }
}

/// The split comparison's divider over the scene: drag it; each side is
/// labelled with its method and the GPU time of its own passes.
pub(super) fn divider(
    ui: &mut egui::Ui,
    s: &PanelState<'_>,
    scene: egui::Rect,
    split: &mut f32,
    settings: &RenderSettings,
    second_label: &str,
    draggable: bool,
) {
    let x = scene.left() + scene.width() * *split;
    if draggable {
        let handle = egui::Rect::from_center_size(
            egui::pos2(x, scene.center().y),
            egui::vec2(14.0, scene.height()),
        );
        let response = ui
            .interact(
                handle,
                egui::Id::new("compare divider"),
                egui::Sense::drag(),
            )
            .on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
        if response.dragged() {
            *split = ((x + response.drag_delta().x - scene.left()) / scene.width().max(1.0))
                .clamp(0.02, 0.98);
        }
    }
    let x = scene.left() + scene.width() * *split;
    let painter = ui.painter_at(scene);
    if draggable {
        painter.line_segment(
            [egui::pos2(x, scene.top()), egui::pos2(x, scene.bottom())],
            egui::Stroke::new(2.0, egui::Color32::WHITE),
        );
    }
    // Shared passes (shadow maps, g-buffer, composite) are in neither sum.
    let shared = ["shadow maps", "g-buffer", "composite"];
    let first: f64 = s
        .pass_times
        .iter()
        .filter(|p| !is_compare_pass(p) && !shared.contains(&p.name))
        .map(|p| p.ms)
        .sum();
    let second: f64 = s
        .pass_times
        .iter()
        .filter(|p| is_compare_pass(p))
        .map(|p| p.ms)
        .sum();
    let font = egui::FontId::proportional(15.0);
    let tag = |pos: egui::Pos2, align: egui::Align2, text: String| {
        let galley = painter.layout_no_wrap(text, font.clone(), egui::Color32::WHITE);
        let rect = align.anchor_size(pos, galley.size()).expand(4.0);
        painter.rect_filled(rect, 3.0, egui::Color32::from_black_alpha(160));
        painter.galley(
            rect.min + egui::vec2(4.0, 4.0),
            galley,
            egui::Color32::WHITE,
        );
    };
    if draggable {
        tag(
            egui::pos2(x - 8.0, scene.top() + 8.0),
            egui::Align2::RIGHT_TOP,
            format!("{}  {first:.1} ms", first_label(settings)),
        );
    }
    // The reference's time is the CPU's (not a GPU pass): its spp instead.
    let second = if second_label.contains("reference") {
        second_label.to_string()
    } else {
        format!("{second_label}  {second:.1} ms")
    };
    tag(
        egui::pos2(x + 8.0, scene.top() + 8.0),
        egui::Align2::LEFT_TOP,
        second,
    );
}

/// CPU frame time and GPU total of the recent frames, as two lines.
pub(super) fn frame_graph(ui: &mut egui::Ui, history: &std::collections::VecDeque<(f32, f32)>) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(240.0, 48.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_black_alpha(90));
    let max = history.iter().map(|h| h.0.max(h.1)).fold(1.0f32, f32::max);
    let n = GRAPH_FRAMES.max(2) as f32 - 1.0;
    for (k, colour) in [
        (0usize, egui::Color32::LIGHT_GRAY),
        (1, egui::Color32::LIGHT_GREEN),
    ] {
        let points: Vec<egui::Pos2> = history
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let v = if k == 0 { h.0 } else { h.1 };
                egui::pos2(
                    rect.left() + rect.width() * i as f32 / n,
                    rect.bottom() - rect.height() * (v / max).clamp(0.0, 1.0),
                )
            })
            .collect();
        if points.len() > 1 {
            painter.add(egui::Shape::line(points, egui::Stroke::new(1.0, colour)));
        }
    }
    painter.text(
        rect.left_top() + egui::vec2(4.0, 2.0),
        egui::Align2::LEFT_TOP,
        format!("frame (grey) / GPU (green), max {max:.1} ms"),
        egui::FontId::monospace(9.0),
        egui::Color32::WHITE,
    );
}
