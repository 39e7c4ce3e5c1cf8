"""vesicle.symmetric: the vesicle NLP with its two halves held mirror images (the symmetry rows of
casmem.transcription.vesicle), against independent truths: the free problem's own solution where
that is symmetric anyway, the free problem's inertia and softest modes at the constrained
solution (exactly one unstable mode, and antisymmetric: the pear's, SBL's prolate-1 below
C1^pear), the pressure multiplier against finite differences of the energy (de/dv = -p / 3),
two meshes, and SBL 1991's Figs. 11 and 13 as read."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import casmem
from casmem.solvers.scene_solver import SceneSolver
from casmem.solvers.stability import kkt_det_sign
from casmem.solvers.vesicle import SADDLE_MESSAGE
from casmem.solvers.vesicle_stability import as_free, critical_mode, softest_modes
from casmem.transcription.kkt import kkt_matrix
from casmem.transcription.nlp import problem_for
from casmem.transcription.structure import structure_of

R0 = 100.0
V = "vesicle.reduced_volume"
CONFIG = "configs/vesicle-prolate-symmetric.yaml"


def scene(v, c0, intervals, symmetric=True, **ves):
    return casmem.scene({"geometry": "vesicle",
                         "vesicle": dict({"area": 4 * math.pi * R0 ** 2, "reduced_volume": v, "start_shape": "prolate",
                                          "symmetric": symmetric}, **ves),
                         "membrane": {"bending_rigidity": 320.0, "spontaneous_curvature": c0 / (2 * R0)},
                         "mesh": {"intervals": intervals}, "solver": {"error_every": 0}})


def solved(sc, warm=None):
    sol = SceneSolver(sc).solve(sc, warm)
    assert sol.converged, sol.message
    return sol


def inertia(sol):
    """(positive, negative) eigenvalues of sol's KKT matrix (dense: an independent count, not the
    sparse LU's determinant sign the solver checks), its variables and constraints."""
    K, n = kkt_matrix(problem_for(sol.structure), sol.w, sol.lam_g, sol.p)
    ev = np.linalg.eigvalsh(K.toarray())
    return int(np.sum(ev > 0)), int(np.sum(ev < 0)), n, K.shape[0] - n


@pytest.mark.parametrize("change, fragment", [
    ({"vesicle.start_shape": "pear"}, "vesicle.start_shape: pear is not up-down symmetric"),
    ({"vesicle.start_shape": "stomatocyte"}, "vesicle.start_shape: stomatocyte is not up-down symmetric"),
    ({"mesh.intervals": 121}, "mesh.intervals: vesicle.symmetric pairs the two halves' intervals"),
    ({"coat.area": 1000.0}, "coat.area: a coat sits on the first pole"),
])
def test_symmetric_refuses_what_it_cannot_hold(change, fragment):
    from casmem.model import config as cfgmod
    with pytest.raises(casmem.ConfigError, match=fragment.replace(".", r"\.")):
        cfgmod.load(CONFIG, change)


def test_symmetric_false_adds_nothing():
    """The default builds the NLP it always did: no symmetry rows, the same sizes."""
    st = structure_of(scene(0.75, 2.4, 24, symmetric=False))
    assert not st.symmetric
    free, sym = problem_for(st), problem_for(replace(st, symmetric=True))
    assert "symmetry" not in free.constraint_slices
    assert sym.n_variables == free.n_variables
    assert sym.n_constraints == free.n_constraints + 24 // 2 * st.degree - 1     # (no x row at the match)
    assert list(sym.constraint_slices)[:-1] == list(free.constraint_slices)


def test_above_c1_pear_the_symmetric_prolate_is_the_free_one():
    """c0 = 2.4, v = 0.75 (above C1^pear, 0.7149): prolate-1 is symmetric anyway, so holding it
    symmetric changes nothing: the energy to 1e-10, the pressure and tension multipliers (the
    symmetry rows' multipliers vanish: a symmetric stationary point of the free problem is one
    of the constrained problem with the same multipliers)."""
    free = solved(scene(0.75, 2.4, 48, symmetric=False))
    sym = solved(scene(0.75, 2.4, 48))
    assert abs(sym.energies["helfrich"] - free.energies["helfrich"]) < 1e-10
    for k in ("pressure", "tension"):
        assert abs(sym.vesicle[k] - free.vesicle[k]) < 1e-7
    prob = problem_for(sym.structure)
    assert np.max(np.abs(sym.lam_g[prob.constraint_slices["symmetry"]])) < 1e-7
    a = sym.alpha_nodes
    assert np.max(np.abs(a + a[::-1] - a[-1])) < 1e-14        # mirrored nodes


