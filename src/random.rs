//! A small deterministic generator (xorshift64): reproducible perturbations in the mesher and
//! reproducible random inputs in the tests, without a dependency.

/// Marsaglia's xorshift64; the state must not be 0.
#[derive(Debug, Clone)]
pub(crate) struct XorShift64(u64);

impl XorShift64 {
    pub(crate) fn new(seed: u64) -> Self {
        XorShift64(seed)
    }

    /// The next value, uniform in [−0.5, 0.5) (53 bits).
    pub(crate) fn centered(&mut self) -> f64 {
        let s = &mut self.0;
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        (*s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}
