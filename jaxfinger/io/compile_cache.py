"""JAX's persistent compilation cache, on by default for Python and the command line alike.

`import jaxfinger` points JAX's persistent compilation cache at one per-user folder,
`$JAXFINGER_CACHE_DIR`, else `$XDG_CACHE_HOME/jaxfinger/jax`, else `~/.cache/jaxfinger/jax`,
the folder the command line uses, so a notebook and `jaxfinger tune` share their compiled
programs and a second process loads them instead of compiling again. Every program is cached
(no minimum compile time or size).

Safe across versions and settings: JAX keys an entry on the program itself (its StableHLO,
which spells out every dtype, so float32 and float64 (`jax_enable_x64`) are different entries),
the jaxlib version, the backend and device assignment, the compile options and `XLA_FLAGS`
(jaxfinger's XLA:CPU defaults and the host device count included). A stale entry is never
used; at worst a new version compiles afresh and the folder grows (delete it at will; JAX's
`JAX_COMPILATION_CACHE_MAX_SIZE`, in bytes, bounds it).

Left alone: ``JAXFINGER_NO_CACHE=1`` (opt out), a cache folder the user chose
(``JAX_COMPILATION_CACHE_DIR`` or ``jax.config.update("jax_compilation_cache_dir", ...)`` before
`import jaxfinger`), and the other ``JAX_PERSISTENT_CACHE_*`` settings the user gave. A folder
that cannot be created or written means no cache, silently (:func:`status` says why): slower,
never wrong, and the import never fails. Set before the first compilation: JAX decides once per
process whether it uses the cache.

Nothing here imports JAX: before JAX is imported the settings go into the environment, which
JAX reads when it starts (as `jaxfinger.runtime` does for `XLA_FLAGS`); a child process takes
back out what its jaxfinger parent added and decides for itself.
"""

from __future__ import annotations

import os
import sys

__all__ = ["CACHE_DIR_ENV", "NO_CACHE_ENV", "cache_dir", "disable", "enable", "opted_out", "status"]

#: ``JAXFINGER_CACHE_DIR=PATH``: the cache folder instead of the per-user default.
CACHE_DIR_ENV = "JAXFINGER_CACHE_DIR"
#: ``JAXFINGER_NO_CACHE=1`` (anything but empty or ``0``): no persistent compilation cache.
NO_CACHE_ENV = "JAXFINGER_NO_CACHE"

_DIR_ENV = "JAX_COMPILATION_CACHE_DIR"
# Cache every program (small ones too load faster than they compile). JAX reads an option from
# the environment variable of its name in capitals.
_MINIMA = {
    "jax_persistent_cache_min_compile_time_secs": 0.0,
    "jax_persistent_cache_min_entry_size_bytes": 0,
}
_ADDED_ENV = "_JAXFINGER_ADDED_CACHE_ENV"  # the variables this process added, for its children

_status: dict | None = None


def cache_dir(environ=None) -> str:
    """The per-user cache folder (see the module docstring); absolute path."""
    environ = os.environ if environ is None else environ
    if environ.get(CACHE_DIR_ENV):
        return os.path.abspath(os.path.expanduser(environ[CACHE_DIR_ENV]))
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxfinger", "jax")


def opted_out(environ=None) -> bool:
    """Whether ``JAXFINGER_NO_CACHE`` is set to anything but empty or ``0``."""
    environ = os.environ if environ is None else environ
    return environ.get(NO_CACHE_ENV, "").strip() not in ("", "0")


def _writable_folder(folder: str) -> bool:
    try:
        os.makedirs(folder, exist_ok=True)
    except (OSError, ValueError):  # a file in the way, no permission, a NUL in the path
        return False
    return os.path.isdir(folder) and os.access(folder, os.W_OK | os.X_OK)


def enable(environ=None) -> str | None:
    """Turns the cache on in :func:`cache_dir` unless opted out or set by the user; idempotent.

    `import jaxfinger` calls it. Returns the folder JAX will use, or None (no cache).
    """
    global _status
    if _status is not None:
        return _status["folder"]
    environ = os.environ if environ is None else environ
    for name in environ.pop(_ADDED_ENV, "").split():  # inherited from a jaxfinger parent
        environ.pop(name, None)
    jax = sys.modules.get("jax")
    user = environ.get(_DIR_ENV) or (jax and jax.config.jax_compilation_cache_dir)
    if user:
        return _record(user, f"set by the user ({_DIR_ENV} or jax.config); left as given")
    if opted_out(environ):
        return _record(None, f"turned off by {NO_CACHE_ENV}={environ[NO_CACHE_ENV]}")
    folder = cache_dir(environ)
    if not _writable_folder(folder):
        return _record(None, f"{folder} cannot be created or written; no cache")
    added = []
    if jax is None:  # JAX reads its settings from the environment when it is imported
        for name, value in ((_DIR_ENV, folder), *((k.upper(), str(v)) for k, v in _MINIMA.items())):
            if name not in environ:
                environ[name] = value
                added.append(name)
        environ[_ADDED_ENV] = " ".join(added)
    else:  # imported, not yet configured by the user: set it in JAX's configuration
        jax.config.update("jax_compilation_cache_dir", folder)
        for option, value in _MINIMA.items():
            if option.upper() not in environ:
                jax.config.update(option, value)
    return _record(folder, "enabled at import", added)


def _record(folder, reason, added=()) -> str | None:
    global _status
    _status = {"folder": folder, "reason": reason, "added_env": list(added)}
    return folder


def disable() -> None:
    """Turns off the cache that :func:`enable` turned on (the CLI's ``--no-cache``).

    A folder the user chose is left alone. Call before the first compilation.
    """
    global _status
    enable()
    if _status["folder"] is None or _status["reason"].startswith("set by the user"):
        return
    for name in _status["added_env"]:
        os.environ.pop(name, None)
    os.environ.pop(_ADDED_ENV, None)
    jax = sys.modules.get("jax")
    if jax is not None and jax.config.jax_compilation_cache_dir == _status["folder"]:
        jax.config.update("jax_compilation_cache_dir", None)
    _status = {"folder": None, "reason": "turned off by --no-cache", "added_env": []}


def status() -> dict:
    """What :func:`enable` did: ``folder`` (str, or None: no cache), ``reason``, ``added_env``
    (the environment variables it set), plus, once JAX is imported, JAX's own ``jax_dir``."""
    enable()
    out = dict(_status)
    jax = sys.modules.get("jax")
    if jax is not None:
        out["jax_dir"] = jax.config.jax_compilation_cache_dir
    return out
