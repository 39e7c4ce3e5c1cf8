"""Independent checks: the small-slope closed form (casmem.linear) and the shape-equation BVP
(casmem.verify.bvp). Every truth here is computed independently of the code under test:
a direct finite-difference minimization of the small-slope energy, power-law scaling of the
nonlinear error, the Taylor sensitivity of the linear solution, and the structure of the ODE."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from casmem.model.physics import Dimensionless
from casmem.verify.linear import linear_solution
from casmem.verify.bvp import (solve_shape_bvp, guess_from_linear, first_integral_residual,
                        pole_series, shape_rhs, pole_taylor)

K_BARE = 320.0          # pN nm
R0 = 20.0               # nm
LAM0 = 0.02 * R0 ** 2 / K_BARE      # 0.02 pN/nm, dimensionless


def scene(**kw):
    base = dict(alpha_max=50.0, alpha0=3.0, gamma=200.0, c0=2e-3, k_ratio=1.0, lam0=LAM0,
                pressure=0.0, k_bare=K_BARE)
    base.update(kw)
    return Dimensionless(**base)


# --------------------------------------------------------------------------- the truth for
# the linear theory: minimize the discretized small-slope energy directly (no Euler-Lagrange,
# no Bessel functions). Finite volumes on a uniform grid, z(R) = 0, zero flux z'(R) = 0, the
# coat edge on a cell face.
def fd_minimize(c0, k_in, lam0, rc, N, p=0.0):
    m = N // 8
    dr = rc / (m + 0.5)
    R = N * dr
    r = np.arange(N + 1) * dr
    rf = (np.arange(N) + 0.5) * dr
    lo = np.concatenate([[0.0], rf])
    hi = np.concatenate([rf, [R]])
    area = 0.5 * (hi ** 2 - lo ** 2)
    n = N                                   # unknowns z_0 .. z_{N-1}; z_N = 0
    rows = np.concatenate([np.arange(N), np.arange(N - 1)])
    cols = np.concatenate([np.arange(N), np.arange(1, N)])
    vals = np.concatenate([-np.ones(N), np.ones(N - 1)]) / dr
    G = sp.csr_matrix((vals, (rows, cols)), shape=(N, n))          # z' at faces
    rowsD = np.concatenate([np.arange(N), np.arange(1, N + 1)])
    colsD = np.concatenate([np.arange(N), np.arange(N)])
    valsD = np.concatenate([rf / area[:N], -rf / area[1:]])
    D = sp.csr_matrix((valsD, (rowsD, colsD)), shape=(N + 1, N))    # flux divergence
    W = D @ G                                                        # lap z at nodes
    C = np.where(r < rc, c0, 0.0)
    K = np.where(r < rc, k_in, 1.0)
    # E = sum area K (w/2 - C)^2 + lam0/2 sum (z')^2 rf dr - p sum z area  (per 2 pi)
    Q = 0.5 * W.T @ sp.diags(area * K) @ W + lam0 * G.T @ sp.diags(rf * dr) @ G
    b = W.T @ (area * K * C) + p * area[:n]
    z = spl.spsolve(Q.tocsc(), b)
    w = W @ z
    zf = np.concatenate([z, [0.0]])
    E = (np.sum(area * K * (0.5 * w - C) ** 2) + 0.5 * lam0 * np.sum((G @ z) ** 2 * rf * dr)
         - p * np.sum(zf * area))
    return dict(R=R, h0=0.5 * w[0], y0=z[0], E=E)


@pytest.mark.parametrize("k_ratio,lam_pN,alpha0,p", [(1.0, 0.02, 3.0, 0.0), (1.0, 0.2, 3.0, 0.0),
                                                     (3.0, 0.02, 7.0, 0.0), (1.0, 0.02, 3.0, 1e-5)])
def test_linear_matches_direct_energy_minimization(k_ratio, lam_pN, alpha0, p):
    lam0 = lam_pN * R0 ** 2 / K_BARE
    rc = math.sqrt(2 * alpha0)
    fd = fd_minimize(2e-3, k_ratio, lam0, rc, 3200, p=p)
    dim = scene(alpha0=alpha0, alpha_max=0.5 * fd["R"] ** 2, k_ratio=k_ratio, lam0=lam0, pressure=p)
    lin = linear_solution(dim)
    assert abs(lin.h0 / fd["h0"] - 1) < 2e-4
    assert abs(lin.y0 / fd["y0"] - 1) < 2e-4
    assert abs(lin.energy / fd["E"] - 1) < 2e-4
    # closed-form minimum energy = the quadrature of its terms
    assert lin.energy == pytest.approx(lin.helfrich + lin.tension + lin.pressure_energy, rel=1e-9)
    # boundary conditions and signs
    assert abs(lin.z(lin.R)) < 1e-14 and abs(lin.dz(lin.R)) < 1e-12 * abs(lin.y0)
    if p == 0.0:
        assert lin.y0 < 0 < lin.h0


def test_linear_large_qR_is_finite():
    lin = linear_solution(scene(alpha_max=200.0, lam0=2.0 * R0 ** 2 / K_BARE))   # q R ~ 45
    assert lin.q_out * lin.R > 40
    assert np.all(np.isfinite([lin.h0, lin.y0, lin.energy])) and np.all(np.isfinite(lin.z_r))


# --------------------------------------------------------------------------- pole series
def test_pole_series_solves_the_ode():
    """Complex-step derivative of the series minus the ODE right-hand side: O(s^7) for the
    fields whose series is complete (x, y, psi, L) and O(s^5) for h, lam, which see the
    omitted alpha^3 Taylor term of a coat reaching the pole (here deliberately broad)."""
    dim = scene(alpha0=0.3, gamma=3.0, c0=0.5, k_ratio=3.0, lam0=0.1, pressure=0.2)
    tay = pole_taylor(dim)
    h0, y0, l0 = 0.7, -2.0, 0.3
    res = []
    for s in (0.02, 0.01):
        d = 1e-30
        Yc = pole_series(s + 1j * d, h0, y0, l0, dim.pressure, *tay)
        Y = pole_series(s, h0, y0, l0, dim.pressure, *tay)
        res.append(np.abs(Yc.imag / d - shape_rhs(s, Y, dim)))
    order = np.log2(res[0] / np.maximum(res[1], 1e-300))
    for i in (1, 4):       # y, L: clean 7th order
        assert order[i] > 6.5
    for i in (3, 5):       # h, lam
        assert order[i] > 4.5
    assert np.all(res[1] < 1e-10)


# --------------------------------------------------------------------------- BVP checks
def test_bvp_flat_patch():
    dim = scene(c0=0.0)
    g = guess_from_linear(scene(c0=2e-3))       # start from a curved guess
    r = solve_shape_bvp(dim, g, tol=1e-8)
    assert r.success
    assert np.max(np.abs(r.y)) < 1e-10 and np.max(np.abs(r.h)) < 1e-10
    assert np.max(np.abs(r.psi)) < 1e-10
    assert np.max(np.abs(r.lam - dim.lam0)) < 1e-12
    assert abs(r.edge_radius - math.sqrt(2 * dim.alpha_max)) < 1e-9
    assert abs(r.energies["helfrich"]) < 1e-18
    assert abs(r.energies["total"]) < 1e-10      # tension: lam0 (alpha_max - x_e^2/2), rounding of x_e


def test_bvp_approaches_linear_theory_as_c0_squared():
    errs = []
    for c0 in (2e-3, 4e-3):
        dim = scene(c0=c0, gamma=2000.0)
        lin = linear_solution(dim)
        r = solve_shape_bvp(dim, guess_from_linear(dim, lin), tol=1e-8)
        assert r.success
        e = np.array([r.tip_curvature / lin.h0 - 1, r.tip_height / lin.y0 - 1,
                      r.energies["total"] / lin.energy - 1])
        assert np.all(np.abs(e) < 1e-4)
        errs.append(np.abs(e))
    order = np.log2(errs[1] / errs[0])
    assert np.all((order > 1.5) & (order < 2.5)), order


def test_bvp_pressure_sign_against_linear_theory():
    """+ p V in E with V = pi int r^2 dz: p > 0 lifts the membrane (z > 0, H < 0); the BVP's
    p enters as in the paper (p = -2 lambda H for a sphere)."""
    dim = scene(c0=0.0, pressure=1e-5)
    lin = linear_solution(dim)
    r = solve_shape_bvp(dim, guess_from_linear(dim, lin), tol=1e-8)
    assert r.success
    assert r.tip_height > 0 and r.tip_curvature < 0
    assert abs(r.tip_height / lin.y0 - 1) < 1e-5
    assert abs(r.tip_curvature / lin.h0 - 1) < 1e-5
    assert abs(r.energies["total"] / lin.energy - 1) < 1e-5


def test_edge_conditions_differ_by_the_predicted_amount():
    """natural minus paper: the edge tension differs by k h_edge^2, which shifts h(0) by
    (dh0/dlam0) k h_edge^2 with the sensitivity taken from the linear theory."""
    dim = scene(c0=4e-3)
    lin = linear_solution(dim)
    g = guess_from_linear(dim, lin)
    rn = solve_shape_bvp(dim, g, edge="natural", tol=1e-8)
    rp = solve_shape_bvp(dim, g, edge="paper", tol=1e-8)
    assert rn.success and rp.success
    dl = rn.edge_curvature ** 2                     # k = 1 at the edge
    assert rn.edge_tension - dim.lam0 == pytest.approx(dl, rel=1e-9)
    assert rp.edge_tension == pytest.approx(dim.lam0, rel=1e-12)
    eps = 1e-3 * dim.lam0
    lp, lm = (linear_solution(dataclasses.replace(dim, lam0=dim.lam0 + e_)) for e_ in (eps, -eps))
    pred_h = (lp.h0 - lm.h0) / (2 * eps) * dl
    pred_y = (lp.y0 - lm.y0) / (2 * eps) * dl
    dh = rn.tip_curvature - rp.tip_curvature
    dy = rn.tip_height - rp.tip_height
    assert dh != 0.0 and abs(dh / rn.tip_curvature) < 1e-5          # nonzero but small
    assert dh / pred_h == pytest.approx(1.0, abs=0.05)
    assert dy / pred_y == pytest.approx(1.0, abs=0.05)
    # the natural condition belongs to the energy: its solution is not higher
    assert rn.energies["total"] <= rp.energies["total"] + 1e-15


def test_first_integral_with_stiff_coat():
    """The vertical force balance F = 0 holds along a strongly curved solution with a
    rigidity gradient (it would not without the dk/dalpha terms); F from arrays only, with L
    by finite differences, as it will be applied to the NLP's output."""
    base = scene(gamma=20.0, k_ratio=7.5, c0=3e-3)
    g = guess_from_linear(base)
    for c0 in (0.03, 0.1, 0.2):
        dim = dataclasses.replace(base, c0=c0)
        r = solve_shape_bvp(dim, g, tol=1e-8)
        assert r.success
        g = dict(alpha=r.alpha, x=r.x, y=r.y, psi=r.psi, h=r.h, lam=r.lam)
    scale = np.max(np.abs(r.x * np.sin(r.psi) * r.lam))
    assert r.first_integral_max < 1e-9 * scale
    F = first_integral_residual(r.alpha, r.x, r.y, r.psi, r.h, r.lam, dim)
    assert np.max(np.abs(F)) < 1e-3 * scale
    assert r.tip_curvature > 0 and r.tip_height < 0
