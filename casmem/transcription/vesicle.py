"""A closed axisymmetric vesicle as a direct-collocation NLP: two halves of the meridian, each
transcribed from its own pole like the patch, joined at a matching node (docs/vesicles.md).

Why two halves. The patch's Radau points include each interval's end, and the meridian's last
node is a pole of a closed surface (r = 0), where sin(psi) / r cannot be evaluated. So the
meridian is cut at a material node (the matching node, alpha_nodes[m], m = N // 2): half N runs
from the first pole (psi = 0) to it in the lab frame, half S from the second pole to it in its
own frame (z_S = -z, psi_S = pi - psi, the direction reversed: the reflection leaves h, the area,
the volume and int H dA as they are), which is a patch transcription from a pole again (its
Radau points, read backwards in the lab, are the flipped Radau points). No point sits on either
pole. The meridian is continuous through the matching node:

    x_N = x_S,   psi_N + psi_S = pi      (the heights: Y = 0 at the matching node in both frames)

and everything else there (the moment and the force balance) is the NLP's natural condition,
as at any node. The area coordinate stays material: interval i carries the fixed area of its
nodes (half S: measured from the second pole, alpha_S = alpha_tot - alpha) and the local area
constraint ds w.x = dalpha, so the nodes stay NLP parameters.

Variables: the pole heights (y_N0, y_S0: each half's pole below its matching node in its own
frame), ds (N), x, y, psi at the Radau points (N x d each; rows 0..m-1 half N from the first
pole, rows m..N-1 half S from the second). Constraints, by name (`constraint_slices`):
collocation_x, collocation_y, area (as the patch's), match (2), volume (V - V0 = 0, V0 = 2 v / 3
in units of 2 pi R0^3), [area_difference: int h dalpha - 2 m = 0, the bilayer coupling],
[load: a held displacement G - t = 0: the pole distance -(y_N0 + y_S0), or the reduced area
difference m = int h dalpha / 2 (the tracer's handle, casmem.solvers.core.held)], [symmetry:
psi_N = psi_S at every Radau point, interval i of each half from its own pole, on mirrored nodes,
the match's x row then dropped: vesicle.symmetric, which excludes the up-down antisymmetric
modes]. The cost is the
interval model's terms (casmem.model.energy.REGISTRY: k (h - c)^2, [the Gaussian modulus's step
under the coat, (kbar_coat - kbar_bare) int S K dalpha], [the coat edge's line tension tau~ x at
its node, picked by the same selector parameter as on the patch]); a vesicle has no edge, and
the bare kbar's Gauss-Bonnet constant 2 kbar_bare is reported (in the Gaussian energy), not
minimized.

Multipliers (CasADi's Lagrangian f + lam.g, so dE*/dt = -lam for a constraint G - t):
the area multipliers are the tension field lambda R0^2 / k (as on the patch), the volume's is
the pressure p R0^3 / k with p = P_out - P_in (the Lagrangian E + p (V - V0), docs/vesicles.md),
the area difference's Q R0 / k (E + Q (int H dA - M0): C_eff = C - Q / (2 k)).
Lengths in R0 = sqrt(A / 4 pi) (casmem.model.scene), so alpha runs from 0 to 2.
"""
from __future__ import annotations

import math
import time
from typing import Optional

import casadi as ca
import numpy as np

from . import parameters
from .collocation import radau
from .interval import IntervalModel, Node
from .nlp import AXIS_GUARD
from .solution import Solution
from .structure import Structure
from ..model import energy
from ..model.physics import coat_switch, rigidity, spontaneous_curvature

_trapezoid = getattr(np, "trapezoid", None) or np.trapz
MONITOR_CURVATURE = 1.0     # node monitor 1 + W |psi'| (R0 units): a closing neck keeps its share


def _slices(blocks):
    out, off = {}, 0
    for name, n in blocks:
        out[name] = slice(off, off + n)
        off += n
    return out, off


