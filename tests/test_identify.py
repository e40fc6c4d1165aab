"""System identification (`jaxfinger.identify`): recordings, the fit, its uncertainty, files.

Synthetic experiments on the 1-joint `finger()`: 0.5 s of a multisine at 1 kHz, the truth a
perturbed preset, measurement noise 1e-4 rad from explicit keys, the fit started from the
(wrong) nominal preset.
"""

from __future__ import annotations

import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.identify import fit, parameters, response
from jaxfinger.identify.recording import Recording

NOISE = 1e-4  # rad
FREE = ("tendon_stiffness", "tendon_damping", "link_damping")


def _true(plant):
    return plant._replace(
        tendon_stiffness=plant.tendon_stiffness * 1.3,
        tendon_damping=plant.tendon_damping * 0.7,
        link_damping=plant.link_damping * 1.2,
    )


@pytest.fixture(scope="module")
def experiment():
    """(nominal plant, true plant, t, tau, noise-free q, theta) of a 0.5 s multisine."""
    plant = jf.plants.finger()
    true = _true(plant)
    t, tau = jf.identify.excitation(true, t_final=0.5)
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    st0 = response.initial_state(true, jnp.asarray([0.6]), jnp.zeros(1))
    q, theta = response.angles(true, st0, jnp.asarray(tau), 1e-3, sub)
    return plant, true, t, tau, np.asarray(q), np.asarray(theta)


def _noisy(experiment, seed, theta=False):
    _, _, t, tau, q, th = experiment
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    noisy = q + NOISE * np.asarray(jax.random.normal(k1, q.shape))
    noisy_th = th + NOISE * np.asarray(jax.random.normal(k2, th.shape)) if theta else None
    return Recording(t, tau, noisy, theta=noisy_th)


def test_the_truth_is_recovered_within_three_standard_errors(experiment):
    plant, true, *_ = experiment
    ident = jf.identify(plant, [_noisy(experiment, 0)], free=FREE)
    assert ident.converged and ident.iterations < 20
    for name in FREE:
        truth = np.asarray(getattr(true, name))
        start = np.asarray(getattr(plant, name))
        assert np.all(np.abs(start - truth) > 0.15 * truth)  # a wrong start
        err = ident.values[name] - truth
        assert np.all(np.abs(err) < 3 * ident.std[name]), (name, err, ident.std[name])
        assert np.all(np.abs(err) < 0.02 * truth), name
        lo, hi = ident.ci95[name]
        assert np.all(lo < ident.values[name]) and np.all(ident.values[name] < hi)
    assert ident.rms["q"] == pytest.approx(NOISE, rel=0.1)
    assert ident.noise["q"] == pytest.approx(NOISE, rel=0.2)
    np.testing.assert_allclose(np.diag(ident.correlation), 1.0)
    assert ident.plant.tendon_stiffness == pytest.approx(ident.values["tendon_stiffness"])


def test_the_95_percent_intervals_cover_the_truth_over_noise_seeds(experiment):
    plant, true, *_ = experiment
    covered = total = 0
    for seed in range(10):
        ident = jf.identify(plant, [_noisy(experiment, 100 + seed)], free=FREE)
        for name in FREE:
            lo, hi = ident.ci95[name]
            truth = np.asarray(getattr(true, name))
            covered += int(np.sum((lo <= truth) & (truth <= hi)))
            total += truth.size
    assert covered >= 0.8 * total, (covered, total)


