//! The CPU backend's dot-product kernels at every instruction-set level this CPU runs
//! (criterion). All levels give the same bits; they differ in speed only.
//!
//! - `single/LEVEL/200`: one 200-long dot product (400 flops): bound by the latency of its
//!   eight fixed add chains at every level;
//! - `shared/LEVEL/n100x23`: 23 dot products of length 100 sharing one operand (a path
//!   step's Gram products at the episode's mean n): the shape that gains from SIMD;
//! - `kernel_values/LEVEL/288`: the kernel values of a 24-step path's 276 pairs (padded to
//!   whole blocks), `gp::kexp` on every lane; `kernel_values/std_exp/276` the same exponents
//!   through `f64::exp` (the platform's libm, glibc here) one at a time, the peer it
//!   replaced.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use gpomcp::gp::{Hyperparams, Kernel};
use gpomcp::simd::{dot1, dots, kernel_path_values, Simd};

fn vector(n: usize, salt: f64) -> Vec<f64> {
    (0..n).map(|i| (i as f64 * 0.37 + salt).sin()).collect()
}

fn kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernels");
    let (a, b) = (vector(200, 0.0), vector(200, 1.0));
    g.throughput(Throughput::Elements(400));
    for simd in Simd::available() {
        g.bench_with_input(
            BenchmarkId::new("single", format!("{}/200", simd.level())),
            &simd,
            |bench, &simd| {
                bench.iter(|| dot1(simd, std::hint::black_box(&a), std::hint::black_box(&b)))
            },
        );
    }
    let x = vector(100, 0.5);
    let ys: Vec<Vec<f64>> = (0..23).map(|k| vector(100, k as f64)).collect();
    let refs: Vec<&[f64]> = ys.iter().map(Vec::as_slice).collect();
    let mut out = vec![0.0; refs.len()];
    g.throughput(Throughput::Elements(2 * 100 * 23));
    for simd in Simd::available() {
        g.bench_with_input(
            BenchmarkId::new("shared", format!("{}/n100x23", simd.level())),
            &simd,
            |bench, &simd| {
                bench.iter(|| {
                    dots(simd, std::hint::black_box(&x), &refs[..], &mut out);
                    std::hint::black_box(&out);
                })
            },
        );
    }
    // A 24-step path's Gram products at n = 100 step by step (the per-step kernel, which
    // `rollout::cpu::gram` uses at SSE2 and AVX-512): step j's v with every earlier step's,
    // one multi-operand call per step.
    let vs: Vec<Vec<f64>> = (0..24).map(|k| vector(100, 0.3 * k as f64)).collect();
    let vrefs: Vec<&[f64]> = vs.iter().map(Vec::as_slice).collect();
    let mut gram = vec![0.0; 24];
    g.throughput(Throughput::Elements(2 * 100 * 276));
    for simd in Simd::available() {
        g.bench_with_input(
            BenchmarkId::new("gram", format!("{}/n100x24", simd.level())),
            &simd,
            |bench, &simd| {
                bench.iter(|| {
                    for j in 1..24 {
                        dots(simd, vrefs[j], &vrefs[..j], &mut gram[..j]);
                        std::hint::black_box(&gram);
                    }
                })
            },
        );
    }
    // The same products in register tiles (`rollout::cpu::gram`).
    let mut all = vec![0.0; 276];
    for simd in Simd::available() {
        g.bench_with_input(
            BenchmarkId::new("gram_tiles", format!("{}/n100x24", simd.level())),
            &simd,
            |bench, &simd| {
                bench.iter(|| {
                    gpomcp::rollout::cpu::gram::path_gram(simd, &vrefs[..], 100, &mut all);
                    std::hint::black_box(&all);
                })
            },
        );
    }
    g.finish();

    // A 24-step random walk's coordinates on the dynamic function's grid, its pairs a < j.
    let mut g = c.benchmark_group("kernel_values");
    let kernel = Kernel::new(&Hyperparams {
        mean: 0.0215,
        outputscale: 0.02838,
        lengthscales: [14.134; 3],
        noise: 0.69325,
    });
    let walk: Vec<[f64; 3]> = (0..24)
        .map(|s| [0.6 * (s % 5) as f64, 0.6 * (s % 3) as f64, 0.15 * s as f64])
        .collect();
    let mut exps = Vec::new();
    for j in 0..walk.len() {
        for a in 0..j {
            exps.push(kernel.exponent(&walk[a], &walk[j]));
        }
    }
    g.throughput(Throughput::Elements(exps.len() as u64));
    g.bench_function("std_exp/276", |bench| {
        bench.iter(|| {
            let s: f64 = std::hint::black_box(&exps).iter().map(|e| e.exp()).sum();
            s
        })
    });
    // The path's kernel values as the CPU backend computes them: exponents from the
    // coordinate arrays, kexp over whole blocks.
    let cols: [Vec<f64>; 3] = [0, 1, 2].map(|k| walk.iter().map(|p| p[k]).collect());
    let d = walk.len();
    let mut out = vec![0.0; gpomcp::gp::path_values_len(d)];
    for simd in Simd::available() {
        g.bench_with_input(
            BenchmarkId::new("kexp", format!("{}/{}", simd.level(), out.len())),
            &simd,
            |bench, &simd| {
                bench.iter(|| {
                    kernel_path_values(simd, &kernel, [&cols[0], &cols[1], &cols[2]], d, &mut out);
                    std::hint::black_box(&out);
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
