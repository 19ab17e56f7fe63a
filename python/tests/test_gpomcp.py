"""The Python package against the CLI and the engine's own loaders.

The CLI binary comes from $GPOMCP_BIN, else target/{debug,release}/gpomcp under
$CARGO_TARGET_DIR or the repository (CI builds it with `cargo test` first).
"""

import csv
import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import gpomcp

ROOT = Path(__file__).resolve().parents[2]

SHORT = """
seed = 3
[environment]
kind = "dynamic"
[gp]
mean = 0.0215
outputscale = 0.02838
lengthscale = 14.134
noise = 0.69325
[planner]
commitment = { kind = "ttest", p = 0.1 }
[episode]
steps = 30
total_simulations = 1500
"""


def cli():
    if os.environ.get("GPOMCP_BIN"):
        return os.environ["GPOMCP_BIN"]
    targets = [Path(os.environ["CARGO_TARGET_DIR"])] if os.environ.get("CARGO_TARGET_DIR") else []
    targets.append(ROOT / "target")
    for t in targets:
        for profile in ("debug", "release"):
            b = t / profile / "gpomcp"
            if b.exists():
                return str(b)
    pytest.fail("no gpomcp binary: set GPOMCP_BIN or build it (cargo build)")


def cli_run(config_path, seed, out):
    subprocess.run(
        [cli(), "run", "--config", str(config_path), "--seed", str(seed), "--out", str(out),
         "--backend", "cpu"],
        check=True, capture_output=True,
    )
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "steps.csv", newline="") as f:
        steps = list(csv.DictReader(f))
    return summary, steps


