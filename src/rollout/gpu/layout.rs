//! The device data layouts, defined once here and injected into the WGSL source.
//!
//! The shader is written against `real` (f32 or f64, chosen at pipeline creation) and the
//! constants below; [`shader_source`] prepends their definitions, so neither a constant
//! nor a precision is stated twice. Host buffers are written as bytes with [`Bytes`] in the
//! same field order the WGSL structs declare; the offsets are checked by the unit tests
//! against WGSL's layout rules.

pub use crate::rollout::objective::MAX_MES_SAMPLES;

/// Steps per simulation the shader supports.
pub const MAX_STEPS: u32 = 32;
/// Actions per environment the shader supports.
pub const MAX_ACTIONS: usize = 8;
/// "No cell" / "no slot".
pub const EMPTY: u32 = u32::MAX;
/// The table slot of a blocked cell in a call's cell hash (`table.rs`).
pub const BLOCKED: u32 = u32::MAX - 1;
/// Threads per workgroup of every entry point.
pub const WORKGROUP: u32 = 64;

/// The arithmetic the shaders run in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// Bytes of one `real`.
    pub fn bytes(self) -> u64 {
        match self {
            Precision::F32 => 4,
            Precision::F64 => 8,
        }
    }

    /// The backend label recorded in results (`"gpu-f64"` / `"gpu-f32"`).
    pub fn label(self) -> &'static str {
        match self {
            Precision::F32 => "gpu-f32",
            Precision::F64 => "gpu-f64",
        }
    }

    fn wgsl(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }

    /// Bytes of one `BeliefMeta`: 160 bytes of integers, then 16 reals, then the
    /// objective's 4 + [`MAX_MES_SAMPLES`] reals.
    pub fn meta_bytes(self) -> u64 {
        160 + (16 + 4 + MAX_MES_SAMPLES as u64) * self.bytes()
    }

    /// Bytes of one sample (`vec4<real>`: x, y, z, β).
    pub fn sample_bytes(self) -> u64 {
        4 * self.bytes()
    }

    /// Bytes of one `CellEntry` (mean, variance: real; cell, pad: u32).
    pub fn cell_entry_bytes(self) -> u64 {
        2 * self.bytes() + 8
    }

    /// Bytes of one `StepOut` (reward: real; cell, pad: u32).
    pub fn step_out_bytes(self) -> u64 {
        self.bytes() + 8
    }
}

/// The per-belief constants, written in `BeliefMeta`'s field order.
#[derive(Debug, Clone, PartialEq)]
pub struct BeliefMeta {
    /// nx, ny, nz, number of actions.
    pub dims: [u32; 4],
    pub actions: [[i32; 4]; MAX_ACTIONS],
    /// Real samples n.
    pub n: u32,
    /// 0: μ + cσ, 1: μ + cσ², 2: information gain, 3: expected improvement, 4: max-value
    /// entropy.
    pub reward_kind: u32,
    /// Hash slots − 1 (a power of two minus one).
    pub hash_mask: u32,
    /// Cells in this call's table.
    pub num_cells: u32,
    pub origin: [f64; 3],
    pub step: [f64; 3],
    /// −1 / (2 l_i²), exactly as [`crate::gp::Kernel`] folds it.
    pub neg_half_inv_l2: [f64; 3],
    pub mean: f64,
    pub outputscale: f64,
    pub noise: f64,
    pub c: f64,
    /// The objective's per-call values ([`crate::rollout::objective::CallParams`]).
    pub objective: ObjectiveMeta,
}

/// The objective's part of `BeliefMeta`: expected improvement's y* and ξ, max-value
/// entropy's sampled maxima (the first `maxima.len()` of the shader's array).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObjectiveMeta {
    pub incumbent: f64,
    pub xi: f64,
    pub maxima: Vec<f64>,
}

