"""The curve of folds in (lambda0, coat area) at fixed C0, and the cusp where its two branches
meet (docs/foldcurve.md).

Fold points. With a generalized displacement Z held (casmem.solvers.core.held), a free
equilibrium is F(v, Z; lambda0) = 0 (F the held constraint's multiplier, v the coat area), and it
is a fold of the free problem exactly where the stiffness k = -dF/dZ vanishes: the free problem's
KKT matrix is singular there. A fold point is therefore a root (v, lambda0) of (F, k) = 0: F = 0
for v by the held solver's secant, k = 0 for lambda0 by a secant (casmem.solvers.core.roots),
each k one sensitivity solve on the Newton fast path's banded factorization.

The curve. In the cusp's normal form E* = Z^4/4 - a Z^2/2 - b Z (a ~ lambda_c - lambda0,
b ~ v - v_c) the folds are a = 3 Z^2, b = -2 Z^3: the fold curve is smooth in (Z, lambda0),
with lambda0 extremal at the cusp, and the root in lambda0 on a line across the curve is simple
there too. So the curve is continued by pseudo-arclength in the scaled (Z, log lambda0) plane
(predictor along the secant, corrector = a secant for k = 0 on the normal line, step size by a
step controller), which passes the cusp and turns of Z alike, and the cusp is the minimum of
lambda0 along it (successive parabolic interpolation over arclength, every vertex corrected onto
the curve).

Controls. The closed-fold side and the cusp are followed holding the collar mean radius: the
coat height's held problem stops solving near the cusp (C0 = 0.05 1/nm: beyond lambda0 ~ 0.084
pN/nm). The open fold is continued outward (higher tension) holding the coat height, until it
reaches the scan's last coat area: the snapthrough / open boundary of the phase diagram.

Vesicles. The same fold points with the reduced area difference held (a vesicle's trace control)
and v the reduced volume, continued in c0 = 2 C R0 (parameter membrane.spontaneous_curvature):
one fold line (M^pear, the pear's maximum of v) from the seed trace's fold to a stop, no cusp
(`_fold_line`).
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Callable, NamedTuple, Optional

import numpy as np

from .core.held import CONTROLS, HeldSolver
from .core.roots import Probe, RootStatus, bracket, extremum, failed, secant, vertex
from .core.steps import StepController
from .trace import Tracer
from ..model.physics import vesiculation_number
from ..model.scene import Scene
from ..transcription.solution import Solution


@dataclass(frozen=True)
class Continued:
    """The second parameter of a fold curve (a scene key): its continuation coordinate u, the
    arclength scale of u, its physical range and where the curve's open side ends.

    log: u = log(value) (a positive parameter: the tension), else u = value / unit (one that can
    be 0: the line tension). Both make the snapthrough: there are no folds below the cusp's
    value, so the cusp is the minimum of the parameter along the curve. lower: the smallest
    physical value (tau >= 0: the walk toward the cusp stops below it). open_boundary: the open
    side beyond the seed ends where the open fold reaches scan.stop (the tension: the folds move
    to larger coats with lambda0), else at a given value of the parameter (the line tension,
    whose folds move to smaller coats; default_stop when none is given). scan: the scan
    parameter of the scenes whose folds are continued. per_2R0: the unit is unit / (2 R0), R0
    the scene's length unit (`continued(key, R0)`: the vesicle's c0 = 2 C R0 is u)."""
    key: str
    label: str                # for messages
    unit_name: str
    log: bool
    unit: float               # value per unit of u (linear u)
    scale: float              # US: the arclength scale of u
    lower: Optional[float]
    open_boundary: bool
    default_stop: Optional[float] = None
    scan: str = "coat.area"
    per_2R0: bool = False

    def shown(self, value: float) -> float:
        """The value as messages show it (u itself for a reduced parameter: c0)."""
        return self.u(value) if self.per_2R0 else value

    def u(self, value: float) -> float:
        return math.log(value) if self.log else value / self.unit

    def us(self, values) -> np.ndarray:
        return np.log(values) if self.log else np.asarray(values, float) / self.unit

    def value(self, u: float) -> float:
        return math.exp(u) if self.log else u * self.unit

    def du(self, a: float, b: float) -> float:
        """u(b) - u(a) (for log: log(b / a), one rounding)."""
        return math.log(b / a) if self.log else (b - a) / self.unit


TAU_SCALE = 1.0           # pN: the line tension's continuation coordinate is u = tau / TAU_SCALE
TAU_STOP = 5.0            # pN: how far a line-tension curve's sides are continued by default
CONTINUED = {
    # 3% of tension per arclength unit
    "membrane.tension": Continued("membrane.tension", "lambda0", "pN/nm", True, 1.0, 0.03, None, True),
    # 0.2 pN per arclength unit (the paper's coat: the folds move by ~10^3 nm^2 per pN, the held
    # displacements by ~0.3 nm per pN)
    "coat.line_tension": Continued("coat.line_tension", "tau", "pN", False, TAU_SCALE, 0.2, 0.0, False, TAU_STOP),
    # a vesicle's fold in v (M^pear) as c0 = 2 C R0 changes: 0.1 of c0 per arclength unit (the
    # pear's fold moves by ~0.04 in v and its area difference by ~0.1 R0 per unit of c0); no
    # default end, no cusp sought
    "membrane.spontaneous_curvature": Continued("membrane.spontaneous_curvature", "c0", "", False, 1.0, 0.1, None,
                                                False, None, "vesicle.reduced_volume", True),
}


def continued(key: str, R0: float = 1.0) -> Continued:
    """The Continued of a fold curve's parameter key (ValueError for any other key), its unit
    in R0 for a reduced parameter (per_2R0)."""
    if key not in CONTINUED:
        raise ValueError(f"a fold curve continues one of {list(CONTINUED)}, not {key!r}")
    c = CONTINUED[key]
    return replace(c, unit=c.unit / (2.0 * R0)) if c.per_2R0 else c


@dataclass(frozen=True)
class FoldPoint:
    """One fold of the free problem, in the held problem's terms (dimensionless z)."""
    param: float              # the continued parameter (lambda0 in pN/nm, or tau in pN)
    value: float              # coat area at the fold, nm^2
    z: float                  # the held displacement (R0 units)
    control: str              # a key of trace.CONTROLS
    solution: Solution
    stiffness: float          # k at the point (~0)
    dF_dv: float
    solves: int = 0


