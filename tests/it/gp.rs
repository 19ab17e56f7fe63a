//! The GP layer against dense references computed independently with nalgebra.

use nalgebra::{DMatrix, DVector};
use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::fit::MarginalLikelihood;
use gpomcp::gp::{Gp, Hyperparams};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend, SimRequest};

fn hyp() -> Hyperparams {
    Hyperparams {
        mean: 0.3,
        outputscale: 1.7,
        lengthscales: [2.0, 3.0, 1.5],
        noise: 0.05,
    }
}

/// k(a, b) written out directly from the definition.
fn k(h: &Hyperparams, a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let mut s = 0.0;
    for i in 0..3 {
        s += ((a[i] - b[i]) / h.lengthscales[i]).powi(2);
    }
    h.outputscale * (-0.5 * s).exp()
}

/// Dense posterior by explicit inverse: (mean, latent variance) at x.
fn dense(h: &Hyperparams, xs: &[[f64; 3]], ys: &[f64], x: &[f64; 3]) -> (f64, f64) {
    let n = xs.len();
    let kk = DMatrix::from_fn(n, n, |i, j| {
        k(h, &xs[i], &xs[j]) + if i == j { h.noise } else { 0.0 }
    });
    let kinv = kk.try_inverse().expect("K is invertible");
    let kx = DVector::from_fn(n, |i, _| k(h, &xs[i], x));
    let r = DVector::from_fn(n, |i, _| ys[i] - h.mean);
    let mean = h.mean + (kx.transpose() * &kinv * r)[0];
    let var = k(h, x, x) - (kx.transpose() * &kinv * &kx)[0];
    (mean, var)
}

fn random_points(rng: &mut StdRng, n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.gen_range(0.0..10.0),
                rng.gen_range(0.0..10.0),
                rng.gen_range(0.0..10.0),
            ]
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

#[test]
fn posterior_matches_dense_inverse() {
    let mut rng = StdRng::seed_from_u64(1);
    let h = hyp();
    let xs = random_points(&mut rng, 60);
    let ys: Vec<f64> = xs
        .iter()
        .map(|p| (p[0] * 0.7).sin() + p[1] * 0.1 + rng.gen_range(-0.1..0.1))
        .collect();
    let mut gp = Gp::new(h).unwrap();
    for (x, y) in xs.iter().zip(&ys) {
        gp.push(*x, *y).unwrap();
    }
    for q in random_points(&mut rng, 20) {
        let (m, v) = dense(&h, &xs, &ys, &q);
        assert!(rel(gp.mean(&q), m) < 1e-9, "mean {} vs {}", gp.mean(&q), m);
        assert!(
            rel(gp.latent_var(&q), v) < 1e-9,
            "var {} vs {}",
            gp.latent_var(&q),
            v
        );
        assert!(rel(gp.predictive_var(&q), v + h.noise) < 1e-9);
    }
}

#[test]
fn alpha_is_the_dense_k_inverse_times_the_residuals() {
    let mut rng = StdRng::seed_from_u64(5);
    let h = hyp();
    let xs = random_points(&mut rng, 40);
    let ys: Vec<f64> = xs
        .iter()
        .map(|p| p[0].sin() + rng.gen_range(-0.1..0.1))
        .collect();
    let mut gp = Gp::new(h).unwrap();
    for (x, y) in xs.iter().zip(&ys) {
        gp.push(*x, *y).unwrap();
    }
    let n = xs.len();
    let kk = DMatrix::from_fn(n, n, |i, j| {
        k(&h, &xs[i], &xs[j]) + if i == j { h.noise } else { 0.0 }
    });
    let dense = kk.try_inverse().unwrap() * DVector::from_fn(n, |i, _| ys[i] - h.mean);
    for (a, b) in gp.alpha().iter().zip(dense.iter()) {
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{a} vs {b}");
    }
}

#[test]
fn incremental_append_matches_full_refactorisation() {
    let mut rng = StdRng::seed_from_u64(2);
    let h = hyp();
    let xs = random_points(&mut rng, 80);
    let mut gp = Gp::new(h).unwrap();
    for x in &xs {
        gp.push(*x, rng.gen_range(-1.0..1.0)).unwrap();
    }
    let n = xs.len();
    let kk = DMatrix::from_fn(n, n, |i, j| {
        k(&h, &xs[i], &xs[j]) + if i == j { h.noise } else { 0.0 }
    });
    let l = kk.cholesky().unwrap().l();
    for i in 0..n {
        let row = gp.factor_row(i);
        for j in 0..=i {
            assert!(
                (row[j] - l[(i, j)]).abs() < 1e-10 * l[(j, j)].abs().max(1.0),
                "L[{i},{j}]"
            );
        }
    }
}

#[test]
fn repeated_samples_at_one_point_stay_factorisable() {
    let h = Hyperparams {
        noise: 1e-6,
        ..hyp()
    };
    let mut gp = Gp::new(h).unwrap();
    let x = [1.0, 2.0, 3.0];
    for i in 0..50 {
        gp.push(x, 0.5 + 0.01 * i as f64).unwrap();
    }
    // n noisy samples of one point: by hand, the posterior there has latent variance
    // s·σ²/(n·s + σ²) and mean m + s/(n·s + σ²)·Σ(y_i − m). (An explicit inverse of this
    // near-singular K is not accurate enough to serve as the reference.)
    let n = 50.0;
    let sum_r: f64 = (0..50).map(|i| 0.5 + 0.01 * i as f64 - h.mean).sum();
    let expected_var = h.outputscale * h.noise / (n * h.outputscale + h.noise);
    let expected_mean = h.mean + h.outputscale / (n * h.outputscale + h.noise) * sum_r;
    assert!(
        rel(gp.latent_var(&x), expected_var) < 1e-6,
        "{} vs {expected_var}",
        gp.latent_var(&x)
    );
    assert!((gp.mean(&x) - expected_mean).abs() < 1e-9);
}

