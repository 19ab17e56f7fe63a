//! `gpomcp bench --memory`: what the GPU backend holds and issues per episode, counted on
//! the host (no device needed): a belief's device bytes at several sample counts, the
//! largest lockstep batch a device's memory holds, and each planning call's table and
//! simulation FLOPs — all against the from-scratch table the backend used before its
//! tables were lazy (every reachable cell solved at every call).

use crate::env::Grid;
use crate::rollout::cpu::CpuBackend;
use crate::rollout::gpu::accounting::{
    belief_bytes, job_flops, BeliefBytes, CallCount, Counting, TableCounts, KERNEL_FLOPS,
};
use crate::rollout::gpu::layout::{Precision, MAX_STEPS};
use crate::rollout::gpu::page::PageDims;
use crate::rollout::gpu::reachable_cells;
use crate::scenario::Scenario;

/// A belief's bytes at one sample count, before and after, and the batches that fit.
#[derive(Debug, Clone, Copy)]
pub struct MemoryRow {
    pub n: u32,
    pub before: BeliefBytes,
    pub after: BeliefBytes,
    /// Episodes whose beliefs fit the device memory.
    pub fit_before: u64,
    pub fit_after: u64,
}

/// One planning call's FLOPs at `n` samples (measured, or extrapolated from the last
/// measured call when the episode never reaches n).
#[derive(Debug, Clone, Copy)]
pub struct FlopRow {
    pub n: u32,
    pub measured: bool,
    pub cold: u64,
    pub extended: u64,
    pub table_before: u64,
    pub table_after: u64,
    pub simulations: u64,
    pub simulation_flops: u64,
}

/// The whole report.
#[derive(Debug, Clone)]
pub struct MemoryReport {
    /// Cells within reach of the grid's centre: the from-scratch table's size.
    pub reach: u32,
    pub table_cells: u32,
    pub memory: Vec<MemoryRow>,
    pub flops: Vec<FlopRow>,
}

/// Bytes of a belief of `n` samples with a table of `cells` cells, in f64.
fn bytes(n: u32, cells: u32) -> BeliefBytes {
    let dims = PageDims::fit(n, cells, u64::MAX, Precision::F64).expect("no binding limit");
    belief_bytes(&dims, Precision::F64)
}

/// Cells within `depth` moves of the grid's centre, obstacles ignored (what the
/// backend sizes tables by).
fn reach_of(grid: &Grid, depth: u32) -> u32 {
    let open = Grid {
        blocked: None,
        ..grid.clone()
    };
    let centre = grid.cell(grid.dims.map(|d| d / 2));
    reachable_cells(&open, centre, depth).len() as u32
}

/// Counts one episode of `scenario` (seed 0) on the host model of a GPU backend with
/// `table_cells` cells per table, and reports at each of `ns`.
pub fn memory_report(
    scenario: &Scenario,
    ns: &[u32],
    table_cells: u32,
    device_memory: u64,
) -> Result<MemoryReport, crate::episode::EpisodeError> {
    let depth = scenario.settings.horizon.min(MAX_STEPS);
    let reach = reach_of(scenario.env.grid(), depth);
    let after_cells = reach.min(table_cells);
    let memory = ns
        .iter()
        .map(|&n| {
            let (before, after) = (bytes(n, reach), bytes(n, after_cells));
            MemoryRow {
                n,
                before,
                after,
                fit_before: device_memory / before.total().max(1),
                fit_after: device_memory / after.total().max(1),
            }
        })
        .collect();
    let mut model = Counting::new(CpuBackend::new(1), depth, table_cells);
    crate::runner::run_episode_with(scenario, 0, &mut model, |_| {})?;
    // Calls whose simulations span the whole horizon (the last ones of an episode are
    // cut short by its budget and would understate the work).
    let calls: Vec<CallCount> = model
        .calls()
        .iter()
        .filter(|c| c.max_depth >= depth)
        .copied()
        .collect();
    let flops = ns.iter().map(|&n| flop_row(&calls, n)).collect();
    Ok(MemoryReport {
        reach,
        table_cells: after_cells,
        memory,
        flops,
    })
}

