//! The ground's effect beyond the object's reach. Far enough from the
//! object the network, which sees only ground points there, can only guess
//! at the ground's value; the learned methods therefore use the network
//! within `reach` of the object's box, blend to the far value over the next
//! `band` (smoothstep, so the output stays continuous in the pixel's
//! position), and give the far value beyond, without gathering.
//! - AO: exactly 1 beyond its radius (the ground is unoccluded there).
//! - GI: the object's light bounced onto the ground ([`BounceGrid`]): the
//!   object's L0 points as Lambertian emitters of their direct light plus
//!   the ground's direct light bounced up onto them, summed without
//!   visibility on a grid over the ground. Its reach is measured from the
//!   object's surface (the nearest object L0 point, kept in the grid), not
//!   its box, which under a long body holds ground far from any surface. Against the path tracer on the
//!   four GI eval scenes it is within 8% from 0.25 beyond the box on
//!   (`deeplight bench ground-falloff`, docs/learned-shading.md).
//! - SSS is 0 on the whole ground already.
//!
//! GPU: shaders-glsl/common/far_field.glsl, far_field_bounce.comp.

use super::Effect;
use glam::{Vec3, Vec4};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarField {
    /// The object's world-space box this frame.
    pub lo: Vec3,
    pub hi: Vec3,
    /// Ground pixels within `reach` of the box are the network's alone.
    pub reach: f32,
    /// Over `[reach, reach + band]` the network blends to `value`.
    pub band: f32,
    /// The ground-alone effect ([`Effect::empty_splat_value`]): the far
    /// value unless `bounce` is set.
    pub value: f32,
    /// GI: the far value is the object's bounce light on this grid.
    pub bounce: Option<BounceGrid>,
}

/// GI's network alone within this distance of the object's surface (the
/// contact region, where the bounce estimate is 11-24% above the path
/// tracer: it has no visibility) ...
pub const GI_REACH: f32 = 0.1;
/// ... blended to the bounce estimate over this band (from 0.1 on it is
/// within 4-12% of the path tracer, from 0.25 on within 0-8%: `deeplight
/// bench ground-falloff`; the reach sweep is in docs/learned-shading.md).
pub const GI_BAND: f32 = 0.15;
/// Texels per side of the bounce grid (4 / 64 = 0.0625 units a texel on
/// the shipped 4 x 4 grounds; the field varies over the distance from the
/// object, which halves over about 0.25 where it is used).
pub const BOUNCE_TEXELS: u32 = 64;

/// Where and how GI's bounce far field is computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BounceGrid {
    /// The grid spans `[-half, half]²` of the ground plane (the ground square).
    pub half: f32,
    /// Texels per side.
    pub texels: u32,
    /// The object's surface area and the sampled ground patch's: each L0
    /// point stands for its part's area over its part's L0 count.
    pub object_area: f32,
    pub patch_area: f32,
}

/// An L0 point as the bounce far field sees it.
#[derive(Debug, Clone, Copy)]
pub struct BouncePoint {
    pub position: Vec3,
    pub normal: Vec3,
    pub on_object: bool,
    /// E_direct (W/m², RGB).
    pub direct: Vec3,
    pub albedo: Vec3,
}

/// A patch of surface seen as a Lambertian emitter.
#[derive(Debug, Clone, Copy)]
pub struct Emitter {
    pub position: Vec3,
    pub normal: Vec3,
    /// Radiance times area, `albedo · E / π · A` (W/sr, RGB).
    pub power: Vec3,
}

/// Irradiance at `x` (normal `n`) from `emitters`, without visibility:
/// `sum power · cos_e · cos_x / max(d², min_d2)`, both cosines clamped at
/// 0. `min_d2`: the area an emitter stands for (a point emitter nearer than
/// its own size is not one). As far_field_bounce.comp's emitter_term.
pub fn emitter_irradiance(x: Vec3, n: Vec3, emitters: &[Emitter], min_d2: f32) -> Vec3 {
    emitters.iter().fold(Vec3::ZERO, |acc, e| {
        let v = x - e.position;
        let len2 = v.length_squared();
        let w = v / len2.max(1e-30).sqrt();
        let c = e.normal.dot(w).max(0.0) * (-n.dot(w)).max(0.0);
        acc + e.power * (c / len2.max(min_d2))
    })
}