@pytest.fixture
def short_config(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def without_time(summary):
    return {k: v for k, v in summary.items() if k != "wall_seconds"}


def test_run_equals_the_cli_summary(short_config, tmp_path):
    expected, _ = cli_run(short_config, 4, tmp_path / "cli")
    [got] = gpomcp.run(str(short_config), seeds=[4], backend="cpu")
    assert without_time(got) == without_time(expected)
    assert isinstance(got["accumulated_reward"], float)


def test_run_takes_a_path_toml_text_or_a_dict(short_config):
    by_path = gpomcp.run(short_config, seeds=[0, 1], backend="cpu")
    by_text = gpomcp.run(SHORT, seeds=[0, 1], backend="cpu")
    as_dict = {
        "seed": 3,
        "environment": {"kind": "dynamic"},
        "gp": {"mean": 0.0215, "outputscale": 0.02838, "lengthscale": 14.134, "noise": 0.69325},
        "planner": {"commitment": {"kind": "ttest", "p": 0.1}},
        "episode": {"steps": 30, "total_simulations": 1500},
    }
    by_dict = gpomcp.run(as_dict, seeds=[0, 1], backend="cpu")
    # NumPy scalars are their values; NaN reaches the engine's check of its key.
    numpy_dict = {**as_dict, "seed": np.int64(3), "episode": {"steps": np.int32(30), "total_simulations": 1500}}
    assert gpomcp.run(numpy_dict, seeds=[0], backend="cpu")[0]["accumulated_reward"] == by_dict[0]["accumulated_reward"]
    with pytest.raises(ValueError, match=r"key `gp.noise`"):
        gpomcp.run({**as_dict, "gp": {**as_dict["gp"], "noise": float("nan")}}, seeds=[0], backend="cpu")
    for a, b, c in zip(by_path, by_text, by_dict):
        assert a["accumulated_reward"] == b["accumulated_reward"] == c["accumulated_reward"]
        assert a["total_simulations"] == b["total_simulations"] == c["total_simulations"]
    assert [r["seed"] for r in by_path] == [0, 1]


def test_run_honours_sensor_noise_and_the_planner_takes_measurements_as_given(tmp_path):
    # `run` measures with the config's sensor noise as the CLI does: the same summary and
    # records, every value off its truth, accumulated_measured the sum of the values.
    p = tmp_path / "noisy.toml"
    p.write_text(SHORT.replace('kind = "dynamic"', 'kind = "dynamic"\nsensor_noise = 0.05'))
    expected, steps = cli_run(p, 2, tmp_path / "cli")
    [got] = gpomcp.run(str(p), seeds=[2], backend="cpu", records=True)
    records = got.pop("records")
    assert without_time(got) == without_time(expected)
    assert [r["value"] for r in records] == [float(s["value"]) for s in steps]
    assert [r["truth"] for r in records] == [float(s["truth"]) for s in steps]
    assert all(r["value"] != r["truth"] for r in records)
    assert got["accumulated_measured"] == sum(r["value"] for r in records)
    assert got["accumulated_reward"] == sum(r["truth"] for r in records)
    # Online the caller's measurement is the sample: no noise is added and no truth known.
    planner = gpomcp.Planner(p, seed=2)
    start = planner.start_position
    planner.observe(start, 0.125)
    [r] = planner.records()
    assert (r["value"], r["truth"], r["accumulated_reward"]) == (0.125, None, 0.125)


def test_the_planner_loop_reproduces_the_cli_trajectory(short_config, tmp_path):
    _, steps = cli_run(short_config, 5, tmp_path / "cli")
    p = gpomcp.Planner(short_config, seed=5)
    start = p.start_position
    p.observe(start, p.truth(start))
    replans = 0
    while True:
        try:
            plan = p.plan()
        except ValueError as e:
            assert "budget" in str(e)
            break
        replans += plan["replanned"]
        o = p.observe(plan["position"], p.truth(plan["position"]))
        assert o["planned"]
    records = p.records()
    assert len(records) == len(steps) == 30
    for r, s in zip(records, steps):
        for key in ("step", "ix", "iy", "iz", "simulations", "total_simulations"):
            assert r[key] == int(s[key]), key
        assert r["action"] == (int(s["action"]) if s["action"] else None)
        assert r["value"] == float(s["value"])
        assert r["accumulated_reward"] == float(s["accumulated_reward"])
        assert r["commit_tests"] == s["commit_tests"]
    assert replans == sum(1 for s in steps if s["committed_steps"])


def test_belief_is_the_prior_before_samples_and_numpy(short_config):
    p = gpomcp.Planner(short_config)
    mean, std = p.belief(np.array([[3.0, 3.0, 0.0], [9.0, 9.0, 6.0]]))
    assert isinstance(mean, np.ndarray) and mean.shape == (2,)
    np.testing.assert_allclose(mean, 0.0215, rtol=0, atol=1e-15)
    np.testing.assert_allclose(std, np.sqrt(0.02838 + 0.69325), rtol=1e-12)
    p.observe([3.0, 3.0, 0.0], 1.0)
    mean, _ = p.belief([[3.0, 3.0, 0.0]])
    # One sample: m + s (y - m) / (s + noise).
    assert mean[0] == pytest.approx(0.0215 + 0.02838 * (1 - 0.0215) / (0.02838 + 0.69325), rel=1e-12)


def test_field_from_array_equals_the_npy_loader(tmp_path):
    rng = np.random.default_rng(0)
    values = rng.normal(size=(6, 9))
    values[2, 3] = np.nan
    np.save(tmp_path / "field.npy", values)
    (tmp_path / "field.toml").write_text(
        SHORT.replace('kind = "dynamic"', 'kind = "field"\ndata = "field.npy"\nformat = "npy"\ncell_size = 1.5\nk = 3')
    )
    loaded = gpomcp.Field.from_config(tmp_path / "field.toml")
    made = gpomcp.Field.from_array(values, 1.5, k=3)
    assert made.dims == loaded.dims == [9, 6, 1]
    assert made.origin == loaded.origin and made.step == loaded.step
    assert made.start == loaded.start
    assert np.array_equal(made.values(), loaded.values())
    assert made.values().shape == (6, 9)
    # Away from the hole with k = 1 the ground truth is the array itself.
    one = gpomcp.Field.from_array(values, 1.5, k=1).values()
    mask = ~np.isnan(values)
    assert np.array_equal(one[mask], values[mask])
    # The same episode on both.
    a = gpomcp.run(tmp_path / "field.toml", seeds=[1], backend="cpu")[0]
    b = gpomcp.run(tmp_path / "field.toml", seeds=[1], backend="cpu", field=made)[0]
    assert a["accumulated_reward"] == b["accumulated_reward"]


def test_three_d_arrays_and_scattered_samples():
    values = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)
    f = gpomcp.Field.from_array(values, 2.0, origin=[10.0, 20.0, 1.0], k=1)
    assert f.dims == [4, 3, 2]
    assert f.origin == [10.0, 20.0, 1.0]
    assert np.array_equal(f.values(), values)
    x = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0]])
    y = np.array([1.0, 2.0, 3.0, 4.0])
    s = gpomcp.Field.from_samples(x, y, cell_size=3.0, k=1)
    assert s.dims == [2, 2, 1]
    assert np.array_equal(s.values(), y.reshape(2, 2))
    gp = {"mean": 2.5, "outputscale": 1.0, "lengthscale": 2.0, "noise": 1e-6}
    g = gpomcp.Field.from_samples(x, y, cell_size=3.0, interpolation="gp", gp=gp)
    np.testing.assert_allclose(g.values(), y.reshape(2, 2), atol=1e-4)
    # A planner on a custom field plans over its 5 actions and samples its ground truth.
    p = gpomcp.Planner(SHORT, field=f)
    assert len(p.grid["actions"]) == 7
    assert p.truth([10.0, 22.0, 3.0]) == values[1, 1, 0]


