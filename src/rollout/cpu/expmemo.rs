//! exp of the kernel's exponents, remembered by their bits.
//!
//! The simulations of a planning call walk around one root, so the same pairs of cells
//! (and, on a regular grid, the same coordinate differences) come back again and again:
//! the exponent e of k(a, b) = s · exp(e) takes few distinct values, and libm's `exp` was
//! a seventh of an episode. A direct-mapped table keyed by e's exact bits returns the very
//! value `exp` returned for those bits, so results are unchanged; a collision just
//! recomputes. (Tabulating k by grid offset instead would not be exact: the differences of
//! float coordinates with the same integer offset differ in their last bits.)
//!
//! A hit is not free, though (an L2 access where the table is large), so the memo probes
//! its hit rate and answers with `exp` directly while the rate is too low to pay off.

/// Table size: 2^14 entries (256 KiB, within the L2 cache).
const LOG_SIZE: u32 = 14;

/// A key no finite exponent has (a NaN), so an empty entry never hits.
const EMPTY: u64 = 0x7FF8_0000_0000_0001;

/// Lookups per probe of the hit rate.
const PERIOD: u32 = 1 << 16;

/// Below this hit rate (in twentieths: 95 %) the table costs more than it saves, and the
/// next [`BYPASS_PERIODS`] periods call `exp` directly. Measured on the baseline episodes:
/// a hit is barely cheaper than glibc's `exp` (the table is an L2 access), so at the
/// dynamic function's ≈ 83 % hits the table made the episode 8 % slower (6 % with this
/// layout), while the static lake fields' 99.8 % hits make it 12 % faster. Either way the
/// value is `exp`'s.
const MIN_HIT_TWENTIETHS: u64 = 19;

/// Periods answered by `exp` alone after a probe below [`MIN_HIT_TWENTIETHS`], before the
/// next probe (the hit rate changes as an episode's samples and cells grow).
const BYPASS_PERIODS: u32 = 15;

/// The memo (one per belief).
#[derive(Debug, Clone)]
pub struct ExpMemo {
    /// (key bits, exp) side by side: a lookup touches one cache line, not two.
    entries: Vec<(u64, f64)>,
    /// Lookups and hits of the current probe period.
    lookups: u32,
    hits: u32,
    /// Calls left to answer with `exp` directly.
    bypass: u32,
}

impl Default for ExpMemo {
    fn default() -> Self {
        Self {
            entries: vec![(EMPTY, 0.0); 1 << LOG_SIZE],
            lookups: 0,
            hits: 0,
            bypass: 0,
        }
    }
}

impl ExpMemo {
    /// `e.exp()`, bit for bit.
    #[inline]
    pub fn exp(&mut self, e: f64) -> f64 {
        if self.bypass > 0 {
            self.bypass -= 1;
            return e.exp();
        }
        self.lookups += 1;
        if self.lookups == PERIOD {
            if u64::from(self.hits) * 20 < u64::from(PERIOD) * MIN_HIT_TWENTIETHS {
                self.bypass = PERIOD * BYPASS_PERIODS;
            }
            self.lookups = 0;
            self.hits = 0;
        }
        let bits = e.to_bits();
        // Fibonacci hashing: the top bits of the product mix all of e's bits.
        let i = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - LOG_SIZE)) as usize;
        let entry = &mut self.entries[i];
        if entry.0 == bits && !e.is_nan() {
            self.hits += 1;
            return entry.1;
        }
        let v = e.exp();
        *entry = (bits, v);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remembered_values_are_exp_bit_for_bit() {
        let mut memo = ExpMemo::default();
        // Repeats, colliding keys (2^16 values into 2^14 slots), signed zeros, extremes.
        let mut xs: Vec<f64> = (0..1 << 16).map(|i| -(i as f64) * 1e-3).collect();
        xs.extend([
            0.0,
            -0.0,
            -745.2,
            -1e-300,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ]);
        for round in 0..3 {
            for &x in &xs {
                assert_eq!(
                    memo.exp(x).to_bits(),
                    x.exp().to_bits(),
                    "x = {x:e}, round {round}"
                );
            }
        }
        // A NaN exponent is never answered from the table (EMPTY is a NaN pattern).
        assert!(memo.exp(f64::from_bits(EMPTY)).is_nan());
    }

    #[test]
    fn a_memo_that_does_not_pay_off_steps_aside_and_probes_again() {
        let mut memo = ExpMemo::default();
        // Few distinct exponents: nearly every lookup hits, the table stays in use.
        for i in 0..3 * PERIOD {
            let x = -f64::from(i % 100) * 0.01;
            assert_eq!(memo.exp(x).to_bits(), x.exp().to_bits());
        }
        assert_eq!(memo.bypass, 0);
        // All distinct: the probe period that ends here has < 95 % hits.
        let mut i = 0u32;
        while memo.bypass == 0 {
            let x = -f64::from(i) * 1e-6 - 1.0;
            assert_eq!(memo.exp(x).to_bits(), x.exp().to_bits());
            i += 1;
        }
        assert!(i <= PERIOD, "a period's probe decides");
        assert_eq!(memo.bypass, PERIOD * BYPASS_PERIODS);
        // Bypassed calls are exp's values and count down to the next probe.
        for j in 0..PERIOD * BYPASS_PERIODS {
            let x = -f64::from(j % 100) * 0.01;
            assert_eq!(memo.exp(x).to_bits(), x.exp().to_bits());
        }
        assert_eq!(memo.bypass, 0);
        // The next probe sees a high hit rate again (the table kept its entries).
        for j in 0..PERIOD {
            let x = -f64::from(j % 100) * 0.01;
            assert_eq!(memo.exp(x).to_bits(), x.exp().to_bits());
        }
        assert_eq!(memo.bypass, 0);
    }
}
