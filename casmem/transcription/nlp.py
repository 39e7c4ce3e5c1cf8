"""The discretized meridian as a direct-collocation NLP, built once per structure.

Independent variable: arc length s (regular at the pole: x ~ s, psi ~ H(0) s).
Each material interval i carries the fixed area dalpha_i = alpha_{i+1} - alpha_i
(a parameter) and a free arc length ds_i. On it, x, y, psi are Radau collocation
polynomials of degree d; the curvature psi' is the derivative of the psi
polynomial (so it needs no variables), and the material area at the collocation
points follows from alpha' = x by the collocation integration matrix:
    alpha_ij = alpha_i + ds_i sum_k A_jk x_ik.
The local area constraint of interval i is its last row, ds_i sum_k w_k x_ik = dalpha_i.
Its multiplier is the costate of alpha at the end of the interval, which is the
membrane tension lambda~(alpha_{i+1}) (the Hamiltonian of the arc-length problem
vanishes, which makes lambda(edge) = lambda0 + k H_edge^2, the natural edge condition).

Cost (casmem.model.energy), in units of 2 pi k0 with lengths in R0:
    E* = sum_i ds_i sum_j w_j k~(h - c)^2 x  +  lam_e (alpha_max - x_edge^2 / 2)  [+ p~ V/(2 pi)]
No quadrature point sits on the pole, so sin(psi)/x is only evaluated at x > 0.
lam_e, the coefficient of the edge work, is lam0 for the natural edge condition
(lambda(edge) = lam0 + k h_edge^2). Its natural condition is lambda(edge) = lam_e + k h_edge^2,
so the paper's lambda(edge) = lam0 is the fixed point lam_e = lam0 - k h_edge^2, iterated by
casmem.solvers.scene_solver (membrane.edge_condition: paper). The reported energies always use
lam0 (the paper's E_tension = lam0 (A - pi R_edge^2)); energies["cost"] is what was minimized.

Parameters (all numeric inputs, so continuation only re-solves):
    alpha nodes (N+1), alpha0, gamma, c0, lam0, lam_edge [, k_ratio] [, pressure] [, load target, band].
The NLP is solver-agnostic (`Problem.nlp`); casmem.solvers.ipopt solves it.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Optional

import casadi as ca
import numpy as np

from .collocation import radau
from .solution import Solution
from ..model import energy
from ..model.loads import LOADS
from ..model.physics import coat_switch, Dimensionless

AXIS_GUARD = 0.5      # R0 units: points beyond this arc length from the pole get x >= 0
DIAGNOSTICS = ("alpha", "h", "c", "k", "helfrich", "bending_H2", "tension", "pressure", "volume",
               "excess_area", "tip_curvature", "load_denominator", "load_displacement")


@dataclass(frozen=True)
class Structure:
    """What decides the NLP's sparsity: rebuilt only when this changes."""
    intervals: int
    degree: int = 3
    pressure: bool = False
    rigidity: bool = False
    load: Optional[str] = None   # a key of casmem.model.loads.LOADS


_PROBLEMS: dict = {}      # Structure -> Problem


def problem_for(structure: "Structure") -> "Problem":
    """One NLP per structure, built on first use and cached for the process."""
    if structure not in _PROBLEMS:
        _PROBLEMS[structure] = Problem(structure)
    return _PROBLEMS[structure]


def _slices(blocks) -> tuple[dict, int]:
    """{name: slice} for consecutive blocks [(name, size), ...], and the total size."""
    out, off = {}, 0
    for name, n in blocks:
        out[name] = slice(off, off + n)
        off += n
    return out, off