def test_fit_matches_the_cli(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 10, size=(40, 2))
    y = np.sin(x[:, 0] / 2) + 0.1 * np.cos(x[:, 1]) + 0.01 * rng.normal(size=40)
    path = tmp_path / "samples.csv"
    np.savetxt(path, np.column_stack([x, y]), delimiter=",", header="x,y,value", comments="", fmt="%.17g")
    got = gpomcp.fit(x, y)
    out = subprocess.run([cli(), "fit", "--data", str(path)], check=True, capture_output=True, text=True).stdout
    printed = {
        k.strip(): float(v) for k, v in (line.split("=") for line in out.splitlines() if "=" in line and not line.startswith("#"))
    }
    assert set(got) == {"mean", "outputscale", "lengthscale", "noise"}
    for k, v in printed.items():
        assert got[k] == pytest.approx(v, rel=1e-5), k
    per_dim = gpomcp.fit(x, y, per_dimension=True)
    assert len(per_dim["lengthscales"]) == 3


def test_bad_input_raises_value_error_with_the_engines_message(short_config, tmp_path):
    with pytest.raises(ValueError, match=r"unknown field `gama`"):
        gpomcp.run(SHORT.replace("[planner]", "[planner]\ngama = 0.5"), seeds=[0])
    with pytest.raises(ValueError, match=r"key `planner.gamma`: must lie in \(0, 1\)"):
        gpomcp.Planner(SHORT.replace("[planner]", "[planner]\ngamma = 1.5"))
    with pytest.raises(ValueError, match="cannot read config file"):
        gpomcp.run(tmp_path / "missing.toml")
    # backend= is parsed as the config's `backend` key: the argument and its values named.
    with pytest.raises(ValueError, match=r"backend: unknown variant `tpu`, expected one of `auto`, `cpu`, `gpu`"):
        gpomcp.run(short_config, seeds=[0], backend="tpu")
    p = gpomcp.Planner(short_config)
    with pytest.raises(ValueError, match="no observation yet"):
        p.plan()
    with pytest.raises(ValueError, match="outside the workspace"):
        p.observe([31.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="not finite"):
        p.observe([3.0, 3.0, 0.0], float("nan"))
    with pytest.raises(ValueError, match="expected 3 coordinates"):
        p.observe([3.0, 3.0], 0.0)
    with pytest.raises(ValueError, match="need a 2-D"):
        gpomcp.Field.from_array(np.zeros(5), 1.0)
    with pytest.raises(ValueError, match="not finite"):
        gpomcp.Field.from_array(np.array([[1.0, np.inf], [2.0, 3.0]]), 1.0)
    with pytest.raises(ValueError, match="needs gp="):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp")
    # gp= is checked as a config's [gp] table is: the key named as in a config file.
    with pytest.raises(ValueError, match=r"gp\.lengthscale: must be finite and > 0, got -1"):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp",
                                gp={"mean": 0, "outputscale": 1, "lengthscale": -1, "noise": 0.1})
    with pytest.raises(ValueError, match="at least 2 samples"):
        gpomcp.fit(np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match="one per row"):
        gpomcp.fit(np.zeros((3, 2)), np.zeros(2))


