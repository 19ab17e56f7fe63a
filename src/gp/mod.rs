//! The Gaussian-process belief: constant mean + outputscale × RBF + Gaussian noise.
//!
//! Real data X (n points), y. K = k(X, X) + s² I = L Lᵀ and β = L⁻¹ (y − m), so that for a
//! point x with v_x = L⁻¹ k(X, x):
//!
//! - μ(x) = m + v_x · β (equal to m + k_xᵀ K⁻¹ (y − m)),
//! - var(x) = k(x, x) − v_x · v_x (latent; + s² for the predictive variance),
//! - kn(a, b) = k(a, b) − v_a · v_b (posterior covariance).
//!
//! Appending a real sample adds one row to L and one entry to β in O(n²); the factor is
//! never recomputed. Repeated samples at one point stay factorisable because the noise
//! variance s² is required to be positive (at least [`MIN_NOISE_RATIO`] × outputscale),
//! which bounds every new pivot below by s²; no extra jitter is added, so the factor is
//! exactly that of K.

pub mod fantasy;
pub mod fit;
pub mod kexp;
pub mod max_value;
pub mod special;

pub use kexp::kexp;

use serde::{Deserialize, Serialize};

/// The smallest accepted noise variance relative to the outputscale. Below it the
/// factor of a GP with repeated or near-repeated samples loses most of its digits.
pub const MIN_NOISE_RATIO: f64 = 1e-8;

/// Kernel and likelihood hyperparameters, in workspace units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hyperparams {
    /// Constant prior mean m.
    pub mean: f64,
    /// Kernel variance (outputscale).
    pub outputscale: f64,
    /// RBF lengthscale per input dimension (all equal for the isotropic kernel).
    pub lengthscales: [f64; 3],
    /// Gaussian observation-noise variance s².
    pub noise: f64,
}

/// Errors of the GP layer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GpError {
    #[error("hyperparameter `{name}` must be {expected}, got {value}")]
    BadHyperparameter {
        name: &'static str,
        expected: &'static str,
        value: f64,
    },
    #[error("non-finite sample value {value} at point {point:?}")]
    NonFiniteSample { point: [f64; 3], value: f64 },
    #[error(
        "the kernel matrix lost positive definiteness at sample {index} (pivot² = {pivot2:e})"
    )]
    NotPositiveDefinite { index: usize, pivot2: f64 },
}

impl Hyperparams {
    /// Checks every value; returns the first offending one by name.
    pub fn validate(&self) -> Result<(), GpError> {
        let bad = |name, expected, value| {
            Err(GpError::BadHyperparameter {
                name,
                expected,
                value,
            })
        };
        if !self.mean.is_finite() {
            return bad("mean", "finite", self.mean);
        }
        if !(self.outputscale.is_finite() && self.outputscale > 0.0) {
            return bad("outputscale", "finite and > 0", self.outputscale);
        }
        for &l in &self.lengthscales {
            if !(l.is_finite() && l > 0.0) {
                return bad("lengthscale", "finite and > 0", l);
            }
        }
        if !(self.noise.is_finite() && self.noise >= MIN_NOISE_RATIO * self.outputscale) {
            return bad("noise", "finite and >= 1e-8 × outputscale", self.noise);
        }
        Ok(())
    }
}

/// Points per block of [`Kernel::values`]: four AVX-512 registers (eight AVX ones).
pub const VALUE_BLOCK: usize = 32;

/// The length [`Kernel::path_values`] needs for a path of `d` points: its d (d − 1) / 2
/// pairs rounded up to whole [`VALUE_BLOCK`]s.
pub fn path_values_len(d: usize) -> usize {
    (d * d.saturating_sub(1) / 2).div_ceil(VALUE_BLOCK) * VALUE_BLOCK
}

/// `x[start..start + VALUE_BLOCK]` as an array.
#[inline(always)]
fn block_of(x: &[f64], start: usize) -> &[f64; VALUE_BLOCK] {
    x[start..start + VALUE_BLOCK]
        .try_into()
        .expect("a block's range has VALUE_BLOCK elements")
}

