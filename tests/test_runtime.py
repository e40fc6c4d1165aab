"""jaxfinger's XLA:CPU defaults (jaxfinger/runtime.py): applied at import, opt-out, respect of
the user's flags, the warning when JAX started first, and results across device counts.

The XLA options are fixed when JAX's backend starts, so every check runs in a fresh process.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORES = len(os.sched_getaffinity(0))


def run_python(code: str, **env_overrides) -> dict:
    """Runs `code` in a fresh interpreter; it prints one JSON line, which is returned."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",) and "JAXFINGER" not in k}
    env.update(JAX_PLATFORMS="cpu", PYTHONPATH=REPO_ROOT)
    env.update({k: v for k, v in env_overrides.items() if v is not None})
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


STATUS = """
import json, warnings
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    {before}
    import jaxfinger as jf
import jax
print(json.dumps({{**jf.runtime.status(), "devices": len(jax.devices()),
                  "warnings": [str(w.message) for w in caught]}}))
"""


def test_import_applies_the_defaults_with_one_host_device_per_core():
    out = run_python(STATUS.format(before="pass"))
    assert out["applied"] is True and out["warnings"] == []
    assert out["devices"] == CORES
    assert "xla_cpu_use_multi_output_fusion" in out["xla_flags"]
    assert "xla_cpu_small_while_loop_byte_threshold=20000" in out["xla_flags"]
    assert f"--xla_force_host_platform_device_count={CORES}" in out["xla_flags"]


@pytest.mark.slow
def test_opt_out_leaves_xla_alone():
    out = run_python(STATUS.format(before="pass"), JAXFINGER_XLA_DEFAULTS="0")
    assert out["applied"] is False and "JAXFINGER_XLA_DEFAULTS" in out["reason"]
    assert out["xla_flags"] == "" and out["devices"] == 1


@pytest.mark.slow
def test_the_users_own_flags_win_and_the_device_count_can_be_set():
    mine = "--xla_force_host_platform_device_count=3"
    out = run_python(STATUS.format(before="pass"), XLA_FLAGS=mine)
    assert out["devices"] == 3
    assert out["xla_flags"].startswith(mine) and out["xla_flags"].count("device_count") == 1
    assert run_python(STATUS.format(before="pass"), JAXFINGER_HOST_DEVICES="3")["devices"] == 3
    # One device per process under a multi-process launcher (no in-process collectives).
    launched = run_python(STATUS.format(before="pass"), JAXFINGER_COORDINATOR="localhost:1")
    assert launched["devices"] == 1


@pytest.mark.slow
def test_a_child_process_recomputes_the_defaults_its_parent_added():
    out = run_python(
        """
        import json, os, subprocess, sys
        import jaxfinger, jax
        code = "import jaxfinger, jax; print(len(jax.devices()))"
        env = dict(os.environ, JAXFINGER_HOST_DEVICES="3")
        child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
        print(json.dumps({"parent": len(jax.devices()), "child": int(child.stdout)}))
        """
    )
    assert out == {"parent": CORES, "child": 3}


@pytest.mark.slow
def test_jax_started_first_gives_a_clear_warning_and_changes_nothing():
    out = run_python(STATUS.format(before="import jax; jax.numpy.zeros(1)"))
    assert out["applied"] is False and out["devices"] == 1
    assert len(out["warnings"]) == 1
    assert "JAX was initialised before `import jaxfinger`" in out["warnings"][0]
    assert "JAXFINGER_XLA_DEFAULTS=0" in out["warnings"][0]
    # Importing JAX alone (no backend yet) is fine: the defaults still apply.
    assert run_python(STATUS.format(before="import jax"))["applied"] is True


PSO = """
import json
import jaxfinger as jf
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", {x64})
ctrl = jf.controllers.get("ndo_nftsm")
cost = jf.make_cost(jf.plants.finger(), ctrl, jf.scenarios.gaussian_noise(seed=0), t_final=0.3)
base = ctrl.default_gains

def fitness(x):  # x = log10 of (beta, k1, K)
    return cost(base._replace(beta=10.0 ** x[0], k1=10.0 ** x[1], K=10.0 ** x[2]))

ev = jf.sharding.shard_evaluate(jax.vmap(fitness))
res = jf.pso.minimize(None, np.array([0.0, 0.0, 0.0]), np.array([2.0, 2.0, 2.0]),
                      key=jax.random.key(0), n_particles=20, n_iterations=4, evaluate=ev)
print(json.dumps({{"devices": len(ev.mesh.devices.flat), "best": float(res.best_fitness),
                  "position": np.asarray(res.best_position).tolist(),
                  "positions": np.asarray(res.history.positions).ravel().tolist()}}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("x64", [False, True])
def test_a_swarm_run_is_bit_identical_for_1_2_and_3_host_devices(x64):
    runs = [run_python(PSO.format(x64=x64), JAXFINGER_HOST_DEVICES=str(n)) for n in (1, 2, 3)]
    assert [r["devices"] for r in runs] == [1, 2, 3]
    for other in runs[1:]:
        assert other["best"] == runs[0]["best"]
        assert other["position"] == runs[0]["position"]
        assert other["positions"] == runs[0]["positions"]


COST = """
import json
import jaxfinger as jf
import jax, numpy as np
jax.config.update("jax_enable_x64", {x64})
ctrl = jf.controllers.get("{ctrl}")
cost = jf.make_cost(jf.plants.finger(), ctrl, jf.scenarios.gaussian_noise(seed=0), t_final=1.0)
scale = np.exp(np.linspace(-0.5, 0.5, 16))
swarm = jax.tree.map(lambda g: g * scale, ctrl.default_gains)
print(json.dumps({{"costs": np.asarray(jax.jit(jax.vmap(cost))(swarm), float).tolist()}}))
"""


@pytest.mark.slow
def test_results_with_and_without_the_defaults_agree_to_rounding():
    # Multi-output fusion changes where XLA rounds (fused kernels contract other operations
    # into FMAs). Measured: float64 <= 2e-13 relative; float32 (a smooth law) ~1e-6.
    for ctrl, x64, rtol in (("ndo_nftsm", True, 1e-11), ("na_smc", False, 1e-4)):
        code = COST.format(x64=x64, ctrl=ctrl)
        on = run_python(code)["costs"]
        off = run_python(code, JAXFINGER_XLA_DEFAULTS="0")["costs"]
        # Scaled gains that leave their range (e.g. NFTSM's gamma > 2) cost inf either way.
        assert sum(np.isfinite(off)) >= 8, (ctrl, off)
        for a, b in zip(on, off, strict=True):
            assert a == b if np.isinf(b) else abs(a - b) <= rtol * abs(b), (ctrl, a, b)


@pytest.mark.parametrize("value", ["abc", "zero", "0"])
def test_a_bad_host_device_count_is_one_line_at_import_and_ignored(value):
    """Not a traceback out of `import jaxfinger` (issue 25): one line naming the variable and
    its range; the import goes on with JAX's own device count."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",) and "JAXFINGER" not in k}
    env.update(JAX_PLATFORMS="cpu", PYTHONPATH=REPO_ROOT, JAXFINGER_HOST_DEVICES=value)
    code = "import jaxfinger as jf; print(jf.runtime.status()['error'])"
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=REPO_ROOT, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"jaxfinger: JAXFINGER_HOST_DEVICES must be an integer >= 1, got {value!r}; ignored "
        "(JAX's own device count is used)"
    ]
    assert "JAXFINGER_HOST_DEVICES" in proc.stdout
