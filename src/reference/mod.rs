//! The ground truth: a deterministic CPU path tracer for ambient occlusion,
//! direct and indirect irradiance and subsurface scattering, per point (the
//! dataset's labels) and per pixel (reference images).
//!
//! Every quantity, its units, estimator and conventions are defined in
//! `docs/ground-truth.md`; this module implements exactly that page.
//!
//! * [`TraceScene`]: one frame's triangles (object + ground) in a BVH, the
//!   materials and the light, ready to trace.
//! * Per point: [`TraceScene::ao`], [`TraceScene::direct`],
//!   [`TraceScene::indirect`], [`TraceScene::sss`] over [`SurfacePoint`]s.
//! * Per pixel: [`render_reference`] / [`render_image`] -> [`Image`].
//!
//! Determinism: each point or pixel draws its random numbers from a
//! generator seeded by `(seed, index, estimator)`, never by thread, so the
//! output is bit-identical whatever the number of threads.

mod accel;
pub mod bench;
mod integrator;
pub mod light;
mod render;
pub mod sampling;
pub mod sss;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use glam::Vec3;
use indicatif::ProgressBar;
use rayon::prelude::*;

pub use accel::Part;
pub use light::{EnvSampler, TraceLight};
pub use render::{render_image, render_reference, Image, RenderSettings};
pub use sampling::SamplerKind;

use crate::scene::{FrameGeometry, Ground, Material, Scene};
use accel::Accel;
use sss::MediumData;

/// Russian roulette starts after this many surface vertices (walks count as one).
pub const RR_START: u32 = 3;
/// Survival probability cap of the Russian roulette.
pub const RR_MAX_SURVIVAL: f32 = 0.95;
/// A path stops (and is counted in [`TraceStats::truncated_paths`]) after
/// this many vertices; with survival <= 0.95 that has probability < 1e-20.
pub const MAX_PATH_VERTICES: u32 = 1024;
/// A walk inside the medium stops (counted in [`TraceStats::truncated_walks`])
/// after this many events (scatterings + boundary hits).
pub const MAX_WALK_EVENTS: u32 = 100_000;
/// Ray origins are offset by `RAY_EPSILON_REL * (1 + max |coordinate|)` of the scene.
pub const RAY_EPSILON_REL: f32 = 1e-5;

/// What the reference computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Effect {
    /// Ambient occlusion (1 = unoccluded), in all three channels.
    Ao,
    /// Indirect irradiance E_indirect (W/m^2).
    Gi,
    /// Radiance that travelled through the medium, W/(m^2 sr).
    Sss,
    /// The full path-traced radiance image, W/(m^2 sr).
    Radiance,
}

impl From<crate::core::Effect> for Effect {
    fn from(e: crate::core::Effect) -> Effect {
        match e {
            crate::core::Effect::Ao => Effect::Ao,
            crate::core::Effect::Gi => Effect::Gi,
            crate::core::Effect::Sss => Effect::Sss,
        }
    }
}

impl Effect {
    pub fn name(self) -> &'static str {
        match self {
            Effect::Ao => "ao",
            Effect::Gi => "gi",
            Effect::Sss => "sss",
            Effect::Radiance => "radiance",
        }
    }
}

impl std::fmt::Display for Effect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Errors of the path tracer (bad input; never a panic).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReferenceError {
    #[error("the number of samples must be at least 1 (got 0)")]
    ZeroSamples,
    #[error("image size {0}x{1}: width and height must be at least 1")]
    EmptyImage(u32, u32),
    #[error("effect {0} needs light, but the scene's light gives none (zero intensity, zero scale or a black map)")]
    NoLight(Effect),
    #[error("effect sss needs an object with a medium ([object.medium] in the scene file)")]
    NoMedium,
    #[error("AO radius must be a finite number > 0 (got {0})")]
    BadRadius(f32),
    #[error("point {index}: {reason}")]
    BadPoint { index: usize, reason: String },
    #[error("material: {0}")]
    BadMaterial(String),
    #[error("geometry: {0}")]
    BadGeometry(String),
    #[error("interrupted")]
    Cancelled,
}

