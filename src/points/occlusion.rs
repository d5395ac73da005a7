//! The point-based occlusion estimate that AO networks take as one more
//! query attribute (`NetConfig::occlusion_radius`): a disk form factor of
//! the raw surface samples within the AO radius, seen from the query.
//!
//! The network's gather sees L0's latent codes, 0.03 apart and 8 channels
//! deep, while contact occlusion is decided by geometry finer than that;
//! this sum over every sample is what it misses (docs/training.md, "Does
//! the raw point cloud hold the AO the network misses?"). Each sample
//! stands for a disk of the same area (the samples are area-uniform over
//! the object and the ground patch). A term is continuous in the query's
//! position: the window (1 - d²/R²)² takes it to 0 at the radius and the
//! receiver's cosine is clamped at 0, not thresholded. The GPU's
//! `net_gather.comp` evaluates the same sum at every pixel (a per-sample
//! sum splatted to the pixels was 8x cheaper and lost most of the gain in
//! the images: docs/training.md).
//!
//! The sum counts overlapping occluders twice. A second attribute
//! (`NetConfig::occlusion_horizon`) takes the highest one instead: a
//! horizon per direction around the normal, as horizon-based screen-space
//! AO does, but over every sample within the radius, seen or not
//! ([`horizon_term`]). On the baked points it predicts AO with 45% less
//! error than the sum (docs/training.md, "AO's horizon input").

use super::HashGrid;
use glam::Vec3;

/// One sample's term: a disk of area `area` at offset `offset` (sample -
/// query, `d2` = |offset|² > 0) with normal `sample_normal`, seen from a
/// receiver with normal `normal`, within `radius`. Two-sided at the sample
/// (either face occludes); zero behind the receiver and beyond the radius.
pub fn form_factor_term(
    offset: Vec3,
    d2: f32,
    normal: Vec3,
    sample_normal: Vec3,
    radius: f32,
    area: f32,
) -> f32 {
    let t = 1.0 - d2 / (radius * radius);
    if d2 <= 0.0 || t <= 0.0 {
        return 0.0;
    }
    // cos at both ends, each over d: one division by d².
    let cos_cos = offset.dot(normal).max(0.0) * offset.dot(sample_normal).abs() / d2;
    area * cos_cos * t * t / (std::f32::consts::PI * d2 + area)
}

/// The attribute the network sees: exp(-F) of the summed form factor F,
/// in (0, 1] like AO itself (1 with nothing in reach).
pub fn occlusion_attribute(form_factor: f32) -> f32 {
    (-form_factor.max(0.0)).exp()
}

/// Azimuth bins of the horizon estimate over the tangent plane.
pub use crate::core::HORIZON_BINS;
/// A sample's share of a bin falls linearly from 1 at the bin's centre to
/// 0 this many bins away: every sample reaches its 3-4 nearest bins, so the
/// estimate is continuous as samples move in azimuth (no bin edges).
const HORIZON_BIN_REACH: f32 = 2.0;
/// The tangent frame's reference axis: skew, so no shipped surface
/// (ground +Y, axis-aligned walls) has its normal along it, where the
/// frame turns fast.
const FRAME_AXIS: Vec3 = Vec3::new(0.267_261_24, 0.534_522_5, 0.801_783_7);

/// A tangent frame (t, b) of unit normal `n`, a continuous function of `n`
/// away from ±[`FRAME_AXIS`].
pub fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    let t = n.cross(FRAME_AXIS);
    // n along the axis (never on a shipped surface): X is then far from n.
    let t = if t.length_squared() > 1e-12 {
        t.normalize()
    } else {
        n.cross(Vec3::X).normalize()
    };
    (t, n.cross(t))
}