class VesicleProblem:
    """The NLP of one vesicle structure (module docstring), with Problem's interface: nlp,
    var_slices, constraint_slices, bounds, parameter vectors, diagnostics and `read`."""

    def __init__(self, structure: Structure):
        t0 = time.perf_counter()
        if not structure.vesicle:
            raise ValueError("VesicleProblem needs a vesicle structure")
        self.structure = st = structure
        N, d = st.intervals, st.degree
        self.m, self.n = N // 2, N - N // 2
        self.tau = radau(d)[0]
        self.model = model = IntervalModel(st)
        self.load = model.load
        self.param_slices, self._np = parameters.layout(st)
        self._P = ca.MX.sym("P", self._np)
        V, f = self._variables()
        per = model.measures(f["fields"], self.symbol, nodes=f["nodes"], every=True)
        measures = {k: v if isinstance(v, float) else ca.sum1(v) for k, v in per.items()}
        measures["mean_curvature_integral"] = f["mh"]
        terms = model.terms(measures, self.symbol, every=True)
        self.cost_terms = tuple(t for t in model.cost_terms if t.where != energy.EDGE)     # (no edge)
        cost = energy.cost({t.name: terms[t.name] for t in self.cost_terms})
        g = self._constraints(f, measures)
        self.nlp = {"x": V, "p": self._P, "f": cost, "g": g}
        F = f["fields"]
        self.measure_names = tuple(k for k in measures if k not in terms)
        self.term_names = tuple(k for k in terms)
        outs = dict(measures, **{k: v for k, v in terms.items() if not isinstance(v, float)},
                    alpha=F.alpha, h=F.h, c=F.c, k=F.k, tip_N=f["tip_N"], tip_S=f["tip_S"],
                    pole_distance=f["D"], gauss=f["gk"], load_displacement=f.get("G", ca.MX(np.nan)))
        self._zero_terms = tuple(k for k, v in terms.items() if isinstance(v, float))
        self.diagnostics = ca.Function("vesicle_diag", [V, self._P], [ca.MX(v) for v in outs.values()],
                                       ["w", "p"], list(outs))
        self._bounds()
        self.build_seconds = time.perf_counter() - t0

    # --- build ------------------------------------------------------------------------------
    def symbol(self, name: str):
        sl = self.param_slices[name]
        return self._P[sl.start:sl.stop] if sl.stop - sl.start > 1 else self._P[sl.start]

    def rows(self):
        """(rows of half N, rows of half S) in the (N, d) arrays."""
        return np.arange(self.m), np.arange(self.m, self.m + self.n)

    def _variables(self):
        st, m, n = self.structure, self.m, self.n
        N, d = st.intervals, st.degree
        self.var_slices, self._nv = _slices([("y_pole", 2), ("ds", N), ("x", N * d), ("y", N * d),
                                            ("psi", N * d)])
        V = ca.MX.sym("V", self._nv)
        vs = self.var_slices
        y0N, y0S = V[0], V[1]
        DS = V[vs["ds"]]
        X, Y, PSI = (ca.reshape(V[vs[k]], N, d) for k in ("x", "y", "psi"))
        zero = ca.MX(0.0)
        # each half starts at its pole; the other intervals at the previous one's end
        starts = lambda A, pole_N, pole_S: ca.vertcat(pole_N, A[0:m - 1, d - 1], pole_S, A[m:N - 1, d - 1])
        Xs, Ys, Ps = starts(X, zero, zero), starts(Y, y0N, y0S), starts(PSI, zero, zero)
        an = self.symbol("alpha_nodes")
        atot = an[N]
        # local node areas: half N from the first pole, half S from the second (alpha_S = atot - alpha)
        iS = [N - j for j in range(n)]
        a_start = ca.vertcat(an[0:m], *[atot - an[i] for i in iS])
        a_end = ca.vertcat(an[1:m + 1], *[atot - an[i - 1] for i in iS])
        frame = (ca.vertcat(ca.DM.zeros(m), ca.repmat(atot, n, 1)), ca.DM(np.r_[np.ones(m), -np.ones(n)]))
        F = self.model.fields(X, Y, PSI, Ps, DS, a_start, self.symbol, frame=frame)
        tip_N = self.model.start_curvature(zero, PSI[0, :], DS[0])
        tip_S = self.model.start_curvature(zero, PSI[m, :], DS[m])
        mh = ca.sum1(self.model.integrate(DS, F.h * F.x))
        # int K dA / (2 pi R0^2) = int psi' sin(psi) ds (Gauss-Bonnet: 2 on a closed surface)
        gk = ca.sum1(self.model.integrate(DS, F.dpsi * ca.sin(F.psi)))
        D = -(y0N + y0S)
        nodes = {place: (self._interval_ends(X, Y, y0N, D, an), self.symbol(place))
                 for place in self.model.node_places(every=True) if place != energy.EDGE}
        return V, dict(nodes=nodes, X=X, Y=Y, PSI=PSI, DS=DS, Xf=ca.horzcat(Xs, X), Yf=ca.horzcat(Ys, Y), fields=F,
                       a_start=a_start, a_end=a_end, tip_N=tip_N, tip_S=tip_S, mh=mh, gk=gk, D=D,
                       Dm=ca.DM(radau(d)[1].T))

    def _interval_ends(self, X, Y, y0N, D, an) -> Node:
        """The node at the end of each lab interval (nodes 1 .. N, in the lab frame from the first
        pole, z = Y - y0N in half N and -Y - y0N in half S): what a selector-weighted node term
        reads, as on the patch (casmem.transcription.nlp). Half S's row m + j ends at lab node
        N - 1 - j; node N is the second pole."""
        N, d, m = self.structure.intervals, self.structure.degree, self.m
        rows_S = range(N - 2, m - 1, -1)                 # lab nodes m + 1 .. N - 1
        x = ca.vertcat(X[0:m, d - 1], *[X[r, d - 1] for r in rows_S], ca.MX(0.0))
        z = ca.vertcat(Y[0:m, d - 1] - y0N, *[-Y[r, d - 1] - y0N for r in rows_S], D)
        return Node(x=x, y=z, alpha=an[1:])

    def _constraints(self, f, measures):
        F, X, PSI = f["fields"], f["X"], f["PSI"]
        m, N, d = self.m, self.structure.intervals, self.structure.degree
        # held symmetric, x_N = x_S at the matching node follows from the symmetry rows (`_symmetry_rows`)
        self.match_rows = ("psi",) if self.structure.symmetric else ("x", "psi")
        blocks = [
            ("collocation_x", ca.vec(ca.mtimes(f["Xf"], f["Dm"]) - F.dsm * ca.cos(F.psi))),
            ("collocation_y", ca.vec(ca.mtimes(f["Yf"], f["Dm"]) - F.dsm * ca.sin(F.psi))),
            ("area", self.model.area_residual(F.x, f["DS"], f["a_start"], f["a_end"])),
            ("match", ca.vertcat(*[{"x": X[m - 1, d - 1] - X[N - 1, d - 1],
                                    "psi": PSI[m - 1, d - 1] + PSI[N - 1, d - 1] - math.pi}[k] for k in self.match_rows])),
            ("volume", measures["volume"] - self.symbol("volume_target")),
        ]
        if self.structure.area_difference:
            blocks.append(("area_difference", f["mh"] - self.symbol("area_difference_target")))
        if self.load is not None:
            if self.load.region not in ("poles", "vesicle"):
                raise ValueError(f"the load {self.load.name} is not defined on a vesicle")
            f["G"] = f["D"] if self.load.region == "poles" else 0.5 * f["mh"]
            blocks.append(("load", f["G"] - self.symbol("load_target")))
        if self.structure.symmetric:
            blocks.append(("symmetry", self._symmetry_rows(PSI)))
        self.constraint_slices, self._ng = _slices([(name, g.numel()) for name, g in blocks])
        return ca.vertcat(*[g for _, g in blocks])

    def _symmetry_rows(self, PSI):
        """psi of half N's interval i minus psi of half S's interval i (each counted from its own
        pole, so a mirror image has equal values) at every Radau point: vesicle.symmetric. psi
        alone: given it, each half's collocation and area rows fix its x, y, ds and pole height
        (on mirrored nodes, `mirrored_nodes`), so pairing those too would repeat rows (a singular
        KKT matrix), and so would the match's x_N = x_S, which the symmetric problem drops
        (`match_rows`; psi_N + psi_S = pi stays: psi = pi / 2 there). (Keeping x_N = x_S and
        leaving the matching node's psi unpaired instead is nearly singular: the x row pins the
        last antisymmetric direction only through the last Radau weight, a KKT eigenvalue of
        ~1e-10 on 120 intervals.) A symmetric stationary point of the free problem is one of this
        one with the same multipliers and these rows' zero (symmetric criticality; the dropped x
        row's multiplier is zero there: the row is odd under the reflection), so the tension, the
        pressure and the transfer are the free problem's."""
        m, N, d = self.m, self.structure.intervals, self.structure.degree
        if m != N - m:
            raise ValueError(f"vesicle.symmetric needs an even number of intervals, got {N}")
        return ca.vertcat(*[PSI[i, j] - PSI[m + i, j] for j in range(d) for i in range(m)])

    def _bounds(self):
        """ds >= 0; Y = 0 at the matching node in both halves (the heights' gauge)."""
        N, d, m = self.structure.intervals, self.structure.degree, self.m
        lbx = -np.inf * np.ones(self._nv)
        ubx = np.inf * np.ones(self._nv)
        lbx[self.var_slices["ds"]] = 0.0
        y0 = self.var_slices["y"].start
        self.fixed_y = np.array([y0 + (m - 1) + (d - 1) * N, y0 + (N - 1) + (d - 1) * N])
        lbx[self.fixed_y] = ubx[self.fixed_y] = 0.0
        self.lbx, self.ubx = lbx, ubx

    # --- numeric helpers --------------------------------------------------------------------
    @property
    def n_variables(self) -> int:
        return self._nv

    @property
    def n_constraints(self) -> int:
        return self._ng

    def parameter_vector(self, dim, alpha_nodes, load_target: float = 0.0, band=(0.0, 0.0),
                         lam_edge: Optional[float] = None) -> np.ndarray:
        return parameters.vector(self.structure, dim, self._nodes(alpha_nodes), load_target, band, 0.0)

    def parameter_vector_from(self, other, p: np.ndarray, alpha_nodes: np.ndarray) -> np.ndarray:
        return parameters.transferred(p, other.param_slices, self.param_slices, self._np, self._nodes(alpha_nodes))

    def _nodes(self, alpha_nodes):
        """The nodes a parameter vector carries: mirrored (`mirrored_nodes`) when symmetric."""
        return mirrored_nodes(alpha_nodes) if self.structure.symmetric else alpha_nodes

    def value(self, p: np.ndarray, name: str) -> float:
        return float(p[self.param_slices[name]][0])

    def diagnose(self, w, p) -> dict:
        return self.diagnostics(w=w, p=p)

    def load_denominator(self, w, p) -> float:
        return 1.0

    def load_displacement(self, w, p) -> float:
        return float(self.diagnose(w, p)["load_displacement"])

    def half_s(self, ds: np.ndarray):
        """Arc length of the Radau points (N, d), each half from its own pole, and the two halves'
        lengths."""
        m = self.m
        out = np.empty((self.structure.intervals, self.structure.degree))
        lens = []
        for rows in self.rows():
            s = np.concatenate([[0.0], np.cumsum(ds[rows])])
            out[rows] = s[:-1, None] + np.diff(s)[:, None] * self.tau[None, 1:]
            lens.append(s[-1])
        return out, lens

    def axis_guard(self, w0: np.ndarray) -> np.ndarray:
        """x >= 0 beyond AXIS_GUARD of arc length from either pole (nlp.Problem.axis_guard)."""
        S, _ = self.half_s(w0[self.var_slices["ds"]])
        lbx = self.lbx.copy()
        lbx[self.var_slices["x"]] = np.where(S.ravel(order="F") > AXIS_GUARD, 0.0, -np.inf)
        return lbx

    def unpack(self, w):
        N, d = self.structure.intervals, self.structure.degree
        vs = self.var_slices
        return tuple(w[vs[k]].reshape(N, d, order="F") for k in ("x", "y", "psi"))

    def lab(self, A: np.ndarray, S: Optional[np.ndarray] = None):
        """An (N, d) array in the lab order of the meridian from the first pole: half N's points,
        then half S's reversed without its matching node (half N's last point)."""
        m = self.m
        return np.concatenate([A[:m].ravel(), A[m:][::-1, ::-1].ravel()[1:]])

    # --- result -----------------------------------------------------------------------------
    def read(self, w, lam_g, lam_x, p, status, message, ipopt_status, iterations, seconds,
             kkt_residual, solver: str = "ipopt") -> Solution:
        """The Solution at a primal-dual point, its arrays along the meridian from the first
        pole to the second (module docstring; the lab frame with the first pole at z = 0)."""
        st = self.structure
        N, d, m = st.intervals, st.degree, self.m
        out = self.diagnose(w, p)
        X, Y, PS = self.unpack(w)
        ALPHA, H, C, K = (np.array(out[k]) for k in ("alpha", "h", "c", "k"))
        if np.ndim(K) == 0 or K.size == 1:
            K = np.ones_like(ALPHA)
        C = C * np.ones_like(ALPHA)
        ds = w[self.var_slices["ds"]]
        S, (lN, lS) = self.half_s(ds)
        L = lN + lS
        y0N, y0S = float(w[0]), float(w[1])
        D = -(y0N + y0S)
        Sl = S.copy()
        Sl[m:] = L - S[m:]
        Z = np.where(np.arange(N)[:, None] < m, Y - y0N, -Y - y0N)
        PL = np.where(np.arange(N)[:, None] < m, PS, math.pi - PS)
        an = p[self.param_slices["alpha_nodes"]]
        atot = float(an[-1])
        a0, gam = self.value(p, "alpha0"), self.value(p, "gamma")

        def at(alpha):
            sw = float(coat_switch(alpha, a0, gam))
            c = spontaneous_curvature(sw, self.value(p, "c0"), self.value(p, "c_bare"))
            k = rigidity(sw, self.value(p, "k_ratio")) if st.rigidity else 1.0
            return float(c), float(k)
        (cN, kN), (cS, kS) = at(0.0), at(atot)
        tip_N, tip_S = float(out["tip_N"]), float(out["tip_S"])
        cat = lambda a, A, b: np.concatenate([[a], self.lab(A), [b]])
        cs = self.constraint_slices
        mu = lam_g[cs["area"]]
        tension = np.concatenate([mu[:m], mu[m:][::-1]])          # per lab interval
        lam_mean = float(np.sum(tension * np.diff(an)) / atot)
        terms = {t.name: 0.0 for t in energy.REGISTRY}
        terms.update({k: float(out[k]) for k in self.term_names if k not in self._zero_terms})
        energies = energy.reported(terms)
        energies.update({k: float(out[k]) for k in self.measure_names})
        energies["cost"] = energy.cost({t.name: terms[t.name] for t in self.cost_terms})
        load_mult = float(lam_g[cs["load"]][0]) if self.load is not None else None
        ves = {"tension": lam_mean, "pressure": float(lam_g[cs["volume"]][0]),
               "area_difference_multiplier": float(lam_g[cs["area_difference"]][0]) if st.area_difference else None,
               "reduced_volume": 1.5 * energies["volume"], "reduced_area_difference": 0.5 * energies["mean_curvature_integral"],
               "pole_distance": D, "tip_curvature_S": tip_S, "length": L, "area": atot,
               "gauss_bonnet": 0.5 * float(out["gauss"]),
               "match_alpha": float(an[m])}
        return Solution(
            status=status, message=message, solver=solver, ipopt_status=ipopt_status, iterations=iterations,
            seconds=seconds,
            s=cat(0.0, Sl, L), alpha=cat(0.0, ALPHA, atot), x=cat(0.0, X, 0.0), y=cat(0.0, Z, D),
            psi=cat(0.0, PL, math.pi), h=cat(tip_N, H, tip_S), c=cat(cN, C, cS), k=cat(kN, K, kS),
            alpha_nodes=np.array(an, dtype=float), tension=tension, energies=energies, tip_curvature=tip_N,
            tip_height=D, edge_radius=float(np.max(X)), load_multiplier=load_mult,
            load_displacement=float(out["load_displacement"]) if self.load is not None else None,
            kkt_residual=kkt_residual, degree=d,
            lam_edge=0.0, w=w, lam_g=lam_g, lam_x=lam_x, p=np.array(p, dtype=float), structure=st, vesicle=ves)

    # --- starts: a meridian onto nodes ------------------------------------------------------
    def start(self, mer: "Meridian", nodes: np.ndarray, sol: Optional[Solution] = None):
        """(w, lam_g, lam_x) on `nodes` from a meridian from pole to pole (`Meridian`: arrays in
        lab arc length), with the multipliers of `sol` (a solution of a vesicle NLP) transferred
        if given: the collocation costates interpolated in each half's own arc length, the
        tension field in the area, the others copied."""
        st = self.structure
        N, d, m, n = st.intervals, st.degree, self.m, self.n
        nodes = np.asarray(nodes, float)
        s_nodes = mer.s_at(nodes)
        L = mer.length
        s_m = s_nodes[m]
        sN = s_nodes[:m + 1]
        sS = L - s_nodes[m:][::-1]                   # half S's own arc length at its nodes
        pts = lambda s: s[:-1, None] + np.diff(s)[:, None] * self.tau[None, 1:]
        PN, PSS = pts(sN), pts(sS)
        z_m = float(mer.z(np.array([s_m]))[0])
        X = np.vstack([mer.x(PN), mer.x(L - PSS)])
        Y = np.vstack([mer.z(PN) - z_m, -(mer.z(L - PSS) - z_m)])
        PSI = np.vstack([mer.psi(PN), math.pi - mer.psi(L - PSS)])
        X[m - 1, -1] = X[N - 1, -1] = 0.5 * (X[m - 1, -1] + X[N - 1, -1])
        Y[m - 1, -1] = Y[N - 1, -1] = 0.0
        w = np.empty(self._nv)
        vs = self.var_slices
        w[0], w[1] = -z_m, -(mer.z(np.array([L]))[0] - z_m)
        w[vs["ds"]] = np.concatenate([np.diff(sN), np.diff(sS)])
        w[vs["x"]], w[vs["y"]], w[vs["psi"]] = (A.ravel(order="F") for A in (X, Y, PSI))
        lam_g = np.zeros(self._ng)
        lam_x = np.zeros(self._nv)
        cs = self.constraint_slices
        if sol is None:
            lam_g[cs["area"]] = mer.tension
            lam_g[cs["volume"]] = mer.pressure
            return w, lam_g, lam_x
        old = problem_of(sol)
        wq, wq_old = radau(d)[4], radau(sol.degree)[4]
        S_old, _ = old.half_s(sol.w[old.var_slices["ds"]])
        S_new = np.vstack([PN, PSS])
        n_old = sol.structure.intervals * sol.degree
        for i, name in enumerate(("collocation_x", "collocation_y")):
            co = sol.lam_g[i * n_old:(i + 1) * n_old].reshape(old.structure.intervals, sol.degree, order="F")
            co = co / wq_old[None, :]
            new = np.empty((N, d))
            for rows_new, rows_old in zip(self.rows(), old.rows()):
                new[rows_new] = np.interp(S_new[rows_new].ravel(), S_old[rows_old].ravel(),
                                          co[rows_old].ravel()).reshape(-1, d)
            lam_g[cs[name]] = (new * wq[None, :]).ravel(order="F")
        mid = 0.5 * (nodes[1:] + nodes[:-1])
        mid_old = 0.5 * (sol.alpha_nodes[1:] + sol.alpha_nodes[:-1])
        t_lab = np.interp(mid, mid_old, sol.tension)
        lam_g[cs["area"]] = np.concatenate([t_lab[:m], t_lab[m:][::-1]])
        ocs = old.constraint_slices
        for name in ("volume", "area_difference", "load"):
            if name in cs and name in ocs:
                lam_g[cs[name]] = sol.lam_g[ocs[name]]
        self.copy_match(lam_g, old, sol.lam_g)
        lam_x[self.fixed_y] = sol.lam_x[old.fixed_y]
        return w, lam_g, lam_x

    def copy_match(self, lam_g: np.ndarray, old: "VesicleProblem", old_lam_g: np.ndarray) -> None:
        """Into lam_g, the match rows' multipliers of old's (a symmetric problem has no x row: a
        row one of the two lacks is left as it is)."""
        cs, ocs = self.constraint_slices["match"], old.constraint_slices["match"]
        for k, row in enumerate(self.match_rows):
            if row in old.match_rows:
                lam_g[cs.start + k] = old_lam_g[ocs.start + old.match_rows.index(row)]

    def transfer(self, sol: Solution, nodes: np.ndarray):
        """A warm start on new nodes from a vesicle solution (any mesh size or degree)."""
        return self.start(Meridian.of(sol), nodes, sol)


