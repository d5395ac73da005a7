//! Radius neighbour search over a uniform grid stored as a hash of its
//! occupied cells: memory is proportional to the number of points, never to
//! the volume of the (mostly empty) bounding box.

use glam::{IVec3, Vec3};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::ops::ControlFlow;

/// A multiply-rotate hasher for cell keys (FxHash's mix): the std SipHash
/// was a tenth of a training step, and cell keys need no DoS resistance.
#[derive(Default)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(4) {
            let mut word = [0u8; 4];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u32(u32::from_le_bytes(word));
        }
    }

    fn write_u32(&mut self, i: u32) {
        self.0 = (self.0.rotate_left(5) ^ i as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_i32(&mut self, i: i32) {
        self.write_u32(i as u32);
    }
}

type CellMap = HashMap<IVec3, (u32, u32), BuildHasherDefault<CellHasher>>;

pub struct HashGrid {
    cell_size: f32,
    /// Point indices sorted by cell.
    order: Vec<u32>,
    /// Occupied cell -> range in `order`.
    cells: CellMap,
}

impl HashGrid {
    /// Builds the grid over `positions` with cubic cells of side `cell_size`
    /// (> 0). Non-finite positions are left out of the grid (never found).
    pub fn build(positions: &[Vec3], cell_size: f32) -> HashGrid {
        assert!(
            cell_size > 0.0 && cell_size.is_finite(),
            "cell size {cell_size}"
        );
        let cell_of = |p: Vec3| (p / cell_size).floor().as_ivec3();
        let mut keyed: Vec<(IVec3, u32)> = positions
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .map(|(i, p)| (cell_of(*p), i as u32))
            .collect();
        keyed.sort_unstable_by_key(|(c, i)| (c.x, c.y, c.z, *i));
        let mut cells = CellMap::with_capacity_and_hasher(keyed.len() / 2 + 1, Default::default());
        let mut start = 0usize;
        while start < keyed.len() {
            let cell = keyed[start].0;
            let mut end = start + 1;
            while end < keyed.len() && keyed[end].0 == cell {
                end += 1;
            }
            cells.insert(cell, (start as u32, end as u32));
            start = end;
        }
        HashGrid {
            cell_size,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
            cells,
        }
    }

    pub fn cell_size(&self) -> f32 {
        self.cell_size
    }

    /// Number of occupied cells (what the grid's memory scales with).
    pub fn occupied_cells(&self) -> usize {
        self.cells.len()
    }

    /// Whether some point with |p - query| < radius satisfies `pred`
    /// (stops at the first).
    pub fn any_within(
        &self,
        positions: &[Vec3],
        query: Vec3,
        radius: f32,
        mut pred: impl FnMut(u32) -> bool,
    ) -> bool {
        self.try_each_within(positions, query, radius, |i, _| {
            if pred(i) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .is_break()
    }

    /// Calls `visit(index, distance²)` for every point with |p - query| < radius.
    pub fn for_each_within(
        &self,
        positions: &[Vec3],
        query: Vec3,
        radius: f32,
        mut visit: impl FnMut(u32, f32),
    ) {
        let _ = self.try_each_within(positions, query, radius, |i, d2| {
            visit(i, d2);
            ControlFlow::<()>::Continue(())
        });
    }

    /// Visits the points with |p - query| < radius cell by cell until
    /// `visit` breaks.
    fn try_each_within<B>(
        &self,
        positions: &[Vec3],
        query: Vec3,
        radius: f32,
        mut visit: impl FnMut(u32, f32) -> ControlFlow<B>,
    ) -> ControlFlow<B> {
        if !query.is_finite() || radius <= 0.0 {
            return ControlFlow::Continue(());
        }
        let r2 = radius * radius;
        let lo = ((query - radius) / self.cell_size).floor().as_ivec3();
        let hi = ((query + radius) / self.cell_size).floor().as_ivec3();
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    if let Some(&(s, e)) = self.cells.get(&IVec3::new(x, y, z)) {
                        for &i in &self.order[s as usize..e as usize] {
                            let d2 = positions[i as usize].distance_squared(query);
                            if d2 < r2 {
                                visit(i, d2)?;
                            }
                        }
                    }
                }
            }
        }
        ControlFlow::Continue(())
    }

    /// The indices within `radius` of `query`, ascending.
    pub fn within(&self, positions: &[Vec3], query: Vec3, radius: f32) -> Vec<u32> {
        let mut out = Vec::new();
        self.for_each_within(positions, query, radius, |i, _| out.push(i));
        out.sort_unstable();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    fn cloud(n: usize, seed: u64, scale: f32) -> Vec<Vec3> {
        let mut r = Pcg32::new(seed, 3);
        (0..n)
            .map(|_| Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * scale - scale * 0.5)
            .collect()
    }

    #[test]
    fn equals_brute_force() {
        let pts = cloud(3000, 1, 2.0);
        for (cell, radius) in [(0.1, 0.1), (0.1, 0.25), (0.3, 0.05), (0.05, 0.2)] {
            let grid = HashGrid::build(&pts, cell);
            for q in cloud(50, 2, 2.4) {
                let mut brute: Vec<u32> = (0..pts.len() as u32)
                    .filter(|&i| pts[i as usize].distance_squared(q) < radius * radius)
                    .collect();
                brute.sort_unstable();
                assert_eq!(
                    grid.within(&pts, q, radius),
                    brute,
                    "cell {cell} radius {radius}"
                );
            }
        }
    }

    #[test]
    fn memory_follows_points_not_volume() {
        let mut pts = cloud(1000, 3, 1.0);
        let compact = HashGrid::build(&pts, 0.05).occupied_cells();
        // The same points plus two far away: the box grows 10^6-fold in volume.
        pts.push(Vec3::splat(100.0));
        pts.push(Vec3::splat(-100.0));
        let spread = HashGrid::build(&pts, 0.05).occupied_cells();
        assert_eq!(spread, compact + 2);
    }

    #[test]
    fn degenerate_inputs() {
        // All points in one cell, duplicates, and a NaN.
        let mut pts = vec![Vec3::splat(0.5); 100];
        pts.push(Vec3::NAN);
        let grid = HashGrid::build(&pts, 1.0);
        assert_eq!(grid.occupied_cells(), 1);
        assert_eq!(grid.within(&pts, Vec3::splat(0.5), 0.1).len(), 100);
        assert!(grid.within(&pts, Vec3::NAN, 0.1).is_empty());
        assert!(HashGrid::build(&[], 1.0)
            .within(&[], Vec3::ZERO, 1.0)
            .is_empty());
    }
}