/// A query point of the per-point API.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// World position (on a surface of the scene).
    pub position: Vec3,
    /// Unit normal: it defines the hemisphere of AO and irradiance, and
    /// for SSS the outside of the medium. Rays leave along it, offset by
    /// the scene's epsilon.
    pub normal: Vec3,
    /// On the object (its albedo/medium) rather than the ground.
    pub on_object: bool,
}

/// Sampling parameters of one query.
#[derive(Clone, Copy)]
pub struct TraceParams<'a> {
    /// Samples per point / pixel (AO: rays; direct: light samples; GI and
    /// SSS: paths). Must be >= 1.
    pub spp: u32,
    /// The seed; the same seed gives bit-identical results.
    pub seed: u64,
    /// Pattern of the first two dimensions.
    pub sampler: SamplerKind,
    /// Set from another thread (Ctrl-C) to stop; the query returns
    /// [`ReferenceError::Cancelled`].
    pub cancel: Option<&'a AtomicBool>,
    /// Advanced by one per finished point / pixel.
    pub progress: Option<&'a ProgressBar>,
}

impl TraceParams<'static> {
    /// `spp` samples, seed `seed`, Sobol sampling, no progress, not cancellable.
    pub fn new(spp: u32, seed: u64) -> TraceParams<'static> {
        TraceParams {
            spp,
            seed,
            sampler: SamplerKind::Sobol,
            cancel: None,
            progress: None,
        }
    }
}

impl<'a> TraceParams<'a> {
    pub fn with_sampler(mut self, sampler: SamplerKind) -> Self {
        self.sampler = sampler;
        self
    }
}

/// Counters of what the tracer did (sums over all queries since the last
/// [`TraceScene::reset_stats`]; deterministic like the results).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceStats {
    /// Closest-hit rays (GI/SSS path segments, walk segments, camera rays).
    pub rays: u64,
    /// Any-hit rays (AO rays and shadow rays).
    pub shadow_rays: u64,
    /// Paths stopped at [`MAX_PATH_VERTICES`].
    pub truncated_paths: u64,
    /// Random walks started in the medium.
    pub walks: u64,
    /// Walks that left the medium through its boundary (the rest were
    /// absorbed, killed by Russian roulette, escaped or truncated).
    pub walks_exited: u64,
    /// Walk rays that found no boundary at all: the walk left the medium
    /// through a hole of a non-watertight mesh. The walk stops and
    /// contributes nothing (an energy loss, counted here).
    pub hole_escapes: u64,
    /// Walks stopped at [`MAX_WALK_EVENTS`] (contribute nothing; counted).
    pub truncated_walks: u64,
}

crate::util::fields::add_fields!(fn add for TraceStats {
    rays, shadow_rays, truncated_paths, walks, walks_exited, hole_escapes, truncated_walks,
});

impl std::fmt::Display for TraceStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} rays + {} shadow/AO rays, {} paths truncated",
            self.rays, self.shadow_rays, self.truncated_paths
        )?;
        if self.walks > 0 {
            write!(
                f,
                "; SSS: {} walks, {} exited, {} escaped through holes, {} truncated at {} events",
                self.walks,
                self.walks_exited,
                self.hole_escapes,
                self.truncated_walks,
                MAX_WALK_EVENTS
            )?;
        }
        Ok(())
    }
}

/// One frame of a scene, ready to trace: triangles in a BVH, the object's
/// material, the ground's albedo and the light.
pub struct TraceScene {
    accel: Accel,
    object_albedo: Vec3,
    ground_albedo: Vec3,
    medium: Option<MediumData>,
    light: TraceLight,
    eps: f32,
    stats: Mutex<TraceStats>,
}

