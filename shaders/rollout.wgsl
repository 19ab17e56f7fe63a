// Batched rollouts over GP beliefs (host side: src/rollout/gpu/; math: src/gp/fantasy.rs).
// The host prepends src/rollout/gpu/layout.rs's definitions: `real` (f32 or f64), the
// constants MAX_STEPS, MAX_ACTIONS, PATH_TRI, EMPTY, WORKGROUP, MAX_MES_SAMPLES, `kexp`,
// the objectives' `step_reward` (objective_wgsl.rs) and the dot products dot_* (the CPU's
// gp::dot, operation for operation). Entry points:
//   solve_cells: per wave, for each cell its simulations touch that is not current: v =
//                L^-1 k(X, x) from scratch (O(n^2)) or extended by the samples since its
//                last solve (O(n) each), then mu = m + v.beta, var = s - v.v (O(n)).
//   rollout:     per simulation request: walk the tree path and the keyed random rollout,
//                condition the variance on the fantasised path, write every step's reward.
//   probe_exp:   kexp of every element of table_v (pins the kernel's exp to the CPU's).
//   probe_special: the objectives' ln, ln Phi, EI and MES terms, likewise.
// All buffers are per page (a group of beliefs that fits the adapter's binding limits).
// Every formula follows the CPU backend's order of operations, so that in f64 the two
// backends agree to the last bits the hardware allows.

// One per belief; written by layout.rs's BeliefMeta::encode.
struct BeliefMeta {
    dims: vec4<u32>,            // nx, ny, nz, number of actions
    actions: array<vec4<i32>, MAX_ACTIONS>,
    n: u32,                     // real samples
    reward_kind: u32,           // 0: mu + c sigma, 1: mu + c sigma^2, 2: information gain,
                                // 3: expected improvement, 4: max-value entropy
    hash_mask: u32,             // the largest hash's slots - 1 (each round's own mask
                                // is its hash's first entry, see lookup)
    num_cells: u32,             // slots of the belief's table (host-managed, cells.rs)
    origin: array<real, 4>,
    step: array<real, 4>,
    neg_half_inv_l2: array<real, 4>, // -1 / (2 l_i^2)
    mean: real,
    outputscale: real,
    noise: real,
    c: real,
    objective: array<real, 4>,  // incumbent y*, xi, number of maxima, unused
    maxima: array<real, MAX_MES_SAMPLES>, // max-value entropy's sampled maxima
}

// Capacities that index the flat per-page arrays.
struct PageShape {
    n_cap: u32,       // samples per belief
    cell_cap: u32,    // table cells per belief
    hash_cap: u32,    // hash slots per belief
    count: u32,       // requests (rollout), jobs (solve) or values (probe) in this dispatch
}

// The real-data posterior at a table cell.
struct CellEntry {
    mean: real,
    variance: real,
    cell: u32,
    pad: u32,
}