/// One sample's part of the horizon estimate: sin² of its elevation above
/// the receiver's tangent plane (the cosine-weighted share of the
/// hemisphere below that horizon), faded by 1 - d²/R² to 0 at the radius,
/// kept in each azimuth bin where it is the highest (weighted by the bin's
/// window). `offset` = sample - query, `d2` = |offset|².
pub fn horizon_term(
    offset: Vec3,
    d2: f32,
    frame: (Vec3, Vec3, Vec3),
    radius: f32,
    bins: &mut [f32; HORIZON_BINS],
) {
    let (n, t, b) = frame;
    let fade = 1.0 - d2 / (radius * radius);
    let h = offset.dot(n);
    if d2 <= 0.0 || fade <= 0.0 || h <= 0.0 {
        return;
    }
    let occluded = h * h / d2 * fade;
    let k = HORIZON_BINS as f32;
    let u = offset.dot(b).atan2(offset.dot(t)) * (k / std::f32::consts::TAU);
    for (c, bin) in bins.iter_mut().enumerate() {
        let dist = ((u - c as f32 + 0.5 * k).rem_euclid(k) - 0.5 * k).abs();
        let w = (1.0 - dist / HORIZON_BIN_REACH).max(0.0);
        *bin = bin.max(w * occluded);
    }
}

/// The horizon attribute: the unoccluded share, 1 - the bins' mean, in
/// [0, 1] (1 with nothing above the tangent plane in reach).
pub fn horizon_attribute(bins: &[f32; HORIZON_BINS]) -> f32 {
    1.0 - bins.iter().sum::<f32>() / HORIZON_BINS as f32
}

/// The area one sample stands for: the sampled area over the samples.
/// None when either is not positive (no samples: no occlusion to sum).
pub fn sample_area(sampled_area: f64, samples: usize) -> Option<f32> {
    let a = sampled_area / samples as f64;
    (samples > 0 && a.is_finite() && a > 0.0).then_some(a as f32)
}

/// The raw samples of one object (and its ground patch) with a grid over
/// them at the AO radius.
pub struct OcclusionField<'a> {
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    /// Per sample: on the ground (flat, normal +Y).
    ground: Vec<bool>,
    grid: HashGrid,
    radius: f32,
    area: f32,
}

impl<'a> OcclusionField<'a> {
    /// `ground[j]`: sample j is on the ground; `radius` (> 0): the AO
    /// radius; `area`: [`sample_area`].
    pub fn new(
        positions: &'a [Vec3],
        normals: &'a [Vec3],
        ground: Vec<bool>,
        radius: f32,
        area: f32,
    ) -> Self {
        assert_eq!(positions.len(), normals.len());
        assert_eq!(positions.len(), ground.len());
        OcclusionField {
            positions,
            normals,
            ground,
            grid: HashGrid::build(positions, radius),
            radius,
            area,
        }
    }

    /// Calls `f(j, offset, d2)` for every sample j within the radius of `x`
    /// (offset = sample - x), the ground's left out for a ground query.
    fn for_each_sample(&self, x: Vec3, ground_query: bool, mut f: impl FnMut(usize, Vec3, f32)) {
        self.grid
            .for_each_within(self.positions, x, self.radius, |j, d2| {
                let j = j as usize;
                if !(ground_query && self.ground[j]) {
                    f(j, self.positions[j] - x, d2);
                }
            });
    }

    /// The summed form factor at `x` with normal `n`. A sample at exactly
    /// `x` (the query's own sample) has no direction and adds nothing; a
    /// query on the ground (`ground_query`) sums the object's samples
    /// only: the ground's lie in its plane and add nothing (exactly 0 on
    /// the baked ground; the renderer's pixels sit within rounding of it,
    /// and skipping them halves the GPU's cost: docs/training.md).
    pub fn form_factor(&self, x: Vec3, n: Vec3, ground_query: bool) -> f32 {
        self.attributes_raw(x, n, ground_query, false).0
    }

    /// [`occlusion_attribute`] at `x`, `n`.
    pub fn attribute(&self, x: Vec3, n: Vec3, ground_query: bool) -> f32 {
        occlusion_attribute(self.form_factor(x, n, ground_query))
    }

    /// [`horizon_attribute`] at `x`, `n` over the same samples as
    /// [`OcclusionField::form_factor`].
    pub fn horizon(&self, x: Vec3, n: Vec3, ground_query: bool) -> f32 {
        self.attributes(x, n, ground_query, true)[1]
    }