/// The RBF kernel with its lengthscales folded into per-dimension factors.
#[derive(Debug, Clone, Copy)]
pub struct Kernel {
    outputscale: f64,
    /// −1 / (2 l_i²), so that k = s · exp(Σ_i neg_half_inv_l2[i] · d_i²).
    neg_half_inv_l2: [f64; 3],
}

impl Kernel {
    pub fn new(h: &Hyperparams) -> Self {
        Self {
            outputscale: h.outputscale,
            neg_half_inv_l2: h.lengthscales.map(|l| -0.5 / (l * l)),
        }
    }

    /// k(a, b).
    #[inline]
    pub fn eval(&self, a: &[f64; 3], b: &[f64; 3]) -> f64 {
        self.from_exponent(kexp(self.exponent(a, b)))
    }

    /// The exponent e of k(a, b) = s · exp(e).
    #[inline]
    pub fn exponent(&self, a: &[f64; 3], b: &[f64; 3]) -> f64 {
        self.exponent_of(a[0] - b[0], a[1] - b[1], a[2] - b[2])
    }

    /// The exponent from the coordinate differences a − b, in the one order every kernel
    /// value is computed in (from 0, dimension by dimension).
    #[inline(always)]
    fn exponent_of(&self, d0: f64, d1: f64, d2: f64) -> f64 {
        let [c0, c1, c2] = self.neg_half_inv_l2;
        let mut e = 0.0;
        e += c0 * d0 * d0;
        e += c1 * d1 * d1;
        e += c2 * d2 * d2;
        e
    }

    /// `out[a]` = k(x_a, b) for every point x_a = `(xs[0][a], xs[1][a], xs[2][a])`
    /// (a < `out.len()`), bit for bit [`Self::eval`]: the same operations per point, over
    /// coordinate arrays and without branches, so that the loop compiles to whole SIMD
    /// registers of points ([`crate::simd::kernel_values`] compiles it per instruction set).
    /// Whole blocks of [`VALUE_BLOCK`] points run at that speed, the rest one point at a
    /// time: callers that can, pad their arrays to whole blocks.
    #[inline(always)]
    pub fn values(&self, xs: [&[f64]; 3], b: &[f64; 3], out: &mut [f64]) {
        let n = out.len();
        let [x0, x1, x2] = xs;
        let (x0, x1, x2) = (&x0[..n], &x1[..n], &x2[..n]);
        let full = n - n % VALUE_BLOCK;
        for s in (0..full).step_by(VALUE_BLOCK) {
            let x = [block_of(x0, s), block_of(x1, s), block_of(x2, s)];
            let o: &mut [f64; VALUE_BLOCK] = (&mut out[s..s + VALUE_BLOCK])
                .try_into()
                .expect("a block has VALUE_BLOCK elements");
            *o = self.block(|k, l| x[k][l] - b[k]);
        }
        for a in full..n {
            out[a] = self.eval(&[x0[a], x1[a], x2[a]], b);
        }
    }

    /// k(x_a, x_j) of every pair a < j of the `d` points x_i = `(xs[0][i], xs[1][i],
    /// xs[2][i])` (a path's cells), j by j: pair (a, j) at `out[j (j − 1) / 2 + a]`, bit
    /// for bit [`Self::eval`]`(x_a, x_j)`. `out` must hold [`path_values_len`]`(d)`
    /// values: the pairs padded to whole blocks (the padding's values are unused).
    ///
    /// The exponents come straight from the coordinate arrays (one contiguous run of a's
    /// per j, which the compiler vectorises), then `kexp` runs over whole blocks of them;
    /// no pair arrays are built.
    #[inline(always)]
    pub fn path_values(&self, xs: [&[f64]; 3], d: usize, out: &mut [f64]) {
        let [x0, x1, x2] = xs;
        let (x0, x1, x2) = (&x0[..d], &x1[..d], &x2[..d]);
        let pairs = d * d.saturating_sub(1) / 2;
        let out = &mut out[..path_values_len(d)];
        let mut first = 0;
        for j in 1..d {
            let (b0, b1, b2) = (x0[j], x1[j], x2[j]);
            let row = &mut out[first..first + j];
            for (((e, &a0), &a1), &a2) in row.iter_mut().zip(x0).zip(x1).zip(x2) {
                *e = self.exponent_of(a0 - b0, a1 - b1, a2 - b2);
            }
            first += j;
        }
        out[pairs..].fill(0.0);
        for s in (0..out.len()).step_by(VALUE_BLOCK) {
            let o: &mut [f64; VALUE_BLOCK] = (&mut out[s..s + VALUE_BLOCK])
                .try_into()
                .expect("a block has VALUE_BLOCK elements");
            let y = kexp::kexp_lanes(o);
            self.scale_into(&y, o);
        }
    }

