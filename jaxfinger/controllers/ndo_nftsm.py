"""NDO-NFTSM: nonsingular fast terminal sliding mode control with disturbance observer.

Corrected laws (docs/paper_corrections.md sec. 1; paper eqs. 16-21), per joint, `e = q_r - q`:

    s    = e + beta sig(e')^gamma,                    1 < gamma < 2             (16)
    u_eq = Jbar (q_r'' + sig(e')^(2-gamma) / (beta gamma)) + d_hat              (18, corrected)
    u_ct = Jbar (k1 s + k2 |s|^p sgn_phi(s)),         0 < p < 1                 (20)
    tau  = sat(u_eq + u_ct)

`sgn_phi(s) = sign(s)` for `phi = 0` (the paper's `sig(s)^p`, the default) and
`tanh(s / phi)` for a boundary layer `phi > 0`. Closed loop with `d_tilde = d - d_hat`:
`s' = beta gamma |e'|^(gamma-1) (-k1 s - k2 sig(s)^p + d_tilde / Jbar)`.

`surface="tanh"` is the paper's literal eq. (16), `s = e + beta |e'|^gamma tanh(e')`, with the
equivalent control the paper derives (eqs. 17-18, i.e. the one of the `sig` surface): `s' = 0`
is then not exactly enforced on that surface, and an exact one would contain `|e'|^(1-gamma)`,
unbounded at `e' = 0` (docs/paper_corrections.md sec. 1).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._math import safe_abs_pow, safe_abs_pow_pair, smooth_sign
from .base import NONNEGATIVE, POSITIVE, Bound, Controller, Observation, SearchRange, tracking_error
from .ndo import ndo_controller


class NFTSMGains(NamedTuple):
    """Paper Table 1 (NDO-NFTSM row) unless noted."""

    beta: jax.Array | float = 0.01  # s^gamma/rad^(gamma-1), surface weight
    gamma: jax.Array | float = 1.5  # surface exponent, 1 < gamma < 2
    p: jax.Array | float = 0.1  # reaching exponent, 0 < p < 1
    k1: jax.Array | float = 15.0  # 1/s, linear reaching gain
    k2: jax.Array | float = 400.0  # terminal reaching gain
    K: jax.Array | float = 40.205  # 1/s, observer gain
    phi: jax.Array | float = 0.0  # boundary layer of the reaching term (0: exact sign; ours)


BOUNDS = {
    "beta": POSITIVE,
    "gamma": Bound(1.0, 2.0, lower_open=True, upper_open=True),
    "p": Bound(0.0, 1.0, lower_open=True, upper_open=True),
    "k1": NONNEGATIVE,
    "k2": NONNEGATIVE,
    "K": POSITIVE,
    "phi": NONNEGATIVE,
}

# The paper tunes beta, k1 and K (Sec. 4). Ranges: ASSUMPTION, a decade or more around Table 1.
# k1 widened from [1, 100] (issue 14): in [1, 1e4] robust tuning puts k1 at 471-9,019 (held-out
# cost 3-16 % lower; 20 x 20 PSO, 8 seeds, 2 s). Ceiling 1e3 = 1/dt: beyond it the discrete
# linear reaching step k1 dt overshoots s = 0 every control period. The paper's reproduction
# keeps [1, 100] (jaxfinger/paper/pso.py passes it).
SEARCH_SPACE = {
    "beta": SearchRange(1e-3, 1.0, log=True),
    "k1": SearchRange(1.0, 1e3, log=True),
    "K": SearchRange(5.0, 500.0, log=True),
}


def sliding_surface(gains: NFTSMGains, e, ed, kind: str = "sig"):
    """Sliding variable `s`, (n,): eq. (16) in the standard (`sig`) or paper (`tanh`) form."""
    return _surface(gains, e, ed, safe_abs_pow(ed, gains.gamma), kind)


def _surface(gains: NFTSMGains, e, ed, abs_ed_gamma, kind: str):
    """`s = e + beta |e'|^gamma sign(e')` (`sig`) or `... tanh(e')` (`tanh`), given `|e'|^gamma`."""
    switch = jnp.tanh(ed) if kind == "tanh" else jnp.sign(ed)
    return e + gains.beta * abs_ed_gamma * switch


def control_law(gains: NFTSMGains, jbar, obs: Observation, d_hat, kind: str = "sig"):
    """Unsaturated `tau = u_eq + u_ct` (N m, (n,)) and `s`, for a given estimate `d_hat`."""
    e, ed = tracking_error(obs)
    # |e'|^gamma (surface) and |e'|^(2-gamma) (u_eq) from one log|e'|: the hot path of swarms.
    pow_g, pow_2g = safe_abs_pow_pair(ed, gains.gamma, 2.0 - gains.gamma)
    s = _surface(gains, e, ed, pow_g, kind)
    u_eq = jbar * (obs.qdd_ref + pow_2g * jnp.sign(ed) / (gains.beta * gains.gamma)) + d_hat
    reaching = gains.k1 * s + gains.k2 * safe_abs_pow(s, gains.p) * smooth_sign(s, gains.phi)
    return u_eq + jbar * reaching, s


def make(surface: str = "sig") -> Controller:
    if surface not in ("sig", "tanh"):
        raise ValueError(f"surface must be 'sig' or 'tanh', got {surface!r}")

    def law(gains, jbar, obs, d_hat):
        return control_law(gains, jbar, obs, d_hat, surface)

    return ndo_controller(
        law,
        name="ndo_nftsm" if surface == "sig" else "ndo_nftsm_tanh",
        default_gains=NFTSMGains(),
        bounds=BOUNDS,
        search_space=SEARCH_SPACE,
        description=f"NDO + nonsingular fast terminal SMC ({surface} surface)",
    )
