//! Point-cloud operators, CPU reference versions (the GPU passes are tested
//! against them): area-uniform surface samples, the stable priority of a
//! sample, radius neighbour search over a hash of the occupied grid cells,
//! Poisson-disk subsampling, the nested level hierarchy, the per-point
//! kernel density and the point-based occlusion AO networks take as an
//! input. docs/point-cloud.md describes the algorithms.

pub mod density;
pub mod grid;
pub mod hierarchy;
pub mod occlusion;
pub mod poisson;
pub mod surface;

pub use density::{kde_density, kde_density_per_pair};
pub use grid::HashGrid;
pub use hierarchy::{Level, PointHierarchy};
pub use poisson::{poisson_disk, poisson_disk_rounds};
pub use surface::{sample_surface, SurfaceSample};

pub use crate::core::{GROUND_PATCH, LEGACY_GROUND_PATCH};

/// The fixed pseudo-random priority of sample `id`: a bijective 32-bit hash
/// (lowbias32 by Chris Wellons), so no two ids share a rank. Lower ranks are
/// chosen first by the Poisson-disk sampler; because the rank depends only on
/// the id, the same samples win frame after frame as the surface moves.
pub fn rank(id: u32) -> u32 {
    let mut x = id;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_is_a_bijection_on_a_range() {
        let mut seen: Vec<u32> = (0..100_000).map(rank).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 100_000);
    }
}
