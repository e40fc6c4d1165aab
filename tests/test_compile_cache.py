"""The persistent compilation cache `import jaxfinger` turns on (jaxfinger.io.compile_cache).

Each behaviour is checked in a fresh process (JAX decides once per process whether it uses the
cache), with its own cache folder under `tmp_path`, deleted by pytest.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from jaxfinger.io import compile_cache

# A small jitted jaxfinger cost; prints the cache events JAX reported and the result's bits.
CHILD = textwrap.dedent(
    """
    import json, sys
    import jaxfinger as jf
    import jax
    events = {}
    jax.monitoring.register_event_listener(lambda name, **kw: events.__setitem__(
        name, events.get(name, 0) + 1))
    if sys.argv[1] == "x64":
        jax.config.update("jax_enable_x64", True)
    ctrl = jf.controllers.get("ndo_nftsm")
    cost = jf.make_cost(jf.plants.finger(), ctrl, t_final=0.1)
    value = jax.jit(cost.cost)(ctrl.default_gains, cost.plant, cost.scenario)
    print(json.dumps({
        "hits": events.get("/jax/compilation_cache/cache_hits", 0),
        "misses": events.get("/jax/compilation_cache/cache_misses", 0),
        "value": float(value), "dtype": str(value.dtype),
        "status": jf.compile_cache.status(),
    }))
    """
)


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env.pop("JAXFINGER_NO_CACHE", None)
    env.pop("_JAXFINGER_ADDED_CACHE_ENV", None)
    env.update(extra)
    return env


def _child(env, mode="x32", code=CHILD):
    proc = subprocess.run(
        [sys.executable, "-c", code, mode],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def _entries(folder):
    return set(os.listdir(folder)) if os.path.isdir(folder) else set()


@pytest.mark.slow
def test_a_second_process_loads_the_programs_and_x64_gets_its_own_entries(tmp_path):
    folder = tmp_path / "cache"
    env = _env(JAXFINGER_CACHE_DIR=str(folder))
    first, _ = _child(env)
    assert first["status"]["folder"] == str(folder) and first["hits"] == 0
    after_first = _entries(folder)
    assert after_first, "the first process wrote no cache entry"
    second, _ = _child(env)
    assert second["hits"] > 0 and second["misses"] == 0
    assert _entries(folder) == after_first  # nothing compiled afresh
    assert second["value"] == first["value"]  # the same bits from the loaded program
    # float64 programs are different programs (dtypes are in the key): new entries, no reuse
    wide, _ = _child(env, "x64")
    assert wide["dtype"] == "float64" and wide["misses"] > 0
    assert _entries(folder) > after_first


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_the_opt_out_leaves_the_folder_empty(tmp_path):
    folder = tmp_path / "cache"
    out, _ = _child(_env(JAXFINGER_CACHE_DIR=str(folder), JAXFINGER_NO_CACHE="1"))
    assert out["status"]["folder"] is None and out["status"]["jax_dir"] is None
    assert out["hits"] == 0 and _entries(folder) == set()


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_an_unwritable_folder_means_no_cache_and_a_working_import(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out, err = _child(_env(JAXFINGER_CACHE_DIR=str(blocker / "cache")))
    assert out["status"]["folder"] is None and "cannot be created" in out["status"]["reason"]
    assert out["status"]["jax_dir"] is None and out["value"] > 0
    assert "Traceback" not in err and "cache" not in err.lower()


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_a_folder_the_user_chose_is_left_alone(tmp_path):
    mine = tmp_path / "mine"
    code = textwrap.dedent(
        f"""
        import json, jax
        jax.config.update("jax_compilation_cache_dir", {str(mine)!r})
        import jaxfinger as jf
        print(json.dumps(jf.compile_cache.status()))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=_env(JAXFINGER_CACHE_DIR=str(tmp_path / "ours")),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    status = json.loads(proc.stdout)
    assert status["folder"] == status["jax_dir"] == str(mine)
    assert "set by the user" in status["reason"]
    assert not (tmp_path / "ours").exists()


def test_cache_dir_follows_the_environment(tmp_path):
    assert compile_cache.cache_dir({"JAXFINGER_CACHE_DIR": str(tmp_path)}) == str(tmp_path)
    assert compile_cache.cache_dir({"XDG_CACHE_HOME": "/x"}) == "/x/jaxfinger/jax"
    home = os.path.expanduser("~")
    assert compile_cache.cache_dir({}) == os.path.join(home, ".cache", "jaxfinger", "jax")
    assert compile_cache.opted_out({"JAXFINGER_NO_CACHE": "1"})
    assert not compile_cache.opted_out({"JAXFINGER_NO_CACHE": "0"})
    assert not compile_cache.opted_out({})


def test_the_test_session_never_writes_into_the_users_cache():
    assert compile_cache.status()["folder"] == os.environ["JAXFINGER_CACHE_DIR"]
    assert os.environ["JAXFINGER_CACHE_DIR"] != compile_cache.cache_dir({})


@pytest.mark.slow
def test_the_command_lines_no_cache_leaves_the_folder_empty(tmp_path):
    folder = tmp_path / "cache"
    argv = ["simulate", "--t-final", "0.1", "--out", str(tmp_path / "run.npz"), "--no-cache"]
    proc = subprocess.run(
        [sys.executable, "-m", "jaxfinger", *argv],
        env=_env(JAXFINGER_CACHE_DIR=str(folder)),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert _entries(folder) == set()
