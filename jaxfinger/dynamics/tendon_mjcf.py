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

- the fingertip contact object (`tp.contact`, `jaxfinger.dynamics.contact`), if any: a sphere
  geom `fingertip` of radius `TIP_RADIUS` at the end of the last link and a plane geom `object`
  (outward normal `n`, moved `TIP_RADIUS` into the object so that MuJoCo's contact distance is
  the model's `-d`), every geom with `contype = conaffinity = 0` and one explicit `<pair>`, so
  that this pair is the only contact (`contact_pair` below maps the parameters).

The smooth tension option (`tension_width > 0`) and stop damping have no MuJoCo counterpart. The
public entry for every preset is `jf.plants.to_mjcf` (`jaxfinger.dynamics.mjcf`).

Contact mapping. MuJoCo's contact is a soft constraint: for the normal row, with constant
impedance `d` (`solimp = "d d ..."`) and the direct `solref = (-S, -B)`, the force is

    f_n = (S r + B r' - d a0) / (d A + (1 - d) A0)        (r: penetration, a0: free acceleration)

with `A = J M^-1 J^T` the row's inverse inertia and `A0` MuJoCo's approximation of it, the
tip body's `body_invweight0` (trace / 3 of its centre of mass's translational inverse inertia at
`qpos0`, here `q = 0`; `invweight0` computes it as MuJoCo's compiler does). With `d = 1e-4`
(MuJoCo's minimum) and `S = k_c A0`, `B = c_c A0` this is `k_c r + c_c r'` up to a relative
`1e-4` (the `d` terms), clipped at 0 (the constraint only pushes): the model's normal law. What
differs: friction. MuJoCo's is a cone constraint (elliptic, `condim = 3`, `mu` both ways); with
this impedance it acts as viscous friction of slope `c_c` (N s/m) clipped at `mu f_n`, where the
model's is `mu f_n tanh(v_t / v_s)`: they agree in fast slip (`c_c |v_t| > mu f_n`, `|v_t| >>
v_s`), not in stick. A frictionless object (`mu = 0`) is exported with `condim = 1`.
"""

from __future__ import annotations

import numpy as np

from . import joint_plant as plants
from .tendon_plant import TendonPlant

__all__ = ["TIP_RADIUS", "contact_pair", "invweight0", "joint_addresses", "to_mjcf"]

TIP_RADIUS = 1e-3  # m, radius of the fingertip sphere (the contact point is its centre)
IMPEDANCE = 1e-4  # MuJoCo's minimum constraint impedance (mjMINIMP)


def _f(x) -> str:
    return f"{float(x):.17g}"


def invweight0(link) -> float:
    """MuJoCo's `body_invweight0[last link, 0]`, 1/kg: trace / 3 of `J_c M^-1 J_c^T` at `q = 0`,
    `J_c` the translational Jacobian of the last link's centre of mass (planar: `z` rows 0)."""
    n = plants.n_joints(link)
    length, com = np.asarray(link.length, float), np.asarray(link.com, float)
    m_inv = np.linalg.inv(np.asarray(plants.inertia_matrix(link, np.zeros(n))))
    x = np.concatenate([[0.0], np.cumsum(length)[:-1]])  # joint positions along x at q = 0
    jac = np.zeros((2, n))
    jac[1] = x[-1] + com[-1] - x  # z x (p - x_k) = (0, p_x - x_k): every joint moves the tip body
    return float(np.trace(jac @ m_inv @ jac.T) / 3)


def contact_pair(tp: TendonPlant) -> dict:
    """The MuJoCo parameters of `tp.contact` (module docstring): `solref`, `solimp`, `condim`,
    `friction`, the plane's `pos` and `zaxis` (strings)."""
    c = tp.contact
    a0 = invweight0(tp.link)
    nrm = np.asarray(c.normal, float)
    pos = np.asarray(c.point, float) - TIP_RADIUS * nrm
    mu = float(c.friction)
    return {
        "solref": f"{_f(-float(c.stiffness) * a0)} {_f(-float(c.damping) * a0)}",
        "solimp": f"{_f(IMPEDANCE)} {_f(IMPEDANCE)} 0.001 0.5 2",
        "condim": "3" if mu > 0 else "1",
        "friction": f"{_f(mu)} {_f(mu)} 0.005 0.0001 0.0001",
        "pos": f"{_f(pos[0])} {_f(pos[1])} 0",
        "zaxis": f"{_f(nrm[0])} {_f(nrm[1])} 0",
    }


def to_mjcf(tp: TendonPlant, timestep: float = 1e-5, native_limits: bool = False) -> str:
    """MJCF text of the finger (see the module docstring); RK4 at `timestep` s."""
    link = tp.link
    n = plants.n_joints(link)
    r = np.asarray(tp.routing, dtype=float)
    m = r.shape[1]
    g = float(link.gravity)
    pair = None if tp.contact is None else contact_pair(tp)
    flag = '    <flag contact="disable"/>' if pair is None else ""
    cone = "" if pair is None else ' cone="elliptic"'
    lines = [
        '<mujoco model="jaxfinger_tendon">',
        '  <compiler angle="radian"/>',
        f'  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 {_f(-g)} 0"{cone}>',
        *([flag] if flag else []),
        "  </option>",
        "  <worldbody>",
    ]
    if pair is not None:
        lines.append(
            f'    <geom name="object" type="plane" size="0 0 1" pos="{pair["pos"]}" '
            f'zaxis="{pair["zaxis"]}" contype="0" conaffinity="0"/>'
        )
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
        if pair is not None and i == n - 1:
            lines.append(
                f'{indent}  <geom name="fingertip" type="sphere" size="{_f(TIP_RADIUS)}" '
                f'pos="{_f(link.length[i])} 0 0" contype="0" conaffinity="0"/>'
            )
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
    lines.append("  </tendon>")
    if pair is not None:
        lines += [
            "  <contact>",
            f'    <pair geom1="fingertip" geom2="object" condim="{pair["condim"]}" '
            f'friction="{pair["friction"]}" solref="{pair["solref"]}" '
            f'solimp="{pair["solimp"]}"/>',
            "  </contact>",
        ]
    lines += ["</mujoco>", ""]
    return "\n".join(lines)


def joint_addresses(model, n: int, m: int):
    """`(qpos of q, qpos of theta, dof of q, dof of theta)` index arrays of a `to_mjcf` model."""
    qa = np.asarray([model.joint(f"q{i}").qposadr[0] for i in range(n)])
    ta = np.asarray([model.joint(f"th{j}").qposadr[0] for j in range(m)])
    qd = np.asarray([model.joint(f"q{i}").dofadr[0] for i in range(n)])
    td = np.asarray([model.joint(f"th{j}").dofadr[0] for j in range(m)])
    return qa, ta, qd, td
