"""The meridian NLP in condensed, stage-ordered form: the Newton corrector's model.

casmem.transcription.nlp.Problem carries x, y, psi at every Radau point and imposes the x and
y collocation equations as constraints. Those equations are linear in the collocation values,
X - x_start 1 = ds A cos(PSI) (A = inv(D[:, 1:]), the Radau integration matrix), so here X and
Y are eliminated exactly. Interval (stage) k keeps

    node states  x_k, y_k
    controls     ds_k, psi_k1 .. psi_kd

with X_k = x_k + ds_k A cos(psi_k), Y_k = y_k + ds_k A sin(psi_k), and the constraints

    gap-closing  x_{k+1} - x_k - ds_k w.cos(psi_k) = 0,   y_{k+1} - y_k - ds_k w.sin(psi_k) = 0
    area         ds_k w.X_k - (alpha_{k+1} - alpha_k) = 0                (the local area constraint)
   [load         sum_k c_k = 0, c_k interval k's part of num - t den]   (one dense row)

Variables and constraints are ordered stage by stage, so the KKT matrix is banded (bandwidth
about 10 at any N; casmem.solvers.newton borders the load row onto it). The discrete equations
are those of Problem (the same energy terms, casmem.model.energy, and loads, casmem.model.loads),
so the solution is the same point. Fixed values: x_0 = 0 (the pole), y_N = 0 and psi at the edge.

Parameters: Problem's vector (Problem.param_slices: alpha nodes, alpha0, gamma, c0, lam0,
lam_edge, ...). Stage k reads q_k = (alpha_k, alpha_{k+1}, alpha0, gamma, c0 [, k_ratio]
[, pressure] [, load_target, band_start, band_stop, pole]) (`stage_parameters`); the edge work
lam_edge (alpha_max - x_N^2 / 2) is the one term outside the stages.

Mappings (`from_original`, `to_original`): Problem's variables and multipliers to and from
this form, in closed form (module functions' docstrings), so a Solution read by Problem.read
and its record round-trip to the same Newton start.
"""
from __future__ import annotations

from typing import Callable, Optional

import casadi as ca
import numpy as np

from .collocation import radau
from .nlp import AXIS_GUARD, Problem
from ..model import energy
from ..model.physics import coat_switch


