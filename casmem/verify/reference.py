"""Converged reference outputs of a scan, independent of the mesh casmem chooses for it.

Two references, each from its own discretization of the same equilibria:

- `bvp_reference`: the shape equations (casmem.verify.bvp) solved by scipy's solve_bvp at a
  tight tolerance (default 1e-10) at every scan value, each started from a casmem solution at
  that value (so the branch is casmem's: through a snapthrough pass the guesses of the branch
  wanted), retried from the previous value's shape-equation solution if that fails;
- `fine_reference`: casmem itself on a very fine mesh, every solution Newton-polished on its
  own mesh (`polished`), so neither the solver tolerance nor the mesh `solver.accuracy` would
  pick enters; its own convergence is checked by running it again one refinement finer.

Both report, per scan value, what a summary row reports (`OUTPUTS`, physical units, the names
of summary.csv's columns); `relative_errors` compares rows with them. scripts/work_precision.py
builds the work-precision diagram on them; tests compare the error control with them.

    from casmem.verify.reference import bvp_reference
    cfg = {"membrane": {"tension": 0.02}, "scan": {"parameter": "coat.area", "start": 9000, "stop": 10000}}
    refs = bvp_reference(cfg, [9000.0, 10000.0])        # the config's scan.parameter at these values
    refs[1]["tip_curvature_per_nm"], refs[1]["energy_total_kBT"], refs[1]["bvp_nodes"]
"""
from __future__ import annotations

import math
import time
from typing import Optional, Sequence

import numpy as np

from ..model import config as cfgmod
from ..model import energy
from ..model.scene import Scene

__all__ = ["OUTPUTS", "scanned", "scene_of", "solution_outputs", "outputs_in_s", "neck_radius_of", "neck_radius_in_s", "shape_jacobian",
           "boundary_jacobian", "solve_in_s", "start_from_solution", "along", "polished", "bvp_reference",
           "fine_reference", "relative_errors"]

# what a summary row reports (summary.csv's column names); the neck only where the meridian
# turns back, the force only with a load
OUTPUTS = ("tip_curvature_per_nm", "tip_height_nm", "neck_radius_nm", "edge_radius_nm") + tuple(
    f"energy_{k}_kBT" for k in energy.TERMS) + ("force_pN",)

POLISH_TOL = 1e-13        # |R|_inf of the polished fine solutions (casmem's Newton stops at 1e-10)
S_EPS = 1e-3              # where the pole series meets solve_bvp (casmem.verify.bvp's default)
UNIFORM_NODES = 50        # a fresh solve_bvp mesh: this many uniform nodes (and 49 across the coat edge)
KEEP_EVERY = 4            # ... and every 4th node of the start's own mesh


def scanned(config, parameter: Optional[str] = None) -> str:
    """`parameter`, else the config's scan.parameter (ValueError if it has none)."""
    if parameter is not None:
        return parameter
    par = cfgmod.load(config)["scan"]["parameter"]
    if par is None:
        raise ValueError("the config has no scan.parameter: say which key the values are of (parameter=)")
    return par


def scene_of(config, parameter: Optional[str] = None, value: Optional[float] = None) -> Scene:
    """The scene of a config (a dict with the YAML's keys, or a path) without its scan, at
    `parameter` = `value` if given (the config's scan.parameter by default)."""
    cfg = cfgmod.load(config)
    sc = Scene(cfgmod.resolve(cfg, {"scan.parameter": None, "scan.start": None, "scan.stop": None,
                                    "scan.steps": 1, "scan.method": "continuation",
                                    "scan.stop_when.neck_radius_below": None}))
    par = parameter or cfg["scan"]["parameter"]
    return sc if value is None or par is None else sc.with_value(par, float(value))


# ----------------------------------------------------------------------------- outputs
def solution_outputs(scene: Scene, sol) -> dict:
    """A converged casmem Solution's outputs (OUTPUTS) in physical units; the neck located
    exactly on the collocation polynomials (`neck_radius_of`)."""
    dim = scene.dimensionless()
    R0 = dim.R0
    neck = neck_radius_of(sol)
    out = {"tip_curvature_per_nm": sol.tip_curvature / R0, "tip_height_nm": sol.tip_height * R0,
           "neck_radius_nm": None if neck is None else neck * R0, "edge_radius_nm": sol.edge_radius * R0}
    out.update({f"energy_{k}_kBT": float(energy.to_kBT(sol.energies[k], dim, scene.kbt)) for k in energy.TERMS})
    out["force_pN"] = None if sol.load_multiplier is None else sol.load_multiplier * dim.force_unit_pN
    return out


