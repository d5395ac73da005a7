//! The estimators: AO, direct light (next-event estimation), the GI path
//! and the SSS random walk. See docs/ground-truth.md for the definitions.

use glam::{DVec3, Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

use super::accel::Part;
use super::light::{EnvSampler, TraceLight};
use super::sampling::{cosine_hemisphere, item_seed, uniform_sphere, Rng, Sampler2D};
use super::sss::fresnel_dielectric;
use super::{
    TraceParams, TraceScene, TraceStats, MAX_PATH_VERTICES, MAX_WALK_EVENTS, RR_MAX_SURVIVAL,
    RR_START,
};

// Tags that give each estimator its own random stream for the same index.
const TAG_AO: u64 = 1;
const TAG_DIRECT: u64 = 2;
const TAG_INDIRECT: u64 = 3;
const TAG_SSS: u64 = 4;
const TAG_RADIANCE: u64 = 5;
const TAG_EXPOSURE: u64 = 6;

/// A shading point: position, geometric normal and shading normal, both
/// unit and turned to the side the query comes from (for a ray hit: the
/// side of the ray's origin; for a query point: its normal).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Surf {
    pub p: Vec3,
    pub ng: Vec3,
    pub ns: Vec3,
    pub part: Part,
}

/// `d` mirrored at the plane of `n` if it points below it: directions
/// sampled about a shading normal stay on the geometric side they were
/// meant for (used on the medium boundary, where the side decides whether
/// a ray is inside or outside).
#[inline]
fn into_hemisphere(d: Vec3, n: Vec3) -> Vec3 {
    let dn = d.dot(n);
    if dn < 0.0 {
        (d - 2.0 * dn * n).normalize_or(n)
    } else {
        d
    }
}

/// One point or pixel of a query: the query's parameters and the item's
/// index, which with an estimator's tag keys the item's random stream.
#[derive(Clone, Copy)]
pub(crate) struct Item<'a> {
    params: &'a TraceParams<'a>,
    index: u64,
}

impl<'a> TraceParams<'a> {
    /// Item `index` (point or pixel) of this query.
    pub(crate) fn item(&'a self, index: u64) -> Item<'a> {
        Item {
            params: self,
            index,
        }
    }
}

impl Item<'_> {
    /// The item's generator and 2D sampler for the estimator `tag`.
    fn stream(&self, tag: u64) -> (Rng, Sampler2D) {
        let s = item_seed(self.params.seed, self.index, tag);
        (Rng::from_seed(s), Sampler2D::new(self.params.sampler, s))
    }

    fn spp(&self) -> u32 {
        self.params.spp
    }
}

impl TraceScene {
    /// Origin of a ray leaving `p` along `d`: offset along the geometric
    /// normal towards the side `d` goes to.
    #[inline]
    fn offset(&self, s: &Surf, d: Vec3) -> Vec3 {
        if s.ng.dot(d) >= 0.0 {
            s.p + s.ng * self.eps
        } else {
            s.p - s.ng * self.eps
        }
    }

    fn albedo(&self, part: Part) -> Vec3 {
        match part {
            Part::Object => self.object_albedo,
            Part::Ground => self.ground_albedo,
        }
    }

    /// Closest hit of a ray, as a shading point facing the ray's origin.
    #[inline]
    pub(crate) fn trace(&self, o: Vec3, d: Vec3, c: &mut TraceStats) -> Option<Surf> {
        c.rays += 1;
        let hit = self.accel.closest(o, d, f32::INFINITY, false)?;
        let (p, ng, ns) = self.accel.surface(&hit);
        let ng = if ng.dot(d) > 0.0 { -ng } else { ng };
        let ns = if ns.dot(d) > 0.0 { -ns } else { ns };
        Some(Surf {
            p,
            ng,
            ns,
            part: self.accel.part(hit.tri),
        })
    }

    // ---------------------------------------------------------------- AO

    pub(crate) fn ao_at(&self, s: &Surf, radius: f32, item: Item, c: &mut TraceStats) -> f32 {
        let (mut rng, sampler) = item.stream(TAG_AO);
        let mut open = 0u32;
        for k in 0..item.spp() {
            let d = cosine_hemisphere(s.ns, sampler.get(k, &mut rng));
            c.shadow_rays += 1;
            if !self.accel.occluded(self.offset(s, d), d, radius) {
                open += 1;
            }
        }
        open as f32 / item.spp() as f32
    }

