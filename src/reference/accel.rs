//! Ray casting: the object and the ground in one compressed wide BVH
//! (`obvhs::cwbvh`, an 8-wide BVH built with PLOC and traversed 4 nodes at
//! a time with SIMD), closest-hit and any-hit queries, and the hit record
//! (position, geometric and interpolated shading normal, which surface).

use glam::{Vec3, Vec3A};
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh;
use obvhs::cwbvh::CwBvh;
use obvhs::ploc::PlocBuilder;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use super::ReferenceError;
use crate::scene::TriMesh;

/// Which surface a triangle belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    Object,
    Ground,
}

/// A triangle in intersection form, stored in BVH order.
#[derive(Clone, Copy)]
struct RtTri {
    v0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
    /// Original index (object triangles first, then the ground's).
    index: u32,
}

/// Closest hit of a ray.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    /// Triangle index: object triangles first, then ground triangles.
    pub tri: u32,
    /// Barycentric coordinates of v1 and v2.
    pub u: f32,
    pub v: f32,
}

/// The scene's triangles and their BVH.
pub struct Accel {
    bvh: CwBvh,
    /// Triangles in BVH order, in BVH space (world x `scale`).
    tris: Vec<RtTri>,
    /// World-to-BVH-space scale, a power of two (exact). obvhs' wide-node
    /// test clamps the entry distance to an absolute 1e-4, which would miss
    /// hits closer than that to the origin (a walk step near the medium's
    /// boundary, AO in a crease); in BVH space that is <= 1e-7 world units,
    /// far below the ray epsilon.
    scale: f32,
    positions: Vec<[Vec3; 3]>,
    normals: Vec<[Vec3; 3]>,
    object_tris: u32,
}

/// Möller-Trumbore; returns (t, u, v) or t = inf for a miss. Degenerate
/// triangles never hit.
#[inline(always)]
fn intersect(tri: &RtTri, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> (f32, f32, f32) {
    let p = dir.cross(tri.e2);
    let det = tri.e1.dot(p);
    if det.abs() < 1e-20 {
        return (f32::INFINITY, 0.0, 0.0);
    }
    let inv = 1.0 / det;
    let s = origin - tri.v0;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return (f32::INFINITY, 0.0, 0.0);
    }
    let q = s.cross(tri.e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return (f32::INFINITY, 0.0, 0.0);
    }
    let t = tri.e2.dot(q) * inv;
    if t >= tmin && t <= tmax {
        (t, u, v)
    } else {
        (f32::INFINITY, 0.0, 0.0)
    }
}

fn check_mesh(mesh: &TriMesh, name: &str) -> Result<(), ReferenceError> {
    let bad = |m: String| ReferenceError::BadGeometry(format!("{name}: {m}"));
    if mesh.indices.len() % 3 != 0 {
        return Err(bad("index count is not a multiple of 3".into()));
    }
    if mesh.normals.len() != mesh.positions.len() {
        return Err(bad(format!(
            "{} normals for {} positions",
            mesh.normals.len(),
            mesh.positions.len()
        )));
    }
    if let Some(i) = mesh
        .indices
        .iter()
        .find(|&&i| i as usize >= mesh.positions.len())
    {
        return Err(bad(format!(
            "index {i} out of range ({} vertices)",
            mesh.positions.len()
        )));
    }
    if let Some(p) = mesh.positions.iter().find(|p| !p.is_finite()) {
        return Err(bad(format!("non-finite vertex {p}")));
    }
    Ok(())
}

