"""The public API: what `import jaxfinger` loads, and that `dir(jf)` is `jf.__all__`."""

import subprocess
import sys

import jaxfinger as jf


def test_import_loads_neither_matplotlib_nor_optax():
    code = (
        "import sys, jaxfinger as jf; jf.simulate; jf.make_cost; jf.SimConfig; "
        "print(sorted(m for m in ('matplotlib', 'optax') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_dir_is_all_and_every_public_name_resolves():
    assert sorted(dir(jf)) == sorted(jf.__all__)
    for name in jf.__all__:
        assert getattr(jf, name) is not None, name
    assert jf.tune is jf.tuning.tune
    assert jf.paper.reproduce is jf.paper.report.reproduce


def test_submodules_export_only_public_names():
    for module in (jf.sim, jf.dynamics, jf.sim.rollout, jf.sim.cost, jf.optim.tuning, jf.pso):
        assert all(not n.startswith("_") for n in module.__all__), module.__name__
        assert all(hasattr(module, n) for n in module.__all__), module.__name__
