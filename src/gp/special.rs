//! `ln`, the standard normal density φ, its CDF Φ, ln Φ and the two functions the
//! objectives are made of (expected improvement's zΦ(z) + φ(z), max-value entropy's
//! γφ(γ)/(2Φ(γ)) − ln Φ(γ)), written with + − × ÷ and [`kexp`] only.
//!
//! Why not libm: a reward must give the same bits on every machine (libm's `ln` and `exp`
//! differ between platforms and instruction sets, see [`super::kexp`]), and the f64 shader
//! cannot call SPIR-V's `Log`/`Exp` at all (DESIGN.md's f64 trap). The shader's copies
//! (`crate::rollout::gpu::objective_wgsl`) are generated from the constants below and do
//! the same operations in the same order, so the two backends' rewards are bit-identical.
//!
//! The methods:
//! - `ln`: exact binary scaling into m ∈ (√½, √2], then ln m = 2 atanh(s), s = (m − 1)/(m + 1),
//!   by its series (|s| ≤ 0.172, 12 terms, truncation < 1e-19), plus k ln2 with fdlibm's
//!   split of ln 2. Measured: within 2 ulp of glibc's `ln` (unit tests).
//! - The Mills ratio R(t) = (1 − Φ(t))/φ(t), t ≥ 0, from which every tail is built without
//!   cancellation: on [0, 3] a degree-23 polynomial in t − 1.5 (a Chebyshev fit made with
//!   mpmath, script in the tests; fit error 2.6e-18, within 4e-16 after rounding), above 3
//!   Laplace's continued fraction R = 1/(t + 1/(t + 2/(t + 3/(t + …)))) evaluated backwards
//!   from its 60th term (truncation < 2e-16 at t = 3, less beyond).
//! - φ(t) = e^{−t²/2}/√(2π) with t² split exactly (Veltkamp: t = th + tl, th of 26 bits, so
//!   th² is exact) and e^{−th²/2} taken as (e^{−th²/4})², so that results down to the
//!   subnormal range (φ(38) ≈ 1e-314) are rounded once, at the last product.
//!
//! Accuracy against mpmath (the tests): Φ, φ, ln Φ within 1e-15 relative over [−38, 38]
//! (Φ(x) below 2^-1022 is subnormal and exact only to its absolute rounding, 2^-1074).

use super::kexp::{kexp, LN2_HI, LN2_LO};

/// 1/√(2π).
pub(crate) const INV_SQRT_2PI: f64 = 0.3989422804014327;
/// ln √(2π).
pub(crate) const LN_SQRT_2PI: f64 = 0.9189385332046728;
/// √2: `ln` reduces to m ∈ (√½, √2].
pub(crate) const SQRT2: f64 = std::f64::consts::SQRT_2;
/// 2/(2k + 1) for k = 12, 11, …, 1 (highest first): ln m = 2s + s·s²·P(s²).
pub(crate) const LN_SERIES: [f64; 12] = [
    0.08,
    0.08695652173913043,
    0.09523809523809523,
    0.10526315789473684,
    0.11764705882352941,
    0.13333333333333333,
    0.15384615384615385,
    0.18181818181818182,
    0.2222222222222222,
    0.2857142857142857,
    0.4,
    0.6666666666666666,
];
/// R(1.5 + u) on u ∈ [−1.5, 1.5], highest degree first (mpmath `chebyfit`, the tests).
pub(crate) const MILLS_POLY: [f64; 24] = [
    -5.574378600156647e-15,
    3.2020717931496596e-14,
    -1.0553760203301811e-13,
    5.70410570718544e-13,
    -3.462669125471135e-12,
    1.8169416900818925e-11,
    -9.180991796251806e-11,
    4.599872932920969e-10,
    -2.2532113987669177e-09,
    1.0748732089147465e-08,
    -4.9918047377433596e-08,
    2.2534800708672827e-07,
    -9.869594189136104e-07,
    4.1846243830681e-06,
    -1.7133488603024665e-05,
    6.754647198041671e-05,
    -0.0002555211059585115,
    0.000923653436280889,
    -0.0031741278960149767,
    0.010303112461446265,
    -0.03132530817225647,
    0.0882004121041907,
    -0.22627654267305497,
    0.5158156382179634,
];
/// Where the polynomial hands over to the continued fraction, and its centre.
pub(crate) const MILLS_SPLIT: f64 = 3.0;
pub(crate) const MILLS_CENTRE: f64 = 1.5;
/// The continued fraction's depth.
pub(crate) const CF_TERMS: u32 = 60;
/// Beyond this |x|, φ(x) < 2^-1075 rounds to 0 (φ(40) ≈ 1.5e-348).
pub(crate) const PDF_ZERO: f64 = 40.0;
/// Veltkamp's splitter 2^27 + 1.
pub(crate) const SPLITTER: f64 = 134217729.0;

