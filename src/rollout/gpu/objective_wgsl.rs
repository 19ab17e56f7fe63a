//! The objectives' WGSL: [`crate::gp::special`] and
//! [`crate::rollout::objective::Objective::step_reward`] operation for operation, generated
//! from the same constants (printed as shortest round-trip decimals, which parse back to
//! the same doubles), so that the f64 shader's rewards are the CPU's bit for bit.
//!
//! In f64 `ln` is built from + − × ÷ (DESIGN.md's f64 trap: no f64 `log`); in f32 it is the
//! hardware's `log`, as the f32 `kexp` is the hardware's `exp`. The rest is the same code
//! in either precision.

use crate::gp::kexp::{LN2_HI, LN2_LO};
use crate::gp::special::{
    CF_TERMS, INV_SQRT_2PI, LN_SERIES, LN_SQRT_2PI, MILLS_CENTRE, MILLS_POLY, MILLS_SPLIT,
    PDF_ZERO, SPLITTER, SQRT2,
};

/// A double as a WGSL literal that parses back to it.
fn lit(x: f64) -> String {
    let s = format!("{x:?}");
    debug_assert!(s.parse::<f64>().map(f64::to_bits) == Ok(x.to_bits()));
    s
}

/// `p = p * {var} + c;` for every coefficient after the first: Horner.
fn horner(var: &str, coeffs: &[f64]) -> String {
    let mut s = format!("    var p: real = {};\n", lit(coeffs[0]));
    for &c in &coeffs[1..] {
        s += &format!("    p = p * {var} + {};\n", lit(c));
    }
    s
}

/// `special::ln` in f64: the same exact scaling steps, unrolled.
pub(super) fn ln_f64() -> String {
    let pow2 = |p: i32| lit(f64::from_bits(((1023 + p) as u64) << 52));
    let mut s = String::from(
        "fn sp_ln(x: real) -> real {
    if (!(x >= 0.0)) {
        return real(bitcast<f32>(0x7fc00000u));
    }
    if (x == 0.0) {
        return real(bitcast<f32>(0xff800000u));
    }
    if (x > 1.7976931348623157e308) {
        return x;
    }
    var m = x;
    var k: real = 0.0;
",
    );
    s += &format!(
        "    if (m < {}) {{\n        m = m * {};\n        k = k - 600.0;\n    }}\n",
        pow2(-1000),
        pow2(600)
    );
    let steps = [512, 256, 128, 64, 32, 16, 8, 4, 2, 1];
    for p in steps {
        s += &format!(
            "    if (m >= {}) {{\n        m = m * {};\n        k = k + {p}.0;\n    }}\n",
            pow2(p),
            pow2(-p)
        );
    }
    for p in steps {
        s += &format!(
            "    if (m < {}) {{\n        m = m * {};\n        k = k - {p}.0;\n    }}\n",
            pow2(1 - p),
            pow2(p)
        );
    }
    s += &format!(
        "    if (m > {sqrt2}) {{
        m = m * 0.5;
        k = k + 1.0;
    }}
    let lnm = sp_ln_series((m - 1.0) / (m + 1.0));
    return k * {hi} + (lnm + k * {lo});
}}
",
        sqrt2 = lit(SQRT2),
        hi = lit(LN2_HI),
        lo = lit(LN2_LO),
    );
    s
}

/// The f32 `ln`: the hardware's.
pub(super) const LN_F32: &str = "fn sp_ln(x: real) -> real {
    return log(x);
}
";

/// The functions after `ln`, in `special`'s order of operations.
pub(super) fn special() -> String {
    format!(
        "fn sp_ln_series(s: real) -> real {{
    let s2 = s * s;
{ln_series}    // s^3 p, not s (s2 p): NIR would factor 2s + s (s2 p) (special::ln_series).
    let s3 = s * s2;
    return 2.0 * s + s3 * p;
}}

fn sp_ln_one_minus(u: real) -> real {{
    return sp_ln_series(-u / (2.0 - u));
}}

fn sp_pdf_times(t: real, f: real) -> real {{
    if (t > {pdf_zero}) {{
        return 0.0;
    }}
    let c = t * {splitter};
    let th = c - (c - t);
    let tl = t - th;
    let half = (th * th) * 0.25;
    let rest = tl * (th + tl * 0.5);
    return ((({inv_sqrt_2pi} * kexp(-rest)) * f) * kexp(-half)) * kexp(-half);
}}

// (E, D) of the Mills ratio's continued fraction, unrolled: llvmpipe (lavapipe) ends an
// invocation's loops after 65,535 iterations in all, which a rollout of max-value entropy
// steps (M terms of two fractions each) reached.
fn sp_mills_cf(t: real) -> vec2<real> {{
    var f = t;
{cf}    return vec2<real>(f, t + 1.0 / f);
}}

fn sp_mills_poly(t: real) -> real {{
    let u = t - {centre};
{mills}    return p;
}}

fn sp_mills(t: real) -> real {{
    if (t <= {split}) {{
        return sp_mills_poly(t);
    }}
    return 1.0 / sp_mills_cf(t).y;
}}