/// The mean of `calls`' counts (`None` for none).
fn mean(calls: &[&CallCount]) -> Option<CallCount> {
    let k = calls.len() as u64;
    let first = calls.first()?;
    let sum = |f: fn(&TableCounts) -> u64| calls.iter().map(|c| f(&c.counts)).sum::<u64>() / k;
    Some(CallCount {
        n: (calls.iter().map(|c| c.n as u64).sum::<u64>() / k) as u32,
        reach: (calls.iter().map(|c| c.reach as u64).sum::<u64>() / k) as u32,
        max_depth: first.max_depth,
        counts: TableCounts {
            calls: 1,
            rounds: sum(|c| c.rounds),
            cold: sum(|c| c.cold),
            extended: sum(|c| c.extended),
            entries: sum(|c| c.entries),
            table_flops: sum(|c| c.table_flops),
            simulations: sum(|c| c.simulations),
            simulation_flops: sum(|c| c.simulation_flops),
            conditioning_terms: sum(|c| c.conditioning_terms),
        },
    })
}

/// The mean call within 5 samples of `n`, or the mean of the last 10 calls carried to
/// n: the same cells solved and extended, each entry and dot product n long, and each
/// conditioning term of the simulations 2 FLOPs longer per extra sample.
fn flop_row(calls: &[CallCount], n: u32) -> FlopRow {
    let near: Vec<&CallCount> = calls.iter().filter(|c| c.n.abs_diff(n) <= 5).collect();
    if let Some(c) = mean(&near) {
        return FlopRow {
            n,
            measured: true,
            cold: c.counts.cold,
            extended: c.counts.extended,
            table_before: c.full_table_flops(),
            table_after: c.counts.table_flops,
            simulations: c.counts.simulations,
            simulation_flops: c.counts.simulation_flops,
        };
    }
    let tail: Vec<&CallCount> = calls.iter().rev().take(10).collect();
    let Some(last) = mean(&tail) else {
        return FlopRow {
            n,
            measured: false,
            cold: 0,
            extended: 0,
            table_before: 0,
            table_after: 0,
            simulations: 0,
            simulation_flops: 0,
        };
    };
    let k = last.counts;
    let (n0, n1) = (last.n as u64, n as u64);
    let extended_entries = k.entries.saturating_sub(k.cold * n0);
    let table_after = k.cold * job_flops(0, n1)
        + extended_entries * (KERNEL_FLOPS + 2 * n1 + 2)
        + k.extended * (4 * n1 + 2);
    let simulation_flops = (k.simulation_flops as i128
        + 2 * (n1 as i128 - n0 as i128) * k.conditioning_terms as i128)
        .max(0) as u64;
    FlopRow {
        n,
        measured: false,
        cold: k.cold,
        extended: k.extended,
        table_before: last.reach as u64 * job_flops(0, n1),
        table_after,
        simulations: k.simulations,
        simulation_flops,
    }
}

/// Parses a memory size: bytes, or a number with KB, MB, GB, TB (powers of 1000) or
/// KiB, MiB, GiB, TiB (powers of 1024).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let unit_bytes: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "kb" | "k" => 1e3,
        "mb" | "m" => 1e6,
        "gb" | "g" => 1e9,
        "tb" | "t" => 1e12,
        "kib" => 1024.0,
        "mib" => 1024f64.powi(2),
        "gib" => 1024f64.powi(3),
        "tib" => 1024f64.powi(4),
        other => {
            return Err(format!(
                "unknown unit {other:?} in {text:?} (use e.g. 80GB or 80GiB)"
            ))
        }
    };
    let value: f64 = num
        .parse()
        .map_err(|_| format!("{text:?} is not a size (use e.g. 80GB or 80GiB)"))?;
    let bytes = value * unit_bytes;
    if !(1.0..1e18).contains(&bytes) {
        return Err(format!("{text:?} is out of range (1 byte to 1 EB)"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_both_unit_systems_and_bad_ones_are_errors() {
        assert_eq!(parse_size("80GB"), Ok(80_000_000_000));
        assert_eq!(parse_size("80 GiB"), Ok(80 * (1 << 30)));
        assert_eq!(parse_size("1.5MB"), Ok(1_500_000));
        assert_eq!(parse_size("4096"), Ok(4096));
        for bad in ["", "GB", "80XB", "-5GB", "0", "1e30"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_from_scratch_table_was_the_paper_grids_reach() {
        // The dynamic function: every action advances t by one, so d moves from the
        // centre reach the L1 ball of radius d in x-y at time t + d, 2d(d + 1) + 1 cells:
        // Σ_{d=0}^{24} = 2·4900 + 2·300 + 25 = 10,425 cells.
        use crate::env::Environment;
        let env = crate::env::dynamic::DynamicFunction::new();
        assert_eq!(reach_of(env.grid(), 24), 10_425);
        // 10,425 × 200 × 8 B of v alone: 16.7 MB.
        let b = bytes(200, 10_425);
        assert!(b.table > 16_600_000 && b.table < 17_000_000, "{}", b.table);
    }
}