    /// 1 if one of `rays` cosine-distributed rays from `s` leaves the scene
    /// (no hit at any distance), else 0: whether any camera outside the
    /// geometry could see the point. Stops at the first ray that escapes.
    pub(crate) fn exposed_at(&self, s: &Surf, rays: u32, item: Item, c: &mut TraceStats) -> f32 {
        let (mut rng, _) = item.stream(TAG_EXPOSURE);
        for _ in 0..rays {
            let d = cosine_hemisphere(s.ns, rng.next_2d());
            c.shadow_rays += 1;
            if !self.accel.occluded(self.offset(s, d), d, f32::INFINITY) {
                return 1.0;
            }
        }
        0.0
    }

    // ------------------------------------------------------ direct light

    /// One-sample estimate of the direct irradiance at `s` (W/m^2); with
    /// `fresnel` each incident direction is weighted by the medium's
    /// transmittance into the object, `1 - F(cos, ior)`.
    pub(crate) fn nee(&self, s: &Surf, rng: &mut Rng, fresnel: bool, c: &mut TraceStats) -> Vec3 {
        match &self.light {
            TraceLight::None => Vec3::ZERO,
            TraceLight::Point {
                position,
                intensity,
            } => self.point_light(s, *position, *intensity, fresnel, c),
            TraceLight::Env(env) => {
                let pick = rng.next_f32();
                let u = rng.next_2d();
                let d = if pick < 0.5 {
                    match env.sample(u) {
                        Some((d, _)) => d,
                        None => return Vec3::ZERO,
                    }
                } else {
                    cosine_hemisphere(s.ns, u)
                };
                self.env_term(env, s, d, 0.5, 0.5, fresnel, c)
            }
            TraceLight::UniformIrradiance(e) => {
                if fresnel {
                    *e * (1.0 - self.medium.map_or(0.0, |m| m.fbar_ext))
                } else {
                    *e
                }
            }
        }
    }

    fn transmit(&self, cos: f32, fresnel: bool) -> f32 {
        match (&self.medium, fresnel) {
            (Some(m), true) => m.t_ext(cos),
            _ => 1.0,
        }
    }

    fn point_light(
        &self,
        s: &Surf,
        position: Vec3,
        intensity: Vec3,
        fresnel: bool,
        c: &mut TraceStats,
    ) -> Vec3 {
        let to = position - s.p;
        let d2 = to.length_squared();
        if d2.is_nan() || d2 <= 1e-24 || intensity.max_element() <= 0.0 {
            return Vec3::ZERO;
        }
        let dist = d2.sqrt();
        let w = to / dist;
        let cos = s.ns.dot(w);
        if cos <= 0.0 {
            return Vec3::ZERO;
        }
        c.shadow_rays += 1;
        if self
            .accel
            .occluded(self.offset(s, w), w, (dist - 2.0 * self.eps).max(0.0))
        {
            return Vec3::ZERO;
        }
        intensity * (cos * self.transmit(cos, fresnel) / d2)
    }

    /// MIS term of direction `d` for the env map: `L cos T V / (c_env p_env + c_cos p_cos)`,
    /// where `c_*` are the (expected) numbers of samples of each strategy.
    #[allow(clippy::too_many_arguments)]
    fn env_term(
        &self,
        env: &EnvSampler,
        s: &Surf,
        d: Vec3,
        c_env: f32,
        c_cos: f32,
        fresnel: bool,
        c: &mut TraceStats,
    ) -> Vec3 {
        let cos = s.ns.dot(d);
        if cos <= 0.0 {
            return Vec3::ZERO;
        }
        let pdf = c_env * env.pdf(d) + c_cos * cos * FRAC_1_PI;
        if !pdf.is_finite() || pdf <= 0.0 {
            return Vec3::ZERO;
        }
        let l = env.radiance(d);
        if l.max_element() <= 0.0 {
            return Vec3::ZERO;
        }
        c.shadow_rays += 1;
        if self.accel.occluded(self.offset(s, d), d, f32::INFINITY) {
            return Vec3::ZERO;
        }
        l * (cos * self.transmit(cos, fresnel) / pdf)
    }

    pub(crate) fn direct_at(&self, s: &Surf, item: Item, c: &mut TraceStats) -> Vec3 {
        let (mut rng, sampler) = item.stream(TAG_DIRECT);
        match &self.light {
            TraceLight::Env(env) => {
                // Deterministic mixture: ceil(n/2) map samples, floor(n/2)
                // cosine samples, balance heuristic (multi-sample MIS).
                let n = item.spp();
                let (n_env, n_cos) = (n.div_ceil(2), n / 2);
                let mut sum = Vec3::ZERO;
                for k in 0..n {
                    let u = sampler.get(k / 2, &mut rng);
                    let d = if k % 2 == 0 {
                        match env.sample(u) {
                            Some((d, _)) => d,
                            None => continue,
                        }
                    } else {
                        cosine_hemisphere(s.ns, u)
                    };
                    sum += self.env_term(env, s, d, n_env as f32, n_cos as f32, false, c);
                }
                sum
            }
            // Point light and the uniform light are exact with one sample.
            _ => self.nee(s, &mut rng, false, c),
        }
    }