impl Accel {
    /// Builds the BVH over `object` then `ground` triangles; `eps` is the
    /// scene's ray epsilon (world units).
    pub fn new(object: &TriMesh, ground: &TriMesh, eps: f32) -> Result<Accel, ReferenceError> {
        check_mesh(object, "object")?;
        check_mesh(ground, "ground")?;
        let mut positions = Vec::with_capacity(object.triangle_count() + ground.triangle_count());
        let mut normals = Vec::with_capacity(positions.capacity());
        for mesh in [object, ground] {
            for t in mesh.indices.chunks_exact(3) {
                let p = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
                let n = [0, 1, 2].map(|k| {
                    let n = mesh.normals[t[k] as usize];
                    if n.is_finite() {
                        n.normalize_or_zero()
                    } else {
                        Vec3::ZERO
                    }
                });
                positions.push(p);
                normals.push(n);
            }
        }
        // 1e-4 in BVH space <= eps / 100 in world space.
        let scale = (1e-2 / eps.max(1e-30))
            .log2()
            .ceil()
            .clamp(0.0, 60.0)
            .exp2();
        let obvhs_tris: Vec<Triangle> = positions
            .iter()
            .map(|p| Triangle {
                v0: (p[0] * scale).into(),
                v1: (p[1] * scale).into(),
                v2: (p[2] * scale).into(),
            })
            .collect();
        let bvh = if obvhs_tris.is_empty() {
            CwBvh::default()
        } else {
            // obvhs' `build_cwbvh_from_tris` without its debug-build
            // validation (which uses an absolute 1e-5 tolerance, too tight
            // for the scaled coordinates): PLOC, reinsertion, BVH8.
            let config = BvhBuildParams::medium_build();
            let n = obvhs_tris.len();
            let mut bvh2 = PlocBuilder::with_capacity(n).build(
                config.ploc_search_distance,
                &obvhs_tris,
                (0..n as u32).collect(),
                config.sort_precision,
                config.search_depth_threshold,
            );
            ReinsertionOptimizer::default().run(&mut bvh2, config.reinsertion_batch_ratio, None);
            bvh2_to_cwbvh(&bvh2, config.max_prims_per_leaf.clamp(1, 3), true, false)
        };
        let tris = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let p = positions[i as usize].map(|v| v * scale);
                RtTri {
                    v0: p[0].into(),
                    e1: (p[1] - p[0]).into(),
                    e2: (p[2] - p[0]).into(),
                    index: i,
                }
            })
            .collect();
        Ok(Accel {
            bvh,
            tris,
            scale,
            positions,
            normals,
            object_tris: object.triangle_count() as u32,
        })
    }

    pub fn triangle_count(&self) -> usize {
        self.positions.len()
    }

    pub fn part(&self, tri: u32) -> Part {
        if tri < self.object_tris {
            Part::Object
        } else {
            Part::Ground
        }
    }

    /// Closest hit along `origin + t dir`, `t in [0, tmax]`; with
    /// `object_only` the ground is ignored (the walk inside the medium).
    #[inline]
    pub fn closest(&self, origin: Vec3, dir: Vec3, tmax: f32, object_only: bool) -> Option<Hit> {
        if self.tris.is_empty() {
            return None;
        }
        let ray = self.ray(origin, dir, tmax);
        let mut hit = RayHit::none();
        let (mut bu, mut bv) = (0.0f32, 0.0f32);
        let object_tris = self.object_tris;
        let found = self.bvh.ray_traverse(ray, &mut hit, |r, id| {
            let tri = &self.tris[id];
            if object_only && tri.index >= object_tris {
                return f32::INFINITY;
            }
            let (t, u, v) = intersect(tri, r.origin, r.direction, r.tmin, r.tmax);
            if t < r.tmax {
                bu = u;
                bv = v;
            }
            t
        });
        if !found {
            return None;
        }
        Some(Hit {
            t: hit.t / self.scale,
            tri: self.tris[hit.primitive_id as usize].index,
            u: bu,
            v: bv,
        })
    }

    /// The BVH's ray for `origin + t dir`, `t in [0, tmax]` (in its scaled
    /// units).
    #[inline]
    fn ray(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Ray {
        Ray::new(
            (origin * self.scale).into(),
            dir.into(),
            0.0,
            tmax * self.scale,
        )
    }

    /// Whether anything lies on `origin + t dir`, `t in [0, tmax]`.
    #[inline]
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmax: f32) -> bool {
        if self.tris.is_empty() || tmax <= 0.0 {
            return false;
        }
        let ray = self.ray(origin, dir, tmax);
        !self.bvh.ray_traverse_miss(ray, |r, id| {
            intersect(&self.tris[id], r.origin, r.direction, r.tmin, r.tmax).0
        })
    }

    /// Position, unit geometric normal (counter-clockwise) and interpolated
    /// unit shading normal at a hit. The shading normal falls back to the
    /// geometric one where the vertex normals cancel.
    #[inline]
    pub fn surface(&self, hit: &Hit) -> (Vec3, Vec3, Vec3) {
        let p = &self.positions[hit.tri as usize];
        let n = &self.normals[hit.tri as usize];
        let w = 1.0 - hit.u - hit.v;
        let pos = p[0] * w + p[1] * hit.u + p[2] * hit.v;
        let ng = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or(Vec3::Y);
        let ns = (n[0] * w + n[1] * hit.u + n[2] * hit.v).normalize_or(ng);
        (pos, ng, ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::sampling::{cosine_hemisphere, Rng};

    #[test]
    fn closest_hit_agrees_with_brute_force_even_very_close_to_the_origin() {
        // Rays from vertices of a bumpy closed mesh, offset by the scene's
        // epsilon along one face's normal: where the surface is concave the
        // origin lies just outside a neighbouring face, hit at t ~ 1e-5
        // (obvhs' node test alone would miss those: its 1e-4 entry clamp).
        let mesh = crate::reference::bench::displaced_sphere(3);
        let eps = 1.6e-5;
        let acc = Accel::new(&mesh, &TriMesh::default(), eps).unwrap();
        let mut rng = Rng::from_seed(1);
        let (mut close, mut n) = (0, 0);
        for t in mesh.indices.chunks_exact(3).take(300) {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
            let nrm = (b - a).cross(c - a).normalize();
            for _ in 0..16 {
                let d = cosine_hemisphere(-nrm, rng.next_2d());
                let o = a - nrm * eps;
                let brute = acc
                    .tris
                    .iter()
                    .map(|t| intersect(t, (o * acc.scale).into(), d.into(), 0.0, f32::INFINITY).0)
                    .fold(f32::INFINITY, f32::min)
                    / acc.scale;
                let hit = acc.closest(o, d, f32::INFINITY, false).map(|h| h.t);
                assert_eq!(hit, Some(brute), "o {o} d {d}");
                assert!(acc.occluded(o, d, brute * 1.001));
                close += (brute < 1e-4) as u32;
                n += 1;
            }
        }
        assert!(close > 0 && n > 0);
    }
}