fn check_rgb(name: &str, v: Vec3, max: Option<f32>) -> Result<(), ReferenceError> {
    let ok = v.is_finite() && v.min_element() >= 0.0 && max.is_none_or(|m| v.max_element() <= m);
    if ok {
        Ok(())
    } else {
        let range = if max.is_some() { "[0, 1]" } else { ">= 0" };
        Err(ReferenceError::BadMaterial(format!(
            "{name} must be finite and in {range} (got {v})"
        )))
    }
}

impl TraceScene {
    /// A trace scene from one frame's geometry (object and ground meshes),
    /// the object's material, the ground and a light.
    pub fn new(
        geometry: &FrameGeometry,
        material: &Material,
        ground: &Ground,
        light: TraceLight,
    ) -> Result<TraceScene, ReferenceError> {
        check_rgb("object albedo", material.albedo, Some(1.0))?;
        check_rgb("ground albedo", ground.albedo, Some(1.0))?;
        let medium = match material.medium {
            None => None,
            Some(m) => {
                check_rgb("sigma_a", m.sigma_a, None)?;
                check_rgb("sigma_s", m.sigma_s, None)?;
                if !(m.ior.is_finite() && m.ior >= 1.0) {
                    return Err(ReferenceError::BadMaterial(format!(
                        "ior must be finite and >= 1 (got {})",
                        m.ior
                    )));
                }
                Some(MediumData::new(m.sigma_a, m.sigma_s, m.ior))
            }
        };
        let extent = geometry
            .object
            .positions
            .iter()
            .chain(&geometry.ground.positions)
            .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
        let eps = RAY_EPSILON_REL * (1.0 + if extent.is_finite() { extent } else { 0.0 });
        let accel = Accel::new(&geometry.object, &geometry.ground, eps)?;
        Ok(TraceScene {
            accel,
            object_albedo: material.albedo,
            ground_albedo: ground.albedo,
            medium,
            light,
            eps,
            stats: Mutex::new(TraceStats::default()),
        })
    }

    /// The scene at time `t` (seconds) with its own light.
    pub fn from_scene(scene: &Scene, t: f32) -> Result<TraceScene, ReferenceError> {
        TraceScene::new(
            &scene.geometry_at(t),
            &scene.material,
            &scene.ground,
            TraceLight::from_light(&scene.light),
        )
    }

    pub fn light(&self) -> &TraceLight {
        &self.light
    }

    pub fn has_medium(&self) -> bool {
        self.medium.is_some()
    }

    /// Number of triangles (object + ground).
    pub fn triangle_count(&self) -> usize {
        self.accel.triangle_count()
    }

    /// The ray-origin offset (world units).
    pub fn epsilon(&self) -> f32 {
        self.eps
    }

