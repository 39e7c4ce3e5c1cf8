"""The shape BVP with H(0) prescribed and the coat area unknown (casmem.bvp_fold) against the
fixed-area shape BVP (casmem.verify.bvp) and, in the slow test, the snapthrough folds against the
energy-minimizer branch tracer (casmem.trace). No number is copied from casmem's output: the
truths are the fixed-area solve (a different unknown set of the same equations) and the
tracer (a different formulation: constrained energy minimization by collocation + IPOPT)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from casmem.model import config as cfgmod
from casmem.verify.bvp import solve_shape_bvp
from casmem.verify.bvp_fold import (guess_from_result, locate_fold, narrow_bracket,
                             solve_area_for_tip_curvature, walk_tip_curvature)
from casmem.verify.bvp import guess_from_solution
from casmem.model.physics import area_to_alpha
from casmem.model.scene import Scene
from casmem.solvers.scene_solver import SceneSolver

INTERMEDIATE = {"membrane.tension": 0.02, "coat.area": 20000.0}


def _nlp_guess(flat):
    sc = Scene(cfgmod.resolve({}, flat))
    sol = SceneSolver(sc).solve(sc)
    assert sol.converged, sol.message
    g = guess_from_solution(sol)
    return sc, sol, g


@pytest.fixture(scope="module")
def open_bud():
    """The open bud at 20,000 nm^2, lambda0 = 0.02 pN/nm (a little below the open fold)."""
    sc, sol, g = _nlp_guess(INTERMEDIATE)
    dim = sc.dimensionless()
    fixed = {e: solve_shape_bvp(dim, g, edge=e, tol=1e-8) for e in ("natural", "paper")}
    assert all(r.success for r in fixed.values())
    return sc, dim, sol, g, fixed


@pytest.mark.parametrize("edge", ["natural", "paper"])
def test_prescribed_tip_curvature_returns_the_coat_area(open_bud, edge):
    """h0 of the fixed-area BVP at 20,000 nm^2 -> the area is 20,000 nm^2, from a guess whose
    coat edge is elsewhere (the NLP at 20,000 nm^2 started 2% too small, and the NLP itself),
    with the same shape, tip values and energies as the fixed-area solve."""
    sc, dim, sol, g, fixed = open_bud
    ref = fixed[edge]
    for start in (None, 0.98 * dim.alpha0):
        r = solve_area_for_tip_curvature(dim, g, ref.tip_curvature, edge=edge, tol=1e-8,
                                         alpha0_guess=start)
        assert r.success, r.bvp.message
        assert abs(r.coat_area_nm2 / 20000.0 - 1) < 1e-7
        assert abs(r.alpha0 / area_to_alpha(20000.0) - 1) < 1e-7
        assert abs(r.bvp.tip_height / ref.tip_height - 1) < 1e-7
        assert abs(r.bvp.tip_tension / ref.tip_tension - 1) < 1e-7
        assert abs(r.bvp.edge_radius - ref.edge_radius) < 1e-7
        for k in ("helfrich", "bending_H2", "total"):
            assert abs(r.bvp.energies[k] / ref.energies[k] - 1) < 1e-7, k
        # the shape: all six fields, from r's (cubic) interpolant on the fixed solve's nodes
        s_ref = np.sqrt(2.0 * ref.alpha[1:])
        Y = r.bvp.sol(s_ref)
        for i, v in enumerate((ref.x, ref.y, ref.psi, ref.h, ref.L, ref.lam)):
            assert np.max(np.abs(Y[i] - v[1:])) < 1e-7 * max(1.0, np.max(np.abs(v))), i
        assert r.bvp.first_integral_max < 1e-8


def test_round_trip_at_another_tip_curvature(open_bud):
    """h0 raised by 2% (toward the open fold): the returned area, fed to the fixed-area BVP,
    gives back that h0; the area rose (the open branch: dA/dH(0) > 0 below the fold)."""
    sc, dim, sol, g, fixed = open_bud
    ref = fixed["natural"]
    h_new = 1.02 * ref.tip_curvature
    seed = guess_from_result(ref) | {"alpha0": dim.alpha0}
    r = solve_area_for_tip_curvature(dim, seed, h_new, tol=1e-8)
    assert r.success
    assert r.alpha0 > dim.alpha0 * (1 + 1e-4)
    # resampled on the NLP's nodes: solve_shape_bvp merges a guess's nodes with its own grid
    back = solve_shape_bvp(replace(dim, alpha0=r.alpha0), guess_from_result(r, alpha=g["alpha"]),
                           tol=1e-8)
    assert back.success
    assert abs(back.tip_curvature / h_new - 1) < 1e-7
    assert abs(back.energies["total"] / r.bvp.energies["total"] - 1) < 1e-7


@pytest.mark.slow
def test_open_and_closed_folds_match_the_tracer():
    """Both snapthrough folds at lambda0 = 0.02 pN/nm: the BVP (natural edge condition, the
    one of the energy the tracer minimizes) against casmem.trace.Tracer, to 1e-4 in area."""
    from casmem.solvers.trace import Tracer

    sc, sol, g = _nlp_guess(INTERMEDIATE)
    dim = sc.dimensionless()
    ref = solve_shape_bvp(dim, g, tol=1e-8)
    assert ref.success
    # walk H(0) up from the open bud past both folds
    h_values = np.arange(ref.tip_curvature, 0.565, 0.005)
    pts = walk_tip_curvature(dim, guess_from_result(ref) | {"alpha0": dim.alpha0}, h_values, tol=1e-8)
    a = np.array([p.alpha0 for p in pts])
    i_max = int(np.argmax(a))
    i_min = i_max + int(np.argmin(a[i_max:]))
    assert 0 < i_max < i_min < len(pts) - 1, "the walk did not pass both folds"
    bvp = {}
    for i, kind in ((i_max, "maximum"), (i_min, "minimum")):
        # (narrowed: just past the closed fold H(0) itself turns and the BVP turns singular)
        lo, hi, near = narrow_bracket(dim, pts[i - 1:i + 2], kind, width=0.00125, tol=1e-8)
        f = locate_fold(dim, pts[i], lo, hi, kind=kind, tol=1e-8, seeds=near)
        assert f["interior"] and not f["failures"]
        bvp[kind] = f

    trace_scene = Scene(cfgmod.resolve({}, {
        "membrane.tension": 0.02, "scan.parameter": "coat.area", "scan.start": 15000.0,
        "scan.stop": 31416.0, "scan.steps": 120, "scan.stop_when.neck_radius_below": 5.0}))
    tr = Tracer(trace_scene, progress=False).run()
    folds = {f.turn: f.as_dict() for f in tr.folds}
    assert set(folds) >= {"maximum", "minimum"}, tr.folds
    for kind in ("maximum", "minimum"):
        t, b = folds[kind], bvp[kind]
        print(f"{kind}: tracer A = {t['value']:.6f} nm^2, H(0) = {t['tip_curvature_per_nm']:.7f}; "
              f"BVP A = {b['coat_area_nm2']:.6f}, H(0) = {b['tip_curvature_per_nm']:.7f}")
        assert abs(t["value"] / b["coat_area_nm2"] - 1) < 1e-4
        # H(0) at a fold is fixed only to the square root of the area's accuracy
        assert abs(t["tip_curvature_per_nm"] / b["tip_curvature_per_nm"] - 1) < 1e-3
    # the S-curve's two folds are really different (open maximum above closed minimum)
    assert bvp["maximum"]["coat_area_nm2"] > 1.1 * bvp["minimum"]["coat_area_nm2"]
    assert bvp["minimum"]["tip_curvature_per_nm"] > 1.2 * bvp["maximum"]["tip_curvature_per_nm"]
