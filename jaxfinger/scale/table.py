"""`SweepResult`: the tidy table of a sweep, one row per (controller, point), and its files.

res["mse"], res.grid("mse", controller="ndo_pid"), res.to_csv(path), res.save_npz(path)
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..io import files, provenance

__all__ = ["SweepResult", "build_columns"]


@dataclasses.dataclass(frozen=True, eq=False)
class SweepResult:
    """A tidy table: one row per (controller, point); `res[column]` is a (rows,) array.

    Columns: `controller`, one per axis (swept values as asked; `config.substeps` 0 = auto),
    each metric, `diverged`, `t_diverged` (s, inf if not), `substeps` (used), `status`
    ("ok", "diverged" or "unstable") and `stable_substeps` (for an unstable point the
    smallest stable count, else 0). An unstable point's metrics are NaN.
    """

    columns: dict
    axes: tuple
    metrics: tuple
    controllers: tuple
    sample: str
    provenance: dict
    n_programs: int
    out: str | None = None

    def __len__(self) -> int:
        return len(self.columns["controller"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def grid(self, metric: str, controller: str | None = None) -> np.ndarray:
        """A column of one controller reshaped to the grid, `(len(axis0), len(axis1), ...)`."""
        if self.sample != "grid":
            raise ValueError("grid() needs sample='grid'")
        controller = self.controllers[0] if controller is None else controller
        rows = self.columns["controller"] == controller
        return self.columns[metric][rows].reshape([len(a.values) for a in self.axes])

    def to_csv(self, path) -> str:
        """Write the table as CSV (full float precision, `inf` / `nan` spelled out), atomically."""
        names = list(self.columns)
        lines = [",".join(names)]
        for i in range(len(self)):
            lines.append(",".join(_cell(self.columns[n][i]) for n in names))
        files.atomic_write_text(path, "\n".join(lines) + "\n")
        return os.fspath(path)

    def save_npz(self, path) -> str:
        """Write every column and the provenance (JSON string) to an `.npz`, atomically."""
        arrays = {k: _plain(v) for k, v in self.columns.items()}
        files.atomic_savez(path, **arrays, provenance=provenance.dumps(self.provenance))
        return os.fspath(path)


def _cell(value) -> str:
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))  # shortest round trip: 0.0005, inf, nan
    return str(value)


def _plain(column: np.ndarray) -> np.ndarray:
    return column.astype(str) if column.dtype == object else column


def build_columns(axes, pts, ctrls, n_points, values, diverged, t_div, substeps, stable) -> dict:
    """The table's columns (rows: controller slowest, then the points in order).

    `values`, `diverged`, `t_div` are per row; `substeps`, `stable` per point.
    """
    c = len(ctrls)
    names = np.asarray([x.name for x in ctrls], dtype=object)
    columns = {"controller": np.repeat(names, n_points)}
    for a in axes:
        col = np.asarray(pts[a.name])
        if a.static and a.field == "substeps":
            col = np.asarray([0 if v is None else int(v) for v in col], dtype=np.int64)
        columns[a.name] = np.tile(col, c)
    unstable = np.tile(np.asarray(stable) > 0, c)
    status = np.where(diverged, "diverged", "ok").astype(object)
    status[unstable] = "unstable"
    columns.update(values)
    columns.update(
        diverged=diverged,
        t_diverged=np.where(diverged, t_div, np.where(unstable, np.nan, np.inf)),
        substeps=np.tile(np.asarray(substeps, dtype=np.int64), c),
        status=status,
        stable_substeps=np.tile(np.asarray(stable, dtype=np.int64), c),
    )
    return columns
