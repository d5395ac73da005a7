//! Area-uniform surface samples: a triangle id and barycentric coordinates,
//! chosen once (on the rest pose) and re-evaluated on every animated frame,
//! so the points move with the surface instead of being re-drawn.

use crate::scene::TriMesh;
use crate::util::rng::Pcg32;
use glam::Vec3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSample {
    pub triangle: u32,
    /// Weights of the triangle's 2nd and 3rd vertex (the 1st gets 1 - u - v).
    pub u: f32,
    pub v: f32,
}

impl SurfaceSample {
    /// Position and (unit, interpolated vertex) normal on `mesh`.
    pub fn evaluate(&self, mesh: &TriMesh) -> (Vec3, Vec3) {
        let t = self.triangle as usize * 3;
        let [a, b, c] =
            [mesh.indices[t], mesh.indices[t + 1], mesh.indices[t + 2]].map(|i| i as usize);
        let w = 1.0 - self.u - self.v;
        let p = mesh.positions[a] * w + mesh.positions[b] * self.u + mesh.positions[c] * self.v;
        let n = mesh.normals[a] * w + mesh.normals[b] * self.u + mesh.normals[c] * self.v;
        let n = if n.length_squared() > 1e-20 {
            n.normalize()
        } else {
            // Opposite vertex normals cancelled: fall back to the face normal.
            let face = (mesh.positions[b] - mesh.positions[a])
                .cross(mesh.positions[c] - mesh.positions[a]);
            face.try_normalize().unwrap_or(Vec3::Y)
        };
        (p, n)
    }
}

/// `count` samples distributed uniformly by area over `mesh`, deterministic
/// in `seed`. Zero-area triangles are never chosen; a mesh without area
/// gives no samples.
pub fn sample_surface(mesh: &TriMesh, count: usize, seed: u64) -> Vec<SurfaceSample> {
    let mut cdf = Vec::with_capacity(mesh.indices.len() / 3);
    let mut total = 0.0f64;
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize].as_dvec3());
        let area = 0.5 * (b - a).cross(c - a).length();
        total += if area.is_finite() { area } else { 0.0 };
        cdf.push(total);
    }
    if total <= 0.0 {
        return Vec::new();
    }
    let mut rng = Pcg32::new(seed, 0x5eed_5a3f);
    (0..count)
        .map(|_| {
            let x = rng.next_f64() * total;
            let triangle = cdf.partition_point(|&c| c <= x).min(cdf.len() - 1) as u32;
            // Uniform on the triangle (Osada et al.): sqrt warps the first coordinate.
            let r1 = rng.next_f32().sqrt();
            let r2 = rng.next_f32();
            SurfaceSample {
                triangle,
                u: r1 * (1.0 - r2),
                v: r1 * r2,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_triangles(area_ratio: f32) -> TriMesh {
        // Triangle 0: area 0.5; triangle 1: area 0.5 * area_ratio.
        TriMesh {
            positions: vec![
                Vec3::ZERO,
                Vec3::X,
                Vec3::Y,
                Vec3::new(5.0, 0.0, 0.0),
                Vec3::new(5.0 + area_ratio, 0.0, 0.0),
                Vec3::new(5.0, 1.0, 0.0),
            ],
            normals: vec![Vec3::Z; 6],
            indices: vec![0, 1, 2, 3, 4, 5],
        }
    }

    #[test]
    fn samples_follow_area() {
        let mesh = two_triangles(3.0);
        let s = sample_surface(&mesh, 40_000, 1);
        let on_big = s.iter().filter(|s| s.triangle == 1).count() as f64 / s.len() as f64;
        assert!((on_big - 0.75).abs() < 0.01, "{on_big}");
        for x in &s {
            assert!(x.u >= 0.0 && x.v >= 0.0 && x.u + x.v <= 1.0 + 1e-6);
        }
        // Uniform within a triangle: the mean of the barycentrics is 1/3 each.
        let mean_u: f32 = s.iter().map(|x| x.u).sum::<f32>() / s.len() as f32;
        assert!((mean_u - 1.0 / 3.0).abs() < 0.01, "{mean_u}");
    }

    #[test]
    fn deterministic_and_seed_dependent() {
        let mesh = two_triangles(1.0);
        assert_eq!(sample_surface(&mesh, 100, 7), sample_surface(&mesh, 100, 7));
        assert_ne!(sample_surface(&mesh, 100, 7), sample_surface(&mesh, 100, 8));
    }

    #[test]
    fn degenerate_mesh_gives_no_samples_and_no_nan() {
        let mut mesh = two_triangles(1.0);
        for p in &mut mesh.positions {
            p.y = 0.0; // every triangle collapses onto a line
        }
        assert!(sample_surface(&mesh, 10, 1).is_empty());
        let mesh = two_triangles(1.0);
        let s = SurfaceSample {
            triangle: 0,
            u: 0.2,
            v: 0.3,
        };
        let (p, n) = s.evaluate(&mesh);
        assert!((p - Vec3::new(0.2, 0.3, 0.0)).length() < 1e-6);
        assert_eq!(n, Vec3::Z);
    }
}
