"""Specifications of jaxfinger.pso (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger import pso

SPHERE_CENTRE = jnp.array([1.0, -2.0, 0.5])


def sphere(x):
    return jnp.sum((x - SPHERE_CENTRE) ** 2)


def bowl(x):
    return jnp.sum(x**2)


def rosenbrock(x):
    return (1.0 - x[0]) ** 2 + 100.0 * (x[1] - x[0] ** 2) ** 2


def rastrigin(x):
    return 10.0 * x.shape[0] + jnp.sum(x**2 - 10.0 * jnp.cos(2.0 * jnp.pi * x))


SEEDS = jax.random.split(jax.random.key(0), 5)


def assert_results_equal(a: pso.PSOResult, b: pso.PSOResult):
    """Bitwise equality of every array (keys compared through their data)."""

    def data(tree):
        return jax.tree.map(
            lambda x: jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x,
            tree,
        )

    for name in ("best_position", "best_fitness", "history", "state"):
        la, lb = jax.tree.leaves(data(getattr(a, name))), jax.tree.leaves(data(getattr(b, name)))
        assert len(la) == len(lb)
        for x, y in zip(la, lb, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
    assert a.n_iterations_run == b.n_iterations_run
    assert a.stopped_early == b.stopped_early


# -- convergence on known functions -------------------------------------------------------------


@pytest.mark.parametrize(
    "f, lo, hi, x_star, n_particles, n_iterations, f_tol, x_tol",
    [
        # Budgets and tolerances chosen from 200 seeds with the default params: the worst seed
        # reached f = 9e-8 (sphere), 3e-6 (Rosenbrock) and 1e-8 (Rastrigin, whose nearest
        # local minima are at f ~ 1, so f < 0.1 means the global basin was found; with
        # PAPER_PARAMS one seed in 200 ended in one, f = 0.995).
        (sphere, -5.0, 5.0, SPHERE_CENTRE, 20, 60, 1e-6, 1e-3),
        (rosenbrock, -2.0, 2.0, jnp.array([1.0, 1.0]), 30, 150, 1e-2, 1e-1),
        (rastrigin, -5.12, 5.12, jnp.zeros(2), 40, 80, 1e-1, 5e-2),
    ],
    ids=["sphere3", "rosenbrock2", "rastrigin2"],
)
@pytest.mark.slow
def test_minimize_finds_global_minimum_of_test_functions_for_several_seeds(
    f, lo, hi, x_star, n_particles, n_iterations, f_tol, x_tol
):
    dim = x_star.shape[0]
    for key in SEEDS:
        res = pso.minimize(
            f,
            lo * jnp.ones(dim),
            hi * jnp.ones(dim),
            key=key,
            n_particles=n_particles,
            n_iterations=n_iterations,
        )
        assert res.best_fitness < f_tol
        np.testing.assert_allclose(res.best_position, x_star, atol=x_tol)
        np.testing.assert_allclose(res.best_fitness, f(res.best_position), rtol=1e-9, atol=1e-15)
        # The global best never gets worse.
        assert np.all(np.diff(np.asarray(res.history.best_fitness)) <= 0)
        assert res.history.positions.shape == (n_iterations, n_particles, dim)


@pytest.mark.slow
def test_ask_tell_loop_equals_minimize():
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    params = pso.PSOParams()
    state = pso.init(SEEDS[0], lo, hi, 20, params, n_iterations=60)
    for _ in range(60):
        state = pso.tell(state, jax.vmap(sphere)(pso.ask(state)), params)
    res = pso.minimize(sphere, lo, hi, key=SEEDS[0], n_particles=20, n_iterations=60)
    np.testing.assert_allclose(state.global_best_fitness, res.best_fitness, rtol=1e-6)
    np.testing.assert_allclose(pso.best_position(state), res.best_position, atol=1e-6)


# -- determinism --------------------------------------------------------------------------------


@pytest.mark.slow
def test_same_key_gives_bitwise_identical_runs_and_different_keys_differ():
    kwargs = dict(n_particles=20, n_iterations=60)
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    a = pso.minimize(sphere, lo, hi, key=jax.random.key(7), **kwargs)
    b = pso.minimize(sphere, lo, hi, key=jax.random.key(7), **kwargs)
    c = pso.minimize(sphere, lo, hi, key=jax.random.key(8), **kwargs)
    assert_results_equal(a, b)
    assert not np.array_equal(a.history.positions, c.history.positions)
    assert a.best_fitness != c.best_fitness


@pytest.mark.slow
def test_raw_uint32_keys_work_like_typed_keys():
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    typed = pso.minimize(sphere, lo, hi, key=jax.random.key(3), n_iterations=60)
    raw = pso.minimize(sphere, lo, hi, key=jax.random.PRNGKey(3), n_iterations=60)
    np.testing.assert_array_equal(typed.history.positions, raw.history.positions)


# -- failed evaluations -------------------------------------------------------------------------


def poisoned(x):
    """Sphere centred at (0.5, 0.5), but the half-plane x0 > 0 (which holds the unconstrained
    minimum) returns -inf for 0 < x0 <= 0.5 and NaN beyond. A naive PSO would keep -inf as its
    best, or pick NaN through argmin; the best valid point is (0, 0.5) with f = 0.25."""
    f = jnp.sum((x - 0.5) ** 2)
    return jnp.where(x[0] > 0.5, jnp.nan, jnp.where(x[0] > 0.0, -jnp.inf, f))


@pytest.mark.slow
def test_nan_and_inf_fitness_never_become_a_best():
    lo, hi = -jnp.ones(2), jnp.ones(2)
    for key in SEEDS[:3]:
        res = pso.minimize(poisoned, lo, hi, key=key, n_particles=20, n_iterations=60)
        # Half the swarm starts in the poisoned half-plane, so every iteration has NaN/-inf.
        fitness = jax.vmap(jax.vmap(poisoned))(res.history.positions)
        assert not np.all(np.isfinite(fitness[0]))
        assert np.all(np.isfinite(res.history.best_fitness))
        assert res.best_position[0] <= 0.0
        # Personal bests are valid points, or still +inf (a particle that never left the
        # poisoned half-plane keeps its start as "best position" with fitness +inf).
        pbest_f = np.asarray(res.state.best_fitness)
        assert np.all(np.isfinite(pbest_f) | (pbest_f == np.inf))
        assert np.all(np.asarray(res.state.best_position)[np.isfinite(pbest_f), 0] <= 0.0)
        # The valid optimum sits on the poisoned edge, so it is approached from one side only.
        np.testing.assert_allclose(res.best_fitness, 0.25, atol=1e-3)
        np.testing.assert_allclose(res.best_position, [0.0, 0.5], atol=3e-2)


@pytest.mark.slow
def test_tell_with_all_nan_fitness_keeps_bests_at_inf_then_accepts_finite():
    state = pso.init(jax.random.key(0), -jnp.ones(2), jnp.ones(2), 4)
    state = pso.tell(state, jnp.full(4, jnp.nan))
    assert np.all(np.isinf(state.best_fitness)) and np.isinf(state.global_best_fitness)
    state = pso.tell(state, jnp.array([jnp.nan, 3.0, -jnp.inf, 2.0]))
    np.testing.assert_array_equal(state.best_fitness, [np.inf, 3.0, np.inf, 2.0])
    assert state.global_best_fitness == 2.0


# -- bounds -------------------------------------------------------------------------------------


def corner_seeker(x):
    """Minimum outside the box, beyond the corner (1, -1): drives particles into the walls."""
    return jnp.sum((x - jnp.array([3.0, -3.0])) ** 2)


@pytest.mark.parametrize("bounds", pso.BOUNDS_MODES)
@pytest.mark.slow
def test_every_bounds_mode_keeps_every_evaluated_position_inside_the_box(bounds):
    lo, hi = jnp.array([-1.0, -1.0]), jnp.array([1.0, 1.0])
    # v_max_frac = 1 lets particles overshoot by up to a full range, the hardest case.
    params = pso.PSOParams(v_max_frac=1.0)
    res = pso.minimize(
        corner_seeker,
        lo,
        hi,
        key=SEEDS[0],
        n_particles=10,
        n_iterations=40,
        params=params,
        bounds=bounds,
    )
    positions = np.asarray(res.history.positions)
    assert np.all(positions >= np.asarray(lo)) and np.all(positions <= np.asarray(hi))
    assert np.all(res.state.position >= lo) and np.all(res.state.position <= hi)
    # The walls are hit (else the test would prove nothing) and the corner is found.
    assert np.any(positions == 1.0) or np.any(positions > 0.99)
    np.testing.assert_allclose(res.best_position, [1.0, -1.0], atol=0.05)


def test_bounds_modes_move_out_of_range_coordinates_as_documented():
    lo, hi = jnp.array([-1.0, -1.0, -1.0]), jnp.array([1.0, 1.0, 1.0])
    x = jnp.array([[1.3, -1.2, 0.5]])
    v = jnp.array([[0.5, -0.4, 0.1]])
    key = jax.random.key(0)
    apply_bounds = jax.jit(pso._apply_bounds, static_argnums=4)
    xr, vr = apply_bounds(x, v, lo, hi, "reflect", key)
    np.testing.assert_allclose(xr, [[0.7, -0.8, 0.5]], atol=1e-15)
    np.testing.assert_array_equal(vr, [[-0.5, 0.4, 0.1]])  # sign flipped where reflected
    xc, vc = apply_bounds(x, v, lo, hi, "clip", key)
    np.testing.assert_array_equal(xc, [[1.0, -1.0, 0.5]])
    np.testing.assert_array_equal(vc, [[0.0, 0.0, 0.1]])
    xn, vn = apply_bounds(x, v, lo, hi, "random", key)
    assert np.all(np.abs(xn) <= 1.0) and xn[0, 2] == 0.5
    np.testing.assert_array_equal(vn, [[0.0, 0.0, 0.1]])
    # Several widths of overshoot fold back into the box (two reflections: velocity kept).
    xf, vf = apply_bounds(jnp.array([[3.5]]), jnp.array([[2.0]]), lo[:1], hi[:1], "reflect", key)
    np.testing.assert_allclose(xf, [[-0.5]], atol=1e-15)
    np.testing.assert_array_equal(vf, [[2.0]])


# -- log-scale search ---------------------------------------------------------------------------


def log_bowl(x):
    return (jnp.log10(x[0]) + 3.0) ** 2


@pytest.mark.slow
def test_log_scale_search_finds_a_minimum_at_1e_minus_3_quickly():
    res = pso.minimize(
        log_bowl,
        jnp.array([1e-6]),
        jnp.array([1.0]),
        key=SEEDS[0],
        n_particles=10,
        n_iterations=20,
        scale=jnp.array([True]),
    )
    np.testing.assert_allclose(res.best_position, [1e-3], rtol=1e-2)
    # The initial swarm is spread over the decades (log-uniform), not crowded near 1.
    positions = np.asarray(res.history.positions)
    assert np.all((positions >= 1e-6) & (positions <= 1.0))  # every iteration, in the box
    assert np.sum(positions[0] < 1e-3) >= 3
    # The state lives in log10 space, ask() in linear space.
    np.testing.assert_allclose(pso.ask(res.state), 10.0**res.state.position, rtol=1e-12)


@pytest.mark.parametrize(
    "lower, upper, match",
    [([0.0, 1.0], [1.0, 2.0], r"scale\[0\]"), ([1.0, -1.0], [2.0, 2.0], r"scale\[1\]")],
)
def test_log_scale_with_nonpositive_bounds_raises_naming_the_coordinate(lower, upper, match):
    with pytest.raises(ValueError, match=match):
        pso.init(
            jax.random.key(0), jnp.array(lower), jnp.array(upper), 4, scale=jnp.array([True, True])
        )


def test_scale_of_wrong_shape_raises():
    with pytest.raises(ValueError, match="scale"):
        pso.init(jax.random.key(0), jnp.ones(2), 2 * jnp.ones(2), 4, scale=jnp.array([True] * 3))


# -- stall stopping -----------------------------------------------------------------------------


def flat(x):
    return jnp.sum(0.0 * x) + 1.0


@pytest.mark.slow
def test_stall_stopping_stops_early_and_reports_it():
    lo, hi = -jnp.ones(2), jnp.ones(2)
    res = pso.minimize(flat, lo, hi, key=SEEDS[0], n_iterations=50, ftol=1e-12, stall_window=5)
    # Iteration 1 sets the best; after 5 more without improvement the run stops.
    assert res.stopped_early
    assert res.n_iterations_run == 6
    assert res.history.best_fitness.shape == (6,)
    full = pso.minimize(flat, lo, hi, key=SEEDS[0], n_iterations=50)
    assert not full.stopped_early and full.n_iterations_run == 50


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_stall_stopping_applies_exactly_the_documented_rule():
    ftol, window = 1e-3, 5
    res = pso.minimize(
        sphere,
        -5.0 * jnp.ones(3),
        5.0 * jnp.ones(3),
        key=SEEDS[0],
        n_iterations=200,
        ftol=ftol,
        stall_window=window,
    )
    best = np.asarray(res.history.best_fitness)
    k = res.n_iterations_run
    assert res.stopped_early and window < k < 200 and best.shape == (k,)
    improvement = best[:-window] - best[window:]  # improvement[t] = best[t] - best[t + window]
    assert improvement[-1] < ftol  # stalled at the end...
    assert np.all(improvement[:-1] >= ftol)  # ...and not before


# -- batches of swarms --------------------------------------------------------------------------


@pytest.mark.slow
def test_vmapped_batch_of_swarms_equals_swarms_run_one_by_one():
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    c1 = jnp.array([0.8, 1.2, 1.6])
    w_end = jnp.array([0.4, 0.3, 0.2])
    batch = pso.minimize_batch(
        sphere,
        lo,
        hi,
        keys=SEEDS[:3],
        n_particles=20,
        n_iterations=30,
        params=pso.PSOParams(c1=c1, w_end=w_end),
    )
    assert batch.history.positions.shape == (3, 30, 20, 3)
    for s in range(3):
        single = pso.minimize(
            sphere,
            lo,
            hi,
            key=SEEDS[s],
            n_particles=20,
            n_iterations=30,
            params=pso.PSOParams(c1=float(c1[s]), w_end=float(w_end[s])),
        )
        one = jax.tree.map(
            lambda x, s=s: x[s],
            (batch.best_position, batch.best_fitness, batch.history, batch.state),
        )
        assert_results_equal(
            pso.PSOResult(
                *one, n_iterations_run=30, stopped_early=False, compile_time_s=0.0, run_time_s=0.0
            ),
            single,
        )


@pytest.mark.slow
def test_run_is_a_pure_scan_that_can_be_split_in_pieces():
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    params = pso.PSOParams()
    state = pso.init(SEEDS[1], lo, hi, 20, params, n_iterations=30)
    run = jax.jit(pso.run, static_argnums=(0, 3))
    half, hist_a = run(sphere, state, params, 15)
    rest, hist_b = run(sphere, half, params, 15)
    # Two scans of 15 == the host loop of minimize over 30 (same schedule horizon, 30).
    res = pso.minimize(sphere, lo, hi, key=SEEDS[1], n_iterations=30)
    np.testing.assert_array_equal(rest.position, res.state.position)
    np.testing.assert_array_equal(rest.velocity, res.state.velocity)
    np.testing.assert_array_equal(
        jnp.concatenate([hist_a.positions, hist_b.positions]), res.history.positions
    )
    np.testing.assert_array_equal(
        jnp.concatenate([hist_a.best_fitness, hist_b.best_fitness]), res.history.best_fitness
    )


# -- compilation --------------------------------------------------------------------------------


@pytest.mark.slow
def test_second_iteration_and_second_call_do_not_retrace():
    traces = []

    def counted(x):
        traces.append(1)  # runs only while tracing
        return jnp.sum(x**2)

    lo, hi = -jnp.ones(4), jnp.ones(4)
    first = pso.minimize(counted, lo, hi, key=jax.random.key(0), n_particles=8, n_iterations=5)
    assert len(traces) == 1
    second = pso.minimize(counted, lo, hi, key=jax.random.key(1), n_particles=8, n_iterations=7)
    assert len(traces) == 1
    assert second.compile_time_s < first.compile_time_s
    assert second.n_iterations_run == 7


# -- progress -----------------------------------------------------------------------------------


def test_progress_is_silent_when_off_and_reports_every_iteration_when_on(capsys):
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    pso.minimize(sphere, lo, hi, key=jax.random.key(0), n_iterations=5)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    pso.minimize(sphere, lo, hi, key=jax.random.key(0), n_iterations=5, progress=True)
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.strip().splitlines()  # not a TTY: one plain line per iteration
    assert len(lines) == 5
    assert "5/5" in lines[-1] and "best" in lines[-1] and "mean" in lines[-1]
    assert "ETA" in lines[-1] and "elapsed" in lines[-1]


def test_progress_rewrites_one_line_on_a_terminal():
    import io

    from jaxfinger import progress

    stream = io.StringIO()
    bar = progress.Progress(total=3, stream=stream, in_place=True)
    for i in range(1, 4):
        bar.update(i, best=1.0 / i, mean=2.0)
    bar.close()
    text = stream.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n") and text.count("\n") == 1
    assert "3/3" in text.split("\r")[-1]
    assert progress.format_duration(3725) == "1:02:05"


# -- validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_particles=0), "n_particles"),
        (dict(n_particles=2.5), "n_particles"),
        (dict(n_iterations=0), "n_iterations"),
        (dict(lower=jnp.array([0.0, 2.0]), upper=jnp.array([1.0, 2.0])), r"lower\[1\]"),
        (dict(params=pso.PSOParams(w_start=1.5)), r"w_start.*\[0, 1\.2\]"),
        (dict(params=pso.PSOParams(w_end=-0.1)), r"w_end.*\[0, 1\.2\]"),
        (dict(params=pso.PSOParams(c1=-1.0)), r"c1.*>= 0"),
        (dict(params=pso.PSOParams(c2=-0.5)), r"c2.*>= 0"),
        (dict(params=pso.PSOParams(v_max_frac=0.0)), "v_max_frac"),
        (dict(bounds="wrap"), r"bounds.*'reflect', 'clip', 'random'"),
        (dict(stall_window=0), "stall_window"),
        (dict(ftol=-1.0), "ftol"),
        (dict(checkpoint_every=5), "checkpoint_path"),
        (dict(resume=True), "checkpoint_path"),
        (dict(stop_after=99), "stop_after"),
    ],
)
def test_bad_inputs_raise_value_error_naming_the_parameter(kwargs, match):
    args = dict(lower=-jnp.ones(2), upper=jnp.ones(2), key=jax.random.key(0), n_iterations=5)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        pso.minimize(bowl, **args)


def test_f_returning_a_non_scalar_raises():
    with pytest.raises(ValueError, match="scalar"):
        pso.minimize(lambda x: x, -jnp.ones(2), jnp.ones(2), key=jax.random.key(0), n_iterations=2)


# -- hyperparameter sets ------------------------------------------------------------------------


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_paper_params_are_the_papers_and_reproduce_the_old_default_bit_for_bit():
    # Pei & Cheng 2025 Sec. 4: inertia 0.9 -> 0.4, c1 = 0.8, c2 = 0.5 (clamp 0.2: ours).
    assert pso.PAPER_PARAMS == (0.9, 0.4, 0.8, 0.5, 0.2)
    assert pso.CONSTRICTION_PARAMS == (0.7298, 0.7298, 1.49618, 1.49618, 0.2)
    assert pso.DEFAULT_PARAMS == pso.PSOParams() == (0.9, 0.4, 1.49618, 1.49618, 0.2)
    # Clerc-Kennedy: chi = 2 / |2 - phi - sqrt(phi^2 - 4 phi)| with phi = 4.1; c = chi phi / 2.
    phi = 4.1
    chi = 2.0 / abs(2.0 - phi - np.sqrt(phi**2 - 4.0 * phi))
    np.testing.assert_allclose(pso.CONSTRICTION_PARAMS.w_start, chi, atol=5e-5)
    np.testing.assert_allclose(pso.CONSTRICTION_PARAMS.c1, chi * phi / 2.0, atol=5e-5)
    lo, hi = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
    kwargs = dict(key=jax.random.key(4), n_particles=10, n_iterations=8)
    old = pso.minimize(sphere, lo, hi, params=pso.PSOParams(0.9, 0.4, 0.8, 0.5, 0.2), **kwargs)
    assert_results_equal(pso.minimize(sphere, lo, hi, params=pso.PAPER_PARAMS, **kwargs), old)
    new = pso.minimize(sphere, lo, hi, **kwargs)  # the default moves the swarm differently
    assert not np.array_equal(new.history.positions[1:], old.history.positions[1:])


def _shifted_rastrigin(x, o):
    return rastrigin(x - o)


def _shifted_bowl(x, o):
    return bowl(x - o)


@pytest.mark.slow
def test_default_params_converge_on_2d_rastrigin():
    """16 swarms; budget from 400 seeds (6 % of seeds end in a local minimum, f ~ 1, with the
    default params, 14 % with PAPER_PARAMS; median f = 4e-7)."""
    keys = jax.random.split(jax.random.key(11), 16)
    o = jnp.array([1.3, -0.7])  # off-centre optimum: no help from a bias to the box centre
    lo, hi = -5.12 * jnp.ones(2), 5.12 * jnp.ones(2)
    r = pso.minimize_batch(
        _shifted_rastrigin, lo, hi, keys=keys, data=(o,), n_particles=20, n_iterations=60
    )
    best = np.asarray(r.best_fitness)
    assert np.median(best) < 1e-4
    found = best < 0.5  # the global basin (the nearest local minima have f ~ 1)
    assert np.sum(found) >= 14
    np.testing.assert_allclose(
        np.asarray(r.best_position)[found], np.broadcast_to(o, (int(np.sum(found)), 2)), atol=1e-2
    )


@pytest.mark.slow
def test_default_params_beat_the_papers_on_30d_sphere_at_equal_budget():
    # The measured reason for the default (benchmarks/pso_functions.py): in 30-D the paper's
    # small c1 = 0.8, c2 = 0.5 stall. Every default swarm ends below every paper swarm.
    keys = jax.random.split(jax.random.key(123), 8)
    o = jnp.linspace(-2.0, 2.0, 30)
    both = pso.PSOParams(
        *[
            jnp.array([d] * 8 + [p] * 8)
            for d, p in zip(pso.DEFAULT_PARAMS, pso.PAPER_PARAMS, strict=True)
        ]
    )
    res = pso.minimize_batch(
        _shifted_bowl,
        -5.12 * jnp.ones(30),
        5.12 * jnp.ones(30),
        keys=jnp.concatenate([keys, keys]),
        data=(o,),
        n_particles=20,
        n_iterations=100,
        params=both,
    )
    best = np.asarray(res.best_fitness)
    assert np.max(best[:8]) < np.min(best[8:])