def problem_of(sol: Solution) -> VesicleProblem:
    from .nlp import problem_for
    return problem_for(sol.structure)


# --- meridians from pole to pole, and node placement ---------------------------------------------
class Meridian:
    """A meridian from the first pole to the second in lab arc length s (R0 units): x(s), z(s),
    psi(s) and the area alpha(s) = int x ds, by monotone cubic interpolation of samples; with a
    guess of the tension and pressure (multipliers of a first solve)."""

    def __init__(self, s, x, z, psi, tension: float = 0.0, pressure: float = 0.0):
        from scipy.interpolate import PchipInterpolator
        s, x, z, psi = (np.asarray(a, float) for a in (s, x, z, psi))
        keep = np.concatenate([[True], np.diff(s) > 1e-12 * s[-1]])
        s, x, z, psi = s[keep], x[keep], z[keep], psi[keep]
        self.samples = (s, x, z, psi)
        self.length = float(s[-1])
        self._x, self._z, self._psi = (PchipInterpolator(s, a) for a in (x, z, psi))
        alpha = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(s))])
        self.alpha_samples = alpha
        self.tension, self.pressure = tension, pressure

    @classmethod
    def of(cls, sol: Solution) -> "Meridian":
        mer = cls(sol.s, sol.x, sol.y, sol.psi, sol.vesicle["tension"], sol.vesicle["pressure"])
        mer.alpha_samples = None
        mer._alpha_from = (sol.s, sol.alpha)
        return mer

    def x(self, s):
        return self._x(s)

    def z(self, s):
        return self._z(s)

    def psi(self, s):
        return self._psi(s)

    def dpsi(self, s):
        return self._psi.derivative()(s)

    def s_at(self, alpha: np.ndarray) -> np.ndarray:
        """Arc length at material areas alpha (the samples' area scaled to alpha's total)."""
        if getattr(self, "alpha_samples", None) is None:
            s, a = self._alpha_from
        else:
            s, a = self.samples[0], self.alpha_samples * (alpha[-1] / self.alpha_samples[-1])
        keep = np.concatenate([[True], np.diff(a) > 0])
        return np.interp(alpha, a[keep], s[keep])

    def alpha_at(self, s: np.ndarray, total: float) -> np.ndarray:
        if getattr(self, "alpha_samples", None) is None:
            ss, a = self._alpha_from
        else:
            ss, a = self.samples[0], self.alpha_samples * (total / self.alpha_samples[-1])
        return np.interp(s, ss, a)


