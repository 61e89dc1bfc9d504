//! Seed derivation: every random stream of a run comes from its one recorded seed.

/// The seed of the `k`-th episode (or any numbered sub-stream) of a run seeded `seed`
/// (SplitMix64 of the pair): well spread for neighbouring `k`, and independent of how the
/// episodes are shared among threads.
pub fn episode_seed(seed: u64, k: u64) -> u64 {
    let mut z = seed
        ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbouring_episodes_get_unrelated_seeds() {
        let a = episode_seed(0, 0);
        assert_ne!(a, episode_seed(0, 1));
        assert_ne!(a, episode_seed(1, 0));
        assert_eq!(a, episode_seed(0, 0));
        // Roughly half the bits differ between neighbours.
        let flipped = (episode_seed(7, 100) ^ episode_seed(7, 101)).count_ones();
        assert!((16..=48).contains(&flipped), "{flipped}");
    }
}
