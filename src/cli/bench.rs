//! `gpomcp bench` (the throughput, lockstep-wave and wave-breakdown tables) and
//! `gpomcp adapters` (the adapters wgpu sees on Vulkan, Metal and DX12).

use std::path::Path;

use anyhow::{Context, Result};
use gpomcp::bench::WaveBreakdown;
use gpomcp::config::Config;

use super::args::BenchArgs;
use super::DEFAULT_CONFIG;

pub fn bench(args: BenchArgs) -> Result<()> {
    let BenchArgs {
        backends,
        batches,
        n: ns,
        min_seconds,
        wave,
        breakdown_episodes,
        breakdown_steps,
        memory: memory_only,
        device_memory,
    } = args;
    if memory_only {
        return memory(&device_memory);
    }
    // Every size is checked before the first measurement (each error names its flag).
    gpomcp::bench::check_sizes(&gpomcp::bench::BenchSizes {
        batches: &batches,
        ns: &ns,
        min_seconds,
        wave,
        breakdown_episodes,
        breakdown_steps,
    })?;
    let max_n = ns.iter().copied().max().unwrap_or(200).max(100) as u32;
    println!("| backend | n | batch | s / batch | steps / s | first batch (s) |");
    println!("|---|---|---|---|---|---|");
    let mut waves = Vec::new();
    let mut breakdowns = Vec::new();
    for name in &backends {
        let made = gpomcp::bench::bench_backend(name, max_n).context("--backends")?;
        let label = made.message.trim_start_matches("backend: ").to_string();
        let mut be = made.backend;
        for &n in &ns {
            for &batch in &batches {
                let t = gpomcp::bench::measure(be.as_mut(), batch, n, min_seconds)?;
                println!(
                    "| {label} | {n} | {batch} | {:.3e} | {:.3e} | {:.3e} |",
                    t.seconds_per_batch, t.steps_per_second, t.first_batch_seconds
                );
            }
        }
        if wave > 0 {
            waves.push((
                label.clone(),
                gpomcp::bench::lockstep_wave(be.as_mut(), wave, 100)?,
            ));
        }
        // Only a backend that times its waves (the GPU) has a breakdown to show.
        if breakdown_episodes > 0 && be.wave_timings().is_some() {
            let mut cfg = Config::from_toml(DEFAULT_CONFIG, Path::new("<built-in>"))?;
            cfg.episode.steps = breakdown_steps;
            cfg.episode.total_simulations = 150 * cfg.episode.steps;
            breakdowns.push((
                label,
                gpomcp::bench::wave_breakdown(be.as_mut(), &cfg.build()?, breakdown_episodes)?,
            ));
        }
    }
    if !waves.is_empty() {
        println!();
        println!("| backend | one lockstep wave of {wave} episodes (n = 100), s |");
        println!("|---|---|");
        for (label, s) in waves {
            println!("| {label} | {s:.3e} |");
        }
    }
    print_breakdowns(&breakdowns, breakdown_steps);
    Ok(())
}

/// The table of where a lockstep wave's time goes, one row per backend that times it.
fn print_breakdowns(breakdowns: &[(String, WaveBreakdown)], breakdown_steps: u32) {
    if breakdowns.is_empty() {
        return;
    }
    println!();
    println!(
        "| backend | lockstep episodes × steps | waves | total s | upload µs/wave | device µs/wave | readback µs/wave | CPU tree µs/wave |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (label, b) in breakdowns {
        println!(
            "| {label} | {} × {breakdown_steps} | {} | {:.2} | {:.0} | {:.0} | {:.0} | {:.0} |",
            b.episodes,
            b.waves,
            b.total_seconds,
            b.upload * 1e6,
            b.dispatch * 1e6,
            b.readback * 1e6,
            b.tree * 1e6
        );
    }
}

/// `bench --memory`: the tables of [`gpomcp::bench_memory::memory_report`].
fn memory(device_memory: &str) -> Result<()> {
    let bytes = gpomcp::bench_memory::parse_size(device_memory)
        .map_err(|e| anyhow::anyhow!("--device-memory: {e}"))?;
    let scenario = Config::from_toml(DEFAULT_CONFIG, Path::new("<built-in>"))?.build()?;
    let cells = gpomcp::rollout::gpu::DEFAULT_TABLE_CELLS;
    let r = gpomcp::bench_memory::memory_report(&scenario, &[50, 200, 1000], cells, bytes)?;
    let mb = |b: u64| b as f64 / 1e6;
    println!(
        "GPU belief of the built-in baseline (f64): table of {} cells before (every cell within reach, solved each call), {} after (gpu.table_cells)",
        r.reach, r.table_cells
    );
    println!();
    println!("| n | factor MB | table MB before | table MB after | episode MB before | episode MB after | 245 episodes GB after | 4,900 episodes GB after | batch in {device_memory} before | after |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for m in &r.memory {
        let (b, a) = (m.before.total(), m.after.total());
        println!(
            "| {} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} |",
            m.n,
            mb(m.after.factor),
            mb(m.before.table),
            mb(m.after.table),
            mb(b),
            mb(a),
            245.0 * a as f64 / 1e9,
            4900.0 * a as f64 / 1e9,
            m.fit_before,
            m.fit_after
        );
    }
    println!();
    println!("| n | per call: cold solves | extended cells | table MFLOP before | table MFLOP after | after / before | simulations | simulation MFLOP |");
    println!("|---|---|---|---|---|---|---|---|");
    for f in &r.flops {
        let mark = if f.measured { "" } else { " (extrapolated)" };
        println!(
            "| {}{mark} | {} | {} | {:.1} | {:.2} | {:.2} % | {} | {:.2} |",
            f.n,
            f.cold,
            f.extended,
            f.table_before as f64 / 1e6,
            f.table_after as f64 / 1e6,
            100.0 * f.table_after as f64 / f.table_before.max(1) as f64,
            f.simulations,
            f.simulation_flops as f64 / 1e6
        );
    }
    Ok(())
}

pub fn adapters() -> Result<()> {
    let all = gpomcp::rollout::gpu::device::list_adapters();
    if all.is_empty() {
        println!("no GPU adapter on Vulkan, Metal or DX12 (on Linux install a Vulkan driver, e.g. apt-get install mesa-vulkan-drivers libvulkan1)");
    }
    for a in &all {
        println!(
            "{}{} [{}] ({}, {}; driver {}) SHADER_F64: {}",
            if a.chosen { "chosen: " } else { "adapter: " },
            a.name,
            a.backend,
            a.device_type,
            if a.hardware { "hardware" } else { "software" },
            a.driver.trim(),
            if a.f64 { "yes" } else { "no" }
        );
    }
    Ok(())
}