class Problem:
    """The NLP of one structure: symbols, cost, labelled constraints, bounds, diagnostics.

    Built once per Structure in four steps (parameters, variables and the fields on the
    collocation points, the energy terms, the constraints); every numeric input is a
    parameter, so a continuation step only re-solves.
    """

    def __init__(self, structure: Structure):
        t0 = time.perf_counter()
        self.structure = st = structure
        self.tau = radau(st.degree)[0]
        self.load = LOADS[st.load] if st.load is not None else None
        P = self._parameters()
        V, f = self._variables(P)
        terms = self._energy_terms(f)
        g = self._constraints(f)
        cost = terms["helfrich"] + self.par("lam_edge") * terms["excess_area"] + terms["pressure"]
        self.nlp = {"x": V, "p": P, "f": cost, "g": g}
        outs = dict(alpha=f["ALPHA"], h=f["H"], c=f["C"], k=f["K"] if st.rigidity else ca.MX(f["K"]),
                    tip_curvature=f["tip_h"], **terms)
        outs["load_denominator"] = f.get("load_den", ca.MX(np.nan))
        outs["load_displacement"] = f.get("load_disp", ca.MX(np.nan))
        self.diagnostics = ca.Function("diag", [V, P], [outs[k] for k in DIAGNOSTICS], ["w", "p"],
                                       list(DIAGNOSTICS))
        self._bounds()
        self.build_seconds = time.perf_counter() - t0

    # --- build steps ---------------------------------------------------------------
    def _parameters(self):
        st = self.structure
        blocks = [("alpha_nodes", st.intervals + 1), ("alpha0", 1), ("gamma", 1), ("c0", 1), ("lam0", 1),
                  ("lam_edge", 1)]
        if st.rigidity:
            blocks.append(("k_ratio", 1))
        if st.pressure:
            blocks.append(("pressure", 1))
        if st.load is not None:
            blocks += [("load_target", 1), ("band_start", 1), ("band_stop", 1)]
        self.param_slices, self._np = _slices(blocks)
        self._P = P = ca.MX.sym("P", self._np)
        return P

    def par(self, name):
        """A parameter's symbol (a scalar, or the alpha_nodes vector)."""
        sl = self.param_slices[name]
        return self._P[sl.start:sl.stop] if sl.stop - sl.start > 1 else self._P[sl.start]

    def _variables(self, P):
        """The variables (y at the pole, interval lengths, x, y, psi at the collocation points)
        and the fields they define on those points."""
        N, d = self.structure.intervals, self.structure.degree
        _, D, Dfull, A, wq = radau(d)
        self.var_slices, self._nv = _slices([("y_pole", 1), ("ds", N), ("x", N * d), ("y", N * d),
                                            ("psi", N * d)])
        V = ca.MX.sym("V", self._nv)
        vs = self.var_slices
        y0, DS = V[0], V[vs["ds"]]
        X, Y, PSI = (ca.reshape(V[vs[k]], N, d) for k in ("x", "y", "psi"))
        # interval start values: the pole, then the previous interval's end
        Xf = ca.horzcat(ca.vertcat(0.0, X[:N - 1, d - 1]), X)
        Yf = ca.horzcat(ca.vertcat(y0, Y[:N - 1, d - 1]), Y)
        Pf = ca.horzcat(ca.vertcat(0.0, PSI[:N - 1, d - 1]), PSI)
        DSm = ca.repmat(DS, 1, d)
        an = self.par("alpha_nodes")
        ALPHA = ca.repmat(an[:N], 1, d) + DSm * ca.mtimes(X, ca.DM(A.T))
        H = 0.5 * (ca.mtimes(Pf, ca.DM(D.T)) / DSm + ca.sin(PSI) / X)
        S = coat_switch(ALPHA, self.par("alpha0"), self.par("gamma"))
        K = 1.0 + (self.par("k_ratio") - 1.0) * S if self.structure.rigidity else 1.0
        tip_h = ca.mtimes(Pf[0, :], ca.DM(Dfull[0, :]))[0] / DS[0]
        return V, dict(y0=y0, DS=DS, X=X, Y=Y, PSI=PSI, Xf=Xf, Yf=Yf, DSm=DSm, ALPHA=ALPHA, H=H, S=S,
                       C=self.par("c0") * S, K=K, dalpha=an[1:] - an[:N], alpha_max=an[N], tip_h=tip_h,
                       Wq=ca.DM(wq), D=ca.DM(D.T))

    @staticmethod
    def _integral(f, integrand):
        """int integrand ds over the patch (Radau quadrature per interval)."""
        return ca.sum1(f["DS"] * ca.mtimes(integrand, f["Wq"]))

    def _energy_terms(self, f) -> dict:
        """The energy terms of casmem.model.energy (only those this structure needs)."""
        X, N, d = f["X"], self.structure.intervals, self.structure.degree
        integral = lambda g: self._integral(f, g)
        volume = integral(energy.volume_density(X, ca.sin(f["PSI"])) * X)    # V / (2 pi R0^3)
        excess = energy.excess_area(f["alpha_max"], X[N - 1, d - 1])
        return {
            "helfrich": integral(energy.helfrich_density(f["K"], f["H"], f["C"]) * X),
            "bending_H2": integral(energy.bending_h2_density(f["K"], f["H"]) * X),
            "tension": self.par("lam0") * excess,
            "excess_area": excess,
            "pressure": self.par("pressure") * volume if self.structure.pressure else ca.MX(0),
            "volume": volume,
        }

    def _constraints(self, f):
        """The labelled constraint blocks (constraint_slices: a multiplier is read by name)."""
        blocks = [
            ("collocation_x", ca.vec(ca.mtimes(f["Xf"], f["D"]) - f["DSm"] * ca.cos(f["PSI"]))),
            ("collocation_y", ca.vec(ca.mtimes(f["Yf"], f["D"]) - f["DSm"] * ca.sin(f["PSI"]))),
            ("area", f["DS"] * ca.mtimes(f["X"], f["Wq"]) - f["dalpha"]),
        ]
        if self.load is not None:
            num, den = self._load_functional(f)
            f["load_den"], f["load_disp"] = den, num / den
            blocks.append(("load", num - self.par("load_target") * den))
        self.constraint_slices, self._ng = _slices([(name, g.numel()) for name, g in blocks])
        return ca.vertcat(*[g for _, g in blocks])

    def _load_functional(self, f):
        """(num, den) of the load's conjugate displacement num / den (casmem.model.loads):
        imposed as num - t den = 0, so each term couples one interval only."""
        load = self.load
        band = (self.par("band_start"), self.par("band_stop")) if load.uses_band else (None, None)
        w = load.weight(f["ALPHA"], self.par("alpha0"), self.par("gamma"), *band, coat=f["S"])
        if w is None:                     # a point load at the pole: the tip height
            return f["y0"], ca.MX(1.0)
        coord = f["Y"] if load.coordinate == "y" else f["X"]
        X = f["X"]
        return self._integral(f, w * X * coord), self._integral(f, w * X)

    def _bounds(self):
        """Fixed edge values (psi = y = 0) and positive arc lengths: with ds < 0 the quadrature
        of the (positive) bending energy turns negative and IPOPT can run off to E -> -inf.
        x >= 0 (the meridian may not cross the axis) is set per solve, see `axis_guard`."""
        N, d = self.structure.intervals, self.structure.degree
        lbx = -np.inf * np.ones(self._nv)
        ubx = np.inf * np.ones(self._nv)
        lbx[self.var_slices["ds"]] = 0.0
        for name in ("y", "psi"):
            i_edge = self.var_slices[name].start + (N - 1) + (d - 1) * N
            lbx[i_edge] = ubx[i_edge] = 0.0
        self.lbx, self.ubx = lbx, ubx

    # --- numeric helpers ------------------------------------------------------------
    @property
    def n_variables(self) -> int:
        return self._nv

    @property
    def n_constraints(self) -> int:
        return self._ng

    def parameters(self, dim: Dimensionless, alpha_nodes: np.ndarray,
                   load_target: float = 0.0, band=(0.0, 0.0), lam_edge: Optional[float] = None) -> np.ndarray:
        """The parameter vector; lam_edge: the edge-work coefficient (None: lam0, the natural edge)."""
        p = np.zeros(self._np)
        ps = self.param_slices
        p[ps["alpha_nodes"]] = alpha_nodes
        p[ps["alpha0"]] = dim.alpha0
        p[ps["gamma"]] = dim.gamma
        p[ps["c0"]] = dim.c0
        p[ps["lam0"]] = dim.lam0
        p[ps["lam_edge"]] = dim.lam0 if lam_edge is None else lam_edge
        if "k_ratio" in ps:
            p[ps["k_ratio"]] = dim.k_ratio
        elif dim.k_ratio != 1.0:
            raise ValueError("this NLP was built for a uniform rigidity")
        if "pressure" in ps:
            p[ps["pressure"]] = dim.pressure
        elif dim.pressure != 0.0:
            raise ValueError("this NLP was built without a pressure term")
        if "load_target" in ps:
            p[ps["load_target"]] = load_target
            p[ps["band_start"]], p[ps["band_stop"]] = band
        return p

    def param(self, p: np.ndarray, name: str) -> float:
        """A scalar parameter's value in a parameter vector."""
        return float(p[self.param_slices[name]][0])

    def points(self, nodes: np.ndarray) -> np.ndarray:
        """A coordinate at the Radau points, (N, d), from its values at the N + 1 nodes."""
        return nodes[:-1, None] + np.diff(nodes)[:, None] * self.tau[None, 1:]

    def collocation_s(self, ds: np.ndarray) -> np.ndarray:
        """Arc length of the collocation points, (N, d), from the interval lengths."""
        return self.points(np.concatenate([[0.0], np.cumsum(ds)]))

    def diagnose(self, w: np.ndarray, p: np.ndarray) -> dict:
        """The named diagnostics (DIAGNOSTICS) at a primal point."""
        return self.diagnostics(w=w, p=p)

    def load_denominator(self, w: np.ndarray, p: np.ndarray) -> float:
        """den of the load constraint num - t den (1 for the tip; the loaded area otherwise)."""
        return float(self.diagnose(w, p)["load_denominator"])

    def load_displacement(self, w: np.ndarray, p: np.ndarray) -> float:
        """The load's conjugate displacement G(w) (dimensionless) at any primal point."""
        return float(self.diagnose(w, p)["load_displacement"])

    def axis_guard(self, w0: np.ndarray) -> np.ndarray:
        """Lower bounds with x >= 0 beyond an arc length AXIS_GUARD from the pole (in the start w0).

        Without it the iterates of a big step (a fold jump, a cold start of a closed bud)
        pass the neck through the axis and end in restoration failure (stress campaign,
        scripts/stress.py). Points near the pole are left free: there x ~ s is tiny and
        the barrier's multiplier mu/x would perturb the tension field by ~1e-8.
        """
        S = self.collocation_s(w0[self.var_slices["ds"]])
        lbx = self.lbx.copy()
        lbx[self.var_slices["x"]] = np.where(S.ravel(order="F") > AXIS_GUARD, 0.0, -np.inf)
        return lbx

    # --- result assembly --------------------------------------------------------------
    def read(self, w, lam_g, lam_x, p, status, message, backend_status, iterations, seconds,
             kkt_residual) -> Solution:
        """The Solution at a primal-dual point: meridian, fields, energies, multipliers by name."""
        st = self.structure
        N, d = st.intervals, st.degree
        out = self.diagnose(w, p)
        ALPHA, H, C, K = (np.array(out[k]) for k in ("alpha", "h", "c", "k"))
        terms = {k: float(out[k]) for k in ("helfrich", "bending_H2", "tension", "pressure", "volume", "excess_area")}
        vs = self.var_slices
        X = w[vs["x"]].reshape(N, d, order="F")
        Y = w[vs["y"]].reshape(N, d, order="F")
        PS = w[vs["psi"]].reshape(N, d, order="F")
        S = self.collocation_s(w[vs["ds"]])
        if np.ndim(K) == 0 or K.size == 1:
            K = np.ones_like(ALPHA)
        cat = lambda pole, M: np.concatenate([[pole], M.ravel()])
        s_pole = float(coat_switch(0.0, self.param(p, "alpha0"), self.param(p, "gamma")))
        c_pole = self.param(p, "c0") * s_pole
        k_pole = 1.0 + (self.param(p, "k_ratio") - 1.0) * s_pole if st.rigidity else 1.0
        alpha_nodes = p[self.param_slices["alpha_nodes"]]
        tension, load_mult, load_disp = self._tension_and_load(lam_g, alpha_nodes, X, Y, p, out)
        energies = energy.totals(terms["helfrich"], terms["bending_H2"], terms["tension"], terms["pressure"])
        lam_e = self.param(p, "lam_edge")
        energies["volume"] = terms["volume"]
        energies["cost"] = terms["helfrich"] + lam_e * terms["excess_area"] + terms["pressure"]
        tip_h = float(out["tip_curvature"])
        return Solution(
            status=status, message=message, ipopt_status=backend_status, iterations=iterations,
            seconds=seconds, s=cat(0.0, S), alpha=cat(0.0, ALPHA), x=cat(0.0, X), y=cat(w[0], Y),
            psi=cat(0.0, PS), h=cat(tip_h, H), c=cat(c_pole, C * np.ones_like(ALPHA)), k=cat(k_pole, K),
            alpha_nodes=alpha_nodes.copy(), tension=tension, energies=energies, tip_curvature=tip_h,
            tip_height=float(w[0]), edge_radius=float(X[-1, -1]), load_multiplier=load_mult,
            load_displacement=load_disp, kkt_residual=kkt_residual, degree=d, lam_edge=lam_e,
            w=w, lam_g=lam_g, lam_x=lam_x, p=np.array(p, dtype=float), structure=st)

    def _tension_and_load(self, lam_g, alpha_nodes, X, Y, p, out):
        """(tension field, load multiplier, load displacement): the area multipliers plus the
        load's potential density (Load.potential_density), and the force multiplier mu den."""
        tension = lam_g[self.constraint_slices["area"]].copy()
        if self.load is None:
            return tension, None, None
        mu = float(lam_g[self.constraint_slices["load"]][0])
        band = (self.param(p, "band_start"), self.param(p, "band_stop")) if self.load.uses_band else ()
        tension = tension + self.load.potential_density(
            mu, alpha_nodes[1:], X[:, -1], Y[:, -1], self.param(p, "load_target"),
            self.param(p, "alpha0"), self.param(p, "gamma"), *band)
        return tension, mu * float(out["load_denominator"]), float(out["load_displacement"])