    /// [`VALUE_BLOCK`] kernel values from the coordinate differences `diff(k, lane)`:
    /// [`Self::exponent`]'s and [`Self::eval`]'s operations on each lane. A block is
    /// several registers wide because one `kexp` is a chain of ~30 dependent operations
    /// (its Horner polynomial): independent chains side by side keep the vector units busy
    /// where one chain would wait on each operation's latency.
    #[inline(always)]
    fn block(&self, diff: impl Fn(usize, usize) -> f64) -> [f64; VALUE_BLOCK] {
        let mut e = [0.0; VALUE_BLOCK];
        for (l, e) in e.iter_mut().enumerate() {
            *e = self.exponent_of(diff(0, l), diff(1, l), diff(2, l));
        }
        let mut out = [0.0; VALUE_BLOCK];
        self.scale_into(&kexp::kexp_lanes(&e), &mut out);
        out
    }

    /// `out[l]` = s · `exp_e[l]` ([`Self::from_exponent`] per lane). A loop rather than
    /// `array::map`, which the compiler left as a call copying the block through the stack
    /// (a tenth of the path's kernel-value time).
    #[inline(always)]
    fn scale_into(&self, exp_e: &[f64; VALUE_BLOCK], out: &mut [f64; VALUE_BLOCK]) {
        for (o, &x) in out.iter_mut().zip(exp_e) {
            *o = self.from_exponent(x);
        }
    }

    /// k from exp(e) of [`Self::exponent`].
    #[inline]
    pub fn from_exponent(&self, exp_e: f64) -> f64 {
        self.outputscale * exp_e
    }

    /// k(x, x).
    pub fn diag(&self) -> f64 {
        self.outputscale
    }
}

/// Dot product with eight independent accumulators, so the compiler can vectorise it
/// (a single accumulator forces strict left-to-right order, one add per cycle at best).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// An exact GP posterior over real samples, grown one sample at a time.
#[derive(Debug, Clone)]
pub struct Gp {
    hyp: Hyperparams,
    kernel: Kernel,
    x: Vec<[f64; 3]>,
    /// The inputs again, one array per coordinate ([`Kernel::values`] reads them so),
    /// followed by [`VALUE_BLOCK`] zeros so that a range of them pads to whole blocks.
    cols: [Vec<f64>; 3],
    y: Vec<f64>,
    /// Lower Cholesky factor of K, packed by rows: row i starts at i(i+1)/2, length i+1.
    l: Vec<f64>,
    /// β = L⁻¹ (y − m).
    beta: Vec<f64>,
}

impl Gp {
    /// An empty GP (the prior) with validated hyperparameters.
    pub fn new(hyp: Hyperparams) -> Result<Self, GpError> {
        hyp.validate()?;
        Ok(Self {
            hyp,
            kernel: Kernel::new(&hyp),
            x: Vec::new(),
            cols: [0; 3].map(|_| vec![0.0; VALUE_BLOCK]),
            y: Vec::new(),
            l: Vec::new(),
            beta: Vec::new(),
        })
    }

    pub fn hyperparams(&self) -> &Hyperparams {
        &self.hyp
    }

    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    /// Number of real samples n.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The training inputs.
    pub fn inputs(&self) -> &[[f64; 3]] {
        &self.x
    }

