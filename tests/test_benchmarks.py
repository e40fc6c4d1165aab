"""Smoke runs of the benchmark scripts (so they cannot rot) and the baselines' equivalence.

The scripts run in-process with `--smoke` (tiny horizons and swarms); what is asserted is what
the scripts promise: the NumPy/Numba baselines reproduce jaxfinger's cost, checkpointing
shrinks reverse-mode memory, the reported PSO bests are the costs of the reported positions.
Timings are never asserted (benchmarks are not timed tests).
"""

import importlib.util
import json
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

pytestmark = pytest.mark.slow

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name):
    """Import `benchmarks/<name>.py` as a module (the scripts import each other by name)."""
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    module_name = f"_bench_{name}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    return module


def _has(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def test_baselines_reproduce_jaxfinger_on_another_scenario_with_substeps_and_window():
    """float64: initial-error scenario, 2 RK4 substeps, a metric window, perturbed gains."""
    W = _load("workload")
    B = _load("baselines")
    window = (0.02, 0.08)
    wl = W.make(0.1, "float64", scenario="initial_error", substeps=2, window=window)
    assert wl.config.substeps == 2
    prob = B.problem(wl, window=window)
    swarm = W.swarm(wl, 3, seed=3)
    expected = np.asarray(jax.jit(jax.vmap(wl.cost))(swarm))
    gains = B.gains_matrix(prob, W.tuned_matrix(swarm))
    assert np.all(np.isfinite(expected)) and np.ptp(expected) > 0  # distinct particles
    np.testing.assert_allclose(B.numpy_vectorised(prob, gains), expected, rtol=1e-9)
    np.testing.assert_allclose(B.python_loop(prob, gains), expected, rtol=1e-9)
    # The window matters: the same rollouts over the whole horizon cost more.
    full = B.numpy_vectorised(B.problem(wl, window=(0.0, None)), gains)
    assert np.all(full > expected)


def test_baselines_flag_divergence_as_inf():
    """A rollout whose state turns non-finite (a NaN gain: NaN torque) costs inf everywhere.

    The saturated finger cannot leave |q| < 100 rad, |q'| < 1e4 rad/s (its torque-limited
    terminal speed is ~18 rad/s), so a non-finite state is the way a rollout fails.
    """
    W = _load("workload")
    B = _load("baselines")
    wl = W.make(0.2, "float64")
    prob = B.problem(wl)
    tuned = np.array([[0.01, 15.0, 40.205], [np.nan, 15.0, 40.205]])  # [beta, k1, K]
    gains = B.gains_matrix(prob, tuned)
    swarm = type(wl.controller.default_gains)(
        *[jax.numpy.asarray(gains[:, i]) for i in range(gains.shape[1])]
    )
    expected = np.asarray(jax.vmap(wl.cost)(swarm))
    assert np.isfinite(expected[0]) and np.isinf(expected[1])
    implementations = [B.numpy_vectorised, B.python_loop]
    if _has("numba"):
        implementations.append(B.numba_parallel)
    for fn in implementations:
        out = fn(prob, gains)
        assert np.isinf(out[1]), fn.__name__
        np.testing.assert_allclose(out[0], expected[0], rtol=1e-9)


@pytest.mark.skipif(not _has("matplotlib"), reason="matplotlib not installed")
def test_throughput_smoke(tmp_path):
    T = _load("throughput")
    data = T.main(["--smoke", "--out", str(tmp_path)])
    assert data["cross_check_passed"]
    f64 = data["cross_check"]["float64"]["baselines"]
    expected = {"python_loop", "numpy_vectorised"} | (
        {"numba_parallel"} if _has("numba") else set()
    )
    assert expected <= set(f64)
    for name, r in f64.items():
        assert r["max_rel"] < 1e-3, name
    saved = json.loads((tmp_path / "throughput.json").read_text())
    for name in ["jaxfinger", *expected]:
        rows = saved["results"][name]["rows"]
        assert [r["n"] for r in rows] == list(T.SMOKE_SIZES)
        assert all(r["rollouts_per_s"] > 0 and r["steps_per_s"] > r["rollouts_per_s"] for r in rows)
    assert saved["results"]["jaxfinger"]["rows"][0]["compile_s"] > 0
    assert (tmp_path / "throughput.png").stat().st_size > 0


def test_gradient_smoke(tmp_path):
    G = _load("gradient")
    data = G.main(["--smoke", "--out", str(tmp_path)])
    timing = data["timing"]["checkpoint=True"]["single"]
    assert timing["ratio_median"] > 0
    mem = {(r["program"], r["checkpoint"]): r for r in data["memory"]}
    # jax.checkpoint on the scan body stores the carry per step instead of every residual.
    assert (
        mem[("value_and_grad", True)]["temp_bytes"] < mem[("value_and_grad", False)]["temp_bytes"]
    )
    assert (tmp_path / "gradient.json").exists()


@pytest.mark.skipif(not _has("pyswarms"), reason="pyswarms not installed (bench extra)")
def test_pso_smoke(tmp_path):
    P = _load("pso")
    data = P.main(["--smoke", "--out", str(tmp_path)])
    runs = data["results"]["jaxfinger"]["runs"]
    assert len(runs) == 2
    for r in runs:
        # The reported best is the cost of the reported position (same objective, float32).
        assert r["best_fitness"] == pytest.approx(r["final_cost_jaxfinger"], rel=1e-5)
        lower, upper = np.asarray(data["box"]["lower"]), np.asarray(data["box"]["upper"])
        assert np.all(np.asarray(r["best_position"]) >= lower * (1 - 1e-6))
        assert np.all(np.asarray(r["best_position"]) <= upper * (1 + 1e-6))
    assert "pyswarms + python_loop" in data["summary"]
    assert np.isfinite(data["summary"]["pyswarms + python_loop"]["median_final_cost"])
    assert data["large"]["rollouts_per_s"] > 0
    assert (tmp_path / "pso.json").exists()


def test_first_call_smoke(tmp_path):
    F = _load("first_call")
    out = tmp_path / "first_call.json"
    data = F.main(["--smoke", "--steps", "import,simulate", "--skip-throughput", "--out", str(out)])
    assert out.exists() and data["summary"]["simulate"]["warm"] > 0
    rows = data["first_calls"]["simulate"]
    assert rows["cold"][0]["cache"] and rows["warm"][0]["cache"]


def test_page_facts_writes_what_is_committed(tmp_path):
    """benchmarks/page_facts.py, run in full into tmp, gives the committed facts (float64)."""
    from test_page_facts import assert_same

    out = tmp_path / "page_facts.json"
    assert _load("page_facts").main(["--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["command"].startswith("python benchmarks/page_facts.py") and data["environment"]
    committed = json.loads((BENCH.parent / "docs/benchmarks/page_facts.json").read_text())
    assert_same(data["facts"], committed["facts"])
    assert_same(committed["facts"], data["facts"])


def test_xla_settings_smoke(tmp_path):
    X = _load("xla_settings")
    out = tmp_path / "xla_settings.json"
    X.main(["--smoke", "--out", str(out)])
    saved = json.loads(out.read_text())
    f32 = saved["float32"]
    assert set(f32) == {"off", "defaults"} and saved["command"].startswith("python benchmarks/")
    assert f32["off"]["devices"] == 1 and "fusion" not in f32["off"]["xla_flags"]
    assert "xla_cpu_small_while_loop_byte_threshold=20000" in f32["defaults"]["xla_flags"]
    for run in f32.values():
        assert run["rounds"] == saved["rounds"] == 2 and len(run["loads"]) == 2
        assert all(r["rollouts_per_s"] > 0 for r in run["swarm"].values())
        assert run["single_value_and_grad"]["min_s"] > 0
        assert len(run["costs"]) == saved["gain_sets"]
    assert f32["off"]["costs_rel_to_off"]["max"] == 0.0
    # the defaults change where XLA rounds, not the costs
    assert f32["defaults"]["costs_rel_to_off"]["max"] < 1e-3
    assert saved["environment"]["jax"] and len(saved["load_average_at_start"]) == 3


def test_tuning_studies_smoke(tmp_path):
    """The studies of docs/studies/tuning.md, tiny, every part in this process (float32)."""
    T = _load("tuning_studies")
    out = tmp_path / "tuning_studies.json"
    data = T.main(["--smoke", "--out", str(out)])
    assert json.loads(out.read_text())["command"] == data["command"]
    parts, d = data["float32"], data["float32"]["defaults"]
    assert data["float64"] is None  # the float64 child runs only at full size
    assert d["single_seed"]["n_training"] == 1 and d["default_seeds"]["n_training"] == 8
    for run in d.values():  # the result is the finalist cheapest alone in float64
        best = min(f["cost_x64"] for f in run["finalists"])
        assert run["train_x64"] == pytest.approx(best, rel=1e-9)
    assert len(parts["pso_wall"]["runs"]) == 3
    for name, c in parts["controllers"].items():
        assert c["refine"]["cost_after"] <= c["refine"]["cost_before"], name
    mem = {r["checkpoint"]: r for r in parts["memory"]}
    # jax.checkpoint on the scan body shrinks the backward pass's memory
    assert mem[True]["temp_bytes"] < mem[False]["temp_bytes"] and mem[True]["finite"]
