//! How far the ground affects GI: the path tracer's indirect irradiance on
//! a scene's object, and on the ground next to it, as the ground square
//! grows. The size beyond which it stops changing is the ground the
//! network has to see (`deeplight bench ground-reach`, docs/training.md).

use crate::core::far_field::{bounce_emitters, emitter_irradiance, BouncePoint, Emitter};
use crate::reference::light::TraceLight;
use crate::reference::{SurfacePoint, TraceParams, TraceScene};
use crate::scene::{FrameGeometry, Ground, Scene, TriMesh};
use crate::util::luminance;
use crate::util::rng::Pcg32;
use anyhow::Context as _;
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
    let mut queries = object_points(&object, points, seed);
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
    let lum = |v: &Vec3| luminance(*v) as f64;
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

/// Distance from `p` to the box `(lo, hi)` (0 inside).
pub fn box_distance(p: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    (p.clamp(lo, hi) - p).length()
}

#[derive(Debug, Clone, Copy)]
pub struct FalloffRow {
    /// Distance band `[from, to)` of ground points from the object's box.
    pub from: f32,
    pub to: f32,
    /// Ground points in the band.
    pub points: usize,
    /// Mean E_indirect luminance (W/m²) over them.
    pub mean: f64,
    /// The same from the object's surface as Lambertian emitters of its
    /// path-traced radiosity, without visibility: what one bounce off the
    /// object carries.
    pub traced_radiosity_mean: f64,
    /// The same from the renderer's GI far field ([`BounceGrid`]) on the
    /// path tracer's direct light.
    pub bounce_mean: f64,
    /// Share of the whole ground's indirect light (points are uniform over
    /// the ground, so a sum over points is an integral over area) that lies
    /// at or beyond `to`: the light a far field of 0 from `to` on drops.
    pub share_beyond: f64,
}

/// How GI on the scene's own ground falls off with the distance from the
/// object's box at t = 0: `points` uniform ground points, binned by
/// `edges` (ascending; a last band reaches to the ground's edge). This is
/// what sets `Effect::ground_reach` for GI (docs/learned-shading.md).
pub fn ground_falloff(
    scene: &Scene,
    edges: &[f32],
    points: usize,
    spp: u32,
    seed: u64,
) -> anyhow::Result<Vec<FalloffRow>> {
    let valid = edges.first().is_some_and(|&e| e >= 0.0)
        && edges.iter().all(|e| e.is_finite())
        && edges.windows(2).all(|w| w[0] < w[1]);
    if !valid {
        anyhow::bail!("--edges: give ascending distances from 0 up, e.g. 0,0.1,0.2");
    }
    let geometry = scene.geometry_at(0.0);
    let (lo, hi) = crate::scene::animation::aabb(&geometry.object.positions)
        .context("the scene's object has no vertices")?;
    let half = 0.5 * scene.ground.size;
    let mut r = Pcg32::new(seed, 0xfa11);
    let mut queries = Vec::with_capacity(points);
    while queries.len() < points {
        let p = Vec3::new(
            (2.0 * r.next_f32() - 1.0) * half,
            0.0,
            (2.0 * r.next_f32() - 1.0) * half,
        );
        // Under the object the ground is not what a viewer sees beside it.
        if box_distance(p, lo, hi) > 0.0 {
            queries.push(SurfacePoint {
                position: p,
                normal: Vec3::Y,
                on_object: false,
            });
        }
    }
    let trace = TraceScene::new(
        &geometry,
        &scene.material,
        &scene.ground,
        TraceLight::from_light(&scene.light),
    )?;
    let e = trace.indirect(&queries, &TraceParams::new(spp, seed))?;
    let (traced, bounce, min_d2) = ground_estimates(scene, &geometry, &trace, points, spp, seed)?;
    let estimate = |emitters: &[Emitter]| -> Vec<Vec3> {
        queries
            .iter()
            .map(|q| emitter_irradiance(q.position, q.normal, emitters, min_d2))
            .collect()
    };
    let (est_traced, est_bounce) = (estimate(&traced), estimate(&bounce));
    let lum = |v: &Vec3| luminance(*v) as f64;
    let d: Vec<f32> = queries
        .iter()
        .map(|q| box_distance(q.position, lo, hi))
        .collect();
    let total: f64 = e.iter().map(lum).sum::<f64>().max(1e-30);
    let mut bands: Vec<(f32, f32)> = edges.windows(2).map(|w| (w[0], w[1])).collect();
    bands.push((*edges.last().unwrap(), f32::INFINITY));
    Ok(bands
        .into_iter()
        .map(|(from, to)| {
            let inside: Vec<f64> = (0..queries.len())
                .filter(|&i| d[i] >= from && d[i] < to)
                .map(|i| lum(&e[i]))
                .collect();
            let beyond: f64 = (0..queries.len())
                .filter(|&i| d[i] >= to)
                .map(|i| lum(&e[i]))
                .sum();
            let band_mean = |v: &[Vec3]| -> f64 {
                (0..queries.len())
                    .filter(|&i| d[i] >= from && d[i] < to)
                    .map(|i| lum(&v[i]))
                    .sum::<f64>()
                    / inside.len().max(1) as f64
            };
            FalloffRow {
                from,
                to,
                points: inside.len(),
                mean: inside.iter().sum::<f64>() / inside.len().max(1) as f64,
                traced_radiosity_mean: band_mean(&est_traced),
                bounce_mean: band_mean(&est_bounce),
                share_beyond: beyond / total,
            }
        })
        .collect())
}

