//! CPU ports of the screen-space passes: the parity oracle of
//! tests/gpu_screen_space.rs. Each function follows its shader line by line
//! (shaders-glsl/ss_*.comp, common/screen_space.glsl) in f32, on G-buffer
//! arrays read back from the GPU and the frame's uniforms; SSGI and SSSS
//! take the GPU's direct-light buffer as their input (the shadow-map
//! lighting is lighting.glsl's, shared with the composite, and not ported).
//! Output: RGBA per pixel, row 0 at the top, like the effect buffer.

use super::{SsQuality, SssProfile, GAUSSIANS};
use crate::render::uniforms::{FrameUniforms, ID_NONE, ID_OBJECT};
use glam::{IVec2, Mat4, Vec2, Vec3, Vec4};
use rayon::prelude::*;
use std::f32::consts::PI;

/// The G-buffer of one frame on the host.
#[derive(Debug, Clone)]
pub struct GBufferData {
    pub width: u32,
    pub height: u32,
    /// World position (xyz) and id (w: 0 none, 1 object, 2 ground).
    pub position: Vec<Vec4>,
    /// The stored (unnormalised) camera-facing normal.
    pub normal: Vec<Vec3>,
}

impl GBufferData {
    /// From the read-back images: position RGBA32F, normal RGBA16F (raw
    /// half-float bits).
    pub fn from_readback(width: u32, height: u32, position: &[f32], normal_f16: &[u16]) -> Self {
        let n = (width * height) as usize;
        assert!(position.len() >= 4 * n && normal_f16.len() >= 4 * n);
        GBufferData {
            width,
            height,
            position: (0..n)
                .map(|i| Vec4::from_slice(&position[4 * i..4 * i + 4]))
                .collect(),
            normal: (0..n)
                .map(|i| {
                    Vec3::new(
                        f16_to_f32(normal_f16[4 * i]),
                        f16_to_f32(normal_f16[4 * i + 1]),
                        f16_to_f32(normal_f16[4 * i + 2]),
                    )
                })
                .collect(),
        }
    }

    fn index(&self, q: IVec2) -> usize {
        q.y as usize * self.width as usize + q.x as usize
    }
}

pub use crate::util::f16_to_f32;

/// screen_space.glsl's view helpers.
struct View {
    vp: Mat4,
    size: IVec2,
    camera: Vec3,
}

impl View {
    fn new(u: &FrameUniforms) -> View {
        View {
            vp: u.view_proj,
            size: IVec2::new(u.counts.z as i32, u.counts.w as i32),
            camera: u.camera_position.truncate(),
        }
    }

    fn inside(&self, q: IVec2) -> bool {
        q.x >= 0 && q.y >= 0 && q.x < self.size.x && q.y < self.size.y
    }

    fn clip(&self, p: Vec3) -> Vec4 {
        self.vp * p.extend(1.0)
    }

    fn to_pixel(&self, c: Vec4) -> Vec2 {
        let ndc = Vec2::new(c.x, c.y) / c.w;
        (ndc * 0.5 + 0.5) * self.size.as_vec2()
    }

    fn pixel_of(&self, c: Vec4) -> Option<IVec2> {
        if c.w.is_nan() || c.w <= 0.0 {
            return None;
        }
        let f = self.to_pixel(c);
        let s = self.size.as_vec2();
        if !(f.x >= 0.0 && f.y >= 0.0 && f.x < s.x && f.y < s.y) {
            return None;
        }
        Some(IVec2::new(f.x.floor() as i32, f.y.floor() as i32))
    }

    fn view_depth(&self, p: Vec3) -> f32 {
        let m = &self.vp;
        m.x_axis.w * p.x + m.y_axis.w * p.y + m.z_axis.w * p.z + m.w_axis.w
    }

    fn pixels_per_unit(&self) -> f32 {
        let m = &self.vp;
        let row1 = Vec3::new(m.x_axis.y, m.y_axis.y, m.z_axis.y);
        0.5 * self.size.y as f32 * row1.length()
    }
}

