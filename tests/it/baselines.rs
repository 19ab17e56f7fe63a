//! The baseline planners through the episode loop: each executed action is the one the
//! planner's rule picks, recomputed here from an independent GP over the same samples.

use gpomcp::config::Config;
use gpomcp::gp::Gp;
use gpomcp::planner::baselines::{in_workspace_actions, lawnmower_actions};

use crate::common;

/// The small config (noise 0.01) with `planner.kind` and `reward.c`.
fn config(kind: &str, c: f64) -> Config {
    common::small_with(&format!(
        "\"planner.kind\" = \"{kind}\"\n\"reward.c\" = {c:?}\n\"gp.noise\" = 0.01"
    ))
}

fn run_episode(cfg: &Config, seed: u64) -> gpomcp::episode::EpisodeResult {
    gpomcp::runner::run_episode(&cfg.build().unwrap(), seed).unwrap()
}

#[test]
fn greedy_executes_the_one_step_argmax_of_the_posterior_reward() {
    for c in [0.0, 1.0, 10.0] {
        let cfg = config("greedy", c);
        let r = run_episode(&cfg, 0);
        // The CPU backend's f64 arithmetic differs from this dense GP only in rounding.
        assert_greedy(&cfg, &r, c, 1e-9);
    }
}

/// Every action of `r` is within `rel` (relative) of the one-step argmax of μ + c·σ
/// under a GP rebuilt here from the episode's own samples.
fn assert_greedy(cfg: &Config, r: &gpomcp::episode::EpisodeResult, c: f64, rel: f64) {
    let env = cfg.environment().unwrap();
    let grid = env.grid();
    assert_eq!(r.records.len(), 25);
    let mut gp = Gp::new(cfg.hyperparams()).unwrap();
    let cell_of = |rec: &gpomcp::episode::StepRecord| grid.cell([rec.ix, rec.iy, rec.iz]);
    for w in r.records.windows(2) {
        let (prev, next) = (&w[0], &w[1]);
        let here = cell_of(prev);
        gp.push(grid.point(here), prev.value).unwrap();
        // The reward of each in-workspace neighbour, mu + c * sigma (predictive).
        let scored: Vec<(usize, f64)> = in_workspace_actions(grid, here)
            .into_iter()
            .map(|a| {
                let p = grid.point(grid.transition(here, a));
                (a, gp.mean(&p) + c * gp.predictive_var(&p).sqrt())
            })
            .collect();
        let best = scored.iter().map(|x| x.1).fold(f64::MIN, f64::max);
        let chosen = next.action.unwrap() as usize;
        let got = scored.iter().find(|x| x.0 == chosen).unwrap().1;
        assert!(
            got >= best - rel * best.abs().max(1.0),
            "c = {c}, step {}: chose {chosen} ({got}) but best is {best} ({scored:?})",
            next.step
        );
        assert_eq!(next.simulations as usize, scored.len());
    }
    assert_eq!(r.summary.planning_calls, 24);
}

#[test]
fn random_walk_and_lawnmower_follow_their_rules() {
    let cfg = config("random_walk", 10.0);
    let env = cfg.environment().unwrap();
    let grid = env.grid();
    let a = run_episode(&cfg, 5);
    let b = run_episode(&cfg, 5);
    let c = run_episode(&cfg, 6);
    let actions = |r: &gpomcp::episode::EpisodeResult| {
        r.records
            .iter()
            .filter_map(|x| x.action)
            .collect::<Vec<_>>()
    };
    assert_eq!(actions(&a), actions(&b), "seeded: same seed, same walk");
    assert_ne!(actions(&a), actions(&c));
    assert_eq!(a.summary.total_simulations, 0);
    for w in a.records.windows(2) {
        let here = grid.cell([w[0].ix, w[0].iy, w[0].iz]);
        let act = w[1].action.unwrap() as usize;
        assert!(in_workspace_actions(grid, here).contains(&act));
    }
    let cfg = config("lawnmower", 10.0);
    let r = run_episode(&cfg, 0);
    let want = lawnmower_actions(grid, env.start(), 24);
    assert_eq!(
        actions(&r).iter().map(|&x| x as usize).collect::<Vec<_>>(),
        want
    );
    // From the centre (25, 25): along +x towards the nearer edge (x = 49) first.
    assert_eq!((r.records[1].ix, r.records[1].iy), (26, 25));
}

#[test]
fn greedy_runs_on_the_gpu_backend() {
    // Greedy reads the belief only through one-step simulation requests, so any backend
    // runs it.
    let Some(mut gpu) = super::common::gpu_or_skip(64, 1) else {
        return;
    };
    // The paths need not equal the CPU's: mirror-image neighbours tie up to rounding (±x
    // around x = 15 differ by ~1e-15 in f64), and the GPU (f32, or f64 with the driver's fused
    // multiply-adds) may break such ties differently. What must hold is that each of the
    // GPU's choices is the argmax up to f32 precision.
    for c in [1.0, 10.0] {
        let cfg = config("greedy", c);
        let on_gpu =
            gpomcp::runner::run_episode_with(&cfg.build().unwrap(), 0, &mut gpu, |_| {}).unwrap();
        assert_greedy(&cfg, &on_gpu, c, 1e-4);
    }
}

/// E[max(d + sd·Z, 0)] by the trapezoid rule on Z ∈ [−12, 12] (independent of the engine's Φ).
fn ei_quadrature(d: f64, sd: f64) -> f64 {
    let n = 100_000;
    let h = 24.0 / n as f64;
    let f =
        |z: f64| (d + sd * z).max(0.0) * (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let inner: f64 = (1..n).map(|i| f(-12.0 + i as f64 * h)).sum();
    (inner + 0.5 * (f(-12.0) + f(12.0))) * h
}

#[test]
fn greedy_takes_the_one_step_argmax_of_each_objective() {
    for kind in ["information_gain", "expected_improvement"] {
        let cfg = common::small_with(&format!(
            "\"planner.kind\" = \"greedy\"\n\"reward.kind\" = \"{kind}\"\n\"gp.noise\" = 0.01"
        ));
        let r = run_episode(&cfg, 0);
        let env = cfg.environment().unwrap();
        let grid = env.grid();
        let mut gp = Gp::new(cfg.hyperparams()).unwrap();
        let mut best_seen = f64::MIN;
        for w in r.records.windows(2) {
            let (prev, next) = (&w[0], &w[1]);
            let here = grid.cell([prev.ix, prev.iy, prev.iz]);
            gp.push(grid.point(here), prev.value).unwrap();
            best_seen = best_seen.max(prev.value);
            // The objective of each neighbour, from this dense GP: the information gain
            // grows with the predictive variance; EI by quadrature over the latent σ.
            let scored: Vec<(usize, f64)> = in_workspace_actions(grid, here)
                .into_iter()
                .map(|a| {
                    let p = grid.point(grid.transition(here, a));
                    let v = match kind {
                        "information_gain" => 0.5 * (gp.predictive_var(&p) / 0.01).ln(),
                        _ => ei_quadrature(gp.mean(&p) - best_seen, gp.latent_var(&p).sqrt()),
                    };
                    (a, v)
                })
                .collect();
            let best = scored.iter().map(|x| x.1).fold(f64::MIN, f64::max);
            let chosen = next.action.unwrap() as usize;
            let got = scored.iter().find(|x| x.0 == chosen).unwrap().1;
            assert!(
                got >= best - 1e-6 * best.abs().max(1e-9),
                "{kind}, step {}: chose {chosen} ({got:e}) but best is {best:e} ({scored:?})",
                next.step
            );
        }
    }
}
