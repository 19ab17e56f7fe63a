//! One evaluation of the negative log marginal likelihood and its gradient (the unit of
//! work of `gpomcp fit`: one faer Cholesky, two solves, the inverse and the trace pass) at
//! n = 500 and 1,500 points, and a whole fit (4 L-BFGS starts) at n = 500.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::gp::fit::{fit, FitOptions, MarginalLikelihood};

/// A smooth 2-D field with noise at n random points of a 100 m square.
fn data(n: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(3);
    let x: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.gen_range(0.0..100.0), rng.gen_range(0.0..100.0), 0.0])
        .collect();
    let y = x
        .iter()
        .map(|p| (p[0] / 15.0).sin() * (p[1] / 20.0).cos() + rng.gen_range(-0.05..0.05))
        .collect();
    (x, y)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    for n in [500usize, 1500] {
        let (x, y) = data(n);
        let ml = MarginalLikelihood::new(x, y, false);
        let theta = [0.0, -1.0, 2.5, -5.0];
        g.bench_with_input(BenchmarkId::new("nll_and_grad", n), &n, |b, _| {
            b.iter(|| ml.nll_and_grad(&theta).expect("positive definite"))
        });
    }
    let (x, y) = data(500);
    g.bench_function(BenchmarkId::new("fit", 500), |b| {
        b.iter(|| fit(&x, &y, FitOptions::default()).expect("fits"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
