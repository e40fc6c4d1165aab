"""Independent data: a recording simulated by MuJoCo (`jf.identify.mujoco_recording`, the MJCF
of `jf.plants.to_mjcf`) is identified to the MJCF's parameters. Skipped without `mujoco`."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxfinger as jf

mujoco = pytest.importorskip("mujoco")


@pytest.mark.slow
def test_a_mujoco_recording_is_identified_to_the_mjcf_parameters():
    nominal = jf.plants.finger()
    true = nominal._replace(
        tendon_stiffness=nominal.tendon_stiffness * 1.3, tendon_damping=nominal.tendon_damping * 0.7
    )
    t, tau = jf.identify.excitation(nominal, t_final=0.3)
    rec = jf.identify.mujoco_recording(true, t, tau, noise=1e-4, key=jax.random.PRNGKey(0))
    assert rec.theta is not None and rec.q.shape == (t.size, 1)
    free = ("tendon_stiffness", "tendon_damping")
    ident = jf.identify(nominal, [rec], free=free)
    assert ident.converged
    for k in free:
        truth = np.asarray(getattr(true, k))
        assert np.all(np.abs(ident.values[k] - truth) < 3 * ident.std[k]), k
        assert np.all(np.abs(ident.values[k] / truth - 1) < 0.02), k
    assert ident.rms["q"] == pytest.approx(1e-4, rel=0.2)


def test_bad_mujoco_recording_input_is_a_one_line_error():
    t = np.arange(5) * 1e-3
    for kwargs, needle in (
        ({"timestep": 3e-4}, "timestep must divide the sample period"),
        ({"integrator": "rk45"}, "integrator must be one of"),
        ({"noise": 1e-4}, "needs key"),
    ):
        with pytest.raises(ValueError, match=needle):
            jf.identify.mujoco_recording("finger", t, np.zeros((5, 1)), **kwargs)
