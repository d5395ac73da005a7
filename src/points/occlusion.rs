//! The point-based occlusion estimate that AO networks take as one more
//! query attribute (`NetConfig::occlusion_radius`): per surface sample, a
//! disk form factor of the other raw samples within the AO radius, seen
//! from it; at a query, the normal-aware windowed mean of the values of
//! the samples within the splat radius (two sample spacings).
//!
//! The network's gather sees L0's latent codes, 0.03 apart and 8 channels
//! deep, while contact occlusion is decided by geometry finer than that;
//! this sum over every sample is what it misses (docs/training.md, "Does
//! the raw point cloud hold the AO the network misses?"). Each sample
//! stands for a disk of the same area (the samples are area-uniform over
//! the object and the ground patch). A term is continuous in the query's
//! position: the window (1 - d²/R²)² takes it to 0 at the radius and the
//! receiver's cosine is clamped at 0, not thresholded; so is the splat.
//! Summing per sample and splatting costs a pixel about 15 neighbours
//! instead of the 200 within the AO radius (at 20,000 samples), for a fit to
//! the labels within 10% of the per-query sum's (docs/training.md). The
//! GPU's `sample_occlusion.comp` and `net_gather.comp` evaluate the same.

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

/// The area one sample stands for: the sampled area over the samples.
/// None when either is not positive (no samples: no occlusion to sum).
pub fn sample_area(sampled_area: f64, samples: usize) -> Option<f32> {
    let a = sampled_area / samples as f64;
    (samples > 0 && a.is_finite() && a > 0.0).then_some(a as f32)
}

/// The splat radius in sample spacings (√ of a sample's area).
pub const SPLAT_SPACINGS: f32 = 2.0;
/// The weight of the unoccluded value 1 in the splat's mean, against sample
/// weights of at most 1 (1 with no sample in reach, continuous as the last
/// one leaves it).
pub const SPLAT_FALLBACK: f32 = 1e-3;

/// The splat radius for samples that each stand for `area`.
pub fn splat_radius(area: f32) -> f32 {
    SPLAT_SPACINGS * area.sqrt()
}

/// A sample's weight in the splat at squared distance `d2` (> 0) within the
/// splat radius (`rs2` its square): (1 - d2 / rs2)² max(0, n·n_j)².
pub fn splat_weight(d2: f32, rs2: f32, normal: Vec3, sample_normal: Vec3) -> f32 {
    let t = 1.0 - d2 / rs2;
    if d2 <= 0.0 || t <= 0.0 {
        return 0.0;
    }
    let c = normal.dot(sample_normal).max(0.0);
    t * t * c * c
}

/// The raw samples of one object (and its ground patch) with a grid over
/// them at the AO radius.
pub struct OcclusionField<'a> {
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    grid: HashGrid,
    radius: f32,
    area: f32,
}

impl<'a> OcclusionField<'a> {
    /// `radius` (> 0): the AO radius; `area`: [`sample_area`].
    pub fn new(positions: &'a [Vec3], normals: &'a [Vec3], radius: f32, area: f32) -> Self {
        assert_eq!(positions.len(), normals.len());
        OcclusionField {
            positions,
            normals,
            grid: HashGrid::build(positions, radius),
            radius,
            area,
        }
    }

    /// The summed form factor at `x` with normal `n`. A sample at exactly
    /// `x` (the query's own sample) has no direction and adds nothing.
    pub fn form_factor(&self, x: Vec3, n: Vec3) -> f32 {
        let mut sum = 0.0f32;
        self.grid
            .for_each_within(self.positions, x, self.radius, |j, d2| {
                let offset = self.positions[j as usize] - x;
                sum += form_factor_term(
                    offset,
                    d2,
                    n,
                    self.normals[j as usize],
                    self.radius,
                    self.area,
                );
            });
        sum
    }

    /// [`occlusion_attribute`] at `x`, `n`.
    pub fn attribute(&self, x: Vec3, n: Vec3) -> f32 {
        occlusion_attribute(self.form_factor(x, n))
    }

