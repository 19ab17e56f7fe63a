//! The kernel's `exp`, written with + − × only (and a bit shift to build 2^k), so that it
//! gives the same bits on every machine, instruction set and backend.
//!
//! Why not `f64::exp`: it is the platform libm's, and glibc picks FMA variants at run time
//! (so a CPU without FMA rounds differently: 168 of the 285 golden fingerprints moved when
//! the non-FMA variants were forced), while the f64 shader cannot use SPIR-V's `Exp` at all
//! (it is defined for 32-bit floats only) and computes its own. One function for all of
//! them — this one, the f64 shader's `kexp` ([`crate::rollout::gpu`]'s `EXP_F64`) in the
//! same operations, except that it finds floor(y) by rounding (exact over the range used)
//! where the shader calls `floor` — makes the CPU backend reproducible across CPUs
//! and gives the shader the CPU's kernel values. Being made of plain arithmetic, it also
//! runs many arguments per SIMD register ([`crate::simd::kernel_values`]), where libm's
//! `exp` was a seventh of an episode.
//!
//! The method: Cody–Waite reduction x = k ln2 + r with ln2 split in two (fdlibm's
//! `ln2_hi` has trailing zero bits, so k · ln2_hi is exact for |k| < 2¹¹), |r| ≤ ln2/2; a
//! degree-13 Taylor polynomial of e^r by Horner (truncation below 4e-18 relative); then the
//! exact scaling by 2^k. Measured error against glibc's `exp`: within 2 ulp (the unit
//! tests). Below −708 the true value is subnormal (< 3.1e-308) and 0 is returned, as the
//! shader does; from x ≈ 709.44 on (where k reaches 1024 and 2^k overflows) the result is
//! +∞, slightly below ln(f64::MAX) = 709.78, as in the shader; NaN gives NaN. A kernel's
//! exponents are ≤ 0, far from either end.