def vesicle_nodes(mer: Meridian, intervals: int, total: float, alpha0: float = 0.0, gamma: float = 20.0,
                  edge_cluster: float = 12.0) -> np.ndarray:
    """N + 1 material nodes from 0 to `total` equidistributing the monitor 1 + W |psi'| (W =
    MONITOR_CURVATURE) in the meridian's arc length (a closing neck keeps a fixed share of the
    nodes: its turning, not its length), with a cluster and a node exactly on a coat edge
    alpha0 (0 < alpha0 < total). The matching node is node N // 2."""
    L = mer.length
    s = np.linspace(0.0, L, 8001)
    mon = 1.0 + MONITOR_CURVATURE * np.abs(mer.dpsi(s))
    edge = None
    if 0.0 < alpha0 < total:
        a = mer.alpha_at(s, total)
        s_c = float(np.interp(alpha0, a, s))
        i = min(max(int(np.searchsorted(a, alpha0)), 1), a.size - 1)
        width = 3.0 * (s[i] - s[i - 1]) / max(a[i] - a[i - 1], 1e-300) / gamma
        band = s_c + width * np.linspace(-8.0, 8.0, 801)
        s = np.union1d(s, band[(band > 0) & (band < L)])
        mon = 1.0 + MONITOR_CURVATURE * np.abs(mer.dpsi(s)) + \
            edge_cluster * max(1.0, gamma / 20.0) / np.cosh(np.clip((s - s_c) / width, -300, 300)) ** 2
        edge = s_c
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (mon[1:] + mon[:-1]) * np.diff(s))])
    if edge is None:
        s_nodes = np.interp(np.linspace(0.0, cum[-1], intervals + 1), cum, s)
    else:
        c_edge = float(np.interp(edge, s, cum))
        n_in = int(np.clip(round(c_edge / cum[-1] * intervals), 1, intervals - 1))
        s_nodes = np.concatenate([np.interp(np.linspace(0.0, c_edge, n_in + 1), cum, s),
                                  np.interp(np.linspace(c_edge, cum[-1], intervals - n_in + 1), cum, s)[1:]])
    alpha = mer.alpha_at(s_nodes, total)
    alpha[0], alpha[-1] = 0.0, total
    if edge is not None:
        alpha[n_in] = alpha0
    if np.any(np.diff(alpha) <= 0):
        raise ValueError("the vesicle mesh is not monotone")
    return alpha