def test_planning_releases_the_gil(short_config):
    # While another thread runs an episode, this one keeps running Python: the longest
    # pause between two of its loop turns is far shorter than the episode (with the GIL
    # held it would be the whole episode).
    cfg = SHORT.replace("steps = 30", "steps = 200").replace("total_simulations = 1500", "total_simulations = 30000")
    t0 = time.perf_counter()
    gpomcp.run(cfg, seeds=[0], backend="cpu", threads=1)
    alone = time.perf_counter() - t0
    worker = threading.Thread(target=lambda: gpomcp.run(cfg, seeds=[0], backend="cpu", threads=1))
    last, gap = time.perf_counter(), 0.0
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    worker.join()
    assert gap < alone / 2, (gap, alone)
    # Planners in two threads at once plan the same from the same sample.
    results = []

    def work():
        p = gpomcp.Planner(short_config)
        p.observe(p.start_position, 0.1)
        results.append(p.plan()["action"])

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert len(results) == 2 and results[0] == results[1]


def test_gpu_run_equals_the_cli_gpu_run(tmp_path):
    # The GPU backend runs the seeds in lockstep, in the binding as in the CLI.
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(SHORT.replace("steps = 30", "steps = 8").replace("total_simulations = 1500", "total_simulations = 160"))
    out = tmp_path / "cli"
    r = subprocess.run(
        [cli(), "run", "--config", str(cfg), "--seeds", "0..2", "--out", str(out), "--backend", "gpu"],
        capture_output=True, text=True,
    )
    if r.returncode != 0:
        if os.environ.get("GPOMCP_REQUIRE_GPU") == "1":
            pytest.fail(f"GPOMCP_REQUIRE_GPU=1 but the CLI's GPU run failed: {r.stderr}")
        pytest.skip(f"no GPU adapter: {r.stderr.strip()}")
    got = gpomcp.run(cfg, seeds=[0, 1], backend="gpu")
    for seed, g in zip([0, 1], got):
        expected = json.loads((out / f"seed-{seed}" / "summary.json").read_text())
        assert without_time(g) == without_time(expected)


def test_sweep_equals_the_cli_sweep(short_config, tmp_path):
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(
        'base = "short.toml"\nseeds = [0, 1]\n[grid]\n"reward.c" = [1.0, 10.0]\n'
    )
    lines = gpomcp.sweep(sweep_file, tmp_path / "py", backend="cpu")
    subprocess.run(
        [cli(), "sweep", "--config", str(sweep_file), "--out", str(tmp_path / "cli"),
         "--backend", "cpu"],
        check=True, capture_output=True,
    )
    want = [json.loads(l) for l in (tmp_path / "cli" / "results.jsonl").read_text().splitlines()[1:]]
    strip = lambda d: {k: v for k, v in d.items() if k != "wall_seconds"}
    got = sorted((strip(d) for d in lines), key=lambda d: d["key"])
    assert got == sorted((strip(d) for d in want), key=lambda d: d["key"])
    assert {d["params"]["reward.c"] for d in got} == {1.0, 10.0}
    # Resuming a finished sweep runs nothing and returns the same lines.
    again = gpomcp.sweep(sweep_file, tmp_path / "py", resume=True, backend="cpu")
    assert sorted((strip(d) for d in again), key=lambda d: d["key"]) == got
    with pytest.raises(ValueError, match="reward.nope"):
        bad = tmp_path / "bad.toml"
        bad.write_text('base = "short.toml"\nseeds = [0]\n[grid]\n"reward.nope" = [1.0]\n')
        gpomcp.sweep(bad, tmp_path / "bad", backend="cpu")


TINY = SHORT.replace("steps = 30", "steps = 6").replace("total_simulations = 1500", "total_simulations = 120")