    /// The counters accumulated since creation or the last reset.
    pub fn stats(&self) -> TraceStats {
        *self.stats.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn reset_stats(&self) {
        *self.stats.lock().unwrap_or_else(|e| e.into_inner()) = TraceStats::default();
    }

    /// Whether `effect` can be computed here (a light for gi/sss/radiance, a
    /// medium for sss).
    pub fn check_effect(&self, effect: Effect) -> Result<(), ReferenceError> {
        if effect == Effect::Sss && self.medium.is_none() {
            return Err(ReferenceError::NoMedium);
        }
        if effect != Effect::Ao && !self.light.gives_light() {
            return Err(ReferenceError::NoLight(effect));
        }
        Ok(())
    }

    /// Ambient occlusion at each point (1 = unoccluded) with `params.spp`
    /// cosine-distributed rays of length `radius`.
    pub fn ao(
        &self,
        points: &[SurfacePoint],
        radius: f32,
        params: &TraceParams,
    ) -> Result<Vec<f32>, ReferenceError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(ReferenceError::BadRadius(radius));
        }
        self.per_point(points, params, |s, item, c| self.ao_at(s, radius, item, c))
    }

    /// Per point 1 if one of `rays` cosine-distributed rays of unbounded
    /// length escapes the scene, else 0 (the point is hidden inside the
    /// geometry: no camera sees it, so its label is not a target).
    pub fn exposure(
        &self,
        points: &[SurfacePoint],
        rays: u32,
        params: &TraceParams,
    ) -> Result<Vec<f32>, ReferenceError> {
        self.per_point(points, params, |s, item, c| {
            self.exposed_at(s, rays, item, c)
        })
    }

    /// Direct irradiance E_direct (W/m^2, RGB) at each point.
    pub fn direct(
        &self,
        points: &[SurfacePoint],
        params: &TraceParams,
    ) -> Result<Vec<Vec3>, ReferenceError> {
        self.per_point(points, params, |s, item, c| self.direct_at(s, item, c))
    }

    /// Indirect irradiance E_indirect (W/m^2, RGB) at each point: the GI label.
    pub fn indirect(
        &self,
        points: &[SurfacePoint],
        params: &TraceParams,
    ) -> Result<Vec<Vec3>, ReferenceError> {
        self.check_effect(Effect::Gi)?;
        self.per_point(points, params, |s, item, c| self.indirect_at(s, item, c))
    }

    /// SSS radiance L_sss (W/(m^2 sr), RGB) leaving each point: the SSS
    /// label. Ground points (`on_object == false`) get 0.
    pub fn sss(
        &self,
        points: &[SurfacePoint],
        params: &TraceParams,
    ) -> Result<Vec<Vec3>, ReferenceError> {
        self.check_effect(Effect::Sss)?;
        self.per_point(points, params, |s, item, c| {
            if s.part == Part::Object {
                self.sss_at(s, item, c)
            } else {
                Vec3::ZERO
            }
        })
    }

    /// `f(surface, item, stats)` at each point, in parallel.
    fn per_point<T: Send + Copy + Default>(
        &self,
        points: &[SurfacePoint],
        params: &TraceParams,
        f: impl Fn(&integrator::Surf, integrator::Item, &mut TraceStats) -> T + Sync,
    ) -> Result<Vec<T>, ReferenceError> {
        let surfs = self.point_surfaces(points)?;
        self.par_map(surfs.len(), params, |i, c| {
            f(&surfs[i], params.item(i as u64), c)
        })
    }

    fn point_surfaces(
        &self,
        points: &[SurfacePoint],
    ) -> Result<Vec<integrator::Surf>, ReferenceError> {
        points
            .iter()
            .enumerate()
            .map(|(index, p)| {
                if !p.position.is_finite() {
                    return Err(ReferenceError::BadPoint {
                        index,
                        reason: format!("non-finite position {}", p.position),
                    });
                }
                let n = p.normal.normalize_or_zero();
                if !p.normal.is_finite() || n == Vec3::ZERO {
                    return Err(ReferenceError::BadPoint {
                        index,
                        reason: format!("normal {} is zero or not finite", p.normal),
                    });
                }
                Ok(integrator::Surf {
                    p: p.position,
                    ng: n,
                    ns: n,
                    part: if p.on_object {
                        Part::Object
                    } else {
                        Part::Ground
                    },
                })
            })
            .collect()
    }

    /// Runs `f(i)` for `i in 0..n` in parallel, in chunks; the output order
    /// is the index order and each item's randomness depends on `i` only.
    fn par_map<T: Send + Copy + Default>(
        &self,
        n: usize,
        params: &TraceParams,
        f: impl Fn(usize, &mut TraceStats) -> T + Sync,
    ) -> Result<Vec<T>, ReferenceError> {
        if params.spp == 0 {
            return Err(ReferenceError::ZeroSamples);
        }
        const CHUNK: usize = 16;
        let cancelled = || params.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
        let mut out = vec![T::default(); n];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                if cancelled() {
                    return;
                }
                let mut c = TraceStats::default();
                for (k, o) in chunk.iter_mut().enumerate() {
                    if cancelled() {
                        return;
                    }
                    *o = f(ci * CHUNK + k, &mut c);
                }
                self.stats.lock().unwrap_or_else(|e| e.into_inner()).add(&c);
                if let Some(p) = params.progress {
                    p.inc(chunk.len() as u64);
                }
            });
        if cancelled() {
            return Err(ReferenceError::Cancelled);
        }
        Ok(out)
    }
}
