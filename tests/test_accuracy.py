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
        cfgmod.resolve({}, {"solver.accuracy": 1e-8, "mesh.intervals": 16})
    with pytest.raises(cfgmod.ConfigError, match=r"^mesh.degree: .*solver.accuracy"):
        cfgmod.resolve({}, {"solver.accuracy": 1e-8, "mesh.degree": 2})
    # more intervals are the mesh fit_mesh refined for a scene: kept
    assert cfgmod.resolve({}, {"solver.accuracy": 1e-8, "mesh.intervals": 100})["mesh"]["intervals"] == 100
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


def test_the_target_holds_where_the_table_s_mesh_misses_it():
    """A 1 pN/nm, 1,600 nm patch (outside the five scenes of the convergence table): the
    table's mesh for 1e-6 gives ~2e-5 in H(0); fit_mesh refines it on the first step's
    a-posteriori estimate, and the scan's H(0) meets the target against a 320 x 6 reference."""
    flat = {"membrane.tension": 1.0, "membrane.patch_radius": 1600.0}
    cfg = {"name": "acc", "scan": {"parameter": "coat.area", "start": 5000, "stop": 10000, "steps": 6}}
    ref = casmem.scan(cfg, set=dict(flat, **{"mesh.intervals": 320, "mesh.degree": 6})).equilibria[-1]
    notes = []
    run = casmem.scan(dict(cfg, solver={"accuracy": 1e-6}), set=flat, out=None, notice=notes.append)
    n_table = mesh_for_accuracy(1e-6)[0]
    assert run.config["mesh"]["intervals"] > n_table
    assert any("refined" in n for n in notes)
    for eq in run.equilibria[1:]:
        assert eq.success
    true = abs(run.equilibria[-1].tip_curvature_per_nm / ref.tip_curvature_per_nm - 1)
    assert true < 1e-6 and "not met" not in run.message
    # the table's own mesh misses it here (what the fit is for)
    plain = casmem.scan(cfg, set=dict(flat, **{"mesh.intervals": n_table, "mesh.degree": mesh_for_accuracy(1e-6)[1]}))
    assert abs(plain.equilibria[-1].tip_curvature_per_nm / ref.tip_curvature_per_nm - 1) > 1e-6
