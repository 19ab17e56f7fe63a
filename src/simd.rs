//! Dot-product kernels (the CPU backend's, and the ground-truth and map posteriors'):
//! explicit SIMD with run-time dispatch, bit for bit equal to [`crate::gp::dot`] on every
//! instruction set. Also the kernel values ([`kernel_values`], [`kernel_path_values`]):
//! portable code compiled once per level, bit for bit [`crate::gp::Kernel::eval`].
//!
//! `gp::dot` fixes its summation order: eight accumulators, accumulator i adding the
//! products of the elements ≡ i (mod 8) in index order, the tail (n mod 8 elements) summed
//! left to right, then ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7)) + tail. The GPU's
//! f64 shader follows the same order, and same seed + config must give the same trajectory
//! on every machine, so no kernel here may change it. A SIMD lane therefore holds one of the
//! eight accumulators (an AVX-512 register all eight, two AVX registers, four SSE2 ones),
//! every lane does exactly the scalar additions in the scalar order, and multiply and add
//! stay separate instructions (never FMA: it rounds once where the scalar code rounds
//! twice). The tail and the final combine are the scalar code itself.
//!
//! One such dot product is bound by the latency of its eight add chains (an add every four
//! cycles per chain), whatever the vector width — which is why `-C target-cpu=native` did
//! not help. The speed comes from computing several independent dot products at once
//! (the path's Gram products, the rows of a multi-cell triangular solve): K dots share the
//! loads of their common operand and give the core K × 8 independent chains.

use std::fmt;

use crate::gp::{dot, Kernel};

/// An instruction-set level of the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Portable Rust ([`crate::gp::dot`] itself); the reference.
    Scalar,
    /// 128-bit SSE2 (every x86-64 CPU).
    Sse2,
    /// 256-bit AVX (the f64 arithmetic AVX2 machines run; AVX2 proper adds integer ops).
    Avx,
    /// 512-bit AVX-512F.
    Avx512,
}

impl Level {
    /// Every level, slowest first.
    pub const ALL: [Level; 4] = [Level::Scalar, Level::Sse2, Level::Avx, Level::Avx512];