def test_a_configs_backend_key_is_honoured_unless_backend_is_passed(tmp_path):
    # The config asks for the GPU; left out, backend= must not override it with "auto"
    # (which picks the CPU for so small a job, or anywhere without a hardware GPU).
    cfg = tmp_path / "gpu.toml"
    cfg.write_text('backend = "gpu"\n' + TINY)
    try:
        [s] = gpomcp.run(cfg, seeds=[0])
        assert s["backend"].startswith("gpu"), s["backend"]
    except ValueError as e:
        # No adapter: the GPU backend the config asked for is a clear error, as in the CLI.
        if os.environ.get("GPOMCP_REQUIRE_GPU") == "1":
            pytest.fail(f"GPOMCP_REQUIRE_GPU=1 but the config's GPU backend failed: {e}")
        assert "adapter" in str(e).lower() or "gpu" in str(e).lower(), e
    # Passed, backend= wins over the key, as --backend does.
    [s] = gpomcp.run(cfg, seeds=[0], backend="cpu")
    assert s["backend"].startswith("cpu"), s["backend"]
    # The same for a sweep over that config.
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text('base = "gpu.toml"\nseeds = [0]\n[grid]\n"reward.c" = [1.0]\n')
    [line] = gpomcp.sweep(sweep_file, tmp_path / "sweep-cpu", backend="cpu")
    assert line["seed"] == 0


def test_threads_are_bounded_as_on_the_command_line(tmp_path):
    # --threads is bounded (limits::MAX_THREADS = 1024); the binding used to skip the check.
    (tmp_path / "tiny.toml").write_text(TINY)
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text('base = "tiny.toml"\nseeds = [0]\n[grid]\n"reward.c" = [1.0]\n')
    for call in (
        lambda: gpomcp.run(TINY, seeds=[0], backend="cpu", threads=100_000),
        lambda: gpomcp.sweep(sweep_file, tmp_path / "out", backend="cpu", threads=100_000),
    ):
        with pytest.raises(ValueError, match="threads"):
            call()
    [s] = gpomcp.run(TINY, seeds=[0], backend="cpu", threads=1024)
    assert s["backend"].startswith("cpu"), s["backend"]


def test_field_arguments_are_parsed_and_checked_by_the_engine():
    gp = {"mean": 0.0, "outputscale": 1.0, "lengthscale": 2.0, "noise": 0.1}
    # An unknown [gp] key is named, with the keys a [gp] table takes.
    with pytest.raises(ValueError, match=r"gp: unknown field `lengthscal`, expected one of `mean`, `outputscale`, `lengthscale`, `lengthscales`, `noise`"):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp",
                                gp={**{k: v for k, v in gp.items() if k != "lengthscale"}, "lengthscal": 2.0})
    with pytest.raises(ValueError, match=r"gp: missing field `noise`"):
        gpomcp.Field.from_samples(np.eye(3)[:, :2], [1.0, 2.0, 3.0], interpolation="gp",
                                  gp={k: v for k, v in gp.items() if k != "noise"})
    with pytest.raises(ValueError, match=r"gp\.lengthscale: give either `lengthscale` or `lengthscales`, not both"):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp", gp={**gp, "lengthscales": [1.0, 2.0, 3.0]})
    # NumPy scalars and arrays are their values, as fit() returns them or arrays hold them.
    f = gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp",
                                gp={"mean": np.float32(0), "outputscale": np.float64(1), "noise": 0.1,
                                    "lengthscales": np.array([2.0, 2.0, 2.0])})
    g = gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp", gp=gp)
    assert np.array_equal(f.values(), g.values())
    with pytest.raises(ValueError, match=r"key `gp.noise`: a NoneType has no TOML value"):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="gp", gp={**gp, "noise": None})
    # interpolation= is parsed as the config's `interpolation` key.
    with pytest.raises(ValueError, match=r"interpolation: unknown variant `cubic`, expected one of `auto`, `knn`, `gp`, `raster`"):
        gpomcp.Field.from_array(np.eye(3), 1.0, interpolation="cubic")
    # The array's cells are the loaders' raster cells: the loaders' checks, named `values`,
    # and the raster cell spacing checked as `raster_cell_size` is (here `cell_size`).
    with pytest.raises(ValueError, match=r"cell_size: must be finite and > 0, got 0"):
        gpomcp.Field.from_array(np.eye(3), 0.0)
    with pytest.raises(ValueError, match=r"values: row 1, column 2: inf is not finite"):
        gpomcp.Field.from_array(np.array([[1.0, np.inf], [2.0, 3.0]]), 1.0)
    with pytest.raises(ValueError, match=r"values: layer 2, row 1, column 1: -inf is not finite"):
        gpomcp.Field.from_array(np.array([[[1.0]], [[-np.inf]]]), 1.0)
    with pytest.raises(ValueError, match=r"values: need at least 2 cells with data \(NaN is no data\), found 1 of 4"):
        gpomcp.Field.from_array(np.array([[1.0, np.nan], [np.nan, np.nan]]), 1.0)
    with pytest.raises(ValueError, match=r"values: the cells with data are all at one point"):
        # 1e20 + 1e-10 is 1e20: two cells, one position.
        gpomcp.Field.from_array(np.array([[1.0, 2.0]]), 1e-10, origin=[1e20, 0.0])
    with pytest.raises(ValueError, match=r"beyond"):
        gpomcp.Field.from_array(np.array([[1.0, 1e300], [2.0, 3.0]]), 1.0)
    # A depth profile (one x-y cell) is a 3-D field.
    p = gpomcp.Field.from_array(np.array([[[1.0]], [[2.0]]]), 1.0, k=1)
    assert p.dims == [1, 1, 2]
    # A Fortran-ordered array reads as its logical order.
    v = np.asfortranarray(np.arange(12.0).reshape(3, 4))
    assert np.array_equal(gpomcp.Field.from_array(v, 1.0, k=1).values(), v)