    // ------------------------------------------------------ GI and paths

    /// E_indirect at `s`: `pi * L_i(w)` for cosine-distributed `w`, where
    /// `L_i` is the radiance leaving the first hit (reflected or through
    /// the medium); escaping rays give 0.
    pub(crate) fn indirect_at(&self, s: &Surf, item: Item, c: &mut TraceStats) -> Vec3 {
        let (mut rng, sampler) = item.stream(TAG_INDIRECT);
        let mut sum = Vec3::ZERO;
        // On the medium's boundary a direction may not enter the medium
        // (light does so only through the walk's transmission).
        let boundary = s.part == Part::Object && self.medium.is_some();
        for k in 0..item.spp() {
            let mut d = cosine_hemisphere(s.ns, sampler.get(k, &mut rng));
            if boundary {
                d = into_hemisphere(d, s.ng);
            }
            if let Some(hit) = self.trace(self.offset(s, d), d, c) {
                sum += self.path(hit, None, &mut rng, c);
            }
        }
        sum * (PI / item.spp() as f32)
    }

    /// L_sss at an object point: the mean of `spp` paths that start with a
    /// walk into the medium at `s`.
    pub(crate) fn sss_at(&self, s: &Surf, item: Item, c: &mut TraceStats) -> Vec3 {
        self.path_mean(s, item, TAG_SSS, false, c)
    }

    /// Outgoing radiance of a camera-visible point (the radiance image).
    pub(crate) fn radiance_at(&self, s: &Surf, item: Item, c: &mut TraceStats) -> Vec3 {
        self.path_mean(s, item, TAG_RADIANCE, true, c)
    }

    /// The mean of `spp` paths leaving `s`, on the item's stream `tag`;
    /// with `sampled_first` each path's first direction comes from the
    /// item's 2D sampler.
    fn path_mean(
        &self,
        s: &Surf,
        item: Item,
        tag: u64,
        sampled_first: bool,
        c: &mut TraceStats,
    ) -> Vec3 {
        let (mut rng, sampler) = item.stream(tag);
        let mut sum = Vec3::ZERO;
        for k in 0..item.spp() {
            let first = sampled_first.then(|| sampler.get(k, &mut rng));
            sum += self.path(*s, first, &mut rng, c);
        }
        sum / item.spp() as f32
    }

    /// The radiance leaving `s` towards where it was seen from, excluding
    /// emission (there is none): on a diffuse surface
    /// `albedo/pi * (E_direct + E_indirect)`, on the object with a medium
    /// `L_sss`. Iterative: next-event estimation at every vertex, cosine
    /// continuation, escaping rays contribute 0, Russian roulette from
    /// vertex [`RR_START`]. `first` gives the first continuation direction's
    /// 2D sample (low-discrepancy), if any.
    pub(crate) fn path(
        &self,
        mut s: Surf,
        mut first: Option<Vec2>,
        rng: &mut Rng,
        c: &mut TraceStats,
    ) -> Vec3 {
        let mut l = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        for vertex in 1..=MAX_PATH_VERTICES {
            let u_first = first.take();
            let (from, d) = match (s.part, &self.medium) {
                (Part::Object, Some(m)) => {
                    c.walks += 1;
                    let Some((z, w)) = self.walk(&s, rng, c) else {
                        break;
                    };
                    c.walks_exited += 1;
                    beta *= w;
                    // At the point z where the walk meets the boundary:
                    // E_in(z) / pi, E_in the Fresnel-weighted irradiance.
                    l += beta * FRAC_1_PI * self.nee(&z, rng, true, c);
                    let d = into_hemisphere(cosine_hemisphere(z.ns, rng.next_2d()), z.ng);
                    beta *= m.t_ext(d.dot(z.ns));
                    (z, d)
                }
                _ => {
                    let a = self.albedo(s.part);
                    if a.max_element() <= 0.0 {
                        break;
                    }
                    l += beta * a * FRAC_1_PI * self.nee(&s, rng, false, c);
                    beta *= a;
                    let u = u_first.unwrap_or_else(|| rng.next_2d());
                    (s, cosine_hemisphere(s.ns, u))
                }
            };
            if vertex == MAX_PATH_VERTICES {
                c.truncated_paths += 1;
                break;
            }
            if vertex >= RR_START {
                let q = beta.max_element().min(RR_MAX_SURVIVAL);
                if q.is_nan() || q <= 0.0 || rng.next_f32() >= q {
                    break;
                }
                beta /= q;
            }
            match self.trace(self.offset(&from, d), d, c) {
                Some(next) => s = next,
                None => break,
            }
        }
        l
    }

