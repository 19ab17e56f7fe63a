//! exp of the kernel's exponents, remembered by their bits.
//!
//! The simulations of a planning call walk around one root, so the same pairs of cells
//! (and, on a regular grid, the same coordinate differences) come back again and again:
//! the exponent e of k(a, b) = s · exp(e) takes few distinct values, and libm's `exp` was
//! a seventh of an episode. A direct-mapped table keyed by e's exact bits returns the very
//! value `exp` returned for those bits, so results are unchanged; a collision just
//! recomputes. (Tabulating k by grid offset instead would not be exact: the differences of
//! float coordinates with the same integer offset differ in their last bits.)

/// Table size: 2^14 entries (256 KiB, within the L2 cache).
const LOG_SIZE: u32 = 14;

/// A key no finite exponent has (a NaN), so an empty entry never hits.
const EMPTY: u64 = 0x7FF8_0000_0000_0001;

/// The memo (one per belief).
#[derive(Debug, Clone)]
pub struct ExpMemo {
    keys: Vec<u64>,
    values: Vec<f64>,
}

impl Default for ExpMemo {
    fn default() -> Self {
        Self {
            keys: vec![EMPTY; 1 << LOG_SIZE],
            values: vec![0.0; 1 << LOG_SIZE],
        }
    }
}

impl ExpMemo {
    /// `e.exp()`, bit for bit.
    #[inline]
    pub fn exp(&mut self, e: f64) -> f64 {
        let bits = e.to_bits();
        // Fibonacci hashing: the top bits of the product mix all of e's bits.
        let i = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - LOG_SIZE)) as usize;
        if self.keys[i] == bits && !e.is_nan() {
            return self.values[i];
        }
        let v = e.exp();
        self.keys[i] = bits;
        self.values[i] = v;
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
}
