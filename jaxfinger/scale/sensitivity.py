"""`jf.sensitivity`: d metric / d parameter for every float data field of plant and scenario.

    rep = jf.sensitivity("ndo_pid", objective="ise", config=jf.SimConfig(t_final=2.0))
    print(rep.table())                  # autodiff, central and wide differences, verdict
    jf.plotting.maps.tornado_figure(rep)

Three estimates per parameter `p` (every element of every float leaf; the noise key is not a
parameter), all of the pure cost `J = make_cost(controller, config, objective)`:

- `autodiff`: `dJ/dp` by reverse mode through the cost scan (one gradient for all parameters).
- `central`: `(J(p + h) - J(p - h)) / 2h` with `h = rel_step * s` (`s = |p|`, or 1 when `p = 0`).
- `smoothed`: the same secant over a wide step `h = smooth * s` (default +-5 %): the slope of `J`
  averaged over that range, blind to the fine-scale roughness of a chattering (sign-based) law.

Verdict, in elasticity units (`s / J * dJ/dp`, agreement within `rtol` relative plus `atol`):

- autodiff agrees with the central difference: "autodiff", trusted (the cost is smooth at this
  point); flagged `local` when the wide secant differs (the slope changes within +-5 %).
- else the central and wide differences agree: "central", trusted (smooth at the difference
  scales; autodiff sees a kink or a chattering switch).
- else "smoothed", not trusted: the cost is rough at every scale tried, and only the wide
  secant (an average slope) means anything.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_mod
from ..controllers.base import Controller
from ..dynamics import plants as plants_mod
from ..sim import scenarios as scenarios_mod
from ..sim.config import SimConfig
from ..sim.cost import make_cost
from ..sim.gradients import value_and_grad
from ..sim.loop import as_dtype
from ..sim.objective import Objective

__all__ = ["SensitivityReport", "sensitivity"]


@dataclasses.dataclass(frozen=True)
class SensitivityReport:
    """Per parameter (arrays of length P): the estimates of `dJ/dp` and the verdict.

    Rows are sorted by `|s / J * dJ/dp|` in `table()`; `s = |p|` (1 where p = 0).
    """

    names: tuple  # "plant.tendon_stiffness", "scenario.disturbance.noise_std", "plant.mass[1]"
    value: np.ndarray  # p at the evaluation point
    scale: np.ndarray  # s = |p|, or 1 where p = 0
    autodiff: np.ndarray  # dJ/dp by reverse mode
    central: np.ndarray  # central difference, step rel_step * s
    smoothed: np.ndarray  # central difference, step smooth * s
    method: tuple  # "autodiff", "central" or "smoothed": the estimate to use
    trusted: np.ndarray  # bool: two estimates agree
    local: np.ndarray  # bool: autodiff and central agree, the wide secant does not
    metric: str
    controller: str
    cost: float  # J at the point
    smooth: float = 0.05  # relative step of the wide secant

    @property
    def derivative(self) -> np.ndarray:
        """The estimate the verdict picked, dJ/dp."""
        pick = {"autodiff": self.autodiff, "central": self.central, "smoothed": self.smoothed}
        return np.asarray([pick[m][i] for i, m in enumerate(self.method)])

    @property
    def elasticity(self) -> np.ndarray:
        """`p / J * dJ/dp`: % change of J per 1 % of p (NaN where p = 0: undefined)."""
        with np.errstate(invalid="ignore"):
            return np.where(self.value != 0, self.value / self.cost * self.derivative, np.nan)

    def verdict(self, i: int) -> str:
        """The verdict on parameter `i` in words."""
        if not self.trusted[i]:
            return "smoothed (rough at every step: not trusted)"
        if self.local[i]:
            return f"{self.method[i]} (local: the +-{self.smooth:g} secant differs)"
        return self.method[i]

    def table(self) -> str:
        """A plain-text table, largest elasticity first."""
        normalised = np.abs(self.scale / self.cost * self.derivative)
        order = np.argsort(-normalised)
        width = max(len(n) for n in self.names)
        lines = [
            f"d {self.metric} / d p for {self.controller} (J = {self.cost:.6g})",
            f"{'parameter':<{width}}  {'value':>11}  {'autodiff':>11}  {'central':>11}  "
            f"{'smoothed':>11}  {'elasticity':>10}  verdict",
        ]
        for i in order:
            verdict = self.verdict(i)
            lines.append(
                f"{self.names[i]:<{width}}  {self.value[i]:>11.4g}  {self.autodiff[i]:>11.4g}  "
                f"{self.central[i]:>11.4g}  {self.smoothed[i]:>11.4g}  "
                f"{self.elasticity[i]:>10.3g}  {verdict}"
            )
        return "\n".join(lines)


def _names(tree) -> list[str]:
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        name = ".".join(str(getattr(k, "name", k)) for k in path)
        size = int(np.size(leaf))
        out += [name] if size == 1 else [f"{name}[{j}]" for j in range(size)]
    return out


def _unravel(theta, layout):
    """The `(plant, scenario)` pytree from the flat vector `theta`; `layout` is static."""
    treedef, shapes = layout
    sizes = np.cumsum([int(np.prod(s)) for s in shapes])[:-1]
    leaves = [x.reshape(s) for x, s in zip(jnp.split(theta, sizes), shapes, strict=True)]
    return jax.tree_util.tree_unflatten(treedef, leaves)


@functools.cache
def _programs(controller, config, objective):
    """Jitted `(J, dJ/dtheta)` and the batched `J` over rows of theta (compiled once)."""
    cost = make_cost(controller, config, objective)

    def value(theta, layout, key, gains):
        plant, scen = _unravel(theta, layout)
        return cost(gains, plant, scen._replace(key=key))

    # Forward mode for up to FORWARD_MAX_LANES data fields (reverse mode beyond): see sim/gradients.
    grad = jax.jit(value_and_grad(value), static_argnums=1)
    batch = jax.jit(jax.vmap(value, (0, None, None, None)), static_argnums=1)
    return grad, batch


def _agree(a, b, scale, cost, rtol, atol):
    ea, eb = a * scale / cost, b * scale / cost
    return np.abs(ea - eb) <= rtol * np.maximum(np.abs(ea), np.abs(eb)) + atol


def sensitivity(
    controller: str | Controller,
    gains=None,
    *,
    plant=None,
    scenario=None,
    config: SimConfig | None = None,
    objective: Objective | str = "ise",
    rel_step: float = 1e-4,
    smooth: float = 0.05,
    rtol: float = 0.05,
    atol: float = 1e-6,
) -> SensitivityReport:
    """Sensitivities of `objective` to every float data field of `plant` and `scenario`.

    Args:
      controller: name or `Controller`; `gains` its gains (default: its defaults).
      plant, scenario: the point (default `finger()`, `nominal()`).
      config: the `SimConfig` (default `SimConfig(t_final=2.0)`), resolved against `plant`.
      objective: an `Objective` or kind (default "ise", smooth in the state).
      rel_step, smooth: relative steps of the central and the wide ("smoothed") difference.
      rtol, atol: agreement tolerance in elasticity units (see the module docstring).

    Run in float64 (`jax_enable_x64`): float32 central differences are mostly rounding.
    """
    if not (0 < rel_step < smooth < 1):
        raise ValueError(f"need 0 < rel_step < smooth < 1, got {rel_step}, {smooth}")
    ctrl = controllers_mod.get(controller) if isinstance(controller, str) else controller
    gains = ctrl.default_gains if gains is None else gains
    gains = ctrl.validate(ctrl.gains(**gains._asdict()) if hasattr(gains, "_asdict") else gains)
    plant = plants_mod.finger() if plant is None else plant
    scenario = scenarios_mod.nominal() if scenario is None else scenario
    key = jax.random.PRNGKey(0) if scenario.key is None else scenario.key
    config = (SimConfig(t_final=2.0) if config is None else config).resolve(plant)
    scenarios_mod.check(scenario, config.dt)
    objective = Objective(objective) if isinstance(objective, str) else objective
    dtype = jnp.result_type(plant.jbar)
    data = (as_dtype(plant, dtype), as_dtype(scenario._replace(key=None), dtype))
    leaves, treedef = jax.tree_util.tree_flatten(data)
    layout = (treedef, tuple(tuple(np.shape(x)) for x in leaves))
    theta0 = jnp.concatenate([jnp.ravel(x) for x in leaves])
    names = ["plant." + n for n in _names(data[0])] + ["scenario." + n for n in _names(data[1])]
    grad, batch = _programs(ctrl, config, objective)
    cost, g_ad = grad(theta0, layout, key, gains)
    p = np.asarray(theta0, dtype=float)
    scale = np.where(p != 0, np.abs(p), 1.0)
    eye = np.eye(p.size)
    rows = [p + s * eye * (f * scale)[:, None] for f in (rel_step, smooth) for s in (1, -1)]
    values = np.asarray(batch(jnp.asarray(np.concatenate(rows), dtype), layout, key, gains))
    up, down, wide_up, wide_down = np.split(values, 4)
    central = (up - down) / (2 * rel_step * scale)
    smoothed = (wide_up - wide_down) / (2 * smooth * scale)
    g_ad = np.asarray(g_ad, dtype=float)
    cost = float(cost)
    ok_ad = _agree(g_ad, central, scale, cost, rtol, atol)
    ok_fd = _agree(central, smoothed, scale, cost, rtol, atol)
    method = tuple(
        "autodiff" if a else ("central" if f else "smoothed")
        for a, f in zip(ok_ad, ok_fd, strict=True)
    )
    return SensitivityReport(
        names=tuple(names),
        value=p,
        scale=scale,
        autodiff=g_ad,
        central=central,
        smoothed=smoothed,
        method=method,
        trusted=ok_ad | ok_fd,
        local=ok_ad & ~_agree(g_ad, smoothed, scale, cost, rtol, atol),
        metric=objective.kind,
        controller=ctrl.name,
        cost=cost,
        smooth=smooth,
    )
