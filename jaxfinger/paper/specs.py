"""The paper's experiments as data: controllers, scenarios, settings and the paper's numbers.

Pei & Cheng (Symmetry 2025, 17(4):560), Sec. 4, reproduced on a `jaxfinger` plant:

- Fig. 7 / Fig. 11: `sin(t)` tracking by the four controllers of Table 1 from an initial error
  (scenario `initial_error`), and their torques;
- Table 2: MSE and MAE of NDO-NFTSM for the true inertia at 0.8, 1.0 and 1.2 J0 (same
  scenario, whole-run window, mean +- std over noise seeds);
- Figs. 8-10: NDO-NFTSM under a step, a sine (`0.05 sin t`) and a Gaussian disturbance;
- Table 3: MSE and MAE of the four controllers under Gaussian noise, starting on the
  trajectory (scenario `gaussian_noise`, whole-run window, mean +- std over noise seeds);
- an extra table: NA-SMC's two readings of `gamma1` and the NFTSM tanh surface on the Table 3
  scenario (docs/paper_corrections.md sec. 1-2 ask for both);
- Figs. 5-6 (PSO, `jaxfinger.paper.pso`); after it, the PSO-best NDO-NFTSM gains are run on the
  Table 2 and Table 3 scenarios over the same seeds (`TUNED_EXPERIMENTS`, one compiled call)
  and added to those tables beside the Table 1 gains.

Each experiment is an `Experiment` (plain data: controllers, scenarios, inertia scales, whether
it averages over seeds, metric window). docs/paper_corrections.md sec. 3 explains why Table 2
and Table 3 are two scenarios (MSE/MAE^2 of 6.3 vs 1.9).

The paper's step disturbance of -5 N m was designed for Liu's textbook plant (`J = 1/133`
kg m^2); on the finger it is 5x the 0.9 N m torque limit and no controller can hold it (the
rollout diverges, which the report states). Fig. 8 therefore uses the same disturbance
*acceleration*, `-5 Jbar / J_liu` (about -0.24 N m on `finger()`), and also runs the unscaled
value and reports that it diverges.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import numpy as np

from .. import controllers
from ..controllers.base import Controller
from ..dynamics import plants
from ..dynamics.plants import Plant
from ..sim import scenarios
from ..sim.scenarios import Scenario
from .rules import STEADY_START_S

# Liu's textbook NDO plant, the paper's plant (docs/paper_corrections.md sec. 2): J = 1/133 kg m^2.
J_LIU = 1.0 / 133.0

# Paper values (Tables 2 and 3, Sec. 4).
PAPER_TABLE2 = {
    0.8: {"mse": 0.0523, "mae": 0.0942},
    1.0: {"mse": 0.0479, "mae": 0.0873},
    1.2: {"mse": 0.0446, "mae": 0.0784},
}
PAPER_TABLE3 = {
    "ndo_nftsm": {"mse": 1.4417e-4, "mae": 0.0088},
    "ndo_erlsmc": {"mse": 1.8118e-4, "mae": 0.0102},
    "na_smc": {"mse": 2.5063e-4, "mae": 0.0127},
    "ndo_pid": {"mse": 2.2701e-4, "mae": 0.0091},
}
# Paper Sec. 4 (Figs. 5-6): the PSO optimum of NDO-NFTSM and its fitness (eq. 38) on the
# paper's plant. beta, k1 and K coincide with Table 1.
PAPER_OPTIMUM = {"beta": 0.010, "k1": 15.0, "K": 40.205, "fitness": 3.988}


# --- experiments as data -----------------------------------------------------------------------


class ControllerSpec(NamedTuple):
    """A controller of the registry with its options, and the label the paper uses."""

    label: str  # e.g. "NDO-NFTSM"
    name: str  # registry name, `jf.controllers.get(name, **options)`
    options: tuple[tuple[str, Any], ...] = ()  # e.g. (("surface", "tanh"),)

    def build(self) -> Controller:
        """The `Controller` (cached by the registry, so jit caches hit)."""
        return controllers.get(self.name, **dict(self.options))


class ScenarioSpec(NamedTuple):
    """A preset scenario of `jf.scenarios` with keyword overrides (hashable data)."""

    label: str
    preset: str  # name in `jf.scenarios.PRESETS`
    kwargs: tuple[tuple[str, Any], ...] = ()
    # Multiply the step disturbance `value` by Jbar / J_LIU: the same disturbance acceleration
    # on this plant as on the paper's (see the module docstring).
    scale_to_plant: bool = False

    def build(self, plant: Plant, *, seed: int = 0, inertia_scale: float = 1.0) -> Scenario:
        """The concrete `Scenario` for `plant`, noise seed `seed` and an inertia scale."""
        kwargs = dict(self.kwargs)
        if self.scale_to_plant:
            kwargs["value"] = step_value_for(plant, kwargs.get("value", -5.0))
        scen = scenarios.get(self.preset, **kwargs)
        return scen._replace(key=jax.random.PRNGKey(seed), inertia_scale=inertia_scale)


class Experiment(NamedTuple):
    """One table or figure of the paper: which runs it needs and how to read them."""

    name: str  # output stem, e.g. "fig07_tracking"
    paper: str  # "Fig. 7"
    title: str
    controllers: tuple[ControllerSpec, ...]
    scenarios: tuple[ScenarioSpec, ...]
    inertia_scales: tuple[float, ...] = (1.0,)
    seeded: bool = False  # True: every noise seed (mean +- std); False: the first seed only
    window: tuple[float, float | None] = (0.0, None)  # s, metric window (None: end of run)
    description: str = ""


class Run(NamedTuple):
    """One rollout: a controller on a scenario at an inertia scale and a noise seed."""

    controller: ControllerSpec
    scenario: ScenarioSpec
    inertia_scale: float
    seed: int


NFTSM = ControllerSpec("NDO-NFTSM", "ndo_nftsm")
ERLSMC = ControllerSpec("NDO-ERLSMC", "ndo_erlsmc")
NASMC = ControllerSpec("NA-SMC", "na_smc")
PID = ControllerSpec("NDO-PID", "ndo_pid")
PAPER_SPECS = (NFTSM, ERLSMC, NASMC, PID)
NFTSM_TANH = ControllerSpec(
    "NDO-NFTSM, tanh surface (paper eq. 16)", "ndo_nftsm", (("surface", "tanh"),)
)
NASMC_MULTIPLY = ControllerSpec(
    "NA-SMC, gamma1 multiplies", "na_smc", (("adaptation", "multiply"),)
)

INITIAL_ERROR = ScenarioSpec("initial error 1 rad + Gaussian noise", "initial_error")
INITIAL_ERROR_CLEAN = ScenarioSpec(
    "initial error 1 rad, no noise", "initial_error", (("variance", 0.0),)
)
GAUSSIAN = ScenarioSpec("Gaussian noise, var 0.01 N^2 m^2, 0.1 s hold", "gaussian_noise")
STEP_SCALED = ScenarioSpec(
    "step -5 N m x Jbar/J_liu (scaled)", "step_disturbance", (("value", -5.0),), True
)
STEP_UNSCALED = ScenarioSpec(
    "step -5 N m (paper, unscaled)", "step_disturbance", (("value", -5.0),)
)
SINE = ScenarioSpec("0.05 sin(t) N m", "sine_disturbance")

FIG07 = Experiment(
    "fig07_tracking",
    "Fig. 7",
    "Tracking of sin(t) from a 1 rad initial error",
    PAPER_SPECS,
    (INITIAL_ERROR, INITIAL_ERROR_CLEAN),
    description="first seed; the noise-free run isolates the transient for claim 1",
)
TABLE2 = Experiment(
    "table2_inertia",
    "Table 2",
    "NDO-NFTSM error indicators at 0.8, 1.0, 1.2 J0",
    (NFTSM,),
    (INITIAL_ERROR,),
    inertia_scales=(0.8, 1.0, 1.2),
    seeded=True,
    description="initial-error scenario, metric window the whole run",
)
FIG08 = Experiment(
    "fig08_step_disturbance",
    "Fig. 8",
    "NDO-NFTSM under a step disturbance",
    (NFTSM,),
    (STEP_SCALED, STEP_UNSCALED),
    window=(STEADY_START_S, None),
)
FIG09 = Experiment(
    "fig09_sine_disturbance",
    "Fig. 9",
    "NDO-NFTSM under a sinusoidal disturbance",
    (NFTSM,),
    (SINE,),
    window=(STEADY_START_S, None),
)
FIG10 = Experiment(
    "fig10_gaussian_disturbance",
    "Fig. 10",
    "NDO-NFTSM under a Gaussian disturbance",
    (NFTSM,),
    (GAUSSIAN,),
    window=(STEADY_START_S, None),
)
TABLE3 = Experiment(
    "table3_controllers",
    "Table 3",
    "Error indicators of the four controllers under Gaussian noise",
    PAPER_SPECS,
    (GAUSSIAN,),
    seeded=True,
    description="starting on the trajectory, metric window the whole run",
)
FIG11 = Experiment(
    "fig11_torque",
    "Fig. 11",
    "Joint torque of the four controllers",
    PAPER_SPECS,
    (INITIAL_ERROR,),
    description="the Fig. 7 runs; chattering index = total variation of the torque",
)
VARIANTS = Experiment(
    "table_variants",
    "docs/paper_corrections.md sec. 1-2",
    "NA-SMC gamma1 readings and NFTSM surface forms on the Table 3 scenario",
    (NASMC, NASMC_MULTIPLY, NFTSM, NFTSM_TANH),
    (GAUSSIAN,),
    seeded=True,
)

EXPERIMENTS: tuple[Experiment, ...] = (FIG07, TABLE2, FIG08, FIG09, FIG10, TABLE3, FIG11, VARIANTS)

# NDO-NFTSM with the PSO-best (beta, k1, K), the other gains at Table 1. Run only after the PSO
# experiment (its gains come from the `PSOOutcome`), so not part of `EXPERIMENTS`. Same
# scenarios, inertias and seeds as Tables 2 and 3; the paper's optimum is its Table 1 gains, so
# the paper's values for these rows are its NDO-NFTSM rows.
NFTSM_PSO = ControllerSpec("NDO-NFTSM, PSO-tuned (ours)", "ndo_nftsm")
TABLE2_PSO = TABLE2._replace(
    name="table2_inertia_pso",
    title="NDO-NFTSM, PSO-tuned, at 0.8, 1.0, 1.2 J0",
    controllers=(NFTSM_PSO,),
)
TABLE3_PSO = TABLE3._replace(
    name="table3_controllers_pso",
    title="NDO-NFTSM, PSO-tuned, under Gaussian noise",
    controllers=(NFTSM_PSO,),
)
TUNED_EXPERIMENTS: tuple[Experiment, ...] = (TABLE2_PSO, TABLE3_PSO)


# --- settings of a reproduction ----------------------------------------------------------------


class Settings(NamedTuple):
    """Settings of a reproduction (all recorded in `provenance.json`)."""

    plant: str = "finger"  # preset name, `jf.plants.get`
    t_final: float = 6.0  # s (paper: 6 s)
    dt: float = 1e-3  # s, control period (textbook norm)
    integrator: str = "rk4"
    seed: int = 0  # first noise seed; seeds are seed, seed+1, ..., seed+n_seeds-1
    n_seeds: int = 10
    quick: bool = False


#: Longest horizon a reproduction accepts, s (100x the paper's 6 s): every figure keeps its
#: trajectories in memory (about 150 bytes per control step and controller on `finger`).
MAX_T_FINAL_S = 600.0


def settings(quick: bool = False, **overrides) -> Settings:
    """Default settings; `quick=True`: 2 s horizon and 3 seeds (what the tests run)."""
    base = Settings(t_final=2.0, n_seeds=3, quick=True) if quick else Settings()
    out = base._replace(**overrides)
    if out.n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {out.n_seeds}")
    if out.seed < 0:
        raise ValueError(f"seed must be >= 0, got {out.seed}")
    if not (math.isfinite(out.t_final) and STEADY_START_S < out.t_final <= MAX_T_FINAL_S):
        raise ValueError(
            f"t_final must be in ({STEADY_START_S:g}, {MAX_T_FINAL_S:g}] s (the claim-4 window "
            f"starts at {STEADY_START_S:g} s; the figures keep whole trajectories in memory), "
            f"got {out.t_final}"
        )
    plants.get(out.plant)
    return out


def seeds_of(s: Settings) -> tuple[int, ...]:
    """The noise seeds of a reproduction."""
    return tuple(range(s.seed, s.seed + s.n_seeds))


def step_value_for(plant: Plant, value: float = -5.0) -> np.ndarray:
    """The paper's step disturbance scaled to `plant`: `value Jbar / J_liu`, (n,) N m."""
    return np.asarray(value * np.asarray(plant.jbar, dtype=float) / J_LIU)
