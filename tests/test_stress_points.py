"""Hard points of the stress campaign (scripts/stress.py) that used to fail, each checked
against an independent truth: the shape-equation BVP (scipy solve_bvp), a second solution
path, or mesh doubling. Nothing here is a stored casmem number."""
from __future__ import annotations

import math

import numpy as np

from casmem.verify.bvp import solve_shape_bvp
from conftest import make_scene
from casmem.solvers.scene_solver import SceneSolver


def bvp_of(scene, sol, tol=1e-8):
    """solve_bvp on the paper's shape equations (natural edge), started from `sol`."""
    keep = np.concatenate([[True], np.diff(sol.alpha) > 0])
    a = sol.alpha[keep]
    guess = dict(alpha=a, x=sol.x[keep], y=sol.y[keep], psi=sol.psi[keep], h=sol.h[keep],
                 lam=np.interp(a, sol.alpha_nodes[1:], sol.tension))
    r = solve_shape_bvp(scene.dimensionless(), guess, edge="natural", tol=tol, max_nodes=100000)
    assert r.success, r.message
    return r


def rel(a, b):
    return abs(a / b - 1.0)


def test_fold_jump_lands_on_the_closed_bud():
    """lambda0 = 0.02: past the open-branch fold (~20,084 nm^2) only the closed bud exists. The
    warm-started jump from the open bud at 20,000 nm^2 used to end in max_iter / restoration
    failure (the iterates passed the neck through the axis); with the axis guard it converges.
    Truth: the cold start from the flat disk (another path, another mesh) and mesh doubling."""
    sc0 = make_scene(**{"coat.area": 20000.0})
    open_bud = SceneSolver(sc0).solve(sc0)
    sc = make_scene(**{"coat.area": 20625.0})
    jumped = SceneSolver(sc).solve(sc, open_bud)
    cold = SceneSolver(sc).solve(sc)
    assert jumped.status == "ok" and cold.status == "ok", (jumped.message, cold.message)
    assert jumped.neck_radius() is not None and cold.neck_radius() is not None   # closed (Omega)
    assert jumped.tip_curvature > 1.2 * open_bud.tip_curvature                   # it snapped
    # measured: 4.9e-8 between the paths (the meshes differ: adapted vs flat-patch)
    assert rel(jumped.tip_curvature, cold.tip_curvature) < 1e-6
    assert rel(jumped.energies["total"], cold.energies["total"]) < 1e-6
    sc2 = make_scene(**{"coat.area": 20625.0, "mesh.intervals": 240})
    fine = SceneSolver(sc2).solve(sc2, jumped)        # warm start across meshes
    assert fine.status == "ok" and fine.iterations <= 10
    assert rel(jumped.tip_curvature, fine.tip_curvature) < 1e-6


def test_sharp_coat_edge_matches_bvp():
    """gamma = 200 (10x the paper's): the edge cluster used to get ~1 node, and the default
    mesh was off the BVP by 5e-5 in H(0), 6e-4 in z(0), 1.2e-3 in E (measured with the old
    cluster amplitude); scaling the cluster with gamma brings it to ~3e-8."""
    sc = make_scene(**{"coat.area": 15000.0, "coat.edge_sharpness": 200.0})
    sol = SceneSolver(sc).solve(sc)
    assert sol.status == "ok", sol.message
    r = bvp_of(sc, sol)
    assert rel(sol.tip_curvature, r.tip_curvature) < 1e-6
    assert rel(sol.tip_height, r.tip_height) < 1e-6
    assert rel(sol.energies["total"], r.energies["total"]) < 1e-6


def test_strong_pressure_on_a_big_patch_first_solve_matches_bvp():
    """A Latin-hypercube point: p = -8.8e-5 pN/nm^2 on an 880 nm patch at 2.9e-4 pN/nm balloons
    the patch ~620 nm deep. The flat start failed at any max_iter (the warm-start barrier sent
    it to z(0) ~ -1.3 um); the C0 + pressure ramp of the first solve reaches it."""
    sc = make_scene(**{"membrane.tension": 0.000289, "coat.spontaneous_curvature": 0.00902,
                       "coat.edge_sharpness": 60.9, "membrane.patch_radius": 880.0,
                       "coat.bending_rigidity": 208.0, "membrane.pressure": -8.8e-05,
                       "mesh.intervals": 173, "coat.area": 625.0})
    sol = SceneSolver(sc).solve(sc)
    assert sol.status == "ok", sol.message
    assert sol.tip_height * 20.0 < -300.0               # a big deformation, not the flat patch
    r = bvp_of(sc, sol, tol=1e-6)
    # measured 6e-9 in H(0)
    assert rel(sol.tip_curvature, r.tip_curvature) < 1e-6
    assert rel(sol.tip_height, r.tip_height) < 1e-6


def test_coat_larger_than_a_closed_bud_fails_and_says_so():
    """lambda0 = 1e-4, C0 = 0.05: a closed bud has 4 pi / C0^2 = 5,027 nm^2. An 8,000 nm^2 coat
    has no open equilibrium; before, IPOPT could end on a meridian pinned to the axis and
    report ok. It must fail, and the message must say what to do."""
    sc = make_scene(**{"membrane.tension": 1e-4, "coat.spontaneous_curvature": 0.05,
                       "coat.area": 8000.0})
    sol = SceneSolver(sc).solve(sc)
    assert sol.status == "failed"
    assert "larger than a closed bud" in sol.message and "reduce coat.area" in sol.message
    assert f"{4 * math.pi / 0.05 ** 2:.0f}" in sol.message