def test_below_c1_pear_prolate_1_is_a_constrained_minimizer_with_one_pear_mode():
    """c0 = 2.4, v = 0.712 (below C1^pear): prolate-1 held symmetric solves, and its KKT matrix
    has a strict minimizer's inertia (n positive, m negative eigenvalues, dense); the free solver
    warm-started from it stays on it (the symmetric iterate has no asymmetric gradient) and
    refuses it as a saddle (its KKT matrix's eigenvalue nearest zero is a symmetric mode's and
    not tiny: the symmetry rows leave no near-singular antisymmetric direction); the free problem's KKT matrix there has exactly one unstable mode
    (n - 1 positive, m + 1 negative), and its softest modes say which: the antisymmetric one is
    negative and the symmetric one positive (prolate-1's pear-unstable part, not another
    branch). 48 intervals."""
    sym = solved(scene(0.712, 2.4, 48))
    pos, neg, n, m = inertia(sym)
    assert (pos, neg) == (n, m)
    mode = critical_mode(sym)          # well-conditioned: its softest mode is a symmetric one, not ~0
    assert mode.stable and mode.antisymmetry < 1e-8 and abs(mode.eigenvalue) > 1e-5
    free_sc = scene(0.712, 2.4, 48, symmetric=False)
    refused = SceneSolver(free_sc).solve(free_sc, sym)
    assert not refused.converged and refused.message.startswith(SADDLE_MESSAGE)
    f = as_free(sym)
    pos, neg, n, m = inertia(f)
    assert (pos, neg) == (n - 1, m + 1)
    K, _ = kkt_matrix(problem_for(f.structure), f.w, f.lam_g, f.p)
    assert kkt_det_sign(K) == (1 if m % 2 else -1)              # the solver's test: a saddle
    modes = softest_modes(f, k=2)
    assert modes["antisymmetric"][0] < 0 < modes["antisymmetric"][1]
    assert modes["symmetric"][0] > 0


def test_prolate_2_pressure_is_the_slope_of_the_energy():
    """prolate-2 held symmetric (from the prolate start at v = 0.69, c0 = 2.4, below M^pro):
    de/dv = -p / 3 (e = E* / 2, the volume row V - 2 v / 3) against central differences of e on
    fixed nodes (Richardson-extrapolated: the third derivative of e is ~1e4 there),
    and p changes sign between v = 0.695 and 0.705 (SBL's minimum of prolate-2: v = 0.700)."""
    sc = scene(0.69, 2.4, 48)
    solver = SceneSolver(sc)
    sol = solved(sc)
    assert sol.vesicle["reduced_area_difference"] > 1.33      # prolate-2 (prolate-1 ends at m ~ 1.30)
    nodes = sol.alpha_nodes
    at = {}
    for v in (0.695, 0.7, 0.7 - 1e-4, 0.7 + 1e-4, 0.7 - 2e-4, 0.7 + 2e-4, 0.705):
        p, _ = solver.parameters(sc.with_value(V, v), nodes=nodes)
        s = solver.ipopt.solve(p, sol.w, sol.lam_g, sol.lam_x)
        assert s.converged, s.message
        at[v] = s
    e = lambda v: 0.5 * at[v].energies["helfrich"]
    d = lambda h: (e(0.7 + h) - e(0.7 - h)) / (2 * h)
    fd = (4 * d(1e-4) - d(2e-4)) / 3                        # Richardson: O(h^4)
    assert abs(fd + at[0.7].vesicle["pressure"] / 3) < 1e-6 * max(1.0, abs(fd))
    assert at[0.695].vesicle["pressure"] * at[0.705].vesicle["pressure"] < 0