def mirrored_nodes(alpha: np.ndarray) -> np.ndarray:
    """Nodes made their own mirror image, alpha_i + alpha_{N-i} = alpha_N, by averaging them with
    their mirror (still increasing): the symmetry rows pair interval i of half N with interval i
    of half S, which must then carry the same area (the monitor's nodes on a symmetric shape are
    mirrored up to the interpolation's round-off)."""
    alpha = np.asarray(alpha, float)
    out = 0.5 * (alpha + (alpha[-1] - alpha[::-1]))
    out[0], out[-1] = 0.0, alpha[-1]
    return out


def vesicle_drift(sol: Solution) -> float:
    """How far sol's nodes are from equidistributing `vesicle_nodes`' monitor (without a coat
    cluster) on sol itself: max_i |m_i / mean - 1|, m_i the monitor's integral over interval i."""
    mer = Meridian.of(sol)
    s_nodes = mer.s_at(sol.alpha_nodes)
    parts = []
    for a, b in zip(s_nodes[:-1], s_nodes[1:]):
        t = np.linspace(a, b, 5)
        parts.append(_trapezoid(1.0 + MONITOR_CURVATURE * np.abs(mer.dpsi(t)), t))
    parts = np.array(parts)
    return float(np.max(np.abs(parts / parts.mean() - 1.0)))


