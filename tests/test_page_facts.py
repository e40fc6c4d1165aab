"""The committed docs/benchmarks/page_facts.json (figures docs/model.md and docs/tendons.md
insert) equals what benchmarks/page_facts.py computes now: a code change that moves a figure on
those pages fails here. The cheap facts only; the substep counts and the unpowered fall are
checked by tests/test_benchmarks.py, which runs the whole script."""

import importlib.util
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("_page_facts", ROOT / "benchmarks/page_facts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def assert_same(now, committed, path="facts"):
    """`now` is a subset of `committed`, equal to 1e-9 relative (floats) or exactly."""
    if isinstance(now, dict):
        for key, value in now.items():
            assert key in committed, f"{path}.{key} is not in the committed file"
            assert_same(value, committed[key], f"{path}.{key}")
    elif isinstance(now, list):
        assert len(now) == len(committed), path
        for i, (a, b) in enumerate(zip(now, committed, strict=True)):
            assert_same(a, b, f"{path}[{i}]")
    elif isinstance(now, float):
        np.testing.assert_allclose(now, committed, rtol=1e-9, atol=1e-12, err_msg=path)
    else:
        assert now == committed, path


def test_committed_page_facts_are_what_the_code_computes_now():
    committed = json.loads((ROOT / "docs/benchmarks/page_facts.json").read_text())["facts"]
    assert_same(_script().compute(slow=False), committed)


def test_the_comparison_catches_a_moved_figure():
    committed = {"a": {"b": [1.0, 2.0]}}
    assert_same({"a": {"b": [1.0, 2.0]}}, committed)
    try:
        assert_same({"a": {"b": [1.0, 2.001]}}, committed)
    except AssertionError:
        return
    raise AssertionError("a moved figure went unnoticed")