class CondensedProblem:
    """The condensed NLP of one Problem (same structure and parameter vector).

    `compile` turns a CasADi Function into the evaluator used for the mapped helper functions
    (casmem.solvers.compiled.compile_function; identity: the SX virtual machine).

    Layout: stage k's variables are z[k*ns:(k+1)*ns] = (x_k, y_k, ds_k, psi_k1..psi_kd), then
    (x_N, y_N); constraint rows 3k..3k+2 = (gap x, gap y, area) of stage k, then the load row.
    """

    def __init__(self, problem: Problem, compile: Optional[Callable] = None):
        self.problem = problem
        self.structure = st = problem.structure
        self.compile = compile or (lambda f: f)
        self.load = problem.load
        N, d = st.intervals, st.degree
        self.N, self.d = N, d
        tau, D, Dfull, A, wq = radau(d)
        self.tau, self._D, self._Dfull, self._A, self._wq = tau, np.asarray(D), np.asarray(Dfull), np.asarray(A), np.asarray(wq)
        self.param_slices = problem.param_slices
        self.stage = ns = 3 + d                           # variables per stage
        self.nz = N * ns + 2
        idx = lambda k, j: k * ns + j
        self.ix = np.array([idx(k, 0) for k in range(N + 1)])
        self.iy = np.array([idx(k, 1) for k in range(N + 1)])
        self.ids = np.array([idx(k, 2) for k in range(N)])
        self.ipsi = np.array([[idx(k, 3 + j) for j in range(d)] for k in range(N)])
        self.nc = 3                                       # constraints per stage
        self.ng = 3 * N + (1 if self.load is not None else 0)
        kinds = np.array(["x", "y", "area"] * N + (["load"] if self.load is not None else []))
        self.constraint_kind = kinds
        self.constraint_stage = np.append(np.repeat(np.arange(N), 3), [N] if self.load is not None else [])
        self.iarea = np.nonzero(kinds == "area")[0]
        self.iload = np.nonzero(kinds == "load")[0]
        fixed = [self.ix[0], self.iy[N], self.ipsi[N - 1, d - 1]]
        self.fixed = np.array(fixed)
        self.free = np.setdiff1d(np.arange(self.nz), self.fixed)
        # local vector of stage k: [x_k, y_k, ds_k, psi_k, x_{k+1}, y_{k+1}, psi_{k-1,d}]
        # (index nz: the constant 0, the pole's psi)
        loc = [list(range(idx(k, 0), idx(k, 0) + ns + 2)) + [self.ipsi[k - 1, d - 1] if k > 0 else self.nz]
               for k in range(N)]
        self.local_index = np.array(loc)
        self.nq = 5 + int(st.rigidity) + int(st.pressure) + (4 if self.load is not None else 0)
        self.stage_fn = self._stage_function()
        self._orig_grad = None

    # ---- the physics of one interval, in the Radau values (Problem's coordinates) ---------------
    def _interval(self, X, Y, Psi, p0, ds, q, y_pole):
        """(energy E_k, area constraint, load part c_k) of one interval from its Radau values
        X, Y, psi (d each), the start value p0 of psi and ds: Problem's terms, stage by stage.
        y_pole: the pole height (a point load at the pole: c_0 = y(0) - t, in stage 0 only)."""
        st, d = self.structure, self.d
        A, wv, Dm = ca.DM(self._A), ca.DM(self._wq), ca.DM(self._D)
        a_lo, a_hi, alpha0, gamma, c0 = q[0], q[1], q[2], q[3], q[4]
        iq = 5
        alpha = a_lo + ds * ca.mtimes(A, X)
        H = 0.5 * (ca.mtimes(Dm, ca.vertcat(p0, Psi)) / ds + ca.sin(Psi) / X)
        S = coat_switch(alpha, alpha0, gamma)
        C = c0 * S
        K = 1.0
        if st.rigidity:
            K = 1.0 + (q[iq] - 1.0) * S
            iq += 1
        quad = lambda f: ds * ca.dot(wv, f)
        E = quad(energy.helfrich_density(K, H, C) * X)
        if st.pressure:
            E += q[iq] * quad(energy.volume_density(X, ca.sin(Psi)) * X)
            iq += 1
        area = quad(X) - (a_hi - a_lo)
        c = ca.SX(0.0)
        if self.load is not None:
            t, b0, b1, pole = q[iq], q[iq + 1], q[iq + 2], q[iq + 3]
            w = self.load.weight(alpha, alpha0, gamma, b0, b1, coat=S)
            if w is None:                 # a point load at the pole: num = y(0), den = 1
                c = pole * (y_pole - t)
            else:
                coord = Y if self.load.coordinate == "y" else X
                c = quad(w * X * coord) - t * quad(w * X)
        return E, area, c

    def _stage_function(self) -> ca.Function:
        """(v_k, q_k) -> (E_k, g_k (gap x, gap y, area), c_k)."""
        d = self.d
        nv = 3 + d + 3
        v = ca.SX.sym("v", nv)
        q = ca.SX.sym("q", self.nq)
        xk, yk, ds = v[0], v[1], v[2]
        Psi = v[3:3 + d]
        xn, yn, p0 = v[3 + d], v[4 + d], v[5 + d]
        A, wv = ca.DM(self._A), ca.DM(self._wq)
        cP, sP = ca.cos(Psi), ca.sin(Psi)
        X = xk + ds * ca.mtimes(A, cP)
        Y = yk + ds * ca.mtimes(A, sP)
        E, area, c = self._interval(X, Y, Psi, p0, ds, q, yk)    # y_k is y(0) in stage 0
        g = ca.vertcat(xn - xk - ds * ca.dot(wv, cP), yn - yk - ds * ca.dot(wv, sP), area)
        return ca.Function("casmem_stage", [v, q], [E, g, c], ["v", "q"], ["E", "g", "c"])

    def stage_parameters(self, p: np.ndarray) -> np.ndarray:
        """q_k for all stages, (nq, N), from Problem's parameter vector."""
        st, ps, N = self.structure, self.param_slices, self.N
        an = p[ps["alpha_nodes"]]
        rows = [an[:-1], an[1:]]
        names = ["alpha0", "gamma", "c0"] + (["k_ratio"] if st.rigidity else []) + \
                (["pressure"] if st.pressure else [])
        if self.load is not None:
            names += ["load_target", "band_start", "band_stop"]
        rows += [np.full(N, p[ps[n]][0]) for n in names]
        if self.load is not None:
            rows.append(np.eye(1, N)[0])          # pole: 1 in stage 0 (the tip load)
        return np.vstack(rows)

    def lam_edge(self, p: np.ndarray) -> float:
        return float(p[self.param_slices["lam_edge"]][0])

    # ---- the whole NLP (SX), for checks ----------------------------------------------------------
    def nlp(self) -> dict:
        """{x, p, f, g} of the condensed NLP (SX), e.g. for IPOPT (tests)."""
        Z = ca.SX.sym("Z", self.nz)
        P = ca.SX.sym("P", max(sl.stop for sl in self.param_slices.values()))
        ps = self.param_slices
        par = lambda n: P[ps[n].start]
        an = P[ps["alpha_nodes"]]
        Zx = ca.vertcat(Z, 0.0)
        qnames = ["alpha0", "gamma", "c0"] + (["k_ratio"] if self.structure.rigidity else []) + \
                 (["pressure"] if self.structure.pressure else []) + \
                 (["load_target", "band_start", "band_stop"] if self.load is not None else [])
        cost, g, load = 0, [], 0
        for k in range(self.N):
            v = ca.vertcat(*[Zx[int(i)] for i in self.local_index[k]])
            q = [an[k], an[k + 1]] + [par(n) for n in qnames]
            if self.load is not None:
                q.append(1.0 if k == 0 else 0.0)
            e, gk, ck = self.stage_fn(v, ca.vertcat(*q))
            cost += e
            g.append(gk)
            load += ck
        if self.load is not None:
            g.append(load)
        cost += par("lam_edge") * energy.excess_area(an[self.N], Z[self.ix[self.N]])
        return {"x": Z, "p": P, "f": cost, "g": ca.vertcat(*g)}

    # ---- geometry in numpy ---------------------------------------------------------------------
    def points(self, z: np.ndarray):
        """(X, Y, PSI) at the Radau points, each (N, d); X, Y at the interval ends are the node
        states themselves (so z -> Problem's w -> z is exact)."""
        ds = z[self.ids][:, None]
        Psi = z[self.ipsi]
        X = z[self.ix[:-1]][:, None] + ds * (np.cos(Psi) @ self._A.T)
        Y = z[self.iy[:-1]][:, None] + ds * (np.sin(Psi) @ self._A.T)
        X[:, -1] = z[self.ix[1:]]
        Y[:, -1] = z[self.iy[1:]]
        return X, Y, Psi

    def point_s(self, z: np.ndarray) -> np.ndarray:
        """Arc length at the Radau points, (N, d)."""
        s = np.concatenate([[0.0], np.cumsum(z[self.ids])])
        return s[:-1, None] + np.diff(s)[:, None] * self.tau[None, 1:]

    def tip_curvature(self, z: np.ndarray) -> float:
        """H(0) R0 = psi'(0) at z (Problem's tip_curvature diagnostic)."""
        psi = np.concatenate([[0.0], z[self.ipsi[0]]])
        return float(psi @ self._Dfull[0]) / z[self.ids[0]]

    def bounds_ok(self, z: np.ndarray) -> bool:
        """Problem's inequalities inactive: every ds > 0, and x > 0 at every Radau point beyond
        the axis guard (nlp.AXIS_GUARD, in this point's own arc length)."""
        ds = z[self.ids]
        if not np.all(ds > 0.0):
            return False
        X, _, _ = self.points(z)
        return bool(np.all(X[self.point_s(z) > AXIS_GUARD] > 0.0))

    # ---- Problem <-> condensed -------------------------------------------------------------------
    def from_original(self, w: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray, p: np.ndarray):
        """(z, lam) from Problem's primal-dual point (w, lam_g, lam_x), in closed form.

        Primal: the node states are Problem's values at the interval ends (y_0 its pole height).
        Multipliers: area and load are the same constraints. The gap multiplier nu_k of stage k is
        the costate at node k+1: with Problem's collocation multipliers lam_k (d per interval) and
        c_k = D0 . lam_k (D0 = D[:, 0], the weights of the interval's start value), summing
        Problem's stationarity in X_k over the interval (rows of D sum to zero) gives
            sum_j G_kj - c_k + c_{k+1} = 0,
        the condensed stationarity in x_k reads sum_j G_kj + nu_{k-1} - nu_k = 0, so
        nu_k = -c_{k+1} (k < N-1). At the edge: nu^x_{N-1} = lam_edge x_N (stationarity in x_N,
        which only the edge work touches here) and nu^y_{N-1} = -lam_x(y_edge) (Problem fixes
        the edge height by a bound). Exact at a KKT point of Problem."""
        prob, N, d = self.problem, self.N, self.d
        vs, cs = prob.var_slices, prob.constraint_slices
        X = w[vs["x"]].reshape(N, d, order="F")
        Y = w[vs["y"]].reshape(N, d, order="F")
        z = np.zeros(self.nz)
        z[self.ix[1:]] = X[:, -1]
        z[self.iy[0]] = w[0]
        z[self.iy[1:N]] = Y[:N - 1, -1]
        z[self.ids] = w[vs["ds"]]
        z[self.ipsi] = w[vs["psi"]].reshape(N, d, order="F")
        z[self.fixed] = 0.0
        D0 = self._D[:, 0]
        lam = np.zeros(self.ng)
        cx = lam_g[cs["collocation_x"]].reshape(N, d, order="F") @ D0
        cy = lam_g[cs["collocation_y"]].reshape(N, d, order="F") @ D0
        nux = np.append(-cx[1:], self.lam_edge(p) * z[self.ix[N]])
        nuy = np.append(-cy[1:], -lam_x[vs["y"].stop - 1])
        lam[0:3 * N:3] = nux
        lam[1:3 * N:3] = nuy
        lam[self.iarea] = lam_g[cs["area"]]
        if self.load is not None:
            lam[self.iload] = lam_g[cs["load"]]
        return z, lam

    def to_original_primal(self, z: np.ndarray) -> np.ndarray:
        """Problem's w at z: [y_pole, ds, X, Y, PSI] (Fortran-ordered blocks)."""
        X, Y, Psi = self.points(z)
        return np.concatenate([[z[self.iy[0]]], z[self.ids], X.ravel(order="F"),
                               Y.ravel(order="F"), Psi.ravel(order="F")])

    def to_original(self, z: np.ndarray, lam: np.ndarray, p: np.ndarray):
        """Problem's (w, lam_g, lam_x) at the condensed primal-dual point (z, lam)."""
        return (self.to_original_primal(z),) + self.original_duals(z, lam, p)

    def _original_gradient(self):
        """Interval k's part of Problem's Lagrangian without its collocation terms,
        L0_k = E_k + mu_k area_k + mu_L c_k, differentiated in Problem's coordinates (X, Y, psi
        at the Radau points independent), mapped over the intervals."""
        if self._orig_grad is None:
            d = self.d
            X, Y, Psi = ca.SX.sym("X", d), ca.SX.sym("Y", d), ca.SX.sym("psi", d)
            p0, ds, mu, muL = ca.SX.sym("p0"), ca.SX.sym("ds"), ca.SX.sym("mu"), ca.SX.sym("muL")
            q = ca.SX.sym("q", self.nq)
            # the tip load's y(0) is Problem's own variable w[0], not a Radau value
            E, area, c = self._interval(X, Y, Psi, p0, ds, q, ca.SX.sym("y_pole"))
            L = E + mu * area + muL * c
            f = ca.Function("casmem_orig_grad", [X, Y, Psi, p0, ds, mu, muL, q],
                            [ca.gradient(L, X), ca.gradient(L, Y), ca.gradient(L, Psi)])
            from ..solvers.compiled import Buffered   # numpy buffers (no solver logic)
            self._orig_grad = Buffered(self.compile(f).map(self.N, "serial"))
        return self._orig_grad

    def original_duals(self, z: np.ndarray, lam: np.ndarray, p: np.ndarray):
        """Problem's (lam_g, lam_x) at the point z with area/load multipliers from lam.

        Problem's stationarity in the Radau values X_k of interval k: X_k enters its own
        collocation equations through D1 = D[:, 1:] and, for X_kd (the next interval's start),
        interval k+1's through D0:  G_k + D1^T lam_k + e_d c_{k+1} = 0,  c_k = D0 . lam_k.
        So lam_k = -A^T (G_k + e_d c_{k+1}) (A = D1^-1), and with D0 = -D1 1 (rows of D sum to
        zero), c_k = c_{k+1} - D0 . A^T G_k. For x the start of interval 0 is the constant 0 and
        X at the edge is free (its edge work included in G): c_N = 0, a reverse cumulative sum.
        For y the pole value is free (c_0 = -mu_L for the tip load, else 0) and Y at the edge is
        fixed: a forward cumulative sum, and the edge value's bound multiplier closes c_N = 0.
        The fixed psi at the edge gets minus its stationarity residual."""
        N, d, prob = self.N, self.d, self.problem
        X, Y, Psi = self.points(z)
        ds = z[self.ids]
        mu = lam[self.iarea]
        muL = float(lam[self.iload][0]) if self.load is not None else 0.0
        f = self._original_gradient()
        f.args[0][:] = X.ravel()                  # (d, N) column-major = rows of X
        f.args[1][:] = Y.ravel()
        f.args[2][:] = Psi.ravel()
        f.args[3][:] = np.concatenate([[0.0], Psi[:-1, -1]])
        f.args[4][:] = ds
        f.args[5][:] = mu
        f.args[6][:] = muL
        f.args[7][:] = self.stage_parameters(p).ravel(order="F")
        gX, gY, gP = (r.reshape(N, d).copy() for r in f())
        gX[-1, -1] -= self.lam_edge(p) * X[-1, -1]     # the edge work lam_e (alpha_max - x_edge^2 / 2)
        D0, A = self._D[:, 0], self._A
        inc = -(gX @ A) @ D0
        c = np.concatenate([np.cumsum(inc[::-1])[::-1], [0.0]])
        gX[:, -1] += c[1:]
        Lx = -(gX @ A)
        tip = self.load is not None and self.load.region is None
        cy = (-muL if tip else 0.0) + np.concatenate([[0.0], np.cumsum((gY @ A) @ D0)])
        lam_x_y = cy[N]
        gY[:, -1] += np.concatenate([cy[1:N], [lam_x_y]])
        Ly = -(gY @ A)
        cs, vs = prob.constraint_slices, prob.var_slices
        lam_g = np.zeros(prob.n_constraints)
        lam_g[cs["collocation_x"]] = Lx.ravel(order="F")
        lam_g[cs["collocation_y"]] = Ly.ravel(order="F")
        lam_g[cs["area"]] = mu
        if self.load is not None:
            lam_g[cs["load"]] = muL
        lam_x = np.zeros(prob.n_variables)
        lam_x[vs["y"].stop - 1] = lam_x_y
        dsl, sl, cl = ds[-1], np.sin(Psi[-1, -1]), np.cos(Psi[-1, -1])
        lam_x[vs["psi"].stop - 1] = -(gP[-1, -1] + Lx[-1, -1] * dsl * sl - Ly[-1, -1] * dsl * cl)
        return lam_g, lam_x
