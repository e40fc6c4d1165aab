"""NA-SMC: RBF neural-network adaptive sliding mode control (no observer).

Liu's textbook RBF adaptive SMC, per joint, `e = q_r - q`, `s = c e + e'`. Writing the plant as
`q'' = tau / Jbar + f` with the unknown `f = -d / Jbar`, an RBF network `f_hat = W . h(x)`,
`x = (e, e')`, approximates `f`:

    h_j   = exp(-|x - c_j|^2 / (2 b^2)),   c_j = spread * (-1, -0.5, 0, 0.5, 1)_j (both inputs)
    tau   = sat( Jbar (q_r'' + c e' - f_hat + eta sgn_phi(s)) )
    W'    = -(1 / gamma1) s h      ("divide", the textbook's Lyapunov design, our default)
    W'    = -gamma1 s h            ("multiply", the other reading of the paper's gamma1)

With `V = s^2/2 + (gamma1/2) |W* - W|^2` the divide form cancels the weight error term and
gives `V' = -eta |s| - s eps_approx`. Paper (Table 1): `c = 15`, `gamma1 = 0.05`, `eta = 0.1`.
Textbook: 5 nodes, centre spread 0.1, width b = 5, W(0) = 0. The weights integrate by forward
Euler at the control period. `d_hat` reported for this law is the network's `-Jbar f_hat`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._math import smooth_sign
from .base import (
    NONNEGATIVE,
    POSITIVE,
    Controller,
    ControlOutput,
    Nominal,
    Observation,
    SearchRange,
    saturate,
    tracking_error,
)

N_NODES = 5
_NODE_PATTERN = (-1.0, -0.5, 0.0, 0.5, 1.0)


class NASMCGains(NamedTuple):
    c: jax.Array | float = 15.0  # 1/s, surface slope (Table 1)
    gamma1: jax.Array | float = 0.05  # adaptation constant (Table 1)
    eta: jax.Array | float = 0.1  # rad/s^2, switching gain (Table 1)
    phi: jax.Array | float = 0.0  # switching boundary layer (0: sign, as in the textbook)
    width: jax.Array | float = 5.0  # RBF width b (textbook)
    spread: jax.Array | float = 0.1  # RBF centre spread (textbook)


class NASMCState(NamedTuple):
    weights: jax.Array  # (n, N_NODES) rad/s^2, RBF output weights


BOUNDS = {
    "c": POSITIVE,
    "gamma1": POSITIVE,
    "eta": NONNEGATIVE,
    "phi": NONNEGATIVE,
    "width": POSITIVE,
    "spread": NONNEGATIVE,
}

# Widened (issue 14): in the former [1, 100] x [1e-3, 10] x [0.01, 100] box the robust-tuned
# optima sat on faces (gamma1 1.01e-3-1.02e-3; c 99.65, eta 99.7); in a box 10-100x wider they
# are interior, c 70-102, gamma1 1.8e-4-2.1e-4, eta 152-175, held-out cost 3-9x lower (20 x 20
# PSO, 8 seeds, 2 s). Ceilings: c dt = 1 at 1e3 (the control rate); gamma1 >= 1e-5 keeps the
# weight step per control period dt / gamma1 <= 100 (unit s h); eta 1e3 rad/s^2 times Jbar
# (3.68e-4 kg m^2) is 0.37 N m of switching torque, 40 % of the 0.9 N m torque limit.
SEARCH_SPACE = {
    "c": SearchRange(1.0, 1e3, log=True),
    "gamma1": SearchRange(1e-5, 10.0, log=True),
    "eta": SearchRange(0.01, 1e3, log=True),
}


def _per_node(gain):
    """A gain `()` or `(n,)` as `(1,)` or `(n, 1)`: broadcast against `(n, N_NODES)` arrays."""
    return jnp.expand_dims(jnp.asarray(gain), -1)


def features(gains: NASMCGains, e, ed):
    """RBF activations `h`, (n, N_NODES), for per-joint inputs `(e, e')`; `spread`, `width`
    scalars or one per joint."""
    centres = _per_node(gains.spread) * jnp.asarray(_NODE_PATTERN, dtype=jnp.result_type(e))
    dist2 = (e[:, None] - centres) ** 2 + (ed[:, None] - centres) ** 2
    return jnp.exp(-dist2 / (2.0 * _per_node(gains.width) ** 2))


def make(adaptation: str = "divide") -> Controller:
    if adaptation not in ("divide", "multiply"):
        raise ValueError(f"adaptation must be 'divide' or 'multiply', got {adaptation!r}")

    def init(gains, nominal: Nominal, obs: Observation):
        del gains, nominal
        return NASMCState(jnp.zeros(obs.q.shape + (N_NODES,), dtype=obs.q.dtype))

    def step(gains: NASMCGains, nominal: Nominal, state: NASMCState, obs: Observation):
        e, ed = tracking_error(obs)
        s = gains.c * e + ed
        h = features(gains, e, ed)
        f_hat = jnp.sum(state.weights * h, axis=-1)
        switching = gains.eta * smooth_sign(s, gains.phi)
        tau = nominal.jbar * (obs.qdd_ref + gains.c * ed - f_hat + switching)
        tau = saturate(tau, nominal)
        rate = 1.0 / gains.gamma1 if adaptation == "divide" else gains.gamma1
        weights = state.weights - nominal.dt * _per_node(rate) * s[:, None] * h
        return ControlOutput(tau, -nominal.jbar * f_hat, s), NASMCState(weights)

    return Controller(
        name="na_smc" if adaptation == "divide" else "na_smc_multiply",
        init=init,
        step=step,
        default_gains=NASMCGains(),
        bounds=BOUNDS,
        search_space=SEARCH_SPACE,
        description=f"RBF neural adaptive SMC (adaptation rate {adaptation}s gamma1)",
    )