/// The powers of two `ln` scales by: 2^p for p = 512, 256, …, 1 (exact doubles).
fn pow2(p: i32) -> f64 {
    f64::from_bits(((1023 + p) as u64) << 52)
}

/// Natural logarithm: −∞ at 0, NaN below 0 or at NaN, +∞ at +∞.
pub fn ln(x: f64) -> f64 {
    if x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return f64::NEG_INFINITY;
    }
    if x == f64::INFINITY {
        return x;
    }
    let mut m = x;
    let mut k = 0.0;
    // Subnormals first (the halving steps below reach 2^-1023 only).
    if m < pow2(-1000) {
        m *= pow2(600);
        k -= 600.0;
    }
    // Exact steps by powers of two into [1, 2): first down from above, then up from below.
    let mut p = 512;
    while p >= 1 {
        if m >= pow2(p) {
            m *= pow2(-p);
            k += p as f64;
        }
        p /= 2;
    }
    let mut p = 512;
    while p >= 1 {
        if m < pow2(1 - p) {
            m *= pow2(p);
            k -= p as f64;
        }
        p /= 2;
    }
    if m > SQRT2 {
        m *= 0.5;
        k += 1.0;
    }
    // m − 1 is exact on (√½, √2].
    let lnm = ln_series((m - 1.0) / (m + 1.0));
    k * LN2_HI + (lnm + k * LN2_LO)
}

/// 2 atanh(s) = ln((1 + s)/(1 − s)) for |s| ≤ 0.172.
#[inline]
fn ln_series(s: f64) -> f64 {
    let s2 = s * s;
    let mut p = LN_SERIES[0];
    for &c in &LN_SERIES[1..] {
        p = p * s2 + c;
    }
    // 2s + s³P, not 2s + s·(s²P): Mesa's NIR (lavapipe) factors a·b + a·c into a·(b + c)
    // (SPIR-V allows that for operations not marked exact), so the shader computed
    // s·(2 + s²P), an ulp off the CPU in 35 % of the series' values. Writing it as WGSL's
    // fma did not help (lavapipe still gave the factored value, at ln(2.3e-51)). s³ and s
    // share no factor, so there is nothing to factor.
    let s3 = s * s2;
    2.0 * s + s3 * p
}

/// ln(1 − u) for 0 ≤ u ≤ 1/4, without the rounding of 1 − u.
#[inline]
fn ln_one_minus(u: f64) -> f64 {
    ln_series(-u / (2.0 - u))
}

/// φ(t)·f for t ≥ 0, rounded once where the result is subnormal; 0 beyond [`PDF_ZERO`].
#[inline]
fn pdf_times(t: f64, f: f64) -> f64 {
    if t > PDF_ZERO {
        return 0.0;
    }
    let c = t * SPLITTER;
    let th = c - (c - t);
    let tl = t - th;
    // t²/2 = th²/2 + tl(th + tl/2); th² is exact (th has 26 significant bits).
    let half = (th * th) * 0.25;
    let rest = tl * (th + tl * 0.5);
    (((INV_SQRT_2PI * kexp(-rest)) * f) * kexp(-half)) * kexp(-half)
}

/// The Mills ratio's continued fraction at t > 3: (E, D) with E = t + 2/(t + 3/(t + …)) and
/// D = t + 1/E = φ(t)/(1 − Φ(t)), so R = 1/D and D − t = 1/E, free of cancellation.
#[inline]
fn mills_cf(t: f64) -> (f64, f64) {
    let mut f = t;
    let mut k = CF_TERMS;
    while k >= 2 {
        f = t + k as f64 / f;
        k -= 1;
    }
    (f, t + 1.0 / f)
}

