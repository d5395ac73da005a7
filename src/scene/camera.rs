//! The pinhole camera.
//!
//! Right-handed world, +Y up. The camera looks from `position` at `target`;
//! `fov_y_deg` is the full vertical field of view. Pixel (px, py) of a
//! width x height image has its centre at (px + 0.5, py + 0.5); row 0 is the
//! TOP of the image. [`Camera::view`] / [`Camera::proj`] target Vulkan clip
//! space (depth 0..1, NDC y pointing down, so NDC y = -1 is row 0) and agree
//! exactly with [`Camera::primary_ray`].

use glam::{Mat4, Vec3};

/// A pinhole camera (world coordinates, +Y up).
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub target: Vec3,
    pub fov_y_deg: f32,
}

impl Camera {
    /// World-to-view matrix: right-handed look-at from `position` to `target`
    /// with up +Y (the camera looks down -Z in view space, +Y up, +X right).
    /// glam 0.34 has no `Mat4::look_at_rh`; this is
    /// `glam::camera::rh::view::look_at_mat4`, the same matrix.
    pub fn view(&self) -> Mat4 {
        glam::camera::rh::view::look_at_mat4(self.position, self.target, Vec3::Y)
    }

    /// View-to-clip matrix for Vulkan: right-handed perspective, depth 0 at
    /// `near` and 1 at `far`, with Y negated so that world +Y is up on screen
    /// and NDC y = -1 is pixel row 0 (the top). This is
    /// `glam::camera::rh::proj::vulkan::perspective` (glam 0.34 has no
    /// `Mat4::perspective_rh`): the old `perspective_rh` with `y_axis.y` negated.
    pub fn proj(&self, aspect: f32, near: f32, far: f32) -> Mat4 {
        glam::camera::rh::proj::vulkan::perspective(self.fov_y_deg.to_radians(), aspect, near, far)
    }

    /// Orthonormal camera basis `(forward, right, up)` in world space.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let forward = (self.target - self.position).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        (forward, right, up)
    }

    /// Primary ray through the centre of pixel (px, py) (row 0 at the top):
    /// `(origin, unit direction)`. With `t = tan(fov_y / 2)` and
    /// `aspect = width / height`:
    /// `sx = (2 (px + 0.5) / width - 1) t aspect`,
    /// `sy = (1 - 2 (py + 0.5) / height) t`,
    /// `dir = normalize(forward + sx right + sy up)`.
    pub fn primary_ray(&self, px: u32, py: u32, width: u32, height: u32) -> (Vec3, Vec3) {
        let (w, h) = (width.max(1) as f32, height.max(1) as f32);
        let (forward, right, up) = self.basis();
        let t = (self.fov_y_deg.to_radians() * 0.5).tan();
        let sx = (2.0 * (px as f32 + 0.5) / w - 1.0) * t * (w / h);
        let sy = (1.0 - 2.0 * (py as f32 + 0.5) / h) * t;
        (self.position, (forward + sx * right + sy * up).normalize())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_top_row_looks_up() {
        let c = Camera {
            position: Vec3::new(0.0, 0.6, 2.2),
            target: Vec3::new(0.0, 0.4, 0.0),
            fov_y_deg: 40.0,
        };
        let (o, d) = c.primary_ray(50, 50, 101, 101);
        assert_eq!(o, c.position);
        assert!((d - (c.target - c.position).normalize()).length() < 1e-6);
        let (_, top) = c.primary_ray(50, 0, 101, 101);
        let (_, bottom) = c.primary_ray(50, 100, 101, 101);
        assert!(top.y > d.y && bottom.y < d.y);
        let (_, left) = c.primary_ray(0, 50, 101, 101);
        assert!(left.x < 0.0); // looking down -Z: left is -X
    }
}