class Free(NamedTuple):
    """The free equilibrium at a held displacement and tension, with its stiffness."""
    value: float              # coat area (nm^2)
    solution: Solution
    stiffness: float          # k = d^2E*/dZ^2
    dF_dv: float


class FoldContinuation:
    """Fold points of one coat-area scene as a second parameter varies (`parameter`, a key of
    CONTINUED: lambda0 by default), one held control."""

    ZS = 0.05                 # arclength scale of Z: 1 nm of held displacement (the US: Continued.scale)

    def __init__(self, scene: Scene, control: str, log: Optional[Callable[[str], None]] = None,
                 parameter: str = "membrane.tension"):
        self.R0 = scene.dimensionless().R0
        self.par = continued(parameter, self.R0)
        if scene.get("scan.parameter") != self.par.scan:
            raise ValueError(f"the fold curve in {parameter} is computed for scans of {self.par.scan}")
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {list(CONTROLS)}")
        self.US = self.par.scale
        self.scene, self.control, self.log = scene, control, log
        self._held: Optional[tuple] = None
        self.solves = 0
        self.refused = 0          # arclength steps refused (halved)
        self._paths = Counter()   # solves by path (newton, ipopt, fallbacks) of retired held solvers

    def held_at(self, value: float) -> HeldSolver:
        """The held-equilibrium solver of the scene at this value of the parameter (the NLP and
        its fast path are cached per structure, so a new value costs only the Scene)."""
        if self._held is None or self._held[0] != value:
            if self._held is not None:
                self._paths.update(self._held[1].paths())
            self._held = (value, HeldSolver(self.scene.with_value(self.par.key, value)))
        return self._held[1]

    def paths(self) -> Counter:
        """Solves by path (SceneSolver.stats: newton, ipopt, polished, fallback_<reason>)."""
        return self._paths + (self._held[1].paths() if self._held else Counter())

    def evaluate(self, z, value, v_guess, warm: Solution, slope: float):
        """The Free equilibrium at held z and this parameter value, or None."""
        held = self.held_at(value)
        n0 = held.solves
        try:
            eq = held.equilibrium(z, v_guess, warm, slope, self.control)
            k = float("nan") if eq is None else held.stiffness(eq.value, z, eq.solution, self.control)[0]
        finally:
            self.solves += held.solves - n0
        if eq is None or not math.isfinite(k):
            return None
        return Free(eq.value, eq.solution, k, eq.dF_dv)

    def point(self, z, value, r: Free, solves) -> FoldPoint:
        return FoldPoint(value, r.value, z, self.control, r.solution, r.stiffness, r.dF_dv, solves)

    def _stiffness_root(self, at, v_guess, warm: Solution, slope: float, x0: float, x1: float, xtol: float,
                        max_step: float, max_iter: int):
        """The root in x of k at the points at(x) -> (z, parameter value) by a secant from x0 and
        x1, each equilibrium warm-started from the last probe (its coat area extrapolated from
        the last two); the Root (data: Free)."""
        def evaluate(x, search):
            if not search.probes:
                vg, w, sl = v_guess, warm, slope
            else:
                b, a = search.last, search.prev
                vb = b.data.value
                vg = vb if a is None else vb + (vb - a.data.value) * (x - b.x) / (b.x - a.x)
                w, sl = b.data.solution, b.data.dF_dv
            r = self.evaluate(*at(x), vg, w, sl)
            return failed(x) if r is None else Probe(x, r.stiffness, r)
        return secant(evaluate, x0, x1=x1, xtol=xtol, f_loose=math.inf, x_loose=1e3 * xtol, max_step=max_step,
                      max_iter=max_iter)

    def fold_at(self, z: float, value: float, v_guess: float, warm: Solution, slope: float,
                dlog: float = 1e-3, utol: float = 1e-11, max_iter: int = 30) -> Optional[FoldPoint]:
        """The fold point at held z: the root in the parameter of k (secant in u, e.g. log lambda0,
        from value and u + dlog, at most 0.3 in u per step: a 35% change of lambda0), each
        equilibrium warm-started from the last."""
        par = self.par
        n0, u0 = self.solves, par.u(value)
        root = self._stiffness_root(lambda u: (z, value if u == u0 else par.value(u)), v_guess, warm, slope,
                                    u0, u0 + dlog, utol, 0.3, max_iter)
        if not root.converged:
            return None
        return self.point(z, par.value(root.x), root.data, self.solves - n0)

    def fold_on_line(self, z0, u0, nz, nu, v_guess, warm: Solution, slope: float,
                     ttol: float = 1e-9, max_iter: int = 30) -> Optional[FoldPoint]:
        """The fold point on the line (z0 + t nz ZS, u0 + t nu US) (u: Continued.u): the root in
        t of k (secant from t = 0 and t = 1e-3)."""
        n0 = self.solves

        def at(t):
            return z0 + t * nz * self.ZS, self.par.value(u0 + t * nu * self.US)
        root = self._stiffness_root(at, v_guess, warm, slope, 0.0, 1e-3, ttol, 0.5, max_iter)
        if not root.converged:
            return None
        return self.point(*at(root.x), root.data, self.solves - n0)

    def march(self, start: FoldPoint, z_end: float, h0: float, stop=None, max_points: int = 80,
              du_max: Optional[float] = None, h_min: float = 1e-4) -> list:
        """Fold points from `start` toward held displacement z_end, adaptive steps in z (first
        h0, halved when a step fails or changes u by more than du_max (default US), 1.5x after
        easy steps), each predicted by extrapolating the last three (quadratic in z). Ends at
        z_end, at a step below h_min, or when stop(point) is true. (Z is monotone along the open
        fold's side, where no turn of Z needs the arclength.)"""
        par = self.par
        du_max = self.US if du_max is None else du_max
        pts = [start]
        sign = math.copysign(1.0, z_end - start.z)
        step = StepController(abs(h0), h_min=h_min, grow=1.5)
        while len(pts) < max_points and (z_end - pts[-1].z) * sign > 1e-12:
            z = pts[-1].z + sign * min(step.h, abs(z_end - pts[-1].z))
            last = pts[-3:]
            zs = np.array([p.z for p in last]) - last[-1].z
            deg = min(len(zs) - 1, 2)
            lam, v = pts[-1].param, pts[-1].value
            if deg:
                lam = par.value(float(np.polyval(np.polyfit(zs, [par.u(p.param) for p in last], deg),
                                                 z - last[-1].z)))
                v = float(np.polyval(np.polyfit(zs, [p.value for p in last], deg), z - last[-1].z))
            p = self.fold_at(z, lam, v, pts[-1].solution, pts[-1].dF_dv)
            du = None if p is None else abs(par.du(pts[-1].param, p.param))
            if p is None or du > du_max:
                step.reject()
                if step.exhausted:
                    break
                continue
            pts.append(p)
            if stop is not None and stop(p):
                break
            step.accept(grow=du < 0.3 * du_max)
        return pts

    def arclength(self, p0: FoldPoint, p1: FoldPoint, h0: float = 0.2, stop=None, max_points: int = 60,
                  h_max: float = 1.0, h_min: float = 1e-4) -> list:
        """Fold points by pseudo-arclength in the scaled (Z, u) plane from p0, p1 (direction
        p0 -> p1): predictor along the secant, corrector `fold_on_line` on its normal; a
        corrected point must lie ahead of b and within 2h of it, else h is halved. Ends after
        max_points, at a step below h_min, or when stop(point) is true."""
        par = self.par
        pts = [p0, p1]
        step = StepController(h0, h_min=h_min, h_max=h_max, grow=1.5, recall=0.9)
        while len(pts) < max_points:
            h = step.h
            a, b = pts[-2], pts[-1]
            dz = (b.z - a.z) / self.ZS
            du = par.du(a.param, b.param) / self.US
            nrm = math.hypot(dz, du)
            tz, tu = dz / nrm, du / nrm
            zp, up = b.z + h * tz * self.ZS, par.u(b.param) + h * tu * self.US
            p = self.fold_on_line(zp, up, -tu, tz, b.value + h * (b.value - a.value) / nrm, b.solution, b.dF_dv)
            ok = p is not None
            if ok:
                dzp, dup = (p.z - b.z) / self.ZS, par.du(b.param, p.param) / self.US
                ok = dzp * tz + dup * tu > 0 and math.hypot(dzp, dup) < 2.0 * h
            if not ok:
                self.refused += 1
                if self.log:
                    self.log(f"fold curve: step {h:.3g} refused at {par.label} {par.shown(par.value(up)):.6g} {par.unit_name}, "
                             f"z {zp * self.R0:.4f} nm")
                step.reject()
                if step.exhausted:
                    break
                continue
            pts.append(p)
            if stop is not None and stop(p):
                break
            step.accept(grow=p.solves < 25)
        return pts

    def arc(self, pts: list) -> np.ndarray:
        """Scaled arclength along pts."""
        d = [0.0]
        for a, b in zip(pts[:-1], pts[1:]):
            d.append(d[-1] + math.hypot((b.z - a.z) / self.ZS, self.par.du(a.param, b.param) / self.US))
        return np.array(d)

    def cusp(self, pts: list, stol: float = 1e-4, max_iter: int = 12):
        """The minimum of the parameter along the fold curve (`pts` in curve order, bracketing
        it): successive parabolic interpolation of u (e.g. log lambda0) over the scaled
        arclength, each vertex corrected onto the curve (`fold_on_line` on the normal of the
        local fit). Returns (the interpolated cusp as a dict, the three points around it,
        probes) or None."""
        par = self.par
        u = par.us([p.param for p in pts])
        i = int(np.argmin(u))
        if not 0 < i < len(pts) - 1:
            return None

        def fits(trio):
            sv = self.arc(trio)
            s1 = sv - sv[1]
            return sv, s1, np.polyfit(s1, par.us([p.param for p in trio]), 2)

        def evaluate(x, search):
            trio = [q.data for q in search.trio]
            sv, s1, cf = fits(trio)
            ss = x - sv[1]
            zq = np.polyfit(s1, [p.z for p in trio], 2)
            vq = np.polyfit(s1, [p.value for p in trio], 2)
            tz = float(np.polyval(np.polyder(zq), ss)) / self.ZS
            tu = float(np.polyval(np.polyder(cf), ss)) / self.US
            nrm = math.hypot(tz, tu)
            zp = float(np.polyval(zq, ss))
            near = min(trio, key=lambda q: abs(q.z - zp))
            p = self.fold_on_line(zp, float(np.polyval(cf, ss)), -tu / nrm, tz / nrm, float(np.polyval(vq, ss)),
                                  near.solution, near.dF_dv)
            return failed(x) if p is None else Probe(x, par.u(p.param), p)
        start = [Probe(math.nan, par.u(p.param), p) for p in pts[i - 1:i + 2]]
        root = extremum(evaluate, start, sense=1, xtol=stol, max_iter=max_iter,
                        coords=lambda ps: self.arc([q.data for q in ps]))
        if not root.converged:          # no minimum (a parabola opening downward)
            return None
        trio = [q.data for q in root.trio]
        _, s1, cf = fits(trio)
        ss = -cf[1] / (2 * cf[0])

        def at(f):
            return float(np.polyval(np.polyfit(s1, [f(p) for p in trio], 2), ss))
        return {"param": par.value(float(np.polyval(cf, ss))), "value": at(lambda p: p.value),
                "tip_curvature": at(lambda p: p.solution.tip_curvature), "z": at(lambda p: p.z)}, trio, \
            root.evaluations

    def open_boundary(self, a: FoldPoint, b: FoldPoint, area: float, rtol: float = 1e-10,
                      max_iter: int = 20) -> Optional[FoldPoint]:
        """The fold point whose coat area is `area`, between consecutive curve points a and b that
        bracket it (`crossing`)."""
        return self.crossing(a, b, lambda p: p.value - area, rtol * area, max_iter)

    def at_value(self, a: FoldPoint, b: FoldPoint, value: float, tol: float = 1e-9,
                 max_iter: int = 20) -> Optional[FoldPoint]:
        """The fold point where the parameter is `value` (to tol in u), between consecutive curve
        points a and b that bracket it (`crossing`)."""
        return self.crossing(a, b, lambda p: self.par.du(value, p.param), tol, max_iter)

    def crossing(self, a: FoldPoint, b: FoldPoint, g: Callable[[FoldPoint], float], ftol: float,
                 max_iter: int = 20) -> Optional[FoldPoint]:
        """The fold point where g changes sign between consecutive curve points a and b: regula
        falsi (Illinois) in the position t along the chord a -> b, each probe the fold point on
        the chord's normal through it (`fold_on_line`; valid across a turn of Z), to |g| <= ftol
        (None unless within 1e3 ftol)."""
        par = self.par
        dz, du = (b.z - a.z) / self.ZS, par.du(a.param, b.param) / self.US
        nrm = math.hypot(dz, du)
        nz, nu = -du / nrm, dz / nrm

        def evaluate(t, search):
            near = search.a.data if t < 0.5 else search.b.data
            p = self.fold_on_line(a.z + t * (b.z - a.z), par.u(a.param) + t * par.du(a.param, b.param),
                                  nz, nu, a.value + t * (b.value - a.value), near.solution, near.dF_dv)
            return failed(t) if p is None else Probe(t, g(p), p)
        root = bracket(evaluate, Probe(0.0, g(a), a), Probe(1.0, g(b), b), method="illinois",
                       ftol=ftol, max_iter=max_iter)
        if root.status in (RootStatus.FAILED, RootStatus.NOT_BRACKETED):
            return None
        return root.data if abs(root.f) <= 1e3 * ftol else None