/// Area per object point and per ground point: each part's area over its
/// count of `points`.
fn point_areas(points: &[BouncePoint], object_area: f32, patch_area: f32) -> (f32, f32) {
    let objects = points.iter().filter(|p| p.on_object).count();
    let grounds = points.len() - objects;
    (
        object_area / objects.max(1) as f32,
        patch_area / grounds.max(1) as f32,
    )
}

/// The object's points as emitters: `albedo / π · (E_direct + E_up) · A`,
/// where E_up is the ground points' direct light bounced up (the first
/// order of the object's indirect light; docs/learned-shading.md measures
/// what the rest adds). In the order of `points`, ground points skipped;
/// the object's and the ground's areas are shared among their points.
pub fn bounce_emitters(points: &[BouncePoint], object_area: f32, patch_area: f32) -> Vec<Emitter> {
    let (object_a, ground_a) = point_areas(points, object_area, patch_area);
    let ground: Vec<Emitter> = points
        .iter()
        .filter(|p| !p.on_object)
        .map(|g| Emitter {
            position: g.position,
            normal: g.normal,
            power: g.albedo * g.direct * (ground_a * std::f32::consts::FRAC_1_PI),
        })
        .collect();
    points
        .iter()
        .filter(|p| p.on_object)
        .map(|p| {
            let up = emitter_irradiance(p.position, p.normal, &ground, ground_a);
            Emitter {
                position: p.position,
                normal: p.normal,
                power: p.albedo * (p.direct + up) * (object_a * std::f32::consts::FRAC_1_PI),
            }
        })
        .collect()
}

impl BounceGrid {
    /// The L0 points as emitters ([`bounce_emitters`] over this grid's areas).
    pub fn emitters(&self, points: &[BouncePoint]) -> Vec<Emitter> {
        bounce_emitters(points, self.object_area, self.patch_area)
    }

    /// Texel `t`'s centre (row-major: x along a row, z down the rows).
    pub fn texel_centre(&self, t: u32) -> Vec3 {
        let h = 2.0 * self.half / self.texels as f32;
        Vec3::new(
            -self.half + ((t % self.texels) as f32 + 0.5) * h,
            0.0,
            -self.half + ((t / self.texels) as f32 + 0.5) * h,
        )
    }

    /// Every texel's irradiance from the object's emitters (xyz) and its
    /// distance to the nearest object point (w): GI's reach is measured
    /// from the object's surface, so the ground under a long body is not
    /// the network's only because it lies inside the object's box.
    pub fn values(&self, points: &[BouncePoint]) -> Vec<Vec4> {
        let (object_a, _) = point_areas(points, self.object_area, self.patch_area);
        let emitters = self.emitters(points);
        (0..self.texels * self.texels)
            .map(|t| {
                let x = self.texel_centre(t);
                let nearest = emitters
                    .iter()
                    .map(|e| x.distance_squared(e.position))
                    .fold(1e30f32, f32::min)
                    .sqrt();
                emitter_irradiance(x, Vec3::Y, &emitters, object_a).extend(nearest)
            })
            .collect()
    }

