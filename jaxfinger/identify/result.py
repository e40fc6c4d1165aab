"""`Identification`: what `identify` found, with its uncertainty, and the files it writes.

    ident.plant                    # the identified plant (every other field as given)
    ident.values["tendon_stiffness"], ident.std[...], ident.ci95[...]   # (n,) in SI units
    ident.correlation              # (p, p) over the free entries, in `ident.labels` order
    ident.rms                      # {"q": rad, "theta": rad} residual RMS per signal
    ident.save("ident/")           # identified.json and plant.json, atomically

`identified.json`: `{"plant", "free", "parameters": {name: {"value", "std", "ci95", "start"}},
"fit": {"rms", "noise", "validation_rms", "condition", "rank", "not_identifiable"},
"correlation", "covariance" (of the free entries of `z`: log values of positive fields, the
values of signed ones; what `draw_plants` samples), "labels", "converged", "iterations",
"message", "wall_time_s", "substeps"}` with
one value per joint; `plant.json` is the whole identified plant (`jf.plants.load` reads it).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..dynamics import plant_files
from ..io import files, provenance
from . import parameters, uncertainty

__all__ = ["Identification"]


@dataclasses.dataclass(frozen=True, eq=False)
class Identification:
    """The result of `identify` (all arrays NumPy, SI units of each field)."""

    plant_name: str
    plant: object  # the identified plant
    start_plant: object  # the plant the fit started from (the free fields at their start)
    free: tuple
    values: dict  # name -> (width,) identified value
    std: dict  # name -> (width,) standard error (inf: not identifiable)
    ci95: dict  # name -> ((width,) low, (width,) high)
    start: dict  # name -> (width,) start value
    labels: tuple  # one per free entry (the rows of `correlation`)
    correlation: np.ndarray  # (p, p)
    covariance: np.ndarray  # (P, P) of the unknowns z (log values, then initial states)
    initial_states: tuple  # per recording: {"q", "qd", "theta", "thetad"} at t_0
    fitted: tuple  # per recording: {"q": (N, n), "theta": (N, m)} the identified response
    rms: dict  # signal -> residual RMS (rad)
    noise: dict  # signal -> noise level estimated from the data (rad)
    validation_rms: dict  # signal -> RMS on held-out recordings (rad); {} without
    condition: float  # of the column-scaled Jacobian
    rank: int
    not_identifiable: tuple  # labels
    converged: bool
    iterations: int
    message: str
    history: tuple  # cost after each accepted LM step
    wall_time_s: float  # the LM loop (compilation included on a first call)
    substeps: int
    integrator: str
    starts: tuple = ()  # several starts: per start {"start", "value", "cost", "converged", ...}
    continuity_gap: float | None = None  # multiple shooting: the largest gap at the solution

    @classmethod
    def build(
        cls, name, plant, fitted, lay, z0, sol, cov, recordings, metas, wall, integrator
    ) -> Identification:
        """Assemble the result from the solver's solution and the covariance of `z`."""
        z, std_z = sol.z, cov.std
        values, std, ci95, start = {}, {}, {}, {}
        i = 0
        for b in lay.blocks:
            zb, sb, z0b = z[i : i + b.size], std_z[i : i + b.size], z0[i : i + b.size]
            width = (b.width,)
            if b.log:
                val = np.exp(zb)
                s = val * sb
                lo, hi = np.exp(zb - uncertainty.Z95 * sb), np.exp(zb + uncertainty.Z95 * sb)
                st = np.exp(z0b)
            else:
                val, s, st = zb, sb, z0b
                lo, hi = zb - uncertainty.Z95 * sb, zb + uncertainty.Z95 * sb
            values[b.name] = np.broadcast_to(val, width).copy()
            std[b.name] = np.broadcast_to(s, width).copy()
            ci95[b.name] = (np.broadcast_to(lo, width).copy(), np.broadcast_to(hi, width).copy())
            start[b.name] = np.broadcast_to(st, width).copy()
            i += b.size
        p = lay.n_physical
        corr = uncertainty.correlation(cov.cov)[:p, :p]
        states = tuple(
            {k: np.asarray(v) for k, v in zip(("q", "qd", "theta", "thetad"), x0, strict=True)}
            for x0 in parameters.initial_states(lay, z)
        )
        noise: dict = {}
        for rec in recordings:
            for sig, arr in rec.signals().items():
                noise.setdefault(sig, []).append(uncertainty.noise_level(arr))
        labels = lay.labels() + [f"x0[{j}]" for j in range(lay.size - p)]
        fits, i = [], 0
        for rec in recordings:
            one = {}
            for sig, arr in rec.signals().items():
                one[sig] = arr + sol.residual[i : i + arr.size].reshape(arr.shape)
                i += arr.size
            fits.append(one)
        return cls(
            plant_name=name,
            plant=fitted,
            start_plant=plant,
            free=tuple(b.name for b in lay.blocks),
            values=values,
            std=std,
            ci95=ci95,
            start=start,
            labels=tuple(lay.labels()),
            correlation=corr,
            covariance=cov.cov,
            initial_states=states,
            fitted=tuple(fits),
            rms=uncertainty.rms_per_signal(sol.residual, recordings),
            noise={k: float(np.mean(v)) for k, v in noise.items()},
            validation_rms={},
            condition=cov.condition,
            rank=cov.rank,
            not_identifiable=tuple(labels[j] for j in cov.unidentifiable),
            converged=bool(sol.converged),
            iterations=int(sol.iterations),
            message=sol.message,
            history=tuple(sol.history),
            wall_time_s=float(wall),
            substeps=int(metas[0][1]),
            integrator=integrator,
        )

    def with_validation(self, rms: dict) -> Identification:
        return dataclasses.replace(self, validation_rms=dict(rms))

    def with_solver_report(self, starts: tuple, gap: float | None) -> Identification:
        """The summary of several starts and the continuity gap of multiple shooting."""
        return dataclasses.replace(self, starts=tuple(starts), continuity_gap=gap)

    def as_dict(self) -> dict:
        """The `identified.json` record (JSON-safe via `provenance.to_jsonable`)."""
        return {
            "plant": self.plant_name,
            "free": list(self.free),
            "parameters": {
                k: {
                    "value": self.values[k],
                    "std": self.std[k],
                    "ci95": [self.ci95[k][0], self.ci95[k][1]],
                    "start": self.start[k],
                }
                for k in self.free
            },
            "fit": {
                "rms": self.rms,
                "noise": self.noise,
                "validation_rms": self.validation_rms,
                "condition": self.condition,
                "rank": self.rank,
                "not_identifiable": list(self.not_identifiable),
            },
            "labels": list(self.labels),
            "correlation": self.correlation,
            "covariance": self.covariance[: len(self.labels), : len(self.labels)],
            "initial_states": list(self.initial_states),
            "converged": self.converged,
            "iterations": self.iterations,
            "message": self.message,
            "cost_history": list(self.history),
            "wall_time_s": self.wall_time_s,
            "substeps": self.substeps,
            "integrator": self.integrator,
            **({"starts": list(self.starts)} if self.starts else {}),
            **({} if self.continuity_gap is None else {"continuity_gap": self.continuity_gap}),
        }

    def save(self, out: str | os.PathLike) -> list[str]:
        """Write `identified.json` and `plant.json` into folder `out` (atomically); their paths."""
        out = files.check_writable_dir(out)
        ident_path = os.path.join(out, "identified.json")
        plant_path = os.path.join(out, "plant.json")
        record = dict(self.as_dict())
        record["provenance"] = provenance.collect({"plant": self.start_plant})
        provenance.atomic_write_json(ident_path, record)
        plant_files.save(self.plant, plant_path, name=f"{self.plant_name} (identified)")
        return [ident_path, plant_path]
