"""Per-joint (vector) gains in the search space (jaxfinger/optim/space.py), tune and the CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import tuning
from jaxfinger.optim import space as space_lib

PID = jf.controllers.get("ndo_pid")
NFTSM = jf.controllers.get("ndo_nftsm")
JOINTS = ("[0]", "[1]", "[2]")


def test_per_joint_space_expands_each_gain_with_its_box_and_round_trips():
    scalar = tuning.search_space(PID)
    space = tuning.search_space(PID, per_joint=3)
    assert space.names == tuple(g + j for g in scalar.names for j in JOINTS)
    assert space.dim == 9 and space.gain_names == scalar.names
    assert space.per_joint == dict.fromkeys(scalar.names, 3) and scalar.per_joint == {}
    for i, name in enumerate(space.names):
        k = scalar.names.index(name.split("[")[0])
        assert (space.lower[i], space.upper[i], space.log[i]) == (
            scalar.lower[k],
            scalar.upper[k],
            scalar.log[k],
        )
    # Static configuration: hashable, equal by value (one jit cache entry per space).
    assert hash(space) == hash(tuning.search_space(PID, per_joint=3))
    assert space == tuning.search_space(PID, per_joint=3) and space != scalar
    assert set(space.as_dict()) == set(space.names)
    # Round trip: position -> gains -> position; the tuned gains are (3,) arrays.
    x = jnp.asarray([10.0, 20.0, 30.0, 1.0, 2.0, 3.0, 50.0, 60.0, 70.0])
    gains = tuning.to_gains(space, x, PID.default_gains)
    assert gains.kp.shape == gains.kd.shape == gains.K.shape == (3,)
    np.testing.assert_array_equal(gains.kd, [1.0, 2.0, 3.0])
    assert gains.ki == PID.default_gains.ki  # untuned: from the base gains
    np.testing.assert_array_equal(tuning.from_gains(space, gains), x)
    PID.validate(gains, n_joints=3)
    # A scalar (Table 1) gain is broadcast to every joint.
    x0 = tuning.from_gains(space, PID.default_gains)
    for g in scalar.names:
        idx = [space.names.index(g + j) for j in JOINTS]
        np.testing.assert_array_equal(x0[np.asarray(idx)], float(getattr(PID.default_gains, g)))
    # Only some gains per joint, and coordinates in any order (a hand-built space).
    part = tuning.search_space(PID, per_joint={"kp": 3})
    assert part.names == ("kp[0]", "kp[1]", "kp[2]", "kd", "K")
    shuffled = space_lib.SearchSpace(("K", "kp[2]", "kp[0]", "kp[1]"), (1.0,) * 4, (9.0,) * 4,
                                     (False,) * 4)  # fmt: skip
    g = tuning.to_gains(shuffled, jnp.asarray([5.0, 3.0, 1.0, 2.0]), PID.default_gains)
    np.testing.assert_array_equal(g.kp, [1.0, 2.0, 3.0])
    assert float(g.K) == 5.0
    np.testing.assert_array_equal(tuning.from_gains(shuffled, g), [5.0, 3.0, 1.0, 2.0])


def test_to_gains_works_under_vmap_and_grad():
    space = tuning.search_space(PID, per_joint=3)
    xs = jnp.linspace(1.0, 2.0, 4 * 9).reshape(4, 9)
    swarm = jax.vmap(lambda x: tuning.to_gains(space, x, PID.default_gains))(xs)
    assert swarm.kp.shape == (4, 3) and swarm.K.shape == (4, 3)
    np.testing.assert_array_equal(swarm.ki, float(PID.default_gains.ki))  # untuned, broadcast
    np.testing.assert_array_equal(swarm.kd, xs[:, 3:6])
    w = jnp.asarray([1.0, -2.0, 3.0])

    def f(x):
        g = tuning.to_gains(space, x, PID.default_gains)
        return jnp.sum(w * g.K**2) + jnp.sum(g.kp * g.kd)

    x = jnp.arange(1.0, 10.0)
    grad = jax.grad(f)(x)  # d/dK_j = 2 w_j K_j, d/dkp_j = kd_j, d/dkd_j = kp_j
    np.testing.assert_allclose(grad, [4, 5, 6, 1, 2, 3, 2 * 7, -4 * 8, 6 * 9], rtol=1e-14)
    # from_gains is traceable too (a per-joint gain read back under jit).
    back = jax.jit(lambda g: tuning.from_gains(space, g))(tuning.to_gains(space, x, swarm))
    np.testing.assert_array_equal(back, x)


@pytest.mark.slow
def test_gradient_of_a_finger3_cost_wrt_a_per_joint_position_matches_central_differences():
    plant = jf.plants.finger3()
    space = tuning.search_space(PID, per_joint=3)
    cost = jf.make_cost(plant, PID, jf.scenarios.gaussian_noise(seed=3), t_final=0.1)
    base = tuning.as_float_gains(PID.default_gains)

    def f(x):
        return cost(tuning.to_gains(space, x, base))

    x = jnp.asarray([60.0, 40.0, 20.0, 2.0, 1.5, 1.0, 50.0, 30.0, 20.0])
    # Directional derivative along v (one forward-mode pass covers all 9 coordinates, each
    # joint's gains with its own sign and size): d/dt f(x (1 + t v)) at t = 0.
    v = jnp.asarray([1.0, -0.5, 0.8, -1.0, 0.3, 0.9, -0.7, 0.6, -0.2]) * x
    f_jit = jax.jit(f)
    value, slope = jax.jit(lambda x, v: jax.jvp(f, (x,), (v,)))(x, v)
    assert np.isfinite(float(value)) and float(value) == pytest.approx(float(f_jit(x)), rel=1e-12)
    h = 1e-6
    fd = (float(f_jit(x + h * v)) - float(f_jit(x - h * v))) / (2 * h)
    assert abs(fd) > 0 and float(slope) == pytest.approx(fd, rel=1e-5)
    # Moving only joint 2's gains changes the cost too (the per-joint entries are used).
    v2 = jnp.zeros(9).at[np.asarray([2, 5, 8])].set(0.1) * x
    assert float(f_jit(x + v2)) != float(f_jit(x))


def test_faces_and_range_checks_name_the_per_joint_coordinate():
    space = tuning.search_space(NFTSM, per_joint=3)
    x = np.array(tuning.from_gains(space, NFTSM.default_gains), dtype=float)
    assert space_lib.on_faces(space, x) == {}
    i, j = space.names.index("k1[1]"), space.names.index("beta[2]")
    x[i], x[j] = space.upper[i], space.lower[j]
    assert space_lib.on_faces(space, x) == {"k1[1]": "upper", "beta[2]": "lower"}
    x[i] = 2 * space.upper[i]
    with pytest.raises(ValueError, match=r"k1\[1\]=.* outside its search range"):
        space_lib.check_inside(space, x, "start")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"per_joint": 0}, "per_joint must be an integer >= 1"),
        ({"per_joint": True}, "per_joint must be an integer >= 1"),
        ({"per_joint": 2.5}, "per_joint must be an integer >= 1"),
        ({"per_joint": {"ki": 3}}, "per_joint names gain 'ki', which is not tuned"),
        ({"per_joint": {"kp": -1}}, r"per_joint\['kp'\] must be an integer >= 1"),
    ],
)
def test_bad_per_joint_arguments_are_one_line_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        tuning.search_space(PID, **kwargs)
    assert "\n" not in str(err.value)


def test_bad_per_joint_spaces_and_shapes_are_value_errors():
    def space(*names):
        n = len(names)
        return space_lib.SearchSpace(names, (1.0,) * n, (2.0,) * n, (False,) * n)

    base = PID.default_gains
    for names, match in [
        (("kp[0]", "kp[2]"), r"kp\[0\] \.\. kp\[1\], got joints \[0, 2\]"),
        (("kp", "kp[0]"), "appears twice"),
        (("kp[0]", "kp[0]"), "duplicate per-joint coordinate"),
        (("kp[x]",), "neither a gain nor a per-joint coordinate"),
    ]:
        with pytest.raises(ValueError, match=match):
            tuning.to_gains(space(*names), jnp.ones(len(names)), base)
    per3 = tuning.search_space(PID, per_joint=3)
    with pytest.raises(ValueError, match=r"gain 'kp' has shape \(2,\); .* \(\) or \(3,\)"):
        tuning.from_gains(per3, base._replace(kp=jnp.ones(2)))
    with pytest.raises(ValueError, match="tuned as a scalar; tune it per joint"):
        tuning.from_gains(tuning.search_space(PID), base._replace(kp=jnp.ones(3)))
    with pytest.raises(ValueError, match=r"x must have shape \(9,\)"):
        tuning.to_gains(per3, jnp.ones(3), base)
    scen = jf.scenarios.gaussian_noise(seed=0)
    with pytest.raises(ValueError, match="per joint over 3 joint.*plant has 1"):
        tuning.tune("finger", PID, scen, key=jax.random.PRNGKey(0), space=per3)
    with pytest.raises(ValueError, match="either space or per_joint"):
        tuning.tune("finger3", PID, scen, key=jax.random.PRNGKey(0), space=per3, per_joint=True)


# One tiny per-joint tune on finger3 through the API and the CLI: the same problem (plant,
# controller, horizon, seeds), so the CLI reuses the API's compiled programs.
TINY = ["--particles", "6", "--iterations", "2", "--t-final", "0.3", "--single-seed"]
TINY += ["--holdout-seeds", "0", "--finalists", "0"]


@pytest.mark.slow
def test_tiny_per_joint_tune_on_finger3_returns_per_joint_gains():
    res = tuning.tune(
        "finger3",
        PID,
        jf.scenarios.gaussian_noise(seed=0),
        key=jax.random.PRNGKey(0),
        per_joint=True,
        n_particles=6,
        n_iterations=2,
        t_final=0.3,
        noise_seeds=1,
        holdout_seeds=0,  # fewer compiled programs (held-out reporting: tests/test_holdout.py)
        finalists=0,
    )
    assert res.space.dim == 9 and res.space.per_joint == {"kp": 3, "kd": 3, "K": 3}
    assert res.gains.kp.shape == res.gains.kd.shape == res.gains.K.shape == (3,)
    assert np.asarray(res.pso_result.best_position).shape == (9,)
    # The start (Table 1, broadcast) is particle 0: never worse than it.
    assert np.isfinite(res.cost.train) and res.cost.train <= res.cost_start * (1 + 1e-12)
    x = np.asarray(tuning.from_gains(res.space, res.gains))
    assert np.all(x >= np.asarray(res.space.lower)) and np.all(x <= np.asarray(res.space.upper))
    assert set(res.on_face) <= set(res.space.names)


@pytest.mark.slow
def test_cli_per_joint_writes_per_joint_gains(tmp_path, capsys):
    from jaxfinger import cli

    out = tmp_path / "pj"
    argv = ["tune", "--controller", "ndo_pid", "--plant", "finger3", "--per-joint", *TINY]
    assert cli.main([*argv, "--out", str(out), "--quiet"]) == 0
    best = json.loads((out / "best_gains.json").read_text())
    assert [len(best[g]) for g in ("kp", "kd", "K")] == [3, 3, 3] and isinstance(best["ki"], float)
    PID.gains(n_joints=3, **best)  # loadable as gains of the 3-joint plant
    summary = (out / "summary.md").read_text()
    assert "| kp[2] |" in summary and "| K[0] |" in summary
    prov = json.loads((out / "tune_provenance.json").read_text())
    assert set(prov["parameters"]["tuning"]["space"]) == {
        g + j for g in ("kp", "kd", "K") for j in JOINTS
    }
    capsys.readouterr()
    rc = cli.main(["tune", "--controller", "ndo_pid", "--per-joint", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--per-joint needs a plant" in err, err


def test_na_smc_per_joint_rbf_gains_equal_scalar_gains_when_equal():
    """NA-SMC with `(n,)` gamma1, width and spread (RBF node arrays `(n, 5)`) steps exactly as
    with the same scalars, and joint-specific values act on their own joint only."""
    from jaxfinger.controllers.base import Nominal, Observation

    ctrl = jf.controllers.get("na_smc")
    n = 3
    nominal = Nominal(jnp.full(n, 1e-3), jnp.full(n, 0.9), jnp.asarray(1e-3))
    obs = Observation(jnp.asarray(0.0), jnp.asarray([0.1, -0.2, 0.3]), jnp.zeros(n),
                      jnp.zeros(n), jnp.asarray([0.5, 0.1, -0.4]), jnp.zeros(n))  # fmt: skip
    scalar = ctrl.default_gains._replace(gamma1=0.5, width=2.0, spread=0.3)
    vector = scalar._replace(gamma1=jnp.full(n, 0.5), width=jnp.full(n, 2.0),
                             spread=jnp.full(n, 0.3))  # fmt: skip

    def two_steps(gains):
        state = ctrl.init(gains, nominal, obs)
        _, state = ctrl.step(gains, nominal, state, obs)
        out, state = ctrl.step(gains, nominal, state, obs)
        return out.tau, state.weights

    tau_s, w_s = jax.jit(two_steps)(scalar)
    tau_v, w_v = jax.jit(two_steps)(vector)
    np.testing.assert_array_equal(tau_s, tau_v)
    np.testing.assert_array_equal(w_s, w_v)
    other = vector._replace(gamma1=jnp.asarray([0.5, 5.0, 0.5]))
    _, w_o = jax.jit(two_steps)(other)
    np.testing.assert_array_equal(np.asarray(w_o)[[0, 2]], np.asarray(w_v)[[0, 2]])
    assert not np.allclose(w_o[1], w_v[1])