def nearest_traced(points, fold, R0: float):
    """The held point of a trace nearest a traced fold (by relative area and H(0))."""
    held = [p for p in points if p.control != "free"]
    h = fold.tip_curvature_per_nm
    return min(held, key=lambda p: abs(p.value / fold.value - 1) + abs(p.solution.tip_curvature / R0 / h - 1),
               default=None)


def _as_point(p: FoldPoint, side: str, run: "_CurveRun"):
    from .outcomes import FoldCurvePoint
    if run.scene.vesicle:          # p.value the reduced volume, p.param C
        return FoldCurvePoint(
            side=side, tension_pN_per_nm=None, vesiculation_number=None, coat_area_nm2=None,
            tip_curvature_per_nm=p.solution.tip_curvature / run.R0, held=CONTROLS[p.control],
            held_displacement_nm=p.z * run.R0, stiffness=p.stiffness, solves=p.solves, solution=p.solution,
            reduced_volume=p.value, spontaneous_curvature_per_nm=p.param,
            reduced_spontaneous_curvature=run.par.u(p.param), energy_reduced=0.5 * p.solution.energies["helfrich"])
    tension, tau = run.at(p.param)
    return FoldCurvePoint(
        side=side, tension_pN_per_nm=tension, vesiculation_number=run.ves(tension),
        coat_area_nm2=p.value, tip_curvature_per_nm=p.solution.tip_curvature / run.R0, held=CONTROLS[p.control],
        held_displacement_nm=p.z * run.R0, stiffness=p.stiffness, solves=p.solves, line_tension_pN=tau,
        solution=p.solution)