impl BeliefMeta {
    pub fn encode(&self, p: Precision) -> Vec<u8> {
        let mut b = Bytes::new(p);
        b.u32s(&self.dims);
        for a in &self.actions {
            b.i32s(a);
        }
        b.u32s(&[self.n, self.reward_kind, self.hash_mask, self.num_cells]);
        for v in [self.origin, self.step, self.neg_half_inv_l2] {
            b.reals(&[v[0], v[1], v[2], 0.0]);
        }
        b.reals(&[self.mean, self.outputscale, self.noise, self.c]);
        let o = &self.objective;
        debug_assert!(o.maxima.len() <= MAX_MES_SAMPLES as usize);
        b.reals(&[o.incumbent, o.xi, o.maxima.len() as f64, 0.0]);
        let mut maxima = [0.0; MAX_MES_SAMPLES as usize];
        maxima[..o.maxima.len()].copy_from_slice(&o.maxima);
        b.reals(&maxima);
        debug_assert_eq!(b.0.len() as u64, p.meta_bytes());
        b.0
    }
}

/// Little-endian bytes in a device layout.
pub struct Bytes(pub Vec<u8>, Precision);

impl Bytes {
    pub fn new(p: Precision) -> Self {
        Self(Vec::new(), p)
    }

    pub fn u32s(&mut self, v: &[u32]) {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }

    pub fn i32s(&mut self, v: &[i32]) {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }

    /// Reals in the shader's precision (f64 values are rounded once to f32 in f32 mode).
    pub fn reals(&mut self, v: &[f64]) {
        for &x in v {
            match self.1 {
                Precision::F32 => self.0.extend_from_slice(&(x as f32).to_le_bytes()),
                Precision::F64 => self.0.extend_from_slice(&x.to_le_bytes()),
            }
        }
    }
}

/// Reads `StepOut`s: (reward, cell) per element.
pub fn decode_step_outs(p: Precision, bytes: &[u8]) -> Vec<(f64, u32)> {
    let stride = p.step_out_bytes() as usize;
    bytes
        .chunks_exact(stride)
        .map(|c| {
            let rb = p.bytes() as usize;
            let reward = match p {
                Precision::F32 => f32::from_le_bytes(c[..4].try_into().expect("4 bytes")) as f64,
                Precision::F64 => f64::from_le_bytes(c[..8].try_into().expect("8 bytes")),
            };
            let cell = u32::from_le_bytes(c[rb..rb + 4].try_into().expect("4 bytes"));
            (reward, cell)
        })
        .collect()
}

/// Reads a buffer of `real`s.
pub fn decode_reals(p: Precision, bytes: &[u8]) -> Vec<f64> {
    match p {
        Precision::F32 => bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")) as f64)
            .collect(),
        Precision::F64 => bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect(),
    }
}

/// The CPU's [`crate::gp::dot`] as WGSL, operation for operation: eight accumulators over
/// chunks of eight, the tail summed in order, combined as
/// ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7)) + tail. `a` and `b` are expressions
/// in the element index `q`. Same order, same roundings: f64 results then equal the CPU's
/// bit for bit wherever the driver does not fuse a multiply-add.
fn dot_fn(name: &str, params: &str, a: &str, b: &str) -> String {
    format!(
        "fn {name}({params}, len: u32) -> real {{
    var acc = array<real, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let chunks = len / 8u;
    for (var c = 0u; c < chunks; c++) {{
        for (var i = 0u; i < 8u; i++) {{
            let q = c * 8u + i;
            acc[i] = acc[i] + {a} * {b};
        }}
    }}
    var tail: real = 0.0;
    for (var q = chunks * 8u; q < len; q++) {{
        tail = tail + {a} * {b};
    }}
    return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail;
}}
"
    )
}