// One simulated step's reward and the cell it visited.
struct StepOut {
    reward: real,
    cell: u32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> shape: PageShape;
@group(0) @binding(1) var<storage, read> beliefs: array<BeliefMeta>;
@group(0) @binding(2) var<storage, read_write> table_v: array<real>;
@group(0) @binding(3) var<storage, read_write> table_c: array<CellEntry>;
// solve_cells: samples (xyz, beta in w) and the packed factor L.
@group(0) @binding(4) var<storage, read> samples: array<vec4<real>>;
@group(0) @binding(5) var<storage, read> factor: array<real>;
// solve_cells: the beliefs whose tables to solve. rollout: requests.
@group(0) @binding(6) var<storage, read> jobs: array<u32>;
// rollout only: cell -> table slot hash and the outputs.
@group(0) @binding(7) var<storage, read> hash: array<vec2<u32>>;
@group(0) @binding(8) var<storage, read_write> outs: array<StepOut>;

// The PCG-RXS-M-XS hash, identical to rollout::rng::pcg_hash.
fn pcg_hash(input: u32) -> u32 {
    let state = input * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn rollout_action(key: u32, step: u32, num_actions: u32) -> u32 {
    return pcg_hash(key ^ pcg_hash(step)) % num_actions;
}

fn coords(m: BeliefMeta, cell: u32) -> vec3<u32> {
    let ix = cell % m.dims.x;
    let rest = cell / m.dims.x;
    return vec3<u32>(ix, rest % m.dims.y, rest / m.dims.y);
}

// Grid::point: origin + step * index, per axis.
fn point(m: BeliefMeta, cell: u32) -> vec3<real> {
    let c = coords(m, cell);
    return vec3<real>(
        m.origin[0] + m.step[0] * real(c.x),
        m.origin[1] + m.step[1] * real(c.y),
        m.origin[2] + m.step[2] * real(c.z),
    );
}

// Grid::offset: the cell at `off` from `cell`, or EMPTY off the grid.
fn offset(m: BeliefMeta, cell: u32, off: vec4<i32>) -> u32 {
    let c = vec3<i32>(coords(m, cell)) + off.xyz;
    let d = vec3<i32>(m.dims.xyz);
    if (any(c < vec3<i32>(0)) || any(c >= d)) {
        return EMPTY;
    }
    let u = vec3<u32>(c);
    return u.x + m.dims.x * (u.y + m.dims.y * u.z);
}

// Grid::transition with the table slot of the cell reached: a move off the grid, or into
// a cell the call's hash marks BLOCKED (the host puts every wall a walk can meet there,
// rollout/gpu/table.rs), becomes "stay" (action 0); if that too is off the grid or
// blocked, the cell is kept. Returns (cell, slot), the slot EMPTY for a cell outside the
// table (a host bug, reported by the caller).
fn step_to(m: BeliefMeta, b: u32, cell: u32, slot: u32, action: u32) -> vec2<u32> {
    var next = offset(m, cell, m.actions[action]);
    var s = EMPTY;
    if (next != EMPTY) {
        s = lookup(b, next);
    }
    if (next == EMPTY || s == BLOCKED) {
        next = offset(m, cell, m.actions[0]);
        if (next != EMPTY) {
            s = lookup(b, next);
        }
        if (next == EMPTY || s == BLOCKED) {
            next = cell;
            s = slot;
        }
    }
    return vec2<u32>(next, s);
}

// Kernel::eval(a, b): e = sum_i (h_i * d_i) * d_i in axis order, then s * exp(e).
fn kernel(m: BeliefMeta, a: vec3<real>, b: vec3<real>) -> real {
    let d = a - b;
    var e: real = 0.0;
    e = e + m.neg_half_inv_l2[0] * d.x * d.x;
    e = e + m.neg_half_inv_l2[1] * d.y * d.y;
    e = e + m.neg_half_inv_l2[2] * d.z * d.z;
    return m.outputscale * kexp(e);
}

// Job layout in `jobs`: four words per job: belief (page-local), table slot, the first
// entry of v to compute (0: from scratch; else the samples since the slot's last solve),
// and the cell. Entry i is computed by the same operations either way.
@compute @workgroup_size(WORKGROUP)
fn solve_cells(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let job = gid.x + gid.y * nwg.x * WORKGROUP;
    if (job >= shape.count) {
        return;
    }
    let b = jobs[4u * job];
    let slot = jobs[4u * job + 1u];
    let first = jobs[4u * job + 2u];
    let cell = jobs[4u * job + 3u];
    let m = beliefs[b];
    let entry = b * shape.cell_cap + slot;
    table_c[entry].cell = cell;
    let x = point(m, cell);
    let vbase = entry * shape.n_cap;
    let sbase = b * shape.n_cap;
    let lbase = b * (shape.n_cap * (shape.n_cap + 1u) / 2u);
    // Gp::extend_v: v_i = (k(x_i, x) - L_i[..i] . v[..i]) / L_ii.
    for (var i = first; i < m.n; i++) {
        let row = lbase + i * (i + 1u) / 2u;
        let s = samples[sbase + i];
        let r = kernel(m, s.xyz, x) - dot_lv(row, vbase, i);
        table_v[vbase + i] = r / factor[row + i];
    }
    // PosteriorCache::update: mu = m + v . beta, var = s - v . v over all n.
    table_c[entry].mean = m.mean + dot_vbeta(vbase, sbase, m.n);
    table_c[entry].variance = m.outputscale - dot_vv(vbase, vbase, m.n);
}

// The table slot of `cell` in belief b's hash (linear probing), or EMPTY. The hash is
// the current round's, sized to its cells: its first entry holds its mask (slots - 1),
// its slots follow.
fn lookup(b: u32, cell: u32) -> u32 {
    let base = b * shape.hash_cap;
    let mask = hash[base].x;
    var h = pcg_hash(cell) & mask;
    for (var probe = 0u; probe <= mask; probe++) {
        let e = hash[base + 1u + h];
        if (e.x == cell) {
            return e.y;
        }
        if (e.x == EMPTY) {
            return EMPTY;
        }
        h = (h + 1u) & mask;
    }
    return EMPTY;
}

// Request layout in `jobs`: jobs[i] is request i's offset; at that offset:
// belief (page-local), path length, rollout depth, key, then the path's cells.
@compute @workgroup_size(WORKGROUP)
fn rollout(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WORKGROUP;
    if (i >= shape.count) {
        return;
    }
    let off = jobs[i];
    let b = jobs[off];
    let plen = jobs[off + 1u];
    let depth = jobs[off + 2u];
    let key = jobs[off + 3u];
    let m = beliefs[b];
    let steps = min(plen - 1u + depth, MAX_STEPS);
    let k = m.dims.w;
    let n = m.n;

    var slots: array<u32, MAX_STEPS>;
    var pts: array<vec3<real>, MAX_STEPS>;
    var w: array<real, MAX_STEPS>;
    // Packed rows of the path's Cholesky factor M (PathConditioner).
    var mm: array<real, PATH_TRI>;

    var cell = jobs[off + 4u + plen - 1u];
    // The walk's cell's slot (the path's last cell's, until the walk moves).
    var cell_slot = lookup(b, cell);
    for (var j = 0u; j < steps; j++) {
        var c: u32;
        var slot: u32;
        if (j + 1u < plen) {
            c = jobs[off + 4u + 1u + j];
            slot = lookup(b, c);
        } else {
            let next = step_to(m, b, cell, cell_slot, rollout_action(key, j + 1u - plen, k));
            cell = next.x;
            cell_slot = next.y;
            c = cell;
            slot = cell_slot;
        }
        let out_index = i * MAX_STEPS + j;
        if (slot == EMPTY || slot == BLOCKED) {
            // The walk left the precomputed region (a host bug): report it with the
            // cell and an infinite reward, and stop this simulation.
            outs[out_index] = StepOut(real(bitcast<f32>(0x7f800000u)), c, 0u);
            break;
        }
        slots[j] = slot;
        let p = point(m, c);
        pts[j] = p;
        let ej = b * shape.cell_cap + slot;
        let vj = ej * shape.n_cap;
        // PathConditioner::push: w_a = (kn(x_a, x_j) - M_a[..a] . w[..a]) / M_aa.
        for (var a = 0u; a < j; a++) {
            let va = (b * shape.cell_cap + slots[a]) * shape.n_cap;
            let kn = kernel(m, pts[a], p) - dot_vv(va, vj, n);
            let row = a * (a + 1u) / 2u;
            w[a] = (kn - dot_mw(&mm, &w, row, a)) / mm[row + a];
        }
        let entry = table_c[ej];
        let var_j = max(entry.variance - dot_ww(&w, j), 0.0);
        let rowj = j * (j + 1u) / 2u;
        for (var q = 0u; q < j; q++) {
            mm[rowj + q] = w[q];
        }
        mm[rowj + j] = sqrt(var_j + m.noise);
        // objective_wgsl.rs: the CPU's Objective::step_reward.
        outs[out_index] = StepOut(step_reward(b, entry.mean, var_j, m.noise), c, 0u);
    }
}

@compute @workgroup_size(WORKGROUP)
fn probe_exp(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= shape.count) {
        return;
    }
    table_v[gid.x] = kexp(table_v[gid.x]);
}

// The objectives' functions (objective_wgsl.rs) of every element of table_v, the function
// chosen by shape.n_cap (GpuBackend::probe_special's SpecialFn): pins them to the CPU's.
@compute @workgroup_size(WORKGROUP)
fn probe_special(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= shape.count) {
        return;
    }
    let x = table_v[gid.x];
    var y: real;
    switch shape.n_cap {
        case 0u: {
            y = sp_ln(x);
        }
        case 1u: {
            y = sp_ln_norm_cdf(x);
        }
        case 2u: {
            y = sp_ei_unit(x);
        }
        default: {
            y = sp_mes_term(x);
        }
    }
    table_v[gid.x] = y;
}