#[test]
fn non_finite_sample_is_an_error() {
    let mut gp = Gp::new(hyp()).unwrap();
    assert!(gp.push([0.0, 0.0, 0.0], f64::NAN).is_err());
    assert!(gp.push([f64::NAN, 0.0, 0.0], 1.0).is_err());
    assert_eq!(gp.len(), 0);
}

#[test]
fn bad_hyperparameters_are_rejected_by_name() {
    let e = Gp::new(Hyperparams {
        lengthscales: [1.0, -1.0, 1.0],
        ..hyp()
    })
    .unwrap_err();
    assert!(e.to_string().contains("lengthscale"), "{e}");
    let e = Gp::new(Hyperparams {
        noise: 0.0,
        ..hyp()
    })
    .unwrap_err();
    assert!(e.to_string().contains("noise"), "{e}");
}

/// Simulated rewards vs refitting a dense GP with the fantasised points (at their
/// posterior means) appended, at every step — what the published code does.
#[test]
fn fantasy_conditioned_rewards_match_refitting() {
    let env = DynamicFunction::new();
    let grid = env.grid();
    let h = Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [3.0, 3.0, 2.0],
        noise: 0.002,
    };
    let mut rng = StdRng::seed_from_u64(3);
    for (kind, c) in [
        (RewardKind::MeanPlusCVar, 1.0),
        (RewardKind::MeanPlusCStd, 10.0),
        (RewardKind::InformationGain, 0.0),
    ] {
        let mut backend = CpuBackend::new(1);
        let b = backend
            .open_belief(grid, h, RewardSpec::mean_plus_c(kind, c))
            .unwrap();
        // A real trajectory of 40 samples.
        let mut cell = env.start();
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for _ in 0..40 {
            backend.observe(b, cell, env.truth(cell)).unwrap();
            xs.push(grid.point(cell));
            ys.push(env.truth(cell));
            cell = grid.transition(cell, rng.gen_range(0..5));
        }
        let root = grid.transition(cell, 0);
        let tree_path = vec![
            root,
            grid.transition(root, 1),
            grid.transition(grid.transition(root, 1), 3),
        ];
        let req = SimRequest {
            belief: b.0,
            path: tree_path,
            rollout_depth: 21,
            key: 12345,
        };
        let mut out = vec![Vec::new()];
        backend.begin_call(b, root, 23);
        backend
            .simulate(std::slice::from_ref(&req), &mut out)
            .unwrap();
        let cells = backend.walk(&req);
        assert_eq!(out[0].len(), 23);
        assert_eq!(cells.len(), 23);
        let mut fx = xs.clone();
        let mut fy = ys.clone();
        for (j, &cj) in cells.iter().enumerate() {
            let p = grid.point(cj);
            let (m_real, _) = dense(&h, &xs, &ys, &p);
            let (m, v) = dense(&h, &fx, &fy, &p);
            // Fantasies at the mean leave the mean unchanged.
            assert!(
                rel(m, m_real) < 1e-9,
                "step {j}: mean moved {m} vs {m_real}"
            );
            let pred = v.max(0.0) + h.noise;
            let expected = match kind {
                RewardKind::MeanPlusCVar => m + c * pred,
                RewardKind::MeanPlusCStd => m + c * pred.sqrt(),
                RewardKind::InformationGain => 0.5 * (pred / h.noise).ln(),
                other => unreachable!("{other:?} is not in the cases"),
            };
            assert!(
                rel(out[0][j], expected) < 1e-9,
                "step {j}: {} vs {expected}",
                out[0][j]
            );
            fx.push(p);
            fy.push(m_real);
        }
    }
}

#[test]
fn marginal_likelihood_gradient_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(4);
    let xs = random_points(&mut rng, 30);
    let ys: Vec<f64> = xs
        .iter()
        .map(|p| (p[0] * 0.5).cos() + 0.1 * p[2] + rng.gen_range(-0.05..0.05))
        .collect();
    for per_dim in [false, true] {
        let ml = MarginalLikelihood::new(xs.clone(), ys.clone(), per_dim);
        let theta: Vec<f64> = if per_dim {
            vec![0.2, 0.1, 0.9, 1.2, 0.7, -3.0]
        } else {
            vec![0.2, 0.1, 1.0, -3.0]
        };
        let (_, g) = ml.nll_and_grad(&theta).unwrap();
        for i in 0..theta.len() {
            let eps = 1e-5;
            let mut tp = theta.clone();
            tp[i] += eps;
            let mut tm = theta.clone();
            tm[i] -= eps;
            let fd =
                (ml.nll_and_grad(&tp).unwrap().0 - ml.nll_and_grad(&tm).unwrap().0) / (2.0 * eps);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                "θ[{i}]: analytic {} vs fd {fd}",
                g[i]
            );
        }
    }
}
