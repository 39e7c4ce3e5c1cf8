"""Forces as multipliers: finite differences of the optimal energy, work integral, zero load."""
import numpy as np
import pytest

from conftest import make_scene
from casmem.solvers.scene_solver import SceneSolver

BASE = {"membrane.tension": 0.02, "coat.area": 17593.0, "mesh.intervals": 80}


@pytest.mark.parametrize("kind", ["coat_pull", "tip_pull", "collar_pinch"])
def test_multiplier_is_energy_derivative(kind):
    """F = -dE*/dt (t the conjugate displacement), by central differences of E*."""
    sc = make_scene(**BASE, **{"load.type": kind, "load.control": "displacement", "load.value": 0.0})
    sv = SceneSolver(sc)
    free = sv.free_start(sc)
    assert free.converged and abs(free.load_multiplier) < 1e-6
    # hold the displacement a little beyond the free one
    shift = -0.5 if kind != "collar_pinch" else -0.05
    t = free.load_displacement + shift
    mid = sv.solve(sc, free, load_target=t)
    h = 1e-4
    e = [sv.solve(sc, mid, load_target=t + d).energies["total"] for d in (-h, h)]
    # the three solves share the mesh (all adapted to `mid`)
    again = sv.solve(sc, mid, load_target=t)
    fd = -(e[1] - e[0]) / (2 * h)
    assert abs(again.load_multiplier - fd) < 1e-6 * abs(fd), (again.load_multiplier, fd)
    assert again.load_multiplier > 0      # holding it deeper/narrower takes a positive force


def test_work_integral_equals_energy_change():
    """int F dt along a pulling curve = E*(end) - E*(start) (trapezoid, error ~ h^2)."""
    sc = make_scene(**BASE, **{"load.type": "coat_pull", "load.control": "displacement", "load.value": 0.0})
    sv = SceneSolver(sc)
    free = sv.free_start(sc)
    ts = free.load_displacement + np.linspace(0.0, -1.0, 41)
    sols, warm = [], free
    for t in ts:
        warm = sv.solve(sc, warm, load_target=t)
        assert warm.converged
        sols.append(warm)
    F = np.array([s.load_multiplier for s in sols])
    E = np.array([s.energies["total"] for s in sols])
    work = -np.trapezoid(F, ts)
    assert abs(work - (E[-1] - E[0])) < 1e-4 * abs(E[-1] - E[0])


def test_tip_depth_control_hits_target_and_zero_load_is_free():
    sc = make_scene(**BASE, **{"load.type": "coat_pull", "load.control": "tip_depth", "load.value": -150.0})
    sv = SceneSolver(sc)
    sol = sv.solve(sc)
    assert sol.converged and abs(sol.tip_height * 20 + 150.0) < 1e-6
    free = sv.free_start(sc)
    sc0 = sc.with_value("load.value", free.tip_height * 20)
    zero = sv.solve(sc0, free)
    assert abs(zero.load_multiplier) < 1e-6


@pytest.mark.parametrize("kind", ["coat_pull", "tip_pull", "collar_pinch"])
def test_multiplier_is_first_integral_force(kind):
    """The vertical force across a cut (the first integral of the shape equations, evaluated
    on the NLP solution with its tension field) equals the applied load carried inside the cut:
    -F (all of it) for the tip pull, -F times the coat area fraction inside the cut for the
    coat pull, and zero for the radial collar pinch (it has no vertical component)."""
    from scipy.integrate import cumulative_trapezoid
    from casmem.verify.bvp import first_integral_residual
    from casmem.model.physics import area_to_alpha, coat_switch
    from casmem.verify.bvp import guess_from_solution
    sc = make_scene(**{**BASE, "mesh.intervals": 160, "load.type": kind, "load.control": "displacement", "load.value": 0.0})
    sv = SceneSolver(sc)
    free = sv.free_start(sc)
    sol = sv.solve(sc, free, load_target=free.load_displacement + (-0.05 if kind == "collar_pinch" else -0.5))
    assert sol.converged
    dim, g = sc.dimensionless(), guess_from_solution(sol)
    a, f = g["alpha"], sol.load_multiplier
    F = first_integral_residual(a, g["x"], g["y"], g["psi"], g["h"], g["lam"], dim)
    if kind == "coat_pull":
        S = coat_switch(a, dim.alpha0, dim.gamma)
        carried = -f * cumulative_trapezoid(S, a, initial=0.0) / np.trapezoid(S, a)
    else:
        carried = np.full_like(a, -f if kind == "tip_pull" else 0.0)
    # pointwise F needs d(k(H-C))/da by differences: skip the sharp switches and the pole,
    # where a point load makes H diverge logarithmically
    edges = [dim.alpha0] + ([area_to_alpha(b) for b in sc.band] if kind == "collar_pinch" else [])
    away = (a > 0.5) & np.all([np.abs(a - e) > 10.0 / dim.gamma for e in edges], axis=0)
    assert abs(f) > 1e-3
    assert np.max(np.abs(F - carried)[away]) < 3e-3 * abs(f)