def _sides(fc: FoldContinuation, pts: list) -> list:
    """closed / open for each point of a curve through the cusp (curve order, from the closed
    fold): before or after the minimum of the parameter in arclength (the vertex of the
    parabola of u through the lowest point and its neighbours)."""
    s = fc.arc(pts)
    u = fc.par.us([p.param for p in pts])
    i = int(np.argmin(u))
    s_cusp, _ = vertex(s[i - 1:i + 2], u[i - 1:i + 2])
    return ["closed" if si < s_cusp else "open" for si in s]


@dataclass
class _CurveRun:
    """What the stages of one fold curve share: the scene's numbers, the continued parameter and
    its seed value, the solve counters and the workers (the seed tracer and the continuations)
    whose solve paths the result reports."""
    scene: Scene
    par: Continued
    max_points: int
    log: Optional[Callable[[str], None]]
    t0: float
    R0: float
    c0: float
    lam0: float               # the scene's tension (the seed's, for a tension curve)
    tau0: float               # the scene's line tension
    a_stop: float             # scan.stop: the open boundary's coat area
    stop: Optional[float]     # where the sides end beyond the seed when not at the open boundary
    counters: dict = field(default_factory=lambda: {
        "trace_solves": 0, "closed_side_solves": 0, "open_side_solves": 0, "refused_steps": 0})
    workers: list = field(default_factory=list)

    @classmethod
    def start(cls, scene: Scene, parameter: str, max_points: int, log, stop=None) -> "_CurveRun":
        R0 = scene.dimensionless().R0
        par = continued(parameter, R0)
        stop = None if par.open_boundary else par.default_stop if stop is None else float(stop)
        if scene.vesicle:       # no coat, no tension: C the vesicle's own
            return cls(scene, par, max_points, log, time.perf_counter(), R0,
                       scene.get("membrane.spontaneous_curvature"), None, 0.0, float(scene.get("scan.stop")), stop)
        return cls(scene, par, max_points, log, time.perf_counter(), R0,
                   scene.get("coat.spontaneous_curvature"), scene.get("membrane.tension"),
                   scene.get("coat.line_tension"), float(scene.get("scan.stop")), stop)

    @property
    def start_value(self) -> float:
        """The continued parameter's value at the seed (the scene's)."""
        return self.scene.get(self.par.key)

    def at(self, value: float) -> tuple:
        """(lambda0, tau) of a fold point whose continued parameter is `value`."""
        return (value, self.tau0) if self.par.key == "membrane.tension" else (self.lam0, value)

    def show(self, value: float, digits: int = 6) -> str:
        return f"{self.par.label} {self.par.shown(value):.{digits}g} {self.par.unit_name}".rstrip()

    def say(self, s: str) -> None:
        if self.log:
            self.log(s)

    def ves(self, tension: float) -> float:
        return vesiculation_number(self.c0, self.scene.k_bare, tension)

    def result(self, status, message, cusp=None, lam_open=None, points=(), folds=()):
        """The FoldCurve with this status, the counters so far and the workers' solve paths."""
        from .outcomes import FoldCurve
        paths = sum((w.paths() if isinstance(w, FoldContinuation) else w.held.paths() for w in self.workers),
                    Counter())
        return FoldCurve(success=status == "ok", status=status, message=message, cusp=cusp,
                         open_boundary_tension_pN_per_nm=lam_open,
                         open_boundary_vesiculation_number=None if lam_open is None else self.ves(lam_open),
                         points=tuple(points), traced_folds=tuple(folds),
                         solves=sum(v for k, v in self.counters.items() if k.endswith("solves")),
                         seconds=time.perf_counter() - self.t0, stats=dict(self.counters, paths=dict(paths)),
                         spontaneous_curvature_per_nm=self.c0, intervals=self.scene.get("mesh.intervals"),
                         start_tension_pN_per_nm=self.lam0,
                         open_boundary_coat_area_nm2=self.a_stop if self.par.open_boundary else None,
                         config=self.scene.cfg, parameter=self.par.key, start_line_tension_pN=self.tau0,
                         stop_line_tension_pN=None if self.scene.vesicle else self.stop,
                         stop_spontaneous_curvature_per_nm=self.stop if self.scene.vesicle else None)


