"""Accuracy: the a-posteriori error estimate of every reported output, and what
`solver.accuracy` (a relative tolerance) measures.

The outputs (`OUTPUTS`) are H(0), z(0), the neck radius, the energies (total, Helfrich,
bending H^2, tension, pressure) and the load's force (a fold's coat area: `fold_estimate`). The
error of output Q on a mesh of N intervals of degree d is estimated as

    est_Q = |Q_d - Q_d+2| / max(|Q_d+2|, floor_Q),

Q_d+2 the same step solved on the same intervals at degree d + 2 (the same nodes and NLP
parameters: coat, load target, edge work; `HigherDegree`). Its error is ~h^2 times the degree-d
one's (at degree >= 3 collocation converges at order >= d in the outputs, tests/test_convergence.py),
so est_Q is the relative error of Q_d to a factor 1 + O(h^2) in the asymptotic range.
`floor_Q` (`FLOORS`) makes the tolerance absolute where an output can be ~0 (a nearly flat
patch's z(0), a force near zero, an energy term that vanishes): there est_Q is the error in
units of the floor.

The refined solve is cheap because it starts from the exact refinement of the step's solution:
a degree-d polynomial is one of degree d + 2, so the refined NLP's variables are the coarse
polynomials at its Radau points and its multipliers (the costates at the same nodes, the same
constraints) are the coarse ones (`HigherDegree.prolong`); Newton's corrector on the condensed
form (casmem.solvers.newton) converges from there in one factorization and a few chord steps.
Its outputs are read in the condensed form too (the stage measures of casmem.transcription.
condensed), without a full Solution; if Newton cannot, IPOPT solves the refined NLP from the same
start (then Newton-polished). Degree 8 refines to 9 (CasADi's Radau points stop there), degree 9
halves the intervals instead (`HalvedMesh`).

The same refined solve gives the error's place: `Estimate.indicator[k]` is, on interval k, the
largest difference between the refined and the coarse psi at the refined points with the
difference at the interval's two ends (the propagated, global part) taken out: the local
interpolation error of the angle, which the error control (casmem.solvers.control)
equidistributes.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from .outcomes import ESTIMATED
from ..model import energy
from ..transcription.collocation import radau
from ..transcription.nlp import problem_for
from ..transcription.solution import Solution, neck_radius


# --- the outputs and their floors ---------------------------------------------------------------
# (name, floor in physical units, unit); an output's error is relative to max(|value|, floor)
# The energies' floor is the bending energy of a sphere, 8 pi kappa = 4 pi k of the bare membrane
# ("sphere": 980 kBT at 320 pN nm): small terms (a bud at its spontaneous curvature has a Helfrich
# energy of ~2 kBT) are held to tol x that, which is also above the round-off of the energy
# integrals near a closing neck (~1e-8 kBT at 768 x 6 intervals).
FLOORS = {
    "tip_curvature": (1e-4, "1/nm"),
    "tip_height": (1.0, "nm"),
    "neck_radius": (1.0, "nm"),
    "energy_total": (1.0, "sphere"),
    "energy_helfrich": (1.0, "sphere"),
    "energy_bending_H2": (1.0, "sphere"),
    "energy_tension": (1.0, "sphere"),
    "energy_pressure": (1.0, "sphere"),
    "force": (1.0, "pN"),
}
UNITS = {"sphere": "x 8 pi kappa (4 pi k of the bare membrane)"}
OUTPUTS = ESTIMATED                 # (their columns: casmem.io.rows.ESTIMATE_COLUMNS)
assert set(FLOORS) == set(OUTPUTS)
FOLD_FLOOR_NM2 = 1.0        # a fold's coat area: relative to max(|area|, 1 nm^2)
ENERGIES = tuple(k for k in OUTPUTS if k.startswith("energy_"))

FLOORS_TEXT = ("relative error of every output, with absolute floors where an output can be ~0: "
               + ", ".join(f"{k} {v:g} {UNITS.get(u, u)}" for k, (v, u) in FLOORS.items())
               + f", fold areas {FOLD_FLOOR_NM2:g} nm^2")

METHOD = ("|Q_d - Q_d+2| / max(|Q_d+2|, floor) for every output Q: the step re-solved on the same "
          "intervals at degree d + 2 (same nodes and NLP parameters; at degree 9 on every interval "
          "halved), Newton from the exact refinement of the solution (IPOPT if it cannot); floors: " + ", ".join(f"{k} {v:g} {UNITS.get(u, u)}" for k, (v, u) in FLOORS.items()))


def floors(scene) -> dict:
    """The floors (FLOORS) of a scene in its dimensionless units (lengths R0, energies 2 pi k0,
    forces 2 pi k0 / R0)."""
    dim = scene.dimensionless()
    out = {}
    for k, (v, unit) in FLOORS.items():
        # (energies E / (2 pi k0): a sphere's 4 pi k0 is 2)
        out[k] = v * {"1/nm": dim.R0, "nm": 1.0 / dim.R0, "sphere": 2.0, "pN": 1.0 / dim.force_unit_pN}[unit]
    return out


def output_values(sol: Solution) -> dict:
    """The outputs of a converged Solution (dimensionless; None where there is none: no neck,
    no load)."""
    out = {"tip_curvature": sol.tip_curvature, "tip_height": sol.tip_height, "neck_radius": sol.neck_radius()}
    for k in ENERGIES:
        out[k] = sol.energies[k[len("energy_"):]]
    out["force"] = sol.load_multiplier
    return out


def vesicle_estimate(sol: Solution, scene, ipopt_options: Optional[dict] = None) -> "Estimate":
    """A closed vesicle's estimate: every output of sol against the vesicle re-solved on every
    interval halved (casmem.solvers.vesicle.refined_solution, IPOPT; no Newton path, so not the
    patch's degree d + 2), |Q_N - Q_2N| / max(|Q_2N|, floor). With degree-4 Radau collocation the
    error falls like h^5, so the halved mesh's own error is ~1/32 of sol's: the difference is
    sol's error to ~3 %. No indicator: the error control moves a vesicle to the size the
    estimate's order predicts, on nodes fitted to its solution (casmem.solvers.control)."""
    from .vesicle import refined_solution
    t0 = time.perf_counter()
    fine = refined_solution(sol, ipopt_options if ipopt_options is not None else scene.ipopt_options())
    if fine is None:
        return Estimate({k: math.nan for k in OUTPUTS}, seconds=time.perf_counter() - t0)
    values = output_values(fine)
    return Estimate(relative_errors(output_values(sol), values, floors(scene)), values, None,
                    time.perf_counter() - t0, "ipopt", fine)


def relative_errors(values: dict, refined: dict, fl: dict) -> dict:
    """est_Q of every output (module docstring); nan where the refined value is missing, 0
    where the output is absent on both."""
    out = {}
    for k in OUTPUTS:
        a, b = values.get(k), refined.get(k)
        if a is None and b is None:
            out[k] = 0.0
        elif a is None or b is None or not (math.isfinite(a) and math.isfinite(b)):
            out[k] = math.nan
        else:
            out[k] = abs(a - b) / max(abs(b), fl[k])
    return out


def worst(errors: dict) -> float:
    """The largest error over the outputs (nan if any is unknown)."""
    vals = list(errors.values())
    if any(not math.isfinite(v) for v in vals):
        return math.nan
    return max(vals) if vals else 0.0


@dataclass
class Estimate:
    """The error estimate of one solution."""
    errors: dict                      # output -> est (relative, with floors); nan: unknown
    refined: dict = field(default_factory=dict)   # output -> value on the refined mesh (dimensionless)
    indicator: Optional[np.ndarray] = None        # per interval: the local error of psi (module docstring)
    seconds: float = 0.0
    path: str = ""                    # "newton" | "ipopt" | "" (the refined solve failed)
    # a vesicle's: the solve on every interval halved, the refinement's warm start (it is the
    # more accurate of the two; from the step itself, a coarse mesh's spurious solution near a
    # closing neck, a refinement can stay on it)
    solution: Optional[Solution] = field(default=None, repr=False, compare=False)

    @property
    def worst(self) -> float:
        return worst(self.errors)

    @property
    def ok(self) -> bool:
        return bool(self.path)


# --- the refined discretization ----------------------------------------------------------------
def _basis(tau: np.ndarray, t: np.ndarray) -> np.ndarray:
    """B[j, i] = l_i(t_j), the Lagrange basis through the nodes tau at the points t."""
    B = np.ones((len(t), len(tau)))
    for i in range(len(tau)):
        for o in np.delete(tau, i):
            B[:, i] *= (t - o) / (tau[i] - o)
    return B


def _cubic(s: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v(s) at t by cubic Lagrange interpolation on the 4 nearest nodes (linear below 4)."""
    n = len(s)
    if n < 4:
        return np.interp(t, s, v)
    lo = np.clip(np.searchsorted(s, t) - 2, 0, n - 4)
    idx = lo[:, None] + np.arange(4)[None, :]
    S, V = s[idx], v[idx]
    out = np.zeros_like(t)
    for i in range(4):
        w = np.ones_like(t)
        for j in range(4):
            if j != i:
                w *= (t - S[:, j]) / (S[:, i] - S[:, j])
        out += w * V[:, i]
    return out


# the Newton corrector's tries on the refined mesh, (first_growth, max_iter)
NEWTON_TRIES = ((10.0, 8), (1e3, 20))
# a refined solve whose residual stalls below this (the round-off floor of a big mesh: 1,536 x 6
# stalls at 1.3e-10, above the corrector's 1e-10) is converged for the estimate
STALL_OK = 1e-9     # (casmem.solvers.newton.FLOOR)


class Refinement:
    """A refined discretization of one structure (`fine`) and the exact map of a solution onto
    it (`prolong`): `HigherDegree` (the estimate's) or `HalvedMesh`."""

    def __init__(self, structure, fine):
        from .newton import newton_for
        self.structure, self.fine = structure, fine
        self.prob, self.prob2 = problem_for(structure), problem_for(fine)
        self.nk, self.nk2 = newton_for(structure), newton_for(fine)
        tau, _, _, A, _ = radau(structure.degree)
        self.tau, self.A = tau, np.asarray(A)
        self._measures = None

    def _coarse(self, sol: Solution):
        """(z, lam, X, Y, psi values of each interval at its start and Radau points, nodes)."""
        cp = self.nk.cp
        z, lam = cp.from_original(sol.w, sol.lam_g, sol.lam_x, sol.p)
        X, Y, Psi = cp.points(z)
        PV = np.hstack([np.concatenate([[0.0], Psi[:-1, -1]])[:, None], Psi])
        return z, lam, X, Y, PV, sol.p[cp.param_slices["alpha_nodes"]]

    def indicator(self, z_fine: np.ndarray, z_start: np.ndarray) -> np.ndarray:
        """Per coarse interval: max |psi_fine - psi_coarse| at the refined points with its value
        at the interval's ends interpolated linearly taken out (the module docstring)."""
        cp2 = self.nk2.cp
        N = self.nk.cp.N
        D = (z_fine[cp2.ipsi] - z_start[cp2.ipsi]).reshape(N, -1)
        start = np.concatenate([[0.0], D[:-1, -1]])
        t = self.t_fine
        return np.abs(D - start[:, None] * (1.0 - t) - D[:, -1:] * t).max(axis=1)

    def solve(self, sol: Solution, ipopt_options: Optional[dict] = None):
        """(z, lam, p, path, z_start) of the refined solution (path "" and z None if neither
        Newton nor IPOPT converges)."""
        z2, lam2, _, p2 = self.prolong(sol)
        nk2 = self.nk2
        u0 = nk2.pack(z2, lam2)
        for growth, iters in NEWTON_TRIES:
            res = nk2.correct(u0, p2, first_growth=growth, max_iter=iters, floor=STALL_OK)
            if res.converged or res.residual <= STALL_OK:
                z, lam = nk2.unpack(res.u)
                if nk2.cp.bounds_ok(z):
                    return z, lam, p2, "newton", z2
                break
        from .scene_solver import ipopt_for
        w0, lg0, lx0 = nk2.cp.to_original(z2, lam2, p2)
        fine = ipopt_for(self.fine, dict(ipopt_options or {})).solve(p2, w0, lg0, lx0)
        if not fine.converged:
            return None, None, p2, "", z2
        # IPOPT's tol leaves ~1e-9 in the outputs: Newton-polished, like every IPOPT solution
        z, lam = nk2.cp.from_original(fine.w, fine.lam_g, fine.lam_x, fine.p)
        res = nk2.correct(nk2.pack(z, lam), p2, first_growth=10.0, max_iter=8)
        if not (res.converged or res.residual <= STALL_OK):
            return None, None, p2, "", z2
        z, lam = nk2.unpack(res.u)
        return z, lam, p2, "ipopt", z2

    # ---- outputs in the condensed form ----------------------------------------------------------
    def values(self, z: np.ndarray, lam: np.ndarray, p: np.ndarray) -> dict:
        """The outputs (output_values) of the refined solution (z, lam) at parameters p."""
        cp, prob = self.nk2.cp, self.prob2
        if self._measures is None:
            from .compiled import mapped
            names, fun = cp.stage_measures()
            self._measures = (names, mapped(fun, cp.N))
        names, f = self._measures
        f.args[0][:] = np.append(z, 0.0)[cp.local_index.ravel()]
        f.args[1][:] = cp.stage_parameters(p).ravel(order="F")
        (m,) = f()
        total = m.reshape(cp.N, len(names)).sum(axis=0)
        meas = dict(zip(names, total))
        terms = {}
        for t in energy.REGISTRY:
            if not self.fine.has(t.needs) or t.measure_name not in meas:
                terms[t.name] = 0.0
                continue
            coef = 1.0 if t.coefficient is None else prob.value(p, t.coefficient)
            terms[t.name] = coef * float(meas[t.measure_name])
        en = energy.reported(terms)
        X, _, Psi = cp.points(z)
        out = {"tip_curvature": cp.tip_curvature(z), "tip_height": float(z[cp.iy[0]]),
               "neck_radius": neck_radius(np.concatenate([[0.0], X.ravel()]),
                                          np.concatenate([[0.0], Psi.ravel()]), cp.d)}
        for k in ENERGIES:
            out[k] = en[k[len("energy_"):]]
        out["force"] = None
        if cp.load is not None:
            w = cp.to_original_primal(z)
            out["force"] = float(lam[cp.iload][0]) * prob.load_denominator(w, p)
        return out


class HigherDegree(Refinement):
    """The same intervals at degree d + 2 (d + 1 at degree 8: CasADi's Radau points stop at 9):
    the coarse polynomials at the new Radau points (exact), the multipliers (costates at the same
    nodes, the same constraints) unchanged. Its error is ~h^2 times the coarse one's, so
    |Q_d - Q_d+2| is the coarse error."""

    STEP = 2

    def __init__(self, structure):
        step = min(self.STEP, MAX_DEGREE - structure.degree)
        super().__init__(structure, replace(structure, degree=structure.degree + step))
        tau2 = radau(self.fine.degree)[0]
        self.t_fine = tau2[1:]
        self.B = _basis(self.tau, tau2[1:])

    def prolong(self, sol: Solution):
        """(z2, lam2, nodes, p2): sol in the degree-(d + 2) NLP (module docstring)."""
        cp, cp2 = self.nk.cp, self.nk2.cp
        z, lam, _, _, PV, an = self._coarse(sol)
        z2 = np.zeros(cp2.nz)
        z2[cp2.ix], z2[cp2.iy] = z[cp.ix], z[cp.iy]
        z2[cp2.ids] = z[cp.ids]
        z2[cp2.ipsi] = PV @ self.B.T
        z2[cp2.fixed] = 0.0
        p2 = self.prob2.parameter_vector_from(self.prob, sol.p, an)
        return z2, lam.copy(), an, p2


class HalvedMesh(Refinement):
    """The mesh with every interval halved at its arc-length midpoint (the same degree)."""

    def __init__(self, structure):
        super().__init__(structure, replace(structure, intervals=2 * structure.intervals))
        tau = self.tau
        self.t_fine = np.concatenate([tau[1:] / 2, 0.5 + tau[1:] / 2])     # the refined points in t
        self.B1, self.B2 = _basis(tau, tau[1:] / 2), _basis(tau, 0.5 + tau[1:] / 2)
        self.Bm = _basis(tau, np.array([0.5]))[0]

    def prolong(self, sol: Solution):
        """(z2, lam2, nodes2, p2): sol on the refined mesh: its polynomials at the refined
        points (exact), the costates (gap and area multipliers) interpolated in the arc length
        at the new midpoint nodes, the load multiplier kept."""
        cp, cp2 = self.nk.cp, self.nk2.cp
        N = cp.N
        z, lam, X, Y, PV, an = self._coarse(sol)
        ds = z[cp.ids]
        xk, yk = z[cp.ix[:-1]], z[cp.iy[:-1]]
        AV = np.hstack([an[:-1, None], an[:-1, None] + ds[:, None] * (X @ self.A.T)])
        z2 = np.zeros(cp2.nz)
        ev, od = np.arange(0, 2 * N, 2), np.arange(1, 2 * N, 2)
        z2[cp2.ix[ev]], z2[cp2.iy[ev]] = xk, yk
        z2[cp2.ix[od]] = np.hstack([xk[:, None], X]) @ self.Bm
        z2[cp2.iy[od]] = np.hstack([yk[:, None], Y]) @ self.Bm
        z2[cp2.ix[2 * N]], z2[cp2.iy[2 * N]] = z[cp.ix[N]], z[cp.iy[N]]
        z2[cp2.ids[ev]] = z2[cp2.ids[od]] = 0.5 * ds
        z2[cp2.ipsi[ev]] = PV @ self.B1.T
        z2[cp2.ipsi[od]] = PV @ self.B2.T
        z2[cp2.fixed] = 0.0
        nodes2 = np.empty(2 * N + 1)
        nodes2[0::2] = an
        nodes2[1::2] = AV @ self.Bm
        if np.any(np.diff(nodes2) <= 0):        # a wild polynomial: split in alpha instead
            nodes2[1::2] = 0.5 * (an[:-1] + an[1:])
        s_nodes = np.concatenate([[0.0], np.cumsum(ds)])
        s_mid = s_nodes[:-1] + 0.5 * ds
        lam2 = np.zeros(cp2.ng)
        for j in range(3):                # stage 2k+1 ends at coarse node k+1, 2k at the midpoint
            v = lam[j:3 * N:3]
            lam2[3 * od + j] = v
            lam2[3 * ev + j] = _cubic(s_nodes[1:], v, s_mid)
        if cp.load is not None:
            lam2[cp2.iload] = lam[cp.iload]
        p2 = self.prob2.parameter_vector_from(self.prob, sol.p, nodes2)
        return z2, lam2, nodes2, p2


_REFINEMENTS: dict = {}
MAX_DEGREE = 9            # CasADi's Radau points go to degree 9


def refinement_for(structure) -> Refinement:
    """The estimate's refinement of a structure (HigherDegree; HalvedMesh beyond degree 8)."""
    if structure not in _REFINEMENTS:
        kind = HigherDegree if structure.degree < MAX_DEGREE else HalvedMesh
        _REFINEMENTS[structure] = kind(structure)
    return _REFINEMENTS[structure]


def estimate(sol: Solution, scene, ipopt_options: Optional[dict] = None) -> Estimate:
    """The error estimate of every output of a converged solution (module docstring)."""
    t0 = time.perf_counter()
    if not sol.converged:
        return Estimate({k: math.nan for k in OUTPUTS})
    if sol.structure.vesicle:
        return vesicle_estimate(sol, scene, ipopt_options)
    ref = refinement_for(sol.structure)
    z, lam, p2, path, z0 = ref.solve(sol, ipopt_options if ipopt_options is not None else scene.ipopt_options())
    if not path:
        return Estimate({k: math.nan for k in OUTPUTS}, seconds=time.perf_counter() - t0)
    fine = ref.values(z, lam, p2)
    errors = relative_errors(output_values(sol), fine, floors(scene))
    return Estimate(errors, fine, ref.indicator(z, z0), time.perf_counter() - t0, path)


def fold_refined(scene, sol: Solution, v: float, z: float, control: str, dF_dv: float, tol=None):
    """(v, solution, z) of a fold on the estimate's refined discretization (refinement_for:
    degree d + 2 on the same intervals, every interval halved at degree 9), or (None, None,
    None): the held problem (`control`, R0 units) solved for F(v; z) = 0 from the exact
    refinement of the fold's solution sol at its displacement z, then the refined fold located
    at the root of the refined stiffness by a secant in z (FOLD_ZTOL). |v - v_2| / v estimates
    the error of the fold's value (`fold_located` on the refined discretization).

    The root moves with the discretization: v is stationary there, but near the cusp the curve
    turns sharply enough that v_2 at the coarse fold's z differed from the refined fold by as
    much as the coarse error itself (an estimate 3x below the error at 48 x 6)."""
    ref = refinement_for(sol.structure)
    zf, lamf, p2, path, _ = ref.solve(sol)
    if not path:
        return None, None, None
    w, lg, lx = ref.nk2.cp.to_original(zf, lamf, p2)
    sol2 = ref.prob2.read(w, lg, lx, p2, "ok", "the refined fold", "newton", 0, 0.0, 0.0)
    # the held problem on the refined discretization itself (its intervals and its degree: a
    # held solve at the fold's own degree re-found the fold, an estimate 600x below its error)
    return fold_located(scene.with_mesh(ref.fine.intervals, ref.fine.degree), sol2, v, z, control, dF_dv, tol)


def fold_located(scene, warm: Solution, v: float, z: float, control: str, dF_dv: float, tol=None):
    """(v, solution, z) of the fold next to (v, z) on `scene`'s mesh (intervals and degree), or
    (None, None, None): the held problem solved for F(v; z) = 0 from `warm` (a solution of any
    mesh near the fold), then the fold located at the root of the stiffness by a secant in z
    (FOLD_DZ, FOLD_ZTOL), each point iterated on v to round-off, or with a tolerance `tol` (the
    fold's solver.accuracy) to FOLD_VTOL x tol (fewer held solves; still far below any error
    the estimate compares)."""
    vtol = 1e-13 if tol is None else max(1e-13, FOLD_VTOL * tol)
    from .core.held import HeldSolver
    held = HeldSolver(scene, keep_nodes=True)
    slope = dF_dv if math.isfinite(dF_dv) and dF_dv != 0 else 1.0

    def at(zz, warm, v_guess):
        # F is ~0 on both meshes: iterate on v itself (the secant's F tolerance pins v only to
        # FTOL / |dF/dv|, ~1e-9 of a coat area)
        eq = held.equilibrium(zz, v_guess, warm, slope, control, ftol=0.0, rtol=vtol)
        if eq is None:
            return None, math.nan
        k, _ = held.stiffness(eq.value, zz, eq.solution, control)
        return eq, k

    ea, ka = at(z, warm, v)
    if ea is None:
        return None, None, None
    best = (abs(ka), z, ea)
    za, zb = z, z + FOLD_DZ
    for _ in range(8):
        if not math.isfinite(ka):
            break
        eb, kb = at(zb, ea.solution, ea.value)
        if eb is None or not math.isfinite(kb) or kb == ka:
            break
        if abs(kb) < best[0]:
            best = (abs(kb), zb, eb)
        zc = zb - kb * (zb - za) / (kb - ka)
        if abs(zc - z) > 100 * FOLD_DZ:        # not the root next to the given fold's
            break
        if abs(zc - zb) <= FOLD_ZTOL:
            ec, kc = at(zc, eb.solution, eb.value)
            if ec is not None:
                best = (abs(kc), zc, ec)
            break
        za, ka, ea, zb = zb, kb, eb, zc
    _, z2, eq = best
    return eq.value, eq.solution, z2


FOLD_DZ = 1e-4      # the refined fold's secant: its first step in z (R0 units, 2e-3 nm at R0 = 20 nm)
FOLD_ZTOL = 1e-9    # ... and its tolerance (v is flat at the root: its error ~ v'' ztol^2, negligible)
FOLD_VTOL = 1e-6    # with a tolerance: v pinned to this fraction of it


def fold_estimate(scene, sol: Solution, v: float, z: float, control: str, dF_dv: float, tol=None,
                  refine: bool = False, max_intervals: Optional[int] = None, margin: float = 1.0):
    """(v, solution, estimate, z, stalled) of a fold: its relative error estimate
    (`fold_refined`, floor FOLD_FLOOR_NM2); with `refine`, while that is above margin x tol
    (the error control's MARGIN: an estimate of 0.94 tol was 1.17 tol off at 24 x 4), the fold
    moves to the refined discretization (its estimate from the next refinement), up to
    max_intervals. A refinement whose estimate is not below STALL_FOLD x the last one is the
    fold's round-off floor (stalled True): the fold found before it is kept, with its estimate.

    Measured near the cusp (0.0125 pN/nm): the folds of degree 6-7 meshes are within 1e-11 to
    8e-11 of the shape-equation fold locator, those of degree 8 and 9 within 1.5e-10 to 3e-10
    (the Radau bases' conditioning), so estimates from degree 8 or 9 stop near 1e-10 and a walk
    that kept refining moved the fold to 2e-9."""
    floor = FOLD_FLOOR_NM2 if scene.get("scan.parameter") == "coat.area" else 0.0
    best = None
    for _ in range(4):
        v2, s2, z2 = fold_refined(scene, sol, v, z, control, dF_dv, tol)
        if v2 is None:
            break
        est = abs(v - v2) / max(abs(v2), floor, 1e-300)
        if best is not None and not est < STALL_FOLD * best[2]:
            return best + (True,)
        best = (v, sol, est, z)
        if not refine or tol is None or est <= margin * tol or (max_intervals and s2.structure.intervals * 2 > max_intervals):
            break
        v, sol, z = v2, s2, z2
    if best is None:
        return v, sol, math.nan, z, False
    return best + (False,)


STALL_FOLD = 0.5


def fit_mesh(scene):
    """(scene, note, first) for casmem.pipeline.fitted: the scene as given. The mesh is no longer
    fitted before a walk: the error control (casmem.solvers.control) starts every walk on the
    convergence table's mesh for solver.accuracy and refines it where the error is after each
    step, the first included."""
    return scene, None, None


def accuracy_note(scene, rows) -> "str | None":
    """A note when solver.accuracy is set and some row's estimate exceeds it."""
    acc = scene.get("solver.accuracy")
    if acc is None:
        return None
    over = [(float(r["error_estimate"]), r.get("scan_value")) for r in rows
            if r.get("error_estimate") not in (None, "") and not float(r["error_estimate"]) <= acc]
    if not over:
        return None
    worst_ = max(over, key=lambda t: t[0] if math.isfinite(t[0]) else math.inf)
    return (f"solver.accuracy {acc:g} not met on {len(over)} of {len(rows)} rows (largest estimate "
            f"{worst_[0]:.2g} at {worst_[1]}; the rows' flag says 'inaccurate' and their message why)")
