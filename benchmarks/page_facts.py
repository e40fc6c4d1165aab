"""Figures the guides quote that the code computes (no timing, no noise): model and tendon pages.

    python benchmarks/page_facts.py [--out docs/benchmarks/page_facts.json]

float64. Writes `{"command", "environment", "facts"}` atomically; `facts` holds the plant
modes (`dynamics.stability.plant_eigenvalues`), nominal inertias, gravity loads, the unpowered
fall of `finger()` / `finger3()` (RK4 at 10 us), the recommended substeps, and the tendon
presets' derived values (null vector, joint torque limits, stops). Runs in seconds;
`tests/test_page_facts.py` checks the committed file equals what this computes now, so a code
change that moves a figure fails a test. Pages: docs/model.md, docs/tendons.md
(`docs/figures_pages.py` formats them).
"""

from __future__ import annotations

import argparse
import math
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.dynamics import (  # noqa: E402
    distribution,
    integrators,
    joint_plant,
    stability,
    tendon_stability,
)
from jaxfinger.sim import tendon_rollout  # noqa: E402

FALL_STEP = 1e-5  # s, RK4 step of the unpowered fall
FALL_TIMES = (0.1, 0.2)  # s


def _modes(lam) -> dict:
    """Oscillatory pairs (upper half-plane, slowest first) and real modes (1/s) of `lam`."""
    lam = np.asarray(lam).ravel()
    osc = np.abs(lam.imag) > 1e-9 * np.maximum(np.abs(lam), 1.0)
    pairs = sorted((x for x in lam[osc] if x.imag > 0), key=abs)
    return {
        "pairs": [
            {
                "re": float(x.real),
                "im": float(x.imag),
                "undamped_hz": float(abs(x) / (2 * math.pi)),
                "damped_hz": float(x.imag / (2 * math.pi)),
                "damping_ratio": float(-x.real / abs(x)),
            }
            for x in pairs
        ],
        "real": sorted(float(x.real) for x in lam[~osc]),
    }


def _fall(plant) -> dict:
    """q (rad) of the unpowered plant released at rest at q = 0, at FALL_TIMES (RK4)."""
    n = joint_plant.n_joints(plant)
    st = joint_plant.rest_state(plant, jnp.zeros(n), jnp.zeros(n))
    zero = jnp.zeros(n)

    def accel(x, v):
        s = joint_plant.PlantState(x[:n], v[:n], x[n:], v[n:])
        return jnp.concatenate(joint_plant.acceleration(plant, s, zero, zero))

    def step(carry, _):
        x, v = integrators.rk4(accel, *carry, FALL_STEP)
        return (x, v), x[:n]

    steps = round(max(FALL_TIMES) / FALL_STEP)
    x0, v0 = jnp.concatenate([st.q, st.theta]), jnp.concatenate([st.qd, st.thetad])
    _, qs = jax.lax.scan(step, (x0, v0), None, length=steps)
    return {f"{t:g}": np.asarray(qs[round(t / FALL_STEP) - 1]).tolist() for t in FALL_TIMES}


def joint_facts(slow: bool = True) -> dict:
    """Modes, inertias, gravity of the joint presets; with `slow`, also substeps and the fall."""
    out = {}
    for name in ("finger", "finger3", "liu"):
        p = jf.plants.get(name)
        n = joint_plant.n_joints(p)
        q0 = jnp.zeros(n)
        rec = {
            "jbar": np.asarray(p.jbar).tolist(),
            "torque_limit": np.asarray(p.torque_limit).tolist(),
        }
        if name != "liu":
            rec["modes"] = _modes(stability.plant_eigenvalues(p))
            rec["inertia_q0_diag"] = np.diag(np.asarray(joint_plant.inertia_matrix(p, q0))).tolist()
            rec["gravity_q0"] = np.asarray(joint_plant.gravity_torque(p, q0)).tolist()
            if slow:
                rec["fall_q"] = _fall(p)
            rec["damping_total"] = np.asarray(p.link_damping + p.motor_damping).tolist()
            rec["mass_sum"] = float(np.sum(p.mass))
            rec["length_sum"] = float(np.sum(p.length))
        if slow:
            rec["substeps_rk4_1ms"] = stability.recommended_substeps(
                p, 1e-3, "rk4", rigid=joint_plant.is_rigid(p)
            )
        out[name] = rec
    f = jf.plants.finger()
    j, m, ks = (
        out["finger"]["inertia_q0_diag"][0],
        float(f.motor_inertia[0]),
        float(f.tendon_stiffness[0]),
    )
    out["finger"]["com"] = float(np.asarray(f.com).ravel()[0])
    out["finger"]["formula_hz"] = math.sqrt(ks * (1 / j + 1 / m)) / (2 * math.pi)
    g0, b = out["finger"]["gravity_q0"][0], out["finger"]["damping_total"][0]
    out["finger"]["gravity_speed"] = g0 / b
    kp = float(jf.controllers.get("ndo_pid").default_gains.kp)
    out["finger"]["pid_kp_over_jbar"] = kp / out["finger"]["jbar"][0]
    return out


def tendon_facts(slow: bool = True) -> dict:
    """The tendon presets' derived values; with `slow`, also their modes and substeps."""
    out = {}
    for name in ("finger_tendon", "finger3_tendon"):
        tp = jf.plants.get(name)
        r = np.asarray(tp.routing)
        ks, tau = np.asarray(tp.stop_stiffness), np.asarray(tp.torque_limit)
        critical = tp._replace(stop_damping=2 * jnp.sqrt(tp.stop_stiffness * tp.jbar))
        penetration = tau / ks
        out[name] = {
            "null_vector": np.asarray(distribution.null_vector(r)).ravel().tolist(),
            "torque_limit": tau.tolist(),
            "jbar": np.asarray(tp.jbar).tolist(),
            "stop_stiffness": ks.tolist(),
            "stop_damping": np.asarray(tp.stop_damping).tolist(),
            "stop_penetration": penetration.tolist(),
            "margin_over_penetration": float(tp.limit_margin) / float(np.max(penetration)),
            "motor_damping": np.asarray(tp.motor_damping).tolist(),
            "motor_torque_limit": np.asarray(tp.motor_torque_limit).tolist(),
        }
        if slow:
            out[name]["rest_modes"] = _modes(tendon_stability.plant_eigenvalues(tp)[0])
            out[name]["substeps_rk4_1ms"] = tendon_stability.recommended_substeps(tp, 1e-3)
            out[name]["substeps_critical_stop_damping"] = tendon_stability.recommended_substeps(
                critical, 1e-3
            )
    if slow:
        grasp, _ = tendon_rollout.grasp_setup(jf.plants.get("finger_tendon"))
        out["finger_tendon"]["substeps_grasp"] = tendon_stability.recommended_substeps(grasp, 1e-3)
    return out


def compute(slow: bool = True) -> dict:
    """Every fact, JSON-safe floats and ints (float64); `slow=False` leaves out the substep
    counts, the tendon modes and the fall (what compiles for seconds)."""
    return {"joint": joint_facts(slow), "tendon": tendon_facts(slow)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/benchmarks/page_facts.json")
    args = parser.parse_args(argv)
    from jaxfinger.io.provenance import atomic_write_json, environment

    argv = sys.argv[1:] if argv is None else argv
    data = {
        "command": " ".join(["python benchmarks/page_facts.py", *argv]).strip(),
        "environment": environment(),
        "facts": compute(),
    }
    atomic_write_json(args.out, data)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
