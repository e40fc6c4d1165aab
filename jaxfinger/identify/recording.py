"""A recording of one experiment on a finger: time, applied motor torque, measured angles.

    rec = jf.Recording(t, tau, q)                 # arrays (N,), (N, m), (N, n); SI units
    rec = jf.Recording(t, tau, q, theta=theta)    # with the motor angles, (N, m) rad
    rec.save("run.csv"); rec = jf.identify.load("run.csv")   # or ".npz"

Conventions (the issue's contract): `t` is uniform with step = the control period `dt` (s);
`tau[k]` is the motor torque (N m) applied over `[t_k, t_k+1)` (zero-order hold); `q[k]` (link
angles, rad), `theta[k]` (motor angles reflected to the joint, rad) and `qd[k]` (rad/s) are
sampled at `t_k`. For a flexible-joint `Plant` there is one motor per joint (`m = n`); for a
`TendonPlant` `tau` and `theta` have one column per tendon motor.

Files: CSV with a header row `t, tau_0..tau_{m-1}, q_0..q_{n-1}` and optionally
`theta_0..theta_{m-1}`, `qd_0..qd_{n-1}` (any column order, extra columns ignored), or `.npz` with
arrays of those names (`t`, `tau`, `q`, `theta`, `qd`). Every error is one line naming the file
and the field.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import re

import numpy as np

from ..io import files

__all__ = ["Recording", "load"]

#: Relative tolerance on the spread of the time steps of a "uniform" `t`.
UNIFORM_RTOL = 1e-6


def _matrix(name: str, value, n_samples: int | None, where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise ValueError(f"{where}{name} must have shape (N, n), got {np.shape(value)}")
    if n_samples is not None and arr.shape[0] != n_samples:
        raise ValueError(f"{where}{name} has {arr.shape[0]} samples, t has {n_samples}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{where}{name} has a non-finite value (first at sample {bad})")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """One experiment: `t` (N,) s, `tau` (N, m) N m, `q` (N, n) rad; `theta` (N, m) rad and
    `qd` (N, n) rad/s optional. Validated at construction (ValueError naming the field).

    Attributes:
      t: (N,) s, uniform sample times, N >= 3.
      tau: (N, m) N m, motor torque applied over `[t_k, t_k+1)`.
      q: (N, n) rad, measured link angles at `t_k`.
      theta: (N, m) rad or None, measured motor angles at `t_k`.
      qd: (N, n) rad/s or None, measured link velocities at `t_k` (used for the initial state).
      name: where it came from (a file name), for messages.
    """

    t: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    theta: np.ndarray | None = None
    qd: np.ndarray | None = None
    name: str = "recording"

    def __post_init__(self):
        where = f"{self.name}: " if self.name != "recording" else "Recording."
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.shape[0] < 3:
            raise ValueError(f"{where}t must have shape (N,) with N >= 3, got {np.shape(self.t)}")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"{where}t has a non-finite value")
        steps = np.diff(t)
        dt = float(np.mean(steps))
        if dt <= 0 or np.max(np.abs(steps - dt)) > UNIFORM_RTOL * dt:
            k = int(np.argmax(np.abs(steps - dt)))
            raise ValueError(
                f"{where}t must be uniform and increasing (step {steps[k]:.6g} s at sample {k}, "
                f"mean {dt:.6g} s)"
            )
        n = t.shape[0]
        set_ = object.__setattr__
        set_(self, "t", t)
        set_(self, "tau", _matrix("tau", self.tau, n, where))
        set_(self, "q", _matrix("q", self.q, n, where))
        if self.theta is not None:
            set_(self, "theta", _matrix("theta", self.theta, n, where))
            if self.theta.shape[1] != self.tau.shape[1]:
                raise ValueError(
                    f"{where}theta has {self.theta.shape[1]} columns, tau has {self.tau.shape[1]}"
                )
        if self.qd is not None:
            set_(self, "qd", _matrix("qd", self.qd, n, where))
            if self.qd.shape[1] != self.q.shape[1]:
                raise ValueError(
                    f"{where}qd has {self.qd.shape[1]} columns, q has {self.q.shape[1]}"
                )

    @property
    def dt(self) -> float:
        """The sample (control) period, s."""
        return float((self.t[-1] - self.t[0]) / (self.t.shape[0] - 1))

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])

    @property
    def n_motors(self) -> int:
        return int(self.tau.shape[1])

    def signals(self) -> dict[str, np.ndarray]:
        """The measured outputs the fit compares: `{"q": (N, n), "theta": (N, m)}` when recorded."""
        out = {"q": self.q}
        if self.theta is not None:
            out["theta"] = self.theta
        return out

    def segment(self, start: int, stop: int) -> Recording:
        """Samples `start:stop` as a recording of their own (time kept)."""
        cut = lambda a: None if a is None else a[start:stop]  # noqa: E731
        return Recording(
            self.t[start:stop], cut(self.tau), cut(self.q), cut(self.theta), cut(self.qd),
            f"{self.name}[{start}:{stop}]",
        )  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded arrays by name (`t`, `tau`, `q`, and `theta`, `qd` when recorded)."""
        out = {"t": self.t, "tau": self.tau, "q": self.q}
        for name in ("theta", "qd"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    def save(self, path: str | os.PathLike) -> None:
        """Write the recording atomically as CSV (`.csv`) or NumPy archive (`.npz`)."""
        path = os.fspath(path)
        arrays = self.arrays()
        if path.endswith(".npz"):
            files.atomic_savez(path, **arrays)
            return
        if not path.endswith(".csv"):
            raise ValueError(f"{path}: a recording is saved as .csv or .npz")
        header, columns = ["t"], [self.t[:, None]]
        for name in ("tau", "q", "theta", "qd"):
            if name in arrays:
                header += [f"{name}_{j}" for j in range(arrays[name].shape[1])]
                columns.append(arrays[name])
        buf = io.StringIO()
        np.savetxt(buf, np.hstack(columns), delimiter=",", fmt="%.17g")
        files.atomic_write_text(path, ",".join(header) + "\n" + buf.getvalue())


_COLUMN = re.compile(r"^(tau|q|theta|qd)_(\d+)$")


def _from_columns(path: str, header: list[str], data: np.ndarray) -> Recording:
    header = [h.strip() for h in header]
    if "t" not in header:
        raise ValueError(f"{path}: missing column t")
    groups: dict[str, dict[int, int]] = {}
    for col, name in enumerate(header):
        m = _COLUMN.match(name)
        if m:
            groups.setdefault(m.group(1), {})[int(m.group(2))] = col
    fields = {}
    for name in ("tau", "q", "theta", "qd"):
        cols = groups.get(name)
        if not cols:
            if name in ("tau", "q"):
                raise ValueError(f"{path}: missing column {name}_0")
            continue
        for j in range(max(cols) + 1):
            if j not in cols:
                raise ValueError(f"{path}: missing column {name}_{j}")
        fields[name] = data[:, [cols[j] for j in range(len(cols))]]
    return Recording(data[:, header.index("t")], name=os.path.basename(path), **fields)


def _load_csv(path: str) -> Recording:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise ValueError(f"{path}: needs a header row and at least 3 rows of samples")
    header, body = rows[0], rows[1:]
    data = np.full((len(body), len(header)), np.nan)
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise ValueError(f"{path}: row {i + 2} has {len(row)} values, the header {len(header)}")
        for j, cell in enumerate(row):
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise ValueError(
                    f"{path}: row {i + 2}, column {header[j].strip()}: not a number: {cell!r}"
                ) from None
    return _from_columns(path, header, data)


def _load_npz(path: str) -> Recording:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for name in ("t", "tau", "q"):
        if name not in arrays:
            raise ValueError(f"{path}: missing array {name}")
    fields = {k: arrays[k] for k in ("t", "tau", "q", "theta", "qd") if k in arrays}
    return Recording(name=os.path.basename(path), **fields)


def load(path: str | os.PathLike) -> Recording:
    """A recording from a `.csv` or `.npz` file (see the module docstring for the format).

    Raises:
      ValueError: one line naming the file and what is wrong (missing column, non-uniform `t`,
        a NaN, a ragged row, an unknown suffix).
      FileNotFoundError: no such file.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such recording")
    if path.endswith(".npz"):
        return _load_npz(path)
    if path.endswith(".csv"):
        return _load_csv(path)
    raise ValueError(f"{path}: a recording is a .csv or .npz file")
