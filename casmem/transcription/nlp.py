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

Cost, in units of 2 pi k0 with lengths in R0:
    E* = sum_i ds_i sum_j w_j k~(h - c)^2 x  +  lam0 (alpha_max - x_edge^2 / 2)  [+ p~ V/(2 pi)]
No quadrature point sits on the pole, so sin(psi)/x is only evaluated at x > 0.

Parameters (all numeric inputs, so continuation only re-solves):
    alpha nodes (N+1), alpha0, gamma, c0, lam0 [, k_ratio] [, pressure] [, load target, band].
"""
from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Optional

import casadi as ca
import numpy as np

from ..transcription.collocation import radau, lagrange_eval
from ..model.physics import coat_switch, band_switch, Dimensionless

LOAD_TYPES = ("tip_pull", "coat_pull", "collar_pinch")
AXIS_GUARD = 0.5      # R0 units: points beyond this arc length from the pole get x >= 0


@dataclass(frozen=True)
class Structure:
    """What decides the NLP's sparsity: rebuilt only when this changes."""
    intervals: int
    degree: int = 3
    pressure: bool = False
    rigidity: bool = False
    load: Optional[str] = None   # one of LOAD_TYPES


# IPOPT return statuses -> (casmem status, message telling what to try)
_STATUS = {
    "Solve_Succeeded": ("ok", "converged"),
    "Solved_To_Acceptable_Level": ("acceptable", "converged to the acceptable tolerance only; refine the step or the mesh"),
    "Maximum_Iterations_Exceeded": ("failed", "IPOPT hit max_iter; take a smaller continuation step or raise solver.max_iter"),
    "Restoration_Failed": ("failed", "IPOPT restoration failed; take a smaller continuation step or start from a nearer solution"),
    "Infeasible_Problem_Detected": ("failed", "constraints look infeasible; check the load target or the coat/patch sizes"),
    "Search_Direction_Becomes_Too_Small": ("acceptable", "search direction too small near the solution; loosen solver.tol"),
    "Error_In_Step_Computation": ("failed", "singular KKT system; a fold or a degenerate shape is near: smaller step"),
    "Invalid_Number_Detected": ("failed", "NaN/Inf in the model (e.g. the meridian crossed the axis); smaller step"),
    "Maximum_CpuTime_Exceeded": ("failed", "IPOPT time limit; raise solver.max_cpu_time"),
    "User_Requested_Stop": ("failed", "interrupted"),
}


def ipopt_status(return_status: str):
    return _STATUS.get(return_status, ("failed", f"IPOPT returned {return_status}; take a smaller step"))