@pytest.mark.slow
def test_several_recordings_with_motor_angles_and_a_torque_offset(experiment):
    plant, true, t, tau, *_ = experiment
    # The second experiment: the same torque reversed about its mean, from another angle.
    tau2 = 2 * tau.mean(0) - tau
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    offset = np.array([0.004])
    st0 = response.initial_state(true, jnp.asarray([0.7]), jnp.zeros(1))
    recs = []
    for seed, u in enumerate((tau, tau2)):
        q, th = response.angles(true, st0, jnp.asarray(u + offset), 1e-3, sub)
        k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
        recs.append(
            Recording(
                t,
                u,
                np.asarray(q) + NOISE * np.asarray(jax.random.normal(k1, q.shape)),
                theta=np.asarray(th) + NOISE * np.asarray(jax.random.normal(k2, th.shape)),
            )
        )
    ident = jf.identify(plant, recs, free=(*FREE, "torque_offset"))
    assert set(ident.rms) == {"q", "theta"}
    assert len(ident.initial_states) == 2
    assert abs(ident.values["torque_offset"][0] - offset[0]) < 3 * ident.std["torque_offset"][0]
    for name in FREE:
        truth = np.asarray(getattr(true, name))
        assert np.all(np.abs(ident.values[name] - truth) < 3 * ident.std[name]), name


@pytest.mark.slow
def test_the_jacobian_equals_central_finite_differences(experiment):
    plant = experiment[0]
    rec = _noisy(experiment, 1).segment(0, 120)
    lay = parameters.layout(plant, FREE, (), 1, 1, False)
    res_fn, jac_fn = fit._compiled(lay, ((rec.dt, 2, False),), "rk4")
    z = np.concatenate(
        [parameters.start_values(plant, lay, {}), fit._start_state(plant, rec, False)]
    )
    data = ((jnp.asarray(rec.tau), jnp.asarray(rec.q), None),)
    J, r = jac_fn(jnp.asarray(z), plant, data)
    np.testing.assert_allclose(r, res_fn(jnp.asarray(z), plant, data), rtol=0, atol=1e-15)
    for i in range(z.size):
        h = 1e-6 * max(1.0, abs(z[i]))
        zp, zm = z.copy(), z.copy()
        zp[i] += h
        zm[i] -= h
        fd = (res_fn(jnp.asarray(zp), plant, data) - res_fn(jnp.asarray(zm), plant, data)) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-5, atol=1e-9 * np.max(np.abs(fd)) + 1e-12)


@pytest.mark.slow
def test_a_parameter_with_no_effect_on_the_angles_is_named_in_a_warning(experiment):
    plant = experiment[0]
    with pytest.warns(RuntimeWarning, match=r"not identifiable.*jbar"):
        ident = jf.identify(plant, [_noisy(experiment, 2)], free=("tendon_stiffness", "jbar"))
    assert np.isinf(ident.std["jbar"]).all()
    assert np.isfinite(ident.std["tendon_stiffness"]).all()
    assert "jbar" in ident.not_identifiable


@pytest.mark.slow
def test_an_identifiable_fit_gives_no_warning(experiment):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        jf.identify(experiment[0], [_noisy(experiment, 3)], free=("tendon_stiffness",))


def test_bounds_are_respected(experiment):
    plant = experiment[0]
    ident = jf.identify(
        plant, [_noisy(experiment, 4)], free=FREE, bounds={"tendon_stiffness": (1.0, 6.0)}
    )
    assert ident.values["tendon_stiffness"][0] <= 6.0 + 1e-9


@pytest.mark.slow
def test_held_out_recordings_are_fitted_with_the_identified_plant(experiment):
    plant = experiment[0]
    train, held = _noisy(experiment, 5), _noisy(experiment, 6).segment(100, 400)
    ident = jf.identify(plant, [train], free=FREE, validation=[held])
    assert ident.validation_rms["q"] == pytest.approx(NOISE, rel=0.2)


