"""`import hamcheck.metrics` must stay light and work without the heavy optional packages."""

import json

from conftest import run_python

HEAVY = ("torch", "jax", "jaxlib", "mujoco", "pinocchio")

_BLOCKER = f"""
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {HEAVY!r}:
            raise ImportError(f"blocked for the test: {{name}}")
        return None
sys.meta_path.insert(0, _Block())
"""


def test_import_pulls_in_no_heavy_module():
    code = f"""
import sys, json
import hamcheck.metrics, hamcheck.metrics.aggregate
print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))
"""
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1]) == []


def test_metrics_work_when_heavy_packages_are_absent():
    code = (
        _BLOCKER
        + """
import numpy as np
from hamcheck import Trajectories
import hamcheck.metrics as M
from hamcheck.metrics.aggregate import GroupedSummary
try:
    import torch
except ImportError:
    pass
else:
    raise SystemExit("the blocker did not block torch")
rng = np.random.default_rng(0)
q, p, tau = rng.normal(size=(3, 4, 20, 2))
tr = Trajectories(q, p, tau, 0.01)
H = M.QuadraticHamiltonian(np.eye(2), np.eye(2))
vals = [M.hamres(tr, H), M.hamres_robust(tr, H), M.power_residual(tr, H),
        M.energy_drift(tr, H), M.rmse(tr, tr)["q"], M.nmse(tr, tr)["p"]]
agg = GroupedSummary(seed=0, n_boot=50)
agg.add("g", {"hamres": vals[0]})
assert agg.summary()[0]["n"] == 4
print("ok", all(v.shape == (4,) for v in vals))
"""
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "True"]


def test_backends_fail_clearly_without_their_package():
    for backend, extra in (("torch", "torch"), ("jax", "jax")):
        code = _BLOCKER + f"import hamcheck.metrics.{backend}_backend\n"
        res = run_python(code)
        assert res.returncode != 0
        assert f"pip install 'hamcheck[{extra}]'" in res.stderr, res.stderr
