"""What XLA makes of the swarm cost: the compiled HLO of `jax.jit(jax.vmap(cost))`, counted.

For the reference workload (see `workload.py`) on a swarm of `--particles` (default 4096):
the while loops and their trip counts; for the time loop (the scan over control steps): the
number of kernels (fusions and other thunks) run per step, the transcendental operations per
particle per step (ops whose shape carries the swarm axis: cosine, power, exp, log, tanh,
divide, ...) and per step for the whole swarm (scalar ops: the reference, the noise index), the
loop-carried state (number of buffers and bytes per particle), and the compiled program's
memory. What it shows on jax 0.10.2 / XLA:CPU (docs/performance.md): 12 cosines per
particle-step where RK4 needs 4 (XLA fuses the whole RK4 chain into each of the four state
updates and recomputes the shared stages), 3 `power` ops (each ~4x the cost of `exp(a log x)`),
`expm1(-K dt)` and the noise draw already hoisted out of the loop, the unused observer
disturbance `d` already removed.

    python benchmarks/hlo_profile.py                      # default XLA flags
    python benchmarks/hlo_profile.py --compare-tuned      # and with workload.XLA_TUNED_FLAGS
    python benchmarks/hlo_profile.py --dump out/hlo       # also write the HLO text

Writes `hlo_profile.json` under `--out`.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import workload as W  # noqa: E402

TRANSCENDENTAL = (
    "cosine",
    "sine",
    "tan",
    "exponential",
    "exponential-minus-one",
    "log",
    "log-plus-one",
    "power",
    "tanh",
    "sqrt",
    "rsqrt",
    "divide",
    "atan2",
)
_COMP = re.compile(r"^(?:ENTRY )?%?([\w.\-]+) \(.*\{$")
# `%name = shape op(`, the shape a tuple `(f32[...], ...)` for multi-output fusions.
_OP = re.compile(r"%([\w.\-]+) = (\([^=]*?\)|\S+) ([\w\-]+)\(")
_WHILE = re.compile(r"while\(.*?body=%([\w.\-]+).*?known_trip_count\":\{\"n\":\"(\d+)\"")
_BYTES = {"f64": 8, "f32": 4, "s64": 8, "s32": 4, "u32": 4, "pred": 1, "bf16": 2, "f16": 2}


def computations(text: str) -> dict[str, list[str]]:
    comps, current = {}, None
    for line in text.splitlines():
        m = _COMP.match(line)
        if m:
            current = m.group(1)
            comps[current] = []
        elif line.startswith("}"):
            current = None
        elif current is not None:
            comps[current].append(line)
    return comps


def _shape_bytes(shape: str) -> int:
    total = 0
    for dtype, dims in re.findall(r"(\w+)\[([\d,]*)\]", shape):
        n = 1
        for d in filter(None, dims.split(",")):
            n *= int(d)
        total += n * _BYTES.get(dtype, 4)
    return total


def analyse(text: str, n_particles: int) -> dict:
    """Counts for the longest while loop of a compiled HLO module (the time scan)."""
    comps = computations(text)
    loops = [(body, int(n)) for body, n in _WHILE.findall(text)]
    if not loops:
        raise ValueError("no while loop with a known trip count in the compiled HLO")
    body, trips = max(loops, key=lambda x: x[1])
    per_particle, per_step = collections.Counter(), collections.Counter()
    top = collections.Counter()

    def walk_fused(name):
        for line in comps.get(name, ()):
            m = _OP.search(line)
            if m and m.group(3) in TRANSCENDENTAL:
                batched = re.search(rf"\[{n_particles}\b|,{n_particles}\b", m.group(2))
                (per_particle if batched else per_step)[m.group(3)] += 1
            called = re.search(r"calls=%([\w.\-]+)", line)
            if called:
                walk_fused(called.group(1))

    for line in comps[body]:
        m = _OP.search(line)
        if not m:
            continue
        op = m.group(3)
        if op in ("parameter", "get-tuple-element", "tuple", "constant", "bitcast"):
            continue
        top[op] += 1
        called = re.search(r"calls=%([\w.\-]+)", line)
        if called:
            walk_fused(called.group(1))
        elif op in TRANSCENDENTAL:
            per_particle[op] += 1
    signature = re.search(rf"%{re.escape(body)} \((.*?)\) -> ", text)
    carry = signature.group(1) if signature else ""
    leaves = re.findall(r"\w+\[[\d,]*\]", carry)
    batched = [s for s in leaves if re.search(rf"\[{n_particles}\b", s)]
    return {
        "loops": [{"body": b, "trip_count": n} for b, n in loops],
        "time_loop_trip_count": trips,
        "kernels_per_step": dict(top),
        "n_kernels_per_step": sum(top.values()),
        "transcendentals_per_particle_step": dict(per_particle),
        "transcendentals_per_step_unbatched": dict(per_step),
        "carry_buffers": len(leaves),
        "carry_buffers_batched": len(batched),
        "carry_bytes_per_particle": sum(_shape_bytes(s) for s in batched) / n_particles,
    }


def profile(n_particles: int, dump: Path | None) -> dict:
    wl = W.make()
    sw = W.swarm(wl, n_particles)
    lowered = jax.jit(jax.vmap(wl.cost)).lower(sw)
    compiled = lowered.compile()
    text = compiled.as_text()
    if dump is not None:
        dump.mkdir(parents=True, exist_ok=True)
        (dump / "swarm_cost.pre.hlo.txt").write_text(lowered.as_text())
        (dump / "swarm_cost.post.hlo.txt").write_text(text)
    mem = compiled.memory_analysis()
    out = analyse(text, n_particles)
    out["temp_bytes"] = int(mem.temp_size_in_bytes)
    out["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return out


def show(label: str, r: dict) -> None:
    print(f"{label}: XLA_FLAGS={r['xla_flags']!r}")
    print(f"  time loop: {r['time_loop_trip_count']} trips, {r['n_kernels_per_step']} kernels/step")
    print(f"    {r['kernels_per_step']}")
    print(f"  transcendentals per particle-step: {r['transcendentals_per_particle_step']}")
    print(f"  per step, unbatched (reference, indices): {r['transcendentals_per_step_unbatched']}")
    print(
        f"  carry: {r['carry_buffers']} buffers ({r['carry_buffers_batched']} per particle, "
        f"{r['carry_bytes_per_particle']:.0f} B/particle); temp {r['temp_bytes'] / 2**10:.0f} KiB"
    )


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--particles", type=int, default=4096)
    ap.add_argument("--compare-tuned", action="store_true", help="also with XLA_TUNED_FLAGS")
    ap.add_argument("--dump", type=Path, default=None, help="directory for the HLO text")
    ap.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=W.OUT_DIR)
    args = ap.parse_args(argv)
    res = profile(args.particles, args.dump)
    if args.json_only:
        print(json.dumps(res))
        return res
    data = {"machine": W.machine_info(), "particles": args.particles, "default": res}
    show("default", res)
    if args.compare_tuned:
        env = dict(os.environ)
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + W.XLA_TUNED_FLAGS).strip()
        cmd = [sys.executable, str(Path(__file__).resolve()), "--json-only"]
        cmd += ["--particles", str(args.particles)]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        data["tuned_xla_flags"] = json.loads(proc.stdout.strip().splitlines()[-1])
        show("tuned", data["tuned_xla_flags"])
    path = W.write_json(args.out / "hlo_profile.json", data)
    print(f"wrote {path}")
    return data


if __name__ == "__main__":
    main()
