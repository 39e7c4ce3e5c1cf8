"""Snapthrough folds from the shape equations: prescribe H(0), solve for the coat area.

Along the equilibrium family of coat growth at intermediate tension the coat area A turns
back twice (an S-curve in the (A, H(0)) plane), while the tip curvature H(0) is monotone. The
paper located the folds with bvp4c by swapping roles: H(0) is prescribed and the coat area is
an unknown. This module does exactly that with the shape BVP of `casmem.bvp`, independently
of the collocation NLP:

* `solve_area_for_tip_curvature(dim, guess, h0)`: the same six first-order equations in
  s = sqrt(2 alpha), the same pole series and edge conditions as `casmem.bvp.solve_shape_bvp`,
  but h(0) = h0 is given and the solve_bvp unknown parameters are (y0, l0, alpha0) instead of
  (h0, y0, l0). The count of boundary conditions is unchanged (6 at the pole from the series,
  3 at the edge; 6 states + 3 parameters). Everything that depends on the coat area is
  evaluated with the *current* alpha0 of solve_bvp's iterate: c(alpha) = c0 S(alpha; alpha0,
  gamma), k(alpha), their derivatives in the ODE, the Taylor coefficients of c and k at the
  pole in the series, and c, k at the edge in the natural edge condition. All of them go
  through one `Dimensionless` rebuilt with that alpha0 (`dataclasses.replace`), so they are
  consistent by construction with `casmem.bvp`.
* `locate_fold(dim, guess, h0_lo, h0_hi)`: the extremum of A(h0) on a bracket by bounded
  Brent (scipy minimize_scalar), every solve warm-started from the nearest solved h0.
* `walk_tip_curvature(dim, guess, h0_values)`: step h0 along the branch (to find brackets).

Warm starts. The coat edge is sharp (gamma = 20: 1/20 in alpha), and h follows the step of
c there. A guess from a solution at another coat area is mapped to the predicted alpha0 by a
piecewise-linear map of the material coordinate ([0, a_old] -> [0, a_new],
[a_old, a_max] -> [a_new, a_max]), which moves the coat-edge features with it, and the initial
solve_bvp mesh is clustered at the predicted edge. solve_bvp then refines.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
from scipy.integrate import solve_bvp
from scipy.optimize import minimize_scalar

from .bvp import (BVPResult, _initial_mesh, _pole_taylor, energies_from_solution,
                  first_integral_residual, pole_series, shape_rhs)
from .physics import Dimensionless, KBT_PN_NM, alpha_to_area

__all__ = ["AreaResult", "solve_area_for_tip_curvature", "guess_from_result", "remap_guess",
           "walk_tip_curvature", "locate_fold", "energies_kBT"]


@dataclass(frozen=True, eq=False)
class AreaResult:
    """The shape BVP at prescribed h0 with the coat area as the unknown.

    alpha0: coat area / (2 pi R0^2); coat_area_nm2 the same in nm^2; dim: the scene with that
    alpha0; bvp: the solution (arrays over alpha starting at the pole, energies with that
    alpha0, the tip values; bvp.tip_curvature is the prescribed h0).
    """
    h0: float
    alpha0: float
    coat_area_nm2: float
    dim: Dimensionless
    bvp: BVPResult

    @property
    def status(self) -> int:
        return self.bvp.status

    @property
    def success(self) -> bool:
        return self.bvp.status == 0

    @property
    def seconds(self) -> float:
        return self.bvp.seconds

    @property
    def tip_curvature_per_nm(self) -> float:
        return self.h0 / self.dim.R0


def guess_from_result(r) -> dict:
    """A guess dict (alpha, x, y, psi, h, lam, L and the scene's alpha0) from a BVPResult or an
    AreaResult."""
    b = r.bvp if isinstance(r, AreaResult) else r
    g = dict(alpha=b.alpha, x=b.x, y=b.y, psi=b.psi, h=b.h, lam=b.lam, L=b.L)
    if isinstance(r, AreaResult):
        g["alpha0"] = r.alpha0
    return g


def remap_guess(guess: dict, alpha0_old: float, alpha0_new: float, alpha_max: float) -> dict:
    """Move a guess's coat edge from alpha0_old to alpha0_new by the piecewise-linear map of the
    material coordinate that fixes the pole and the patch edge. The fields keep their values at
    the mapped points (so the step of h at the coat edge moves with it)."""
    a = np.asarray(guess["alpha"], float)
    if alpha0_old == alpha0_new:
        return dict(guess, alpha0=alpha0_new)
    lo = a <= alpha0_old
    an = np.empty_like(a)
    an[lo] = a[lo] * (alpha0_new / alpha0_old)
    an[~lo] = alpha0_new + (a[~lo] - alpha0_old) * ((alpha_max - alpha0_new) / (alpha_max - alpha0_old))
    an[-1] = alpha_max
    out = dict(guess, alpha=an, alpha0=alpha0_new)
    return out


def energies_kBT(energies: dict, dim: Dimensionless, kbt: float = KBT_PN_NM) -> dict:
    """Dimensionless energies (units 2 pi k_bare) in kBT."""
    f = dim.energy_unit_pN_nm / kbt
    return {k: float(v) * f for k, v in energies.items()}


# ----------------------------------------------------------------------------- the solve
def solve_area_for_tip_curvature(dim: Dimensionless, guess: dict, h0: float, edge: str = "natural",
                                 tol: float = 1e-8, alpha0_guess: Optional[float] = None,
                                 max_nodes: int = 200000, s_eps: float = 1e-3,
                                 series_order: int = 3, verbose: int = 0) -> AreaResult:
    """The shape BVP of `casmem.bvp` with h(0) = h0 prescribed and the coat area unknown.

    dim: the scene (its alpha0 is only the default start for the coat area); guess: dict of
    arrays over the material area (alpha increasing up to alpha_max; x, y, psi, h, lam;
    optional L; optional 'alpha0', the coat area the guess was computed at, default
    dim.alpha0). alpha0_guess: the coat area to start from (default: the guess's); the guess is
    remapped to it (`remap_guess`). h0 = H(0) R0. edge: "natural" or "paper" (as in
    solve_shape_bvp). tol: solve_bvp's tol and bc_tol.
    """
    if edge not in ("natural", "paper"):
        raise ValueError("edge must be 'natural' or 'paper'")
    t_start = time.perf_counter()
    h0 = float(h0)
    a_guess = float(guess.get("alpha0", dim.alpha0))
    a_start = a_guess if alpha0_guess is None else float(alpha0_guess)
    if not 0.0 < a_start < dim.alpha_max:
        raise ValueError(f"coat area alpha0 = {a_start:g} outside (0, alpha_max = {dim.alpha_max:g})")
    if a_start != a_guess:
        guess = remap_guess(guess, a_guess, a_start, dim.alpha_max)
    dim_s = replace(dim, alpha0=a_start)
    s_max = math.sqrt(2.0 * dim.alpha_max)
    ag = np.asarray(guess["alpha"], float)
    keep = np.concatenate([[True], np.diff(ag) > 0])
    ag = ag[keep]
    xg, yg, pg, hg, lg = (np.asarray(guess[k_], float)[keep] for k_ in ("x", "y", "psi", "h", "lam"))
    if "L" in guess:
        Lg = np.asarray(guess["L"], float)[keep]
    else:
        Lg = xg * xg * np.gradient(dim_s.k(ag) * (hg - dim_s.c(ag)), ag, edge_order=2)
    s_g = np.sqrt(2.0 * ag)

    mesh = _initial_mesh(dim_s, s_g, s_eps, s_max, 97)
    Y0 = np.vstack([np.interp(mesh, s_g, v) for v in (xg, yg, pg, hg, Lg, lg)])
    Y0[0] = np.maximum(Y0[0], 0.5 * mesh)       # keep x > 0 near the pole
    P0 = np.array([yg[0], lg[0], a_start])       # unknowns: y0, l0, alpha0
    near = mesh < min(0.05, 0.5 * math.sqrt(2.0 * a_start))
    if np.any(near):
        Y0[:, near] = pole_series(mesh[near], h0, P0[0], P0[1], dim.pressure, *_pole_taylor(dim_s),
                                  order=series_order)

    cache = {}

    def scene(a0):
        a0 = float(a0)
        d = cache.get(a0)
        if d is None:
            if len(cache) > 64:
                cache.clear()
            d = cache[a0] = replace(dim, alpha0=a0)
        return d

    def fun(s, Y, P):
        return shape_rhs(s, Y, scene(P[2]))

    def bc(Ya, Yb, P):
        d = scene(P[2])
        ser = pole_series(s_eps, h0, P[0], P[1], d.pressure, *_pole_taylor(d), order=series_order)
        a_e = d.alpha_max
        lam_edge = d.lam0
        if edge == "natural":
            lam_edge = d.lam0 + d.k(a_e) * (Yb[3] ** 2 - d.c(a_e) ** 2)
        return np.concatenate([Ya - ser, [Yb[2], Yb[1], Yb[5] - lam_edge]])

    res = solve_bvp(fun, bc, mesh, Y0, p=P0, tol=tol, max_nodes=max_nodes, verbose=verbose,
                    bc_tol=tol)
    y0, l0, a0 = (float(v) for v in res.p)
    dim_f = replace(dim, alpha0=a0)
    s_n, Yn = res.x, res.y
    x_edge = float(Yn[0, -1])
    en = energies_from_solution(res.sol, s_n, dim_f, s_eps, h0, x_edge)
    alpha = np.concatenate([[0.0], 0.5 * s_n ** 2])
    x = np.concatenate([[0.0], Yn[0]])
    y = np.concatenate([[y0], Yn[1]])
    psi = np.concatenate([[0.0], Yn[2]])
    h = np.concatenate([[h0], Yn[3]])
    L = np.concatenate([[0.0], Yn[4]])
    lam = np.concatenate([[l0], Yn[5]])
    F = first_integral_residual(alpha[1:], x[1:], y[1:], psi[1:], h[1:], lam[1:], dim_f, L=L[1:])
    b = BVPResult(status=int(res.status), message=str(res.message), alpha=alpha, x=x, y=y,
                  psi=psi, h=h, lam=lam, L=L, tip_curvature=h0, tip_height=y0, tip_tension=l0,
                  edge_radius=x_edge, edge_curvature=float(Yn[3, -1]),
                  edge_tension=float(Yn[5, -1]), energies=en,
                  first_integral_max=float(np.max(np.abs(F))), n_nodes=int(len(s_n)),
                  seconds=time.perf_counter() - t_start, edge=edge, s_eps=s_eps, sol=res.sol)
    return AreaResult(h0=h0, alpha0=a0, coat_area_nm2=alpha_to_area(a0, dim.R0), dim=dim_f, bvp=b)


# ----------------------------------------------------------------------------- along the branch
class _Bank:
    """Solved points (h0 -> AreaResult), for warm starts from the nearest h0 and a linear
    prediction of the coat area from the two nearest."""

    def __init__(self, dim, edge, tol, solve_kw):
        self.dim, self.edge, self.tol, self.kw = dim, edge, tol, solve_kw
        self.pts: dict = {}
        self.seed: Optional[dict] = None
        self.solves = 0

    def add(self, r: AreaResult):
        self.pts[r.h0] = r

    def guess_for(self, h0):
        if not self.pts:
            return self.seed, None
        hs = np.array(sorted(self.pts))
        order = np.argsort(np.abs(hs - h0))
        a = self.pts[hs[order[0]]]
        pred = a.alpha0
        if len(hs) >= 2:
            b = self.pts[hs[order[1]]]
            if b.h0 != a.h0:
                pred = a.alpha0 + (b.alpha0 - a.alpha0) / (b.h0 - a.h0) * (h0 - a.h0)
                # a prediction is only a start; keep it within a tanh width or two of the nearest
                lim = 2.0 / self.dim.gamma
                pred = min(max(pred, a.alpha0 - lim), a.alpha0 + lim)
        return guess_from_result(a), pred

    def solve(self, h0) -> AreaResult:
        h0 = float(h0)
        if h0 in self.pts:
            return self.pts[h0]
        g, pred = self.guess_for(h0)
        self.solves += 1
        r = solve_area_for_tip_curvature(self.dim, g, h0, edge=self.edge, tol=self.tol,
                                         alpha0_guess=pred, **self.kw)
        if not r.success and pred is not None and pred != g.get("alpha0"):
            # retry from the nearest solution's own coat area
            r = solve_area_for_tip_curvature(self.dim, g, h0, edge=self.edge, tol=self.tol, **self.kw)
        if r.success:
            self.add(r)
        return r


def walk_tip_curvature(dim: Dimensionless, guess: dict, h0_values: Sequence[float],
                       edge: str = "natural", tol: float = 1e-8, min_step: float = 1e-5,
                       **solve_kw) -> list:
    """Solve at each h0 in turn (warm-started from the previous), halving a step that fails.

    Returns the list of successful AreaResults (in the order solved; the h0 of intermediate
    half steps are included). Stops at the first h0 that cannot be reached.
    """
    bank = _Bank(dim, edge, tol, solve_kw)
    bank.seed = guess
    out = []
    targets = [float(v) for v in h0_values]
    i = 0
    last_h = None
    while i < len(targets):
        h = targets[i]
        r = bank.solve(h)
        if r.success:
            out.append(r)
            last_h = h
            i += 1
            continue
        if last_h is None or abs(h - last_h) < min_step:
            break
        targets.insert(i, 0.5 * (h + last_h))
    return out


def locate_fold(dim: Dimensionless, guess, h0_lo: float, h0_hi: float, kind: str = "maximum",
                edge: str = "natural", tol: float = 1e-8, xatol: float = 1e-7,
                kbt: float = KBT_PN_NM, seeds: Sequence = (), **solve_kw) -> dict:
    """The extremum of the coat area A(h0) on [h0_lo, h0_hi] (h0 = H(0) R0).

    kind: "maximum" (the open-branch fold) or "minimum" (the closed-branch fold). guess: a
    guess dict or an AreaResult/BVPResult near the bracket; seeds: more AreaResults (already
    solved with the same edge and tol) to warm-start from. Bounded Brent on A(h0) with
    absolute tolerance xatol in h0; each solve starts from the nearest solved h0.

    Returns a dict: coat_area_nm2, alpha0, h0, tip_curvature_per_nm, tip_height_nm, energies_kBT
    (total, helfrich, bending_H2, tension, pressure), interior (False if the extremum is at a
    bracket end, i.e. no fold inside), solves, seconds, edge, tol, and 'result' (the AreaResult).
    """
    if kind not in ("maximum", "minimum"):
        raise ValueError("kind must be 'maximum' or 'minimum'")
    t0 = time.perf_counter()
    bank = _Bank(dim, edge, tol, solve_kw)
    if isinstance(guess, (AreaResult, BVPResult)):
        if isinstance(guess, AreaResult) and guess.bvp.edge == edge:
            bank.add(guess)
        bank.seed = guess_from_result(guess)
    else:
        bank.seed = guess
    for s in seeds:
        if s.bvp.edge == edge:
            bank.add(s)
    sign = -1.0 if kind == "maximum" else 1.0
    failures = []

    def f(h):
        r = bank.solve(h)
        if not r.success:
            failures.append((float(h), r.bvp.message))
            return float("inf")
        return sign * r.alpha0

    # solve the bracket ends first, nearest to the seeds first, so Brent's probes are warm
    ends = sorted([h0_lo, h0_hi], key=lambda h: min([abs(h - p) for p in bank.pts] or [0.0]))
    for h in ends:
        f(h)
    opt = minimize_scalar(f, bounds=(h0_lo, h0_hi), method="bounded",
                          options={"xatol": xatol, "maxiter": 200})
    # the best solved point (Brent's last probe is not always the best)
    good = {h: r for h, r in bank.pts.items() if h0_lo <= h <= h0_hi}
    if not good:
        raise RuntimeError(f"no converged solve in [{h0_lo}, {h0_hi}]: {failures[:3]}")
    hbest = min(good, key=lambda h: sign * good[h].alpha0)
    r = good[hbest]
    # parabola through the three best points: the fold's h0 and area (area is flat there, so
    # this changes A by far less than the solve tolerance; h0 improves to ~xatol)
    hs = np.array(sorted(good, key=lambda h: abs(h - hbest))[:3])
    a_par, h_par = r.alpha0, hbest
    if len(hs) == 3:
        av = np.array([good[h].alpha0 for h in hs])
        cf = np.polyfit(hs - hbest, av, 2)
        if cf[0] * sign > 0:
            hv = -cf[1] / (2 * cf[0])
            if abs(hv) <= np.ptp(hs):
                h_par, a_par = hbest + hv, float(np.polyval(cf, hv))
    span = h0_hi - h0_lo
    interior = (hbest - h0_lo) > 10 * xatol + 1e-6 * span and (h0_hi - hbest) > 10 * xatol + 1e-6 * span
    R0 = dim.R0
    return {
        "turn": kind, "edge": edge, "tol": tol,
        "coat_area_nm2": alpha_to_area(r.alpha0, R0), "alpha0": r.alpha0,
        "h0": hbest, "tip_curvature_per_nm": hbest / R0,
        "coat_area_parabola_nm2": alpha_to_area(a_par, R0),
        "tip_curvature_parabola_per_nm": h_par / R0,
        "tip_height_nm": r.bvp.tip_height * R0,
        "tip_tension_pN_per_nm": r.bvp.tip_tension * dim.tension_unit_pN_per_nm,
        "edge_tension_pN_per_nm": r.bvp.edge_tension * dim.tension_unit_pN_per_nm,
        "energies_kBT": energies_kBT(r.bvp.energies, r.dim, kbt),
        "first_integral_max": r.bvp.first_integral_max, "n_nodes": r.bvp.n_nodes,
        "interior": bool(interior), "solves": bank.solves, "brent_evaluations": int(opt.nfev),
        "failures": failures, "seconds": time.perf_counter() - t0, "result": r,
        "points": sorted(bank.pts.values(), key=lambda p: p.h0),
    }
