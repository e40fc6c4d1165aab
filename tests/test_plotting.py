"""Figures draw for one-joint and several-joint trajectories (labels are valid mathtext)."""

import numpy as np
import pytest

from jaxfinger.sim.rollout import Trajectory


def _trajectory(n_joints: int, n_steps: int = 50) -> Trajectory:
    t = np.arange(n_steps) * 1e-3
    wave = np.sin(t)[:, None] * np.ones(n_joints)
    zeros = np.zeros((n_steps, n_joints))
    return Trajectory(
        t=t, q=wave, qd=zeros, theta=wave, thetad=zeros, tau=0.1 * wave, q_ref=wave + 0.01,
        qd_ref=zeros, qdd_ref=zeros, tau_d=zeros[:, None, :], d=zeros, d_hat=zeros, s=zeros,
        diverged=np.asarray(False), t_diverged=np.asarray(np.inf),
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("n_joints", [1, 3])
def test_trajectory_figures_render(n_joints, tmp_path):
    """`q_r` of joint 1 of 3 is `q_{r,1}` (`q_r_1` was a mathtext error at save time)."""
    # Imported here: matplotlib's import costs every pytest process a second at collection.
    from jaxfinger import plotting

    traj = _trajectory(n_joints)
    figures = {
        "tracking": plotting.tracking_figure({"NDO-PID": traj}),
        "disturbance": plotting.disturbance_figure(traj),
        "torque": plotting.torque_figure({"NDO-PID": traj}, limit=0.9),
    }
    for name, fig in figures.items():
        path = tmp_path / f"{name}.png"
        plotting.save_figure(fig, path)
        assert path.stat().st_size > 1000
    labels = [t.get_text() for t in figures["tracking"].axes[0].get_legend().get_texts()]
    assert ("reference $q_{r,1}$" if n_joints == 3 else "reference $q_{r}$") in labels