def fold_curve(scene: Scene, max_points: int = 150, log: Optional[Callable[[str], None]] = None,
               parameter: str = "membrane.tension", stop: Optional[float] = None):
    """The fold curve of a coat-area scene in (parameter, coat area) (casmem.result.FoldCurve;
    parameter: a key of CONTINUED, membrane.tension or coat.line_tension), seeded by a trace at
    the scene's own values, which must lie in the bistable range (both folds within the scan).

    1. Trace the scene (casmem.solvers.trace) through both folds.
    2. Closed-fold side: from the traced closed fold, holding the collar mean radius, pseudo-
       arclength through the cusp (the minimum of the parameter) and back along the open-fold
       side until the parameter is back at the seed's value (or the curve cannot be continued,
       or it leaves the parameter's physical range: tau < 0, where there is then no cusp).
    3. Open-fold side beyond: from the traced open fold, holding the coat height, toward higher
       values until the open fold reaches scan.stop, the open boundary (the tension), or until
       the parameter reaches `stop` (the line tension, default TAU_STOP; both located exactly).
    4. Closed-fold side beyond the seed, up to the end of stage 3's parameter (collar held, the
       coat height where the collar's held problem stops solving).
    A failure at any stage is the result's status and message, never an exception.

    A vesicle (parameter membrane.spontaneous_curvature, a reduced-volume scan) has one fold to
    follow and no cusp sought: `_fold_line`.
    """
    run = _CurveRun.start(scene, parameter, max_points, log, stop)
    if scene.vesicle or run.par.scan != "coat.area":
        return _fold_line(run)
    c0, v0 = run.c0, run.start_value
    if scene.get("scan.parameter") != "coat.area" or not c0 or scene.get("load.type") is not None:
        return run.result("failed", "a fold curve needs a coat-area scan with C0 != 0 and no load")
    try:
        tr = Tracer(scene, progress=False)
        run.workers.append(tr)
        tr.run()
    except Exception as exc:         # noqa: BLE001 - a failed trace is data
        return run.result("failed", f"the seed trace raised {type(exc).__name__}: {exc}")
    run.counters["trace_solves"] = tr.solves
    folds = {f.turn: f for f in tr.folds if f.kind == "traced"}
    run.say(f"fold curve C0 {c0:g}: trace at {run.show(v0)}, {len(tr.points)} points, "
            f"{len(tr.folds)} fold(s), {time.perf_counter() - run.t0:.1f} s")
    if set(folds) != {"maximum", "minimum"}:
        return run.result("failed", f"the trace at {run.show(v0).replace(' ', ' = ', 1)} (Ves "
                          f"{run.ves(run.lam0):.4g}) found {len(folds)} of the two folds ({tr.stopped_by}): "
                          f"start inside the bistable range", folds=tr.folds)
    try:
        return _continued(run, tr, folds)
    except Exception as exc:         # noqa: BLE001 - a failed continuation is data
        return run.result("failed", f"the fold-curve continuation raised {type(exc).__name__}: {exc}",
                          folds=tr.folds)