def neck_radius_of(sol) -> Optional[float]:
    """A casmem Solution's neck (dimensionless; None: the meridian never turns back) by
    Solution.neck_radius's definition, the smallest x after psi first exceeds pi/2, but
    minimized on the collocation polynomials to round-off (bounded Brent on each interval
    next to the smallest point) rather than read on 101 samples per interval, which leaves
    ~(interval / 200)^2 x'' / 2 in it (2.6e-7 relative at the low-tension scene's 5 nm stop on
    480 x 6)."""
    from scipy.optimize import minimize_scalar
    from ..transcription.collocation import lagrange_eval, radau
    back = np.nonzero(sol.psi > np.pi / 2)[0]
    if back.size == 0:
        return None
    d, xs = sol.degree, sol.x
    i_min = back[0] + int(np.argmin(xs[back[0]:]))
    tau = radau(d)[0]
    best = float(xs[i_min])
    n_int = (xs.size - 1) // d
    for i in {(i_min - 1) // d, i_min // d}:
        if not 0 <= i < n_int:
            continue
        vals = xs[i * d: i * d + d + 1][None, :]        # the interval's start, then its d points
        f = lambda t: float(lagrange_eval(tau, vals, np.array([t]))[0, 0])
        r = minimize_scalar(f, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-13})
        best = min(best, float(r.fun), f(0.0), f(1.0))
    return best


