"""The tendon-space finger as a MuJoCo MJCF model (for validation; MuJoCo is optional).

`to_mjcf(tp)` writes the same physics as `jaxfinger.dynamics.tendons` in MuJoCo's terms:

- links: a planar chain of bodies with hinge joints about `+z`, gravity `(0, -g, 0)`, each
  link's mass at its centre of mass and inertia `link_inertia` about `z`; joint `damping = b`,
  `stiffness = k_r`, `springref = q_rest`;
- motors: one rotor body per tendon on its own hinge, `armature = I`, `damping = D` (the rotor
  body itself weighs 1e-9 kg with 1e-15 kg m^2 inertia, negligible); motor torques are applied
  as `qfrc_applied` on the rotor dofs;
- tendons: a MuJoCo `fixed` tendon per tendon with length `L = R^T q - rho theta` (coefficients
  `R_ij` on the joints, `-rho_j` on its rotor) and a dead-band spring
  `springlength="f0/k  1e6"`: force `k (f0/k - L) = k e` while `e > 0`, zero while slack, which
  is the one-sided `max(0, k e)`. MuJoCo's tendon damping acts in both directions, so it
  equals the model's `max(0, k e + c e')` only while the tendon is taut: compare slack runs with
  `c = 0`;
- joint stops: a `fixed` tendon of coefficient 1 on each joint with `springlength="q_min q_max"`
  and `stiffness = k_s` (exactly `limits.stop_torque` with `c_s = 0`); or, with
  `native_limits=True`, MuJoCo's own joint limits (`range`, soft constraints with the default
  `solref`), which are a different (constraint) model.

The smooth tension option (`tension_width > 0`) and stop damping have no MuJoCo counterpart,
nor has the fingertip contact object (not exported). The public entry for every preset is
`jf.plants.to_mjcf` (`jaxfinger.dynamics.mjcf`).
"""

from __future__ import annotations

import numpy as np

from . import joint_plant as plants
from .tendon_plant import TendonPlant

__all__ = ["joint_addresses", "to_mjcf"]


def _f(x) -> str:
    return f"{float(x):.17g}"


def to_mjcf(tp: TendonPlant, timestep: float = 1e-5, native_limits: bool = False) -> str:
    """MJCF text of the finger (see the module docstring); RK4 at `timestep` s."""
    link = tp.link
    n = plants.n_joints(link)
    r = np.asarray(tp.routing, dtype=float)
    m = r.shape[1]
    g = float(link.gravity)
    lines = [
        '<mujoco model="jaxfinger_tendon">',
        '  <compiler angle="radian"/>',
        f'  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 {_f(-g)} 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
    ]
    indent = "    "
    for i in range(n):
        pos = "0 0 0" if i == 0 else f"{_f(link.length[i - 1])} 0 0"
        rng = ""
        if native_limits:
            rng = f' limited="true" range="{_f(link.q_min[i])} {_f(link.q_max[i])}"'
        lines += [
            f'{indent}<body name="link{i}" pos="{pos}">',
            f'{indent}  <joint name="q{i}" type="hinge" axis="0 0 1" damping="'
            f'{_f(link.link_damping[i])}" stiffness="{_f(link.spring_stiffness[i])}" '
            f'springref="{_f(link.spring_rest[i])}"{rng}/>',
            f'{indent}  <inertial pos="{_f(link.com[i])} 0 0" mass="{_f(link.mass[i])}" '
            f'diaginertia="1e-15 {_f(link.link_inertia[i])} {_f(link.link_inertia[i])}"/>',
        ]
        indent += "  "
    for _ in range(n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    for j in range(m):
        lines += [
            f'    <body name="rotor{j}" pos="0 {0.1 * (j + 1)} 0">',
            f'      <joint name="th{j}" type="hinge" axis="0 0 1" armature="'
            f'{_f(tp.motor_inertia[j])}" damping="{_f(tp.motor_damping[j])}"/>',
            '      <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-15 1e-15 1e-15"/>',
            "    </body>",
        ]
    lines += ["  </worldbody>", "  <tendon>"]
    for j in range(m):
        e0 = float(tp.pretension[j]) / float(tp.tendon_stiffness[j])
        lines.append(
            f'    <fixed name="t{j}" stiffness="{_f(tp.tendon_stiffness[j])}" damping="'
            f'{_f(tp.tendon_damping[j])}" springlength="{_f(e0)} 1e6">'
        )
        for i in range(n):
            if r[i, j] != 0:
                lines.append(f'      <joint joint="q{i}" coef="{_f(r[i, j])}"/>')
        lines += [f'      <joint joint="th{j}" coef="{_f(-tp.pulley_radius[j])}"/>', "    </fixed>"]
    if not native_limits:
        for i in range(n):
            lines += [
                f'    <fixed name="stop{i}" stiffness="{_f(tp.stop_stiffness[i])}" '
                f'springlength="{_f(link.q_min[i])} {_f(link.q_max[i])}">',
                f'      <joint joint="q{i}" coef="1"/>',
                "    </fixed>",
            ]
    lines += ["  </tendon>", "</mujoco>", ""]
    return "\n".join(lines)


def joint_addresses(model, n: int, m: int):
    """`(qpos of q, qpos of theta, dof of q, dof of theta)` index arrays of a `to_mjcf` model."""
    qa = np.asarray([model.joint(f"q{i}").qposadr[0] for i in range(n)])
    ta = np.asarray([model.joint(f"th{j}").qposadr[0] for j in range(m)])
    qd = np.asarray([model.joint(f"q{i}").dofadr[0] for i in range(n)])
    td = np.asarray([model.joint(f"th{j}").dofadr[0] for j in range(m)])
    return qa, ta, qd, td
