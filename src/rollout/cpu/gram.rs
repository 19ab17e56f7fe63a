//! A path's Gram products v_a · v_j (a < j), all of them in one pass over register tiles.
//!
//! Each product is [`crate::gp::dot`]'s: eight accumulators (accumulator r adds the
//! products of the elements 8c + r, chunk after chunk), the tail left to right from −0.0,
//! then the combine plus the tail. Computed one step at a time (step j's v against every
//! earlier step's, [`crate::simd::dots`]), every product loads both its operands' chunks:
//! five loads for four multiply-adds where four lanes share v_j. A tile of two steps
//! j, j + 1 against four earlier steps loads six registers for eight multiply-adds, which
//! leaves the core's multipliers and adders, not its loads, as the bound.
//!
//! The tile runs its accumulators four lanes at a time (lanes 0–3 of every product over
//! all chunks, then lanes 4–7), so that its eight products' accumulators fit in AVX's
//! sixteen registers. Each lane still adds its own elements in chunk order, with multiply
//! and add as separate roundings: the bits of `gp::dot`.

use crate::simd::{Level, Operands, Simd};

/// Where the product of steps a < j goes: j by j, as [`crate::gp::Kernel::path_values`]
/// lays out the pairs.
#[inline(always)]
fn at(a: usize, j: usize) -> usize {
    j * (j - 1) / 2 + a
}

/// `out[j (j − 1) / 2 + a]` = `gp::dot(vs[j], vs[a])` over the first n elements, for every
/// a < j < `vs.len()`, bit for bit.
///
/// # Panics
/// If a v holds fewer than n elements or `out` fewer than the pairs.
pub fn path_gram<Y: Operands + ?Sized>(simd: Simd, vs: &Y, n: usize, out: &mut [f64]) {
    let d = vs.count();
    assert!(
        out.len() >= d * d.saturating_sub(1) / 2,
        "one output per pair"
    );
    match simd.level() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs.
        Level::Avx => unsafe { x86::gram_avx(vs, n, out) },
        // Step by step (`dots`: gp::dot itself at the scalar level). AVX-512 does a whole
        // product's eight accumulators in one register, and its multiplies and adds share
        // two ports: the per-step kernel is not load-bound there.
        _ => {
            for j in 1..d {
                let row = at(0, j);
                let earlier = First { ys: vs, count: j };
                crate::simd::dots(simd, &vs.get(j, n)[..n], &earlier, &mut out[row..row + j]);
            }
        }
    }
}

/// The first `count` operands of `ys`.
struct First<'a, Y: ?Sized> {
    ys: &'a Y,
    count: usize,
}