    /// The training inputs from sample `start` on, one array per coordinate.
    pub fn input_columns(&self, start: usize) -> [&[f64]; 3] {
        let n = self.len();
        [0, 1, 2].map(|k| &self.cols[k][start..n])
    }

    /// The training inputs from sample `start` on, one array per coordinate, padded with
    /// zeros to whole [`VALUE_BLOCK`]s (the padding's kernel values are to be dropped).
    pub fn input_columns_padded(&self, start: usize) -> [&[f64]; 3] {
        let n = self.len();
        let end = start + (n - start).div_ceil(VALUE_BLOCK) * VALUE_BLOCK;
        [0, 1, 2].map(|k| &self.cols[k][start..end])
    }

    /// L packed by rows: row i at `i (i + 1) / 2`, entries 0..=i.
    pub fn factor_packed(&self) -> &[f64] {
        &self.l
    }

    /// Row i of L (entries 0..=i).
    pub fn factor_row(&self, i: usize) -> &[f64] {
        let start = i * (i + 1) / 2;
        &self.l[start..start + i + 1]
    }

    /// β = L⁻¹ (y − m).
    pub fn beta(&self) -> &[f64] {
        &self.beta
    }

    /// Appends a real sample: one new row of L and one entry of β, O(n²).
    pub fn push(&mut self, x: [f64; 3], y: f64) -> Result<(), GpError> {
        if !y.is_finite() || x.iter().any(|c| !c.is_finite()) {
            return Err(GpError::NonFiniteSample { point: x, value: y });
        }
        let n = self.x.len();
        let mut row = Vec::with_capacity(n + 1);
        for (i, xi) in self.x.iter().enumerate() {
            let li = self.factor_row(i);
            let r = (self.kernel.eval(xi, &x) - dot(&li[..i], &row[..i])) / li[i];
            row.push(r);
        }
        let pivot2 = self.kernel.diag() + self.hyp.noise - dot(&row, &row);
        if pivot2.is_nan() || pivot2 <= 0.0 {
            return Err(GpError::NotPositiveDefinite { index: n, pivot2 });
        }
        let d = pivot2.sqrt();
        let b = ((y - self.hyp.mean) - dot(&row, &self.beta)) / d;
        row.push(d);
        self.l.extend_from_slice(&row);
        self.beta.push(b);
        self.x.push(x);
        for (c, &xc) in self.cols.iter_mut().zip(&x) {
            c[n] = xc;
            c.push(0.0);
        }
        self.y.push(y);
        Ok(())
    }