    /// Bilinear sample of `values` at ground point `p` (clamped to the
    /// texel centres at the edges), as far_field.glsl's far_grid_bilinear.
    pub fn sample(&self, values: &[Vec4], p: Vec3) -> Vec4 {
        let n = self.texels;
        let h = 2.0 * self.half / n as f32;
        let last = (n - 1) as f32;
        let f = ((glam::Vec2::new(p.x, p.z) + self.half) / h - 0.5)
            .clamp(glam::Vec2::ZERO, glam::Vec2::splat(last));
        let i0 = f.floor().min(glam::Vec2::splat(last));
        let t = f - i0;
        let (x0, z0) = (i0.x as u32, i0.y as u32);
        let (x1, z1) = ((x0 + 1).min(n - 1), (z0 + 1).min(n - 1));
        let at = |x: u32, z: u32| values[(z * n + x) as usize];
        at(x0, z0) * ((1.0 - t.x) * (1.0 - t.y))
            + at(x1, z0) * (t.x * (1.0 - t.y))
            + at(x0, z1) * ((1.0 - t.x) * t.y)
            + at(x1, z1) * (t.x * t.y)
    }
}

impl FarField {
    /// The far field of `effect` around the object's box `bounds`; None
    /// for SSS (0 on the whole ground already) or an object without
    /// vertices. `ao_radius`: the scene's AO radius; `bounce`: where GI's
    /// bounce grid lies (None: GI has no far field).
    pub fn new(
        effect: Effect,
        ao_radius: f32,
        bounds: Option<(Vec3, Vec3)>,
        bounce: Option<BounceGrid>,
    ) -> Option<FarField> {
        let (lo, hi) = bounds?;
        let (reach, band) = Self::reach_and_band(effect, ao_radius)?;
        // GI's far value comes from the bounce grid: without one, none.
        if effect == Effect::Gi && bounce.is_none() {
            return None;
        }
        Some(FarField {
            lo,
            hi,
            reach,
            band,
            value: effect.empty_splat_value(),
            bounce,
        })
    }

    /// How far from the object the network alone shades, and the band over
    /// which it is blended to the far value beyond; None where `effect` has
    /// no far field (SSS: 0 on the whole ground already; AO with a zero
    /// radius).
    pub fn reach_and_band(effect: Effect, ao_radius: f32) -> Option<(f32, f32)> {
        match effect {
            // Rays of length ao_radius cannot reach the object from farther;
            // the band hides the seam where the network's value is not
            // exactly 1 at the reach.
            Effect::Ao if ao_radius > 0.0 => Some((ao_radius, ao_radius)),
            Effect::Gi => Some((GI_REACH, GI_BAND)),
            _ => None,
        }
    }

    /// The network's weight at ground point `p` by its distance from the
    /// object's box (AO): 1 within the reach, 0 beyond reach + band, a
    /// smoothstep between (as GLSL's smoothstep).
    pub fn network_weight(&self, p: Vec3) -> f32 {
        self.weight_at(p.distance(p.clamp(self.lo, self.hi)))
    }

    /// The same at distance `d` (GI: the bounce grid's distance from the
    /// object's surface, [`BounceGrid::sample`]'s `w`).
    pub fn weight_at(&self, d: f32) -> f32 {
        let t = ((d - self.reach) / self.band).clamp(0.0, 1.0);
        1.0 - t * t * (3.0 - 2.0 * t)
    }

    /// A ground point's output from the network's `net` value there, with
    /// the constant far value (AO; GI takes [`BounceGrid::sample`]'s).
    pub fn apply(&self, p: Vec3, net: f32) -> f32 {
        let w = self.network_weight(p);
        self.value + (net - self.value) * w
    }

