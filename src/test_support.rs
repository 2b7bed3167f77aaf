//! Helpers of the unit tests.

/// A seeded uniform source on `[0, 1)` (a linear congruential generator).
pub(crate) fn uniform_source(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}
