//! Poisson-disk subsampling with a stable priority.
//!
//! The chosen set is the greedy maximal independent set in rank order: visit
//! the points by ascending `rank(id)` and keep a point when no kept point lies
//! closer than r. Kept points are >= r apart, every dropped point is within r
//! of a kept one (maximality), and because ranks are fixed per sample id,
//! small motions change the choice only locally (the same samples keep
//! winning frame after frame).
//!
//! [`poisson_disk_rounds`] computes the same set in data-parallel rounds — the
//! formulation the GPU pass uses — and is tested to be identical:
//! a point is accepted once every lower-ranked neighbour is rejected, and
//! rejected once any neighbour is accepted.

use super::{rank, HashGrid};
use glam::Vec3;
use rayon::prelude::*;

/// Sort key of point `i`: its rank, ties (impossible for distinct ids) broken by index.
fn key(ids: &[u32], i: usize) -> (u32, u32) {
    (rank(ids[i]), i as u32)
}

/// Indices (ascending) of the points kept at radius `r`. `ids` are the stable
/// sample ids that give each point its rank. Non-finite positions are never kept.
pub fn poisson_disk(positions: &[Vec3], ids: &[u32], r: f32) -> Vec<u32> {
    assert_eq!(positions.len(), ids.len());
    let grid = HashGrid::build(positions, r.max(1e-12));
    let mut order: Vec<u32> = (0..positions.len() as u32)
        .filter(|&i| positions[i as usize].is_finite())
        .collect();
    order.sort_unstable_by_key(|&i| key(ids, i as usize));
    let mut kept = vec![false; positions.len()];
    for &i in &order {
        let p = positions[i as usize];
        if !grid.any_within(positions, p, r, |j| kept[j as usize]) {
            kept[i as usize] = true;
        }
    }
    (0..positions.len() as u32)
        .filter(|&i| kept[i as usize])
        .collect()
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum State {
    Undecided,
    Accepted,
    Rejected,
}

/// The same set as [`poisson_disk`], computed in parallel rounds; also
/// returns the number of rounds taken.
pub fn poisson_disk_rounds(positions: &[Vec3], ids: &[u32], r: f32) -> (Vec<u32>, usize) {
    assert_eq!(positions.len(), ids.len());
    let grid = HashGrid::build(positions, r.max(1e-12));
    let neighbours: Vec<Vec<u32>> = (0..positions.len())
        .into_par_iter()
        .map(|i| {
            let mut n = Vec::new();
            grid.for_each_within(positions, positions[i], r, |j, _| {
                if j as usize != i {
                    n.push(j)
                }
            });
            n
        })
        .collect();
    let mut state: Vec<State> = positions
        .iter()
        .map(|p| {
            if p.is_finite() {
                State::Undecided
            } else {
                State::Rejected
            }
        })
        .collect();
    let mut rounds = 0;
    while state.contains(&State::Undecided) {
        rounds += 1;
        // Accept: every lower-ranked neighbour is already rejected.
        let accept: Vec<bool> = (0..positions.len())
            .into_par_iter()
            .map(|i| {
                state[i] == State::Undecided
                    && neighbours[i].iter().all(|&j| {
                        state[j as usize] == State::Rejected || key(ids, j as usize) > key(ids, i)
                    })
            })
            .collect();
        for (s, a) in state.iter_mut().zip(&accept) {
            if *a {
                *s = State::Accepted;
            }
        }
        // Reject: any neighbour accepted.
        let reject: Vec<bool> = (0..positions.len())
            .into_par_iter()
            .map(|i| {
                state[i] == State::Undecided
                    && neighbours[i]
                        .iter()
                        .any(|&j| state[j as usize] == State::Accepted)
            })
            .collect();
        for (s, r) in state.iter_mut().zip(&reject) {
            if *r {
                *s = State::Rejected;
            }
        }
    }
    let kept = (0..positions.len() as u32)
        .filter(|&i| state[i as usize] == State::Accepted)
        .collect();
    (kept, rounds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    fn cloud(n: usize, seed: u64) -> Vec<Vec3> {
        let mut r = Pcg32::new(seed, 9);
        (0..n)
            .map(|_| Vec3::new(r.next_f32(), r.next_f32() * 0.1, r.next_f32()))
            .collect()
    }

    fn ids(n: usize) -> Vec<u32> {
        (0..n as u32).collect()
    }

    /// Kept points are >= r apart; every other finite point is within r of a kept one.
    pub(crate) fn assert_poisson(positions: &[Vec3], kept: &[u32], r: f32) {
        for (a, &i) in kept.iter().enumerate() {
            for &j in &kept[a + 1..] {
                let d = positions[i as usize].distance(positions[j as usize]);
                assert!(d >= r, "kept {i} and {j} are {d} < {r} apart");
            }
        }
        let is_kept: std::collections::HashSet<u32> = kept.iter().copied().collect();
        for (i, p) in positions.iter().enumerate() {
            if !p.is_finite() || is_kept.contains(&(i as u32)) {
                continue;
            }
            assert!(
                kept.iter().any(|&j| positions[j as usize].distance(*p) < r),
                "point {i} is farther than {r} from every kept point (not maximal)"
            );
        }
    }

    #[test]
    fn random_cloud_is_poisson_and_rounds_agree() {
        let pts = cloud(4000, 1);
        for r in [0.01, 0.05, 0.2] {
            let kept = poisson_disk(&pts, &ids(pts.len()), r);
            assert_poisson(&pts, &kept, r);
            let (par, rounds) = poisson_disk_rounds(&pts, &ids(pts.len()), r);
            assert_eq!(par, kept, "r = {r}");
            assert!(rounds < 40, "{rounds} rounds");
        }
    }

    #[test]
    fn adversarial_inputs() {
        // All points in one cell / duplicated: exactly one survives.
        let same = vec![Vec3::splat(0.3); 50];
        let kept = poisson_disk(&same, &ids(50), 0.1);
        assert_eq!(kept.len(), 1);
        assert_eq!(poisson_disk_rounds(&same, &ids(50), 0.1).0, kept);
        // A line with spacing r/4.
        let line: Vec<Vec3> = (0..200)
            .map(|i| Vec3::new(i as f32 * 0.025, 0.0, 0.0))
            .collect();
        let kept = poisson_disk(&line, &ids(200), 0.1);
        assert_poisson(&line, &kept, 0.1);
        assert_eq!(poisson_disk_rounds(&line, &ids(200), 0.1).0, kept);
        // One point; none; a NaN among others.
        assert_eq!(poisson_disk(&[Vec3::ONE], &[0], 0.1), vec![0]);
        assert!(poisson_disk(&[], &[], 0.1).is_empty());
        let with_nan = vec![Vec3::ZERO, Vec3::NAN, Vec3::X];
        assert_eq!(poisson_disk(&with_nan, &ids(3), 0.5), vec![0, 2]);
        assert_eq!(poisson_disk_rounds(&with_nan, &ids(3), 0.5).0, vec![0, 2]);
    }

    #[test]
    fn deterministic() {
        let pts = cloud(2000, 2);
        assert_eq!(
            poisson_disk(&pts, &ids(2000), 0.03),
            poisson_disk(&pts, &ids(2000), 0.03)
        );
    }

    /// Moving every point by 1% of r keeps almost all choices.
    #[test]
    fn stable_under_small_motion() {
        let pts = cloud(5000, 3);
        let r = 0.04;
        let a = poisson_disk(&pts, &ids(5000), r);
        let mut rng = Pcg32::new(5, 5);
        let moved: Vec<Vec3> = pts
            .iter()
            .map(|p| {
                *p + (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5) * 0.02 * r
            })
            .collect();
        let b = poisson_disk(&moved, &ids(5000), r);
        let sa: std::collections::HashSet<_> = a.iter().collect();
        let common = b.iter().filter(|i| sa.contains(i)).count();
        let changed = 1.0 - common as f64 / a.len().max(b.len()) as f64;
        assert!(
            changed < 0.05,
            "{:.1}% of the choices changed",
            changed * 100.0
        );
    }
}