def _continued(run: _CurveRun, tr: Tracer, folds: dict):
    """Stages 2-4 of fold_curve from the seed trace's two traced folds."""
    fo, fc = folds["maximum"], folds["minimum"]
    po, pc = nearest_traced(tr.points, fo, run.R0), nearest_traced(tr.points, fc, run.R0)
    icol = list(CONTROLS).index("collar_pinch")

    # 2. closed side, the cusp, and back along the open side (collar held)
    closed = FoldContinuation(run.scene, "collar_pinch", run.log, run.par.key)
    run.workers.append(closed)
    zc, start = _seed_fold(closed, fc, pc, run)
    second = [] if start is None else closed.march(start, po.displacements[icol],
                                                   abs(po.displacements[icol] - zc) / 30, max_points=2)
    if len(second) < 2:
        run.counters["closed_side_solves"] = closed.solves
        return run.result("failed", f"no fold point next to the traced closed fold (collar mean radius "
                          f"{zc * run.R0:.4f} nm held)", folds=tr.folds)
    cusp, inner, sides = _through_cusp(run, closed, second)
    # the open side beyond the seed's value is stage 3's (coat height held)
    pts = [_as_point(p, side, run) for p, side in zip(inner, sides)
           if _physical(run, p.param) and not (side == "open" and _beyond(run, p.param))]

    # 3. the open side beyond the seed's value (coat height held) to the open boundary or `stop`
    opened = FoldContinuation(run.scene, "coat_pull", run.log, run.par.key)
    run.workers.append(opened)
    outer, end = _open_side(run, opened, closed, fo, po, pc)
    pts += [_as_point(p, "open", run) for p in outer]
    # 4. the closed side beyond the seed, up to the open side's end, so that both sides cover
    # the same range; it goes first in curve order
    run.counters["open_side_solves"] = opened.solves + closed.solves - run.counters["closed_side_solves"]
    if end is not None:
        pts = _closed_beyond(run, closed, opened, second, end) + pts
    run.counters["refused_steps"] = closed.refused + opened.refused
    return _outcome(run, cusp, end, pts, tr.folds)


def _fold_line(run: _CurveRun):
    """A vesicle's fold line (e.g. M^pear, the pear's fold in v, as c0 changes): the first fold
    of a trace at the scene's C, followed by arclength (its own held control: the area
    difference) to C = run.stop, located there (`at_value`). One fold, so no cusp is sought
    (SBL's M^pear has none in its range: it ends on other lines)."""
    scene, par = run.scene, run.par
    if not scene.vesicle or par.scan != "vesicle.reduced_volume" or scene.get("scan.parameter") != par.scan \
            or scene.get("load.type") is not None:
        return run.result("failed", f"a fold line in {par.key} needs a vesicle with a {par.scan} scan and no load")
    if run.stop is None or run.stop == run.start_value:
        return run.result("failed", f"a fold line in {par.key} needs a stop other than the seed's value")
    try:
        tr = _seed_trace(scene)
        run.workers.append(tr)
    except Exception as exc:         # noqa: BLE001 - a failed trace is data
        return run.result("failed", f"the seed trace raised {type(exc).__name__}: {exc}")
    run.counters["trace_solves"] = tr.solves
    folds = [f for f in tr.folds if f.kind == "traced"]
    run.say(f"fold line at {run.show(run.start_value)}: trace {len(tr.points)} points, "
            f"{len(folds)} traced fold(s), {time.perf_counter() - run.t0:.1f} s")
    if not folds:
        return run.result("failed", f"the trace at {run.show(run.start_value)} found no traced fold "
                          f"({tr.stopped_by})", folds=tr.folds)
    try:
        return _follow_line(run, tr, folds[0])
    except Exception as exc:         # noqa: BLE001 - a failed continuation is data
        return run.result("failed", f"the fold-line continuation raised {type(exc).__name__}: {exc}",
                          folds=tr.folds)


def _seed_trace(scene: Scene) -> Tracer:
    """The scene's trace, ended at its first traced fold (a vesicle's unstable branch beyond is
    not needed: it runs back down the scan)."""
    from .outcomes import Stop, StopReason
    tr = None

    def at_fold(step):
        if any(f.kind == "traced" for f in tr.folds):
            tr.stop = Stop(StopReason.REACHED, "the seed's fold is traced")
    tr = Tracer(scene, progress=False, on_step=at_fold)
    tr.run()
    return tr


