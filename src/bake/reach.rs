//! How far the ground affects GI: the path tracer's indirect irradiance on
//! a scene's object, and on the ground next to it, as the ground square
//! grows. The size beyond which it stops changing is the ground the
//! network has to see (`deeplight bench ground-reach`, docs/training.md).

use crate::points::sample_surface;
use crate::reference::light::TraceLight;
use crate::reference::{SurfacePoint, TraceParams, TraceScene};
use crate::scene::{FrameGeometry, Ground, Scene};
use crate::util::rng::Pcg32;
use glam::Vec3;

#[derive(Debug, Clone, Copy)]
pub struct ReachRow {
    /// Side of the ground square.
    pub size: f32,
    /// Mean E_indirect luminance (W/m²) over the object's points.
    pub object: f64,
    /// The same over ground points within 0.5 of the object's footprint
    /// centre (the contact region a viewer looks at).
    pub ground_near: f64,
}

/// The scene's object at t = 0 under its own light and material, on
/// grounds of side `sizes` (same albedo); the same points and seed for
/// every size, so the differences are not noise between sizes.
pub fn ground_reach(
    scene: &Scene,
    sizes: &[f32],
    points: usize,
    spp: u32,
    seed: u64,
) -> anyhow::Result<Vec<ReachRow>> {
    let geometry = scene.geometry_at(0.0);
    let object = geometry.object.clone();
    let mut queries: Vec<SurfacePoint> = sample_surface(&object, points, seed)
        .into_iter()
        .map(|s| {
            let (position, normal) = s.evaluate(&object);
            SurfacePoint {
                position,
                normal,
                on_object: true,
            }
        })
        .collect();
    let n_object = queries.len();
    let mut r = Pcg32::new(seed, 0x6e4);
    while queries.len() < n_object + points / 2 {
        let p = Vec3::new(r.next_f32() - 0.5, 0.0, r.next_f32() - 0.5);
        if p.length() < 0.5 {
            queries.push(SurfacePoint {
                position: p,
                normal: Vec3::Y,
                on_object: false,
            });
        }
    }
    let lum = |v: &Vec3| (0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z) as f64;
    let mut rows = Vec::new();
    for &size in sizes {
        if !(size.is_finite() && size > 0.0) {
            anyhow::bail!("ground size {size}: must be a positive number");
        }
        let ground = Ground {
            size,
            albedo: scene.ground.albedo,
        };
        let frame = FrameGeometry {
            object: object.clone(),
            ground: ground.mesh(),
        };
        let trace = TraceScene::new(
            &frame,
            &scene.material,
            &ground,
            TraceLight::from_light(&scene.light),
        )?;
        let e = trace.indirect(&queries, &TraceParams::new(spp, seed))?;
        let mean = |range: std::ops::Range<usize>| {
            let n = range.len().max(1) as f64;
            e[range].iter().map(lum).sum::<f64>() / n
        };
        rows.push(ReachRow {
            size,
            object: mean(0..n_object),
            ground_near: mean(n_object..queries.len()),
        });
    }
    Ok(rows)
}
