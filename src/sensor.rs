//! The simulated sensor (`[environment] sensor_noise = σ`): an executed sample measures the
//! ground truth plus N(0, σ²) noise, a pure function of (episode seed, step), so a run is
//! the same on every machine and for every way of running its episodes (alone, in a batch,
//! on either backend: the measurement is made on the host, before the belief sees it).
//!
//! The noise's keys are their own domain of the counter-based hash behind the rollouts
//! ([`crate::rollout::rng`]): a different starting constant, so a measurement never draws
//! the numbers a rollout draws, and changing σ changes no rollout key.

use crate::rollout::rng::pcg_hash;

/// The noise keys' domain: a constant no rollout key starts from (rollout keys start from
/// 0x9E37_79B9).
const DOMAIN: u32 = 0x5E75_0A11;

/// A uniform number in (0, 1] with 53 random bits, from the hash of `key` and `word`.
fn uniform(key: u32, word: u32) -> f64 {
    let hi = pcg_hash(key ^ pcg_hash(2 * word)) >> 5; // 27 bits
    let lo = pcg_hash(key ^ pcg_hash(2 * word + 1)) >> 6; // 26 bits
    ((u64::from(hi) << 26 | u64::from(lo)) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The standard normal draw of step `step` of the episode with seed `seed`, by Box–Muller
/// on two 53-bit uniforms. The logarithm and cosine are the pure-Rust `libm` crate's
/// (a port of musl's), not `f64::ln`/`f64::cos`, which call the platform's libm and may
/// differ in the last bit from one machine to another; `sqrt` is correctly rounded by
/// IEEE 754 everywhere. |z| ≤ √(2 · 53 · ln 2) ≈ 8.57 (u₁ ≥ 2⁻⁵³).
pub fn standard_normal(seed: u64, step: u32) -> f64 {
    let mut key = pcg_hash(seed as u32 ^ DOMAIN);
    key = pcg_hash(key ^ (seed >> 32) as u32);
    key = pcg_hash(key ^ step);
    let (u1, u2) = (uniform(key, 0), uniform(key, 1));
    (-2.0 * libm::log(u1)).sqrt() * libm::cos(std::f64::consts::TAU * u2)
}

/// What the sensor reads at step `step` where the ground truth is `truth`: `truth`
/// itself, bit for bit, when `sigma` is 0 (today's noiseless sensor: adding 0 would turn
/// a −0.0 into +0.0), else `truth + sigma · z` with z = [`standard_normal`].
pub fn measure(truth: f64, sigma: f64, seed: u64, step: u32) -> f64 {
    if sigma == 0.0 {
        truth
    } else {
        truth + sigma * standard_normal(seed, step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The draws are standard normal: over 200,000 steps of one seed, the mean is within
    /// 4.5 standard errors of 0 (σ/√n = 0.00224), the variance within 4.5 of its standard
    /// errors of 1 (√(2/n) = 0.00316), and the share beyond ±1.96 within 4.5 standard
    /// errors (√(p(1 − p)/n) = 0.000487) of p = 0.05; the bound on |z| holds. A fixed
    /// seed, so the test is deterministic; 4.5 standard errors, so a correct generator
    /// fails it with probability below 10⁻⁵ per statistic.
    #[test]
    fn draws_are_standard_normal() {
        let n = 200_000u32;
        let z: Vec<f64> = (0..n).map(|s| standard_normal(17, s)).collect();
        let nf = f64::from(n);
        let mean = z.iter().sum::<f64>() / nf;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0);
        let tail = z.iter().filter(|x| x.abs() > 1.959_964).count() as f64 / nf;
        assert!(mean.abs() < 4.5 / nf.sqrt(), "mean {mean}");
        assert!(
            (var - 1.0).abs() < 4.5 * (2.0 / nf).sqrt(),
            "variance {var}"
        );
        assert!(
            (tail - 0.05).abs() < 4.5 * (0.05f64 * 0.95 / nf).sqrt(),
            "tail {tail}"
        );
        assert!(z.iter().all(|x| x.abs() < 8.58));
        // Another seed gives other draws; the same seed and step the same one.
        assert_ne!(standard_normal(18, 5), standard_normal(17, 5));
        assert_eq!(
            standard_normal(17, 5).to_bits(),
            standard_normal(17, 5).to_bits()
        );
    }

    /// σ = 0 is the ground truth bit for bit (−0.0 included); σ > 0 is truth + σ z.
    #[test]
    fn zero_noise_is_the_truth() {
        assert_eq!(measure(-0.0, 0.0, 3, 1).to_bits(), (-0.0f64).to_bits());
        assert_eq!(measure(2.5, 0.0, 3, 1), 2.5);
        assert_eq!(measure(2.5, 0.5, 3, 1), 2.5 + 0.5 * standard_normal(3, 1));
    }

    /// Consecutive steps' draws are uncorrelated (lag-1 correlation within 4.5 standard
    /// errors, 1/√n, of 0), so the noise of one sample says nothing of the next.
    #[test]
    fn steps_are_independent() {
        let n = 100_000u32;
        let z: Vec<f64> = (0..n).map(|s| standard_normal(99, s)).collect();
        let r = z.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / f64::from(n - 1);
        assert!(r.abs() < 4.5 / f64::from(n).sqrt(), "lag-1 correlation {r}");
    }
}