def _follow_line(run: _CurveRun, tr: Tracer, fold):
    """The fold line from the traced `fold` to run.stop (either side of the seed)."""
    ctl = next(k for k, name in CONTROLS.items() if name == fold.held)
    cont = FoldContinuation(run.scene, ctl, run.log, run.par.key)
    run.workers.append(cont)
    near = nearest_traced([p for p in tr.points if p.control == ctl], fold, run.R0)
    z, start = _seed_fold(cont, fold, near, run)
    sign = math.copysign(1.0, run.stop - run.start_value)
    past = lambda p: (p.param - run.stop) * sign > 0            # noqa: E731
    probe = None if start is None else _probe_higher(cont, start, z, 0.2 * cont.ZS, fold.value, run.start_value,
                                                     sign)
    pts = [] if start is None else [start] if probe is None else [start, probe] if past(probe) else \
        cont.arclength(start, probe, max_points=run.max_points, stop=past)
    end = None
    if len(pts) >= 2 and past(pts[-1]):
        b = cont.at_value(pts[-2], pts[-1], run.stop)
        pts = pts[:-1] + ([] if b is None else [b])
        end = None if b is None else b.param
    run.counters["closed_side_solves"] = cont.solves        # (the line's: one side)
    run.counters["refused_steps"] = cont.refused
    out = [_as_point(p, fold.turn, run) for p in pts]
    if end is not None:
        return run.result("ok", f"the fold ({fold.turn} of {run.par.scan}) followed from {run.show(run.start_value)} "
                          f"to {run.show(end)}, {len(out)} points", points=out, folds=tr.folds)
    last = f"; it stopped at {run.show(pts[-1].param)}" if pts else ""
    return run.result("partial" if len(pts) > 1 else "failed",
                      f"not found: the fold line up to {run.show(run.stop)}{last}", points=out, folds=tr.folds)


def _beyond(run: _CurveRun, value: float) -> bool:
    """Whether a value of the parameter lies beyond the seed's, away from the cusp (higher)."""
    return value > run.start_value


def _physical(run: _CurveRun, value: float) -> bool:
    """Within the parameter's physical range (to 1e-4 of u: the seed's fold, at the traced
    fold's held displacement, has the seed's value only to the trace's accuracy)."""
    return run.par.lower is None or run.par.u(value) >= run.par.u(run.par.lower) - 1e-4


def _seed_fold(cont: FoldContinuation, fold, near, run: _CurveRun):
    """(held z, fold point) at a traced fold under cont's control, at the seed's value; `near`
    is the traced held point nearest the fold, whose F slope warm-starts the fold search."""
    ctl, v0 = cont.control, run.start_value
    z = fold.held_displacement_nm / run.R0 if fold.held == CONTROLS[ctl] else \
        near.displacements[list(CONTROLS).index(ctl)]
    slope = near.dF_dv if near.control == ctl else cont.held_at(v0).dF_dv(near.value, near.solution, z, ctl)[0]
    return z, None if slope is None else cont.fold_at(z, v0, fold.value, near.solution, slope)


def _through_cusp(run: _CurveRun, closed: FoldContinuation, second: list):
    """Stage 2: arclength from the closed fold through the cusp until the parameter is back at
    the seed's value (having gone 1% of lambda0, US / 3 of u, below it) or leaves its physical
    range; (the Cusp or None, the curve's points, their sides)."""
    v0 = run.start_value
    low = [v0]

    def back_up(p):           # past the cusp and back at the seed's value on the open side
        low[0] = min(low[0], p.param)
        below = run.par.du(v0, low[0]) < -run.par.scale / 3 if run.par.lower is not None else low[0] < 0.99 * v0
        return (below and p.param > v0) or not _physical(run, p.param)
    inner = closed.arclength(second[0], second[1], max_points=run.max_points, stop=back_up)
    found = closed.cusp([p for p in inner if _physical(run, p.param)])
    run.counters["closed_side_solves"], run.counters["refused_steps"] = closed.solves, closed.refused
    cusp, sides = None, ["closed"] * len(inner)
    if found is not None:
        cusp = _as_cusp(found, run)
        sides = _sides(closed, inner)
        run.say(f"fold curve C0 {run.c0:g}: cusp at {run.show(found[0]['param'], 9)} (Ves "
                f"{cusp.vesiculation_number:.6f}), {len(inner)} points, {closed.solves} solves")
    elif not _physical(run, inner[-1].param):
        run.say(f"fold curve C0 {run.c0:g}: the closed-fold side reached {run.show(run.par.lower)} "
                f"before a minimum of {run.par.label}: no cusp in range")
    return cusp, inner, sides


def _as_cusp(found: tuple, run: _CurveRun):
    from .outcomes import Cusp
    c, _, probes = found
    tension, tau = run.at(c["param"])
    return Cusp(tension_pN_per_nm=tension, vesiculation_number=run.ves(tension),
                coat_area_nm2=c["value"], tip_curvature_per_nm=c["tip_curvature"] / run.R0,
                held_displacement_nm=c["z"] * run.R0, probes=probes, line_tension_pN=tau)


def _open_side(run: _CurveRun, opened: FoldContinuation, closed: FoldContinuation, fo, po, pc):
    """Stage 3: from the traced open fold toward higher values until the open fold's coat area
    passes scan.stop (the tension) or the parameter passes run.stop (the line tension); (its
    fold points, ending at that end when found; the end's parameter value or None)."""
    a_stop = run.a_stop
    zo, ostart = _seed_fold(opened, fo, po, run)
    if ostart is None:
        return [], None
    h = abs(zo - pc.displacements[list(CONTROLS).index("coat_pull")]) / 16
    probe = _probe_higher(opened, ostart, zo, h, fo.value, run.start_value)
    past = (lambda p: p.value > a_stop) if run.par.open_boundary else (lambda p: p.param > run.stop)
    # (the coat height turns along this side, e.g. C0 = 0.05 1/nm near 0.2 pN/nm from a start
    # at 0.12: arclength, not a march in Z)
    outer = [ostart] if probe is None else [ostart, probe] if past(probe) else \
        _arclength(run, opened, closed, ostart, probe, past)
    i = next((i for i, p in enumerate(outer) if past(p)), None)
    if not i:
        return outer, None
    if outer[i - 1].control != outer[i].control:
        return outer[:i], None
    cont = opened if outer[i].control == opened.control else closed
    b = cont.open_boundary(outer[i - 1], outer[i], a_stop) if run.par.open_boundary else \
        cont.at_value(outer[i - 1], outer[i], run.stop)
    return outer[:i] + ([] if b is None else [b]), None if b is None else b.param


