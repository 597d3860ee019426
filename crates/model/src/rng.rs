//! Reproducible pseudo-random numbers without a dependency: a 64-bit linear
//! congruential generator (Knuth's MMIX constants), the top 53 bits as a
//! uniform number. The 0-1 test's random frequencies use it, and so do the
//! crate's tests for their random inputs.

/// Advances `state` and returns a uniform number in [0, 1).
pub(crate) fn uniform(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}
