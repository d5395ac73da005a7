//! Several sets of fixed samples for one learned frame: the knob that buys
//! a steadier picture with network time. Each set is the whole learned path
//! on its own samples (seeds `first`, `first + 1`, ...); the frame shows the
//! mean of their outputs. What a set's output owes to which points it drew
//! (the blotches at the L0 spacing) differs from set to set and averages
//! out; what the network gets wrong whatever the points does not.

/// The most sets a frame may average (each costs a whole learned path's
/// time and memory).
pub const MAX_SAMPLE_SETS: u32 = 8;

/// The seed of set `k` when the first set's is `first`.
pub fn set_seed(first: u64, k: u32) -> u64 {
    first.wrapping_add(k as u64)
}

/// The CPU oracle of `sample_set_mean.comp`: the mean of equally long
/// outputs, summed in set order in f32 and scaled by 1 / count, as the
/// shader does.
pub fn sample_set_mean(sets: &[&[f32]]) -> Vec<f32> {
    let Some((first, rest)) = sets.split_first() else {
        return Vec::new();
    };
    let mut sum = first.to_vec();
    for (i, set) in rest.iter().enumerate() {
        assert_eq!(
            set.len(),
            sum.len(),
            "sample set {} has another size",
            i + 1
        );
        for (m, s) in sum.iter_mut().zip(set.iter()) {
            *m += s;
        }
    }
    let scale = 1.0 / sets.len() as f32;
    sum.iter().map(|v| v * scale).collect()
}

/// Checks a requested set count: 1..=[`MAX_SAMPLE_SETS`].
pub fn check_sample_sets(k: u32) -> Result<(), String> {
    if (1..=MAX_SAMPLE_SETS).contains(&k) {
        Ok(())
    } else {
        Err(format!(
            "--sample-sets {k}: must be in 1..={MAX_SAMPLE_SETS} (each set is one more learned path per frame)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_is_the_mean() {
        let a = [1.0f32, 0.0, 0.5, -2.0];
        let b = [0.0f32, 1.0, 0.5, 2.0];
        let c = [0.5f32, 0.5, 0.2, 3.0];
        let m = sample_set_mean(&[&a, &b, &c]);
        for i in 0..4 {
            let want = (a[i] + b[i] + c[i]) / 3.0;
            assert!((m[i] - want).abs() < 1e-6, "{i}: {} vs {want}", m[i]);
        }
        // One set is itself; none is nothing.
        assert_eq!(sample_set_mean(&[&a]), a.to_vec());
        assert!(sample_set_mean(&[]).is_empty());
    }

    #[test]
    fn the_mean_of_many_equal_sets_stays_exact_and_seeds_differ() {
        let v = [0.123f32; 5];
        let sets: Vec<&[f32]> = (0..MAX_SAMPLE_SETS).map(|_| &v[..]).collect();
        for m in sample_set_mean(&sets) {
            assert!((m - 0.123).abs() < 1e-7, "{m}");
        }
        assert_eq!(set_seed(7, 0), 7);
        assert_ne!(set_seed(7, 1), set_seed(7, 0));
        assert_eq!(set_seed(u64::MAX, 1), 0);
        assert!(check_sample_sets(0).is_err());
        assert!(check_sample_sets(1).is_ok());
        assert!(check_sample_sets(MAX_SAMPLE_SETS).is_ok());
        assert!(check_sample_sets(MAX_SAMPLE_SETS + 1)
            .unwrap_err()
            .contains("--sample-sets"));
    }
}