def test_save_writes_identified_json_and_a_plant_file_that_loads(experiment, tmp_path):
    plant = experiment[0]
    ident = jf.identify("finger", [_noisy(experiment, 7)], free=FREE)
    ident.save(tmp_path)
    record = json.loads((tmp_path / "identified.json").read_text())
    assert record["plant"] == "finger" and record["free"] == list(FREE)
    entry = record["parameters"]["tendon_stiffness"]
    assert set(entry) >= {"value", "std", "start", "ci95"} and len(entry["value"]) == 1
    assert entry["start"] == pytest.approx(np.asarray(plant.tendon_stiffness).tolist())
    assert set(record["fit"]["rms"]) == {"q"} and record["converged"] is True
    assert np.asarray(record["correlation"]).shape == (3, 3)
    loaded = jf.plants.load(tmp_path / "plant.json")
    leaves = jax.tree_util.tree_leaves
    for a, b in zip(leaves(loaded), leaves(ident.plant), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_rigid_plant_file_keeps_its_infinite_stiffness(tmp_path):
    jf.plants.save(jf.plants.liu(), tmp_path / "liu.json")
    assert np.isinf(np.asarray(jf.plants.load(tmp_path / "liu.json").tendon_stiffness)).all()


def test_recordings_round_trip_through_csv_and_npz(experiment, tmp_path):
    rec = _noisy(experiment, 8, theta=True).segment(0, 50)
    for name in ("run.csv", "run.npz"):
        rec.save(tmp_path / name)
        back = jf.identify.load(tmp_path / name)
        for field in ("t", "tau", "q", "theta"):
            np.testing.assert_array_equal(getattr(back, field), getattr(rec, field))
        assert back.qd is None and back.name == name


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,tau_0\n0,1\n0.001,1\n0.002,1\n", "missing column q_0"),
        ("t,tau_0,q_0,q_2\n0,1,0,0\n0.001,1,0,0\n0.002,1,0,0\n", "missing column q_1"),
        ("tau_0,q_0\n1,0\n1,0\n1,0\n", "missing column t"),
        ("t,tau_0,q_0\n0,1,0\n0.001,1,0\n0.003,1,0\n", "t must be uniform"),
        ("t,tau_0,q_0\n0,1,0\n0.001,1,nan\n0.002,1,0\n", "q has a non-finite value"),
        ("t,tau_0,q_0\n0,1,0\n0.001,1,x\n0.002,1,0\n", "not a number"),
        ("t,tau_0,q_0\n0,1,0\n0.001,1\n0.002,1,0\n", "row 3 has 2 values"),
    ],
)
def test_bad_files_give_one_line_errors_naming_the_file(tmp_path, text, message):
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError, match=message) as err:
        jf.identify.load(path)
    assert "\n" not in str(err.value) and "bad.csv" in str(err.value)


