"""Any preset as a MuJoCo MJCF model: `jf.plants.to_mjcf(plant, path=None)`.

The flexible-joint plant (`finger`, `finger3`, `liu`; eqs. 1-2 of `joint_plant`) in MuJoCo's
terms:

- links: a planar chain of bodies with hinge joints about `+z` (joint `i` at the end of link
  `i-1`, `q = 0` along `+x`), gravity `(0, -g, 0)`, each link's mass at its centre of mass
  `com` with inertia `link_inertia` about `z`; joint `damping = b`, `stiffness = k_r`,
  `springref = q_rest`. MuJoCo's rigid-body dynamics give the same `J(q)`, `C(q, q')`, `G(q)`.
- motors: one rotor body per joint on its own hinge (`armature = M`, `damping = D`; the body
  weighs 1e-9 kg with 1e-15 kg m^2 of inertia, negligible); the motor torque is applied as
  `qfrc_applied` on the rotor's dof;
- tendons: a MuJoCo `fixed` tendon `theta_i - q_i` per joint with `stiffness = Ks`,
  `damping = Kd` and rest length 0, i.e. the torque `Ks (theta - q) + Kd (theta' - q')` on the
  link and its opposite on the rotor.

A rigid plant (`tendon_stiffness = inf`, e.g. `liu`) has no rotors: the joints carry
`armature = M` and `damping = b + D`, and the motor torque is applied on the joint's dof. The
joint limits `q_min, q_max` are documented but not enforced by the model, so they are not
exported. The tendon plant is `jaxfinger.dynamics.tendon_mjcf` (tendons, dead bands, stops and
its fingertip contact object, the one contact pair enabled). RK4 at `timestep` s; a joint plant
has no contact object, its contacts are disabled.
"""

from __future__ import annotations

import os

import numpy as np

from ..io import files
from . import joint_plant, models, tendon_mjcf
from .joint_plant import Plant

__all__ = ["joint_addresses", "joint_plant_mjcf", "to_mjcf"]


def _f(x) -> str:
    return f"{float(x):.17g}"


def joint_plant_mjcf(plant: Plant, timestep: float = 1e-5) -> str:
    """MJCF text of a flexible-joint (or rigid) plant (see the module docstring)."""
    n = joint_plant.n_joints(plant)
    rigid = joint_plant.is_rigid(plant)
    g = float(plant.gravity)
    lines = [
        '<mujoco model="jaxfinger_joint">',
        '  <compiler angle="radian"/>',
        f'  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 {_f(-g)} 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
    ]
    indent = "    "
    for i in range(n):
        pos = "0 0 0" if i == 0 else f"{_f(plant.length[i - 1])} 0 0"
        damping = plant.link_damping[i] + (plant.motor_damping[i] if rigid else 0.0)
        armature = f' armature="{_f(plant.motor_inertia[i])}"' if rigid else ""
        lines += [
            f'{indent}<body name="link{i}" pos="{pos}">',
            f'{indent}  <joint name="q{i}" type="hinge" axis="0 0 1" damping="{_f(damping)}" '
            f'stiffness="{_f(plant.spring_stiffness[i])}" '
            f'springref="{_f(plant.spring_rest[i])}"{armature}/>',
            f'{indent}  <inertial pos="{_f(plant.com[i])} 0 0" mass="{_f(plant.mass[i])}" '
            f'diaginertia="{_f(plant.link_inertia[i])} {_f(plant.link_inertia[i])} '
            f'{_f(plant.link_inertia[i])}"/>',
        ]
        indent += "  "
    for _ in range(n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    if not rigid:
        for i in range(n):
            lines += [
                f'    <body name="rotor{i}" pos="0 {0.1 * (i + 1)} 0">',
                f'      <joint name="th{i}" type="hinge" axis="0 0 1" armature="'
                f'{_f(plant.motor_inertia[i])}" damping="{_f(plant.motor_damping[i])}"/>',
                '      <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-15 1e-15 1e-15"/>',
                "    </body>",
            ]
    lines.append("  </worldbody>")
    if not rigid:
        lines.append("  <tendon>")
        for i in range(n):
            lines += [
                f'    <fixed name="tendon{i}" stiffness="{_f(plant.tendon_stiffness[i])}" '
                f'damping="{_f(plant.tendon_damping[i])}" springlength="0 0">',
                f'      <joint joint="th{i}" coef="1"/>',
                f'      <joint joint="q{i}" coef="-1"/>',
                "    </fixed>",
            ]
        lines.append("  </tendon>")
    lines += ["</mujoco>", ""]
    return "\n".join(lines)


def joint_addresses(model, n: int, rigid: bool = False):
    """`(qpos of q, qpos of theta, dof of q, dof of the motor torque)` index arrays of a
    `joint_plant_mjcf` model (`n` joints; a rigid model's theta is q and its motor dof q's)."""
    qa = np.asarray([model.joint(f"q{i}").qposadr[0] for i in range(n)])
    qd = np.asarray([model.joint(f"q{i}").dofadr[0] for i in range(n)])
    if rigid:
        return qa, qa, qd, qd
    ta = np.asarray([model.joint(f"th{i}").qposadr[0] for i in range(n)])
    td = np.asarray([model.joint(f"th{i}").dofadr[0] for i in range(n)])
    return qa, ta, qd, td


def to_mjcf(plant, path: str | os.PathLike | None = None, timestep: float = 1e-5) -> str:
    """A MuJoCo MJCF model of any preset: the joint plant or the tendon plant.

    Args:
      plant: a preset name, a `Plant` (`jf.plants.finger()`, `finger3()`, `liu()`) or a
        `TendonPlant` (`jf.plants.get("finger_tendon")`; `jaxfinger.dynamics.tendon_mjcf`),
        with its fingertip contact object if it has one (`tp._replace(contact=...)`: a tip
        sphere, a plane and their pair; what MuJoCo's soft contact keeps is in tendon_mjcf).
      path: if given, the file is written there atomically (`jaxfinger.io.files`).
      timestep: MuJoCo's RK4 step, s (match the rollout's substep `dt / substeps` to compare).

    Returns:
      The MJCF text (UTF-8 XML). Load it with `mujoco.MjModel.from_xml_string`.
    """
    if not (isinstance(timestep, int | float) and np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be a number > 0 s, got {timestep!r}")
    plant = models.as_plant(plant)
    if models.is_tendon(plant):
        text = tendon_mjcf.to_mjcf(plant, timestep)
    else:
        text = joint_plant_mjcf(plant, timestep)
    if path is not None:
        files.atomic_write_text(path, text)
    return text
