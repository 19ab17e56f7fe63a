use gpomcp::config::Config;
use std::time::Instant;
fn main() {
    for path in [
        "configs/dynamic-baseline.toml",
        "configs/lake-synthetic-1.toml",
    ] {
        let cfg = Config::from_path(path.as_ref()).unwrap();
        let scenario = cfg.build().unwrap();
        let r = gpomcp::runner::run_episode(&scenario, 0).unwrap();
        let env = scenario.env.clone();
        let g = env.grid();
        let s: Vec<_> = r
            .records
            .iter()
            .map(|x| (g.cell([x.ix, x.iy, x.iz]), x.value))
            .collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        for _ in 0..3 {
            let t = Instant::now();
            let m = pool
                .install(|| gpomcp::metrics::map_errors(&*env, scenario.hyperparams, &s).unwrap());
            println!(
                "{path}: {} cells, n = {}, rmse {:.6}: {:.1} ms (1 thread)",
                m.cells,
                s.len(),
                m.rmse,
                t.elapsed().as_secs_f64() * 1e3
            );
        }
    }
}
