"""Levenberg–Marquardt on a residual vector with exact (autodiff) Jacobians, within boxes.

Minimises `0.5 |r(z)|^2`. Each iteration solves the damped Gauss–Newton step

    (J^T J + lambda D) dz = -J^T r,      D = diag(J^T J) (Marquardt's scaling, kept monotone),

projects `z + dz` onto the box, and accepts it when the actual reduction of the cost is a
positive share `rho` of the one the linear model predicted; `lambda` then shrinks by
`max(shrink, 1 - (2 rho - 1)^3)`, else it grows by `nu` (2, doubling on each refusal): Nielsen's
trust-region update (H. B. Nielsen, "Damping parameter in Marquardt's method", IMM-REP-1999-05;
Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems", 2004, sec. 3.2).

Why our own: the residual and its Jacobian are the expensive part (one jitted rollout and one
`jax.jacfwd` of it), and the solver's linear algebra is on `p <= ~100` unknowns, so a 60-line host
loop over two compiled functions costs nothing measurable, prints progress, and adds no
dependency. optimistix's `LevenbergMarquardt` is not installed (not a dependency today) and would
put the loop inside `jit` (no progress lines, one more library to pin); box constraints would
still be ours.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = ["Options", "Solution", "solve"]


class Options(NamedTuple):
    """Stopping rules and the start of the damping.

    Attributes:
      max_iterations: most LM iterations (each one Jacobian when its step is accepted).
      ftol: stop when an accepted step lowers the cost by less than `ftol` of it.
      xtol: stop when a step is below `xtol (|z| + xtol)`.
      gtol: stop when every column of J is this close to orthogonal to r (cosine).
      lambda0: initial damping, relative to `diag(J^T J)`.
      shrink: the least factor by which an accepted step shrinks the damping (Nielsen: 1/3).
        The defaults (small start, fast shrink) measured on `finger3`'s 12 parameters: 7
        iterations where `lambda0=1e-3`, `shrink=1/3` took 39 (the damping then dominated
        the weakly determined directions for dozens of iterations).
    """

    max_iterations: int = 50
    ftol: float = 1e-10
    xtol: float = 1e-10
    gtol: float = 1e-10
    lambda0: float = 1e-5
    shrink: float = 0.1


class Solution(NamedTuple):
    z: np.ndarray  # (p,) the solution
    residual: np.ndarray  # (M,) r(z)
    jacobian: np.ndarray  # (M, p) J(z)
    cost: float  # 0.5 |r|^2
    iterations: int  # iterations run (accepted or not)
    converged: bool
    message: str
    history: list  # cost after each accepted step


def solve(
    jac: Callable,
    res: Callable,
    z0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    options: Options | None = None,
    progress: Callable | None = None,
) -> Solution:
    """Minimise `0.5 |res(z)|^2` within `[lower, upper]` from `z0`.

    Args:
      jac: `z -> (J (M, p), r (M,))`.
      res: `z -> r (M,)`.
      z0: (p,) start (projected onto the box).
      lower, upper: (p,) boxes (-inf/inf: none).
      options: stopping rules (default `Options()`).
      progress: called as `progress(iteration, cost, lambda)` after each iteration.
    """
    options = Options() if options is None else options
    z = np.clip(np.asarray(z0, float), lower, upper)
    J, r = (np.asarray(a, float) for a in jac(z))
    if not np.all(np.isfinite(r)) or not np.all(np.isfinite(J)):
        raise ValueError("the response at the start is not finite (start or substeps wrong)")
    cost = 0.5 * float(r @ r)
    history = [cost]
    lam, nu = options.lambda0, 2.0
    d = np.maximum(np.einsum("ij,ij->j", J, J), 1e-300)
    converged, message, it = False, "maximum number of iterations reached", 0
    for it in range(1, options.max_iterations + 1):
        A, g = J.T @ J, J.T @ r
        # Marquardt's scaling, kept monotone, floored so that a column of zeros (a parameter
        # with no effect) gets a damped zero step rather than an unbounded one.
        d = np.maximum(d, np.diag(A))
        d = np.maximum(d, 1e-12 * np.max(d, initial=0.0))
        cosine = np.abs(g) / (
            np.sqrt(np.maximum(np.diag(A), 1e-300)) * max(np.sqrt(2 * cost), 1e-300)
        )
        if np.max(cosine, initial=0.0) <= options.gtol:
            converged, message = True, "gradient orthogonal to the residual (gtol)"
            break
        try:
            dz = -np.linalg.solve(A + lam * np.diag(d), g)
        except np.linalg.LinAlgError:
            lam, nu = lam * nu, nu * 2
            continue
        z_new = np.clip(z + dz, lower, upper)
        step = z_new - z
        r_new = np.asarray(res(z_new), float)
        with np.errstate(over="ignore"):
            cost_new = 0.5 * float(r_new @ r_new) if np.all(np.isfinite(r_new)) else np.inf
        predicted = -(g @ step + 0.5 * step @ A @ step)
        rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
        if rho > 1e-4:
            small_step = np.linalg.norm(step) <= options.xtol * (np.linalg.norm(z) + options.xtol)
            small_gain = cost - cost_new <= options.ftol * cost
            z, cost = z_new, cost_new
            J, r = (np.asarray(a, float) for a in jac(z))
            history.append(cost)
            lam *= max(options.shrink, 1 - (2 * rho - 1) ** 3)
            nu = 2.0
            if progress is not None:
                progress(it, cost, lam)
            if small_gain or small_step:
                converged = True
                message = "cost no longer decreasing (ftol)" if small_gain else "step small (xtol)"
                break
        else:
            lam, nu = lam * nu, nu * 2
            if progress is not None:
                progress(it, cost, lam)
            if lam > 1e16:
                converged, message = True, "no step lowers the cost (damping exhausted)"
                break
    return Solution(z, r, J, cost, it, converged, message, history)