@dataclass(frozen=True)
class Solution:
    """One equilibrium, in dimensionless units (lengths R0, energies 2 pi k0)."""
    status: str                 # ok | acceptable | failed
    message: str
    ipopt_status: str
    iterations: int
    seconds: float
    # meridian at the pole and every collocation point (interval ends included)
    s: np.ndarray
    alpha: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    h: np.ndarray               # mean curvature h = H R0 (at the pole: psi'(0))
    c: np.ndarray               # spontaneous curvature at the same points
    k: np.ndarray               # rigidity k/k0 at the same points
    alpha_nodes: np.ndarray     # material nodes (N+1)
    tension: np.ndarray         # lambda~ at alpha_nodes[1:]: area multipliers (+ load density, see _load_potential)
    energies: dict              # helfrich, bending_H2, tension, pressure, total (dimensionless)
    tip_curvature: float
    tip_height: float
    edge_radius: float
    load_multiplier: Optional[float]
    load_displacement: Optional[float]
    kkt_residual: float
    degree: int
    # raw NLP data for warm starts
    w: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)

    @property
    def converged(self) -> bool:
        return self.status in ("ok", "acceptable")

    def neck_radius(self) -> Optional[float]:
        """Radius where the meridian, having turned back (psi > pi/2), turns out again.

        The minimum of x after psi first exceeds pi/2, refined on the collocation
        polynomials; None when psi never exceeds pi/2 (an open U-shaped bud).
        """
        back = np.nonzero(self.psi > np.pi / 2)[0]
        if back.size == 0:
            return None
        d = self.degree
        xs = self.x
        i_min = back[0] + int(np.argmin(xs[back[0]:]))
        tau = radau(d)[0]
        best = xs[i_min]
        # intervals touching point i_min (point index 1 + i*d + j, j = 0..d-1)
        n_int = (xs.size - 1) // d
        for i in {(i_min - 1) // d, i_min // d}:
            if not 0 <= i < n_int:
                continue
            vals = xs[i * d: i * d + d + 1]  # start point, then d collocation points
            t = np.linspace(0.0, 1.0, 101)
            best = min(best, float(lagrange_eval(tau, vals[None, :], t).min()))
        return float(best)


class Problem:
    """The NLP of one structure: build once, solve many times."""

    def __init__(self, structure: Structure, ipopt_options: Optional[dict] = None):
        self.structure = st = structure
        N, d = st.intervals, st.degree
        tau, D, Dfull, A, wq = radau(d)
        self.tau = tau
        self._Dfull = Dfull

        # ---- parameters -------------------------------------------------------
        pnames = [("alpha_nodes", N + 1), ("alpha0", 1), ("gamma", 1), ("c0", 1), ("lam0", 1)]
        if st.rigidity:
            pnames.append(("k_ratio", 1))
        if st.pressure:
            pnames.append(("pressure", 1))
        if st.load is not None:
            pnames += [("load_target", 1), ("band_start", 1), ("band_stop", 1)]
        self.param_slices = {}
        off = 0
        for name, n in pnames:
            self.param_slices[name] = slice(off, off + n)
            off += n
        P = ca.MX.sym("P", off)
        self._np = off

        def par(name):
            sl = self.param_slices[name]
            return P[sl.start:sl.stop] if sl.stop - sl.start > 1 else P[sl.start]

        # ---- variables --------------------------------------------------------
        nv = 1 + N + 3 * N * d
        V = ca.MX.sym("V", nv)
        self._nv = nv
        self.var_slices = {"y_pole": slice(0, 1), "ds": slice(1, 1 + N)}
        o = 1 + N
        for name in ("x", "y", "psi"):
            self.var_slices[name] = slice(o, o + N * d)
            o += N * d
        y0 = V[0]
        DS = V[1:1 + N]
        X = ca.reshape(V[self.var_slices["x"]], N, d)
        Y = ca.reshape(V[self.var_slices["y"]], N, d)
        PSI = ca.reshape(V[self.var_slices["psi"]], N, d)

        # interval start values: the pole, then the previous interval's end
        x_start = ca.vertcat(0.0, X[:N - 1, d - 1])
        y_start = ca.vertcat(y0, Y[:N - 1, d - 1])
        p_start = ca.vertcat(0.0, PSI[:N - 1, d - 1])
        Xf = ca.horzcat(x_start, X)
        Yf = ca.horzcat(y_start, Y)
        Pf = ca.horzcat(p_start, PSI)
        DSm = ca.repmat(DS, 1, d)

        an = par("alpha_nodes")
        a_lo = an[:N]
        dalpha = an[1:] - an[:N]
        ALPHA = ca.repmat(a_lo, 1, d) + DSm * ca.mtimes(X, ca.DM(A.T))
        dpsi = ca.mtimes(Pf, ca.DM(D.T)) / DSm
        H = 0.5 * (dpsi + ca.sin(PSI) / X)
        S = coat_switch(ALPHA, par("alpha0"), par("gamma"))
        C = par("c0") * S
        K = 1.0 + (par("k_ratio") - 1.0) * S if st.rigidity else 1.0
        Wq = ca.DM(wq)

        def integral(f):        # int f ds over the patch
            return ca.sum1(DS * ca.mtimes(f, Wq))

        helfrich = integral(K * (H - C) ** 2 * X)
        bending_h2 = integral(K * H ** 2 * X)
        x_edge = X[N - 1, d - 1]
        alpha_max = an[N]
        tension = par("lam0") * (alpha_max - 0.5 * x_edge ** 2)
        volume = integral(0.5 * X ** 2 * ca.sin(PSI))     # V / (2 pi R0^3)
        pressure = par("pressure") * volume if st.pressure else ca.MX(0)
        cost = helfrich + tension + pressure

        # ---- constraints (labelled registry) -----------------------------------
        blocks = [
            ("collocation_x", ca.vec(ca.mtimes(Xf, ca.DM(D.T)) - DSm * ca.cos(PSI))),
            ("collocation_y", ca.vec(ca.mtimes(Yf, ca.DM(D.T)) - DSm * ca.sin(PSI))),
            ("area", DS * ca.mtimes(X, Wq) - dalpha),
        ]
        load_disp = load_den = None
        if st.load is not None:
            num, load_den = self._load_functional(st.load, y0, X, Y, DS, ALPHA, S, Wq, par)
            load_disp = num / load_den
            blocks.append(("load", num - par("load_target") * load_den))
        self.constraint_slices = {}
        off = 0
        for name, g in blocks:
            self.constraint_slices[name] = slice(off, off + g.numel())
            off += g.numel()
        g_all = ca.vertcat(*[g for _, g in blocks])
        self._ng = off

        opts = {
            "ipopt.tol": 1e-10,
            "ipopt.acceptable_tol": 1e-7,
            "ipopt.max_iter": 300,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.linear_solver": "mumps",
            # MUMPS' own scaling makes its pivoting blow up (INFO -9, 20+ s per
            # factorization) on the saddle-point KKT of the flat start; off is fast.
            "ipopt.mumps_scaling": 0,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
            "ipopt.mu_init": 1e-6,
            "ipopt.mu_strategy": "adaptive",
            "print_time": False,
        }
        if ipopt_options:
            opts.update({("ipopt." + k if not k.startswith("ipopt.") else k): v
                         for k, v in ipopt_options.items()})
        t0 = time.perf_counter()
        self.solver = ca.nlpsol("casmem", "ipopt", {"x": V, "p": P, "f": cost, "g": g_all}, opts)
        self._opts, self._cold_solver = opts, None
        self._symbols = (V, P, cost, g_all)     # for kkt_matrix and cold_solver (built on first use)
        # diagnostics: one Function for everything reported from a solution
        tip_h = ca.mtimes(Pf[0, :], ca.DM(Dfull[0, :]))[0] / DS[0]
        outs = [ALPHA, H, C, ca.MX(K) if not st.rigidity else K, helfrich, bending_h2, tension,
                pressure, volume, tip_h]
        outs.append(load_den if load_den is not None else ca.MX(np.nan))
        outs.append(load_disp if load_disp is not None else ca.MX(np.nan))
        self._diag = ca.Function("diag", [V, P], outs)
        self.build_seconds = time.perf_counter() - t0

        # bounds: the edge values are fixed (psi = y = 0 at the edge), and arc
        # lengths stay positive: with ds < 0 the quadrature of the (positive)
        # bending energy turns negative and IPOPT can run off to E -> -inf.
        # x >= 0 (the meridian may not cross the axis) is set per solve, see `solve`.
        lbx = -np.inf * np.ones(nv)
        ubx = np.inf * np.ones(nv)
        lbx[self.var_slices["ds"]] = 0.0
        for name in ("y", "psi"):
            i_edge = self.var_slices[name].start + (N - 1) + (d - 1) * N
            lbx[i_edge] = ubx[i_edge] = 0.0
        self._lbx, self._ubx = lbx, ubx

    # ------------------------------------------------------------------------
    @staticmethod
    def _load_functional(kind, y0, X, Y, DS, ALPHA, S, Wq, par):
        """(numerator, denominator) of the displacement conjugate to each dead load.

        The displacement is num/den (an area-weighted mean; den = 1 for the tip). The
        constraint is imposed as num - t den = 0: each term couples one interval only,
        so the Hessian stays sparse (num/den would make it dense). Its multiplier
        times den is the multiplier of num/den = t, i.e. the force.
        """
        if kind == "tip_pull":
            return y0, ca.MX(1.0)
        def weighted(weight, f):
            return ca.sum1(DS * ca.mtimes(weight * X * f, Wq)), ca.sum1(DS * ca.mtimes(weight * X, Wq))
        if kind == "coat_pull":
            return weighted(S, Y)
        if kind == "collar_pinch":
            B = band_switch(ALPHA, par("band_start"), par("band_stop"), par("gamma"))
            return weighted(B, X)
        raise ValueError(kind)

    def _load_potential(self, kind, mu, alpha, x, y, p):
        """mu w(alpha) (f - t) at the nodes: the load term's energy per area.

        The load constraint adds mu w (f - t) per unit material area to the Lagrangian, so
        the area multiplier is the membrane tension minus that density; adding it back gives
        the tension that carries the force across a cut (the one in the first integral).
        """
        ps = self.param_slices
        t = p[ps["load_target"]][0]
        if kind == "tip_pull":            # a point load at the pole: no area density
            return np.zeros_like(alpha)
        if kind == "coat_pull":
            return mu * coat_switch(alpha, p[ps["alpha0"]][0], p[ps["gamma"]][0]) * (y - t)
        band = band_switch(alpha, p[ps["band_start"]][0], p[ps["band_stop"]][0], p[ps["gamma"]][0])
        return mu * band * (x - t)

    def kkt_matrix(self, w: np.ndarray, lam_g: np.ndarray, p: np.ndarray):
        """The KKT matrix [[H, J^T], [J, 0]] at (w, lam_g) over the variables the bounds do
        not fix (H: Hessian of the Lagrangian f + lam_g.g, J: constraint Jacobian), as a
        scipy sparse matrix, and the number of those variables."""
        import scipy.sparse as sp
        if not hasattr(self, "_kkt_fn"):
            V, P, cost, g = self._symbols
            lam = ca.MX.sym("lam", g.numel())
            hess = ca.hessian(cost + ca.dot(lam, g), V)[0]
            self._kkt_fn = ca.Function("kkt", [V, lam, P], [hess, ca.jacobian(g, V)])
        H, J = (sp.csc_matrix(m.sparse()) for m in self._kkt_fn(w, lam_g, p))
        free = self._lbx != self._ubx
        Hf, Jf = H[free][:, free], J[:, free]
        return sp.bmat([[Hf, Jf.T], [Jf, None]], format="csc"), Hf.shape[0]

    def points(self, nodes: np.ndarray) -> np.ndarray:
        """A coordinate at the Radau points, (N, d), from its values at the N + 1 nodes."""
        return nodes[:-1, None] + np.diff(nodes)[:, None] * self.tau[None, 1:]

    def collocation_s(self, ds: np.ndarray) -> np.ndarray:
        """Arc length of the collocation points, (N, d), from the interval lengths."""
        return self.points(np.concatenate([[0.0], np.cumsum(ds)]))

    def load_denominator(self, w: np.ndarray, p: np.ndarray) -> float:
        """den of the load constraint num - t den (1 for the tip; the loaded area otherwise)."""
        return float(self._diag(w, p)[-2])

    def load_displacement(self, w: np.ndarray, p: np.ndarray) -> float:
        """The load's conjugate displacement G(w) (dimensionless) at any primal point."""
        return float(self._diag(w, p)[-1])

    @property
    def n_variables(self) -> int:
        return self._nv

    @property
    def n_constraints(self) -> int:
        return self._ng

    def parameters(self, dim: Dimensionless, alpha_nodes: np.ndarray,
                   load_target: float = 0.0, band=(0.0, 0.0)) -> np.ndarray:
        p = np.zeros(self._np)
        ps = self.param_slices
        p[ps["alpha_nodes"]] = alpha_nodes
        p[ps["alpha0"]] = dim.alpha0
        p[ps["gamma"]] = dim.gamma
        p[ps["c0"]] = dim.c0
        p[ps["lam0"]] = dim.lam0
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

    def flat_guess(self, alpha_nodes: np.ndarray) -> np.ndarray:
        """The flat disk on the material mesh: x = s = sqrt(2 alpha)."""
        N, d = self.structure.intervals, self.structure.degree
        rho = np.sqrt(2.0 * alpha_nodes)
        xs = self.points(rho)
        v = np.zeros(self._nv)
        v[self.var_slices["ds"]] = np.diff(rho)
        v[self.var_slices["x"]] = xs.ravel(order="F")
        return v

    def s_of_alpha(self, sol: "Solution"):
        """Arc length as a function of material area on a solution, extended flat beyond its edge."""
        a_prev, s_prev = sol.alpha, sol.s
        a_e, s_e, x_e = a_prev[-1], s_prev[-1], sol.x[-1]

        def f(a):
            a = np.asarray(a, dtype=float)
            out = np.interp(a, a_prev, s_prev)
            beyond = a > a_e
            out[beyond] = s_e + np.sqrt(x_e ** 2 + 2.0 * (a[beyond] - a_e)) - x_e
            return out
        return f

    def transfer(self, sol: "Solution", nodes: np.ndarray):
        """Warm start on new material nodes: resample the previous curve in arc length.

        Collocation multipliers are w_j times the costates, so lam_ij / w_j is
        interpolated in s; the area multipliers (the tension field) in alpha.
        """
        from scipy.interpolate import CubicSpline
        N, d = self.structure.intervals, self.structure.degree
        wq = radau(d)[4]
        s_new = self.s_of_alpha(sol)(nodes)
        ds = np.diff(s_new)
        S = self.points(s_new)
        s_e = sol.s[-1]
        inside = S <= s_e
        def resample(vals, beyond):
            out = CubicSpline(sol.s, vals)(np.minimum(S, s_e))
            return np.where(inside, out, beyond)
        X = resample(sol.x, sol.x[-1] + (S - s_e))
        Y = resample(sol.y, 0.0)
        PS = resample(sol.psi, 0.0)
        w0 = np.empty(self._nv)
        w0[0] = sol.w[0]
        vs = self.var_slices
        w0[vs["ds"]] = ds
        w0[vs["x"]] = X.ravel(order="F")
        w0[vs["y"]] = Y.ravel(order="F")
        w0[vs["psi"]] = PS.ravel(order="F")
        lam = np.zeros(self._ng)
        # `sol` may come from another mesh (mesh refinement): read it with its own N, d
        N_old, d_old = sol.alpha_nodes.size - 1, sol.degree
        wq_old = radau(d_old)[4]
        S_old = sol.s[1:].reshape(N_old, d_old)       # rows: intervals, cols: points
        n_old = N_old * d_old
        for i, name in enumerate(("collocation_x", "collocation_y")):
            sl = self.constraint_slices[name]
            old = sol.lam_g[i * n_old:(i + 1) * n_old]
            costate = old.reshape(N_old, d_old, order="F") / wq_old[None, :]
            new = np.interp(S.ravel(), S_old.ravel(), costate.ravel()).reshape(N, d)
            lam[sl] = (new * wq[None, :]).ravel(order="F")
        sl = self.constraint_slices["area"]
        old_area = sol.lam_g[2 * n_old:2 * n_old + N_old]
        lam[sl] = np.interp(nodes[1:], sol.alpha_nodes[1:], old_area)
        if "load" in self.constraint_slices:
            sl = self.constraint_slices["load"]
            lam[sl] = sol.lam_g[2 * n_old + N_old:][:1]
        if sol.lam_x.size == self._nv:
            return w0, lam, sol.lam_x.copy()
        # bound multipliers on another mesh: only the fixed edge values carry one
        lam_x = np.zeros(self._nv)
        for name in ("y", "psi"):
            lam_x[self.var_slices[name].stop - 1] = sol.lam_x[N_old + (3 if name == "psi" else 2) * n_old]
        return w0, lam, lam_x

    def cold_solver(self):
        """IPOPT with a cold-start barrier (mu_init 0.1, no warm-start init point), built on
        first use, for flat starts that fail with the warm-start settings (mu_init 1e-6 sent
        flat starts with pressure on big patches to z(0) ~ 1.8 um and max_iter, stress
        campaign); from a cold barrier they converge in 5-10 iterations."""
        if self._cold_solver is None:
            V, P, cost, g_all = self._symbols
            opts = dict(self._opts, **{"ipopt.warm_start_init_point": "no", "ipopt.mu_init": 0.1})
            self._cold_solver = ca.nlpsol("casmem_cold", "ipopt",
                                          {"x": V, "p": P, "f": cost, "g": g_all}, opts)
        return self._cold_solver

    def axis_guard(self, w0: np.ndarray) -> np.ndarray:
        """Lower bounds with x >= 0 beyond an arc length AXIS_GUARD from the pole (in the start w0).

        Without it the iterates of a big step (a fold jump, a cold start of a closed bud)
        pass the neck through the axis and end in restoration failure (stress campaign,
        scripts/stress.py). Points near the pole are left free: there x ~ s is tiny and
        the barrier's multiplier mu/x would perturb the tension field by ~1e-8.
        """
        S = self.collocation_s(w0[self.var_slices["ds"]])
        lbx = self._lbx.copy()
        lbx[self.var_slices["x"]] = np.where(S.ravel(order="F") > AXIS_GUARD, 0.0, -np.inf)
        return lbx

    def solve(self, p: np.ndarray, w0: np.ndarray, lam_g0=None, lam_x0=None,
              dim: Optional[Dimensionless] = None, cold: bool = False) -> Solution:
        """One IPOPT solve from w0 (and multipliers if given); cold=True: the cold-start barrier."""
        kw = dict(x0=w0, p=p, lbx=self.axis_guard(w0), ubx=self._ubx, lbg=0.0, ubg=0.0)
        if lam_g0 is not None:
            kw["lam_g0"] = lam_g0
        if lam_x0 is not None:
            kw["lam_x0"] = lam_x0
        solver = self.cold_solver() if cold else self.solver
        t0 = time.perf_counter()
        try:
            res = solver(**kw)
            stats = solver.stats()
            rs = stats.get("return_status", "unknown")
            iters = int(stats.get("iter_count", -1))
            it = stats.get("iterations", {})
            kkt = max(it["inf_pr"][-1], it["inf_du"][-1]) if it.get("inf_pr") else float("nan")
        except RuntimeError as exc:  # CasADi raises on NaN in user functions etc.
            res, rs, iters, kkt = None, f"exception: {exc}", -1, float("nan")
        secs = time.perf_counter() - t0
        if res is None:
            return self._failed_solution(rs, secs, w0, p)
        status, message = ipopt_status(rs)
        w = np.array(res["x"]).ravel()
        if not np.all(np.isfinite(w)):
            status, message = "failed", "non-finite solution; take a smaller step"
        return self._solution(w, np.array(res["lam_g"]).ravel(), np.array(res["lam_x"]).ravel(),
                              p, status, message, rs, iters, secs, kkt)

    def _failed_solution(self, rs, secs, w0, p):
        return self._solution(w0, np.zeros(self._ng), np.zeros(self._nv), p, "failed",
                              f"{rs}; take a smaller continuation step", rs, -1, secs, float("nan"))

    def _solution(self, w, lam_g, lam_x, p, status, message, rs, iters, secs, kkt) -> Solution:
        st = self.structure
        N, d = st.intervals, st.degree
        out = self._diag(w, p)
        ALPHA, H, C, K = (np.array(o) for o in out[:4])
        helf, bh2, ten, pres, vol, tip_h, load_den, load_disp = (float(o) for o in out[4:])
        vs = self.var_slices
        ds = w[vs["ds"]]
        X = w[vs["x"]].reshape(N, d, order="F")
        Y = w[vs["y"]].reshape(N, d, order="F")
        PS = w[vs["psi"]].reshape(N, d, order="F")
        S = self.collocation_s(ds)
        if np.ndim(K) == 0 or K.size == 1:
            K = np.ones_like(ALPHA)
        cat = lambda pole, M: np.concatenate([[pole], M.ravel()])
        ps = self.param_slices
        s_pole = float(coat_switch(0.0, p[ps["alpha0"]][0], p[ps["gamma"]][0]))
        c_pole = p[ps["c0"]][0] * s_pole
        k_pole = 1.0 + (p[ps["k_ratio"]][0] - 1.0) * s_pole if st.rigidity else 1.0
        alpha_nodes = p[self.param_slices["alpha_nodes"]]
        tension = lam_g[self.constraint_slices["area"]].copy()
        load_mult = None
        if st.load is not None:
            mu = float(lam_g[self.constraint_slices["load"]][0])
            load_mult = mu * load_den
            tension = tension + self._load_potential(st.load, mu, alpha_nodes[1:], X[:, -1], Y[:, -1], p)
        energies = {"helfrich": helf, "bending_H2": bh2, "tension": ten, "pressure": pres,
                    "total": helf + ten + pres, "volume": vol}
        return Solution(
            status=status, message=message, ipopt_status=rs, iterations=iters, seconds=secs,
            s=cat(0.0, S), alpha=cat(0.0, ALPHA), x=cat(0.0, X), y=cat(w[0], Y), psi=cat(0.0, PS),
            h=cat(tip_h, H), c=cat(c_pole, C * np.ones_like(ALPHA)), k=cat(k_pole, K), alpha_nodes=alpha_nodes.copy(), tension=tension,
            energies=energies, tip_curvature=tip_h, tip_height=float(w[0]),
            edge_radius=float(X[-1, -1]), load_multiplier=load_mult,
            load_displacement=None if st.load is None else load_disp,
            kkt_residual=kkt, degree=d, w=w, lam_g=lam_g, lam_x=lam_x)
