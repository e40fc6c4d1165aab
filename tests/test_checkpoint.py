"""Specifications of jaxfinger.checkpoint and of resuming jaxfinger.pso.minimize (float64)."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger import checkpoint, pso

LOWER, UPPER = -5.0 * jnp.ones(3), 5.0 * jnp.ones(3)
N_ITER = 30


def sphere(x):
    return jnp.sum((x - jnp.array([1.0, -2.0, 0.5])) ** 2)


def key_data(tree):
    return jax.tree.map(
        lambda x: jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x,
        tree,
    )


def assert_trees_bitwise_equal(a, b):
    la, lb = jax.tree.leaves(key_data(a)), jax.tree.leaves(key_data(b))
    assert jax.tree.structure(key_data(a)) == jax.tree.structure(key_data(b))
    for x, y in zip(la, lb, strict=True):
        assert np.asarray(x).dtype == np.asarray(y).dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def assert_results_equal(a: pso.PSOResult, b: pso.PSOResult):
    assert_trees_bitwise_equal(
        (a.best_position, a.best_fitness, a.history, a.state),
        (b.best_position, b.best_fitness, b.history, b.state),
    )
    assert a.n_iterations_run == b.n_iterations_run
    assert a.stopped_early == b.stopped_early


def interrupt_at(k, exc=KeyboardInterrupt):
    def callback(iteration, state, row):
        if iteration == k:
            raise exc("simulated interrupt")

    return callback


def temp_files(directory):
    return [p for p in os.listdir(directory) if p.endswith(".tmp")]


# -- the file format ----------------------------------------------------------------------------


def test_save_then_load_roundtrips_arrays_both_key_kinds_and_metadata(tmp_path):
    tree = {
        "x": jnp.linspace(0.0, 1.0, 5),
        "flags": jnp.array([True, False]),
        "count": jnp.asarray(3, jnp.int32),
        "typed_key": jax.random.split(jax.random.key(1), 3),
        "raw_key": jax.random.PRNGKey(2),
        "nested": (np.arange(6.0).reshape(2, 3), jnp.float32(0.5)),
    }
    path = tmp_path / "ckpt.npz"
    checkpoint.save(path, tree, metadata={"iteration": 7, "note": "hi", "params": [0.9, 0.4]})
    like = jax.tree.map(jnp.zeros_like, tree)
    like["typed_key"] = jax.random.split(jax.random.key(0), 3)
    loaded, meta = checkpoint.load(path, like)
    assert meta == {"iteration": 7, "note": "hi", "params": [0.9, 0.4]}
    assert checkpoint.load_metadata(path) == meta
    assert jnp.issubdtype(loaded["typed_key"].dtype, jax.dtypes.prng_key)
    assert loaded["raw_key"].dtype == jnp.uint32
    assert_trees_bitwise_equal(loaded, tree)
    # The restored typed keys generate the same numbers.
    np.testing.assert_array_equal(
        jax.random.uniform(loaded["typed_key"][1], (4,)),
        jax.random.uniform(tree["typed_key"][1], (4,)),
    )


def test_load_into_a_template_of_another_structure_or_shape_raises(tmp_path):
    path = tmp_path / "ckpt.npz"
    checkpoint.save(path, {"a": jnp.zeros(3), "b": jnp.zeros(2)})
    with pytest.raises(ValueError, match="leaves"):
        checkpoint.load(path, {"a": jnp.zeros(3)})
    with pytest.raises(ValueError, match="shape"):
        checkpoint.load(path, {"a": jnp.zeros(4), "b": jnp.zeros(2)})
    with pytest.raises(ValueError, match="dtype"):
        checkpoint.load(path, {"a": jnp.zeros(3, jnp.int32), "b": jnp.zeros(2)})


def test_failed_save_keeps_the_previous_checkpoint_and_leaves_no_temp_file(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.npz"
    checkpoint.save(path, {"x": jnp.arange(4.0)}, metadata={"version": 1})
    before = path.read_bytes()

    def broken_write(fh, arrays):
        fh.write(b"PK\x03\x04 half a zip file")  # the new file is partly written...
        raise OSError("disk full")  # ...when the write fails

    monkeypatch.setattr(checkpoint, "_write_npz", broken_write)
    with pytest.raises(OSError, match="disk full"):
        checkpoint.save(path, {"x": jnp.arange(4.0) + 1}, metadata={"version": 2})
    assert path.read_bytes() == before
    loaded, meta = checkpoint.load(path, {"x": jnp.zeros(4)})
    np.testing.assert_array_equal(loaded["x"], jnp.arange(4.0))
    assert meta == {"version": 1}
    assert temp_files(tmp_path) == []


def test_save_interrupted_by_ctrl_c_or_failing_rename_leaves_no_temp_file(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.npz"
    checkpoint.save(path, {"x": jnp.zeros(2)})

    def interrupted(fh, arrays):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(checkpoint, "_write_npz", interrupted)
        with pytest.raises(KeyboardInterrupt):
            checkpoint.save(path, {"x": jnp.ones(2)})
    with monkeypatch.context() as m:
        m.setattr(checkpoint.os, "replace", lambda *a: (_ for _ in ()).throw(OSError("rename")))
        with pytest.raises(OSError, match="rename"):
            checkpoint.save(path, {"x": jnp.ones(2)})
    assert temp_files(tmp_path) == []
    np.testing.assert_array_equal(checkpoint.load(path, {"x": jnp.ones(2)})[0]["x"], [0.0, 0.0])


def test_metadata_that_is_not_json_raises_before_any_file_is_written(tmp_path):
    with pytest.raises(TypeError):
        checkpoint.save(tmp_path / "c.npz", {"x": jnp.zeros(1)}, metadata={"f": object()})
    assert os.listdir(tmp_path) == []


# -- resuming minimize --------------------------------------------------------------------------


@pytest.mark.parametrize("make_key", [jax.random.key, jax.random.PRNGKey], ids=["typed", "raw"])
@pytest.mark.slow
def test_resume_after_keyboard_interrupt_equals_the_uninterrupted_run_bitwise(tmp_path, make_key):
    key = make_key(11)
    path = tmp_path / "pso.npz"
    full = pso.minimize(sphere, LOWER, UPPER, key=key, n_iterations=N_ITER)
    with pytest.raises(KeyboardInterrupt):
        pso.minimize(
            sphere,
            LOWER,
            UPPER,
            key=key,
            n_iterations=N_ITER,
            checkpoint_path=path,
            checkpoint_every=5,
            callback=interrupt_at(13),
        )
    assert checkpoint.load_metadata(path)["iteration"] == 13  # saved on the interrupt
    assert temp_files(tmp_path) == []
    resumed = pso.minimize(
        sphere,
        LOWER,
        UPPER,
        key=key,
        n_iterations=N_ITER,
        checkpoint_path=path,
        checkpoint_every=5,
        resume=True,
    )
    assert_results_equal(resumed, full)
    assert resumed.history.positions.shape == (N_ITER, 20, 3)


@pytest.mark.slow
def test_resume_from_the_last_periodic_checkpoint_after_a_crash_is_exact(tmp_path):
    path = tmp_path / "pso.npz"
    key = jax.random.key(5)
    full = pso.minimize(sphere, LOWER, UPPER, key=key, n_iterations=N_ITER)
    with pytest.raises(RuntimeError):  # a crash is not an interrupt: no save on the way out
        pso.minimize(
            sphere,
            LOWER,
            UPPER,
            key=key,
            n_iterations=N_ITER,
            checkpoint_path=path,
            checkpoint_every=4,
            callback=interrupt_at(11, RuntimeError),
        )
    assert checkpoint.load_metadata(path)["iteration"] == 8
    resumed = pso.minimize(
        sphere, LOWER, UPPER, key=key, n_iterations=N_ITER, checkpoint_path=path, resume=True
    )
    assert_results_equal(resumed, full)


@pytest.mark.slow
def test_running_part_of_the_budget_then_resuming_to_the_full_budget_is_exact(tmp_path):
    # The inertia schedule spans n_iterations, stored in the state, so `stop_after` runs the
    # first iterations of the full schedule, not a shorter schedule.
    path = tmp_path / "pso.npz"
    key = jax.random.key(6)
    full = pso.minimize(sphere, LOWER, UPPER, key=key, n_iterations=N_ITER)
    part = pso.minimize(
        sphere, LOWER, UPPER, key=key, n_iterations=N_ITER, checkpoint_path=path, stop_after=10
    )
    assert part.n_iterations_run == 10 and int(part.state.n_iterations) == N_ITER
    assert_trees_bitwise_equal(part.history, jax.tree.map(lambda x: x[:10], full.history))
    resumed = pso.minimize(
        sphere, LOWER, UPPER, key=key, n_iterations=N_ITER, checkpoint_path=path, resume=True
    )
    assert_results_equal(resumed, full)
    # Resuming a finished run returns it again without iterating.
    again = pso.minimize(
        sphere, LOWER, UPPER, key=key, n_iterations=N_ITER, checkpoint_path=path, resume=True
    )
    assert_results_equal(again, full)


@pytest.mark.slow
def test_resume_with_stall_stopping_stops_where_the_uninterrupted_run_stops(tmp_path):
    path = tmp_path / "pso.npz"
    key = jax.random.key(0)
    kwargs = dict(key=key, n_iterations=200, ftol=1e-3, stall_window=5)
    full = pso.minimize(sphere, LOWER, UPPER, **kwargs)
    assert full.stopped_early
    k = full.n_iterations_run - 3
    with pytest.raises(KeyboardInterrupt):
        pso.minimize(sphere, LOWER, UPPER, checkpoint_path=path, callback=interrupt_at(k), **kwargs)
    resumed = pso.minimize(sphere, LOWER, UPPER, checkpoint_path=path, resume=True, **kwargs)
    assert_results_equal(resumed, full)


@pytest.mark.slow
def test_checkpoints_are_written_every_n_iterations(tmp_path):
    path = tmp_path / "pso.npz"
    seen = []

    def record(iteration, state, row):
        seen.append(checkpoint.load_metadata(path)["iteration"] if path.exists() else None)

    pso.minimize(
        sphere,
        LOWER,
        UPPER,
        key=jax.random.key(1),
        n_iterations=10,
        checkpoint_path=path,
        checkpoint_every=4,
        callback=record,
    )
    # The callback runs before the periodic save of its iteration.
    assert seen == [None, None, None, None, 4, 4, 4, 4, 8, 8]
    assert checkpoint.load_metadata(path)["iteration"] == 10  # final save


@pytest.mark.slow
def test_resume_without_a_checkpoint_file_starts_fresh(tmp_path):
    key = jax.random.key(2)
    fresh = pso.minimize(
        sphere,
        LOWER,
        UPPER,
        key=key,
        n_iterations=N_ITER,
        checkpoint_path=tmp_path / "none.npz",
        resume=True,
    )
    assert_results_equal(fresh, pso.minimize(sphere, LOWER, UPPER, key=key, n_iterations=N_ITER))


@pytest.mark.slow
@pytest.mark.parametrize(
    "change, match",
    [
        (dict(n_iterations=40), "n_iterations"),
        (dict(key=jax.random.key(99)), "init_key"),
        (dict(params=pso.PSOParams(c1=1.0)), "params"),
        (dict(bounds="clip"), "bounds"),
        (dict(upper=6.0 * jnp.ones(3)), "upper"),
    ],
)
def test_resuming_with_different_settings_raises(tmp_path, change, match):
    path = tmp_path / "pso.npz"
    args = dict(lower=LOWER, upper=UPPER, key=jax.random.key(3), n_iterations=N_ITER)
    pso.minimize(sphere, **args, checkpoint_path=path, stop_after=3)
    args.update(change)
    with pytest.raises(ValueError, match=match):
        pso.minimize(sphere, **args, checkpoint_path=path, resume=True)