/// `count` area-uniform points of the object `mesh` (deterministic in
/// `seed`): the benches' object queries.
fn object_points(mesh: &TriMesh, count: usize, seed: u64) -> Vec<SurfacePoint> {
    crate::points::sample_surface(mesh, count, seed)
        .iter()
        .map(|s| {
            let (position, normal) = s.evaluate(mesh);
            SurfacePoint {
                position,
                normal,
                on_object: true,
            }
        })
        .collect()
}

/// What the object sends onto the ground, two ways, from `count`
/// area-uniform samples of the object and of the ground with the path
/// tracer's light: (1) the object's full radiosity (E_direct + E_indirect
/// traced) as Lambertian emitters; (2) the renderer's GI far field
/// ([`BounceGrid::emitters`]: E_direct traced, the object's indirect light
/// from the ground's first bounce alone).
fn ground_estimates(
    scene: &Scene,
    geometry: &FrameGeometry,
    trace: &TraceScene,
    count: usize,
    spp: u32,
    seed: u64,
) -> anyhow::Result<(Vec<Emitter>, Vec<Emitter>, f32)> {
    let object_area = super::baker::area(&geometry.object) as f32;
    let half = 0.5 * scene.ground.size;
    let mut points = object_points(&geometry.object, count, seed ^ 0xe1);
    let objects = points.len();
    let mut r = Pcg32::new(seed, 0x9d);
    points.extend((0..count).map(|_| SurfacePoint {
        position: Vec3::new(
            (2.0 * r.next_f32() - 1.0) * half,
            0.0,
            (2.0 * r.next_f32() - 1.0) * half,
        ),
        normal: Vec3::Y,
        on_object: false,
    }));
    let params = TraceParams::new(spp, seed ^ 0xe2);
    let direct = trace.direct(&points, &params)?;
    let indirect = trace.indirect(&points[..objects], &params)?;
    let a = object_area / objects.max(1) as f32;
    let traced = points[..objects]
        .iter()
        .zip(direct.iter().zip(&indirect))
        .map(|(p, (ed, ei))| Emitter {
            position: p.position,
            normal: p.normal,
            power: scene.material.albedo * (*ed + *ei) * (a * std::f32::consts::FRAC_1_PI),
        })
        .collect();
    let bounce: Vec<BouncePoint> = points
        .iter()
        .zip(&direct)
        .map(|(p, e)| BouncePoint {
            position: p.position,
            normal: p.normal,
            on_object: p.on_object,
            direct: *e,
            albedo: if p.on_object {
                scene.material.albedo
            } else {
                scene.ground.albedo
            },
        })
        .collect();
    let patch_area = scene.ground.size * scene.ground.size;
    Ok((traced, bounce_emitters(&bounce, object_area, patch_area), a))
}