    // ------------------------------------------------------------- SSS

    /// The random walk inside the medium, traced from the point `s` where
    /// the light leaves (adjoint direction), to the boundary point `z`
    /// where it entered. Returns `z` (normals turned outwards) and the
    /// walk's spectral weight, or `None` if the walk was absorbed, killed
    /// by Russian roulette, escaped through a hole or hit the event cap.
    ///
    /// Start: direction into the medium with pdf proportional to
    /// `T_int(cos) cos` about `-ns`; boundary: Fresnel reflection
    /// (specular, TIR included) with probability F, else the walk has found
    /// its entry point. The normalisation `1 - Fbar_int` of the start cancels
    /// the one of the diffuse entry (docs/ground-truth.md).
    pub(crate) fn walk(&self, s: &Surf, rng: &mut Rng, c: &mut TraceStats) -> Option<(Surf, Vec3)> {
        let m = self.medium.as_ref()?;
        let n_in = -s.ns;
        let mut dir = n_in;
        for _ in 0..10_000 {
            let d = cosine_hemisphere(n_in, rng.next_2d());
            if rng.next_f32() < m.t_int(d.dot(n_in)) {
                dir = d;
                break;
            }
        }
        // Into the medium geometrically as well (s.ng points outwards).
        let mut dir = into_hemisphere(dir, -s.ng);
        let mut origin = s.p - s.ng * self.eps;
        // Path-level spectral MIS (the "hero channel" of PBRT-v4): one
        // channel `ch`, chosen uniformly per walk, samples every free flight;
        // `f` is the walk's contribution per channel and `r` the pdf of the
        // same walk had channel j sampled it, both divided by the pdf of
        // `ch`. The weight f / mean(r) is the balance heuristic over the
        // three channels and never exceeds 3 (f64: no overflow).
        let sigma_t = m.sigma_t.as_dvec3();
        let sigma_s = m.sigma_s.as_dvec3();
        let ch = ((rng.next_f32() * 3.0) as usize).min(2);
        let st = sigma_t[ch];
        let mut f = DVec3::ONE;
        let mut r = DVec3::ONE;
        let weight = |f: DVec3, r: DVec3| (f / (r.element_sum() / 3.0)).as_vec3();
        for event in 0..MAX_WALK_EVENTS {
            c.rays += 1;
            let Some(hit) = self.accel.closest(origin, dir, f32::INFINITY, true) else {
                c.hole_escapes += 1;
                return None;
            };
            let t = if st > 0.0 {
                -(1.0 - rng.next_f32() as f64).ln() / st
            } else {
                f64::INFINITY
            };
            if t < hit.t as f64 {
                let tr = (-sigma_t * t).exp();
                let p = st * tr[ch];
                f *= sigma_s * tr / p;
                r *= sigma_t * tr / p;
                origin += dir * t as f32;
                dir = uniform_sphere(rng.next_2d());
            } else {
                let tr = (-sigma_t * hit.t as f64).exp();
                let p = tr[ch];
                f *= tr / p;
                r *= tr / p;
                let (p, ng, ns) = self.accel.surface(&hit);
                let n_out = if ng.dot(dir) >= 0.0 { ng } else { -ng };
                let cos = dir.dot(n_out).clamp(0.0, 1.0);
                if rng.next_f32() < fresnel_dielectric(cos, 1.0 / m.ior) {
                    dir = (dir - 2.0 * cos * n_out).normalize_or(-n_out);
                    origin = p - n_out * self.eps;
                } else {
                    let ns = if ns.dot(n_out) >= 0.0 { ns } else { -ns };
                    let z = Surf {
                        p,
                        ng: n_out,
                        ns,
                        part: Part::Object,
                    };
                    let w = weight(f, r);
                    return w.is_finite().then_some((z, w));
                }
            }
            let w = weight(f, r);
            if !w.is_finite() || w.max_element() <= 0.0 {
                return None;
            }
            if event >= 4 {
                let q = w.max_element().min(1.0);
                if q < 1.0 {
                    if rng.next_f32() >= q {
                        return None;
                    }
                    f /= q as f64;
                }
            }
        }
        c.truncated_walks += 1;
        None
    }
}