def test_a_recording_with_the_wrong_joint_count_is_refused(experiment):
    t = np.arange(10) * 1e-3
    rec = Recording(t, np.zeros((10, 3)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="q has 3 joints, the plant has 1"):
        jf.identify(experiment[0], rec, free=FREE)


def test_recording_validation_names_the_field():
    t = np.arange(5) * 1e-3
    with pytest.raises(ValueError, match="tau has 4 samples"):
        Recording(t, np.zeros((4, 1)), np.zeros((5, 1)))
    with pytest.raises(ValueError, match="theta has 2 columns"):
        Recording(t, np.zeros((5, 1)), np.zeros((5, 1)), theta=np.zeros((5, 2)))
    with pytest.raises(ValueError, match="t must have shape"):
        Recording(t[:2], np.zeros((2, 1)), np.zeros((2, 1)))


def test_unknown_or_bad_free_parameters_are_refused(experiment):
    rec = _noisy(experiment, 9)
    with pytest.raises(ValueError, match="no parameter 'stiffness'"):
        jf.identify(experiment[0], rec, free=("stiffness",))
    with pytest.raises(ValueError, match="start must be > 0"):
        jf.identify(experiment[0], rec, free=("tendon_damping",), start={"tendon_damping": 0.0})


@pytest.mark.slow
def test_the_open_loop_matches_the_tendon_plants_own_open_loop():
    tp = jf.plants.get("finger_tendon")
    m = jf.tendons.n_tendons(tp)
    st0 = jf.tendons.rest_state(tp, jnp.asarray([0.3]), jnp.zeros(1))
    u = 0.02 * jnp.sin(jnp.arange(60)[:, None] * 0.1 + jnp.arange(m)) + 0.01
    sub = jf.tendons.recommended_substeps(tp, 1e-3)
    q, theta = response.angles(tp, st0, u, 1e-3, sub)
    states, _ = jf.tendon_rollout.open_loop(tp, st0, u[:-1], 1e-3, sub)
    np.testing.assert_allclose(q, states.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(theta, states.theta, rtol=0, atol=1e-13)
    lay = parameters.layout(tp, ("link_damping", "tendon_stiffness"), (), m, 1, False)
    assert [(b.path, b.width) for b in lay.blocks] == [
        ("link.link_damping", 1),
        ("tendon_stiffness", m),
    ]


@pytest.mark.slow
def test_finite_difference_jacobians_reach_the_same_fit(experiment):
    plant, rec = experiment[0], _noisy(experiment, 10).segment(0, 200)
    auto = jf.identify(plant, rec, free=("tendon_stiffness", "link_damping"))
    fd = jf.identify(
        plant, rec, free=("tendon_stiffness", "link_damping"), jacobian="finite_differences"
    )
    for name in auto.free:
        assert np.all(np.abs(fd.values[name] - auto.values[name]) < 0.05 * auto.std[name]), name
    with pytest.raises(ValueError, match="jacobian must be"):
        jf.identify(plant, rec, free=("tendon_stiffness",), jacobian="central")


@pytest.mark.slow
def test_a_tendon_plant_is_identified_too():
    tp = jf.plants.get("finger_tendon")
    m = jf.tendons.n_tendons(tp)
    true = tp._replace(
        tendon_stiffness=tp.tendon_stiffness * 1.2,
        link=tp.link._replace(link_damping=tp.link.link_damping * 1.3),
    )
    st0 = jf.tendons.rest_state(true, jnp.asarray([0.5]), jnp.zeros(1))
    hold = np.asarray(jf.tendons.tension(true, st0) * true.pulley_radius)  # N m per motor
    t = np.arange(300) * 1e-3
    shape = np.stack([jf.identify.multisine(t, 1, 40, 12, 1.0, j / m) for j in range(m)], 1)
    tau = hold * (1 + 0.2 * shape)
    q, _ = response.angles(true, st0, jnp.asarray(tau), 1e-3, 2)
    noise = NOISE * np.asarray(jax.random.normal(jax.random.PRNGKey(0), q.shape))
    free = ("tendon_stiffness", "link_damping")
    ident = jf.identify(tp, Recording(t, tau, np.asarray(q) + noise), free, shared=free[:1])
    assert ident.converged
    for name, truth in (
        ("tendon_stiffness", true.tendon_stiffness),
        ("link_damping", true.link.link_damping),
    ):
        assert np.all(np.abs(ident.values[name] - np.asarray(truth)) < 3 * ident.std[name]), name
    assert ident.plant.link.link_damping == pytest.approx(ident.values["link_damping"])


def test_a_second_fit_of_the_same_shapes_compiles_nothing(experiment):
    plant = experiment[0]
    free = ("tendon_damping",)
    rec = _noisy(experiment, 11)
    first = jf.identify(plant, rec, free=free)
    lay = parameters.layout(plant, free, (), 1, 1, False)
    res_fn, jac_fn = fit._compiled(lay, ((rec.dt, first.substeps, False),), "rk4")
    sizes = (res_fn._cache_size(), jac_fn._cache_size())
    other = plant._replace(link_damping=plant.link_damping * 2)  # another plant, same shapes
    jf.identify(other, _noisy(experiment, 12), free=free)
    assert (res_fn._cache_size(), jac_fn._cache_size()) == sizes == (1, 1)


def test_solver_options_of_shooting_and_starts_are_checked():
    with pytest.raises(ValueError, match="segment_length must be an int >= 10"):
        jf.identify.Solver(segment_length=5)
    with pytest.raises(ValueError, match="continuity_weight must be finite and > 0"):
        jf.identify.Solver(segment_length=50, continuity_weight=0.0)
    with pytest.raises(ValueError, match="random starts need an explicit key"):
        jf.identify.Solver(starts=3)
    with pytest.raises(ValueError, match=r"starts must be in \[1, 1024\]"):
        jf.identify.Solver(starts=0)
    with pytest.raises(ValueError, match="starts must be a count"):
        jf.identify.Solver(starts=["tendon_stiffness"])


def test_segments_cover_every_sample_once():
    from jaxfinger.identify import shooting

    for n, length in ((500, 100), (537, 100), (99, 100), (250, 120)):
        pl = shooting.plan(n, length)
        rows = (pl.starts[:, None] + np.arange(pl.padded)[None, :]).ravel()[pl.valid()]
        np.testing.assert_array_equal(rows, np.arange(n))
        assert pl.padded < 2 * length or pl.n_segments == 1


@pytest.mark.slow
def test_multiple_shooting_recovers_the_truth_and_agrees_with_single_shooting(experiment):
    # The record drifts (open loop from 0.6 rad, the finger moves to ~1.2 rad in 0.5 s).
    plant, true = experiment[:2]
    rec = _noisy(experiment, 13, theta=True)
    assert np.ptp(rec.q) > 0.4
    single = jf.identify(plant, rec, free=FREE)
    multi = jf.identify(plant, rec, free=FREE, solver=jf.identify.Solver(segment_length=100))
    assert multi.converged and single.continuity_gap is None
    assert multi.continuity_gap < 1e-7  # rad: the segments join up
    for name in FREE:
        truth = np.asarray(getattr(true, name))
        assert np.all(np.abs(multi.values[name] - truth) < 3 * multi.std[name]), name
        assert np.all(np.abs(multi.values[name] - single.values[name]) < 0.1 * single.std[name])
        np.testing.assert_allclose(multi.std[name], single.std[name], rtol=0.05)
    assert multi.rms["q"] == pytest.approx(single.rms["q"], rel=0.02)
    assert set(multi.rms) == {"q", "theta"}
    np.testing.assert_allclose(multi.fitted[0]["q"], single.fitted[0]["q"], rtol=0, atol=1e-6)
    assert len(multi.initial_states) == 1 and multi.covariance.shape == single.covariance.shape


@pytest.mark.slow
def test_several_starts_in_one_program_return_the_best_of_the_runs_one_by_one(experiment):
    plant = experiment[0]
    rec = _noisy(experiment, 14).segment(0, 300)
    k, c = np.asarray(plant.tendon_stiffness), np.asarray(plant.link_damping)
    starts = [{}, {"tendon_stiffness": 0.05 * k, "link_damping": 0.1 * c}, {"link_damping": 2 * c}]
    alone = [jf.identify(plant, rec, free=FREE, start=d).history[-1] for d in starts]
    ident = jf.identify(plant, rec, free=FREE, solver=jf.identify.Solver(starts=starts))
    costs = np.array([s["cost"] for s in ident.starts])
    assert len(ident.starts) == 3 and sum(s["best"] for s in ident.starts) == 1
    assert ident.starts[int(np.argmin(costs))]["best"]
    assert ident.history[-1] <= min(alone) * (1 + 1e-9)
    assert np.min(costs) <= min(alone) * (1 + 1e-6)  # the vmapped runs reach the host loop's
    for run, cost in zip(ident.starts, alone, strict=True):
        if run["converged"] and cost < 2 * min(alone):
            assert run["cost"] == pytest.approx(cost, rel=1e-6)
    assert len(ident.as_dict()["starts"]) == 3
    # Random starts: reproducible from the key, the given start first.
    solver = jf.identify.Solver(starts=3, key=jax.random.key(1))
    a = jf.identify(plant, rec, free=FREE, solver=solver)
    b = jf.identify(plant, rec, free=FREE, solver=solver)
    assert [s["start"] for s in a.starts] == [s["start"] for s in b.starts]
    assert a.starts[0]["start"][0] == pytest.approx(float(k[0]))
    assert len({tuple(s["start"]) for s in a.starts}) == 3
