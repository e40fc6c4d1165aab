"""Several processes (jax.distributed, gloo on CPU): results identical to one process, files
written once, a killed worker ends the run in bounded time, and --resume continues.

The multi-process tests start local `python -m jaxfinger` processes (JAX_PLATFORMS=cpu, a free
port from binding port 0) and kill every one of them in a `finally`.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.cli import main

HEARTBEAT_S = 5
#: The small tune of every multi-process test; 40 iterations checkpointed every one (each save
#: is fsynced) keep the run long enough to kill a worker in the middle of it.
TUNE = [
    "tune",
    "--controller",
    "ndo_nftsm",
    "--particles",
    "8",
    "--iterations",
    "40",
    "--t-final",
    "0.2",
    "--quiet",
]
SWEEP = [
    "sweep",
    "--controller",
    "ndo_pid",
    "--axis",
    "plant.tendon_stiffness=log:1:1000:3",
    "--axis",
    "gains.kp=log:5:500:3",
    "--metric",
    "mse",
    "--t-final",
    "0.2",
    "--chunk-size",
    "4",
    "--quiet",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    cache = tmp_path_factory.mktemp("jax_cache")  # shared: later processes load the programs
    out = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_ENABLE_X64")}
    out.update(
        JAX_PLATFORMS="cpu",
        JAXFINGER_CACHE_DIR=str(cache),
        JAXFINGER_HEARTBEAT_TIMEOUT=str(HEARTBEAT_S),
        PYTHONUNBUFFERED="1",
    )
    for name in ("JAXFINGER_COORDINATOR", "JAXFINGER_NUM_PROCESSES", "JAXFINGER_PROCESS_ID"):
        out.pop(name, None)
    return out


@contextlib.contextmanager
def _processes(n: int, argv: list[str], env: dict, logs):
    """`n` processes of `jaxfinger argv` (one ordinary process for n == 1); killed at exit."""
    port = _free_port()
    procs = []
    try:
        for i in range(n):
            extra = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", str(n),
                     "--process-id", str(i)] if n > 1 else []  # fmt: skip
            with open(logs / f"p{i}.out", "w") as so, open(logs / f"p{i}.err", "w") as se:
                procs.append(
                    subprocess.Popen(
                        [sys.executable, "-m", "jaxfinger", *argv, *extra],
                        stdout=so,
                        stderr=se,
                        env=env,
                    )
                )
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for p in procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=30)


def _run(n, argv, env, logs, timeout=240) -> list[tuple[int, str, str]]:
    logs.mkdir(parents=True, exist_ok=True)
    with _processes(n, argv, env, logs) as procs:
        rcs = [p.wait(timeout=timeout) for p in procs]
    return [
        (rc, (logs / f"p{i}.out").read_text(), (logs / f"p{i}.err").read_text())
        for i, rc in enumerate(rcs)
    ]


def _same_npz(a, b, skip=()):
    with np.load(a) as x, np.load(b) as y:
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            if k not in skip:
                assert np.array_equal(x[k], y[k]), k


def _same_tune(a, b):
    assert (a / "best_gains.json").read_bytes() == (b / "best_gains.json").read_bytes()
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
    _same_npz(a / "history.npz", b / "history.npz")


@pytest.fixture(scope="module")
def one_process_tune(env, tmp_path_factory):
    """The reference: one process, the swarm sharded over its one device."""
    root = tmp_path_factory.mktemp("tune1")
    (rc, out, err), = _run(1, [*TUNE, "--sharded", "--checkpoint-every", "20",
                                "--out", str(root / "out")], env, root / "logs")  # fmt: skip
    assert rc == 0, err
    return root / "out"


# --- settings (no process started) -------------------------------------------------------------


def test_settings_come_from_arguments_then_environment(monkeypatch):
    for name in list(os.environ):
        if name.startswith(("JAXFINGER_", "JAX_COORDINATOR", "JAX_NUM_", "JAX_PROCESS", "SLURM")):
            monkeypatch.delenv(name)
    assert jf.distributed.settings() is None  # nothing asked for: one ordinary process
    assert jf.distributed.settings("h:1", 1, 0) is None  # one process is an ordinary run
    got = jf.distributed.settings("node1:1234", 4, 3)
    assert got == {"coordinator": "node1:1234", "num_processes": 4, "process_id": 3,
                   "source": "arguments"}  # fmt: skip
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "a:2")
    assert jf.distributed.settings()["source"] == "cluster"  # JAX's detection fills the rest
    monkeypatch.setenv("JAX_NUM_PROCESSES", "2")
    monkeypatch.setenv("JAX_PROCESS_ID", "1")
    assert jf.distributed.settings()["coordinator"] == "a:2"
    monkeypatch.setenv("JAXFINGER_COORDINATOR", "b:3")  # ours first
    assert jf.distributed.settings()["coordinator"] == "b:3"
    for name in ("JAXFINGER_COORDINATOR", "JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES",
                 "JAX_PROCESS_ID"):  # fmt: skip
        monkeypatch.delenv(name)
    monkeypatch.setenv("SLURM_JOB_ID", "7")
    monkeypatch.setenv("SLURM_NTASKS", "1")
    assert jf.distributed.settings() is None  # a one-task job step: an ordinary run
    monkeypatch.setenv("SLURM_NTASKS", "8")
    assert jf.distributed.settings()["source"] == "slurm"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--num-processes", "2", "--process-id", "0"], "missing: coordinator"),
        (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"],
         "process-id must be in [0, 1]"),
        (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
        (["--coordinator", "h:1", "--num-processes", "0", "--process-id", "0"],
         "--num-processes must be >= 1"),
        # issue 25: the option names spelled once; the range before "missing"; a one-process
        # run's timeout checked too
        (["--coordinator", "h:1"], "missing: --num-processes, --process-id"),
        (["--num-processes", "1", "--process-id", "3"],
         "--process-id must be in [0, 0] (--num-processes 1), got 3"),
        (["--heartbeat-timeout", "-5"], "--heartbeat-timeout must be in [1, 86400] s"),
    ],
)  # fmt: skip
def test_bad_process_settings_are_one_line_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    rc = main([*TUNE, "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and message in err, err
    assert "---" not in err
    assert not out.exists()  # nothing touched


def test_initialize_after_jax_computation_is_a_clear_error():
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()  # this process has used JAX
    with pytest.raises(jf.distributed.DistributedError, match="before any JAX computation"):
        jf.distributed.initialize(f"127.0.0.1:{_free_port()}", 2, 0)


def test_an_unresolvable_coordinator_host_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    """JAX aborts the process on a host name it cannot resolve; we refuse it first (issue 25).
    The resolver is replaced, so the test sends no DNS query."""
    import socket

    def fail(host, port, *args, **kwargs):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", fail)
    with pytest.raises(jf.distributed.DistributedError, match="'nohost.invalid' cannot be res"):
        jf.distributed.initialize("nohost.invalid:1234", 2, 1)
    out = tmp_path / "out"
    argv = ["--coordinator", "nohost.invalid:1234", "--num-processes", "2", "--process-id", "1"]
    rc = main([*TUNE, "--out", str(out), *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "cannot be resolved" in err, err
    assert not out.exists()  # nothing touched


def test_layout_of_one_process_and_writer():
    layout = jf.distributed.layout()
    assert layout["num_processes"] == 1 and layout["process_id"] == 0
    assert layout["global_device_count"] >= layout["local_device_count"] >= 1
    assert jf.distributed.is_writer()


# --- several processes -------------------------------------------------------------------------


@pytest.mark.slow
def test_tune_on_two_processes_is_bitwise_one_process(one_process_tune, env, tmp_path):
    out = tmp_path / "out"
    runs = _run(2, [*TUNE, "--checkpoint-every", "20", "--out", str(out)], env, tmp_path)
    assert [rc for rc, _, _ in runs] == [0, 0], runs
    _same_tune(one_process_tune, out)
    # Files and results once, by process 0; the layout in the provenance and the manifest.
    assert "best gains:" in runs[0][1] and "best gains:" not in runs[1][1]
    record = json.loads((out / "tune_provenance.json").read_text())
    layout = record["environment"]["processes"]
    assert layout["num_processes"] == 2 and layout["global_device_count"] == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["processes"]["num_processes"] == 2
    assert record["parameters"]["tuning"]["sharded"] is True


@pytest.mark.slow
def test_sweep_on_two_and_four_processes_is_bitwise_one_process(env, tmp_path):
    outs = {}
    for n in (1, 2, 4):
        outs[n] = tmp_path / f"out{n}"
        runs = _run(n, [*SWEEP, "--out", str(outs[n])], env, tmp_path / f"logs{n}")
        assert all(rc == 0 for rc, _, _ in runs), runs
        assert all("wrote" not in out for _, out, _ in runs[1:])  # only process 0 prints
    for n in (2, 4):
        assert (outs[n] / "sweep.csv").read_bytes() == (outs[1] / "sweep.csv").read_bytes()
        _same_npz(outs[n] / "sweep.npz", outs[1] / "sweep.npz", skip=("provenance",))
        assert sorted(os.listdir(outs[n] / "chunks")) == sorted(os.listdir(outs[1] / "chunks"))
    record = json.loads(str(np.load(outs[4] / "sweep.npz")["provenance"]))
    assert record["environment"]["processes"]["num_processes"] == 4


@pytest.mark.slow
def test_killed_worker_ends_the_run_then_resume_on_one_process(one_process_tune, env, tmp_path):
    out = tmp_path / "out"
    ckpt = out / "checkpoints" / "pso.npz"
    argv = [*TUNE, "--checkpoint-every", "1", "--out", str(out)]
    logs = tmp_path / "logs"
    logs.mkdir()
    with _processes(2, argv, env, logs) as procs:
        deadline = time.monotonic() + 240
        while not ckpt.exists():
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs)
            time.sleep(0.02)
        procs[1].send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        rc = procs[0].wait(timeout=HEARTBEAT_S + 60)
        waited = time.monotonic() - t_kill
    err = (logs / "p0.err").read_text().strip().splitlines()
    assert rc == jf.distributed.EXIT_PEER_FAILURE, err
    assert "lost another process" in err[-1] and "--resume" in err[-1], err
    assert waited < HEARTBEAT_S + 15, waited  # bounded: no hang
    done = json.loads((out / "manifest.json").read_text())
    assert done["status"] == "partial" and not (out / "best_gains.json").exists()
    it = jf.checkpoint.load_metadata(ckpt)["iteration"]
    assert 1 <= it < 40, it  # killed mid-run
    # Resume with another process count (one) and get the uninterrupted result bit for bit.
    (rc, _, err), = _run(1, [*TUNE, "--sharded", "--resume", "--out", str(out)], env,
                         tmp_path / "resume")  # fmt: skip
    assert rc == 0, err
    _same_tune(one_process_tune, out)
    print(f"worker killed at iteration {it}; process 0 exited {waited:.2f} s later")
