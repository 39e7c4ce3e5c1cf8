"""membrane.edge_condition: paper, lambda(edge) = lambda0 (the paper's BVP), against independent
truths: the paper-edge shape equations (casmem.verify.bvp, solve_bvp, edge="paper"), and
finite differences of the energy the NLP minimized.

The paper edge is a fixed point on the coefficient lam_e of the cost's edge work (its natural
condition is lambda(edge) = lam_e + k h_edge^2; SceneSolver.edge_fixed_point), so the problem
solved at the fixed point is a minimization at frozen lam_e: the load multiplier is
F = -dE_e*/dt with E_e = helfrich + lam_e (alpha_max - x_edge^2 / 2) (energies["cost"]). The
paper's functional E = helfrich + lambda0 D (D the excess area) differs along the family of
fixed points, where lam_e moves with t:
    -dE/dt = F - (lambda0 - lam_e) dD/dt = F - k h_edge^2 dD/dt.
"""
from __future__ import annotations

import csv
import warnings

import numpy as np
import pytest

from conftest import make_scene
from casmem.cli import main
from casmem.solvers.scene_solver import SceneSolver
from casmem.verify.bvp import guess_from_solution, solve_shape_bvp

# 240 intervals: at 120 the 0.2 pN/nm scene is 6.5e-8 off in H(0) for either edge condition
# (the mesh); at 240 every scene below is within ~5e-9 (notes of issue 12)
MESH = 240
SCENES = {
    "0.002": {"membrane.tension": 0.002},
    "0.02": {"membrane.tension": 0.02},
    "0.2": {"membrane.tension": 0.2},
    "stiff 0.02": {"membrane.tension": 0.02, "coat.bending_rigidity": 2400.0},
}