    /// v = L⁻¹ k(X, x), by forward substitution.
    pub fn solve_v(&self, x: &[f64; 3]) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.len());
        self.extend_v(x, &mut v);
        v
    }

    /// Extends v = L⁻¹ k(X, x) computed for the first `v.len()` samples to all n samples.
    ///
    /// Because L only ever gains rows, the entries already in `v` stay valid; each new
    /// entry costs one dot product. This is what lets per-cell caches survive new samples.
    pub fn extend_v(&self, x: &[f64; 3], v: &mut Vec<f64>) {
        for i in v.len()..self.len() {
            let li = self.factor_row(i);
            let r = (self.kernel.eval(&self.x[i], x) - dot(&li[..i], &v[..i])) / li[i];
            v.push(r);
        }
    }

    /// α = K⁻¹ (y − m) = L⁻ᵀ β, by back substitution (O(n²)). With it, μ(x) = m + k_x · α
    /// costs O(n) per point — for evaluating the mean at many points (ground truth).
    pub fn alpha(&self) -> Vec<f64> {
        let n = self.len();
        let mut a = vec![0.0; n];
        for i in (0..n).rev() {
            let mut r = self.beta[i];
            for (j, aj) in a.iter().enumerate().skip(i + 1) {
                r -= self.factor_row(j)[i] * aj;
            }
            a[i] = r / self.factor_row(i)[i];
        }
        a
    }

    /// Posterior mean μ(x).
    pub fn mean(&self, x: &[f64; 3]) -> f64 {
        self.hyp.mean + dot(&self.solve_v(x), &self.beta)
    }

    /// Latent posterior variance k(x, x) − v·v, clamped at 0.
    pub fn latent_var(&self, x: &[f64; 3]) -> f64 {
        let v = self.solve_v(x);
        (self.kernel.diag() - dot(&v, &v)).max(0.0)
    }

    /// Predictive variance: latent variance plus the noise variance.
    pub fn predictive_var(&self, x: &[f64; 3]) -> f64 {
        self.latent_var(x) + self.hyp.noise
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn kernel_values_over_arrays_equal_eval_bit_for_bit_at_every_simd_level() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let kernel = Kernel::new(&Hyperparams {
            mean: 0.0,
            outputscale: 0.7,
            lengthscales: [1.3, 0.37, 11.0],
            noise: 0.01,
        });
        for n in [0usize, 1, 2, 7, 8, 9, 31, 200] {
            // Points on and off a lattice, exact repeats of b (zero differences), and far
            // points whose exponents fall below kexp's underflow (kernel value 0).
            let b = [1.5, -2.25, 7.0];
            let pts: Vec<[f64; 3]> = (0..n)
                .map(|i| match i % 4 {
                    0 => b,
                    1 => [0; 3].map(|_| rng.gen_range(-300.0..300.0)),
                    _ => [0; 3].map(|_| rng.gen_range(-30.0..30.0)),
                })
                .collect();
            let cols: [Vec<f64>; 3] = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).collect());
            let want: Vec<u64> = pts.iter().map(|p| kernel.eval(p, &b).to_bits()).collect();
            if n == 200 {
                assert!(want.contains(&0), "some exponents underflow");
            }
            for simd in crate::simd::Simd::available() {
                let mut out = vec![f64::NAN; n];
                crate::simd::kernel_values(
                    simd,
                    &kernel,
                    [&cols[0], &cols[1], &cols[2]],
                    &b,
                    &mut out,
                );
                let got: Vec<u64> = out.iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, want, "n = {n}, level {}", simd.level());
            }
        }
    }

    #[test]
    fn path_kernel_values_equal_eval_bit_for_bit_at_every_simd_level() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let kernel = Kernel::new(&Hyperparams {
            mean: 0.0,
            outputscale: 0.02838,
            lengthscales: [14.134, 14.134, 0.6],
            noise: 0.7,
        });
        // Paths with no pairs, part of a block, whole blocks and a part (d = 24: 276
        // pairs), exactly whole blocks (d = 64: 2016 pairs = 63 blocks); repeated points
        // (zero differences) and far ones (kernel values that underflow to 0).
        for d in [0usize, 1, 2, 5, 9, 24, 33, 64] {
            let pts: Vec<[f64; 3]> = (0..d)
                .map(|i| match i % 5 {
                    4 => [0.6, 1.2, 0.15],
                    3 => [0; 3].map(|_| rng.gen_range(-300.0..300.0)),
                    _ => [0; 3].map(|_| rng.gen_range(0.0..30.0)),
                })
                .collect();
            let cols: [Vec<f64>; 3] = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).collect());
            let mut want = Vec::new();
            for j in 0..d {
                for a in 0..j {
                    want.push(kernel.eval(&pts[a], &pts[j]).to_bits());
                }
            }
            if d == 64 {
                assert!(want.contains(&0), "some exponents underflow");
            }
            assert_eq!(path_values_len(d) % VALUE_BLOCK, 0);
            assert!(path_values_len(d) >= want.len());
            for simd in crate::simd::Simd::available() {
                let mut out = vec![f64::NAN; path_values_len(d)];
                crate::simd::kernel_path_values(
                    simd,
                    &kernel,
                    [&cols[0], &cols[1], &cols[2]],
                    d,
                    &mut out,
                );
                let got: Vec<u64> = out[..want.len()].iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, want, "d = {d}, level {}", simd.level());
            }
        }
    }
}
