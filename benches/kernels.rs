//! The CPU backend's dot-product kernels at every instruction-set level this CPU runs
//! (criterion). All levels give the same bits; they differ in speed only.
//!
//! - `single/LEVEL/200`: one 200-long dot product (400 flops): bound by the latency of its
//!   eight fixed add chains at every level;
//! - `shared/LEVEL/n100x23`: 23 dot products of length 100 sharing one operand (a path
//!   step's Gram products at the episode's mean n): the shape that gains from SIMD.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use gpomcp::simd::{dot1, dots, Simd};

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
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