def _probe_higher(opened: FoldContinuation, ostart: FoldPoint, zo: float, h: float,
                  value: float, v0: float, sign: float = 1.0) -> Optional[FoldPoint]:
    """A fold point next to ostart at a higher value of the parameter (sign -1: lower), or None.
    Which way of Z that is depends on the start (the coat height is not monotone between the
    folds), so a probe step of h in each direction decides (h quartered, up to 6 times)."""
    step = StepController(h, shrink=0.25, max_rejections=5)
    while True:
        for dz in (step.h, -step.h):
            probe = opened.fold_at(zo + dz, v0, value, ostart.solution, ostart.dF_dv)
            if probe is not None and (probe.param - v0) * sign > 0:
                return probe
        step.reject()
        if step.exhausted:
            return None


def _reheld(cont: FoldContinuation, pts: list) -> list:
    """The fold points `pts` held by cont's control instead (each the fold at that control's
    displacement of its solution, warm from it); [] if one does not solve."""
    out = []
    for p in pts:
        held = cont.held_at(p.param)
        z = held.displacements(p.solution, p.value)[held.index(cont.control)]
        slope, _ = held.dF_dv(p.value, p.solution, z, cont.control)
        q = None if slope is None else cont.fold_at(z, p.param, p.value, p.solution, slope)
        if q is None:
            return []
        out.append(q)
    return out


def _arclength(run: _CurveRun, first: FoldContinuation, other: FoldContinuation, p0: FoldPoint,
               p1: FoldPoint, past) -> list:
    """first.arclength from p0, p1 until past(point); where first's held problem stops solving
    before that (the line tension: the collar's on the closed side at tau ~ 2-3 pN, the coat
    height's on the open side near the cusp), the last two points are held by the other control
    and the arclength goes on (once)."""
    pts = first.arclength(p0, p1, max_points=run.max_points, stop=past)
    if past(pts[-1]) or len(pts) >= run.max_points:
        return pts
    pair = _reheld(other, pts[-2:])
    if not pair:
        return pts
    run.say(f"fold curve C0 {run.c0:g}: held by the {CONTROLS[other.control]} from {run.show(pair[-1].param)}")
    return pts[:-2] + other.arclength(pair[0], pair[1], max_points=run.max_points, stop=past)


def _closed_beyond(run: _CurveRun, closed: FoldContinuation, opened: FoldContinuation, second: list,
                   end: float) -> list:
    """Stage 4: the closed side from the seed toward higher values, up to `end` (the open
    boundary's tension, or the line tension's stop, located exactly there), as curve points in
    curve order (the seed pair itself excluded: stage 2 has it); collar held, then the coat
    height if the collar's held problem stops solving (`_arclength`)."""
    n0, m0 = closed.solves, opened.solves
    past = lambda p: p.param > end                 # noqa: E731
    beyond = _arclength(run, closed, opened, second[1], second[0], past)
    if run.stop is not None and past(beyond[-1]) and beyond[-2].control == beyond[-1].control:
        b = (opened if beyond[-1].control == opened.control else closed).at_value(beyond[-2], beyond[-1], end)
        beyond = beyond[:-1] + ([] if b is None else [b])
    run.counters["closed_side_solves"] += closed.solves - n0 + opened.solves - m0
    return [_as_point(p, "closed", run) for p in reversed(beyond[2:])]


def _outcome(run: _CurveRun, cusp, end, pts: list, traced_folds):
    """ok with both the cusp and the open side's end (the open boundary for a tension curve;
    the line tension's stop), partial with one, failed with neither."""
    c = None if cusp is None else cusp.tension_pN_per_nm if run.par.open_boundary else cusp.line_tension_pN
    if run.par.open_boundary:
        end_name = f"the open boundary (the open fold did not reach {run.a_stop:g} nm^2)"
    else:
        end_name = f"the open fold at {run.show(run.stop)}"
    if cusp is not None and end is not None:
        msg = f"cusp at {run.show(c)} (Ves {cusp.vesiculation_number:.4f})"
        if run.par.open_boundary:
            msg += f"; open boundary at lambda0 {end:.6g} pN/nm (Ves {run.ves(end):.4f})"
        else:
            msg += f", coat area {cusp.coat_area_nm2:.6g} nm^2; both folds up to {run.show(end)}"
        return run.result("ok", msg, cusp, end if run.par.open_boundary else None, pts, traced_folds)
    cusp_name = f"the cusp (the closed-fold side did not pass a minimum of {run.par.label}" + \
        ("" if run.par.lower is None else f" at {run.par.label} >= {run.par.lower:g}") + ")"
    missing = [w for w, ok in ((cusp_name, cusp is not None), (end_name, end is not None)) if not ok]
    return run.result("partial" if cusp is not None or end is not None else "failed",
                      "not found: " + "; ".join(missing), cusp, end if run.par.open_boundary else None, pts,
                      traced_folds)
