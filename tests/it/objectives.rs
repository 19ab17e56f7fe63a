//! The objectives (`[reward] kind` = information_gain, expected_improvement,
//! max_value_entropy) through the CPU backend, against computations made here without the
//! engine's GP: a dense posterior covariance (nalgebra) for the mutual information, and
//! quadrature for expected improvement; their config keys' checks.

use std::path::Path;

use nalgebra::{DMatrix, DVector};

use gpomcp::config::Config;
use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::{CellId, Environment, Grid};
use gpomcp::gp::Hyperparams;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{Incumbent, RewardKind, RewardSpec, RolloutBackend, SimRequest};

const HYP: Hyperparams = Hyperparams {
    mean: 0.02,
    outputscale: 0.03,
    lengthscales: [3.0, 4.0, 2.0],
    noise: 0.004,
};

/// The kernel, written out: s exp(−Σ dᵢ²/(2lᵢ²)).
fn k(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let e: f64 = (0..3)
        .map(|i| (a[i] - b[i]).powi(2) / (2.0 * HYP.lengthscales[i].powi(2)))
        .sum();
    HYP.outputscale * (-e).exp()
}

/// The dense real-data posterior: mean at `p` and covariance over `p`, given samples.
fn posterior(x: &[[f64; 3]], y: &[f64], p: &[[f64; 3]]) -> (DVector<f64>, DMatrix<f64>) {
    let n = x.len();
    let kxx = DMatrix::from_fn(n, n, |i, j| {
        k(&x[i], &x[j]) + HYP.noise * (i == j) as u8 as f64
    });
    let kpx = DMatrix::from_fn(p.len(), n, |i, j| k(&p[i], &x[j]));
    let kpp = DMatrix::from_fn(p.len(), p.len(), |i, j| k(&p[i], &p[j]));
    let chol = kxx.cholesky().unwrap();
    let resid = DVector::from_iterator(n, y.iter().map(|v| v - HYP.mean));
    let mean = kpx.clone() * chol.solve(&resid) + DVector::from_element(p.len(), HYP.mean);
    let cov = kpp - kpx.clone() * chol.solve(&kpx.transpose());
    (mean, cov)
}

/// A belief with `n` real samples along a walk from the grid's centre, and its samples.
fn belief(
    cpu: &mut CpuBackend,
    grid: &Grid,
    spec: RewardSpec,
    n: usize,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    let env = DynamicFunction::new();
    let id = cpu.open_belief(grid, HYP, spec).unwrap();
    assert_eq!(id.0, 0);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let mut cell = grid.cell([25, 25, 0]);
    for i in 0..n {
        let v = env.truth(cell) * 5.0;
        cpu.observe(id, cell, v).unwrap();
        x.push(grid.point(cell));
        y.push(v);
        cell = grid.transition(cell, [1, 2, 1, 3, 0][i % 5]);
    }
    (x, y)
}

/// The per-step rewards of one simulation along `path` (root first), no rollout.
fn rewards(cpu: &mut CpuBackend, path: Vec<CellId>) -> Vec<f64> {
    let req = SimRequest {
        belief: 0,
        path,
        rollout_depth: 0,
        key: 0,
    };
    let mut out = vec![Vec::new()];
    cpu.simulate(&[req], &mut out).unwrap();
    out.pop().unwrap()
}

#[test]
fn information_gain_of_a_path_is_its_mutual_information_with_the_field() {
    let env = DynamicFunction::new();
    let grid = env.grid();
    for n in [0, 6, 30] {
        let mut cpu = CpuBackend::new(1);
        let spec = RewardSpec {
            kind: RewardKind::InformationGain,
            ..RewardSpec::default()
        };
        let (x, y) = belief(&mut cpu, grid, spec, n);
        let root = grid.cell([26, 24, 5]);
        cpu.begin_call(gpomcp::rollout::BeliefId(0), root, 12);
        // A path that revisits a cell and moves through the sampled region.
        let mut path = vec![root];
        let mut c = root;
        for a in [1, 1, 3, 0, 2, 2, 4, 0, 1, 3] {
            c = grid.transition(c, a);
            path.push(c);
        }
        let steps = rewards(&mut cpu, path.clone());
        let got: f64 = steps.iter().sum();
        // I(y_path; f | data) = ½ ln det(I + Σ_path/σ²ₙ), Σ_path the posterior covariance.
        let p: Vec<[f64; 3]> = path[1..].iter().map(|&c| grid.point(c)).collect();
        let cov = if n == 0 {
            DMatrix::from_fn(p.len(), p.len(), |i, j| k(&p[i], &p[j]))
        } else {
            posterior(&x, &y, &p).1
        };
        let m = DMatrix::identity(p.len(), p.len()) + cov / HYP.noise;
        let want = 0.5 * m.determinant().ln();
        assert!(
            (got - want).abs() <= 1e-10 * want.abs(),
            "n = {n}: sum {got}, ½ ln det {want}"
        );
        assert!(steps.iter().all(|&s| s >= 0.0), "{steps:?}");
    }
}