/// log2(e) (the shader writes it as 1.4426950408889634, the same double).
pub(crate) const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 = LN2_HI + LN2_LO (fdlibm's split, written as fdlibm and the shader write them).
#[allow(clippy::excessive_precision)]
pub(crate) const LN2_HI: f64 = 6.93147180369123816490e-01;
#[allow(clippy::excessive_precision)]
pub(crate) const LN2_LO: f64 = 1.90821492927058770002e-10;
/// 1/13!, 1/12!, ..., 1/1!, 1/0!: the Taylor coefficients, highest degree first (the
/// shader's literals, so both parse to the same doubles).
pub(crate) const TAYLOR: [f64; 14] = [
    1.6059043836821613e-10,
    2.08767569878681e-09,
    2.505210838544172e-08,
    2.755731922398589e-07,
    2.7557319223985893e-06,
    2.48015873015873e-05,
    0.0001984126984126984,
    0.001388888888888889,
    0.008333333333333333,
    0.041666666666666664,
    0.16666666666666666,
    0.5,
    1.0,
    1.0,
];
/// Below this the result is 0 (the true value is subnormal).
pub const UNDERFLOW: f64 = -708.0;
/// 2⁵² + 1023: added to an integer-valued k (|k| ≤ 2¹⁰), its low mantissa bits are k + 1023,
/// which shifted by 52 are the exponent bits of 2^k.
const EXP_BIAS_MAGIC: f64 = 4503599627371519.0;

/// 1.5 · 2⁵²: for |y| < 2⁵¹, (y + ROUND_MAGIC) − ROUND_MAGIC is y rounded to the nearest
/// integer, exactly.
const ROUND_MAGIC: f64 = 6755399441055744.0;

/// e^x; see the module documentation. (`kexp_lanes` of one lane.)
#[inline(always)]
pub fn kexp(x: f64) -> f64 {
    kexp_lanes(&[x])[0]
}

/// [`kexp`] of every lane, bit for bit, one stage of the method across all lanes before the
/// next: a loop over lanes per stage compiles to whole SIMD registers, and several
/// registers of one Horner step side by side hide each other's latency (one lane's `kexp`
/// is a chain of ~30 dependent operations).
///
/// No branches and no `floor` instruction (SSE2 has none; a libm call per lane would be
/// the cost): floor(y) is the nearest integer minus 1 where that exceeds y, exact for
/// |y| < 2⁵¹, which covers every x the result is used for (|y| ≤ 1025 there); lanes
/// outside the range are selected at the end.
#[inline(always)]
pub fn kexp_lanes<const N: usize>(x: &[f64; N]) -> [f64; N] {
    let mut k = [0.0; N];
    let mut r = [0.0; N];
    for l in 0..N {
        let y = x[l] * LOG2E + 0.5;
        let nearest = (y + ROUND_MAGIC) - ROUND_MAGIC;
        k[l] = if nearest > y { nearest - 1.0 } else { nearest };
        r[l] = (x[l] - k[l] * LN2_HI) - k[l] * LN2_LO;
    }
    let mut p = [TAYLOR[0]; N];
    for &c in &TAYLOR[1..] {
        for l in 0..N {
            p[l] = p[l] * r[l] + c;
        }
    }
    let mut out = [0.0; N];
    for l in 0..N {
        // 2^k exactly, for the k of x in [UNDERFLOW, ln(f64::MAX)]: −1021 ≤ k ≤ 1024
        // (k = 1024 gives the bits of +∞, as the shader's 2^1024 is); lanes outside the
        // range get arbitrary bits here and are replaced.
        let scale = f64::from_bits((k[l] + EXP_BIAS_MAGIC).to_bits() << 52);
        let y = p[l] * scale;
        out[l] = if x[l] < UNDERFLOW {
            0.0
        } else if k[l] <= 1024.0 {
            y
        } else {
            // k > 1024 (x ≥ 710.1: +∞) or NaN (NaN · ∞ = NaN).
            x[l] * f64::INFINITY
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Distance in ulps between two positive finite doubles.
    fn ulps(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn kexp_is_within_two_ulp_of_libm_exp() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let mut worst = 0;
        let mut exact = 0;
        let n = 200_000;
        for i in 0..n {
            // The kernel's range (exponents ≤ 0, mostly near 0) and the whole domain.
            let x: f64 = if i % 2 == 0 {
                -rng.gen_range(0.0f64..26.6).powi(2)
            } else {
                rng.gen_range(UNDERFLOW..709.0)
            };
            let (got, want) = (kexp(x), x.exp());
            let d = ulps(got, want);
            worst = worst.max(d);
            exact += usize::from(d == 0);
            assert!(d <= 2, "kexp({x:e}) = {got:e}, exp = {want:e}: {d} ulp");
        }
        // Most are libm's value exactly: the method is as accurate as libm's, not a cruder
        // approximation that merely stays inside the bound.
        assert!(
            exact * 10 > n * 7,
            "{exact} of {n} exact, worst {worst} ulp"
        );
    }

    #[test]
    fn lanes_equal_the_one_lane_kexp_bit_for_bit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for _ in 0..2000 {
            let x: [f64; 32] = std::array::from_fn(|i| match i % 4 {
                0 => -rng.gen_range(0.0f64..40.0).powi(2),
                1 => rng.gen_range(-800.0..800.0),
                2 => [f64::NAN, f64::INFINITY, -1e300, 0.0][rng.gen_range(0..4)],
                _ => rng.gen_range(-1.0..1.0),
            });
            let lanes = kexp_lanes(&x);
            for (x, y) in x.iter().zip(lanes) {
                assert_eq!(y.to_bits(), kexp(*x).to_bits(), "x = {x:e}");
            }
        }
    }

    #[test]
    fn kexp_is_exact_where_exp_is_and_handles_the_ends() {
        assert_eq!(kexp(0.0).to_bits(), 1.0f64.to_bits());
        assert_eq!(kexp(-0.0).to_bits(), 1.0f64.to_bits());
        // Near multiples of ln 2 (r ≈ 0, the scaling at both ends of its range).
        for k in [-1000i32, -20, -1, 1, 30, 1000] {
            let x = k as f64 * std::f64::consts::LN_2;
            assert!(ulps(kexp(x), x.exp()) <= 2, "x = {k} ln 2");
        }
        assert_eq!(kexp(UNDERFLOW - 1e-9), 0.0);
        assert_eq!(kexp(-1e300), 0.0);
        assert_eq!(kexp(f64::NEG_INFINITY), 0.0);
        assert!(kexp(UNDERFLOW) > 0.0 && kexp(UNDERFLOW).is_normal());
        assert!(ulps(kexp(UNDERFLOW), UNDERFLOW.exp()) <= 2);
        // Near the top: finite up to where k reaches 1024 (x ≈ 709.44), then +∞, as in the
        // shader (2^1024 overflows before the polynomial's factor < 1 could bring it back).
        assert!(ulps(kexp(709.4), 709.4f64.exp()) <= 2);
        assert_eq!(kexp(709.5), f64::INFINITY);
        assert_eq!(kexp(709.8), f64::INFINITY);
        assert_eq!(kexp(1e10), f64::INFINITY);
        assert_eq!(kexp(f64::INFINITY), f64::INFINITY);
        assert!(kexp(f64::NAN).is_nan());
    }

    #[test]
    fn kexp_is_monotone_across_the_reduction_boundaries() {
        // Where k steps (x = (k + 1/2) ln2), the two branches of the reduction meet: an
        // error there would show as a step down.
        for k in -60..60 {
            let mid = (k as f64 + 0.5) * std::f64::consts::LN_2;
            let mut x = mid - 64.0 * f64::EPSILON * mid.abs().max(1.0);
            let mut prev = kexp(x);
            for _ in 0..128 {
                x = x.next_up();
                let y = kexp(x);
                assert!(y >= prev, "kexp drops at {x:e}");
                prev = y;
            }
        }
    }
}
