//! Simulated steps per second of each backend vs batch size (criterion). The GPU rows are
//! measured when an adapter exists (Mesa lavapipe counts) and skipped with a message
//! otherwise. `gpomcp bench` prints the same measurements as a table.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use gpomcp::bench::{requests, setup_beliefs};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend, PrecisionChoice};
use gpomcp::rollout::{RolloutBackend, SimRequest};

fn group(c: &mut Criterion, name: &str, backend: &mut dyn RolloutBackend, batches: &[usize]) {
    let mut g = c.benchmark_group(name);
    g.sample_size(10);
    for n in [50usize, 200] {
        for &batch in batches {
            let (grid, beliefs) = setup_beliefs(backend, batch.clamp(1, 64), n);
            let reqs = requests(&grid, &beliefs, batch);
            let steps: usize = reqs.iter().map(SimRequest::num_steps).sum();
            let mut out = vec![Vec::new(); reqs.len()];
            backend
                .simulate(&reqs, &mut out)
                .expect("the backend simulates");
            g.throughput(Throughput::Elements(steps as u64));
            g.bench_with_input(BenchmarkId::new(format!("n{n}"), batch), &batch, |b, _| {
                b.iter(|| {
                    backend
                        .simulate(&reqs, &mut out)
                        .expect("the backend simulates")
                })
            });
            for (id, _) in beliefs {
                backend.close_belief(id);
            }
        }
    }
    g.finish();
}

fn rollouts(c: &mut Criterion) {
    let batches = [1usize, 16, 256, 4096];
    group(c, "cpu_1_thread", &mut CpuBackend::new(1), &batches);
    group(c, "cpu_all_threads", &mut CpuBackend::new(0), &batches);
    match GpuBackend::new(AdapterChoice::Any, PrecisionChoice::Auto, 200, 24) {
        Ok(mut gpu) => {
            let name = format!("gpu {}", gpu.adapter_name());
            group(c, &name, &mut gpu, &[1, 16, 256, 4096, 65536]);
        }
        Err(e) => eprintln!("SKIPPED GPU rows: {e}"),
    }
}

criterion_group!(benches, rollouts);
criterion_main!(benches);