/// R(t) = (1 − Φ(t))/φ(t) on [0, 3] (the polynomial).
#[inline]
fn mills_poly(t: f64) -> f64 {
    let u = t - MILLS_CENTRE;
    let mut p = MILLS_POLY[0];
    for &c in &MILLS_POLY[1..] {
        p = p * u + c;
    }
    p
}

/// The Mills ratio R(t) = (1 − Φ(t))/φ(t), t ≥ 0.
pub fn mills(t: f64) -> f64 {
    if t <= MILLS_SPLIT {
        mills_poly(t)
    } else {
        1.0 / mills_cf(t).1
    }
}

/// 1 − Φ(t) = φ(t) R(t), t ≥ 0.
#[inline]
fn upper_tail(t: f64) -> f64 {
    pdf_times(t, mills(t))
}

/// The standard normal density φ(x).
pub fn norm_pdf(x: f64) -> f64 {
    pdf_times(x.abs(), 1.0)
}

/// The standard normal CDF Φ(x), accurate in both tails.
pub fn norm_cdf(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let tail = upper_tail(x.abs());
    if x < 0.0 {
        tail
    } else {
        1.0 - tail
    }
}

/// ln Φ(x), accurate in both tails (−x²/2 − ln √(2π) − ln(φ/Φ) far below 0, ln(1 − Φ(−x))
/// without rounding 1 − Φ(−x) above).
pub fn ln_norm_cdf(x: f64) -> f64 {
    if x.is_nan() || x == f64::NEG_INFINITY {
        return x;
    }
    let t = x.abs();
    if x < -MILLS_SPLIT {
        let c = t * SPLITTER;
        let th = c - (c - t);
        let tl = t - th;
        let half_sq = (th * th) * 0.5 + tl * (th + tl * 0.5);
        return (-half_sq - LN_SQRT_2PI) - ln(mills_cf(t).1);
    }
    if x <= 0.0 {
        return ln(upper_tail(t));
    }
    let u = upper_tail(t);
    if u < 0.25 {
        ln_one_minus(u)
    } else {
        ln(1.0 - u)
    }
}

/// z Φ(z) + φ(z): expected improvement in units of σ, E[max(Z + z, 0)].
pub fn ei_unit(z: f64) -> f64 {
    if z.is_nan() {
        return z;
    }
    if z >= 0.0 {
        return z * (1.0 - upper_tail(z)) + pdf_times(z, 1.0);
    }
    let t = -z;
    if t <= MILLS_SPLIT {
        // φ(t)(1 − t R(t)); t R(t) ≤ 0.92 here.
        pdf_times(t, 1.0 - t * mills_poly(t))
    } else {
        // 1 − t/D = (D − t)/D = 1/(E D).
        let (e, d) = mills_cf(t);
        pdf_times(t, 1.0 / (e * d))
    }
}