impl<Y: Operands + ?Sized> Operands for First<'_, Y> {
    #[inline(always)]
    fn count(&self) -> usize {
        self.count
    }
    #[inline(always)]
    fn get(&self, k: usize, n: usize) -> &[f64] {
        assert!(k < self.count);
        self.ys.get(k, n)
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::at;
    use crate::simd::x86::finish_avx;
    use crate::simd::Operands;

    /// The accumulators (lanes 0–3, lanes 4–7) of the products of `xs[q]` with `ys[a]`
    /// over the first `chunks` × 8 elements: lanes 0–3 of every product over all chunks,
    /// then lanes 4–7 (KJ × KA registers of accumulators at a time).
    ///
    /// # Safety
    /// The CPU runs AVX; every pointer addresses ≥ chunks × 8 f64.
    #[target_feature(enable = "avx")]
    #[inline]
    // Index loops on purpose: each index addresses several arrays of registers, and
    // iterator adaptors would bring closures (see below).
    #[allow(clippy::needless_range_loop)]
    unsafe fn tile<const KJ: usize, const KA: usize>(
        xs: [*const f64; KJ],
        ys: [*const f64; KA],
        chunks: usize,
    ) -> [[[__m256d; 2]; KA]; KJ] {
        let mut out = [[[_mm256_setzero_pd(); 2]; KA]; KJ];
        for pass in 0..2 {
            let mut acc = [[_mm256_setzero_pd(); KA]; KJ];
            for c in 0..chunks {
                let off = 8 * c + 4 * pass;
                // SAFETY: off + 4 ≤ chunks × 8 (the caller's bound). (Loops, not closures,
                // in this file: a closure does not inherit the function's target features,
                // and left as a call it passes every register through memory.)
                let mut xv = [_mm256_setzero_pd(); KJ];
                for q in 0..KJ {
                    xv[q] = unsafe { _mm256_loadu_pd(xs[q].add(off)) };
                }
                for (a, &y) in ys.iter().enumerate() {
                    let yv = unsafe { _mm256_loadu_pd(y.add(off)) };
                    for q in 0..KJ {
                        // acc += x·y as two roundings, as gp::dot does.
                        acc[q][a] = _mm256_add_pd(acc[q][a], _mm256_mul_pd(xv[q], yv));
                    }
                }
            }
            for q in 0..KJ {
                for a in 0..KA {
                    out[q][a][pass] = acc[q][a];
                }
            }
        }
        out
    }

    /// The products of steps `js` with steps `a0..a0 + KA`, written to `out`.
    ///
    /// # Safety
    /// The CPU runs AVX; every v holds ≥ n f64.
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn tile_into<Y: Operands + ?Sized, const KJ: usize, const KA: usize>(
        vs: &Y,
        n: usize,
        js: [usize; KJ],
        a0: usize,
        out: &mut [f64],
    ) {
        let body = n - n % 8;
        let mut xs: [&[f64]; KJ] = [&[]; KJ];
        let mut xp = [std::ptr::null(); KJ];
        for q in 0..KJ {
            xs[q] = &vs.get(js[q], n)[..n];
            xp[q] = xs[q].as_ptr();
        }
        let mut ys: [&[f64]; KA] = [&[]; KA];
        let mut yp = [std::ptr::null(); KA];
        for a in 0..KA {
            ys[a] = &vs.get(a0 + a, n)[..n];
            yp[a] = ys[a].as_ptr();
        }
        // SAFETY: every operand holds n ≥ body elements.
        let acc = unsafe { tile::<KJ, KA>(xp, yp, body / 8) };
        for q in 0..KJ {
            if let Ok(four) = <&[[__m256d; 2]; 4]>::try_from(&acc[q][..]) {
                // A row of four: the combines and tails one product per lane.
                let ptrs: &[*const f64; 4] = (&yp[..]).try_into().expect("KA = 4 here");
                let row = at(a0, js[q]);
                let out: &mut [f64; 4] = (&mut out[row..row + 4]).try_into().expect("4 pairs");
                // SAFETY: every operand holds n elements.
                unsafe { finish_avx(four, &xs[q][body..], ptrs, body, out) };
                continue;
            }
            for a in 0..KA {
                let mut lanes = [0.0; 8];
                // SAFETY: lanes holds 8 f64.
                unsafe {
                    _mm256_storeu_pd(lanes.as_mut_ptr(), acc[q][a][0]);
                    _mm256_storeu_pd(lanes.as_mut_ptr().add(4), acc[q][a][1]);
                }
                out[at(a0 + a, js[q])] =
                    crate::simd::finish(&lanes, &xs[q][body..], &ys[a][body..]);
            }
        }
    }

    /// The products of steps `js` with the steps 0..a_end, four at a time.
    ///
    /// # Safety
    /// The CPU runs AVX; every v holds ≥ n f64.
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn row_into<Y: Operands + ?Sized, const KJ: usize>(
        vs: &Y,
        n: usize,
        js: [usize; KJ],
        a_end: usize,
        out: &mut [f64],
    ) {
        let mut a0 = 0;
        // SAFETY (all calls): the caller's guarantees.
        while a0 + 4 <= a_end {
            unsafe { tile_into::<Y, KJ, 4>(vs, n, js, a0, out) };
            a0 += 4;
        }
        unsafe {
            match a_end - a0 {
                0 => {}
                1 => tile_into::<Y, KJ, 1>(vs, n, js, a0, out),
                2 => tile_into::<Y, KJ, 2>(vs, n, js, a0, out),
                _ => tile_into::<Y, KJ, 3>(vs, n, js, a0, out),
            }
        }
    }

    /// [`super::path_gram`] on AVX: steps j and j + 1 against the steps before j in tiles
    /// of 2 × 4 (six loads for eight multiply-adds), then j + 1 against j.
    ///
    /// # Safety
    /// The CPU runs AVX; every v holds ≥ n f64 and `out` every pair.
    #[target_feature(enable = "avx")]
    pub unsafe fn gram_avx<Y: Operands + ?Sized>(vs: &Y, n: usize, out: &mut [f64]) {
        let d = vs.count();
        let mut j = 1;
        // SAFETY (all calls): the caller's guarantees.
        while j < d {
            if j + 1 < d {
                unsafe {
                    row_into::<Y, 2>(vs, n, [j, j + 1], j, out);
                    tile_into::<Y, 1, 1>(vs, n, [j + 1], j, out);
                }
                j += 2;
            } else {
                unsafe { row_into::<Y, 1>(vs, n, [j], j, out) };
                j += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn tiles_equal_gp_dot_bit_for_bit_at_every_level() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        // Mixed magnitudes and signs, so that a changed order shows in the bits.
        let mut value = || {
            let m: f64 = rng.gen_range(-1.0..1.0);
            m * 10f64.powi(rng.gen_range(-6..6))
        };
        for d in [0usize, 1, 2, 3, 4, 5, 6, 9, 10, 24, 25] {
            for n in [0usize, 1, 7, 8, 9, 23, 64, 101] {
                // Operands longer than n: only the first n elements may be read.
                let vs: Vec<Vec<f64>> = (0..d)
                    .map(|k| (0..n + k % 3).map(|_| value()).collect())
                    .collect();
                let refs: Vec<&[f64]> = vs.iter().map(Vec::as_slice).collect();
                let mut want = Vec::new();
                for j in 1..d {
                    for a in 0..j {
                        want.push(crate::gp::dot(&vs[j][..n], &vs[a][..n]).to_bits());
                    }
                }
                for simd in Simd::available() {
                    let mut out = vec![f64::NAN; want.len()];
                    path_gram(simd, &refs[..], n, &mut out);
                    let got: Vec<u64> = out.iter().map(|v| v.to_bits()).collect();
                    assert_eq!(got, want, "d = {d}, n = {n}, level {}", simd.level());
                }
            }
        }
    }
}