# --- start shapes ----------------------------------------------------------------------------------
def _polyline(r, z, tension=0.0, pressure=0.0) -> Meridian:
    """A Meridian from a polyline (r, z) from pole to pole, rescaled to area 4 pi (R0 = 1), psi
    from the tangent (unwrapped) and mirrored if it leaves the first pole downward."""
    from scipy.interpolate import CubicSpline
    r, z = np.abs(np.asarray(r, float)), np.asarray(z, float)
    dr, dz = np.diff(r), np.diff(z)
    ds = np.hypot(dr, dz)
    A = float(np.sum(2.0 * math.pi * 0.5 * (r[1:] + r[:-1]) * ds))
    sc = math.sqrt(4.0 * math.pi / A)
    r, z = r * sc, z * sc
    t = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))])
    keep = np.concatenate([[True], np.diff(t) > 1e-12])
    r, z, t = r[keep], z[keep], t[keep]
    tt = np.linspace(0.0, t[-1], 4001)
    cr, cz = CubicSpline(t, r), CubicSpline(t, z)
    rr, zz = np.abs(cr(tt)), cz(tt)
    psi = np.unwrap(np.arctan2(cz(tt, 1), cr(tt, 1)))
    if psi[len(psi) // 8] < 0:
        zz = -zz
        psi = np.unwrap(np.arctan2(-cz(tt, 1), cr(tt, 1)))
    psi = psi - psi[0]
    rr[0] = rr[-1] = 0.0
    return Meridian(tt, rr, zz - zz[0], psi, tension, pressure)


def spheroid(v: float, kind: str = "prolate", n: int = 1201) -> Meridian:
    """A spheroid of reduced volume v (prolate: long axis on the symmetry axis; oblate)."""
    from scipy.optimize import brentq
    th = np.linspace(0.0, math.pi, n)

    def shape(rho):
        r, z = np.sin(th), -rho * np.cos(th)
        ds = np.hypot(np.diff(r), np.diff(z))
        A = np.sum(2.0 * math.pi * 0.5 * (r[1:] + r[:-1]) * ds)
        V = abs(np.sum(math.pi * (r[1:] ** 2 + r[1:] * r[:-1] + r[:-1] ** 2) / 3.0 * np.diff(z)))
        return r, z, 3.0 * V * (4.0 * math.pi / A) ** 1.5 / (4.0 * math.pi)
    v = min(v, 1.0 - 1e-6)
    rho = brentq(lambda q: shape(q)[2] - v, 1.0, 50.0) if kind == "prolate" else \
        brentq(lambda q: shape(q)[2] - v, 1e-3, 1.0)
    r, z, _ = shape(rho)
    return _polyline(r, z)


def budded(v: float, kind: str = "pear", neck: float = 0.15, n: int = 600) -> Meridian:
    """Two spheres joined by a toroidal neck of radius `neck` (R0 units before rescaling): the
    radii of the budding limit shape of reduced volume v (r1^2 + r2^2 = 1; v = r1^3 + r2^3 for
    an outside bud, r1^3 - r2^3 for an inside one; an outside bud below v = 1/sqrt(2) takes equal
    spheres), the bud outside ("pear") or inside ("stomatocyte")."""
    from scipy.optimize import brentq
    sgn = 1.0 if kind == "pear" else -1.0
    f = lambda t: math.cos(t) ** 3 + sgn * math.sin(t) ** 3 - v
    if kind == "pear" and v <= 1.0 / math.sqrt(2.0):
        t = math.pi / 4
    else:
        t = brentq(f, 1e-9, math.pi / 4)
    r1, r2 = math.cos(t), math.sin(t)
    if kind == "pear":
        z2, d1, d2 = r1 + r2 + 0.5 * neck, r1 + neck, r2 + neck
    else:
        z2, d1, d2 = r1 - r2 - 1.5 * neck, r1 - neck, r2 + neck
    zn = (d1 ** 2 - d2 ** 2 + z2 ** 2) / (2.0 * z2)
    rn = math.sqrt(max(d1 ** 2 - zn ** 2, 1e-12))
    phi1 = math.atan2(zn, rn)
    arc = lambda c, R, a0, a1, k: (c[0] + R * np.cos(np.linspace(a0, a1, k)), c[1] + R * np.sin(np.linspace(a0, a1, k)))
    rA, zA = arc((0.0, 0.0), r1, -0.5 * math.pi, phi1, n)
    to2 = math.atan2(z2 - zn, -rn)
    if kind == "pear":
        rB, zB = arc((rn, zn), neck, phi1 + math.pi, to2, n // 4)
        rC, zC = arc((0.0, z2), r2, math.atan2(zn - z2, rn), 0.5 * math.pi, n)
    else:
        rB, zB = arc((rn, zn), neck, phi1, to2 + 2.0 * math.pi * (to2 < phi1), n // 4)
        rC, zC = arc((0.0, z2), r2, math.atan2(zn - z2, rn), -0.5 * math.pi, n)
    r = np.concatenate([rA, rB[1:], rC[1:]])
    z = np.concatenate([zA, zB[1:], zC[1:]])
    return _polyline(r, z)


def start_shape(kind: str, v: float) -> Meridian:
    """The meridian a first solve starts from (vesicle.start_shape)."""
    if kind in ("prolate", "oblate"):
        return spheroid(v, kind)
    return budded(v, kind)
