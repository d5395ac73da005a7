//! The nested point hierarchy of the encoder-decoder: L0 is a Poisson-disk
//! subset of the surface samples at r0, each further level a Poisson-disk
//! subset of the previous one at a larger radius.

use super::poisson_disk;
use glam::Vec3;

#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Poisson radius of this level.
    pub radius: f32,
    /// Indices into the original samples (ascending); each level's indices
    /// are a subset of the previous level's.
    pub indices: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PointHierarchy {
    pub levels: Vec<Level>,
}

impl PointHierarchy {
    /// Levels at `radii` (increasing). Building stops early once a level has
    /// at most `min_points` points: coarser levels would repeat it.
    pub fn build(
        positions: &[Vec3],
        ids: &[u32],
        radii: &[f32],
        min_points: usize,
    ) -> PointHierarchy {
        let mut levels: Vec<Level> = Vec::new();
        for &radius in radii {
            let indices = match levels.last() {
                None => poisson_disk(positions, ids, radius),
                Some(prev) => {
                    let sub_pos: Vec<Vec3> = prev
                        .indices
                        .iter()
                        .map(|&i| positions[i as usize])
                        .collect();
                    let sub_ids: Vec<u32> = prev.indices.iter().map(|&i| ids[i as usize]).collect();
                    poisson_disk(&sub_pos, &sub_ids, radius)
                        .into_iter()
                        .map(|k| prev.indices[k as usize])
                        .collect()
                }
            };
            let done = indices.len() <= min_points;
            levels.push(Level { radius, indices });
            if done {
                break;
            }
        }
        PointHierarchy { levels }
    }

    pub fn positions(&self, level: usize, positions: &[Vec3]) -> Vec<Vec3> {
        self.levels[level]
            .indices
            .iter()
            .map(|&i| positions[i as usize])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    #[test]
    fn levels_are_nested_and_coarsen() {
        let mut r = Pcg32::new(1, 1);
        let pts: Vec<Vec3> = (0..20_000)
            .map(|_| Vec3::new(r.next_f32() - 0.5, 0.0, r.next_f32() - 0.5))
            .collect();
        let ids: Vec<u32> = (0..pts.len() as u32).collect();
        let h = PointHierarchy::build(&pts, &ids, &[0.01, 0.05, 0.15, 0.5], 2);
        assert_eq!(h.levels.len(), 4);
        for w in h.levels.windows(2) {
            let fine: std::collections::HashSet<_> = w[0].indices.iter().collect();
            assert!(w[1].indices.iter().all(|i| fine.contains(i)), "not nested");
            assert!(w[1].indices.len() < w[0].indices.len());
        }
        for (l, level) in h.levels.iter().enumerate() {
            let p = h.positions(l, &pts);
            for a in 0..p.len() {
                for b in a + 1..p.len().min(a + 200) {
                    assert!(p[a].distance(p[b]) >= level.radius);
                }
            }
        }
        // Early stop once a level is down to a handful of points.
        let h = PointHierarchy::build(&pts, &ids, &[0.01, 0.5, 0.6, 0.7], 10);
        assert_eq!(
            h.levels.len(),
            2,
            "{:?}",
            h.levels.iter().map(|l| l.indices.len()).collect::<Vec<_>>()
        );
    }
}
