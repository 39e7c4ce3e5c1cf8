"""casmem.verify.bvp with rigidity_gradient=False: the paper's listed equations (areadleqs,
TeX eq. areadleqs), which omit the dk/dalpha terms of the shape equations of a variable
rigidity. Truths: the paper's equations transcribed here from the TeX, in alpha, independently
of casmem's s = sqrt(2 alpha) form; and the uniform-rigidity limit, where both systems are one."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import make_scene
from casmem.solvers.scene_solver import SceneSolver
from casmem.verify.bvp import guess_from_solution, shape_rhs, solve_shape_bvp


def areadleqs(alpha, Y, dim):
    """The paper's system in alpha (dots d/dalpha), f = 0, Y = (x, y, psi, h, l, lam):
    x xdot = cos psi, x ydot = sin psi, x^2 psidot = 2 x h - sin psi, x^2 hdot = l + x^2 cdot,
    ldot = p/k + 2 h [(h - c)^2 + lam/k] - 2 (h - c)[h^2 + (h - sin psi / x)^2],
    lamdot = 2 k (h - c) cdot."""
    x, y, psi, h, l, lam = Y
    c, dc, k = dim.c(alpha), dim.dc(alpha), dim.k(alpha)
    return np.array([np.cos(psi) / x, np.sin(psi) / x, (2 * x * h - np.sin(psi)) / x ** 2,
                     l / x ** 2 + dc,
                     dim.pressure / k + 2 * h * ((h - c) ** 2 + lam / k)
                     - 2 * (h - c) * (h ** 2 + (h - np.sin(psi) / x) ** 2),
                     2 * k * (h - c) * dc])


@pytest.fixture(scope="module")
def stiff():
    sc = make_scene(**{"membrane.tension": 0.02, "coat.area": 18000.0, "coat.bending_rigidity": 2400.0,
                       "mesh.intervals": 120})
    sol = SceneSolver(sc).solve(sc)
    assert sol.converged
    return sc.dimensionless(), sol


def test_rhs_is_the_papers_system(stiff):
    """shape_rhs(..., False) is d/ds = s d/dalpha of the paper's equations (random states)."""
    dim, _ = stiff
    rng = np.random.default_rng(1)
    s = np.sqrt(2 * np.linspace(0.5, dim.alpha_max, 200))
    Y = np.vstack([s * (0.5 + rng.random(200)), rng.normal(size=200), rng.normal(size=200),
                   rng.normal(size=200), rng.normal(size=200), rng.random(200)])
    np.testing.assert_allclose(shape_rhs(s, Y, dim, rigidity_gradient=False),
                               s * areadleqs(0.5 * s ** 2, Y, dim), rtol=1e-12, atol=1e-12)


def test_uniform_rigidity_is_the_same_system():
    sc = make_scene(**{"membrane.tension": 0.02, "coat.area": 10000.0, "mesh.intervals": 80})
    sol = SceneSolver(sc).solve(sc)
    dim = sc.dimensionless()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = (solve_shape_bvp(dim, guess_from_solution(sol), edge="paper", tol=1e-8, rigidity_gradient=g)
                for g in (True, False))
    assert a.success and b.success
    assert b.tip_curvature == pytest.approx(a.tip_curvature, rel=1e-10)


def test_stiff_coat_without_the_gradient_terms(stiff):
    """k_coat = 2400 pN nm: the energy's own equations (default) agree with the minimizer; the
    paper's listed ones (rigidity_gradient=False) give a clearly different bud (measured H(0)
    0.016990 against 0.019998 1/nm at 18,000 nm^2: 15 % lower)."""
    dim, sol = stiff
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = solve_shape_bvp(dim, guess_from_solution(sol), edge="natural", tol=1e-8)
        paper = solve_shape_bvp(dim, guess_from_solution(sol), edge="natural", tol=1e-8,
                                rigidity_gradient=False)
    assert full.success and paper.success
    assert sol.tip_curvature / full.tip_curvature - 1 == pytest.approx(0.0, abs=1e-7)
    assert paper.tip_curvature / full.tip_curvature - 1 < -0.1
    # the result's L is k l, so the first integral (the vertical force across a cut, zero at the
    # pole) can be evaluated: it holds inside the coat, where k is uniform and both systems are
    # one, and is broken across the coat edge, where the dropped dk/dalpha terms act
    from casmem.verify.bvp import first_integral_residual
    F = first_integral_residual(paper.alpha[1:], paper.x[1:], paper.y[1:], paper.psi[1:], paper.h[1:],
                                paper.lam[1:], dim, L=paper.L[1:])
    a = paper.alpha[1:]
    inside, outside = a < dim.alpha0 - 10 / dim.gamma, a > dim.alpha0 + 10 / dim.gamma
    assert np.max(np.abs(F[inside])) < 1e-6 < 1e-3 < np.max(np.abs(F[outside]))
    assert full.first_integral_max < 1e-6