/// exp for kernel exponents (x ≤ 0) from + and × only: SPIR-V's GLSL.std.450 `Exp` is
/// defined for 16- and 32-bit floats only, and drivers differ on what they do with an f64
/// one. The CPU's kernel exp, [`crate::gp::kexp`], is the same arithmetic (it finds the
/// same floor by rounding; a unit test pins the constants), so the two backends compute
/// the same kernel values wherever the driver does not fuse a multiply and an add.
/// Cody–Waite reduction x = k ln2 + r (fdlibm's split of ln2, so k·ln2_hi is exact), a
/// degree-13 Taylor polynomial on |r| ≤ ln2/2 (truncation < 4e-18 relative), and 2^k as a
/// product of exact powers of two. Below −708 the true value is subnormal (< 3e-308) and 0
/// is returned.
const EXP_F64: &str = "fn kexp(x: real) -> real {
    if (x < -708.0) {
        return 0.0;
    }
    let k = floor(x * 1.4426950408889634 + 0.5);
    let r = (x - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10;
    var p: real = 1.6059043836821613e-10;
    p = p * r + 2.08767569878681e-09;
    p = p * r + 2.505210838544172e-08;
    p = p * r + 2.755731922398589e-07;
    p = p * r + 2.7557319223985893e-06;
    p = p * r + 2.48015873015873e-05;
    p = p * r + 0.0001984126984126984;
    p = p * r + 0.001388888888888889;
    p = p * r + 0.008333333333333333;
    p = p * r + 0.041666666666666664;
    p = p * r + 0.16666666666666666;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    var e = i32(k);
    var base: real = 2.0;
    if (e < 0) {
        base = 0.5;
        e = -e;
    }
    var s: real = 1.0;
    while (e > 0) {
        if ((e & 1) == 1) {
            s = s * base;
        }
        base = base * base;
        e = e >> 1;
    }
    return p * s;
}
";

/// The f32 shaders use the hardware exp.
const EXP_F32: &str = "fn kexp(x: real) -> real {
    return exp(x);
}
";

