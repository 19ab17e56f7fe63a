//! What `--backend auto` picks, by a cost model rather than by the mere presence of a GPU.
//!
//! A lockstep batch on the GPU advances every episode by one wave per round trip, so its
//! time is about (simulations per episode / W) × the round trip, almost independent of
//! how many episodes share the waves (until the device is full). The CPU runs episodes
//! independently on its cores, so its time grows with episodes × K. `auto` uses the GPU
//! only where the model says it is faster, and never in f32 for a belief f32 cannot carry.

/// The CPU's measured cost of one simulation (tree + one rollout of 24 steps) on one core:
/// 0.45–0.57 s per paper-baseline episode of 29,850 simulations (BENCHMARKS.md).
pub const CPU_SECONDS_PER_SIMULATION: f64 = 0.5 / 29_850.0;

/// The assumed round trip of one wave on a discrete GPU (upload, dispatch, wait, read
/// back): a Vulkan submit/fence/map cycle costs tens of microseconds; this is not a
/// measurement on an H100 (no device was lent when it was set), so `scripts/device-check.sh`
/// prints the measured value for the card at hand.
pub const GPU_SECONDS_PER_WAVE: f64 = 2e-4;

/// The assumed sustained f64 rate of a data-centre GPU on the rollout shader (an H100's
/// peak without tensor cores is ≈ 34e12 FLOP/s; a third of it, for a kernel of dot
/// products that also waits on memory). Not a measurement, like the round trip.
pub const GPU_F64_FLOPS_PER_SECOND: f64 = 1e13;

/// A planning call's table work in the paper's setting, counted by `gpomcp bench
/// --memory` (BENCHMARKS.md): cells solved from scratch and cells extended per call late
/// in a baseline episode (the most of any part of it).
pub const COLD_CELLS_PER_CALL: u64 = 200;
pub const EXTENDED_CELLS_PER_CALL: u64 = 830;

/// Below this noise/outputscale ratio, f32 variances lose their leading digits to
/// cancellation (the relative error of var − w·w is about 6e-8 / ratio: 6e-6 at 1e-2) and
/// near-ties of the tree flip; `auto` does not run such a belief in f32, and an explicit
/// f32 run warns.
pub const F32_MIN_NOISE_RATIO: f64 = 1e-2;

/// The shape of the work a backend is chosen for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workload {
    /// Episodes run together (one lockstep batch on the GPU).
    pub episodes: usize,
    /// Simulations per episode (the episode's rollout budget).
    pub simulations_per_episode: u64,
    /// Planning calls per episode (at most steps − 1); each rounds its waves up.
    pub planning_calls: u64,
    /// W and K of the planner.
    pub simulations_per_wave: u32,
    pub rollouts_per_leaf: u32,
    /// Steps per simulation (the planner's horizon).
    pub depth: u32,
    /// The smallest noise / outputscale over the beliefs.
    pub noise_ratio: f64,
}

impl Workload {
    /// Estimated seconds on `cores` CPU cores.
    pub fn cpu_seconds(&self, cores: usize) -> f64 {
        let sims = self.episodes as f64 * self.simulations_per_episode as f64;
        sims * self.rollouts_per_leaf as f64 * CPU_SECONDS_PER_SIMULATION / cores.max(1) as f64
    }

    /// Waves per episode: each planning call hands out its simulations W at a time.
    pub fn waves(&self) -> u64 {
        let calls = self.planning_calls.max(1);
        let per_call = self.simulations_per_episode.div_ceil(calls);
        calls * per_call.div_ceil(self.simulations_per_wave.max(1) as u64)
    }

    /// FLOPs one episode's share of a wave issues on the GPU, at the episode's middle
    /// sample count: its W × K simulations, and its planning call's table work spread
    /// over the call's waves (`gpu::accounting`'s counts).
    pub fn gpu_flops_per_episode_wave(&self) -> f64 {
        use super::gpu::accounting::{job_flops, simulation_flops};
        let calls = self.planning_calls.max(1);
        let n = calls / 2 + 1;
        let sims = (self.simulations_per_wave.max(1) * self.rollouts_per_leaf.max(1)) as u64;
        let table = COLD_CELLS_PER_CALL * job_flops(0, n)
            + EXTENDED_CELLS_PER_CALL * job_flops(n.saturating_sub(1), n);
        let waves_per_call = (self.waves() / calls).max(1);
        sims as f64 * simulation_flops(n, self.depth as u64) as f64
            + table as f64 / waves_per_call as f64
    }

    /// Estimated seconds on a GPU: each wave costs its round trip, or its FLOPs at
    /// [`GPU_F64_FLOPS_PER_SECOND`] where a batch is large enough to fill the device.
    pub fn gpu_seconds(&self) -> f64 {
        let device =
            self.episodes as f64 * self.gpu_flops_per_episode_wave() / GPU_F64_FLOPS_PER_SECOND;
        self.waves() as f64 * device.max(GPU_SECONDS_PER_WAVE)
    }
}