def bvp(dim, sol, edge):
    """solve_bvp at tol 1e-9: H(0) within ~3e-11 of tol 1e-10 here, at a fifth of the time."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = solve_shape_bvp(dim, guess_from_solution(sol), edge=edge, tol=1e-9)
    assert r.success, r.message
    return r


@pytest.mark.parametrize("name", list(SCENES))
def test_paper_edge_nlp_matches_paper_edge_bvp(name):
    sc = make_scene(**SCENES[name], **{"coat.area": 10000.0, "mesh.intervals": MESH,
                                       "membrane.edge_condition": "paper"})
    sol = SceneSolver(sc).solve(sc)
    assert sol.converged, sol.message
    dim = sc.dimensionless()
    paper, natural = bvp(dim, sol, "paper"), bvp(dim, sol, "natural")
    assert sol.tip_curvature / paper.tip_curvature - 1 == pytest.approx(0.0, abs=1e-8)
    assert abs(sol.tip_height - paper.tip_height) * dim.R0 < 1e-5           # nm
    assert sol.energies["total"] / paper.energies["total"] - 1 == pytest.approx(0.0, abs=1e-8)
    # the tension field, the NLP's area multipliers, against the BVP's lambda
    lam = paper.sol(np.sqrt(2.0 * sol.alpha_nodes[1:]))[5]
    assert np.max(np.abs(sol.tension - lam)) < 1e-5 * dim.lam0
    # the edge residual lambda(edge) - lambda0 is tiny, where the natural edge has k h_edge^2
    assert abs(sol.tension[-1] - dim.lam0) < 1e-8 * dim.lam0
    gap = natural.tip_curvature / paper.tip_curvature - 1
    if name != "0.2":     # at 0.2 pN/nm the two conditions nearly coincide (BVP gap ~1e-12)
        assert abs(gap) > 50 * 1e-8                      # the test can tell the two edges apart
        assert abs(sol.tip_curvature / natural.tip_curvature - 1) > 50 * 1e-8


def test_natural_edge_residual_is_k_h_edge_squared():
    """The same scene with the natural edge: its edge multiplier exceeds lambda0 by k H_edge^2
    (the derived natural condition), which the paper edge removes."""
    flat = {"membrane.tension": 0.002, "coat.area": 10000.0, "mesh.intervals": 120}
    sc = make_scene(**flat)
    nat = SceneSolver(sc).solve(sc)
    pap_sc = make_scene(**flat, **{"membrane.edge_condition": "paper"})
    pap = SceneSolver(pap_sc).solve(pap_sc)
    dim = sc.dimensionless()
    kh2 = dim.k(dim.alpha_max) * nat.h[-1] ** 2
    assert nat.tension[-1] - dim.lam0 == pytest.approx(kh2, rel=1e-3)
    assert abs(pap.tension[-1] - dim.lam0) < 1e-3 * kh2
    # the edge work's coefficient at the fixed point is lambda0 - k h_edge^2
    assert pap.lam_edge == pytest.approx(dim.lam0 - dim.k(dim.alpha_max) * pap.h[-1] ** 2, rel=1e-4)
    assert nat.lam_edge == dim.lam0


@pytest.fixture(scope="module")
def pulled():
    """A 17,593 nm^2 coat at 0.002 pN/nm pulled (coat pull, displacement control) 10 nm below
    its free mean height, paper edge: (scene, solver, the solution at t, t)."""
    sc = make_scene(**{"membrane.tension": 0.002, "coat.area": 17593.0, "mesh.intervals": 80,
                       "load.type": "coat_pull", "load.control": "displacement", "load.value": 0.0,
                       "membrane.edge_condition": "paper"})
    sv = SceneSolver(sc)
    free = sv.free_start(sc)
    assert free.converged
    t = free.load_displacement - 0.5
    mid = sv.solve(sc, free, load_target=t)
    again = sv.solve(sc, mid, load_target=t)      # on the mesh adapted to mid, as the solves below
    assert again.converged and again.load_multiplier > 0
    return sc, sv, mid, again, t


H = 1e-4


def test_paper_edge_force_is_derivative_at_frozen_edge_work(pulled):
    """F = -dE_e*/dt with lam_e frozen at its fixed-point value: central differences of the
    minimized cost, re-solved by IPOPT alone (no fixed point) on the same mesh."""
    sc, sv, mid, again, t = pulled
    ps = sv.problem.param_slices["load_target"]
    cost = []
    for d in (-H, H):
        p = again.p.copy()
        p[ps] = t + d
        s = sv.ipopt.solve(p, again.w, again.lam_g, again.lam_x)
        assert s.converged and s.lam_edge == again.lam_edge
        cost.append(s.energies["cost"])
    fd = -(cost[1] - cost[0]) / (2 * H)
    # measured 4.5e-9 (the natural edge's multiplier is as close to its -dE*/dt)
    assert again.load_multiplier / fd - 1 == pytest.approx(0.0, abs=1e-6)


def test_paper_functional_differs_by_the_edge_term(pulled):
    """Along re-converged fixed points, -dE/dt of the paper's functional (lambda0) is
    F - k h_edge^2 dD/dt, not F: at 0.002 pN/nm under this pull the difference is ~2 % of F."""
    sc, sv, mid, again, t = pulled
    dim = sc.dimensionless()
    sols = [sv.solve(sc, mid, load_target=t + d) for d in (-H, H)]
    assert all(s.converged for s in sols)
    E = [s.energies["total"] for s in sols]
    D = [s.energies["tension"] / dim.lam0 for s in sols]        # the excess area
    dE, dD = (E[1] - E[0]) / (2 * H), (D[1] - D[0]) / (2 * H)
    F = again.load_multiplier
    kh2 = dim.k(dim.alpha_max) * again.h[-1] ** 2
    # measured: F / (-dE/dt) - 1 = -1.9e-2; with the k h_edge^2 dD/dt term, 2e-9
    assert abs(-dE / F - 1) > 1e-3                           # not F itself
    assert (F - kh2 * dD) / (-dE) - 1 == pytest.approx(0.0, abs=1e-6)


def test_check_judges_against_its_own_edge(tmp_path):
    """`casmem check` judges a paper-edge run against the paper-edge BVP by default; naming the
    natural edge reports the gap without a verdict."""
    cfg = tmp_path / "paper.yaml"
    cfg.write_text("name: paper edge\nmembrane: {tension: 0.02, edge_condition: paper}\ncoat: {area: 10000}\n"
                   f"output: {{dir: {tmp_path / 'out'}}}\n")
    assert main(["check", str(cfg), "--out", str(tmp_path / "own.csv"), "--quiet"]) == 0
    (own,) = csv.DictReader(open(tmp_path / "own.csv"))
    assert own["edge"] == own["nlp_edge"] == "paper" and own["verdict"] == "consistent", own["message"]
    assert main(["check", str(cfg), "--edge", "natural", "--out", str(tmp_path / "nat.csv"), "--quiet"]) == 0
    (nat,) = csv.DictReader(open(tmp_path / "nat.csv"))
    assert nat["edge"] == "natural" and nat["verdict"] == "" and "edge-condition gap" in nat["message"]
    assert abs(float(nat["dH0_rel"])) > 100 * abs(float(own["dH0_rel"]))
