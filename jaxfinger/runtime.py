"""The process's XLA:CPU configuration: jaxfinger's fast defaults, applied at import.

XLA reads its CPU options once, when JAX starts its CPU backend (the first array or the first
compiled call), and never again. `import jaxfinger` therefore sets them in the environment
before that moment, unless the user opted out or set them already:

- ``--xla_backend_extra_options=xla_cpu_use_multi_output_fusion,
  xla_cpu_small_while_loop_byte_threshold=20000``: multi-output fusion stops XLA from
  recomputing the RK4 stage accelerations in each state update (12 -> 4 cosines per
  particle-step); the larger small-loop threshold keeps single rollouts and small swarms on
  XLA's single-kernel loop path, which multi-output fusion alone leaves;
- ``--xla_force_host_platform_device_count=N`` with N the number of cores this process may use
  (``os.sched_getaffinity``): XLA runs a compiled loop on one core, so the swarm and the sweep
  points are split over N host devices (`jaxfinger.scale.sharding`).

docs/performance.md gives the measured effect of each. Opt out with the environment variable
``JAXFINGER_XLA_DEFAULTS=0`` (set before Python starts, or before ``import jaxfinger``);
``JAXFINGER_HOST_DEVICES=N`` sets the device count alone. Options the user already put in
``XLA_FLAGS`` are left as they are. If JAX's backend is running before ``import jaxfinger``,
nothing can be changed: :func:`apply_defaults` warns once and says how to get the defaults.

Nothing here imports JAX.
"""

from __future__ import annotations

import os
import sys
import warnings

__all__ = [
    "BACKEND_OPTIONS",
    "HOST_DEVICES_ENV",
    "OPT_OUT_ENV",
    "PerformanceWarning",
    "apply_defaults",
    "default_host_devices",
    "set_host_devices",
    "status",
]

#: XLA:CPU backend options jaxfinger sets (see the module docstring).
BACKEND_OPTIONS = (
    "xla_cpu_use_multi_output_fusion",
    "xla_cpu_small_while_loop_byte_threshold=20000",
)
#: ``JAXFINGER_XLA_DEFAULTS=0`` (or ``off``, ``false``, ``no``) turns the defaults off.
OPT_OUT_ENV = "JAXFINGER_XLA_DEFAULTS"
#: ``JAXFINGER_HOST_DEVICES=N`` (N >= 1): the host device count instead of the core count.
HOST_DEVICES_ENV = "JAXFINGER_HOST_DEVICES"
# Launchers of several processes: each process then gets one host device, since several local
# devices per process would put XLA's in-process collectives back into the SPMD program.
_MULTI_PROCESS_ENV = ("JAXFINGER_COORDINATOR", "JAX_COORDINATOR_ADDRESS")

_ADDED_ENV = "_JAXFINGER_ADDED_XLA_FLAGS"  # what this process added, for its children
_BACKEND_FLAG = "--xla_backend_extra_options"
_DEVICE_FLAG = "--xla_force_host_platform_device_count"

_status: dict | None = None


class PerformanceWarning(UserWarning):
    """jaxfinger's fast XLA defaults could not be applied (the run is correct, only slower)."""


def default_host_devices(environ=None) -> int:
    """Host (CPU) devices to create: ``JAXFINGER_HOST_DEVICES``, else 1 under a multi-process
    launcher, else the cores this process may run on."""
    environ = os.environ if environ is None else environ
    value = environ.get(HOST_DEVICES_ENV)
    if value is not None:
        try:
            n = int(value)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{HOST_DEVICES_ENV} must be an integer >= 1, got {value!r}")
        return n
    if any(environ.get(k) for k in _MULTI_PROCESS_ENV) or _slurm_tasks(environ) > 1:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _slurm_tasks(environ) -> int:
    try:
        return int(environ.get("SLURM_NTASKS", "1"))
    except ValueError:
        return 1


def _backend_started() -> bool:
    """True once JAX has created a backend (XLA options are then fixed for the process)."""
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bool(getattr(bridge, "_backends", None))


def _opted_out(environ) -> bool:
    return environ.get(OPT_OUT_ENV, "1").strip().lower() in ("0", "off", "false", "no")