def test_plan_within_a_deadline():
    # 10^6 simulations per call and a one-microsecond deadline: the call stops at the
    # allocation's floor, A + 2 = 7 simulations; a bad deadline is the engine's error,
    # naming the argument, and leaves the planner as it was.
    p = gpomcp.Planner(SHORT.replace("total_simulations = 1500", "total_simulations = 30000000"))
    start = p.start_position
    p.observe(list(start), 0.01)
    with pytest.raises(ValueError, match=r"time_budget_ms: must be a number of milliseconds"):
        p.plan(time_budget_ms=-1.0)
    plan = p.plan(time_budget_ms=0.001)
    assert plan["planning_call"] == 0
    assert plan["simulations"] == 7


def test_an_array_field_with_raster_interpolation_is_the_array():
    # interpolation="raster": a cell on the array's own grid takes its value bit for bit,
    # a cell halfway between two array cells (grid_cell_size = half the spacing) their
    # mean — the raster files' rule (README, "Field data").
    values = np.arange(20, dtype=float).reshape(4, 5) * 0.37 + 1.0
    f = gpomcp.Field.from_array(values, 2.0, interpolation="raster")
    p = gpomcp.Planner(SHORT, field=f)
    for iy in range(4):
        for ix in range(5):
            assert p.truth([2.0 * ix, 2.0 * iy, 0.0]) == values[iy, ix]
    fine = gpomcp.Field.from_array(values, 2.0, interpolation="raster", grid_cell_size=1.0)
    q = gpomcp.Planner(SHORT, field=fine)
    assert q.truth([1.0, 0.0, 0.0]) == pytest.approx((values[0, 0] + values[0, 1]) / 2, rel=1e-15)
    assert q.truth([1.0, 1.0, 0.0]) == pytest.approx(values[:2, :2].mean(), rel=1e-15)
    with pytest.raises(ValueError, match="samples take"):
        gpomcp.Field.from_samples(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([1.0, 2.0]),
                                  interpolation="raster")
    # Samples are checked by the loaders, as a file's are; a depth profile (one x-y point,
    # several depths) has an extent and is a field.
    with pytest.raises(ValueError, match=r"samples: need at least 2 samples, found 1"):
        gpomcp.Field.from_samples(np.array([[0.0, 0.0]]), np.array([1.0]))
    with pytest.raises(ValueError, match=r"samples: sample 2: y coordinate inf is not finite"):
        gpomcp.Field.from_samples(np.array([[0.0, 0.0], [1.0, np.inf]]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match=r"samples: all samples are at one point"):
        gpomcp.Field.from_samples(np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([1.0, 2.0]))


LAKE = """{"type": "Polygon", "coordinates": [
  [[4, 4], [26, 4], [26, 26], [4, 26], [4, 4]],
  [[15.5, 15.5], [19, 15.5], [19, 19], [15.5, 19], [15.5, 15.5]]]}"""


def test_obstacles_reach_the_planner_and_it_retraces_the_cli_around_them(tmp_path):
    # A lake with an island beside the start: the Planner lists the blocked cells, never
    # samples one, and fed the ground truth walks the CLI's trajectory.
    (tmp_path / "lake.geojson").write_text(LAKE)
    p = tmp_path / "lake.toml"
    p.write_text(SHORT.replace('kind = "dynamic"', 'kind = "dynamic"\nobstacles = "lake.geojson"'))
    _, steps = cli_run(p, 1, tmp_path / "cli")
    planner = gpomcp.Planner(p, seed=1)
    grid = planner.grid
    nx, ny = grid["dims"][0], grid["dims"][1]
    blocked = set(grid["blocked"])
    # Inside [4, 26]^2 minus the island: 37^2 - 6^2 free x-y cells of 2500, at every t.
    assert len(blocked) == (2500 - (37 * 37 - 36)) * grid["dims"][2]
    start = planner.start_position
    planner.observe(start, planner.truth(start))
    while True:
        try:
            plan = planner.plan()
        except ValueError as e:
            assert "budget" in str(e)
            break
        planner.observe(plan["position"], planner.truth(plan["position"]))
    records = planner.records()
    assert [(r["ix"], r["iy"], r["iz"]) for r in records] == [
        (int(s["ix"]), int(s["iy"]), int(s["iz"])) for s in steps
    ]
    for r in records:
        assert r["ix"] + nx * (r["iy"] + ny * r["iz"]) not in blocked


@pytest.mark.parametrize(
    "reward",
    [
        'kind = "information_gain"',
        'kind = "expected_improvement"\nincumbent = "best_mean"\nxi = 0.01',
        'kind = "max_value_entropy"\nsamples = 4',
    ],
)
def test_each_objective_runs_as_on_the_command_line(reward, tmp_path):
    # The objectives reach Python through the engine's own config types: run's summary
    # and the Planner's first plan are the CLI's.
    p = tmp_path / "objective.toml"
    p.write_text(SHORT.replace("[planner]", f"[reward]\n{reward}\n[planner]"))
    expected, steps = cli_run(p, 1, tmp_path / "cli")
    [got] = gpomcp.run(str(p), seeds=[1], backend="cpu")
    assert without_time(got) == without_time(expected)
    assert got["max_found"] == max(float(s["value"]) for s in steps)
    planner = gpomcp.Planner(p, seed=1)
    start = planner.start_position
    planner.observe(start, planner.truth(start))
    plan = planner.plan()
    assert (plan["cell"][0], plan["cell"][1]) == (int(steps[1]["ix"]), int(steps[1]["iy"]))


def test_a_fleet_planner_loop_reproduces_the_cli_fleet(tmp_path):
    # Three robots, sequential coordination, t-test commitment: every robot's start
    # sample, then each step every robot's plan in robot order and every robot's sample in
    # robot order — `gpomcp run`'s fleet episode row for row (steps.csv's `robot` column).
    p = tmp_path / "fleet.toml"
    p.write_text(SHORT.replace("steps = 30", "steps = 12") + "\n[fleet]\nrobots = 3\n")
    expected, steps = cli_run(p, 2, tmp_path / "cli")
    planner = gpomcp.Planner(p, seed=2)
    assert planner.robots == 3
    with pytest.raises(ValueError, match="robot"):
        planner.plan()
    g = planner.grid
    for r, c in enumerate(planner.start_cells):
        pos = [g["origin"][k] + g["step"][k] * c[k] for k in range(3)]
        planner.observe(pos, planner.truth(pos), robot=r)
    while True:
        try:
            plans = [planner.plan(robot=r) for r in range(3)]
        except ValueError as e:
            assert "budget" in str(e)
            break
        for r, plan in enumerate(plans):
            o = planner.observe(plan["position"], planner.truth(plan["position"]), robot=r)
            assert o["planned"]
    records = planner.records()
    assert len(records) == len(steps) == 3 * 12
    for r, s in zip(records, steps):
        for key in ("step", "robot", "ix", "iy", "iz", "simulations", "total_simulations"):
            assert r[key] == int(s[key]), key
        assert r["value"] == float(s["value"])
        assert r["accumulated_reward"] == float(s["accumulated_reward"])
    assert expected["fleet"]["robots"] == 3