fn sp_upper_tail(t: real) -> real {{
    return sp_pdf_times(t, sp_mills(t));
}}

fn sp_ln_norm_cdf(x: real) -> real {{
    let t = abs(x);
    if (x < -{split}) {{
        let c = t * {splitter};
        let th = c - (c - t);
        let tl = t - th;
        let half_sq = (th * th) * 0.5 + tl * (th + tl * 0.5);
        return (-half_sq - {ln_sqrt_2pi}) - sp_ln(sp_mills_cf(t).y);
    }}
    if (x <= 0.0) {{
        return sp_ln(sp_upper_tail(t));
    }}
    let u = sp_upper_tail(t);
    if (u < 0.25) {{
        return sp_ln_one_minus(u);
    }}
    return sp_ln(1.0 - u);
}}

fn sp_ei_unit(z: real) -> real {{
    if (z >= 0.0) {{
        return z * (1.0 - sp_upper_tail(z)) + sp_pdf_times(z, 1.0);
    }}
    let t = -z;
    if (t <= {split}) {{
        return sp_pdf_times(t, 1.0 - t * sp_mills_poly(t));
    }}
    let ed = sp_mills_cf(t);
    return sp_pdf_times(t, 1.0 / (ed.x * ed.y));
}}

// Finite arguments only (the rewards never pass others).
fn sp_mes_term(g: real) -> real {{
    if (g > {pdf_zero}) {{
        return 0.0;
    }}
    if (g >= 0.0) {{
        let u = sp_upper_tail(g);
        return (g * 0.5) * (sp_pdf_times(g, 1.0) / (1.0 - u)) - sp_ln_norm_cdf(g);
    }}
    let t = -g;
    if (t <= {split}) {{
        let r = sp_mills_poly(t);
        return (-t / r) * 0.5 - sp_ln(sp_pdf_times(t, r));
    }}
    let ed = sp_mills_cf(t);
    return ({ln_sqrt_2pi} + sp_ln(ed.y)) - (t / ed.x) * 0.5;
}}
",
        ln_series = horner("s2", &LN_SERIES),
        mills = horner("u", &MILLS_POLY),
        pdf_zero = lit(PDF_ZERO),
        splitter = lit(SPLITTER),
        inv_sqrt_2pi = lit(INV_SQRT_2PI),
        ln_sqrt_2pi = lit(LN_SQRT_2PI),
        cf = (2..=CF_TERMS)
            .rev()
            .map(|k| format!("    f = t + {k}.0 / f;\n"))
            .collect::<String>(),
        centre = lit(MILLS_CENTRE),
        split = lit(MILLS_SPLIT),
    )
}

/// `Objective::step_reward` (after [`special`]).
pub(super) fn step_reward() -> String {
    format!(
        "// Objective::step_reward of belief b: mean, latent variance lat_var, noise variance. The
// belief's fields are read in place (a copy of BeliefMeta indexed by k, 64 maxima, gave
// lavapipe's rollouts wrong rewards after a few steps).
fn step_reward(b: u32, mean: real, lat_var: real, noise: real) -> real {{
    switch beliefs[b].reward_kind {{
        case 0u: {{
            return mean + beliefs[b].c * sqrt(lat_var + noise);
        }}
        case 1u: {{
            return mean + beliefs[b].c * (lat_var + noise);
        }}
        case 2u: {{
            return 0.5 * sp_ln((lat_var + noise) / noise);
        }}
        case 3u: {{
            let d = (mean - beliefs[b].objective[0]) - beliefs[b].objective[1];
            if (!(lat_var > 0.0)) {{
                return max(d, 0.0);
            }}
            let sd = sqrt(lat_var);
            let z = d / sd;
            if (z > {pdf_zero}) {{
                return d;
            }}
            if (z < -{pdf_zero}) {{
                return 0.0;
            }}
            return sd * sp_ei_unit(z);
        }}
        default: {{
            if (!(lat_var > 0.0)) {{
                return 0.0;
            }}
            let sd = sqrt(lat_var);
            let count = u32(beliefs[b].objective[2]);
            var acc: real = 0.0;
            for (var k = 0u; k < count; k++) {{
                acc = acc + sp_mes_term((beliefs[b].maxima[k] - mean) / sd);
            }}
            return acc / beliefs[b].objective[2];
        }}
    }}
}}
",
        pdf_zero = lit(PDF_ZERO),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_round_trip_and_name_every_constant() {
        let s = ln_f64() + &special() + &step_reward();
        for x in MILLS_POLY.iter().chain(&LN_SERIES) {
            assert!(s.contains(&lit(*x)), "{x:?} missing");
        }
        for x in [INV_SQRT_2PI, LN_SQRT_2PI, SPLITTER, SQRT2, LN2_HI, LN2_LO] {
            assert!(s.contains(&lit(x)), "{x:?} missing");
        }
        // The f64 source calls no transcendental (log, exp, pow) of its own.
        for f in ["log(", "exp(", "pow("] {
            assert!(
                !s.replace("kexp(", "").contains(f),
                "the f64 objective source calls {f}"
            );
        }
    }
}
