"""NDO-ERLSMC: linear sliding surface, exponential reaching law, disturbance observer.

Per joint, `e = q_r - q` (Liu, "Sliding Mode Control Design and MATLAB Simulation", 4th ed.):

    s = c e + e',     reaching law  s' = -k s - eps sat(s / delta),
    tau = sat( Jbar (q_r'' + c e' + k s + eps sat(s / delta)) + d_hat ).

From `Jbar q'' + d = tau`: `s' = c e' + q_r'' - (tau - d)/Jbar = -k s - eps sat(s/delta)
+ d_tilde/Jbar`. The paper gives only `c = 15`, `K = 40.205` (Table 1); `k = 10`, `eps = 5` and
the boundary layer `delta = 0.05` are the textbook's.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from .._math import sat
from .base import NONNEGATIVE, POSITIVE, Controller, Observation, SearchRange, tracking_error
from .ndo import ndo_controller


class ERLSMCGains(NamedTuple):
    c: jax.Array | float = 15.0  # 1/s, surface slope (Table 1)
    k: jax.Array | float = 10.0  # 1/s, exponential reaching gain (textbook)
    eps: jax.Array | float = 5.0  # rad/s^2, constant reaching gain (textbook)
    delta: jax.Array | float = 0.05  # rad/s, boundary layer (textbook)
    K: jax.Array | float = 40.205  # 1/s, observer gain (Table 1)


BOUNDS = {"c": POSITIVE, "k": NONNEGATIVE, "eps": NONNEGATIVE, "delta": POSITIVE, "K": POSITIVE}

# Analogue of the paper's (beta, k1, K): surface, linear reaching gain, observer.
# c, k widened from [1, 100] (issue 14): robust-tuned optima sat at 87-100 (c, k >= 99.6 in
# single-seed tuning); in [1, 1e4] they are c 100-122, k 91-117 (20 x 20 PSO, 8 seeds, 2 s).
# Ceiling 1e3 = 1/dt: the rates c, k of the surface and reaching law reach the control rate
# (c dt = 1), far above the 226 rad/s tendon resonance the rigid model ignores.
SEARCH_SPACE = {
    "c": SearchRange(1.0, 1e3, log=True),
    "k": SearchRange(1.0, 1e3, log=True),
    "K": SearchRange(5.0, 500.0, log=True),
}


def control_law(gains: ERLSMCGains, jbar, obs: Observation, d_hat):
    """Unsaturated torque (N m, (n,)) and `s`."""
    e, ed = tracking_error(obs)
    s = gains.c * e + ed
    reach = gains.k * s + gains.eps * sat(s / gains.delta)
    return jbar * (obs.qdd_ref + gains.c * ed + reach) + d_hat, s


def make() -> Controller:
    return ndo_controller(
        control_law,
        name="ndo_erlsmc",
        default_gains=ERLSMCGains(),
        bounds=BOUNDS,
        search_space=SEARCH_SPACE,
        description="NDO + exponential-reaching-law SMC",
    )
