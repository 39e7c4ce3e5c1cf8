"""solver.accuracy: the mesh it chooses from the measured convergence table, and that the
chosen mesh meets the target (with the rows' a-posteriori estimate saying so)."""
import numpy as np
import pytest

import casmem
from casmem.model import config as cfgmod
from casmem.transcription.mesh import CONVERGENCE, mesh_for_accuracy, predicted_error


def test_accuracy_chooses_the_mesh_and_refuses_a_different_one():
    res = cfgmod.resolve({}, {"solver.accuracy": 1e-8})
    assert (res["mesh"]["intervals"], res["mesh"]["degree"]) == mesh_for_accuracy(1e-8)
    assert cfgmod.resolve(res) == res                       # a resolved config reads back
    with pytest.raises(cfgmod.ConfigError, match=r"^mesh.intervals: .*solver.accuracy"):
        cfgmod.resolve({}, {"solver.accuracy": 1e-8, "mesh.intervals": 100})
    assert cfgmod.resolve({})["mesh"]["intervals"] == 120 and cfgmod.resolve({})["mesh"]["degree"] == 4


def test_tighter_targets_cost_more_and_are_predicted_to_be_met():
    costs = []
    for acc in 10.0 ** -np.arange(3, 11):
        n, d = mesh_for_accuracy(acc)
        assert d in CONVERGENCE and predicted_error(n, d) <= acc
        costs.append(n * (d + 6) ** 2)
    assert costs == sorted(costs)


@pytest.mark.parametrize("acc", [1e-5, 1e-7])
def test_the_chosen_mesh_meets_the_target(acc):
    flat = {"membrane.tension": 0.02, "coat.area": 10000.0}
    cfg = {"name": "acc", "scan": {"parameter": "coat.area", "start": 9900, "stop": 10000, "steps": 2}}
    # the reference: 80 x 6 (H(0) within 1e-10 at the worst measured scene), a Newton step
    # (converged past IPOPT's tolerance, which alone leaves ~1e-9 in H(0))
    ref = casmem.scan(cfg, set=dict(flat, **{"mesh.intervals": 80, "mesh.degree": 6})).equilibria[-1]
    run = casmem.scan(dict(cfg, solver={"accuracy": acc}), set=flat)
    assert ref.solution.solver == run.equilibria[-1].solution.solver == "newton"
    eq = run.equilibria[-1]
    true = abs(eq.tip_curvature_per_nm / ref.tip_curvature_per_nm - 1)
    est = run.rows[-1]["h0_error_estimate"]
    assert true < acc and 0.5 < est / true < 2.0, (true, est)