    /// The attributes in one pass over the samples, as the network's query
    /// row takes them: [`OcclusionField::attribute`], then (with
    /// `with_horizon`; 1 otherwise) [`OcclusionField::horizon`].
    pub fn attributes(&self, x: Vec3, n: Vec3, ground_query: bool, with_horizon: bool) -> [f32; 2] {
        let (sum, bins) = self.attributes_raw(x, n, ground_query, with_horizon);
        [occlusion_attribute(sum), horizon_attribute(&bins)]
    }

    /// The summed form factor and the horizon bins (all 0 without
    /// `with_horizon`: the horizon's terms cost an atan per sample).
    fn attributes_raw(
        &self,
        x: Vec3,
        n: Vec3,
        ground_query: bool,
        with_horizon: bool,
    ) -> (f32, [f32; HORIZON_BINS]) {
        let (t, b) = if with_horizon {
            tangent_frame(n)
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
        let mut bins = [0.0; HORIZON_BINS];
        let mut sum = 0.0f32;
        self.for_each_sample(x, ground_query, |j, offset, d2| {
            sum += form_factor_term(offset, d2, n, self.normals[j], self.radius, self.area);
            if with_horizon {
                horizon_term(offset, d2, (n, t, b), self.radius, &mut bins);
            }
        });
        (sum, bins)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    /// `n` area-uniform samples on the square [-s/2, s/2]² at height y,
    /// normal +Y, as (positions, normals).
    fn plane(n: usize, s: f32, y: f32, seed: u64) -> (Vec<Vec3>, Vec<Vec3>) {
        let mut r = Pcg32::new(seed, 3);
        let p = (0..n)
            .map(|_| Vec3::new((r.next_f32() - 0.5) * s, y, (r.next_f32() - 0.5) * s))
            .collect();
        (p, vec![Vec3::Y; n])
    }

    #[test]
    fn a_flat_ground_does_not_occlude_itself() {
        let (p, n) = plane(4000, 2.0, 0.0, 1);
        // Summed over every sample (as an object's) and as the ground.
        for (ground, query) in [(false, false), (true, true)] {
            let field = OcclusionField::new(&p, &n, vec![ground; p.len()], 0.1, 4.0 / 4000.0);
            assert_eq!(field.form_factor(Vec3::ZERO, Vec3::Y, query), 0.0);
            assert_eq!(field.attribute(p[17], Vec3::Y, query), 1.0);
        }
    }

    #[test]
    fn a_parallel_disk_above_matches_its_analytic_form_factor() {
        // Receiver at the origin facing +Y; a dense disk of radius a at
        // height h facing down. The windowed sum approaches
        // ∫ cos² w(d) / (π d²) dA over the disk as the samples densify; with
        // h, a well inside the radius, the window is close to 1 and the
        // exact disk form factor a² / (a² + h²) bounds it from above.
        let (a, h, radius) = (0.03f32, 0.02f32, 0.1f32);
        let mut r = Pcg32::new(5, 1);
        let n = 20_000;
        let p: Vec<Vec3> = (0..n)
            .map(|_| {
                let (u, v) = (r.next_f32(), r.next_f32());
                let rr = a * u.sqrt();
                let phi = std::f32::consts::TAU * v;
                Vec3::new(rr * phi.cos(), h, rr * phi.sin())
            })
            .collect();
        let normals = vec![-Vec3::Y; n];
        let area = std::f32::consts::PI * a * a / n as f32;
        let f = OcclusionField::new(&p, &normals, vec![false; n], radius, area).form_factor(
            Vec3::ZERO,
            Vec3::Y,
            true,
        );
        let exact = a * a / (a * a + h * h);
        // The window at d ≤ 0.036 over R = 0.1 is ≥ 0.75.
        assert!(f <= exact * 1.01 && f >= 0.75 * exact, "{f} vs {exact}");
    }

    #[test]
    fn occlusion_grows_with_a_closer_wall_and_fades_to_zero_at_the_radius() {
        // A vertical wall (normal -X) at distance x from a receiver facing +X.
        let wall = |x: f32| {
            let (p, _) = plane(3000, 0.4, 0.0, 2);
            let p: Vec<Vec3> = p.iter().map(|q| Vec3::new(x, q.x, q.z)).collect();
            let n = vec![-Vec3::X; p.len()];
            let area = 0.16 / 3000.0;
            OcclusionField::new(&p, &n, vec![false; 3000], 0.1, area).form_factor(
                Vec3::ZERO,
                Vec3::X,
                false,
            )
        };
        let f: Vec<f32> = [0.02, 0.05, 0.08, 0.0999, 0.1].map(wall).to_vec();
        assert!(f[0] > f[1] && f[1] > f[2] && f[2] > f[3], "{f:?}");
        assert!(f[3] < 1e-6 && f[4] == 0.0, "{f:?}");
    }

    #[test]
    fn a_term_is_continuous_at_the_radius_and_zero_behind_the_receiver() {
        let (n, m, r, a) = (Vec3::Y, -Vec3::Y, 0.1f32, 1e-3f32);
        let near = |d: f32| {
            let o = Vec3::new(0.0, d, 0.0);
            form_factor_term(o, d * d, n, m, r, a)
        };
        assert!(near(0.09999) < near(0.0999) && near(0.0999) < 1e-6);
        assert!(near(0.1) == 0.0 && near(0.2) == 0.0);
        let behind = Vec3::new(0.0, -0.05, 0.0);
        assert_eq!(form_factor_term(behind, 0.0025, n, m, r, a), 0.0);
        assert_eq!(form_factor_term(Vec3::ZERO, 0.0, n, m, r, a), 0.0);
        assert_eq!(occlusion_attribute(0.0), 1.0);
        assert!(occlusion_attribute(f32::INFINITY) == 0.0);
        assert_eq!(sample_area(16.0, 0), None);
        assert_eq!(sample_area(0.0, 10), None);
        assert_eq!(sample_area(16.0, 16_000), Some(1e-3));
    }

    #[test]
    fn a_ground_query_sums_the_object_alone_and_loses_nothing() {
        // Ground samples at y = 0 (+Y) and an object's underside, a
        // 0.2 x 0.2 square at height 0.03 facing down.
        let (mut p, mut n) = plane(5000, 1.0, 0.0, 8);
        let mut ground = vec![true; p.len()];
        let (roof, _) = plane(2000, 0.2, 0.03, 9);
        p.extend(roof);
        n.extend(std::iter::repeat_n(-Vec3::Y, 2000));
        ground.extend(std::iter::repeat_n(false, 2000));
        let all = OcclusionField::new(&p, &n, vec![false; p.len()], 0.1, 1.0 / 5000.0);
        let split = OcclusionField::new(&p, &n, ground, 0.1, 1.0 / 5000.0);
        for x in [-0.02, 0.0, 0.03, 0.2] {
            let q = Vec3::new(x, 0.0, 0.01);
            let (a, b) = (
                all.form_factor(q, Vec3::Y, true),
                split.form_factor(q, Vec3::Y, true),
            );
            assert_eq!(a, b, "at x = {x}");
        }
        assert!(split.form_factor(Vec3::new(0.0, 0.0, 0.01), Vec3::Y, true) > 0.3);
    }

    #[test]
    fn the_horizon_sees_one_wall_once_and_fades_at_the_radius() {
        // A receiver at the origin facing +Y; a vertical wall (normal -X)
        // at distance x, 0.4 wide and tall from the tangent plane up.
        let wall = |x: f32, layers: usize| {
            let mut p = Vec::new();
            for l in 0..layers {
                let (q, _) = plane(3000, 0.4, 0.0, 2 + l as u64);
                p.extend(
                    q.iter()
                        .map(|q| Vec3::new(x + 0.004 * l as f32, q.x.abs(), q.z)),
                );
            }
            let n = vec![-Vec3::X; p.len()];
            let field = OcclusionField::new(&p, &n, vec![false; p.len()], 0.1, 1e-4);
            (
                field.horizon(Vec3::ZERO, Vec3::Y, false),
                field.form_factor(Vec3::ZERO, Vec3::Y, false),
            )
        };
        let h: Vec<f32> = [0.01, 0.03, 0.06, 0.0999, 0.1]
            .map(|x| wall(x, 1).0)
            .to_vec();
        assert!(h[0] < h[1] && h[1] < h[2] && h[2] < h[3], "{h:?}");
        assert!(h[3] > 1.0 - 1e-6 && h[4] == 1.0, "{h:?}");
        // A near wall hides about the azimuths it spans, not the whole sky:
        // the bins within reach of +X see it.
        assert!(h[0] > 0.4 && h[0] < 0.8, "{h:?}");
        // Three walls one behind the other: the sum triples, the horizon
        // barely moves (the nearest wall is the highest).
        let (one, three) = (wall(0.03, 1), wall(0.03, 3));
        assert!(three.1 > 2.0 * one.1, "{one:?} {three:?}");
        assert!((three.0 - one.0).abs() < 0.02, "{one:?} {three:?}");
    }

    #[test]
    fn the_horizon_is_continuous_in_azimuth_and_in_position() {
        // One sample circling the receiver at a fixed elevation: its bin
        // weights vary continuously, so the attribute has no jumps.
        let frame = (Vec3::Y, Vec3::X, -Vec3::Z);
        let at = |phi: f32| {
            let o = Vec3::new(0.05 * phi.cos(), 0.03, -0.05 * phi.sin());
            let mut bins = [0.0; HORIZON_BINS];
            horizon_term(o, o.length_squared(), frame, 0.1, &mut bins);
            horizon_attribute(&bins)
        };
        let steps = 4000;
        let values: Vec<f32> = (0..=steps)
            .map(|i| at(i as f32 / steps as f32 * std::f32::consts::TAU))
            .collect();
        let jump = values
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f32::max);
        assert!(jump < 1e-3, "largest step {jump}");
        assert!(values.iter().all(|v| (0.0..=1.0).contains(v)));
        // Moving the receiver over a bumpy cloud: small moves, small changes.
        let (mut p, n) = plane(4000, 0.6, 0.0, 4);
        for (i, q) in p.iter_mut().enumerate() {
            q.y = 0.03 * ((q.x * 40.0).sin() * (q.z * 37.0).cos()) + 0.001 * (i % 3) as f32;
        }
        let field = OcclusionField::new(&p, &n, vec![false; p.len()], 0.1, 1e-4);
        let mut worst = 0.0f32;
        for i in 0..400 {
            let x = Vec3::new(-0.1 + 0.0005 * i as f32, -0.02, 0.013);
            let (a, b) = (
                field.horizon(x, Vec3::Y, false),
                field.horizon(x + Vec3::X * 1e-5, Vec3::Y, false),
            );
            worst = worst.max((a - b).abs());
        }
        assert!(worst < 5e-3, "a 1e-5 move changed the horizon by {worst}");
    }

    #[test]
    fn the_tangent_frame_is_orthonormal_everywhere() {
        let mut r = Pcg32::new(11, 2);
        for n in [Vec3::Y, -Vec3::Y, Vec3::X, FRAME_AXIS, -FRAME_AXIS]
            .into_iter()
            .chain((0..100).map(|_| {
                Vec3::new(r.next_f32() - 0.5, r.next_f32() - 0.5, r.next_f32() - 0.5).normalize()
            }))
        {
            let (t, b) = tangent_frame(n);
            for (u, v) in [(t, n), (b, n), (t, b)] {
                assert!(
                    u.dot(v).abs() < 1e-5 && (u.length() - 1.0).abs() < 1e-5,
                    "{n}"
                );
            }
        }
    }

    #[test]
    fn one_pass_gives_both_attributes() {
        let (mut p, n) = plane(3000, 0.6, 0.0, 6);
        for q in p.iter_mut().take(1000) {
            q.y = 0.04 + 0.1 * q.x;
        }
        let field = OcclusionField::new(&p, &n, vec![false; p.len()], 0.1, 1e-4);
        let x = Vec3::new(0.01, 0.0, 0.02);
        let [occ, hor] = field.attributes(x, Vec3::Y, false, true);
        assert_eq!(field.attributes(x, Vec3::Y, false, false), [occ, 1.0]);
        assert_eq!(occ, field.attribute(x, Vec3::Y, false));
        assert!(occ < 0.99 && hor < 0.99, "{occ} {hor}");
    }
}
