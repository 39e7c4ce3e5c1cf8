"""The collocation NLP against the independent solvers: the shape-equation BVP (casmem.verify.bvp,
scipy solve_bvp) and the small-slope closed form (casmem.linear). No number here is copied
from casmem's own output: every truth is one of those solvers (or a power law)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers.scene_solver import SceneSolver
from casmem.verify.bvp import solve_shape_bvp, first_integral_residual
from casmem.verify.linear import linear_solution
from casmem.verify.bvp import guess_from_linear
from casmem.verify.bvp import guess_from_solution

# a coat-growing point: lambda0 = 0.02 pN/nm, 10000 nm^2 of coat, C0 = 0.02 1/nm, alpha_max 200
GROW = {"membrane.tension": 0.02, "coat.area": 10000.0, "coat.spontaneous_curvature": 0.02,
        "mesh.intervals": 240, "mesh.degree": 4}


def _solve(flat, gamma=None):
    cfg = cfgmod.resolve({}, flat)
    if gamma is not None:
        cfg["coat"]["edge_sharpness"] = float(gamma)
    sc = Scene(cfg)
    sol = SceneSolver(sc).solve(sc)
    assert sol.converged, sol.message
    return sc, sol


def collocation_moment(sol, dim):
    """L = x d[k (h - c)]/ds at the collocation points, from the NLP's own polynomials.

    On interval i the points sol.s[d i .. d i + d] (start + d Radau points) carry the psi
    polynomial of degree d; h = (psi' + sin psi / x)/2 with psi' from that polynomial, so
    h_s = (psi'' + cos psi psi' / x - sin psi x_s / x^2)/2 with x_s from the x polynomial.
    Returns (index array of the Radau points, L there).
    """
    d = sol.degree
    N = len(sol.alpha_nodes) - 1
    idx, Ls = [], []
    for i in range(N):
        j = np.arange(d * i, d * i + d + 1)
        s = sol.s[j]
        t = (s - s[0]) / (s[-1] - s[0])
        ds = s[-1] - s[0]
        cp = np.polyfit(t, sol.psi[j], d)
        cx = np.polyfit(t, sol.x[j], d)
        tt = t[1:]
        p1 = np.polyval(np.polyder(cp), tt) / ds
        p2 = np.polyval(np.polyder(cp, 2), tt) / ds ** 2
        xs = np.polyval(np.polyder(cx), tt) / ds
        x, psi, a = sol.x[j][1:], sol.psi[j][1:], sol.alpha[j][1:]
        h = 0.5 * (p1 + np.sin(psi) / x)
        hs = 0.5 * (p2 + np.cos(psi) * p1 / x - np.sin(psi) * xs / x ** 2)
        k, c = dim.k(a), dim.c(a)
        dkds, dcds = dim.dk(a) * x, dim.dc(a) * x            # dalpha/ds = x
        Ls.append(x * (dkds * (h - c) + k * (hs - dcds)))
        idx.append(j[1:])
    return np.concatenate(idx), np.concatenate(Ls)


@pytest.fixture(scope="module")
def grow():
    sc, sol = _solve(GROW)
    dim = sc.dimensionless()
    g = guess_from_solution(sol)
    rn = solve_shape_bvp(dim, g, edge="natural", tol=1e-8)
    rp = solve_shape_bvp(dim, g, edge="paper", tol=1e-8)
    assert rn.success and rp.success
    return dim, sol, rn, rp


def test_nlp_matches_bvp_natural_edge(grow):
    dim, sol, rn, _ = grow
    # measured (240 x 4): H(0) 5e-10, y(0) 4e-10, helfrich 2e-9, total 2e-11
    assert abs(sol.tip_curvature / rn.tip_curvature - 1) < 1e-6
    assert abs(sol.tip_height / rn.tip_height - 1) < 1e-6
    assert abs(sol.energies["helfrich"] / rn.energies["helfrich"] - 1) < 1e-6
    assert abs(sol.energies["total"] / rn.energies["total"] - 1) < 1e-7
    assert abs(sol.edge_radius - rn.edge_radius) < 1e-7
    assert sol.tip_curvature > 0 > sol.tip_height        # a real bud, not the flat patch
    assert sol.tip_curvature > 0.1


def test_nlp_tension_field_matches_bvp_lambda(grow):
    """The area multipliers are the tension lambda~(alpha): compare at the nodes with the BVP's
    lambda state. Measured max |diff| 8e-10 (at the coat edge), 2e-10 elsewhere, against a
    variation of lambda along the patch of ~ 1e-1 of lam0."""
    dim, sol, rn, _ = grow
    a = sol.alpha_nodes[1:]
    lam_bvp = np.interp(a, rn.alpha, rn.lam)
    diff = np.abs(sol.tension - lam_bvp)
    assert np.max(diff) < 1e-8
    away = np.abs(a - dim.alpha0) > 5.0 / dim.gamma
    assert np.max(diff[away]) < 1e-8
    # the field is not trivially lam0: it varies by much more than the tolerance
    assert np.ptp(lam_bvp) > 1e-3
    # edge: the natural condition lam = lam0 + k h^2 is what the multiplier carries
    assert sol.tension[-1] == pytest.approx(dim.lam0 + rn.edge_curvature ** 2, abs=1e-8)


def test_edge_conditions_differ_and_nlp_is_natural(grow):
    _, sol, rn, rp = grow
    dn = abs(sol.tip_curvature - rn.tip_curvature)
    dp = abs(sol.tip_curvature - rp.tip_curvature)
    gap = abs(rn.tip_curvature - rp.tip_curvature)
    # measured: gap 2.5e-6 (7e-6 relative), NLP-natural 2e-10
    assert gap > 1e-7 * abs(rn.tip_curvature)
    assert dn < 1e-2 * gap
    assert dp > 0.5 * gap
    assert abs(sol.tip_height - rn.tip_height) < 1e-2 * abs(rn.tip_height - rp.tip_height)


def test_nlp_approaches_linear_theory_as_c0_squared():
    """Small C0 R0: the relative NLP - linear difference scales as C0^2 (the first nonlinear
    correction). gamma = 1000 (the config maximum) keeps the tanh-smoothing error below the
    C0^2 term; mesh.edge_cluster = 100 resolves that sharp edge (the default 12 leaves a
    1e-4 discretization error that hides the scaling). Measured: errors 1.5e-6 -> 5.7e-6 in H(0),
    orders 1.96 (H), 2.21 (y), 2.02 (E); NLP - BVP at the same gamma 5e-8 (H)."""
    errs = []
    for c0 in (2e-3, 4e-3):
        sc, sol = _solve({"membrane.tension": 0.02, "membrane.patch_radius": 200.0,
                          "coat.area": 3.0 * 2.0 * math.pi * 20.0 ** 2,
                          "coat.spontaneous_curvature": c0 / 20.0,
                          "mesh.intervals": 240, "mesh.degree": 4, "mesh.edge_cluster": 100.0},
                         gamma=1000.0)
        dim = sc.dimensionless()
        lin = linear_solution(dim)
        e = np.array([sol.tip_curvature / lin.h0 - 1, sol.tip_height / lin.y0 - 1,
                      sol.energies["total"] / lin.energy - 1])
        assert np.all(np.abs(e) < 1e-4)
        errs.append(np.abs(e))
        r = solve_shape_bvp(dim, guess_from_linear(dim, lin), tol=1e-8)
        assert r.success
        assert abs(sol.tip_curvature / r.tip_curvature - 1) < 1e-6
    order = np.log2(errs[1] / errs[0])
    assert np.all((order > 1.5) & (order < 2.5)), order


def test_nlp_first_integral(grow):
    """Vertical force balance F = 0 on the NLP's solution, L = x^2 d[k (h - c)]/dalpha by finite
    differences of the arrays (first_integral_residual's default). F is a pointwise derivative
    quantity, so it is limited by the coat edge (C jumps over 1/gamma): measured max |F| 2.3e-4
    (4.4e-3 of the force scale max |x sin psi lam|) overall, 2.5e-6 (4.7e-5 of it) beyond
    5/gamma from the edge. With L from the NLP's own polynomials (psi'' of the degree-d psi
    polynomial) it is worse near the edge (5e-3) and 8.6e-7 beyond 10/gamma."""
    dim, sol, _, _ = grow
    g = guess_from_solution(sol)
    scale = np.max(np.abs(g["x"] * np.sin(g["psi"]) * g["lam"]))
    F = first_integral_residual(g["alpha"], g["x"], g["y"], g["psi"], g["h"], g["lam"], dim)
    away = np.abs(g["alpha"] - dim.alpha0) > 5.0 / dim.gamma
    assert np.max(np.abs(F)) < 1e-2 * scale
    assert np.max(np.abs(F[away])) < 2e-4 * scale
    lam = np.interp(sol.alpha, sol.alpha_nodes[1:], sol.tension)
    idx, L = collocation_moment(sol, dim)
    Fp = first_integral_residual(sol.alpha[idx], sol.x[idx], sol.y[idx], sol.psi[idx],
                                 sol.h[idx], lam[idx], dim, L=L)
    far = np.abs(sol.alpha[idx] - dim.alpha0) > 10.0 / dim.gamma
    assert np.max(np.abs(Fp[far])) < 1e-4 * scale
    print(f"first integral: max|F| fd {np.max(np.abs(F)):.2e} (away {np.max(np.abs(F[away])):.2e}), "
          f"poly far {np.max(np.abs(Fp[far])):.2e}, scale {scale:.2e}")