def neck_radius_in_s(sol, s_nodes) -> Optional[float]:
    """The neck of a shape-equation solution (a callable of s = sqrt(2 alpha), dimensionless;
    None: the meridian never turns back), by casmem's definition (Solution.neck_radius): the
    smallest x after psi first exceeds pi/2, i.e. where psi comes back down through pi/2
    (dx/ds ~ cos psi there), located on the solution's interpolant."""
    from scipy.optimize import brentq
    s = np.asarray(s_nodes, float)
    psi = np.asarray(sol(s))[2]
    up = np.nonzero(psi > 0.5 * np.pi)[0]
    if up.size == 0:
        return None
    f = lambda t: float(np.asarray(sol(np.array([t])))[2, 0]) - 0.5 * np.pi
    best = None
    for i in range(up[0], s.size - 1):
        if psi[i] > 0.5 * np.pi >= psi[i + 1]:
            t = brentq(f, s[i], s[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
            xv = float(np.asarray(sol(np.array([t])))[0, 0])
            best = xv if best is None else min(best, xv)
    return best


def outputs_in_s(sol, s_nodes, p, dim, kbt: float, s_eps: float = S_EPS) -> dict:
    """OUTPUTS (no force: the shape equations carry no load) of a solve_bvp solution in s
    (`sol` callable of s, its mesh `s_nodes` from s_eps to the patch edge, p = (h0, y0, lam0)),
    in physical units; the energies by casmem.verify.bvp's quadrature."""
    from .bvp import energies_from_solution, gauss_integral
    h0, y0, _ = (float(v) for v in p)
    x_edge = float(np.asarray(sol(np.array([s_nodes[-1]])))[0, 0])
    en = energies_from_solution(lambda f: gauss_integral(sol, s_nodes, f), dim, s_eps, h0, x_edge)
    neck = neck_radius_in_s(sol, s_nodes)
    R0 = dim.R0
    out = {"tip_curvature_per_nm": h0 / R0, "tip_height_nm": y0 * R0,
           "neck_radius_nm": None if neck is None else neck * R0, "edge_radius_nm": x_edge * R0}
    # (the terms these shape equations do not have, a Gaussian step or a coat-edge line tension:
    # None, as in a row without them)
    out.update({f"energy_{k}_kBT": float(energy.to_kBT(en[k], dim, kbt)) if k in en else None
                for k in energy.TERMS})
    out["force_pN"] = None
    return out


# ----------------------------------------------------------------------------- solve_bvp in s
def shape_jacobian(s, Y, dim):
    """d(casmem.verify.bvp.shape_rhs)/dY (6, 6, m) and d/dP (6, 3, m: the equations do not
    contain the pole parameters), with the rigidity gradient (the equilibrium's own equations)."""
    x, y, psi, h, L, lam = Y
    a = 0.5 * s * s
    c, dc, k, dk = dim.c(a), dim.dc(a), dim.k(a), dim.dk(a)
    sp, cp = np.sin(psi), np.cos(psi)
    hc = h - c
    kt = h - sp / x
    J = np.zeros((6, 6, s.size))
    J[0, 0], J[0, 2] = -s * cp / x ** 2, -s * sp / x
    J[1, 0], J[1, 2] = -s * sp / x ** 2, s * cp / x
    J[2, 0], J[2, 2], J[2, 3] = s * (-2 * h / x ** 2 + 2 * sp / x ** 3), -s * cp / x ** 2, 2 * s / x
    J[3, 0], J[3, 3], J[3, 4] = -2 * s * L / (k * x ** 3), -s * dk / k, s / (k * x * x)
    J[4, 0] = s * (-4 * k * hc * kt * sp / x ** 2)
    J[4, 2] = s * (4 * k * hc * kt * cp / x)
    J[4, 3] = s * (2 * (k * hc * hc + lam) + 4 * h * k * hc - 2 * k * (h * h + kt * kt) - 4 * k * hc * (h + kt))
    J[4, 5] = s * 2 * h
    J[5, 3] = s * (2 * k * dc - 2 * dk * hc)
    return J, np.zeros((6, 3, s.size))


def boundary_jacobian(Ya, Yb, P, dim, s_eps, taylor, edge: str = "natural"):
    """The Jacobians of the boundary conditions (the pole series at s_eps, casmem.verify.bvp's
    edge conditions); the series' dependence on P by complex step (exact: it is a polynomial)."""
    from .bvp import pole_series
    dA, dB, dP = np.zeros((9, 6)), np.zeros((9, 6)), np.zeros((9, 3))
    dA[:6, :6] = np.eye(6)
    for j in range(3):
        Pc = np.array(P, complex)
        Pc[j] += 1e-30j
        dP[:6, j] = -np.imag(pole_series(s_eps, *Pc, dim.pressure, *taylor)) / 1e-30
    dB[6, 2] = dB[7, 1] = dB[8, 5] = 1.0
    if edge == "natural":
        dB[8, 3] = -2.0 * dim.k(dim.alpha_max) * Yb[3]
    return dA, dB, dP


def solve_in_s(dim, start, p0, tol: float, edge: str = "natural", alpha0_from: Optional[float] = None,
               mesh=None, max_nodes: int = 300000, s_eps: float = S_EPS, uniform_nodes: int = UNIFORM_NODES,
               start_nodes=None, keep_every: int = KEEP_EVERY):
    """solve_bvp on casmem.verify.bvp's shape equations in s = sqrt(2 alpha), the pole series as
    the condition at s_eps, analytic Jacobians, from `start` (a callable s -> the six states)
    and p0 = (h0, y0, lam0): scipy's result.

    The start is moved with the coat edge (a stretch taking the edge of the coat area it was
    solved at, alpha0_from, to this one) and taken on a fresh mesh, `uniform_nodes` uniform nodes,
    49 across the coat edge and every `keep_every`-th of `start_nodes` (the start's own solve_bvp
    mesh, moved too), unless `mesh` is given. solve_bvp only inserts nodes: a start on a dense
    mesh (a casmem solution's collocation points, 2,881 on 480 x 6) failed at the low-tension
    scene's 5.2 nm neck (27,800 nodes, max_nodes) where the fresh mesh converged to 1e-10
    (16,000 nodes), agreeing with casmem to 9e-12 in H(0); a quarter of the last step's nodes
    halved the time of a warm step at tol 1e-8 near that neck (3,600 nodes either way)."""
    from scipy.integrate import solve_bvp
    from .bvp import edge_residual, pole_series, pole_taylor, shape_rhs
    taylor = pole_taylor(dim)
    s_max = math.sqrt(2.0 * dim.alpha_max)
    s0 = math.sqrt(2.0 * dim.alpha0) if 0.0 < dim.alpha0 < dim.alpha_max else None
    s_old = s0 if alpha0_from is None or s0 is None else math.sqrt(2.0 * alpha0_from)
    to_old = (lambda t: t) if s0 is None else (lambda t: np.interp(t, [s_eps, s0, s_max], [s_eps, s_old, s_max]))
    if mesh is None:
        parts = [np.linspace(s_eps, s_max, uniform_nodes)]
        if s0 is not None:
            band = s0 + np.linspace(-12.0, 12.0, 49) / (dim.gamma * s0)      # the coat edge, +-12 widths
            parts.append(band[(band > s_eps) & (band < s_max)])
        if start_nodes is not None and keep_every:
            kept = np.asarray(start_nodes, float)[::keep_every]
            parts.append(kept if s0 is None else np.interp(kept, [s_eps, s_old, s_max], [s_eps, s0, s_max]))
        x = _merged(np.concatenate(parts), s_eps, s_max)
    else:
        x = np.asarray(mesh, float)
    y = np.asarray(start(to_old(x)), float)
    fun = lambda s, Y, P: shape_rhs(s, Y, dim)
    bc = lambda Ya, Yb, P: np.concatenate([Ya - pole_series(s_eps, *P, dim.pressure, *taylor),
                                          edge_residual(Yb, dim, edge)])
    return solve_bvp(fun, bc, x, y, p=np.asarray(p0, float), tol=tol, bc_tol=tol, max_nodes=max_nodes,
                     fun_jac=lambda s, Y, P: shape_jacobian(s, Y, dim),
                     bc_jac=lambda Ya, Yb, P: boundary_jacobian(Ya, Yb, P, dim, s_eps, taylor, edge))


def _merged(nodes, s_eps, s_max, min_gap: float = 1e-5):
    """Sorted nodes on [s_eps, s_max] without nearly coincident pairs: solve_bvp's residual on an
    interval of length h carries a round-off of order eps |y| / h, so a pair 1e-9 apart reads as
    a large residual and the node insertion that follows makes the mesh explode (as
    casmem.verify.bvp_fold's meshes avoid)."""
    x = np.unique(np.clip(nodes, s_eps, s_max))
    keep = [0]
    for i in range(1, x.size):
        if x[i] - x[keep[-1]] > min_gap:
            keep.append(i)
    x = x[keep]
    x[0], x[-1] = s_eps, s_max
    return x


def start_from_solution(sol, dim):
    """(a callable s -> the six states, p0): a casmem Solution as a solve_bvp start, linear between
    its points; the moment L = x^2 d[k (h - c)]/dalpha by finite differences; the tension field
    from the material nodes."""
    from .bvp import guess_from_solution
    g = guess_from_solution(sol)
    a = g["alpha"]
    L = g["x"] ** 2 * np.gradient(dim.k(a) * (g["h"] - dim.c(a)), a, edge_order=2)
    s = np.sqrt(2.0 * a)
    Y = np.vstack([g["x"], g["y"], g["psi"], g["h"], L, g["lam"]])
    return (lambda t: np.vstack([np.interp(t, s, v) for v in Y])), np.array([g["h"][0], g["y"][0], g["lam"][0]])


def tolerance_ladder(tol: float) -> list:
    """The tolerances a reference solve goes through: 1e-8 (or `tol` if looser), then down by
    factors of about 3 to `tol`."""
    out = [max(tol, 1e-8)]
    while out[-1] > tol * (1 + 1e-9):
        out.append(max(out[-1] / (10 ** 0.5), tol))
    return out


def _laddered(dim, start, p0, alpha0_from, edge, tol, max_nodes):
    """(the tightest converged scipy result or None, its tolerance, the last try's result)."""
    best, reached, last = None, None, None
    for t in tolerance_ladder(tol):
        if best is None:
            last = solve_in_s(dim, start, p0, t, edge, alpha0_from=alpha0_from, max_nodes=max_nodes)
        else:       # on the last rung's own mesh: it only needs a few more nodes
            last = solve_in_s(dim, best.sol, best.p, t, edge, mesh=best.x,
                              max_nodes=min(max_nodes, max(5000, 4 * best.x.size)))
        if last.status != 0:
            break
        best, reached = last, t
    return best, reached, last


# ----------------------------------------------------------------------------- casmem solutions
def along(config, values: Sequence[float], parameter: Optional[str] = None, mesh: Optional[tuple] = None,
          max_halvings: int = 6) -> list:
    """casmem Solutions at `values` of `parameter` (in this order), each warm-started from the
    previous one, a failing step retried in halved sub-steps (None where even that fails; the
    next value starts from the last converged). mesh: (intervals, degree), default the
    config's. No fold handling: for values across a snapthrough pass the guesses yourself."""
    from ..solvers.scene_solver import SceneSolver
    parameter = scanned(config, parameter)
    sc = scene_of(config, parameter)
    if mesh is not None:
        sc = Scene(dict(sc.cfg, mesh=dict(sc.cfg["mesh"], intervals=int(mesh[0]), degree=int(mesh[1]))))
    ss = SceneSolver(sc)
    out, cur_v, cur = [], None, None
    for v in values:
        v = float(v)
        if cur is None:
            s = ss.solve(sc.with_value(parameter, v))
        else:
            h, trial_v, halvings, s = v - cur_v, cur_v, 0, None
            while True:
                trial = v if abs(v - trial_v) <= abs(h) * (1 + 1e-12) else trial_v + h
                s = ss.solve(sc.with_value(parameter, trial), cur)
                if s.converged and trial == v:
                    break
                if s.converged:
                    trial_v, cur = trial, s
                    continue
                halvings += 1
                h /= 2
                if halvings > max_halvings:
                    break
        if s.converged:
            cur_v, cur = v, s
            out.append(s)
        else:
            out.append(None)
    return out


def polished(scene: Scene, sol, tol: float = POLISH_TOL):
    """sol Newton-converged to |R|_inf <= tol on its own mesh (the solver's own tolerance then
    leaves nothing in the outputs); sol itself if Newton cannot (a singular KKT matrix)."""
    from ..solvers.newton import newton_for
    from ..transcription.nlp import problem_for
    nk = newton_for(sol.structure)
    st = nk.state(sol)
    if st is None:
        return sol
    res = nk.correct(st.u, sol.p, tol=tol, fac=st.fac, max_iter=20)
    if not res.converged or not nk.cp.bounds_ok(nk.unpack(res.u)[0]):
        return sol
    z, lam = nk.unpack(res.u)
    w, lam_g, lam_x = nk.cp.to_original(z, lam, sol.p)
    return problem_for(sol.structure).read(w, lam_g, lam_x, sol.p, sol.status, sol.message, sol.ipopt_status,
                                           sol.iterations, sol.seconds, res.residual)


# ----------------------------------------------------------------------------- references
def bvp_reference(config, values: Sequence[float], tol: float = 1e-10, parameter: Optional[str] = None,
                  guesses: Optional[Sequence] = None, mesh: Optional[tuple] = None,
                  max_nodes: int = 300000) -> list:
    """The shape equations solved by solve_bvp at each value (module docstring, `solve_in_s`), to
    `tol` if solve_bvp can: one dict per value with OUTPUTS (None where it failed) and value,
    success, bvp_tol (the tolerance reached), bvp_status (solve_bvp's at the tightest try: 0
    converged, 1 max_nodes, 2 singular, 3 tol), bvp_message, bvp_nodes, seconds.

    The tolerance is tightened in steps (`tolerance_ladder`), each on the last one's mesh with at
    most 4x its nodes (a 3x tighter tolerance needs ~1.3x at fourth order): solve_bvp's
    residual has a round-off floor near 1e-9..1e-10 (a small-slope scene: 1e-9 converges on
    2,600 nodes, 3e-10 exceeds 20,000), below which it only inserts nodes until max_nodes; the
    row then keeps the tightest tolerance reached. Each value starts from its casmem solution
    (guesses: e.g. a run's equilibria's .solution; default `along(config, values, parameter,
    mesh)`), else from the previous value's shape-equation solution. parameter: the config's
    scan.parameter unless given. Scenes without a load (the shape equations carry none), with
    the config's edge condition."""
    import warnings
    parameter = scanned(config, parameter)
    sc0 = scene_of(config, parameter)
    if sc0.get("load.type") is not None:
        raise ValueError("the shape equations carry no load: a reference for a loaded scene needs another truth")
    if sc0.vesicle or sc0.get("coat.line_tension") or sc0.get("coat.gaussian_modulus") not in (
            None, sc0.get("membrane.gaussian_modulus")):
        raise ValueError("these shape equations are a patch's without a Gaussian step or a coat-edge line "
                         "tension: such a scene needs casmem.verify.scene_bvp or bvp_vesicle")
    edge = sc0.get("membrane.edge_condition")
    if guesses is None:
        guesses = along(config, values, parameter, mesh)
    out, prev = [], None
    for v, g in zip(values, guesses):
        sc = sc0.with_value(parameter, float(v))
        dim = sc.dimensionless()
        t0 = time.perf_counter()
        tries = []
        if g is not None:
            tries.append((*start_from_solution(g, dim), None))
        if prev is not None:
            tries.append((prev[0].sol, prev[0].p, prev[1]))
        r, reached, last = None, None, None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")       # solve_bvp's overflow warnings on a failing try
            for start, p0, a_from in tries:
                r, reached, last = _laddered(dim, start, p0, a_from, edge, tol, max_nodes)
                if r is not None:
                    break
        row = {"value": float(v), "success": r is not None, "bvp_tol": reached,
               "bvp_status": None if last is None else int(last.status),
               "bvp_message": "no start" if last is None else str(last.message),
               "bvp_nodes": None if r is None else int(r.x.size)}
        if r is not None:
            row.update(outputs_in_s(r.sol, r.x, r.p, dim, sc.kbt))
            prev = (r, dim.alpha0)
        else:
            row.update({k: None for k in OUTPUTS})
        row["seconds"] = time.perf_counter() - t0
        out.append(row)
    return out


def fine_reference(config, values: Sequence[float], mesh: tuple = (480, 6), parameter: Optional[str] = None,
                   guesses: Optional[Sequence] = None) -> list:
    """casmem on `mesh` at each value, Newton-polished (module docstring): one dict per value with
    OUTPUTS and value, success, residual (|R|_inf after polishing), seconds, and `solution`
    (the polished Solution, for warm starts). guesses: casmem Solutions at the values on any
    mesh (each warm-starts its value's fine solve, so the branch is theirs); default a
    continuation along the values on the fine mesh itself."""
    from ..solvers.scene_solver import SceneSolver
    parameter = scanned(config, parameter)
    sc0 = scene_of(config, parameter)
    sc0 = Scene(dict(sc0.cfg, mesh=dict(sc0.cfg["mesh"], intervals=int(mesh[0]), degree=int(mesh[1]),
                                         remesh_drift=0.0)))
    t0 = time.perf_counter()
    if guesses is None:          # the fine mesh's own continuation: its solutions are the answer
        sols = along(sc0.cfg, values, parameter)
        per = (time.perf_counter() - t0) / max(len(values), 1)
    else:
        ss, sols, prev = SceneSolver(sc0), [], None
        for v, g in zip(values, guesses):
            sc = sc0.with_value(parameter, float(v))
            s = ss.solve(sc, g) if g is not None else None
            if (s is None or not s.converged) and prev is not None:
                s = ss.solve(sc, prev)
            sols.append(s if s is not None and s.converged else None)
            prev = sols[-1] or prev
        per = (time.perf_counter() - t0) / max(len(values), 1)
    out = []
    for v, s in zip(values, sols):
        sc = sc0.with_value(parameter, float(v))
        row = {"value": float(v), "success": s is not None, "seconds": per}
        if s is not None:
            s = polished(sc, s)
            row.update(solution_outputs(sc, s), residual=float(s.kkt_residual), solution=s)
        else:
            row.update({k: None for k in OUTPUTS}, residual=None, solution=None)
        out.append(row)
    return out


def relative_errors(row: dict, ref: dict, outputs: Sequence[str] = OUTPUTS,
                    floors: Optional[dict] = None) -> dict:
    """|row - ref| / max(|ref|, floor) per output present (a number) in both (floors: output ->
    absolute floor, none by default: |row / ref - 1|); an output present in one only (a neck the
    other does not have) is inf; absent from both is left out."""
    out = {}
    for k in outputs:
        a, b = row.get(k), ref.get(k)
        a = None if a in ("", None) else float(a)
        b = None if b in ("", None) else float(b)
        if a is None and b is None:
            continue
        den = max(abs(b), (floors or {}).get(k, 0.0)) if b is not None else 0.0
        if a is None or b is None or not np.isfinite(a) or not np.isfinite(b):
            out[k] = float("inf")
        elif den == 0.0:
            out[k] = 0.0 if a == 0.0 else float("inf")
        else:
            out[k] = abs(a - b) / den
    return out