    /// The name `GPOMCP_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Sse2 => "sse2",
            Level::Avx => "avx",
            Level::Avx512 => "avx512",
        }
    }

    /// Whether this CPU runs the level.
    pub fn is_available(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Sse2 => std::arch::is_x86_feature_detected!("sse2"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx => std::arch::is_x86_feature_detected!("avx"),
            #[cfg(target_arch = "x86_64")]
            // (Every AVX-512F CPU runs AVX too; checked, since the level borrows AVX
            // kernels: `substitute`, the finish of `finish_avx512`'s halves.)
            Level::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A kernel level this CPU is known to run: only [`Simd::new`] (which checks) and
/// [`Simd::best`] make one, so dispatching on it never executes an unsupported instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simd(Level);

/// The environment variable that picks the kernels: `auto` (default) or a level's name.
pub const SIMD_ENV: &str = "GPOMCP_SIMD";

/// A bad `GPOMCP_SIMD`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdError {
    #[error("{SIMD_ENV}={value:?} is not one of auto, scalar, sse2, avx, avx512")]
    Unknown { value: String },
    #[error("{SIMD_ENV}={value:?}: this CPU has no {value} instructions (available: {available})")]
    Unavailable { value: String, available: String },
}

impl Simd {
    /// The portable scalar kernels, on every machine.
    pub const SCALAR: Simd = Simd(Level::Scalar);

    /// `level` if this CPU runs it.
    pub fn new(level: Level) -> Option<Simd> {
        level.is_available().then_some(Simd(level))
    }

    /// The fastest level this CPU runs. AVX-512 is preferred to AVX: on the development
    /// machine (Skylake-SP) it is the faster of the two for these kernels (BENCHMARKS.md),
    /// and the results are the same bits either way.
    pub fn best() -> Simd {
        Level::ALL
            .iter()
            .rev()
            .find_map(|&l| Simd::new(l))
            .unwrap_or(Simd::SCALAR)
    }

    /// Every level this CPU runs, slowest first.
    pub fn available() -> Vec<Simd> {
        Level::ALL.iter().filter_map(|&l| Simd::new(l)).collect()
    }

    pub fn level(self) -> Level {
        self.0
    }

    /// The level a `GPOMCP_SIMD` value asks for (`None` or `auto`: [`Simd::best`]).
    pub fn parse(value: Option<&str>) -> Result<Simd, SimdError> {
        let v = match value {
            None => return Ok(Simd::best()),
            Some(v) => v.trim(),
        };
        if v.eq_ignore_ascii_case("auto") {
            return Ok(Simd::best());
        }
        let level = Level::ALL
            .into_iter()
            .find(|l| v.eq_ignore_ascii_case(l.name()))
            .ok_or_else(|| SimdError::Unknown {
                value: v.to_string(),
            })?;
        Simd::new(level).ok_or_else(|| SimdError::Unavailable {
            value: v.to_string(),
            available: Simd::available()
                .iter()
                .map(|s| s.0.name())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// The level `GPOMCP_SIMD` asks for, or [`Simd::best`] if it names none this CPU
    /// runs. Every level gives the same bits, so this only affects speed; the entry points
    /// (the CLI, `make_backend`) refuse a bad value with [`Simd::from_env`] first.
    pub fn from_env_or_best() -> Simd {
        Simd::from_env().unwrap_or_else(|_| Simd::best())
    }

    /// The level `GPOMCP_SIMD` asks for.
    pub fn from_env() -> Result<Simd, SimdError> {
        match std::env::var(SIMD_ENV) {
            Ok(v) => Simd::parse(Some(&v)),
            Err(std::env::VarError::NotPresent) => Simd::parse(None),
            Err(std::env::VarError::NotUnicode(v)) => Err(SimdError::Unknown {
                value: v.to_string_lossy().into_owned(),
            }),
        }
    }
}

/// The operands of [`dots`]: where operand k starts, all checked to hold ≥ n elements.
pub trait Operands {
    /// Number of operands.
    fn count(&self) -> usize;
    /// Operand k, or a panic if it holds fewer than `n` elements.
    fn get(&self, k: usize, n: usize) -> &[f64];
}

impl Operands for [&[f64]] {
    #[inline(always)]
    fn count(&self) -> usize {
        self.len()
    }
    #[inline(always)]
    fn get(&self, k: usize, n: usize) -> &[f64] {
        let y = self[k];
        assert!(y.len() >= n, "operand {k} has {} < {n} elements", y.len());
        y
    }
}

/// `count` operands in one buffer: operand k starts at `k * stride` (rows of a matrix).
#[derive(Debug, Clone, Copy)]
pub struct Strided<'a> {
    pub data: &'a [f64],
    pub stride: usize,
    pub count: usize,
}

impl Operands for Strided<'_> {
    #[inline(always)]
    fn count(&self) -> usize {
        self.count
    }
    #[inline(always)]
    fn get(&self, k: usize, n: usize) -> &[f64] {
        assert!(k < self.count);
        &self.data[k * self.stride..k * self.stride + n]
    }
}

/// `out[k] = gp::dot(x, y_k)` for every operand y_k of `ys` (only its first `x.len()`
/// elements are read), bit for bit.
///
/// # Panics
/// If `out.len()` differs from the number of operands or an operand is shorter than `x`.
#[inline]
pub fn dots<Y: Operands + ?Sized>(simd: Simd, x: &[f64], ys: &Y, out: &mut [f64]) {
    assert_eq!(out.len(), ys.count(), "one output per operand");
    match simd.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs (see `Simd::new`).
        Level::Avx512 => unsafe { x86::avx512::dots(x, ys, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Avx => unsafe { x86::avx::dots(x, ys, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Sse2 => unsafe { x86::sse2::dots(x, ys, out) },
        _ => {
            let n = x.len();
            for (k, o) in out.iter_mut().enumerate() {
                *o = dot(x, ys.get(k, n));
            }
        }
    }
}

/// `gp::dot(x, y)` on `simd`'s kernels (one dot product: no faster than `gp::dot`, for
/// callers that have only one).
#[inline]
pub fn dot1(simd: Simd, x: &[f64], y: &[f64]) -> f64 {
    let mut out = [0.0];
    dots(simd, x, &[y][..], &mut out);
    out[0]
}

/// `out[a]` = k(x_a, b) for the points x_a = `(xs[0][a], xs[1][a], xs[2][a])`, a <
/// `out.len()`: [`Kernel::values`] compiled for `simd`'s instruction set. Its loop has no
/// branches and uses only + − × and bit shifts (the kernel's `exp` is [`crate::gp::kexp`]),
/// each exactly rounded, so the compiler runs a register of points at a time with the
/// scalar code's operations in the scalar code's order: the same bits at every level,
/// without hand-written intrinsics. (SSE2 is x86-64's baseline, so at that level the
/// portable build of the loop already is the SSE2 one.)
#[inline]
pub fn kernel_values(simd: Simd, kernel: &Kernel, xs: [&[f64]; 3], b: &[f64; 3], out: &mut [f64]) {
    match simd.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs (see `Simd::new`).
        Level::Avx512 => unsafe { x86::kernel_values_avx512(kernel, xs, b, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Avx => unsafe { x86::kernel_values_avx(kernel, xs, b, out) },
        _ => kernel.values(xs, b, out),
    }
}

/// k(x_a, x_j) of every pair a < j of a path's `d` points, j by j:
/// [`Kernel::path_values`] compiled for `simd`'s instruction set, as [`kernel_values`].
#[inline]
pub fn kernel_path_values(simd: Simd, kernel: &Kernel, xs: [&[f64]; 3], d: usize, out: &mut [f64]) {
    match simd.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs (see `Simd::new`).
        Level::Avx512 => unsafe { x86::kernel_path_values_avx512(kernel, xs, d, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Avx => unsafe { x86::kernel_path_values_avx(kernel, xs, d, out) },
        _ => kernel.path_values(xs, d, out),
    }
}

/// Forward substitution of one vector over `rows`: for each i in turn, `v[i]` =
/// (`v[i]` − dot(L_i[..i], `v[..i]`)) / L_ii, with L packed by rows in `l` (row i at
/// i (i + 1) / 2, as [`crate::gp::Gp::factor_packed`]) and dot [`crate::gp::dot`]'s
/// arithmetic bit for bit: what [`dot1`] row after row computes, as one call. A cell
/// computed from scratch spends ~30 cycles a row waiting on the previous entry; a call,
/// a dispatch and a spill of the accumulators through memory per row were on that path.
///
/// # Panics
/// If `l` holds fewer than the rows' entries or `v` fewer than `rows.end`.
pub fn substitute(simd: Simd, l: &[f64], v: &mut [f64], rows: std::ops::Range<usize>) {
    if rows.is_empty() {
        return;
    }
    let end = rows.end;
    assert!(
        l.len() >= end * (end + 1) / 2 && v.len() >= end,
        "substitute: rows up to {end} need {} entries of L and {end} of v",
        end * (end + 1) / 2
    );
    match simd.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs, and the AVX-512 level only
        // on CPUs that run AVX (`Level::is_available`); the bounds are checked above. (One
        // product per row: AVX-512's wider registers would only cover fewer chunks.)
        Level::Avx | Level::Avx512 => unsafe { x86::substitute_avx(l, v, rows) },
        _ => {
            for i in rows {
                let li = &l[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
                v[i] = (v[i] - dot1(simd, &li[..i], &v[..i])) / li[i];
            }
        }
    }
}

/// One column of the path solve ([`crate::rollout::cpu::path::PathSolver`]), lanes over the later steps:
/// for every j in `j0..j1`, `out[j] = (kn_row[j] − dot(row, w_j)) / pivot`, where w_j[i] =
/// `rows[i * stride + j]` for i < `row.len()` and dot is [`crate::gp::dot`]'s arithmetic
/// bit for bit — here each SIMD lane is one j and does the scalar code's every operation in
/// its order (eight accumulators by index mod 8, the tail from −0.0 as `Iterator::sum`
/// starts, the same combine), so no horizontal sums and no per-dot set-up remain.
///
/// The vector levels compute whole registers: entries from `j1` up to the next multiple of
/// the lane count past `j0` are written too, by the same formula from the same buffers
/// (the path solver keeps those pad entries zero, so they stay zero).
///
/// # Panics
/// If a buffer is shorter than the entries the widest level would touch: `rows` needs
/// `row.len() * stride`, `kn_row` and `out` need `j0 + 8⌈(j1 − j0)/8⌉`, which must be
/// ≤ `stride`.
#[allow(clippy::too_many_arguments)]
pub fn solve_column(
    simd: Simd,
    row: &[f64],
    rows: &[f64],
    stride: usize,
    kn_row: &[f64],
    pivot: f64,
    out: &mut [f64],
    (j0, j1): (usize, usize),
) {
    if j1 <= j0 {
        return;
    }
    let end = j0 + (j1 - j0).div_ceil(8) * 8;
    assert!(
        end <= stride && kn_row.len() >= end && out.len() >= end,
        "solve_column: lanes {j0}..{end} exceed stride {stride} or the buffers"
    );
    assert!(
        rows.len() >= row.len() * stride,
        "solve_column: rows too short"
    );
    match simd.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` holds only levels this CPU runs; the bounds are checked above
        // for the widest register (8 lanes), which covers every level's overrun.
        Level::Avx512 => unsafe {
            x86::avx512::solve_column(
                row,
                rows.as_ptr(),
                stride,
                kn_row.as_ptr(),
                pivot,
                out.as_mut_ptr(),
                j0,
                j1,
            )
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Avx => unsafe {
            x86::avx::solve_column(
                row,
                rows.as_ptr(),
                stride,
                kn_row.as_ptr(),
                pivot,
                out.as_mut_ptr(),
                j0,
                j1,
            )
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Sse2 => unsafe {
            x86::sse2::solve_column(
                row,
                rows.as_ptr(),
                stride,
                kn_row.as_ptr(),
                pivot,
                out.as_mut_ptr(),
                j0,
                j1,
            )
        },
        _ => {
            let a = row.len();
            let body = a - a % 8;
            for j in j0..j1 {
                let mut acc = [0.0f64; 8];
                for c in (0..body).step_by(8) {
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        *acc_r += row[c + r] * rows[(c + r) * stride + j];
                    }
                }
                let mut tail = -0.0f64;
                for (i, &x) in row.iter().enumerate().skip(body) {
                    tail += x * rows[i * stride + j];
                }
                let dot = ((acc[0] + acc[1]) + (acc[2] + acc[3]))
                    + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
                    + tail;
                out[j] = (kn_row[j] - dot) / pivot;
            }
        }
    }
}

/// The tail and the final combine of [`crate::gp::dot`], written as it writes them.
#[inline(always)]
pub(crate) fn finish(acc: &[f64; 8], x_tail: &[f64], y_tail: &[f64]) -> f64 {
    let tail: f64 = x_tail.iter().zip(y_tail).map(|(a, b)| a * b).sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod x86 {
    use std::arch::x86_64::*;

    use crate::gp::Kernel;

    // A `#[target_feature]` wrapper around one of the portable kernel-value loops: the loop
    // is `#[inline(always)]`, so the wrapper compiles it for that instruction set.
    macro_rules! compiled_for {
        ($name:ident, $feature:literal, $method:ident, $second:ident: $ty:ty) => {
            #[doc = concat!("[`Kernel::", stringify!($method), "`] compiled for ", $feature, ".")]
            ///
            /// # Safety
            /// The CPU runs the instruction set.
            #[target_feature(enable = $feature)]
            pub unsafe fn $name(kernel: &Kernel, xs: [&[f64]; 3], $second: $ty, out: &mut [f64]) {
                kernel.$method(xs, $second, out)
            }
        };
    }
    compiled_for!(kernel_values_avx512, "avx512f", values, b: &[f64; 3]);
    compiled_for!(kernel_values_avx, "avx", values, b: &[f64; 3]);
    compiled_for!(kernel_path_values_avx512, "avx512f", path_values, d: usize);
    compiled_for!(kernel_path_values_avx, "avx", path_values, d: usize);

    // The end of a whole block of dot products ([`super::finish`]'s combine and tail), one
    // operand per lane: each lane does that scalar code's additions on its own operand's
    // values in its order (the combine's pairings, then the tail from −0.0 left to right,
    // then combine + tail). Addition is commutative bit for bit, so only which values
    // meet in each addition matters, not their places in the instruction.

    /// The combines of four AVX dot products (accumulator registers `[a0..a3]`,
    /// `[a4..a7]` each), in operand order.
    ///
    /// # Safety
    /// The CPU runs AVX.
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn combine_avx(acc: &[[__m256d; 2]; 4]) -> __m256d {
        // [a0 + a1, a4 + a5, a2 + a3, a6 + a7] per operand. (No closures in these
        // functions: a closure does not inherit the target features, and left as a call it
        // passes every register through memory.)
        let t0 = _mm256_hadd_pd(acc[0][0], acc[0][1]);
        let t1 = _mm256_hadd_pd(acc[1][0], acc[1][1]);
        let t2 = _mm256_hadd_pd(acc[2][0], acc[2][1]);
        let t3 = _mm256_hadd_pd(acc[3][0], acc[3][1]);
        // [(a0 + a1) + (a2 + a3), (a4 + a5) + (a6 + a7)] of operands 0 and 2, side by
        // side; then of 1 and 3.
        let s02 = _mm256_add_pd(
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
        );
        let s13 = _mm256_add_pd(
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        );
        // Lane k: h0 + h1 of operand k.
        _mm256_hadd_pd(s02, s13)
    }

    /// The tails of four dot products, one operand per lane: Σ x_tail[t] · y_k[body + t]
    /// from −0.0, left to right.
    ///
    /// # Safety
    /// The CPU runs AVX; every `ys[k]` holds ≥ body + x_tail.len() f64.
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn tail_avx(x_tail: &[f64], ys: [*const f64; 4], body: usize) -> __m256d {
        let mut tail = _mm256_set1_pd(-0.0);
        for (t, &x) in x_tail.iter().enumerate() {
            let i = body + t;
            // SAFETY: i < body + x_tail.len() (the caller's bound).
            let y = unsafe {
                _mm256_set_pd(*ys[3].add(i), *ys[2].add(i), *ys[1].add(i), *ys[0].add(i))
            };
            tail = _mm256_add_pd(tail, _mm256_mul_pd(_mm256_set1_pd(x), y));
        }
        tail
    }

    /// [`super::substitute`] on AVX: each row's eight accumulators in two registers,
    /// combined in registers with the scalar code's pairings (hadd gives a0 + a1, a4 + a5,
    /// a2 + a3, a6 + a7; the halves' sum pairs those; the last hadd adds the two), then
    /// the tail from −0.0 left to right, then combine + tail, the subtraction and the
    /// division.
    ///
    /// # Safety
    /// The CPU runs AVX; `l` holds rows up to `rows.end` and `v` `rows.end` entries.
    #[target_feature(enable = "avx")]
    pub(crate) unsafe fn substitute_avx(l: &[f64], v: &mut [f64], rows: std::ops::Range<usize>) {
        let vp = v.as_mut_ptr();
        for i in rows {
            let lp = l[i * (i + 1) / 2..].as_ptr();
            let body = i - i % 8;
            let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            for c in (0..body).step_by(8) {
                // SAFETY: c + 8 ≤ i entries of row i and of v (the caller's bounds).
                unsafe {
                    let (l0, l1) = (_mm256_loadu_pd(lp.add(c)), _mm256_loadu_pd(lp.add(c + 4)));
                    let (v0, v1) = (_mm256_loadu_pd(vp.add(c)), _mm256_loadu_pd(vp.add(c + 4)));
                    // acc += x·y as two roundings, as gp::dot does.
                    lo = _mm256_add_pd(lo, _mm256_mul_pd(l0, v0));
                    hi = _mm256_add_pd(hi, _mm256_mul_pd(l1, v1));
                }
            }
            // SAFETY: entries body..i of row i and of v exist (the caller's bounds).
            let dot = unsafe { finish1_avx([lo, hi], lp.add(body), vp.add(body), i - body) };
            // SAFETY: i < rows.end ≤ v.len(); L_ii is entry i of row i.
            unsafe { *vp.add(i) = (*vp.add(i) - dot) / *lp.add(i) };
        }
    }

    /// One dot product from its accumulators (`[a0..a3]`, `[a4..a7]`) and its `tail`
    /// elements at `x`, `y`: [`super::finish`]'s arithmetic, the combine in registers
    /// (hadd gives a0 + a1, a4 + a5, a2 + a3, a6 + a7; the halves' sum pairs those as the
    /// scalar code does; the last hadd adds the two) instead of storing the accumulators
    /// and adding them one by one from memory.
    ///
    /// # Safety
    /// The CPU runs AVX; `x` and `y` address `tail` f64 each.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(crate) unsafe fn finish1_avx(
        acc: [__m256d; 2],
        x: *const f64,
        y: *const f64,
        tail: usize,
    ) -> f64 {
        let h = _mm256_hadd_pd(acc[0], acc[1]);
        let s = _mm_add_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd::<1>(h));
        let combine = _mm_cvtsd_f64(_mm_hadd_pd(s, s));
        // `Iterator::sum` starts from −0.0.
        let mut t = -0.0;
        for k in 0..tail {
            // SAFETY: k < tail (the caller's bound).
            t += unsafe { *x.add(k) * *y.add(k) };
        }
        combine + t
    }

    /// `out[k]` = the dot product of block operand k from its accumulators.
    ///
    /// # Safety
    /// The CPU runs AVX; every `ys[k]` holds ≥ body + x_tail.len() f64.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(crate) unsafe fn finish_avx(
        acc: &[[__m256d; 2]; 4],
        x_tail: &[f64],
        ys: &[*const f64; 4],
        body: usize,
        out: &mut [f64; 4],
    ) {
        // SAFETY: the caller's guarantees.
        let r = unsafe { _mm256_add_pd(combine_avx(acc), tail_avx(x_tail, *ys, body)) };
        // SAFETY: out holds 4 f64.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), r) };
    }

    /// [`finish_avx`] for AVX-512's eight operands (one register of eight accumulators
    /// each): its two halves are the AVX registers of two blocks of four.
    ///
    /// # Safety
    /// The CPU runs AVX-512F; every `ys[k]` holds ≥ body + x_tail.len() f64.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) unsafe fn finish_avx512(
        acc: &[[__m512d; 1]; 8],
        x_tail: &[f64],
        ys: &[*const f64; 8],
        body: usize,
        out: &mut [f64; 8],
    ) {
        for g in 0..2 {
            let mut regs = [[_mm256_setzero_pd(); 2]; 4];
            let mut ptrs = [std::ptr::null(); 4];
            for k in 0..4 {
                let a = acc[4 * g + k][0];
                regs[k] = [_mm512_castpd512_pd256(a), _mm512_extractf64x4_pd::<1>(a)];
                ptrs[k] = ys[4 * g + k];
            }
            // SAFETY: the caller's guarantees; out holds 8 f64.
            unsafe {
                let r = _mm256_add_pd(combine_avx(&regs), tail_avx(x_tail, ptrs, body));
                _mm256_storeu_pd(out.as_mut_ptr().add(4 * g), r);
            }
        }
    }

    /// [`finish_avx`] for SSE2's two operands (four registers of two accumulators each).
    ///
    /// # Safety
    /// The CPU runs SSE2; every `ys[k]` holds ≥ body + x_tail.len() f64.
    #[target_feature(enable = "sse2")]
    #[inline]
    pub(super) unsafe fn finish_sse2(
        acc: &[[__m128d; 4]; 2],
        x_tail: &[f64],
        ys: &[*const f64; 2],
        body: usize,
        out: &mut [f64; 2],
    ) {
        // [a(2r) + a(2r+1) of operand 0, the same of operand 1].
        let mut u = [_mm_setzero_pd(); 4];
        for (r, u) in u.iter_mut().enumerate() {
            let (p, q) = (acc[0][r], acc[1][r]);
            *u = _mm_add_pd(_mm_unpacklo_pd(p, q), _mm_unpackhi_pd(p, q));
        }
        let combine = _mm_add_pd(_mm_add_pd(u[0], u[1]), _mm_add_pd(u[2], u[3]));
        let mut tail = _mm_set1_pd(-0.0);
        for (t, &x) in x_tail.iter().enumerate() {
            let i = body + t;
            // SAFETY: i < body + x_tail.len() (the caller's bound).
            let y = unsafe { _mm_set_pd(*ys[1].add(i), *ys[0].add(i)) };
            tail = _mm_add_pd(tail, _mm_mul_pd(_mm_set1_pd(x), y));
        }
        // SAFETY: out holds 2 f64.
        unsafe { _mm_storeu_pd(out.as_mut_ptr(), _mm_add_pd(combine, tail)) };
    }

    /// One instruction set's kernels: `$lanes` f64 per register, `8 / $lanes` registers
    /// per dot product's eight accumulators, `$block` dot products at a time (enough
    /// independent add chains to cover the add latency without spilling registers).
    macro_rules! kernels {
        ($name:ident, $feature:literal, $vec:ty, $lanes:expr, $block:expr,
         $zero:ident, $load:ident, $mul:ident, $add:ident, $store:ident,
         $set1:ident, $sub:ident, $div:ident, $finish:path) => {
            pub mod $name {
                use std::arch::x86_64::*;

                const LANES: usize = $lanes;
                const REGS: usize = 8 / LANES;
                const BLOCK: usize = $block;

                /// The eight accumulators of K dot products of `x` with `ys[k]`, over the
                /// first `chunks` × 8 elements.
                ///
                /// # Safety
                /// The CPU runs `$feature`; `x` and every `ys[k]` hold ≥ chunks × 8 f64.
                #[target_feature(enable = $feature)]
                #[inline]
                unsafe fn block<const K: usize>(
                    x: *const f64,
                    ys: [*const f64; K],
                    chunks: usize,
                ) -> [[$vec; REGS]; K] {
                    let mut acc: [[$vec; REGS]; K] = [[$zero(); REGS]; K];
                    for c in 0..chunks {
                        for r in 0..REGS {
                            let off = c * 8 + r * LANES;
                            // SAFETY: off + LANES ≤ chunks × 8 (the caller's bound).
                            let xv = unsafe { $load(x.add(off)) };
                            for (acc_k, &y) in acc.iter_mut().zip(&ys) {
                                let yv = unsafe { $load(y.add(off)) };
                                // acc += x·y as two roundings, as gp::dot does.
                                acc_k[r] = $add(acc_k[r], $mul(xv, yv));
                            }
                        }
                    }
                    acc
                }

                /// The accumulators of `block` as the scalar code's `[f64; 8]`s.
                ///
                /// # Safety
                /// The CPU runs `$feature`.
                #[target_feature(enable = $feature)]
                #[inline]
                unsafe fn spill<const K: usize>(acc: &[[$vec; REGS]; K]) -> [[f64; 8]; K] {
                    let mut out = [[0.0f64; 8]; K];
                    for (o, acc_k) in out.iter_mut().zip(acc) {
                        for (r, &v) in acc_k.iter().enumerate() {
                            // SAFETY: o has 8 = REGS × LANES slots.
                            unsafe { $store(o.as_mut_ptr().add(r * LANES), v) };
                        }
                    }
                    out
                }

                /// K dot products starting at operand `first`, written to `out[first..]`.
                ///
                /// # Safety
                /// The CPU runs `$feature`.
                #[target_feature(enable = $feature)]
                #[inline]
                unsafe fn run<Y: super::super::Operands + ?Sized, const K: usize>(
                    x: &[f64],
                    ys: &Y,
                    first: usize,
                    out: &mut [f64],
                ) {
                    let n = x.len();
                    let body = n - n % 8;
                    let mut ptrs = [std::ptr::null(); K];
                    for (k, p) in ptrs.iter_mut().enumerate() {
                        // Checked: ≥ n elements.
                        *p = ys.get(first + k, n).as_ptr();
                    }
                    // SAFETY: every operand holds ≥ n ≥ body elements (checked above).
                    let acc = unsafe { block::<K>(x.as_ptr(), ptrs, body / 8) };
                    if let Ok(full) = <&[[$vec; REGS]; BLOCK]>::try_from(&acc[..]) {
                        // A whole block: its combines and tails side by side in the lanes.
                        let ptrs: &[*const f64; BLOCK] =
                            (&ptrs[..]).try_into().expect("K = BLOCK here");
                        let out: &mut [f64; BLOCK] = (&mut out[first..first + BLOCK])
                            .try_into()
                            .expect("one output per operand");
                        // SAFETY: every operand holds ≥ n elements (checked above).
                        unsafe { $finish(full, &x[body..], ptrs, body, out) };
                        return;
                    }
                    // SAFETY: as above.
                    let acc = unsafe { spill::<K>(&acc) };
                    for (k, acc_k) in acc.iter().enumerate() {
                        let yk = ys.get(first + k, n);
                        out[first + k] = super::super::finish(acc_k, &x[body..], &yk[body..n]);
                    }
                }

                /// [`super::super::solve_column`] on this instruction set: one lane per j,
                /// `LANES` j's per register.
                ///
                /// # Safety
                /// The CPU runs `$feature`; `rows` holds `row.len() * stride` f64, `kn_row`
                /// and `out` hold every lane j0..j0 + LANES⌈(j1 − j0)/LANES⌉ ≤ `stride`.
                #[target_feature(enable = $feature)]
                #[allow(clippy::too_many_arguments)]
                pub unsafe fn solve_column(
                    row: &[f64],
                    rows: *const f64,
                    stride: usize,
                    kn_row: *const f64,
                    pivot: f64,
                    out: *mut f64,
                    j0: usize,
                    j1: usize,
                ) {
                    let a = row.len();
                    let body = a - a % 8;
                    let pv = $set1(pivot);
                    let mut j = j0;
                    while j < j1 {
                        // SAFETY (every pointer below): i < a and j + LANES ≤ the bound the
                        // caller guarantees.
                        let col = unsafe { rows.add(j) };
                        let mut acc = [$zero(); 8];
                        for c in (0..body).step_by(8) {
                            for (r, acc_r) in acc.iter_mut().enumerate() {
                                let i = c + r;
                                let xv = $set1(row[i]);
                                let yv = unsafe { $load(col.add(i * stride)) };
                                *acc_r = $add(*acc_r, $mul(xv, yv));
                            }
                        }
                        // `Iterator::sum` starts from −0.0.
                        let mut tail = $set1(-0.0);
                        for (i, &x) in row.iter().enumerate().skip(body) {
                            let yv = unsafe { $load(col.add(i * stride)) };
                            tail = $add(tail, $mul($set1(x), yv));
                        }
                        let dot = $add(
                            $add(
                                $add($add(acc[0], acc[1]), $add(acc[2], acc[3])),
                                $add($add(acc[4], acc[5]), $add(acc[6], acc[7])),
                            ),
                            tail,
                        );
                        let knv = unsafe { $load(kn_row.add(j)) };
                        unsafe { $store(out.add(j), $div($sub(knv, dot), pv)) };
                        j += LANES;
                    }
                }

                /// [`super::super::dots`] on this instruction set.
                ///
                /// # Safety
                /// The CPU runs `$feature`.
                #[target_feature(enable = $feature)]
                pub unsafe fn dots<Y: super::super::Operands + ?Sized>(
                    x: &[f64],
                    ys: &Y,
                    out: &mut [f64],
                ) {
                    let count = out.len();
                    let mut k = 0;
                    while k + BLOCK <= count {
                        unsafe { run::<Y, BLOCK>(x, ys, k, out) };
                        k += BLOCK;
                    }
                    // The remainder as one block of its own size (no wasted dot products).
                    // SAFETY (all arms): the caller's guarantee.
                    unsafe {
                        match count - k {
                            0 => {}
                            1 => run::<Y, 1>(x, ys, k, out),
                            2 => run::<Y, 2>(x, ys, k, out),
                            3 => run::<Y, 3>(x, ys, k, out),
                            4 => run::<Y, 4>(x, ys, k, out),
                            5 => run::<Y, 5>(x, ys, k, out),
                            6 => run::<Y, 6>(x, ys, k, out),
                            7 => run::<Y, 7>(x, ys, k, out),
                            _ => unreachable!("BLOCK ≤ 8"),
                        }
                    }
                }
            }
        };
    }

    kernels!(
        avx512,
        "avx512f",
        __m512d,
        8,
        8,
        _mm512_setzero_pd,
        _mm512_loadu_pd,
        _mm512_mul_pd,
        _mm512_add_pd,
        _mm512_storeu_pd,
        _mm512_set1_pd,
        _mm512_sub_pd,
        _mm512_div_pd,
        super::finish_avx512
    );
    kernels!(
        avx,
        "avx",
        __m256d,
        4,
        4,
        _mm256_setzero_pd,
        _mm256_loadu_pd,
        _mm256_mul_pd,
        _mm256_add_pd,
        _mm256_storeu_pd,
        _mm256_set1_pd,
        _mm256_sub_pd,
        _mm256_div_pd,
        super::finish_avx
    );
    kernels!(
        sse2,
        "sse2",
        __m128d,
        2,
        2,
        _mm_setzero_pd,
        _mm_loadu_pd,
        _mm_mul_pd,
        _mm_add_pd,
        _mm_storeu_pd,
        _mm_set1_pd,
        _mm_sub_pd,
        _mm_div_pd,
        super::finish_sse2
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_vec(rng: &mut impl Rng, n: usize) -> Vec<f64> {
        // Mixed magnitudes and signs, so that a changed rounding order shows in the bits.
        (0..n)
            .map(|_| {
                let m: f64 = rng.gen_range(-1.0..1.0);
                m * 10f64.powi(rng.gen_range(-6..6))
            })
            .collect()
    }

    #[test]
    fn every_level_equals_the_scalar_dot_bit_for_bit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(13);
        let levels = Simd::available();
        assert!(levels.contains(&Simd::SCALAR));
        for n in 0..=70 {
            for count in [0usize, 1, 2, 3, 5, 7, 8, 9, 17, 23] {
                let x = random_vec(&mut rng, n);
                // Operands longer than x: only the first n elements may be read.
                let ys: Vec<Vec<f64>> = (0..count)
                    .map(|k| random_vec(&mut rng, n + k % 3))
                    .collect();
                let want: Vec<u64> = ys.iter().map(|y| dot(&x, &y[..n]).to_bits()).collect();
                for &simd in &levels {
                    let mut out = vec![f64::NAN; count];
                    let refs: Vec<&[f64]> = ys.iter().map(Vec::as_slice).collect();
                    dots(simd, &x, &refs[..], &mut out);
                    if count > 0 {
                        // The same operands as rows of one buffer.
                        let stride = n + 2;
                        let mut buf = vec![f64::NAN; count * stride];
                        for (k, y) in ys.iter().enumerate() {
                            buf[k * stride..k * stride + n].copy_from_slice(&y[..n]);
                        }
                        let mut strided = vec![f64::NAN; count];
                        let rows = Strided {
                            data: &buf,
                            stride,
                            count,
                        };
                        dots(simd, &x, &rows, &mut strided);
                        assert_eq!(
                            strided.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                            want
                        );
                    }
                    let got: Vec<u64> = out.iter().map(|v| v.to_bits()).collect();
                    assert_eq!(
                        got,
                        want,
                        "level {}, n = {n}, count = {count}",
                        simd.level()
                    );
                }
            }
        }
    }

    #[test]
    fn a_reordered_sum_would_be_caught() {
        // The test above is only as good as its inputs' sensitivity to the order: summing
        // the same products left to right differs from gp::dot's order on these inputs.
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (x, y) = (random_vec(&mut rng, 64), random_vec(&mut rng, 64));
        let serial: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
        assert_ne!(serial.to_bits(), dot(&x, &y).to_bits());
    }

    #[test]
    fn gpomcp_simd_values_are_parsed_strictly() {
        assert_eq!(Simd::parse(None), Ok(Simd::best()));
        assert_eq!(Simd::parse(Some("auto")), Ok(Simd::best()));
        assert_eq!(Simd::parse(Some("scalar")), Ok(Simd::SCALAR));
        assert_eq!(Simd::parse(Some(" Scalar ")), Ok(Simd::SCALAR));
        let e = Simd::parse(Some("avx3")).unwrap_err();
        assert!(e.to_string().contains("GPOMCP_SIMD=\"avx3\""), "{e}");
        for level in Level::ALL {
            match Simd::parse(Some(level.name())) {
                Ok(s) => assert_eq!(s.level(), level),
                Err(e) => {
                    assert!(!level.is_available());
                    assert!(e.to_string().contains("this CPU has no"), "{e}");
                }
            }
        }
    }

    #[test]
    fn substitution_equals_dot_row_by_row_at_every_level() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(29);
        let n = 70;
        // A lower-triangular L with a dominant diagonal, packed by rows, and kernel-value
        // like right-hand sides of mixed magnitudes.
        let mut l = Vec::new();
        for i in 0..n {
            for k in 0..=i {
                l.push(if k == i {
                    rng.gen_range(1.0..2.0)
                } else {
                    rng.gen_range(-0.3..0.3)
                });
            }
        }
        let rhs: Vec<f64> = (0..n)
            .map(|_| rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-4..3)))
            .collect();
        // Rows from scratch, from the middle (an extension), one row, none: rows i at every
        // residue mod 8 (tails of 0 to 7 entries), chunk counts from 0 to 8.
        for rows in [0..n, 0..1, 0..9, 5..6, 17..64, 33..33, 40..n] {
            let mut want = rhs.clone();
            for i in 0..rows.end {
                let li = &l[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
                if i >= rows.start {
                    want[i] = (want[i] - dot(&li[..i], &want[..i])) / li[i];
                } else {
                    // Entries before the range are inputs, as a cell's earlier v is.
                    want[i] = rhs[i] * 0.5;
                }
            }
            for simd in Simd::available() {
                let mut v = rhs.clone();
                for x in &mut v[..rows.start] {
                    *x *= 0.5;
                }
                substitute(simd, &l, &mut v, rows.clone());
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&v),
                    bits(&want),
                    "rows {rows:?}, level {}",
                    simd.level()
                );
            }
        }
    }
}
