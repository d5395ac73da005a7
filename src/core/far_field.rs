//! The ground's effect beyond the object's reach. Far enough from the
//! object the ground is lit as if it stood alone — unoccluded (AO 1) and
//! with no bounce light (GI 0) — and the network, which sees only ground
//! points there, can only guess at that. The learned methods therefore use
//! the network within `reach` of the object's box, blend to the ground-alone
//! value over the next `band` (smoothstep, so the output stays continuous in
//! the pixel's position), and give that value beyond, without gathering.
//! Only where that value is exact: AO beyond its radius is 1. GI has no
//! such distance — the object's bounce light on the ground falls off
//! slowly (`deeplight bench ground-falloff`: 12-25% of the ground's GI lies
//! more than 1 unit from the object's box in the eval scenes), so a far
//! field of 0 would trade the network's blotches for a bias; GI keeps the
//! network everywhere (docs/learned-shading.md). SSS is 0 on the whole
//! ground already. GPU: shaders-glsl/common/far_field.glsl.

use super::Effect;
use glam::Vec3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarField {
    /// The object's world-space box this frame.
    pub lo: Vec3,
    pub hi: Vec3,
    /// Ground pixels within `reach` of the box are the network's alone.
    pub reach: f32,
    /// Over `[reach, reach + band]` the network blends to `value`.
    pub band: f32,
    /// The ground-alone effect ([`Effect::empty_splat_value`]).
    pub value: f32,
}

impl FarField {
    /// The far field of `effect` around the object's box `bounds`; None
    /// where the effect has no exact one (GI; SSS is 0 on the whole ground
    /// already) or the object has no vertices. `ao_radius`: the scene's AO
    /// radius.
    pub fn new(effect: Effect, ao_radius: f32, bounds: Option<(Vec3, Vec3)>) -> Option<FarField> {
        let (lo, hi) = bounds?;
        match effect {
            // Rays of length ao_radius cannot reach the object from farther;
            // the band hides the seam where the network's value is not
            // exactly 1 at the reach.
            Effect::Ao if ao_radius > 0.0 => Some(FarField {
                lo,
                hi,
                reach: ao_radius,
                band: ao_radius,
                value: effect.empty_splat_value(),
            }),
            _ => None,
        }
    }

    /// The network's weight at ground point `p`: 1 within the reach, 0
    /// beyond reach + band, a smoothstep between (as GLSL's smoothstep).
    pub fn network_weight(&self, p: Vec3) -> f32 {
        let d = (p.clamp(self.lo, self.hi) - p).length();
        let t = ((d - self.reach) / self.band).clamp(0.0, 1.0);
        1.0 - t * t * (3.0 - 2.0 * t)
    }

    /// A ground point's output from the network's `net` value there.
    pub fn apply(&self, p: Vec3, net: f32) -> f32 {
        let w = self.network_weight(p);
        self.value + (net - self.value) * w
    }

    /// The push-constant words: (box min, reach) and (box max, band); a
    /// band of 0 turns the far field off (the shaders test band > 0).
    pub fn push(far: Option<&FarField>) -> ([f32; 4], [f32; 4], f32) {
        match far {
            Some(f) => (
                f.lo.extend(f.reach).to_array(),
                f.hi.extend(f.band).to_array(),
                f.value,
            ),
            None => ([0.0; 4], [0.0; 4], 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(effect: Effect) -> FarField {
        FarField::new(effect, 0.1, Some((Vec3::splat(-0.5), Vec3::splat(0.5)))).unwrap()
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
        assert!(FarField::new(Effect::Gi, 0.1, Some((Vec3::ZERO, Vec3::ONE))).is_none());
        assert!(FarField::new(Effect::Sss, 0.1, Some((Vec3::ZERO, Vec3::ONE))).is_none());
        assert!(FarField::new(Effect::Ao, 0.1, None).is_none());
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
}