    /// The push-constant words: (box min, reach), (box max, band), the
    /// constant far value and whether the bounce grid gives it instead; a
    /// band of 0 turns the far field off (the shaders test band > 0).
    pub fn push(far: Option<&FarField>) -> ([f32; 4], [f32; 4], f32, u32) {
        match far {
            Some(f) => (
                f.lo.extend(f.reach).to_array(),
                f.hi.extend(f.band).to_array(),
                f.value,
                f.bounce.is_some() as u32,
            ),
            None => ([0.0; 4], [0.0; 4], 0.0, 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(effect: Effect) -> FarField {
        FarField::new(
            effect,
            0.1,
            Some((Vec3::splat(-0.5), Vec3::splat(0.5))),
            None,
        )
        .unwrap()
    }

    #[test]
    fn the_network_rules_within_reach_and_the_ground_value_beyond() {
        let f = unit_box(Effect::Ao);
        // Inside the box and within the reach: the network's value.
        assert_eq!(f.apply(Vec3::ZERO, 0.3), 0.3);
        assert_eq!(f.apply(Vec3::new(0.59, -0.5, 0.0), 0.3), 0.3);
        // Beyond reach + band: exactly unoccluded.
        assert_eq!(f.apply(Vec3::new(0.71, -0.5, 0.0), 0.3), 1.0);
        // Half way through the band: half of each.
        let mid = f.apply(Vec3::new(0.65, -0.5, 0.0), 0.3);
        assert!((mid - 0.65).abs() < 1e-5, "{mid}");
        assert!(FarField::new(Effect::Gi, 0.1, Some((Vec3::ZERO, Vec3::ONE)), None).is_none());
        let grid = BounceGrid {
            half: 2.0,
            texels: 8,
            object_area: 1.0,
            patch_area: 4.0,
        };
        let gi = FarField::new(Effect::Gi, 0.1, Some((Vec3::ZERO, Vec3::ONE)), Some(grid)).unwrap();
        assert_eq!(
            (gi.reach, gi.band, gi.bounce),
            (GI_REACH, GI_BAND, Some(grid))
        );
        assert!(
            FarField::new(Effect::Sss, 0.1, Some((Vec3::ZERO, Vec3::ONE)), Some(grid)).is_none()
        );
        assert!(FarField::new(Effect::Ao, 0.1, None, None).is_none());
    }

    #[test]
    fn the_weight_is_continuous_and_monotone_in_the_distance() {
        let f = unit_box(Effect::Ao);
        let mut last = 1.0;
        let step = 1e-4;
        for i in 0..3_000 {
            let p = Vec3::new(0.5 + i as f32 * step, 0.0, 0.0);
            let w = f.network_weight(p);
            assert!(w <= last, "weight rose at {p}");
            // smoothstep's slope is at most 1.5 / band.
            assert!(
                last - w <= 1.5 / f.band * step * 1.01 + 1e-6,
                "jump at {p}: {last} -> {w}"
            );
            last = w;
        }
        assert_eq!(last, 0.0);
    }

    #[test]
    fn a_point_emitter_follows_the_inverse_square_and_both_cosines() {
        let down = Emitter {
            position: Vec3::new(0.0, 2.0, 0.0),
            normal: -Vec3::Y,
            power: Vec3::new(1.0, 2.0, 4.0),
        };
        let e = emitter_irradiance(Vec3::ZERO, Vec3::Y, &[down], 1e-6);
        assert!((e - down.power / 4.0).length() < 1e-6, "{e}");
        // 45 degrees off both normals: cos² / d² = 0.5 / 8.
        let x = Vec3::new(2.0, 0.0, 0.0);
        let e = emitter_irradiance(x, Vec3::Y, &[down], 1e-6);
        assert!((e - down.power * (0.5 / 8.0)).length() < 1e-6, "{e}");
        // Facing away, or seen from behind: nothing.
        let up = Emitter {
            normal: Vec3::Y,
            ..down
        };
        assert_eq!(
            emitter_irradiance(Vec3::ZERO, Vec3::Y, &[up], 1e-6),
            Vec3::ZERO
        );
        assert_eq!(
            emitter_irradiance(Vec3::ZERO, -Vec3::Y, &[down], 1e-6),
            Vec3::ZERO
        );
        // Nearer than its own size it is not a point: d² is held at min_d2.
        let near = Emitter {
            position: Vec3::new(0.0, 0.01, 0.0),
            ..down
        };
        let e = emitter_irradiance(Vec3::ZERO, Vec3::Y, &[near], 0.25);
        assert!((e - near.power * 4.0).length() < 1e-5, "{e}");
    }

    /// Under a downward-facing object point a wide, evenly lit ground
    /// gives back albedo · E (a Lambertian plane's radiance ρE/π over the
    /// whole lower hemisphere), and an upward-facing one gets none of it.
    #[test]
    fn the_object_receives_the_grounds_bounce() {
        let (half, step) = (30.0f32, 0.1f32);
        let n = (2.0 * half / step) as i32;
        let albedo = Vec3::new(0.5, 0.25, 1.0);
        let mut points = Vec::new();
        for i in 0..n {
            for j in 0..n {
                points.push(BouncePoint {
                    position: Vec3::new(
                        -half + (i as f32 + 0.5) * step,
                        0.0,
                        -half + (j as f32 + 0.5) * step,
                    ),
                    normal: Vec3::Y,
                    on_object: false,
                    direct: Vec3::splat(2.0),
                    albedo,
                });
            }
        }
        let object = |normal: Vec3| BouncePoint {
            position: Vec3::new(0.03, 0.5, 0.07),
            normal,
            on_object: true,
            direct: Vec3::ZERO,
            albedo: Vec3::ONE,
        };
        points.push(object(-Vec3::Y));
        points.push(object(Vec3::Y));
        let grid = BounceGrid {
            half,
            texels: 4,
            object_area: 2.0,
            patch_area: (2.0 * half).powi(2),
        };
        let e = grid.emitters(&points);
        assert_eq!(e.len(), 2, "object points only");
        // Each texel's w: its distance to the nearest object point.
        let values = grid.values(&points);
        for (t, v) in values.iter().enumerate() {
            let want = grid
                .texel_centre(t as u32)
                .distance(points[points.len() - 1].position);
            assert!((v.w - want).abs() < 1e-4, "texel {t}: {} vs {want}", v.w);
        }
        // power = albedo_object / π · E_up · A_object (A = 2 / 2 points).
        let e_up = e[0].power * std::f32::consts::PI;
        let want = albedo * 2.0;
        assert!(
            ((e_up - want) / want).abs().max_element() < 0.03,
            "{e_up} vs {want}"
        );
        assert_eq!(e[1].power, Vec3::ZERO);
    }

    #[test]
    fn the_grid_is_sampled_bilinearly_and_continuously() {
        let grid = BounceGrid {
            half: 2.0,
            texels: 4,
            object_area: 1.0,
            patch_area: 16.0,
        };
        let values: Vec<Vec4> = (0..16).map(|t| Vec4::splat(t as f32)).collect();
        // At the texel centres: the texel's value.
        for t in 0..16 {
            let c = grid.texel_centre(t);
            assert_eq!(
                grid.sample(&values, c),
                values[t as usize],
                "texel {t} at {c}"
            );
        }
        // Half way between texels 5 and 6 (one row): their mean; between
        // 5 and 9 (one column): theirs.
        let mid = 0.5 * (grid.texel_centre(5) + grid.texel_centre(6));
        assert!((grid.sample(&values, mid).x - 5.5).abs() < 1e-6);
        let mid = 0.5 * (grid.texel_centre(5) + grid.texel_centre(9));
        assert!((grid.sample(&values, mid).x - 7.0).abs() < 1e-6);
        // Beyond the outer centres: the edge value; no jumps anywhere.
        assert_eq!(grid.sample(&values, Vec3::new(-5.0, 0.0, -5.0)).x, 0.0);
        assert_eq!(grid.sample(&values, Vec3::new(5.0, 0.0, 5.0)).x, 15.0);
        let mut last = grid.sample(&values, Vec3::new(-2.0, 0.0, 0.3)).x;
        for i in 1..4000 {
            let v = grid
                .sample(&values, Vec3::new(-2.0 + i as f32 * 1e-3, 0.0, 0.3))
                .x;
            // Slope: one value step per texel (1 unit) at most.
            assert!(
                (v - last).abs() <= 1e-3 + 1e-5,
                "jump at {i}: {last} -> {v}"
            );
            last = v;
        }
    }
}
