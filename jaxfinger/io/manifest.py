"""Output folders: a manifest of what a command wrote, and the rules for writing there again.

Every command that writes a folder (`jaxfinger tune`, `jaxfinger reproduce`) keeps a
`manifest.json` in it:

    {"format": "jaxfinger.manifest/1", "command": "tune", "status": "complete",
     "argv": [...], "files": {"best_gains.json": {"bytes": 311, "sha256": "..."}, ...}}

The rules, checked before any work (`claim`):

- a folder without a manifest (and without the command's marker files) is written freely;
- a folder holding a result set needs `--force` (replace it) or, where a command can continue,
  `--resume`; without either it is a one-line error;
- a folder holding another command's result set is refused (choose another `--out`).

`begin` then removes the previous run's own files (those its manifest lists, nothing else; with
`keep` the ones a resumed run continues from, e.g. checkpoints) and writes a manifest marked
`"partial"`; `finish` lists the files written, with their sizes and sha256, and marks it
`"complete"`. An interrupted run leaves a manifest marked `"partial"` listing what it wrote, and
no provenance (the provenance is written last).

Several processes (`jax.distributed`): every process checks the folder (`claim`), then
`begin` waits for all of them (`files.barrier`) before the writer, process 0, changes anything,
so no process sees a half-begun folder; only the writer removes or writes files, and the
manifest records the process layout (`"processes"`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Sequence

from . import files

__all__ = ["FORMAT", "MANIFEST", "begin", "claim", "finish", "read"]

FORMAT = "jaxfinger.manifest/1"
MANIFEST = "manifest.json"


def read(folder: str | os.PathLike) -> dict | None:
    """The manifest of `folder`, or None when there is none.

    Raises:
      ValueError: a manifest that is not valid JSON of this format (what to do: remove it).
    """
    path = os.path.join(os.fspath(folder), MANIFEST)
    if not os.path.exists(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as err:
        raise ValueError(
            f"{path} is unreadable or damaged ({type(err).__name__}); remove it (and the files "
            "of that run) or choose another --out"
        ) from None
    if not (isinstance(data, dict) and data.get("format") == FORMAT):
        raise ValueError(f"{path} is not a jaxfinger manifest; remove it or choose another --out")
    return data


def claim(
    folder: str | os.PathLike,
    command: str,
    *,
    force: bool = False,
    resume: bool = False,
    markers: Sequence[str] = (),
) -> dict | None:
    """Check that `command` may write into `folder`; returns the previous manifest (or None).

    Args:
      folder: the output folder (need not exist).
      command: the subcommand, e.g. "tune".
      force: replace an existing result set of this command.
      resume: continue an existing result set of this command.
      markers: file names that show a result set of this command written before manifests
        existed (e.g. "best_gains.json").

    Raises:
      ValueError: one line: what is there and which option to pass.
    """
    folder = os.fspath(folder)
    previous = read(folder) if os.path.isdir(folder) else None
    if previous is not None and previous.get("command") != command:
        raise ValueError(
            f"output folder {folder} holds the results of `jaxfinger {previous.get('command')}`"
            f" (its {MANIFEST}); choose another --out for `jaxfinger {command}`"
        )
    exists = previous is not None or any(
        os.path.exists(os.path.join(folder, name)) for name in markers
    )
    if exists and not (force or resume):
        status = "" if previous is None else f" ({previous.get('status', 'complete')})"
        raise ValueError(
            f"output folder {folder} already holds a result set of `jaxfinger {command}`"
            f"{status}; pass --force to replace it"
            + (", --resume to continue it" if command == "tune" else "")
            + ", or choose another --out"
        )
    return previous


def _inside(folder: str, name: str) -> str | None:
    """The absolute path of `name` when it is inside `folder` (no `..` escapes), else None."""
    root = os.path.realpath(folder)
    path = os.path.realpath(os.path.join(root, name))
    return path if os.path.commonpath([root, path]) == root and path != root else None


def begin(
    folder: str | os.PathLike,
    command: str,
    previous: dict | None,
    *,
    argv: Sequence[str] | None = None,
    keep: Iterable[str] = (),
    provenance_names: Sequence[str] = (),
) -> None:
    """Remove the previous run's own stale files (except `keep`), then mark the folder partial.

    Only files listed in `previous["files"]`, inside `folder`, are removed; a file someone else
    put there is never touched. Without a previous manifest, only the files of
    `provenance_names` that are jaxfinger provenance records are removed, so an interrupted run
    never leaves an older run's provenance beside its partial results.
    """
    folder = os.fspath(folder)
    keep = set(keep)
    files.barrier(f"jaxfinger.manifest.begin:{command}")  # every process has claimed the folder
    if not files.is_writer():
        return
    if previous is None:  # a result set from before manifests: only its provenance goes
        for name in provenance_names:
            path = os.path.join(folder, name)
            if os.path.isfile(path) and _is_jaxfinger_provenance(path):
                os.unlink(path)
    for name in (previous or {}).get("files", {}):
        if name in keep or name == MANIFEST:
            continue
        path = _inside(folder, name)
        if path is not None and os.path.isfile(path) and not os.path.islink(path):
            os.unlink(path)
    _write(folder, command, "partial", [], argv)


def finish(
    folder: str | os.PathLike,
    command: str,
    produced: Iterable[str],
    *,
    status: str = "complete",
    argv: Sequence[str] | None = None,
) -> dict:
    """Write the manifest: every file of `produced` (names relative to `folder`) that exists."""
    return _write(os.fspath(folder), command, status, produced, argv)


def _is_jaxfinger_provenance(path: str) -> bool:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return False
    env = data.get("environment") if isinstance(data, dict) else None
    return isinstance(env, dict) and "jaxfinger" in env


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write(folder: str, command: str, status: str, produced, argv) -> dict:
    entries = {}
    for name in dict.fromkeys(produced):
        path = os.path.join(folder, name)
        if name != MANIFEST and os.path.isfile(path):
            entries[name] = {"bytes": os.path.getsize(path), "sha256": _sha256(path)}
    data = {
        "format": FORMAT,
        "command": command,
        "status": status,
        "argv": None if argv is None else list(argv),
        "files": dict(sorted(entries.items())),
    }
    if files.in_distributed_run():
        from .processes import layout

        data["processes"] = layout()
    files.atomic_write_text(os.path.join(folder, MANIFEST), json.dumps(data, indent=2) + "\n")
    return data