fn id_of(p: Vec4) -> u32 {
    (p.w + 0.5) as u32
}

/// screen_space.glsl `ss_hash`: lowbias32, the hash that also ranks the
/// points (hash.glsl, [`crate::points::rank`]).
pub fn hash(x: u32) -> u32 {
    crate::points::rank(x)
}

/// screen_space.glsl `ss_hash01`.
pub fn hash01(q: IVec2, salt: u32) -> f32 {
    let h = hash((q.x as u32).wrapping_add(hash((q.y as u32).wrapping_add(hash(salt)))));
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// screen_space.glsl `ss_tap_offset`.
pub fn tap_offset(k: u32, count: u32, stride: f32) -> i32 {
    let centre = (count - 1) as f32 * 0.5;
    (stride * (k as f32 - centre) + 0.5).floor() as i32
}

fn per_pixel(width: u32, height: u32, f: impl Fn(IVec2) -> Vec4 + Sync) -> Vec<Vec4> {
    (0..width * height)
        .into_par_iter()
        .map(|i| f(IVec2::new((i % width) as i32, (i / width) as i32)))
        .collect()
}

/// [`per_pixel`] over the g-buffer's surface pixels: `f(pixel, position,
/// unit normal)`; pixels without a surface get 0.
fn per_surface_pixel(g: &GBufferData, f: impl Fn(IVec2, Vec3, Vec3) -> Vec4 + Sync) -> Vec<Vec4> {
    per_pixel(g.width, g.height, |pixel| {
        let pos = g.position[g.index(pixel)];
        if id_of(pos) == ID_NONE {
            return Vec4::ZERO;
        }
        f(pixel, pos.truncate(), g.normal[g.index(pixel)].normalize())
    })
}

/// ss_ao.comp's slice integral (GTAO).
fn arc(h: f32, gamma: f32) -> f32 {
    0.25 * (-(2.0 * h - gamma).cos() + gamma.cos() + 2.0 * h * gamma.sin())
}

/// ss_ao.comp: horizon-based AO in screen-space slices with the AO radius
/// `radius` (world units).
pub fn ssao(g: &GBufferData, u: &FrameUniforms, radius: f32, quality: SsQuality) -> Vec<Vec4> {
    let view_info = View::new(u);
    let params = quality.ssao();
    let steps = params.steps.max(1);
    let slices = (params.directions / 2).max(1);
    let m = &view_info.vp;
    let screen_x = Vec3::new(m.x_axis.x, m.y_axis.x, m.z_axis.x).normalize();
    let screen_y = Vec3::new(m.x_axis.y, m.y_axis.y, m.z_axis.y).normalize();
    let size = view_info.size.as_vec2();
    per_surface_pixel(g, |pixel, p, n| {
        let view = (view_info.camera - p).normalize();
        let r = radius;
        let r2 = r * r;
        let min_d2 = r2 * 1e-8;
        let radius_px = r * view_info.pixels_per_unit() / view_info.view_depth(p);
        let centre = pixel.as_vec2() + 0.5;
        let rotation = hash01(pixel, 0);
        let jitter = hash01(pixel, 1);
        let (mut visible, mut open) = (0.0f32, 0.0f32);
        for i in 0..slices {
            let phi = PI * (i as f32 + rotation) / slices as f32;
            let dir = Vec2::new(phi.cos(), phi.sin());
            let e = dir.x * screen_x + dir.y * screen_y;
            let u = (e - view * e.dot(view)).normalize();
            let axis = view.cross(u);
            let n_p = n - axis * n.dot(axis);
            let len = n_p.length();
            if len < 1e-4 {
                continue;
            }
            let gamma = n_p.dot(u).atan2(n_p.dot(view));
            let mut slice = 0.0f32;
            for side in 0..2 {
                let sign = if side == 0 { 1.0 } else { -1.0 };
                let mut sin_e = 0.0f32;
                for j in 0..steps {
                    let t = radius_px * (j as f32 + jitter) / steps as f32;
                    let f = centre + (sign * t) * dir;
                    if !(f.x >= 0.0 && f.y >= 0.0 && f.x < size.x && f.y < size.y) {
                        break;
                    }
                    let q = IVec2::new(f.x.floor() as i32, f.y.floor() as i32);
                    if q == pixel {
                        continue;
                    }
                    let s = g.position[g.index(q)];
                    if id_of(s) == ID_NONE {
                        continue;
                    }
                    let v = s.truncate() - p;
                    let d2 = v.dot(v);
                    if d2 > r2 || d2 < min_d2 {
                        continue;
                    }
                    sin_e = sin_e.max(v.dot(n) / d2.sqrt());
                }
                let elevation = (sin_e / len).min(1.0).asin();
                let mut h = if side == 0 {
                    (gamma + 0.5 * PI - elevation).max(0.0)
                } else {
                    (gamma - 0.5 * PI + elevation).min(0.0)
                };
                if elevation == 0.0 {
                    h = if side == 0 {
                        gamma + 0.5 * PI
                    } else {
                        gamma - 0.5 * PI
                    };
                }
                slice += arc(h, gamma);
            }
            visible += len * slice;
            open += len * (arc(gamma + 0.5 * PI, gamma) + arc(gamma - 0.5 * PI, gamma));
        }
        let ao = if open > 0.0 {
            (visible / open).clamp(0.0, 1.0)
        } else {
            1.0
        };
        Vec4::new(ao, ao, ao, 1.0)
    })
}

/// ss_gi.comp: one-bounce indirect irradiance (W/m²) from `direct`, the
/// outgoing direct radiance per pixel (the GPU's direct-light buffer).
pub fn ssgi(g: &GBufferData, u: &FrameUniforms, direct: &[Vec4], quality: SsQuality) -> Vec<Vec4> {
    let view = View::new(u);
    let params = quality.ssgi();
    let grid = params.grid | 1;
    let stride = params.stride;
    let vis_steps = params.visibility_steps;
    let ppu = view.pixels_per_unit();
    let segment_visible = |p: Vec3, v: Vec3| -> bool {
        for k in 1..=vis_steps {
            let x = p + v * (k as f32 / (vis_steps + 1) as f32);
            let c = view.clip(x);
            let Some(q) = view.pixel_of(c) else { continue };
            let gp = g.position[g.index(q)];
            if id_of(gp) == ID_NONE {
                continue;
            }
            let tolerance = 2.0 * c.w / ppu;
            if view.view_depth(gp.truncate()) < c.w - tolerance {
                return false;
            }
        }
        true
    };
    per_surface_pixel(g, |pixel, p, n| {
        let footprint = stride * stride;
        let mut e = Vec3::ZERO;
        for ky in 0..grid {
            let oy = tap_offset(ky, grid, stride);
            for kx in 0..grid {
                let ox = tap_offset(kx, grid, stride);
                if ox == 0 && oy == 0 {
                    continue;
                }
                let q = pixel + IVec2::new(ox, oy);
                if !view.inside(q) {
                    continue;
                }
                let qi = g.index(q);
                let sp = g.position[qi];
                if id_of(sp) == ID_NONE {
                    continue;
                }
                let radiance = direct[qi].truncate();
                if radiance.max_element() <= 0.0 {
                    continue;
                }
                let y = sp.truncate();
                let v = y - p;
                let d2 = v.dot(v);
                if d2 <= 1e-12 {
                    continue;
                }
                let w = v / d2.sqrt();
                let cos_x = n.dot(w);
                if cos_x <= 0.0 {
                    continue;
                }
                let ny = g.normal[qi].normalize();
                let cos_y = -ny.dot(w);
                if cos_y <= 0.0 {
                    continue;
                }
                let to_y = y - view.camera;
                let dist_cam = to_y.length();
                let depth = view.view_depth(y);
                let side = depth / ppu;
                let cos_view = (ny.dot(to_y).abs() / dist_cam).max(0.1);
                let area = footprint * side * side * (depth / dist_cam) / cos_view;
                if !segment_visible(p, v) {
                    continue;
                }
                e += radiance * (cos_x * cos_y * area / (d2 + area / PI));
            }
        }
        e.extend(1.0)
    })
}

/// ss_sss.comp, both directions: L_sss (W/(m² sr)) on object pixels from
/// `irradiance`, the irradiance entering the medium per pixel (the GPU's
/// direct-light buffer in SSSS mode).
pub fn ssss(
    g: &GBufferData,
    u: &FrameUniforms,
    irradiance: &[Vec4],
    profile: &SssProfile,
    quality: SsQuality,
) -> Vec<Vec4> {
    let view = View::new(u);
    let params = quality.ssss();
    let taps = params.taps | 1;
    let stride = params.stride;
    let inv = profile.inv_two_var();
    let weights = profile.weight;
    // One direction: per-Gaussian normalised sums of `value(q, g)`.
    let filter = |pixel: IVec2, axis: IVec2, value: &dyn Fn(usize, usize) -> Vec3| {
        let p = g.position[g.index(pixel)].truncate();
        let mut num = [Vec3::ZERO; GAUSSIANS];
        let mut den = [Vec3::ZERO; GAUSSIANS];
        for k in 0..taps {
            let q = pixel + axis * tap_offset(k, taps, stride);
            if !view.inside(q) {
                continue;
            }
            let qi = g.index(q);
            let sp = g.position[qi];
            if id_of(sp) != ID_OBJECT {
                continue;
            }
            let v = sp.truncate() - p;
            let d2 = v.dot(v);
            for gi in 0..GAUSSIANS {
                let w = (-d2 * inv[gi]).exp();
                num[gi] += w * value(qi, gi);
                den[gi] += w;
            }
        }
        std::array::from_fn::<Vec3, GAUSSIANS, _>(|gi| num[gi] / den[gi])
    };
    let horizontal: Vec<[Vec3; GAUSSIANS]> = (0..g.width * g.height)
        .into_par_iter()
        .map(|i| {
            let pixel = IVec2::new((i % g.width) as i32, (i / g.width) as i32);
            if id_of(g.position[i as usize]) != ID_OBJECT {
                return [Vec3::ZERO; GAUSSIANS];
            }
            filter(pixel, IVec2::X, &|qi, _| irradiance[qi].truncate())
        })
        .collect();
    per_pixel(g.width, g.height, |pixel| {
        let pos = g.position[g.index(pixel)];
        let id = id_of(pos);
        if id != ID_OBJECT {
            return Vec4::new(0.0, 0.0, 0.0, if id == ID_NONE { 0.0 } else { 1.0 });
        }
        let v = filter(pixel, IVec2::Y, &|qi, gi| horizontal[qi][gi]);
        let mut l = Vec3::ZERO;
        for gi in 0..GAUSSIANS {
            l += weights[gi] * v[gi];
        }
        (l / PI).extend(1.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_floats_convert_exactly() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xbc00), -1.0);
        assert_eq!(f16_to_f32(0x3800), 0.5);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert!(f16_to_f32(0x7c00).is_infinite());
        assert_eq!(f16_to_f32(0x8000).to_bits(), 0x8000_0000);
    }

    #[test]
    fn tap_patterns_cover_the_window_without_repeats() {
        for q in SsQuality::ALL {
            let p = q.ssgi();
            let offsets: Vec<i32> = (0..p.grid)
                .map(|k| tap_offset(k, p.grid, p.stride))
                .collect();
            assert!(offsets.windows(2).all(|w| w[1] > w[0]));
            assert_eq!(offsets[(p.grid / 2) as usize], 0);
            assert_eq!(offsets[0], -offsets[p.grid as usize - 1]);
            assert!((p.window() - 54.0).abs() < 1e-4);
            let s = q.ssss();
            assert!((s.window() - 54.0).abs() < 1e-4);
        }
        assert_eq!(SsQuality::Paper.ssgi().samples() + 1, 2025);
    }
}