/// γ φ(γ) / (2 Φ(γ)) − ln Φ(γ): one sampled maximum's term of max-value entropy search.
pub fn mes_term(g: f64) -> f64 {
    if g.is_nan() {
        return g;
    }
    if g > PDF_ZERO {
        // φ(γ) and ln Φ(γ) are 0 in f64.
        return 0.0;
    }
    if g >= 0.0 {
        let u = upper_tail(g);
        // The constant ½ is applied to γ first: NIR reassociates (γ·x)·½ into (γ·½)·x,
        // which differs where γφ/(2Φ) is subnormal (γ > 37.7), so both backends write it so.
        return (g * 0.5) * (pdf_times(g, 1.0) / (1.0 - u)) - ln_norm_cdf(g);
    }
    let t = -g;
    if t <= MILLS_SPLIT {
        let r = mills_poly(t);
        // φ/Φ = 1/R at −t.
        return (-t / r) * 0.5 - ln(pdf_times(t, r));
    }
    if t == f64::INFINITY {
        return t;
    }
    // −tD/2 − ln Φ(−t) with ln Φ(−t) = −t²/2 − ln √(2π) − ln D: the t²/2 cancel exactly,
    // leaving ln √(2π) + ln D − t(D − t)/2 and D − t = 1/E.
    let (e, d) = mills_cf(t);
    (LN_SQRT_2PI + ln(d)) - (t / e) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    // The reference values below are mpmath's (60 digits, rounded to the nearest double),
    // computed outside the engine by this script (mpmath 1.3):
    // import mpmath as mp
    // mp.mp.dps = 60
    // def Phi(x): return mp.ncdf(mp.mpf(x))
    // def pdf(x): x=mp.mpf(x); return mp.exp(-x*x/2)/mp.sqrt(2*mp.pi)
    // def ei(z): z=mp.mpf(z); return z*Phi(z)+pdf(z)
    // def mes(g): g=mp.mpf(g); return g*pdf(g)/(2*Phi(g)) - mp.log(Phi(g))
    // xs=[-38.0,-30.0,-20.0,-10.0,-5.0,-3.5,-3.0,-2.5,-2.0,-1.0,-0.5,0.0,0.25,0.5,1.0,2.0,2.9,3.0,3.1,5.0,8.0]
    // def f(v): return repr(float(v))
    // print("    // (x, Φ(x), ln Φ(x), φ(x))")
    // for x in xs:
    //     print(f"    ({f(x)}, {f(Phi(x))}, {f(mp.log(Phi(x)))}, {f(pdf(x))}),")
    // print("    // (z, zΦ(z) + φ(z), γφ(γ)/(2Φ(γ)) − ln Φ(γ))")
    // for x in [-30.0,-10.0,-4.0,-3.0,-2.0,-1.0,-0.1,0.0,0.3,1.0,2.5,4.0,10.0]:
    //     print(f"    ({f(x)}, {f(ei(x))}, {f(mes(x))}),")
    // print("    // (x, ln x)")
    // for x in [1.0+2**-52, 1.0-2**-53, 1.0+1e-10, 0.999999, 0.5, 2.0, 10.0, 1e-300, 1e300, 5e-324, 1.4142135623730951, 0.7071067811865476, 123.456]:
    //     print(f"    ({f(x)}, {f(mp.log(mp.mpf(x)))}),")

    // MILLS_POLY and LN_SERIES come from this script:
    // # Coefficients of src/gp/special.rs (run: python3 gen.py; mpmath 1.3).
    // import mpmath as mp
    // mp.mp.dps = 50
    // def R(t):
    //     t = mp.mpf(t)
    //     return mp.erfc(t / mp.sqrt(2)) / 2 / (mp.exp(-t * t / 2) / mp.sqrt(2 * mp.pi))
    // poly, err = mp.chebyfit(lambda u: R(u + mp.mpf(1.5)), [-1.5, 1.5], 24, error=True)
    // print("MILLS_POLY", [repr(float(p)) for p in poly], float(err))
    // print("LN_SERIES", [repr(float(mp.mpf(2) / (2 * k + 1))) for k in range(12, 0, -1)])
    // print("INV_SQRT_2PI", repr(float(1 / mp.sqrt(2 * mp.pi))))
    // print("LN_SQRT_2PI", repr(float(mp.log(mp.sqrt(2 * mp.pi)))))

    /// (x, Φ(x), ln Φ(x), φ(x)).
    #[allow(clippy::approx_constant)] // mpmath's values, as printed
    const CDF: [(f64, f64, f64, f64); 21] = [
        (-38.0, 2.88542835e-316, -726.5572160188201, 1.097221052e-314),
        (
            -30.0,
            4.906713927148187e-198,
            -454.3212439563432,
            1.4736461348785476e-196,
        ),
        (
            -20.0,
            2.7536241186062337e-89,
            -203.91715537109727,
            5.520948362159764e-88,
        ),
        (
            -10.0,
            7.619853024160525e-24,
            -53.23128515051247,
            7.694598626706419e-23,
        ),
        (
            -5.0,
            2.866515718791939e-07,
            -15.064998393988725,
            1.4867195147342977e-06,
        ),
        (
            -3.5,
            0.00023262907903552504,
            -8.366065308344092,
            0.00087268269504576,
        ),
        (
            -3.0,
            0.0013498980316300946,
            -6.607726221510349,
            0.0044318484119380075,
        ),
        (
            -2.5,
            0.006209665325776135,
            -5.08164827727869,
            0.017528300493568537,
        ),
        (
            -2.0,
            0.02275013194817921,
            -3.783184333682032,
            0.05399096651318805,
        ),
        (
            -1.0,
            0.15865525393145705,
            -1.8410216450092636,
            0.24197072451914334,
        ),
        (
            -0.5,
            0.3085375387259869,
            -1.1759117615936185,
            0.35206532676429947,
        ),
        (0.0, 0.5, -0.6931471805599453, 0.3989422804014327),
        (
            0.25,
            0.5987063256829237,
            -0.5129840754094305,
            0.3866681168028492,
        ),
        (
            0.5,
            0.6914624612740131,
            -0.3689464152886564,
            0.35206532676429947,
        ),
        (
            1.0,
            0.8413447460685429,
            -0.17275377902344988,
            0.24197072451914334,
        ),
        (
            2.0,
            0.9772498680518208,
            -0.02301290932896349,
            0.05399096651318805,
        ),
        (
            2.9,
            0.998134186699616,
            -0.0018675560981809218,
            0.0059525324197758555,
        ),
        (
            3.0,
            0.9986501019683699,
            -0.0013508099647481938,
            0.0044318484119380075,
        ),
        (
            3.1,
            0.9990323967867817,
            -0.0009680716434015497,
            0.0032668190561999195,
        ),
        (
            5.0,
            0.9999997133484281,
            -2.866516129637636e-07,
            1.4867195147342977e-06,
        ),
        (
            8.0,
            0.9999999999999993,
            -6.220960574271786e-16,
            5.052271083536892e-15,
        ),
    ];
    /// (z, zΦ(z) + φ(z), γφ(γ)/(2Φ(γ)) − ln Φ(γ)).
    #[allow(clippy::approx_constant)] // mpmath's values, as printed
    const EI_MES: [(f64, f64, f64); 13] = [
        (-30.0, 1.631956734091401e-199, 3.8223489448380414),
        (-10.0, 7.474560254589328e-25, 2.7408189806999106),
        (-4.0, 7.145258432405667e-06, 1.9088871975483488),
        (-3.0, 0.0003821543170477236, 1.6830782391146948),
        (-2.0, 0.008490702616829637, 1.409968800859191),
        (-1.0, 0.0833154705876863, 1.078454006928773),
        (-0.1, 0.35093533120471465, 0.7330237191537265),
        (0.0, 0.3989422804014327, 0.6931471805599453),
        (0.3, 0.5667612421172099, 0.5739932896303914),
        (1.0, 1.0833154705876864, 0.31655376449303907),
        (2.5, 2.5020041371791284, 0.02827630734450592),
        (4.0, 4.000007145258432, 0.00029934067231463955),
        (10.0, 10.0, 3.923497843594815e-22),
    ];
    /// (x, ln x).
    #[allow(clippy::approx_constant)] // mpmath's values, as printed
    const LN: [(f64, f64); 13] = [
        (1.0000000000000002, 2.2204460492503128e-16),
        (0.9999999999999999, -1.1102230246251565e-16),
        (1.0000000001, 1.000000082690371e-10),
        (0.999999, -1.000000500029089e-06),
        (0.5, -0.6931471805599453),
        (2.0, 0.6931471805599453),
        (10.0, 2.302585092994046),
        (1e-300, -690.7755278982137),
        (1e+300, 690.7755278982137),
        (5e-324, -744.4400719213812),
        (1.4142135623730951, 0.3465735902799727),
        (0.7071067811865476, -0.3465735902799726),
        (123.456, 4.815884817283264),
    ];

    /// |got − want| / |want| (0 where both are 0).
    fn rel(got: f64, want: f64) -> f64 {
        if got == want {
            0.0
        } else {
            (got - want).abs() / want.abs()
        }
    }

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a:e} vs {b:e}");
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn cdf_log_cdf_and_pdf_match_mpmath_in_the_body_and_both_tails() {
        for (x, cdf, lncdf, pdf) in CDF {
            // Φ(−38) and φ(−38) are subnormal: exact only to their absolute rounding.
            if cdf < f64::MIN_POSITIVE {
                assert!(
                    (norm_cdf(x) - cdf).abs() <= 2.0 * 5e-324,
                    "Φ({x}) = {:e}",
                    norm_cdf(x)
                );
                assert!(
                    (norm_pdf(x) - pdf).abs() <= 2.0 * 5e-324,
                    "φ({x}) = {:e}",
                    norm_pdf(x)
                );
            } else {
                assert!(
                    rel(norm_cdf(x), cdf) <= 1e-15,
                    "Φ({x}) = {:e}, want {cdf:e}",
                    norm_cdf(x)
                );
                assert!(
                    rel(norm_pdf(x), pdf) <= 1e-15,
                    "φ({x}) = {:e}, want {pdf:e}",
                    norm_pdf(x)
                );
            }
            assert!(
                rel(ln_norm_cdf(x), lncdf) <= 1e-15,
                "ln Φ({x}) = {:e}, want {lncdf:e}",
                ln_norm_cdf(x)
            );
        }
    }

    #[test]
    fn ei_and_mes_terms_match_mpmath() {
        for (z, ei, mes) in EI_MES {
            assert!(
                rel(ei_unit(z), ei) <= 1e-14,
                "ei({z}) = {:e}, want {ei:e}",
                ei_unit(z)
            );
            assert!(
                rel(mes_term(z), mes) <= 1e-14,
                "mes({z}) = {:e}, want {mes:e}",
                mes_term(z)
            );
        }
    }

    #[test]
    fn ln_matches_mpmath_near_one_and_at_the_ends() {
        for (x, want) in LN {
            assert!(
                ulps(ln(x), want) <= 1,
                "ln({x:e}) = {:e}, want {want:e}",
                ln(x)
            );
        }
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(ln(0.0), f64::NEG_INFINITY);
        assert_eq!(ln(f64::INFINITY), f64::INFINITY);
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
    }

    #[test]
    fn ln_is_within_two_ulp_of_libm_everywhere() {
        // glibc's log is correctly rounded in practice: the bound is ours.
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut exact = 0;
        let n = 200_000;
        for i in 0..n {
            let x: f64 = match i % 3 {
                0 => rng.gen_range(0.5..2.0),
                1 => 10f64.powf(rng.gen_range(-307.0..308.0)),
                _ => f64::from_bits(rng.gen_range(1..0x7ff0_0000_0000_0000u64)),
            };
            let d = ulps(ln(x), x.ln());
            exact += usize::from(d == 0);
            assert!(
                d <= 2,
                "ln({x:e}) = {:e}, libm {:e}: {d} ulp",
                ln(x),
                x.ln()
            );
        }
        assert!(exact * 10 > n * 7, "{exact} of {n} exact");
    }

    #[test]
    fn the_tails_are_continuous_where_the_methods_meet() {
        // At ±3 the polynomial hands over to the continued fraction, at 0 the two tails meet.
        for x in [-MILLS_SPLIT, 0.0, MILLS_SPLIT] {
            let (a, b) = (x - 1e-12, x + 1e-12);
            for f in [norm_cdf, ln_norm_cdf, ei_unit, mes_term] {
                assert!(rel(f(a), f(b)) < 1e-11, "at {x}: {:e} vs {:e}", f(a), f(b));
            }
        }
        assert!(norm_cdf(f64::NEG_INFINITY) == 0.0 && norm_cdf(f64::INFINITY) == 1.0);
        assert_eq!(ln_norm_cdf(f64::NEG_INFINITY), f64::NEG_INFINITY);
        assert_eq!(ei_unit(f64::INFINITY), f64::INFINITY);
        assert_eq!(mes_term(f64::INFINITY), 0.0);
        assert_eq!(mes_term(f64::NEG_INFINITY), f64::INFINITY);
        assert!(norm_cdf(f64::NAN).is_nan() && mes_term(f64::NAN).is_nan());
    }
}
