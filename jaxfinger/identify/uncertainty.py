"""Uncertainty of a least-squares fit: the Gauss–Newton covariance, and what it cannot resolve.

At the solution `z*` with residuals `r` (M,) and Jacobian `J` (M, p):

    sigma^2 = |r|^2 / (M - p)                      residual variance (noise estimate)
    Cov(z)  = sigma^2 (J^T J)^-1                   (Gauss–Newton / Cramér–Rao for white noise)

computed from the SVD of `J` with unit-norm columns (so the condition number does not depend on
the units). A direction whose singular value is below `rcond` times the largest is not
identifiable from this experiment: the parameters carrying it (`|v| > 0.3` in that singular
vector) are named in a `RuntimeWarning` and get an infinite standard error. Log-parametrised
values get standard errors by the delta method, `std(value) = value std(log value)`, and 95 %
intervals `exp(z +- 1.96 std(z))` (positive, asymmetric); signed ones `value +- 1.96 std`.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

__all__ = [
    "Covariance",
    "Z95",
    "correlation",
    "covariance",
    "noise_level",
    "rms_per_signal",
    "warn_unidentifiable",
]

#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.959963984540054


class Covariance(NamedTuple):
    cov: np.ndarray  # (p, p) covariance of z (inf on the diagonal where not identifiable)
    std: np.ndarray  # (p,) standard errors of z
    sigma2: float  # residual variance
    condition: float  # condition number of the column-scaled J
    rank: int
    unidentifiable: tuple  # indices of z that are not identifiable


def covariance(J: np.ndarray, r: np.ndarray, rcond: float = 1e-9) -> Covariance:
    """The Gauss–Newton covariance of the unknowns (see the module docstring)."""
    m, p = J.shape
    sigma2 = float(r @ r) / max(m - p, 1)
    norms = np.linalg.norm(J, axis=0)
    dead = norms <= 1e-300
    scaled = J / np.where(dead, 1.0, norms)
    scaled[:, dead] = 0.0
    _, s, vt = np.linalg.svd(scaled, full_matrices=False)
    smax = s[0] if s.size else 0.0
    keep = s > rcond * smax
    rank = int(np.sum(keep))
    bad = set(np.flatnonzero(dead).tolist())
    for i in np.flatnonzero(~keep):
        bad |= set(np.flatnonzero(np.abs(vt[i]) > 0.3).tolist())
    inv_s2 = np.where(keep, 1.0 / np.where(keep, s, 1.0) ** 2, 0.0)
    cov_scaled = (vt.T * inv_s2) @ vt  # pseudo-inverse of scaled^T scaled
    scale = np.where(dead, 1.0, 1.0 / np.where(dead, 1.0, norms))
    cov = sigma2 * cov_scaled * np.outer(scale, scale)
    for i in bad:
        cov[i, :] = cov[:, i] = np.nan
        cov[i, i] = np.inf
    std = np.sqrt(np.diag(cov))
    cond = float(smax / s[-1]) if s.size and s[-1] > 0 else float("inf")
    return Covariance(cov, std, sigma2, cond, rank, tuple(sorted(bad)))


def correlation(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix of a covariance (NaN rows/columns where a variance is not finite)."""
    std = np.sqrt(np.diag(cov))
    ok = np.isfinite(std) & (std > 0)
    safe = np.where(ok, std, 1.0)
    corr = cov / np.outer(safe, safe)
    corr[~ok, :] = np.nan
    corr[:, ~ok] = np.nan
    return corr


def warn_unidentifiable(labels: list[str], indices, condition: float) -> None:
    """A RuntimeWarning naming the parameters that this experiment cannot identify."""
    names = [labels[i] for i in indices if i < len(labels)]
    if names:
        warnings.warn(
            f"not identifiable from these recordings: {', '.join(names)} (condition number of "
            f"the scaled Jacobian {condition:.3g}); fix them or excite them",
            RuntimeWarning,
            stacklevel=3,
        )


def noise_level(signal: np.ndarray) -> float:
    """The white measurement noise of a smooth sampled signal (N, k), from its second differences.

    For `y = s + e`, `e` white with variance `s^2`, the second difference of `e` has variance
    `6 s^2`, and that of a signal sampled far above its bandwidth is negligible: `std = sqrt(
    mean(diff2^2) / 6)`.
    """
    d2 = np.diff(np.asarray(signal, float), n=2, axis=0)
    return float(np.sqrt(np.mean(d2**2) / 6.0)) if d2.size else float("nan")


def rms_per_signal(residual: np.ndarray, recordings) -> dict:
    """`{"q": rms, "theta": rms}` (rad) of a stacked residual vector, per measured signal."""
    parts: dict[str, list] = {}
    i = 0
    for rec in recordings:
        for sig, arr in rec.signals().items():
            parts.setdefault(sig, []).append(residual[i : i + arr.size])
            i += arr.size
    return {k: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in parts.items()}