def apply_defaults(environ=None) -> dict:
    """Adds jaxfinger's XLA:CPU options to ``XLA_FLAGS`` if JAX's backend has not started.

    Idempotent; `import jaxfinger` calls it. Returns :func:`status`.
    """
    global _status
    if _status is not None:
        return dict(_status)
    environ = os.environ if environ is None else environ
    flags = environ.get("XLA_FLAGS", "")
    # A child process inherits the flags its jaxfinger parent added: take them back out, so
    # the child's own settings (device count, opt-out, launcher) decide.
    inherited = environ.pop(_ADDED_ENV, "")
    if inherited and inherited in flags:
        flags = flags.replace(inherited, "").strip()
        environ["XLA_FLAGS"] = flags
    added: list[str] = []
    error = None
    if _opted_out(environ):
        applied, reason = False, f"turned off by {OPT_OUT_ENV}={environ[OPT_OUT_ENV]}"
    elif _backend_started():
        applied = False
        reason = "JAX's backend started before `import jaxfinger`"
        warnings.warn(
            "jaxfinger: JAX was initialised before `import jaxfinger`, so its fast XLA:CPU "
            "defaults are not applied (swarms and sweeps run up to several times slower); "
            "import jaxfinger before creating any JAX array, or set "
            f"{OPT_OUT_ENV}=0 to silence this (docs/performance.md)",
            PerformanceWarning,
            stacklevel=3,
        )
    else:
        applied, reason = True, "applied at import"
        if _BACKEND_FLAG not in flags:
            added.append(f"{_BACKEND_FLAG}={','.join(BACKEND_OPTIONS)}")
        if _DEVICE_FLAG not in flags:
            try:
                added.append(f"{_DEVICE_FLAG}={default_host_devices(environ)}")
            except ValueError as err:  # a bad JAXFINGER_HOST_DEVICES: one line, not a traceback
                error = str(err)
                _warn_once(f"jaxfinger: {error}; ignored (JAX's own device count is used)")
        if added:
            environ["XLA_FLAGS"] = " ".join([flags, *added]).strip()
            environ[_ADDED_ENV] = " ".join(added)
        else:
            reason = "XLA_FLAGS already sets both options; left as given"
    _status = {
        "error": error,
        "applied": applied,
        "reason": reason,
        "added_flags": added,
        "xla_flags": environ.get("XLA_FLAGS", ""),
    }
    return dict(_status)


def _warn_once(message: str) -> None:
    """One line on stderr (a `warnings.warn` would add the source line of `import jaxfinger`)."""
    print(message, file=sys.stderr)


def set_host_devices(n: int) -> bool:
    """Changes the host device count that :func:`apply_defaults` added, before JAX starts.

    For a command line that learns only from its options that it is one of several processes
    (one device each). A count from ``JAXFINGER_HOST_DEVICES`` or the user's ``XLA_FLAGS`` is
    left alone, as is a backend that has started. Returns True if the count was changed.
    """
    apply_defaults()
    added = _status["added_flags"]
    i = next((i for i, f in enumerate(added) if f.startswith(_DEVICE_FLAG)), None)
    if i is None or HOST_DEVICES_ENV in os.environ or _backend_started():
        return False
    new = f"{_DEVICE_FLAG}={int(n)}"
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "").replace(added[i], new)
    if os.environ.get(_ADDED_ENV):
        os.environ[_ADDED_ENV] = os.environ[_ADDED_ENV].replace(added[i], new)
    added[i] = new
    _status["xla_flags"] = os.environ["XLA_FLAGS"]
    return True


def status() -> dict:
    """What :func:`apply_defaults` did in this process: ``applied`` (bool), ``reason``,
    ``added_flags`` (list of str), the resulting ``xla_flags``, ``error`` (a bad
    ``JAXFINGER_HOST_DEVICES``, ignored with one line on stderr, else None), plus, once JAX has
    started, the device count and platform."""
    out = apply_defaults() if _status is None else dict(_status)
    if "jax" in sys.modules and _backend_started():
        jax = sys.modules["jax"]
        out["platform"] = jax.default_backend()
        out["local_devices"] = jax.local_device_count()
    return out
