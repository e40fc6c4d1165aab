"""Closed-loop poles and margins at the actuator of the four controllers on `finger()`.

For Table 1 gains and for the robust-tuned gains of `docs/benchmarks/search_boxes.json` (run
`wide/0`: 20 x 20 PSO, 8 seeds, 2 s, the widened boxes), about the postures `q = 0` and
`q = 0.5 rad` (the `sin t` reference spans [-1, 1] rad): `jaxfinger.sim.margins.analyse`
(float64, dt = 1 ms, the plant's recommended substeps, RK4). The switching laws are refused by
`jf.linearize` and recorded with the reason; NA-SMC is analysed with the boundary layer
`phi = jf.tuning.NFTSM_BOUNDARY_LAYER` (0.01) in place of its sign term.

    python benchmarks/margins.py --out docs/benchmarks/margins.json --page docs/control.md

The same for the tendon plant `finger_tendon()` (Table 1 gains; `tendon_runs`), and the
agreement figures of the linearisations (`agreement`, `benchmarks/linearize_agreement.py`):
against central finite differences of the nonlinear step maps, python-control's `linearize`
and the decay of a small perturbation, for `finger()` and `finger_tendon()` at 0.3 rad.

`--page` rewrites the tables between the `margins-table`, `tendon-margins-table` and
`agreement-table` markers of that page from the JSON (`table`, `agreement_table`), so the
page's numbers are the JSON's (tests/test_linearize.py checks it).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.sim import margins  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import linearize_agreement  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
NAMES = ("ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid")
POSTURES = (0.0, 0.5)
AGREEMENT = (
    ("finger", "ndo_erlsmc"),
    ("finger_tendon", "ndo_erlsmc"),
    ("finger_tendon", "ndo_pid"),
)
AGREEMENT_Q = 0.3


def _gains(name: str, which: str):
    ctrl = jf.controllers.get(name)
    if which == "table1":
        return ctrl.default_gains
    runs = json.loads((ROOT / "docs/benchmarks/search_boxes.json").read_text())["runs"]
    return ctrl.default_gains._replace(**runs[f"{name}/wide/0"]["x"])


def _row(plant, name, gains, q):
    try:
        res = margins.analyse(plant, name, gains, at=q)
    except ValueError as err:
        return {"refused": str(err)}
    slow = [
        {"z_abs": float(abs(z)), "z_angle": float(np.angle(z)), "wn": float(w), "zeta": float(c)}
        for z, w, c in zip(res.poles[:8], res.wn[:8], res.damping[:8], strict=True)
    ]
    gm, low = float(res.gain_margin[0]), float(res.gain_margin_lower[0])
    return {
        "spectral_radius": res.spectral_radius,
        "stable": res.stable,
        "slowest_poles": slow,
        "gain_margin": gm,
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) else None,
        "gain_margin_freq": float(res.gain_margin_freq[0]),
        "gain_margin_lower": low,
        "gain_margin_lower_db": float(20 * np.log10(low)) if low > 0 else None,
        "gain_margin_lower_freq": float(res.gain_margin_lower_freq[0]),
        "phase_margin_deg": float(res.phase_margin[0]),
        "phase_margin_freq": float(res.phase_margin_freq[0]),
        "ms": res.ms,
        "ms_freq": res.ms_freq,
    }


MARKERS = {
    "runs": ("<!-- margins-table: begin -->", "<!-- margins-table: end -->"),
    "tendon_runs": ("<!-- tendon-margins-table: begin -->", "<!-- tendon-margins-table: end -->"),
    "agreement": ("<!-- agreement-table: begin -->", "<!-- agreement-table: end -->"),
}


def _num(x, fmt):
    x = float(x) if isinstance(x, str) else x  # the JSON writes non-finite numbers as strings
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def table(runs: dict) -> str:
    """The Markdown table of `margins.json`'s runs (one row per controller, gains, posture)."""
    lines = [
        "| controller | gains | q (rad) | max abs(z) | its pole: wn (rad/s), zeta | GM (dB) "
        "| lower GM (dB) | PM (deg) @ rad/s | Ms |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, r in runs.items():
        name, which, q = key.split("/")
        head = f"| `{name}` | {which} | {q[2:]} "
        if "refused" in r:
            lines.append(head + "| refused: no linearisation (switching law) | | | | | |")
            continue
        p = r["slowest_poles"][0]
        neutral = np.isnan(float(p["zeta"]))  # z = 1: wn is rounding, zeta undefined
        pole = "z = 1 (neutral)" if neutral else f"{p['wn']:.3g}, {_num(p['zeta'], '.3f')}"
        rho = r["spectral_radius"]
        note = "" if r["stable"] else " (marginal)" if abs(rho - 1) < 1e-9 else " (unstable)"
        lines.append(
            head + f"| {rho:.6f}{note} "
            f"| {pole} | {_num(r['gain_margin_db'], '.1f')} "
            f"| {_num(r['gain_margin_lower_db'], '.1f')} "
            f"| {r['phase_margin_deg']:.1f} @ {r['phase_margin_freq']:.0f} | {r['ms']:.2f} |"
        )
    return "\n".join(lines)


def _sci(x):
    return "—" if x is None else f"{x:.1e}"


def agreement_table(agreement: dict) -> str:
    """The Markdown table of `margins.json`'s `agreement` (one row per plant and controller)."""
    lines = [
        "| plant / closed loop | open A, B vs differences | open A, B vs python-control "
        "| closed A vs differences | perturbation vs A^k | decay rate / max abs(z) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for key, r in agreement.items():
        plant, name, q = key.split("/")
        lines.append(
            f"| `{plant}` / `{name}` at {q[2:]} rad | {_sci(r['open_fd_A'])}, "
            f"{_sci(r['open_fd_B'])} | {_sci(r['open_control_A'])}, {_sci(r['open_control_B'])} "
            f"| {_sci(r['closed_fd_A'])} | {_sci(r['decay_error'])} "
            f"| {r['decay_rate']:.7f} / {r['pole_modulus']:.7f} |"
        )
    return "\n".join(lines)


def tables(data: dict) -> dict:
    """The page's three tables from the JSON, by marker key."""
    return {
        "runs": table(data["runs"]),
        "tendon_runs": table(data["tendon_runs"]),
        "agreement": agreement_table(data["agreement"]),
    }


def write_page(page: pathlib.Path, data: dict) -> None:
    """Replace each table between its markers (`MARKERS`) of `page`."""
    text = page.read_text(encoding="utf-8")
    for key, body in tables(data).items():
        begin, end = MARKERS[key]
        start, stop = text.index(begin) + len(begin), text.index(end)
        text = text[:start] + "\n" + body + "\n" + text[stop:]
    page.write_text(text, encoding="utf-8")


def _runs(plant, which_gains) -> dict:
    """Poles and margins of the four controllers on `plant` at `POSTURES` (printed too)."""
    runs = {}
    for name in NAMES:
        for which in which_gains:
            gains = _gains(name, which)
            variant = ""
            if name == "na_smc":
                gains = gains._replace(phi=jf.tuning.NFTSM_BOUNDARY_LAYER)
                variant = " (phi = 0.01)"
            for q in POSTURES:
                key = f"{name}/{which}/q={q:g}"
                runs[key] = {"gains": {k: float(v) for k, v in gains._asdict().items()}}
                runs[key].update(_row(plant, name, gains, q))
                r = runs[key]
                if "refused" in r:
                    print(f"{key}: refused")
                else:
                    gm = r["gain_margin_db"]
                    low = r["gain_margin_lower_db"]
                    print(
                        f"{key}{variant}: rho {r['spectral_radius']:.6f}  GM "
                        f"{gm if gm is None else round(gm, 2)} dB @ {r['gain_margin_freq']:.1f} "
                        f"rad/s  lower {low if low is None else round(low, 2)} dB  PM "
                        f"{r['phase_margin_deg']:.1f} deg @ {r['phase_margin_freq']:.1f} rad/s  "
                        f"Ms {r['ms']:.3f}"
                    )
    return runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None)
    parser.add_argument("--page", default=None, help="rewrite this page's margins table")
    args = parser.parse_args(argv)
    runs = _runs(jf.plants.finger(), ("table1", "tuned"))
    tendon_runs = _runs(jf.plants.get("finger_tendon"), ("table1",))
    agreement = {}
    for plant_name, name in AGREEMENT:
        key = f"{plant_name}/{name}/q={AGREEMENT_Q:g}"
        agreement[key] = linearize_agreement.agreement(jf.plants.get(plant_name), name, AGREEMENT_Q)
        print(key, {k: f"{v:.3g}" for k, v in agreement[key].items() if v is not None})
    out = {
        "benchmark": "margins",
        "command": "python benchmarks/margins.py " + " ".join(argv or sys.argv[1:]),
        "settings": {
            "plant": "finger",
            "tendon_plant": "finger_tendon",
            "postures": POSTURES,
            "agreement_posture": AGREEMENT_Q,
            "dt": 1e-3,
            "dtype": "float64",
        },
        "runs": runs,
        "tendon_runs": tendon_runs,
        "agreement": agreement,
    }
    if args.out:
        from jaxfinger.io.provenance import atomic_write_json

        atomic_write_json(args.out, out)
    if args.page:
        write_page(pathlib.Path(args.page), out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