def test_the_error_estimate_keeps_the_symmetry():
    """The vesicle estimate re-solves on every interval halved (refined_solution): the finer
    problem is symmetric too, on mirrored nodes, an even number of intervals, and agrees."""
    from casmem.solvers.accuracy import vesicle_estimate
    sc = scene(0.712, 2.4, 48)
    sol = solved(sc)
    est = vesicle_estimate(sol, sc)
    fine = est.solution
    assert fine is not None and fine.structure.symmetric and fine.structure.intervals == 96
    a = fine.alpha_nodes
    assert np.max(np.abs(a + a[::-1] - a[-1])) < 1e-14
    assert abs(fine.energies["helfrich"] / sol.energies["helfrich"] - 1) < 1e-5
    assert est.worst < 1e-3


@pytest.mark.slow
def test_the_trace_through_m_pro_on_two_meshes():
    """configs/vesicle-prolate-symmetric.yaml (c0 = 2.4) on 120 and 240 intervals: the traced fold
    in v agrees between the meshes to 1e-6 and with SBL's M^pro (0.705, 0.068, read +-0.005 in v,
    +-0.003 in e)."""
    out = []
    for n in (120, 240):
        run = casmem.scan(CONFIG, set={"mesh.intervals": n})
        f = [x.as_dict() for x in run.folds if x.as_dict().get("turn") == "minimum"][0]
        e = f["energy_total_kBT"] * 4.114 / (8 * math.pi * 160.0)
        out.append((f["value"], e))
    (v1, e1), (v2, e2) = out
    assert abs(v1 - v2) < 1e-6 and abs(e1 - e2) < 1e-5
    assert abs(v2 - 0.705) < 0.005 and abs(e2 - 0.068) < 0.003


def test_the_error_control_keeps_the_symmetry():
    """mesh.intervals null at solver.accuracy 1e-8 (prolate-1 below C1^pear, v = 0.712): the
    control moves the mesh (measured: 120 -> 192 intervals, estimate 1.4e-9) along its ladder of
    even sizes, every mesh mirrored, and the row meets the tolerance. ~3 s."""
    sc = scene(0.712, 2.4, 120)
    cfg = dict(sc.cfg, mesh=dict(sc.cfg["mesh"], intervals=None), solver={"accuracy": 1e-8})
    r = casmem.solve(cfg)
    assert r.success, r.message
    sol, row = r.solution, r.row()
    assert sol.structure.symmetric and sol.structure.intervals % 2 == 0
    a = sol.alpha_nodes
    assert np.max(np.abs(a + a[::-1] - a[-1])) < 1e-14
    assert row["error_estimate"] <= 1e-8 and "inaccurate" not in row["flag"]


@pytest.mark.slow
def test_the_m_pro_line_in_c0_meets_the_fold_traced_at_c0_3():
    """M^pro as a fold line (casmem.fold_curve in membrane.spontaneous_curvature, seeded by the
    config's trace at c0 = 2.4) followed to c0 = 3 ends where a separate trace at c0 = 3 finds its
    fold (1e-7 in v and e; measured 1.2e-11 and 9e-11), and v rises along it toward 1/sqrt 2 (the symmetric
    limit shape's v) while staying below it. ~60 s."""
    c = casmem.fold_curve(CONFIG, parameter="membrane.spontaneous_curvature", stop=0.015)
    assert c.status == "ok"
    end = max(c.points, key=lambda p: p.spontaneous_curvature_per_nm)
    assert end.reduced_spontaneous_curvature == pytest.approx(3.0, abs=1e-8)
    run = casmem.scan(CONFIG, set={"membrane.spontaneous_curvature": 0.015, "scan.start": 0.75, "scan.stop": 0.70})
    f = [x.as_dict() for x in run.folds if x.as_dict().get("turn") == "minimum"][0]
    e = f["energy_total_kBT"] * 4.114 / (8 * math.pi * 160.0)
    assert abs(end.reduced_volume - f["value"]) < 1e-7 and abs(end.energy_reduced - e) < 1e-7
    vs = [p.reduced_volume for p in sorted(c.points, key=lambda p: p.spontaneous_curvature_per_nm)]
    assert all(b > a for a, b in zip(vs, vs[1:])) and vs[-1] < 1 / math.sqrt(2)