/// E[max(μ + σZ − y*, 0)] by the trapezoid rule on Z ∈ [−12, 12] (no Φ, no φ of ours).
fn ei_quadrature(d: f64, sd: f64) -> f64 {
    let n = 200_000;
    let h = 24.0 / n as f64;
    let f =
        |z: f64| (d + sd * z).max(0.0) * (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    (0..=n)
        .map(|i| {
            let z = -12.0 + i as f64 * h;
            let w = if i == 0 || i == n { 0.5 } else { 1.0 };
            w * f(z)
        })
        .sum::<f64>()
        * h
}

#[test]
fn expected_improvement_matches_quadrature_for_both_incumbents() {
    let env = DynamicFunction::new();
    let grid = env.grid();
    for (incumbent, xi) in [(Incumbent::BestObserved, 0.0), (Incumbent::BestMean, 0.01)] {
        let mut cpu = CpuBackend::new(1);
        let spec = RewardSpec {
            kind: RewardKind::ExpectedImprovement,
            incumbent,
            xi,
            ..RewardSpec::default()
        };
        let (x, y) = belief(&mut cpu, grid, spec, 12);
        let ystar = match incumbent {
            Incumbent::BestObserved => y.iter().copied().fold(f64::MIN, f64::max),
            Incumbent::BestMean => {
                let (m, _) = posterior(&x, &y, &x);
                m.iter().copied().fold(f64::MIN, f64::max)
            }
        };
        for target in [[25, 26, 3], [30, 30, 3], [24, 25, 2]] {
            let root = grid.cell([target[0], target[1] - 1, target[2] - 1]);
            cpu.begin_call(gpomcp::rollout::BeliefId(0), root, 4);
            let cell = grid.cell(target);
            let got = rewards(&mut cpu, vec![root, cell])[0];
            let (m, cov) = posterior(&x, &y, &[grid.point(cell)]);
            let want = ei_quadrature(m[0] - ystar - xi, cov[(0, 0)].max(0.0).sqrt());
            assert!(
                (got - want).abs() <= 1e-7 * want.abs().max(1e-12),
                "{incumbent:?} at {target:?}: {got:e} vs quadrature {want:e}"
            );
        }
    }
}

#[test]
fn max_value_entropy_is_positive_and_a_revisit_is_worth_less() {
    let env = DynamicFunction::new();
    let grid = env.grid();
    let mut cpu = CpuBackend::new(1);
    let spec = RewardSpec {
        kind: RewardKind::MaxValueEntropy,
        samples: 16,
        ..RewardSpec::default()
    };
    belief(&mut cpu, grid, spec, 10);
    let root = grid.cell([27, 27, 4]);
    cpu.begin_call(gpomcp::rollout::BeliefId(0), root, 8);
    let cell = grid.transition(root, 1);
    // The same cell twice (the dynamic function's time axis moves on, so: stay in place
    // means the next slice; use the same cell id explicitly).
    let r = rewards(&mut cpu, vec![root, cell, cell]);
    assert!(r[0] > 0.0 && r[1] > 0.0, "{r:?}");
    assert!(r[1] < r[0], "the second look at a cell tells less: {r:?}");
    // The same call twice: the same maxima, the same bits.
    cpu.begin_call(gpomcp::rollout::BeliefId(0), root, 8);
    assert_eq!(rewards(&mut cpu, vec![root, cell, cell]), r);
}

fn config_error(reward: &str) -> String {
    let text = format!(
        "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[reward]\n{reward}\n[episode]\nsteps = 10\ntotal_simulations = 100\n"
    );
    Config::from_toml(&text, Path::new("obj.toml"))
        .map(|_| ())
        .expect_err(reward)
        .to_string()
}

#[test]
fn a_key_of_another_kind_or_out_of_range_is_an_error_naming_it() {
    for (reward, key, says) in [
        ("xi = 0.1", "reward.xi", "expected_improvement"),
        (
            "kind = \"max_value_entropy\"\nxi = 0.1",
            "reward.xi",
            "max_value_entropy",
        ),
        (
            "kind = \"information_gain\"\nincumbent = \"best_mean\"",
            "reward.incumbent",
            "information_gain",
        ),
        (
            "kind = \"expected_improvement\"\nsamples = 5",
            "reward.samples",
            "max_value_entropy",
        ),
        (
            "kind = \"expected_improvement\"\nxi = -1.0",
            "reward.xi",
            ">= 0",
        ),
        (
            "kind = \"expected_improvement\"\nxi = nan",
            "reward.xi",
            ">= 0",
        ),
        (
            "kind = \"max_value_entropy\"\nsamples = 0",
            "reward.samples",
            "between 1 and 64",
        ),
        (
            "kind = \"max_value_entropy\"\nsamples = 65",
            "reward.samples",
            "between 1 and 64",
        ),
        (
            "kind = \"expected_improvement\"\nincumbent = \"best\"",
            "incumbent",
            "best_observed",
        ),
    ] {
        let e = config_error(reward);
        assert!(e.contains("obj.toml"), "{reward}: {e}");
        assert!(e.contains(key) && e.contains(says), "{reward}: {e}");
    }
    // Each kind with its own keys is accepted, and written back as given.
    for reward in [
        "kind = \"information_gain\"",
        "kind = \"expected_improvement\"\nincumbent = \"best_mean\"\nxi = 0.01",
        "kind = \"max_value_entropy\"\nsamples = 64",
    ] {
        let text = format!(
            "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[reward]\n{reward}\n[episode]\nsteps = 10\ntotal_simulations = 100\n"
        );
        let cfg = Config::from_toml(&text, Path::new("obj.toml")).unwrap();
        let back = Config::from_toml(&cfg.to_toml(), Path::new("back.toml")).unwrap();
        assert_eq!(back.reward, cfg.reward, "{reward}");
    }
}