/// The WGSL source for `precision`: the definitions above, then `shaders/rollout.wgsl`.
pub fn shader_source(precision: Precision) -> String {
    let mut s = format!(
        "// Generated by src/rollout/gpu/layout.rs for {p}.\n\
         alias real = {p};\n\
         const MAX_STEPS: u32 = {MAX_STEPS}u;\n\
         const MAX_ACTIONS: u32 = {MAX_ACTIONS}u;\n\
         const PATH_TRI: u32 = {tri}u;\n\
         const EMPTY: u32 = {EMPTY}u;\n\
         const BLOCKED: u32 = {BLOCKED}u;\n\
         const WORKGROUP: u32 = {WORKGROUP}u;\n\
         const MAX_MES_SAMPLES: u32 = {MAX_MES_SAMPLES}u;\n",
        p = precision.wgsl(),
        tri = MAX_STEPS * (MAX_STEPS + 1) / 2,
    );
    s += match precision {
        Precision::F32 => EXP_F32,
        Precision::F64 => EXP_F64,
    };
    // The objectives (objective_wgsl.rs): `ln` per precision, then the shared code.
    s += &match precision {
        Precision::F32 => super::objective_wgsl::LN_F32.to_string(),
        Precision::F64 => super::objective_wgsl::ln_f64(),
    };
    s += &super::objective_wgsl::special();
    s += &super::objective_wgsl::step_reward();
    s += &dot_fn(
        "dot_lv",
        "row: u32, vbase: u32",
        "factor[row + q]",
        "table_v[vbase + q]",
    );
    s += &dot_fn(
        "dot_vbeta",
        "vbase: u32, sbase: u32",
        "table_v[vbase + q]",
        "samples[sbase + q].w",
    );
    s += &dot_fn(
        "dot_vv",
        "va: u32, vb: u32",
        "table_v[va + q]",
        "table_v[vb + q]",
    );
    s += &dot_fn(
        "dot_mw",
        "mm: ptr<function, array<real, PATH_TRI>>, w: ptr<function, array<real, MAX_STEPS>>, row: u32",
        "(*mm)[row + q]",
        "(*w)[q]",
    );
    s += &dot_fn(
        "dot_ww",
        "w: ptr<function, array<real, MAX_STEPS>>",
        "(*w)[q]",
        "(*w)[q]",
    );
    s += include_str!("../../../shaders/rollout.wgsl");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_f64_shaders_exp_has_the_cpus_constants() {
        // `gp::kexp` and the shader's `kexp` are the same operations on the same
        // constants: every decimal literal of the shader, in order, parses to kexp's.
        use crate::gp::kexp::{LN2_HI, LN2_LO, LOG2E, TAYLOR, UNDERFLOW};
        let literals: Vec<f64> = EXP_F64
            .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
            .filter(|t| t.contains('.'))
            .map(|t| t.parse().unwrap())
            .collect();
        let mut want = vec![UNDERFLOW, 0.0, LOG2E, 0.5, LN2_HI, LN2_LO];
        want.extend(TAYLOR);
        // Then the scaling's 2.0, 0.5 and 1.0.
        want.extend([2.0, 0.5, 1.0]);
        assert_eq!(
            literals.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "{literals:?}"
        );
    }

    #[test]
    fn meta_layout_follows_wgsl_rules() {
        // WGSL: vec4<u32> (16) + array<vec4<i32>, 8> (128) + 4 × u32 = 160, then three
        // array<real, 4> and four reals; struct alignment 16 (the vec4s), so the array
        // stride is the size rounded up to 16.
        // Then the objective: array<real, 4> and array<real, MAX_MES_SAMPLES>.
        for (p, size) in [(Precision::F32, 496), (Precision::F64, 832)] {
            assert_eq!(p.meta_bytes(), size);
            assert_eq!(size % 16, 0);
            let m = BeliefMeta {
                dims: [1, 2, 3, 5],
                actions: [[0; 4]; MAX_ACTIONS],
                n: 7,
                reward_kind: 1,
                hash_mask: 15,
                num_cells: 9,
                origin: [0.5, 1.5, 2.5],
                step: [1.0; 3],
                neg_half_inv_l2: [-0.5; 3],
                mean: 0.25,
                outputscale: 2.0,
                noise: 0.125,
                c: 10.0,
                objective: ObjectiveMeta {
                    incumbent: 1.5,
                    xi: 0.25,
                    maxima: vec![3.0, 4.0],
                },
            };
            let bytes = m.encode(p);
            assert_eq!(bytes.len() as u64, size);
            // `n` sits right after the actions.
            assert_eq!(u32::from_le_bytes(bytes[144..148].try_into().unwrap()), 7);
            // `c` is the 16th real, then the objective's four, then the maxima.
            let rb = p.bytes() as usize;
            let reals = decode_reals(p, &bytes[160..]);
            assert_eq!(reals.len(), 16 + 4 + MAX_MES_SAMPLES as usize);
            assert_eq!(reals[15], 10.0);
            assert_eq!(reals[16..20], [1.5, 0.25, 2.0, 0.0]);
            assert_eq!(reals[20..23], [3.0, 4.0, 0.0]);
            assert_eq!(bytes.len(), 160 + reals.len() * rb);
        }
    }

    #[test]
    fn struct_strides_follow_wgsl_rules() {
        // CellEntry {real, real, u32, u32}: f32 16 B (align 4); f64 24 B (align 8).
        assert_eq!(Precision::F32.cell_entry_bytes(), 16);
        assert_eq!(Precision::F64.cell_entry_bytes(), 24);
        // StepOut {real, u32, u32}: f32 12 B; f64 16 B (8 + 4 + 4, a multiple of align 8).
        assert_eq!(Precision::F32.step_out_bytes(), 12);
        assert_eq!(Precision::F64.step_out_bytes(), 16);
        let mut b = Bytes::new(Precision::F64);
        b.reals(&[1.5]);
        b.u32s(&[42, 0]);
        assert_eq!(decode_step_outs(Precision::F64, &b.0), vec![(1.5, 42)]);
    }

    #[test]
    fn each_constant_is_defined_once_in_the_generated_source() {
        for p in [Precision::F32, Precision::F64] {
            let s = shader_source(p);
            for name in [
                "MAX_STEPS",
                "MAX_ACTIONS",
                "EMPTY",
                "BLOCKED",
                "WORKGROUP",
                "PATH_TRI",
                "MAX_MES_SAMPLES",
            ] {
                assert_eq!(
                    s.matches(&format!("const {name}:")).count(),
                    1,
                    "{name} in the {p:?} source"
                );
            }
            assert_eq!(s.matches("alias real").count(), 1);
        }
    }
}
