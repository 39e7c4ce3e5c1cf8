"""solver.accuracy on closed vesicles: rows meet the tolerance against the shape equations
(casmem.verify.bvp_vesicle, solve_bvp at 1e-10, started from its own spheroid), the estimate is
within 3x of the true error, and a fixed mesh that misses the tolerance says so."""
import functools

import pytest

import casmem
from casmem.verify.bvp_vesicle import solve_vesicle

CFG = "configs/vesicle-prolate.yaml"
SCENE = {"membrane.spontaneous_curvature": 0.005, "vesicle.reduced_volume": 0.85, "scan.start": 0.85,
         "scan.stop": 0.8, "scan.steps": 2}          # c0 = 2 C R0 = 1 (R0 = 100 nm)


@functools.lru_cache(maxsize=None)        # the same two volumes in every test
def truth(v):
    r = solve_vesicle(v, c0=1.0, branch="prolate", tol=1e-10, area_nm2=125663.706, k_pN_nm=320.0)
    assert r.status == "ok"
    return r


@pytest.mark.parametrize("tol", [pytest.param(1e-4, marks=pytest.mark.slow), 1e-6, 1e-8])
def test_vesicle_rows_meet_the_tolerance(tol):
    """H at the first pole against the BVP's (measured: errors 4.0e-6 / 1.7e-8 / 1.1e-9 at
    1e-4 / 1e-6 / 1e-8, estimates 3.7e-6 / 1.6e-8 / 1.3e-9); the energy's error stays at the
    BVP's own ~7e-10 on every mesh, so it is held to max(tol, 2e-9)."""
    run = casmem.scan(CFG, set=dict(SCENE, **{"solver.accuracy": tol}))
    assert run.success
    for eq in run.equilibria:
        row, r = eq.row(), truth(eq.value)
        err = abs(row["tip_curvature_per_nm"] / r.H[0] - 1)
        assert err <= tol
        assert abs(row["energy_reduced"] / r.energy_reduced - 1) <= max(tol, 2e-9)
        est = row["tip_curvature_error_estimate"]
        if err > 1e-8:                   # above the BVP's own level the estimate is compared
            assert err / 3 <= est <= 3 * err
        assert "inaccurate" not in row["flag"]


def test_a_fixed_vesicle_mesh_that_misses_the_tolerance_says_so():
    """mesh.intervals 40 at 1e-8 (a fixed mesh): the rows' estimates are above the tolerance
    and their flag and message say so; the true error is as large as the estimate says."""
    run = casmem.scan(CFG, set=dict(SCENE, **{"solver.accuracy": 1e-8, "mesh.intervals": 40}))
    for eq in run.equilibria:
        row = eq.row()
        err = abs(row["tip_curvature_per_nm"] / truth(eq.value).H[0] - 1)
        assert row["mesh_intervals"] == 40
        assert err > 1e-8 and row["error_estimate"] > 1e-8
        assert "inaccurate" in row["flag"]
        assert err / 3 <= row["tip_curvature_error_estimate"] <= 3 * err


def test_a_vesicle_refinement_starts_from_the_halved_mesh_solve():
    """The estimate keeps the solve on every interval halved, and the control's refinement is
    warm-started from it, not from the step (on a coarse mesh near a closing neck the step can be
    a spurious minimum the finer model lacks; refined from itself it can stay there: the pear
    budding at 1e-6 stopped on a 1.02 nm 'neck' at v = 0.805 where the model's is 1.56 nm)."""
    from casmem.solvers.accuracy import Estimate, vesicle_estimate
    from casmem.solvers.control import ErrorControl
    eq = casmem.solve(CFG, set=dict(SCENE, **{"mesh.intervals": 40}))
    sc = casmem.scene(CFG, set=SCENE)                       # adaptive: solver.accuracy 1e-8
    est = vesicle_estimate(eq.solution, sc)
    assert est.solution is not None and est.solution.structure.intervals == 80
    assert est.worst > 1e-6                                 # 40 intervals miss 1e-8: a breach
    warm_used = []

    def solve_on(scene, warm, nodes):
        warm_used.append(warm)
        return warm                                         # (any converged solution)
    ErrorControl(sc).improve(sc.with_intervals(40), eq.solution, est, solve_on,
                             lambda s: Estimate({k: 0.0 for k in est.errors}))
    assert warm_used and warm_used[0] is est.solution