/// Why `auto` takes the CPU over an available hardware GPU, or `None` to take the GPU.
pub fn prefer_cpu(w: &Workload, gpu_has_f64: bool, cores: usize) -> Option<String> {
    if !gpu_has_f64 && w.noise_ratio < F32_MIN_NOISE_RATIO {
        return Some(format!(
            "the GPU has no f64 shaders and noise/outputscale = {:.1e} < {F32_MIN_NOISE_RATIO:e}: f32 cannot carry this belief",
            w.noise_ratio
        ));
    }
    let (cpu, gpu) = (w.cpu_seconds(cores), w.gpu_seconds());
    (gpu >= cpu).then(|| {
        format!(
            "estimated {cpu:.1} s on {cores} CPU core(s) vs {gpu:.1} s on the GPU ({} episode(s), {} waves each of {}×{} rollouts)",
            w.episodes,
            w.waves(),
            w.simulations_per_wave,
            w.rollouts_per_leaf
        )
    })
}

/// The warning an explicit f32 GPU run gets for an ill-conditioned belief.
pub fn f32_warning(w: &Workload) -> Option<String> {
    (w.noise_ratio < F32_MIN_NOISE_RATIO).then(|| {
        format!(
            "warning: running in f32 with noise/outputscale = {:.1e} < {F32_MIN_NOISE_RATIO:e}: trajectories will differ from the f64 CPU backend's (use --gpu-precision f64 or --backend cpu)",
            w.noise_ratio
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn work(episodes: usize, w: u32, k: u32, ratio: f64) -> Workload {
        Workload {
            episodes,
            simulations_per_episode: 29_850,
            planning_calls: 199,
            simulations_per_wave: w,
            rollouts_per_leaf: k,
            depth: 24,
            noise_ratio: ratio,
        }
    }

    #[test]
    fn one_episode_stays_on_the_cpu_and_a_big_batch_goes_to_the_gpu() {
        // One episode: 0.5 s on one core vs 29,850 × 2e-4 = 6 s of waves.
        assert!(prefer_cpu(&work(1, 1, 1, 24.0), true, 1).is_some());
        // 245 episodes on 16 cores: 245 × 0.5 / 16 = 7.7 s vs 6 s → GPU.
        assert!(prefer_cpu(&work(245, 1, 1, 24.0), true, 16).is_none());
        // W = 16: each call's 150 simulations take ⌈150 / 16⌉ = 10 waves, 1,990 in all
        // (0.4 s): 16 episodes on 16 cores (0.5 s) go to the GPU.
        assert_eq!(work(1, 16, 1, 1.0).waves(), 1990);
        assert!(prefer_cpu(&work(16, 16, 1, 24.0), true, 16).is_none());
    }

    #[test]
    fn very_large_batches_are_bound_by_the_devices_flops() {
        // The baseline at n = 100 (the middle of 199 calls): a 24-step simulation is
        // Σ_j [Σ_{a<j} (52 + 200 + 2a + 3) + 2j + 11] = 75,244 FLOPs, and a call's table
        // 200 cold solves of 15,702 + 830 extensions of 654 = 3,683,220, over 150 waves:
        // 99,798.8 per episode per wave (summed by hand in Python).
        let w = work(4900, 1, 1, 24.0);
        assert!((w.gpu_flops_per_episode_wave() - 99_798.8).abs() < 1.0);
        // 4,900 episodes: 0.49 GFLOP per wave, 49 µs at 1e13 FLOP/s: the round trip rules.
        assert!((w.gpu_seconds() - 29_850.0 * GPU_SECONDS_PER_WAVE).abs() < 1e-9);
        // 100,000 episodes: 10 GFLOP per wave, 1.0 ms, five round trips.
        let big = work(100_000, 1, 1, 24.0);
        let want = 29_850.0 * 100_000.0 * 99_798.8 / GPU_F64_FLOPS_PER_SECOND;
        assert!(
            (big.gpu_seconds() / want - 1.0).abs() < 1e-4,
            "{}",
            big.gpu_seconds()
        );
    }

    #[test]
    fn f32_never_carries_an_ill_conditioned_belief_under_auto() {
        let w = work(4900, 1, 1, 4e-7);
        assert!(prefer_cpu(&w, false, 1)
            .unwrap()
            .contains("f32 cannot carry"));
        assert!(prefer_cpu(&w, true, 1).is_none());
        assert!(f32_warning(&w).is_some());
        assert!(f32_warning(&work(1, 1, 1, 24.0)).is_none());
    }
}