    /// [`Self::attribute`] of every sample at its own position and normal.
    pub fn sample_attributes(&self) -> Vec<f32> {
        use rayon::prelude::*;
        (0..self.positions.len())
            .into_par_iter()
            .map(|j| self.attribute(self.positions[j], self.normals[j]))
            .collect()
    }
}

/// The occlusion input of one object: every sample's attribute and a grid
/// at the splat radius to interpolate them at a query.
pub struct OcclusionInput<'a> {
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    per_sample: Vec<f32>,
    grid: HashGrid,
    splat_radius: f32,
}

impl<'a> OcclusionInput<'a> {
    /// `radius`: the AO radius; `area`: [`sample_area`] (> 0).
    pub fn new(positions: &'a [Vec3], normals: &'a [Vec3], radius: f32, area: f32) -> Self {
        let per_sample = OcclusionField::new(positions, normals, radius, area).sample_attributes();
        let splat_radius = splat_radius(area);
        OcclusionInput {
            positions,
            normals,
            per_sample,
            grid: HashGrid::build(positions, splat_radius),
            splat_radius,
        }
    }

    /// Every sample's attribute (what the GPU's per-sample pass writes).
    pub fn per_sample(&self) -> &[f32] {
        &self.per_sample
    }

    /// The attribute at `x` with normal `n`: the samples' values within the
    /// splat radius by [`splat_weight`], with 1 at [`SPLAT_FALLBACK`]. A
    /// sample at exactly `x` (the query's own) does not count.
    pub fn at(&self, x: Vec3, n: Vec3) -> f32 {
        let rs2 = self.splat_radius * self.splat_radius;
        let (mut sum, mut weight) = (SPLAT_FALLBACK, SPLAT_FALLBACK);
        self.grid
            .for_each_within(self.positions, x, self.splat_radius, |j, d2| {
                let w = splat_weight(d2, rs2, n, self.normals[j as usize]);
                sum += w * self.per_sample[j as usize];
                weight += w;
            });
        sum / weight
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
        let field = OcclusionField::new(&p, &n, 0.1, 4.0 / 4000.0);
        assert_eq!(field.form_factor(Vec3::ZERO, Vec3::Y), 0.0);
        assert_eq!(field.attribute(p[17], Vec3::Y), 1.0);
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
        let f = OcclusionField::new(&p, &normals, radius, area).form_factor(Vec3::ZERO, Vec3::Y);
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
            OcclusionField::new(&p, &n, 0.1, area).form_factor(Vec3::ZERO, Vec3::X)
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
    fn the_splat_interpolates_the_samples_and_is_one_far_from_them() {
        // A ground with a wall standing on it along x = 0 (normal -X, at
        // x = 0 facing the receivers at x < 0).
        let (mut p, mut n) = plane(6000, 1.0, 0.0, 4);
        let (wall, _) = plane(3000, 0.5, 0.0, 6);
        p.extend(wall.iter().map(|q| Vec3::new(0.0, q.x + 0.25, q.z)));
        n.extend(std::iter::repeat_n(-Vec3::X, 3000));
        let area = 1.0 / 6000.0;
        let input = OcclusionInput::new(&p, &n, 0.1, area);
        let ground_at = |x: f32| input.at(Vec3::new(x, 0.0, 0.0), Vec3::Y);
        // Darker towards the wall's foot, 1 beyond the radius.
        let v: Vec<f32> = [-0.01, -0.03, -0.06, -0.2].map(ground_at).to_vec();
        assert!(v[0] < v[1] && v[1] < v[2] && v[2] < v[3], "{v:?}");
        assert!(v[0] < 0.9 && (v[3] - 1.0).abs() < 1e-6, "{v:?}");
        // Nothing in reach: exactly 1; opposite normals do not count.
        assert_eq!(input.at(Vec3::new(5.0, 5.0, 5.0), Vec3::Y), 1.0);
        assert_eq!(input.at(Vec3::new(-0.01, 0.0, 0.0), -Vec3::Y), 1.0);
        // At a sample, its neighbours' values (its own does not count).
        assert!((0.0..=1.0).contains(&input.at(p[3], n[3])));
        assert_eq!(input.per_sample().len(), p.len());
        assert!((splat_radius(area) - 2.0 * area.sqrt()).abs() < 1e-9);
    }
}
